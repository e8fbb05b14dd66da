"""The ``build_py`` step of this package's build: setuptools' own, then the paper case's kernels
compiled into the package it built (``pyproject.toml``, ``[tool.setuptools.cmdclass]``).

numba caches a compiled kernel in the ``__pycache__`` folder beside its source, keyed on the
source's contents (not its path or time stamp), numba's version, the Python version and the
CPU (its name and features), and this package keys it on its kernel sources and numpy's
version too (:mod:`hqp_compare.kernels.backend`). So the kernels compiled here, on the machine
that installs the package, ship inside the wheel, and the first ``hqp-compare run`` loads them
instead of compiling them (about a minute of CPU on 2 cores). Where a key differs (a wheel
built on another CPU, another numba or numpy at run time, a cache folder set by
``NUMBA_CACHE_DIR``, or a read-only install), numba does not use them and compiles on the first
run, as without this step. The step never fails the build: when the compile cannot run, it
says why and the package installs without the cache. ``HQP_COMPARE_COMPILE_AT_INSTALL=0``
skips it.

setuptools loads this file on its own, not as part of the package: it imports nothing of it.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from setuptools.command.build_py import build_py

#: The environment variable that turns the step off (``0``).
SWITCH = "HQP_COMPARE_COMPILE_AT_INSTALL"
#: The scenario whose kernels are compiled, relative to the project's root.
SCENARIO = Path("scenarios") / "paper.toml"
#: The installer's variables the compile does not see: another cache folder (the cache must be
#: the one beside the built package's sources), the numpy backend, numba's JIT turned off.
_NOT_PASSED = ("NUMBA_CACHE_DIR", "HQP_COMPARE_BACKEND", "NUMBA_DISABLE_JIT")


class BuildPyWithKernels(build_py):
    """setuptools' ``build_py``, then :mod:`hqp_compare.install.precompile` run on the built
    package (an editable install's: the source tree) in a process of its own."""

    def run(self) -> None:
        super().run()
        if os.environ.get(SWITCH, "1").strip() == "0":
            return
        root = Path.cwd()
        scenario = root / SCENARIO
        if not scenario.is_file():  # a build from an archive without the scenarios
            self.announce(f"hqp-compare: no {SCENARIO}: kernels not compiled ahead", 2)
            return
        package = root if self.editable_mode else Path(self.build_lib)
        env = {k: v for k, v in os.environ.items() if k not in _NOT_PASSED}
        env["PYTHONPATH"] = os.pathsep.join([str(package), *filter(None, [env.get("PYTHONPATH")])])
        print("hqp-compare: compiling kernels into the package (about half a minute) ...",
              flush=True)  # fmt: skip
        done = subprocess.run([sys.executable, "-m", "hqp_compare.install.precompile",
                               str(scenario)], env=env, cwd=package, check=False)  # fmt: skip
        if done.returncode != 0:
            print("hqp-compare: the first run will compile the kernels instead", flush=True)
