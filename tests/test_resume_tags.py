"""What a resume trusts: a saved run stands for a job only if it finished, was computed with
the same strategy spec and kernel backend (the tags of its record), has its trace when traces
are kept, and the folder's package versions are today's; the manifest says whether the last
run into the folder finished."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from conftest import ROOT, short_paper
from suite_helpers import PROBE, strategies_toml, write_suite

import hqp_compare as hc
from hqp_compare.cli import main
from hqp_compare.kernels.backend import use_backend
from hqp_compare.provenance.versions import core_digest
from hqp_compare.runner import run_scenario
from hqp_compare.scenario import load_scenario
from hqp_compare.storage import ResultStore


def _cli(*args: object) -> int:
    """``hqp-compare ARGS``; ``run`` without the figures (this module checks records)."""
    extra = ["--no-figures"] if args[:1] == ("run",) else []
    return main([str(a) for a in args] + extra)


def _records(out: Path) -> list[dict]:
    return ResultStore(out).records()[0]


def _alpha_final_errors(out: Path) -> list[float]:
    tasks = pd.read_csv(out / "tasks.csv")
    return tasks[tasks["strategy"] == "alpha"].sort_values(["case", "task"])["iae"].tolist()


def test_a_strategy_added_with_other_parameters_is_run_again(tmp_path, capsys):
    path = write_suite(tmp_path / "tiny.toml", count=2, strategies=strategies_toml(
        ("clip", "clip", {})))  # fmt: skip
    out, fresh = tmp_path / "out", tmp_path / "fresh"
    base = ("run", path, "--jobs", 1, "--no-progress", "--strategy")
    assert _cli(*base, "alpha damping=0.05", "--out", out) == 0
    assert _cli(*base, "alpha damping=0.05", "--out", out) == 0
    assert "0 run(s) done, 4 already saved" in capsys.readouterr().out
    assert _cli(*base, "alpha damping=0.5", "--out", out) == 0
    assert "2 run(s) done, 2 already saved" in capsys.readouterr().out  # alpha's, not clip's
    assert _cli(*base, "alpha damping=0.5", "--out", fresh) == 0
    assert _alpha_final_errors(out) == _alpha_final_errors(fresh)
    tags = {(r["strategy"], r["spec"]) for r in _records(out)}
    assert len(tags) == 2 and all(len(spec) == 16 for _, spec in tags)


def test_a_failed_run_is_run_again_by_a_resume(tmp_path, capsys):
    scenario = load_scenario(write_suite(tmp_path / "tiny.toml", count=4))
    from suite_helpers import fingerprint

    trigger = tmp_path / "trigger"
    params = {"log": str(tmp_path / "log"), "fail_q0_sum": fingerprint(scenario.cases[3].q0),
              "mode": "raise", "trigger": str(trigger)}  # fmt: skip
    path = write_suite(tmp_path / "tiny.toml", count=4, strategies=strategies_toml(
        ("clip", "clip", {}), (PROBE, "probe", params)))  # fmt: skip
    out = tmp_path / "out"
    trigger.touch()
    assert run_scenario(load_scenario(path), out, jobs=1, progress=False).failed == 1
    again = run_scenario(load_scenario(path), out, jobs=1, progress=False)
    assert (again.done, again.failed) == (1, 1)  # tried again, failed again: counted again
    trigger.unlink()
    last = run_scenario(load_scenario(path), out, jobs=1, progress=False)
    assert (last.done, last.failed, last.skipped) == (1, 0, 7)
    assert {r["run"]["status"] for r in _records(out)} == {"ok"}


def test_runs_saved_without_traces_are_run_again_when_traces_are_kept(tmp_path, capsys):
    scenario, out = short_paper(tmp_path), tmp_path / "out"
    picked = ("--strategies", "alpha,clip", "--jobs", 1, "--no-progress", "--out", out)
    assert _cli("run", scenario, *picked, "--no-traces") == 0
    capsys.readouterr()
    assert _cli("run", scenario, *picked) == 0  # a single case keeps traces by default
    assert "2 run(s) done, 0 already saved" in capsys.readouterr().out
    traces = pd.read_parquet(out / "traces.parquet")
    assert set(traces["strategy"]) == {"alpha", "clip"}
    assert _cli("run", scenario, *picked) == 0
    assert "0 run(s) done, 2 already saved" in capsys.readouterr().out


BACKEND_PROBE = """
import os

from hqp_compare import Strategy, get_strategy
from hqp_compare.kernels.backend import get_backend


