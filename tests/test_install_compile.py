"""The kernels compiled at install time (hqp_compare/install/): the build step, the compile it
runs, and the cache it leaves, which must serve the installed package wherever it is copied.

The build step's subprocess is replaced here by a recording stub; the end-to-end check (a wheel
built by pip, installed elsewhere, whose first run compiles nothing) is marked slow."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from conftest import COUNT_COMPILES, PAPER, ROOT, short_paper

from hqp_compare.install.precompile import kernel_jobs, main
from hqp_compare.kernels import backend
from hqp_compare.runner.compile_ahead import families_ahead, kernel_family
from hqp_compare.scenario import load_scenario
from hqp_compare.strategies.registry import strategy_class

setuptools = pytest.importorskip("setuptools")
build_step = pytest.importorskip("hqp_compare.install.build_step")

#: A kernel module of its own, compiled through this package's ``jit`` (and so its cache key).
TOY = '''
from hqp_compare.kernels.backend import jit


@jit
def double(x):
    return 2.0 * x
'''

#: One process: call ``toy.double`` and print which functions numba compiled (not loaded).
CALL = COUNT_COMPILES + """
import json
import toy
print(json.dumps({"value": toy.double(1.5), "compiled": compiled, "file": toy.__file__}))
"""


def _call_toy(package: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}  # the in-tree cache
    env["PYTHONPATH"] = os.pathsep.join([str(package), str(ROOT)])
    out = subprocess.run([sys.executable, "-c", CALL], env=env, cwd=package, capture_output=True,
                         text=True, timeout=300, check=False)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.splitlines()[-1])


def test_a_kernel_cache_serves_its_package_copied_elsewhere(tmp_path):
    """What pip does to a built package: its files copied to another folder, with new time
    stamps. The copy loads the kernel compiled in the build folder; an edited source does not."""
    built = tmp_path / "build"
    built.mkdir()
    (built / "toy.py").write_text(TOY)
    first = _call_toy(built)
    assert first["compiled"] == ["double"] and first["value"] == 3.0
    assert list((built / "__pycache__").glob("toy.double-*.nbi"))  # beside the source

    installed = tmp_path / "site"
    shutil.copytree(built, installed, copy_function=shutil.copy)  # no time stamps kept
    copied = _call_toy(installed)
    assert Path(copied["file"]).parent == installed
    assert copied["compiled"] == [] and copied["value"] == 3.0

    (installed / "toy.py").write_text(TOY.replace("2.0 * x", "3.0 * x"))
    edited = _call_toy(installed)
    assert edited["compiled"] == ["double"] and edited["value"] == 4.5


def test_the_cache_key_holds_numpys_version(monkeypatch):
    """A package compiled against one numpy and run with another compiles again."""
    import numpy as np

    backend._package_fingerprint.cache_clear()
    before = backend._package_fingerprint()
    monkeypatch.setattr(np, "__version__", np.__version__ + ".other")
    backend._package_fingerprint.cache_clear()
    try:
        assert backend._package_fingerprint() != before
    finally:
        monkeypatch.undo()
        backend._package_fingerprint.cache_clear()
    assert backend._package_fingerprint() == before


def test_the_install_compiles_every_kernel_family_of_the_paper():
    paper = load_scenario(PAPER)
    families = {strategy_class(s.name).kernel_family for s in paper.strategies} - {None, ""}
    ahead = families_ahead(kernel_jobs(paper))
    assert [kernel_family(job) for job in ahead] == ["hqp", "projection", "sns", "weighted",
                                                     "hqp-daqp"]  # fmt: skip
    assert {kernel_family(job) for job in ahead} == families
    assert all(job.backend == "numba" and job.tags["priority_check"] == "on" for job in ahead)


def test_precompile_reports_each_family_and_fails_in_one_line(tmp_path, capsys):
    """On the session's warm cache the compile only loads the kernels."""
    assert main([str(short_paper(tmp_path))]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0].strip() for line in out[:-1]] == [
        "hqp", "projection", "sns", "weighted", "hqp-daqp"]  # fmt: skip
    assert out[-1].startswith("hqp-compare: kernels compiled in ")

    assert main([str(tmp_path / "missing.toml")]) == 1
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "kernels not compiled ahead" in err[0] and "missing.toml" in err[0]
    assert main([]) == 2 and "usage" in capsys.readouterr().err


def test_a_family_that_fails_is_named_with_its_reason(monkeypatch, capsys):
    from hqp_compare.install import precompile
    from hqp_compare.scenario.loader import StrategySpec

    job = kernel_jobs(load_scenario(PAPER))[0]
    broken = dataclasses.replace(job, spec=StrategySpec("clip", "clip", {"projection": "no"}))
    reason = precompile._timed_compile(broken)
    assert isinstance(reason, str) and "projection" in reason and "\n" not in reason
    assert isinstance(precompile._timed_compile(job), float)

    monkeypatch.setattr(precompile, "precompile", lambda scenario: {"hqp": 2.0, "sns": reason})
    assert main([str(PAPER)]) == 1
    captured = capsys.readouterr()
    assert captured.out.split() == ["hqp:", "2.0", "s"]
    assert captured.err.splitlines() == [
        f"hqp-compare: kernels of sns not compiled ahead: {reason}"]  # fmt: skip


