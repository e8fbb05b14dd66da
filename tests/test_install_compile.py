"""The kernels compiled at install time (hqp_compare/install/): the build step, the compile it
runs, and the cache it leaves, which must serve the installed package wherever it is copied.

The build step's subprocess is replaced here by a recording stub; the end-to-end check (a wheel
built by pip, installed elsewhere, whose first run compiles nothing) is marked slow."""

from __future__ import annotations

import dataclasses
import importlib
import json
import os
import shutil
import subprocess
import sys
import textwrap
import time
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


@pytest.mark.parametrize("module", ["numpy", "llvmlite"])
def test_the_cache_key_holds_the_versions_numba_leaves_out(monkeypatch, module):
    """A package compiled against one numpy (or llvmlite) and run with another compiles again."""
    library = importlib.import_module(module)
    backend._package_fingerprint.cache_clear()
    before = backend._package_fingerprint()
    monkeypatch.setattr(library, "__version__", library.__version__ + ".other")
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


def _step(monkeypatch, tmp_path: Path, editable: bool = False, status: int = 0):
    """The build step on a project at ``tmp_path`` with the paper scenario, its ``build_lib``
    relative (as setuptools gives it), setuptools' own ``build_py`` and the compile replaced
    by stubs that record what ran, in order, in the returned list."""
    from setuptools.command.build_py import build_py
    from setuptools.dist import Distribution

    (tmp_path / "scenarios").mkdir(exist_ok=True)
    shutil.copy(PAPER, tmp_path / "scenarios" / "paper.toml")
    monkeypatch.chdir(tmp_path)
    ran: list = []
    monkeypatch.setattr(build_py, "run", lambda self: ran.append("build_py"))

    def compile_stub(scenario: Path, package: Path) -> int:
        ran.append(("compile", scenario, package))
        return status

    monkeypatch.setattr(build_step, "run_compile", compile_stub)
    step = build_step.BuildPyWithKernels(Distribution())
    step.initialize_options()
    step.build_lib = str(Path("build") / "lib")
    step.editable_mode = editable
    return step, ran


def test_the_build_step_compiles_the_built_package(monkeypatch, tmp_path, capsys):
    step, ran = _step(monkeypatch, tmp_path)
    stale = tmp_path / "build" / "lib" / "hqp_compare" / "kernels" / "__pycache__"
    stale.mkdir(parents=True)
    for name in ("gone-12.py311.nbi", "gone-12.py311.1.nbc", "backend.cpython-311.pyc"):
        (stale / name).write_text("")
    step.run()
    assert ran == ["build_py", ("compile", tmp_path / "scenarios" / "paper.toml",
                                tmp_path / "build" / "lib")]  # fmt: skip
    assert sorted(p.name for p in stale.iterdir()) == ["backend.cpython-311.pyc"]
    assert "compiling kernels into the package" in capsys.readouterr().out


def test_the_build_step_of_an_editable_install_compiles_the_sources(monkeypatch, tmp_path):
    step, ran = _step(monkeypatch, tmp_path, editable=True)
    step.run()
    assert ran[1][2] == tmp_path


def test_the_compile_sees_no_numba_setting_of_the_installer(monkeypatch, tmp_path):
    for name in ("NUMBA_CACHE_DIR", "NUMBA_OPT", "NUMBA_DISABLE_JIT", "NUMBA_CPU_NAME",
                 "HQP_COMPARE_BACKEND"):  # fmt: skip
        monkeypatch.setenv(name, "set by the installer")
    monkeypatch.setenv("PYTHONPATH", "/build/env/site")
    env = build_step.compile_environment(tmp_path)
    assert not [k for k in env if k.startswith("NUMBA_") or k == "HQP_COMPARE_BACKEND"]
    assert env["PYTHONPATH"].split(os.pathsep) == [str(tmp_path), "/build/env/site"]
    assert env["PYTHONDONTWRITEBYTECODE"] == "1" and env["PATH"] == os.environ["PATH"]


def test_the_build_step_never_fails_the_build(monkeypatch, tmp_path, capsys):
    step, ran = _step(monkeypatch, tmp_path, status=1)
    step.run()  # no exception: the package installs without the cache
    assert len(ran) == 2
    assert "the first run will compile the kernels instead" in capsys.readouterr().out

    (tmp_path / "scenarios" / "paper.toml").unlink()  # an archive without the scenarios
    step.run()
    assert ran[2:] == ["build_py"]
    assert "kernels not compiled ahead" in capsys.readouterr().out


def test_the_build_step_is_skipped_on_request(monkeypatch, tmp_path):
    monkeypatch.setenv(build_step.SWITCH, "0")
    step, ran = _step(monkeypatch, tmp_path)
    step.run()
    assert ran == ["build_py"]