class BackendProbe(Strategy):
    name = "probe"

    def __init__(self, log):  # clip, after writing down its process and backend
        self.log, self.inner = log, get_strategy("clip")
        with open(log, "a") as f:
            f.write(f"{os.getpid()} {get_backend()}\\n")

    def params(self):
        return {"log": self.log}

    def solve(self, problem):
        return self.inner.solve(problem)
"""


def test_the_kernel_backend_is_the_callers_and_part_of_a_runs_identity(tmp_path):
    (tmp_path / "probe.py").write_text(BACKEND_PROBE)
    log = tmp_path / "backend.log"
    path = write_suite(tmp_path / "tiny.toml", count=2, strategies=strategies_toml(
        ("alpha", "alpha", {}), (f"{tmp_path / 'probe.py'}:BackendProbe", "probe",
                                 {"log": str(log)})))  # fmt: skip
    out = tmp_path / "out"
    log.write_text("")
    with use_backend("numpy"):  # the workers follow this process, not their own default
        first = run_scenario(load_scenario(path), out, jobs=1, progress=False)
    assert first.done == 4 and {r["backend"] for r in _records(out)} == {"numpy"}
    seen = [line.split() for line in log.read_text().splitlines()]
    in_workers = {backend for pid, backend in seen if int(pid) != os.getpid()}
    assert in_workers == {"numpy"}  # the workers' runs, the compile stage's included
    with use_backend("numpy"):
        assert run_scenario(load_scenario(path), out, jobs=1, progress=False).done == 0
    with use_backend("numba"):
        assert run_scenario(load_scenario(path), out, jobs=1, progress=False).done == 4
    assert {r["backend"] for r in _records(out)} == {"numba"}


def test_runs_of_other_package_versions_are_run_again(tmp_path, capsys):
    scenario, out = short_paper(tmp_path), tmp_path / "out"
    args = ("run", scenario, "--strategies", "alpha,clip", "--jobs", 1, "--no-progress", "--out",
            out)  # fmt: skip
    assert _cli(*args) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert {"numba", "pin", "example-robot-data", "dask"} <= set(manifest["versions"])
    assert manifest["settings"]["backend"] in ("numba", "numpy")
    assert manifest["settings"]["run_timeout"] is None and manifest["complete"] is True
    path = out / "runs" / "paper" / "clip.json"
    record = json.loads(path.read_text())
    assert record["versions"] == core_digest()
    path.write_text(json.dumps({**record, "versions": "0" * 16}))  # as if numpy were older
    capsys.readouterr()
    assert _cli(*args) == 0
    assert "1 run(s) done, 1 already saved" in capsys.readouterr().out
    assert json.loads(path.read_text())["versions"] == core_digest()


def test_the_memory_store_resumes_by_the_same_rules():
    from hqp_compare.storage.memory_store import MemoryStore

    store = MemoryStore()
    tags = {"spec": "a" * 16, "backend": "numba", "versions": "b" * 16}
    store.save({"case": "c", "strategy": "s", "run": {"status": "ok"}, "tasks": [], **tags})
    assert store.is_done("c", "s", None, tags)
    assert not store.is_done("c", "s", None, {**tags, "backend": "numpy"})
    assert not store.is_done("c", "s", None, tags, trace=True)  # no trace saved
    store.save({"case": "c", "strategy": "f", "run": {"status": "failed"}, "tasks": [], **tags})
    assert not store.is_done("c", "f", None, tags)


def test_an_interrupted_run_leaves_its_folder_marked_incomplete(tmp_path, capsys, monkeypatch):
    scenario, out = short_paper(tmp_path), tmp_path / "out"
    args = ("run", scenario, "--strategies", "alpha,clip,uniform", "--jobs", 1, "--no-progress",
            "--out", out)  # fmt: skip
    saved = []
    original = ResultStore.save

    def save_two_then_interrupt(self, record):
        if len(saved) == 2:
            raise KeyboardInterrupt
        saved.append(record)
        original(self, record)

    monkeypatch.setattr(ResultStore, "save", save_two_then_interrupt)
    assert _cli(*args) == 130
    monkeypatch.setattr(ResultStore, "save", original)
    assert json.loads((out / "manifest.json").read_text())["complete"] is False
    capsys.readouterr()
    assert _cli("report", out, "--no-figures") == 0
    err = capsys.readouterr().err
    assert "warning: the last run into this folder stopped before its end" in err
    assert "**incomplete**" in (out / "report.md").read_text()
    loaded = hc.load(out)
    assert not loaded.complete and "incomplete" in repr(loaded) and len(loaded.runs) == 2
    narrower = [a if a != "alpha,clip,uniform" else "alpha" for a in args]
    assert _cli(*narrower) == 0  # a selection that finishes leaves the rest unfinished
    assert json.loads((out / "manifest.json").read_text())["complete"] is False
    assert _cli(*args) == 0
    assert json.loads((out / "manifest.json").read_text())["complete"] is True
    assert hc.load(out).complete and "**incomplete**" not in (out / "report.md").read_text()


# -- processes ------------------------------------------------------------------------------


def _children(pid: int) -> list[int]:
    """The pids of the live (non-zombie) child processes of ``pid``, from /proc."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out.append(int(stat.parent.name))
    return out


