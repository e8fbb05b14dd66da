"""The ``build_py`` step of this package's build: setuptools' own, then the paper case's kernels
compiled into the package it built (``pyproject.toml``, ``[tool.setuptools.cmdclass]``).

numba (0.68 and later) caches a compiled kernel in the ``__pycache__`` folder beside its source,
keyed on the source's contents (not its path or time stamp), numba's version, the Python
version and the CPU (its name and features); this package adds its kernel sources and the
versions of numpy and llvmlite (:mod:`hqp_compare.kernels.backend`). So the kernels compiled
here, on the machine that installs the package, ship inside the wheel, and the first
``hqp-compare run`` loads them instead of compiling them (about a minute of CPU on 2 cores).
The compile runs with the numba and numpy of pip's isolated build environment
(``[build-system] requires``), which pip resolves apart from the installed ones. Where a key
differs at run time (an environment that keeps an older numba or numpy, a wheel built on
another CPU, a cache folder set by ``NUMBA_CACHE_DIR``, a read-only install), numba does not use
them and the first run compiles, as without this step. The step never fails the build: when
the compile cannot run, it says why (shown by ``pip install -v``) and the package installs
without the cache. ``HQP_COMPARE_COMPILE_AT_INSTALL=0`` skips it.

setuptools loads this file on its own, not as part of the package: it imports nothing of it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

from setuptools.command.build_py import build_py

#: The environment variable that turns the step off (``0``).
SWITCH = "HQP_COMPARE_COMPILE_AT_INSTALL"
#: The scenario whose kernels are compiled, relative to the project's root.
SCENARIO = Path("scenarios") / "paper.toml"
#: The longest the compile may take [s] (about 40 s on 2 cores); over it, it is stopped and
#: the first run compiles.
TIMEOUT = 900.0


def compile_environment(package: Path) -> dict[str, str]:
    """The compile's environment: the installer's, ``package`` first on the path, no numba
    setting (a cache folder elsewhere, a CPU named by hand, an optimisation level or bounds
    checks that numba's cache key does not hold, which every later run would load) and no
    backend choice; no ``.pyc`` files written into the built package."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith("NUMBA_") and k != "HQP_COMPARE_BACKEND"}  # fmt: skip
    env["PYTHONPATH"] = os.pathsep.join([str(package), *filter(None, [env.get("PYTHONPATH")])])
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


def remove_stale_caches(package: Path) -> None:
    """Delete the numba caches a previous build left in ``package`` (setuptools reuses its
    build folder): a kernel's cache files are named by its line, so an edited source leaves
    files no index names any more, which would ship in the wheel."""
    for pattern in ("*.nbi", "*.nbc"):
        for path in package.glob(f"hqp_compare/**/__pycache__/{pattern}"):
            path.unlink()


def run_compile(scenario: Path, package: Path) -> int:
    """:mod:`hqp_compare.install.precompile` on ``scenario`` in a session of its own, the built
    ``package`` first on the path; its exit status, or -1 when stopped after :data:`TIMEOUT`
    (with its worker processes)."""
    argv = [sys.executable, "-m", "hqp_compare.install.precompile", str(scenario)]
    process = subprocess.Popen(argv, env=compile_environment(package), cwd=package,
                               start_new_session=True)  # fmt: skip
    try:
        return process.wait(timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
        print(f"hqp-compare: the kernels' compile took over {TIMEOUT:.0f} s and was stopped",
              flush=True)  # fmt: skip
        return -1


class BuildPyWithKernels(build_py):
    """setuptools' ``build_py``, then :func:`run_compile` on the built package (an editable
    install's: the source tree). Its messages show with ``pip install -v``."""

    def run(self) -> None:
        super().run()
        if os.environ.get(SWITCH, "1").strip() == "0":
            return
        root = Path.cwd()
        scenario = root / SCENARIO
        if not scenario.is_file():  # a build from an archive without the scenarios
            print(f"hqp-compare: no {SCENARIO}: kernels not compiled ahead", flush=True)
            return
        package = root if self.editable_mode else Path(self.build_lib).resolve()
        if not self.editable_mode:
            remove_stale_caches(package)
        print("hqp-compare: compiling kernels into the package (about half a minute) ...",
              flush=True)  # fmt: skip
        try:
            status = run_compile(scenario, package)
        except OSError as exc:
            print(f"hqp-compare: kernels not compiled ahead: {exc}", flush=True)
            status = -1
        if status != 0:
            print("hqp-compare: the first run will compile the kernels instead", flush=True)