#: A stand-in for the compile: it starts a worker that writes its pid, and both sleep.
HANGING = """
import subprocess, sys, time
worker = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
open(sys.argv[1] + ".pid", "w").write(str(worker.pid))
time.sleep(120)
"""


@pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="reads /proc (Linux)")
def test_a_compile_over_its_time_is_stopped_with_its_workers(monkeypatch, tmp_path, capsys):
    install = tmp_path / "hqp_compare" / "install"
    install.mkdir(parents=True)
    (tmp_path / "hqp_compare" / "__init__.py").write_text("")
    (install / "__init__.py").write_text("")
    (install / "precompile.py").write_text(HANGING)
    monkeypatch.setattr(build_step, "TIMEOUT", 3.0)
    scenario = tmp_path / "paper.toml"
    assert build_step.run_compile(scenario, tmp_path) == -1
    assert "was stopped" in capsys.readouterr().out
    worker = int((tmp_path / "paper.toml.pid").read_text())
    for _ in range(100):  # its parent, killed, no longer reaps it: gone or a zombie
        try:
            state = Path(f"/proc/{worker}/stat").read_text().split(")")[-1].split()[0]
        except FileNotFoundError:
            break
        if state == "Z":
            break
        time.sleep(0.05)
    else:
        raise AssertionError(f"the compile's worker {worker} still runs")


def test_setuptools_loads_the_build_step_without_the_package():
    """setuptools loads the cmdclass by its file: it must import nothing of the package."""
    code = textwrap.dedent(f"""
        import sys
        from setuptools.config.expand import cmdclass
        found = cmdclass({{"build_py": "hqp_compare.install.build_step.BuildPyWithKernels"}},
                         root_dir={str(ROOT)!r})
        assert found["build_py"].__name__ == "BuildPyWithKernels"
        loaded = [m for m in sys.modules if m.split(".")[0] == "hqp_compare"]
        assert loaded == ["hqp_compare.install.build_step"], loaded
    """)
    subprocess.run([sys.executable, "-I", "-c", code], check=True, cwd=ROOT, timeout=120)


@pytest.mark.slow
def test_a_built_wheel_runs_the_paper_without_compiling(tmp_path):
    """pip builds a wheel of a clean copy of the project (compiling the kernels), installs it
    into another folder, and the paper case's strategies run there in a fresh process without
    compiling anything."""
    project, wheels, site = tmp_path / "project", tmp_path / "wheels", tmp_path / "site"
    shutil.copytree(ROOT, project, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "*.egg-info", "__pycache__", "out", "results"))  # fmt: skip
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check"]
    argv = [*pip, "wheel", "-v", "--no-deps", "-w", str(wheels), str(project)]
    built = subprocess.run(argv, env=env, timeout=1200, capture_output=True, text=True,
                           check=True)  # fmt: skip
    assert "hqp-compare: kernels compiled in" in built.stdout + built.stderr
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


#: One process: save signature ``argv[1]`` of one function into the cache folder ``argv[2]``
#: through numba's index, its read of the index slowed by 0.5 s (so that two processes started
#: together both read it before either writes, unless the save is locked); ``argv[3]`` ``lock``:
#: with :mod:`hqp_compare.kernels.cache_lock`.
SAVE = """
import sys, time
from numba.core import caching
from hqp_compare.kernels import cache_lock

if sys.argv[3] == "lock":
    assert cache_lock.install()
load_index = caching.IndexDataCacheFile._load_index

def slow_load_index(self):
    overloads = load_index(self)
    time.sleep(0.5)
    return overloads

caching.IndexDataCacheFile._load_index = slow_load_index
cache_file = caching.IndexDataCacheFile(sys.argv[2], "toy.double-1.py311", "stamp")
cache_file.save(("signature", sys.argv[1]), ("machine code of", sys.argv[1]))
"""


def test_two_processes_saving_one_function_keep_both_signatures(tmp_path):
    """Each signature's index entry names a data file that holds its own code."""
    from numba.core import caching

    folder = tmp_path / "__pycache__"
    folder.mkdir()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    saves = [subprocess.Popen([sys.executable, "-c", SAVE, name, str(folder), "lock"], env=env)
             for name in ("A", "B")]  # fmt: skip
    assert [p.wait(timeout=120) for p in saves] == [0, 0]
    cache_file = caching.IndexDataCacheFile(str(folder), "toy.double-1.py311", "stamp")
    for name in ("A", "B"):
        assert cache_file.load(("signature", name)) == ("machine code of", name)


def test_a_lock_file_it_may_not_open_leaves_the_save_unlocked(monkeypatch, tmp_path):
    from hqp_compare.kernels import cache_lock

    def refused(*args, **kwargs):
        raise PermissionError("another user's lock file")

    ran = []
    monkeypatch.setattr(cache_lock, "open", refused, raising=False)
    with cache_lock.folder_lock(str(tmp_path)):
        ran.append("saved")
    assert ran == ["saved"]