def _alive(pids: list[int]) -> list[int]:
    alive = []
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            alive.append(pid)
    return alive


def _wait_for(condition, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


needs_proc = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")


@needs_proc
@pytest.mark.parametrize(("started", "pools", "forked_child"), [
    (True, 1, False), (False, 1, False),  # spawned workers (a process's first pool)
    (True, 2, False), (False, 2, False),  # workers forked from the fork server
    (True, 1, True), (True, 2, True),  # a fork()ed child of the parent holds its pipes' ends
])  # fmt: skip
def test_workers_exit_when_their_parent_is_killed(tmp_path, started, pools, forked_child):
    """Killed after its workers started, or at once, while they still start; also while a
    ``fork()``ed child of the parent lives on, holding the ends of the pipes the workers'
    sentinels wait on (only the parent's pid tells them)."""
    script = ("import os, time\n"
              "from hqp_compare.runner import process_pool\n"
              f"for _ in range({pools - 1}):\n"
              "    process_pool._Pool(1).stop()\n"
              "pool = process_pool._Pool(2)\n"
              f"{'pool.started()' if started else 'pass'}\n"
              "workers = [p.pid for p in pool.executor._processes.values()]\n"
              f"child = os.fork() if {forked_child} else -1\n"
              "if child == 0:\n"
              "    time.sleep(600)\n"
              "    os._exit(0)\n"
              "print(child, *workers, flush=True)\n"
              "time.sleep(600)\n")  # fmt: skip
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True,
                              cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})  # fmt: skip
    child = -1
    try:
        assert parent.stdout is not None
        child, *workers = (int(pid) for pid in parent.stdout.readline().split())
        assert len(workers) == 2 and (child > 0) == forked_child
        parent.kill()
        parent.wait()
        _wait_for(lambda: not _alive(workers), timeout=10.0)
    finally:
        parent.kill()
        if child > 0:
            with contextlib.suppress(ProcessLookupError):
                os.kill(child, signal.SIGKILL)


def _send_part_of_a_result(marker: str) -> None:
    """In a worker: write the first bytes of a 1 MB result into the pool's result pipe, as a
    worker stopped while it sends a trace leaves them, touch ``marker``, then wait."""
    frame = sys._getframe()
    while frame is not None and "result_queue" not in frame.f_locals:
        frame = frame.f_back  # the executor's worker loop, which holds the result queue
    if frame is not None:
        frame.f_locals["result_queue"]._writer._send(struct.pack("!i", 2**20) + bytes(1000))
        Path(marker).write_text("sent")
    time.sleep(600)


def test_a_pool_stopped_while_a_worker_sends_a_result_lets_its_process_exit(tmp_path):
    """The executor's thread reading the cut message must end, or the interpreter's exit waits
    for it forever (a SIGTERM'd run printed its last line and hung)."""
    marker = tmp_path / "sent"
    script = ("import sys, time\n"
              "from pathlib import Path\n"
              "from hqp_compare.runner import process_pool\n"
              "from test_resume_tags import _send_part_of_a_result\n"
              "pool = process_pool._Pool(1)\n"
              "pool.started()\n"
              f"pool.executor.submit(_send_part_of_a_result, {str(marker)!r})\n"
              "deadline = time.monotonic() + 60\n"
              f"while not Path({str(marker)!r}).exists() and time.monotonic() < deadline:\n"
              "    time.sleep(0.02)\n"
              "pool.stop()\n"
              "print('stopped', flush=True)\n")  # fmt: skip
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "tests")])}
    child = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)  # fmt: skip
    try:
        out, err = child.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        child.kill()
        out, err = child.communicate()
        pytest.fail(f"the process did not exit after stopping its pool: {out!r} {err[-500:]!r}")
    if not marker.exists():
        pytest.skip("this Python's executor keeps its result queue elsewhere")
    assert child.returncode == 0 and out == "stopped\n", err