class _Recorder:
    """Stands for ``subprocess.run``: records the call, answers with ``returncode``."""

    def __init__(self, returncode: int = 0) -> None:
        self.calls: list[dict] = []
        self.returncode = returncode

    def __call__(self, argv, env, cwd, check):
        self.calls.append({"argv": argv, "env": env, "cwd": Path(cwd)})
        return subprocess.CompletedProcess(argv, self.returncode)


def _step(monkeypatch, tmp_path: Path, editable: bool = False, returncode: int = 0):
    """The build step on a project at ``tmp_path`` with the paper scenario, setuptools' own
    ``build_py`` and the compile's subprocess replaced."""
    from setuptools.command.build_py import build_py
    from setuptools.dist import Distribution

    (tmp_path / "scenarios").mkdir(exist_ok=True)
    shutil.copy(PAPER, tmp_path / "scenarios" / "paper.toml")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(build_py, "run", lambda self: None)
    recorder = _Recorder(returncode)
    monkeypatch.setattr(build_step.subprocess, "run", recorder)
    step = build_step.BuildPyWithKernels(Distribution())
    step.initialize_options()
    step.build_lib = str(tmp_path / "build" / "lib")
    step.editable_mode = editable
    return step, recorder


def test_the_build_step_compiles_the_built_package(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "elsewhere"))
    monkeypatch.setenv("HQP_COMPARE_BACKEND", "numpy")
    monkeypatch.setenv("PYTHONPATH", "/build/env/site")
    step, recorder = _step(monkeypatch, tmp_path)
    step.run()
    (call,) = recorder.calls
    assert call["argv"] == [sys.executable, "-m", "hqp_compare.install.precompile",
                            str(tmp_path / "scenarios" / "paper.toml")]  # fmt: skip
    assert call["cwd"] == tmp_path / "build" / "lib"
    # the in-tree cache (not the installer's own folder) of the numba kernels of the built copy
    assert "NUMBA_CACHE_DIR" not in call["env"] and "HQP_COMPARE_BACKEND" not in call["env"]
    assert call["env"]["PYTHONPATH"].split(os.pathsep) == [str(tmp_path / "build" / "lib"),
                                                           "/build/env/site"]  # fmt: skip
    assert "compiling kernels into the package" in capsys.readouterr().out


def test_the_build_step_of_an_editable_install_compiles_the_sources(monkeypatch, tmp_path):
    step, recorder = _step(monkeypatch, tmp_path, editable=True)
    step.run()
    assert recorder.calls[0]["cwd"] == tmp_path
    assert recorder.calls[0]["env"]["PYTHONPATH"].split(os.pathsep)[0] == str(tmp_path)


def test_the_build_step_never_fails_the_build(monkeypatch, tmp_path, capsys):
    step, recorder = _step(monkeypatch, tmp_path, returncode=1)
    step.run()  # no exception: the package installs without the cache
    assert len(recorder.calls) == 1
    assert "the first run will compile the kernels instead" in capsys.readouterr().out

    (tmp_path / "scenarios" / "paper.toml").unlink()  # an archive without the scenarios
    step.run()
    assert len(recorder.calls) == 1


def test_the_build_step_is_skipped_on_request(monkeypatch, tmp_path):
    monkeypatch.setenv(build_step.SWITCH, "0")
    step, recorder = _step(monkeypatch, tmp_path)
    step.run()
    assert recorder.calls == []


@pytest.mark.slow
def test_a_built_wheel_runs_the_paper_without_compiling(tmp_path):
    """pip builds the wheel (compiling the kernels), installs it into another folder, and the
    paper case's strategies run there in a fresh process without compiling anything."""
    wheels, site = tmp_path / "wheels", tmp_path / "site"
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check"]
    subprocess.run([*pip, "wheel", "--no-deps", "-w", str(wheels), str(ROOT)], env=env,
                   check=True, timeout=1200, capture_output=True)  # fmt: skip
    (wheel,) = wheels.glob("hqp_compare-*.whl")
    subprocess.run([*pip, "install", "--no-deps", "--target", str(site), str(wheel)], env=env,
                   check=True, timeout=600, capture_output=True)  # fmt: skip
    assert list((site / "hqp_compare" / "kernels" / "__pycache__").glob("*.nbi"))
    code = COUNT_COMPILES + textwrap.dedent(f"""
        import dataclasses
        from pathlib import Path
        import hqp_compare
        from hqp_compare.scenario import load_scenario
        from hqp_compare.simulation import simulate

        assert Path(hqp_compare.__file__).parent == Path({str(site / "hqp_compare")!r})
        paper = load_scenario({str(PAPER)!r})
        short = dataclasses.replace(paper.cases[0], horizon=0.2)
        for spec in paper.strategies:
            simulate(short, spec.build(), spec.label, twin=spec.build)
        assert compiled == [], compiled
    """)
    subprocess.run([sys.executable, "-c", code], check=True, cwd=tmp_path, timeout=600,
                   env={**env, "PYTHONPATH": str(site)})  # fmt: skip