def test_a_stopped_pool_has_closed_its_executor_before_stop_returns(monkeypatch):
    """The executor's thread has ended, its wake-up pipe closed, when ``stop`` returns, also
    when it is slow to wind up (1 s here, as on a loaded machine): were it still closing that
    pipe as the interpreter exits, whose exit writes to it, Python 3.11 printed ``OSError:
    [Errno 9] Bad file descriptor`` after a command's one-line error."""
    from concurrent.futures import process as executor_module

    from hqp_compare.runner import process_pool

    wind_up = executor_module._ExecutorManagerThread.join_executor_internals

    def slow(self):
        time.sleep(1.0)
        wind_up(self)

    monkeypatch.setattr(executor_module._ExecutorManagerThread, "join_executor_internals", slow)
    pool = process_pool._Pool(2)
    pool.started()
    thread = pool.executor._executor_manager_thread
    assert thread is not None and thread.is_alive()
    pool.stop()
    assert not thread.is_alive()


@needs_proc
def test_sigterm_stops_a_run_like_ctrl_c_and_it_resumes(tmp_path):
    scenario, out = short_paper(tmp_path, horizon=20.0), tmp_path / "out"  # runs of seconds
    command = [sys.executable, "-m", "hqp_compare", "run", str(scenario), "--out", str(out),
               "--jobs", "2", "--no-progress", "--no-figures", "--strategies",
               "alpha,clip,uniform,sns"]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cli = subprocess.Popen(command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL,
                           text=True, cwd=ROOT, env=env)  # fmt: skip
    try:
        _wait_for(lambda: list((out / "runs").glob("*/*.json")) or cli.poll() is not None)
        workers = _children(cli.pid)
        cli.send_signal(signal.SIGTERM)
        _, err = cli.communicate(timeout=60)
    finally:
        cli.kill()
    assert cli.returncode == 143 and "terminated; finished results are kept" in err
    _wait_for(lambda: not _alive(workers), timeout=10.0)
    assert json.loads((out / "manifest.json").read_text())["complete"] is False
    saved = len(list((out / "runs").glob("*/*.json")))
    assert 0 < saved < 4
    done = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, env=env)
    assert done.returncode == 0, done.stderr
    assert f"{4 - saved} run(s) done, {saved} already saved" in done.stdout


def test_the_commit_is_dirty_only_for_changes_of_the_code_that_wrote_the_results(tmp_path):
    from hqp_compare.reporting.manifest import git_commit

    def git(*args: str) -> None:
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    (tmp_path / "pkg").mkdir()
    (tmp_path / "results").mkdir()
    (tmp_path / "pkg" / "code.py").write_text("x = 1\n")
    (tmp_path / "results" / "tasks.csv").write_text("a\n")
    git("init", "-q")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "first")
    head = git_commit(tmp_path / "pkg")
    assert head is not None and len(head) == 40
    (tmp_path / "results" / "tasks.csv").write_text("b\n")  # results regenerated
    assert git_commit(tmp_path / "pkg") == head
    (tmp_path / "pkg" / "code.py").write_text("x = 2\n")  # the code changed
    assert git_commit(tmp_path / "pkg") == head + "-dirty"
    assert git_commit(tmp_path.parent / "nowhere") is None


def test_an_inline_strategy_is_resumed_only_with_the_same_code_and_state(tmp_path):
    from hqp_compare import StepResult, Strategy, get_strategy
    from hqp_compare.api.strategies import inline_identity

    class Scaled(Strategy):
        """clip, scaled by ``k`` (left out of ``params()`` on purpose)."""

        name = "scaled"

        def __init__(self, k: float = 1.0) -> None:
            self.k = k
            self.inner = get_strategy("clip")

        def solve(self, problem):
            return StepResult(qdot=self.k * self.inner.solve(problem).qdot)

    assert inline_identity(Scaled(0.5)) == inline_identity(Scaled(0.5))  # stable
    assert inline_identity(Scaled(0.5)) != inline_identity(Scaled(0.25))
    source = ("import logging\nimport threading\n\nimport numpy as np\n\n"
              "from hqp_compare import Strategy\n\nrng = np.random.default_rng()\n"
              "log = logging.getLogger('notebook')\nlock = threading.Lock()\n\n\n"
              "def scaled(x):\n    return SCALE * x\n\n\nclass Global(Strategy):\n"
              "    name = 'global'\n\n    def solve(self, problem):\n"
              "        with lock:\n            log.debug(rng.random())\n"
              "        return helper(scaled(K * problem))\n")  # fmt: skip

    def made_with(k: float, helper: object, scale: float = 1.0) -> str:  # a notebook's class
        namespace = {"K": k, "SCALE": scale, "helper": helper, "__name__": "notebook"}
        exec(source, namespace)
        return inline_identity(namespace["Global"])

    # stable: a generator, a logger and a lock have no content to hash and are left out
    assert made_with(0.5, abs) == made_with(0.5, abs)
    assert made_with(0.5, abs) != made_with(0.05, abs)  # a module-level value it reads
    assert made_with(0.5, abs) != made_with(0.5, abs, scale=2.0)  # read by a function it calls
    assert made_with(0.5, abs) != made_with(0.5, lambda x: x)  # a function it calls
    scenario, out = short_paper(tmp_path), tmp_path / "out"
    first = hc.run(scenario, strategies=["alpha", Scaled(0.5)], out=out, jobs=1, progress=False)
    again = hc.run(scenario, strategies=["alpha", Scaled(0.5)], out=out, jobs=1, progress=False)
    other = hc.run(scenario, strategies=["alpha", Scaled(0.25)], out=out, jobs=1, progress=False)
    assert (first.run_record.done, again.run_record.done, other.run_record.done) == (2, 0, 1)


def test_an_edited_plugin_file_is_run_again(tmp_path, capsys):
    plugin = tmp_path / "wrapped.py"
    plugin.write_text(BACKEND_PROBE)
    scenario, out = short_paper(tmp_path), tmp_path / "out"
    log = tmp_path / "log"
    args = ("run", scenario, "--strategies", "alpha", "--strategy",
            f"{plugin}:BackendProbe log={log}", "--jobs", 1, "--no-progress", "--out", out)
    assert _cli(*args) == 0 and _cli(*args) == 0
    assert "0 run(s) done, 2 already saved" in capsys.readouterr().out
    plugin.write_text(BACKEND_PROBE + "\n# edited\n")
    assert _cli(*args) == 0
    assert "1 run(s) done, 1 already saved" in capsys.readouterr().out


def test_an_edited_installed_plugin_module_is_run_again(tmp_path, capsys, monkeypatch):
    """A ``module:Class`` found on ``sys.path`` (as an installed plugin's is): the module's
    file is part of the spec's identity; a built-in's is not (its version covers it)."""
    from hqp_compare.scenario.loader import _code_digest

    (tmp_path / "probe_plugin.py").write_text(BACKEND_PROBE)
    monkeypatch.syspath_prepend(str(tmp_path))
    scenario, out = short_paper(tmp_path), tmp_path / "out"
    args = ("run", scenario, "--strategies", "alpha", "--strategy",
            f"probe_plugin:BackendProbe log={tmp_path / 'log'}", "--jobs", 1, "--no-progress",
            "--out", out)  # fmt: skip
    assert _cli(*args) == 0 and _cli(*args) == 0
    assert "0 run(s) done, 2 already saved" in capsys.readouterr().out
    (tmp_path / "probe_plugin.py").write_text(BACKEND_PROBE + "\n# edited\n")
    assert _cli(*args) == 0
    assert "1 run(s) done, 1 already saved" in capsys.readouterr().out
    assert _code_digest("alpha") is None and _code_digest("no-such-strategy") is None


def test_completeness_follows_the_runs_begun_not_the_last_selection(tmp_path, capsys,
                                                                     monkeypatch):  # fmt: skip
    scenario, out = short_paper(tmp_path), tmp_path / "out"
    base = ("run", scenario, "--jobs", 1, "--no-progress", "--out", out)
    original = ResultStore.save
    saved: list[dict] = []

    def save_one_then_interrupt(self, record):
        if saved:
            raise KeyboardInterrupt
        saved.append(record)
        original(self, record)

    def complete() -> bool:
        return json.loads((out / "manifest.json").read_text())["complete"]

    monkeypatch.setattr(ResultStore, "save", save_one_then_interrupt)
    assert _cli(*base, "--strategies", "alpha", "--strategy", "alpha damping=0.5") == 130
    monkeypatch.setattr(ResultStore, "save", original)
    assert _cli(*base) == 0  # every strategy of the file, but not the one added then
    assert not complete()
    assert _cli(*base, "--strategies", "nosuch") == 2  # refused before anything is marked
    assert not complete()
    assert _cli(*base, "--strategies", "alpha", "--strategy", "alpha damping=0.5") == 0
    assert complete()
    assert _cli(*base, "--strategies", "nosuch") == 2
    assert complete()
