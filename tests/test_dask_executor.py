"""The Dask executor: the local executor's tables, resumable, lost workers and stalled runs
handled, Ctrl-C keeps what is saved; the CLI's --executor/--scheduler; one line without Dask.

One local cluster serves the module, run by a process of its own (:data:`CLUSTER`); the tests
reach it by its address (``--scheduler``). It sets ``allowed-failures`` to 1, so a run that
kills its worker is tried 2 + 2 times, and keeps its nannies as the executor's own cluster does
(:data:`~hqp_compare.runner.dask_executor.KEEP_NANNIES`): with Dask's default a nanny was closed
now and then, 15 s after a crash of an earlier test, and its worker with it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator

import dask
import pandas as pd
import pytest
from conftest import ROOT
from distributed import Client
from suite_helpers import PROBE, fingerprint, log_lines, strategies_toml, write_suite, write_sweep

from hqp_compare.cli import main
from hqp_compare.kernels.warm_up import warm_up
from hqp_compare.runner import run_scenario
from hqp_compare.scenario import load_scenario
from hqp_compare.schema import TIMING_COLUMNS
from hqp_compare.storage import ResultStore

ALLOWED_FAILURES = 1


#: The module's cluster, run by a process of its own: its nannies write their workers'
#: pre-spawn variables (``OMP_NUM_THREADS=1``, ``PYTHONHASHSEED``, ...) into the environment of
#: the process that runs them, which in this one would make every later local pool spawn
#: instead of forking from the fork server. It prints its address and runs until its standard
#: input closes.
CLUSTER = f"""
import sys
import dask
import distributed
from hqp_compare.runner.dask_executor import KEEP_NANNIES
dask.config.set(KEEP_NANNIES)
dask.config.set({{"distributed.scheduler.allowed-failures": {ALLOWED_FAILURES}}})
cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
print(cluster.scheduler_address, flush=True)
sys.stdin.read()
cluster.close()
"""


@pytest.fixture(scope="module")
def cluster() -> Iterator[str]:
    """The scheduler's address of the module's cluster (see :data:`CLUSTER`)."""
    process = subprocess.Popen([sys.executable, "-c", CLUSTER], stdin=subprocess.PIPE,
                               stdout=subprocess.PIPE, text=True, cwd=ROOT)  # fmt: skip
    try:
        address = process.stdout.readline().strip()
        assert address.startswith("tcp://"), "the module's cluster did not start"
        yield address
    finally:
        process.stdin.close()
        try:
            process.wait(60)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


@pytest.fixture
def address(cluster) -> str:
    """The scheduler's address, with both workers up (a test may have restarted one)."""
    return _two_workers(cluster)


def _two_workers(address: str) -> str:
    """Wait for both workers of the cluster at ``address`` (their nannies bring killed ones
    back); ``address``."""
    with Client(address, set_as_default=False) as client:
        client.wait_for_workers(2, timeout=60)
    return address


def _tables(out) -> tuple[pd.DataFrame, pd.DataFrame]:
    tasks, runs = ResultStore(out).tables()
    return tasks, runs.drop(columns=TIMING_COLUMNS)


def _assert_same(a, b) -> None:
    for x, y in zip(_tables(a), _tables(b), strict=True):
        pd.testing.assert_frame_equal(x, y)


def _sigint_default() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _mtimes(out) -> dict[str, int]:
    return {str(p.relative_to(out)): p.stat().st_mtime_ns for p in (out / "runs").rglob("*.json")}


def _probe_suite(tmp_path, mode: str, count: int):
    """The tiny suite with clip and a probe misbehaving on r0003 while ``trigger`` exists (its
    SIGINT goes to this process)."""
    scenario = load_scenario(write_suite(tmp_path / "tiny.toml", count=count))
    bad = fingerprint(scenario.cases[3].q0)
    log, trigger = tmp_path / "probe.log", tmp_path / "trigger"
    params = {"log": str(log), "fail_q0_sum": bad, "mode": mode, "trigger": str(trigger),
              "pid": os.getpid()}  # fmt: skip
    path = write_suite(tmp_path / "tiny.toml", count=count, strategies=strategies_toml(
        ("clip", "clip", {}), (PROBE, "probe", params)))  # fmt: skip
    return path, log, trigger, bad


def test_dask_gives_the_local_tables_and_traces(tmp_path, address):
    path = write_suite(tmp_path / "tiny.toml", count=4, strategies=strategies_toml(
        ("clip", "clip", {}), ("alpha", "alpha", {}), ("hqp", "hqp", {})))  # fmt: skip
    local = run_scenario(load_scenario(path), tmp_path / "local", jobs=2, keep_traces=True,
                         progress=False)  # fmt: skip
    remote = run_scenario(load_scenario(path), tmp_path / "dask", keep_traces=True,
                          progress=False, executor="dask", scheduler=address)  # fmt: skip
    assert local.done == remote.done == 12 and local.failed == remote.failed == 0
    _assert_same(tmp_path / "local", tmp_path / "dask")
    traces = [ResultStore(tmp_path / out).traces().drop(columns="step_time_us")
              for out in ("local", "dask")]  # fmt: skip
    assert len(traces[0]) > 0
    pd.testing.assert_frame_equal(*traces)


def test_a_partly_done_suite_resumes_on_dask(tmp_path, address):
    path, log, _, _ = _probe_suite(tmp_path, "raise", count=4)  # no trigger: a plain probe
    out = tmp_path / "out"
    first = run_scenario(load_scenario(path), out, case_ids=["r0001", "r0002"], progress=False,
                         executor="dask", scheduler=address)  # fmt: skip
    assert first.done == 4 and len(log_lines(log)) == 2
    saved = _mtimes(out)
    record = run_scenario(load_scenario(path), out, progress=False, executor="dask",
                          scheduler=address)  # fmt: skip
    assert record.skipped == 4 and record.done == 4 and record.failed == 0
    after = _mtimes(out)
    assert {k: after[k] for k in saved} == saved  # finished results were not rewritten
    assert len(log_lines(log)) == 4  # nor recomputed
    run_scenario(load_scenario(path), tmp_path / "ref", jobs=1, progress=False)
    _assert_same(tmp_path / "ref", out)


#: A sweep of two scenario values and a strategy axis: 2 x (clip + 2 alphas + probe) runs a case.
SWEEP = """[sweep.grid]
random.limits.velocity_scale = [0.5, 1.0]
strategies.alpha.damping = [0.01, 0.05]
"""


def _probe_sweep(tmp_path, mode: str, count: int):
    """:data:`SWEEP` over clip, alpha and the probe misbehaving on r0002 while ``trigger``
    exists."""
    path, log, trigger, _ = _probe_suite(tmp_path, mode, count=4)
    scenario = load_scenario(path)
    bad = fingerprint(scenario.cases[2].q0)
    params = {"log": str(log), "fail_q0_sum": bad, "mode": mode, "trigger": str(trigger)}
    strategies = strategies_toml(("clip", "clip", {}), ("alpha", "alpha", {}),
                                 (PROBE, "probe", params))  # fmt: skip
    return write_sweep(path, SWEEP, count=count, strategies=strategies), log, trigger, bad


def test_a_sweep_on_dask_gives_the_local_tables(tmp_path, address):
    path, _, _, _ = _probe_sweep(tmp_path, "raise", count=3)  # no trigger: a plain probe
    local = run_scenario(load_scenario(path), tmp_path / "local", jobs=2, progress=False)
    remote = run_scenario(load_scenario(path), tmp_path / "dask", progress=False,
                          executor="dask", scheduler=address)  # fmt: skip
    assert local.done == remote.done == 3 * 2 * 4 and local.failed == remote.failed == 0
    _assert_same(tmp_path / "local", tmp_path / "dask")
    runs = _tables(tmp_path / "dask")[1]
    assert runs.groupby("strategy").size().to_dict() == {"alpha": 12, "clip": 6, "probe": 6}


def test_a_partly_done_sweep_resumes_on_dask(tmp_path, address):
    path, log, _, _ = _probe_sweep(tmp_path, "raise", count=3)
    out = tmp_path / "out"
    first = run_scenario(load_scenario(path), out, case_ids=["r0001"], progress=False,
                         executor="dask", scheduler=address)  # fmt: skip
    assert first.done == 8 and len(log_lines(log)) == 2  # the probe at both scales
    saved = _mtimes(out)
    record = run_scenario(load_scenario(path), out, progress=False, executor="dask",
                          scheduler=address)  # fmt: skip
    assert record.skipped == 8 and record.done == 16 and record.failed == 0
    after = _mtimes(out)
    assert {k: after[k] for k in saved} == saved  # finished results were not rewritten
    assert len(log_lines(log)) == 6  # nor recomputed
    run_scenario(load_scenario(path), tmp_path / "ref", jobs=1, progress=False)
    _assert_same(tmp_path / "ref", out)


def test_a_worker_killed_mid_sweep_loses_nothing(tmp_path, address):
    path, log, trigger, bad = _probe_sweep(tmp_path, "exit_once", count=3)
    trigger.touch()  # the probe's first run of r0002 kills its worker, once
    out = tmp_path / "out"
    record = run_scenario(load_scenario(path), out, progress=False, executor="dask",
                          scheduler=address)  # fmt: skip
    assert not trigger.exists() and record.done == 24 and record.failed == 0
    assert log_lines(log).count(repr(bad)) == 2 + 1  # two scales, one of them tried twice
    with Client(address, set_as_default=False) as client:  # the killed worker is back
        client.wait_for_workers(2, timeout=60)
    run_scenario(load_scenario(path), tmp_path / "ref", jobs=2, progress=False)
    _assert_same(tmp_path / "ref", out)


def test_a_run_killing_its_workers_is_retried_then_failed(tmp_path, cluster, address):
    path, log, trigger, bad = _probe_suite(tmp_path, "exit", count=5)
    trigger.touch()
    record = run_scenario(load_scenario(path), tmp_path / "out", progress=False,
                          executor="dask", scheduler=address)  # fmt: skip
    assert record.done == 10 and record.failed == 1
    tasks, runs = _tables(tmp_path / "out")
    failed = runs[runs["status"] != "ok"]
    assert failed[["case", "strategy"]].values.tolist() == [["r0003", "probe"]]
    tries = ALLOWED_FAILURES + 1
    assert failed["error"].iloc[0] == (
        f"worker process died (crash), {2 * tries} times: {tries} in the pool and {tries} alone "
        f"(Dask allowed-failures {ALLOWED_FAILURES})"
    )
    # Dask blames a run for the death of every worker it was assigned to (running it or queued
    # there); here every worker that dies is killed by this run as it starts, and the nannies
    # are kept (KEEP_NANNIES), so each blame is one execution: exactly `tries` in the pool and
    # `tries` alone, whatever the machine's load
    assert log_lines(log).count(repr(bad)) == 2 * tries
    # the other runs equal an undisturbed run
    trigger.unlink()
    _two_workers(cluster)  # the killed workers are back
    run_scenario(load_scenario(path), tmp_path / "ref", progress=False, executor="dask",
                 scheduler=address)  # fmt: skip
    ref_tasks, ref_runs = _tables(tmp_path / "ref")
    ok = runs["status"] == "ok"
    pd.testing.assert_frame_equal(runs[ok].reset_index(drop=True),
                                  ref_runs[ok].reset_index(drop=True))  # fmt: skip
    keep = ~((tasks["case"] == "r0003") & (tasks["strategy"] == "probe"))
    pd.testing.assert_frame_equal(tasks[keep].reset_index(drop=True),
                                  ref_tasks[keep].reset_index(drop=True),
                                  check_dtype=False)  # fmt: skip


def test_the_cluster_started_here_keeps_its_nannies_through_crashes(tmp_path):
    """A run that kills its worker is tried exactly twice on the cluster started here and the
    suite ends, even where Dask would close a lost worker's nanny at once (lost-worker-timeout
    0 s: before KEEP_NANNIES both nannies were closed and the suite waited for workers forever;
    Dask's default 15 s did the same now and then)."""
    path, log, trigger, bad = _probe_suite(tmp_path, "exit", count=6)
    trigger.touch()
    cmd = [sys.executable, "-m", "hqp_compare", "run", str(path), "--out", str(tmp_path / "out"),
           "--executor", "dask", "--jobs", "2", "--no-progress"]  # fmt: skip
    env = {**os.environ, "DASK_DISTRIBUTED__DEPLOY__LOST_WORKER_TIMEOUT": "0s"}
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=60)
    assert "12 run(s) done, 0 already saved, 1 failed" in done.stdout, done.stderr
    assert log_lines(log).count(repr(bad)) == 2  # once in the pool, once alone
    runs = ResultStore(tmp_path / "out").tables()[1]
    assert runs[runs["status"] != "ok"]["error"].tolist() == [
        "worker process died (crash), twice: once in the pool and once alone"]  # fmt: skip


@pytest.mark.parametrize(
    ("limit", "message"),
    [({"step_timeout": 2.0}, "step 3 exceeded --step-timeout 2 s"),
     ({"run_timeout": 3.0}, "run exceeded --run-timeout 3 s at step 3")],
)  # fmt: skip
def test_a_stalled_run_is_stopped_on_dask_and_the_suite_goes_on(tmp_path, address, limit,
                                                                message):  # fmt: skip
    path, log, trigger, bad = _probe_suite(tmp_path, "hang", count=4)
    trigger.touch()
    with Client(address, set_as_default=False) as client:  # a limit on runs, not on loading
        client.run(warm_up)  # the compiled kernels in a fresh worker
        before = set(client.scheduler_info()["workers"])
    start = time.monotonic()
    record = run_scenario(load_scenario(path), tmp_path / "out", progress=False,
                          executor="dask", scheduler=address, **limit)  # fmt: skip
    assert time.monotonic() - start < 45  # not the 60 s the plugin sleeps
    assert record.done == 8 and record.failed == 1
    runs = ResultStore(tmp_path / "out").tables()[1]
    failed = runs[runs["status"] != "ok"]
    assert failed[["case", "strategy"]].values.tolist() == [["r0003", "probe"]]
    assert failed["error"].iloc[0] == message and failed["steps"].iloc[0] == 3
    assert log_lines(log).count(repr(bad)) == 1  # stopped, not retried
    with Client(address, set_as_default=False) as client:  # the stalled worker was restarted
        assert len(before - set(client.scheduler_info()["workers"])) == 1


def test_ctrl_c_on_dask_keeps_the_saved_runs_and_resumes(tmp_path, address):
    path, log, trigger, _ = _probe_suite(tmp_path, "sigint", count=6)
    trigger.touch()
    out = tmp_path / "out"
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal
    try:
        with pytest.raises(KeyboardInterrupt):
            run_scenario(load_scenario(path), out, progress=False, executor="dask",
                         scheduler=address)  # fmt: skip
    finally:
        signal.signal(signal.SIGINT, previous)
    saved = _mtimes(out)
    assert 0 < len(saved) < 12 and "runs/r0003/probe.json" not in saved
    assert not list(out.rglob("*.tmp"))
    trigger.unlink()
    record = run_scenario(load_scenario(path), out, progress=False, executor="dask",
                          scheduler=address)  # fmt: skip
    assert record.skipped == len(saved) and record.done == 12 - len(saved)
    after = _mtimes(out)
    assert {k: after[k] for k in saved} == saved
    run_scenario(load_scenario(path), tmp_path / "ref", jobs=1, progress=False)
    _assert_same(tmp_path / "ref", out)


def test_ctrl_c_in_a_terminal_stops_the_cluster_started_here(tmp_path):
    path, _, trigger, _ = _probe_suite(tmp_path, "hang", count=4)
    trigger.touch()  # r0003/probe sleeps 60 s: the suite is surely running when Ctrl-C comes
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "hqp_compare", "run", str(path), "--out", str(out),
           "--executor", "dask", "--jobs", "2", "--no-progress"]  # fmt: skip
    # a terminal's process starts with Ctrl-C at its default, even when these tests run in a
    # background job (which starts every process with SIGINT ignored)
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=_sigint_default)  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while len(_mtimes(out) if (out / "runs").exists() else {}) < 7:
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.1)
        start = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal sends it: to the whole group
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130 and time.monotonic() - start < 20
    assert err == "hqp-compare run: interrupted; finished results are kept\n"  # workers quiet
    assert sorted(_mtimes(out)) == sorted(
        f"runs/r000{i}/{s}.json"
        for i in range(4)
        for s in ("clip", "probe")
        if (i, s) != (3, "probe")
    )
    for _ in range(50):  # the workers went with the cluster
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        raise AssertionError("processes of the run are left")


def test_the_cluster_started_here_prints_no_log_of_its_own():
    """What its scheduler and nannies log until it is gone stays off stderr: a worker killed on
    Ctrl-C left a comm that its loop closed while the cluster closed, after the cluster's own
    silencing had ended (an INFO line and a traceback). distributed logs again after it."""
    script = ("import logging, distributed\n"
              "from hqp_compare.runner.dask_executor import _connect\n"
              "close = distributed.LocalCluster.close\n"
              "def late(self, *args, **kwargs):\n"
              "    close(self, *args, **kwargs)\n"
              "    logging.getLogger('distributed.batched').info('Batched Comm Closed')\n"
              "distributed.LocalCluster.close = late\n"
              "if __name__ == '__main__':\n"
              "    with _connect(distributed, None, 1):\n"
              "        logging.getLogger('distributed.nanny').warning('Restarting worker')\n"
              "    logging.getLogger('distributed.nanny').warning('after the cluster')\n"
              )  # fmt: skip
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120, env={**os.environ, "PYTHONPATH": str(ROOT)})  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "Batched Comm Closed" not in done.stderr and "Restarting worker" not in done.stderr
    assert "after the cluster" in done.stderr


@pytest.fixture
def uncached_versions():
    """This process's versions computed afresh in the test and after it (one computed under
    a patched version would stay cached: every later run of this process would carry it, and
    the workers would refuse them)."""
    from hqp_compare.provenance.versions import core_digest, core_versions

    caches = (core_versions, core_digest)
    for cached in caches:
        cached.cache_clear()
    yield
    for cached in caches:
        cached.cache_clear()


def test_workers_with_another_version_are_refused(tmp_path, address, monkeypatch, capsys,
                                                  uncached_versions):  # fmt: skip
    import hqp_compare

    path = write_suite(tmp_path / "tiny.toml", count=2)
    installed = hqp_compare.__version__
    monkeypatch.setattr(hqp_compare.provenance.version, "__version__", "0.0.0")
    code = main(["run", str(path), "--out", str(tmp_path / "out"), "--executor", "dask",
                 "--scheduler", address, "--no-progress"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert f"has hqp_compare {installed}, this process 0.0.0: install the same version" in err


def test_a_late_worker_with_other_versions_fails_its_runs(tmp_path):
    """Checked again by each task (a worker may join after the check of the cluster): a run
    made with other core versions than the worker's fails at once, naming the fix."""
    import dataclasses

    from conftest import short_paper

    from hqp_compare.runner.dask_executor import _task
    from hqp_compare.runner.limits import NO_LIMITS
    from hqp_compare.runner.worker import Job

    scenario = load_scenario(short_paper(tmp_path))
    spec = next(s for s in scenario.strategies if s.name == "clip")
    job = Job(list(scenario.cases)[0], spec)
    stale = dataclasses.replace(job, tags={**job.tags, "versions": "0" * 16})
    run = _task(stale, False, NO_LIMITS).record["run"]
    assert run["status"] == "error" and "has other package versions" in run["error"]
    assert _task(job, False, NO_LIMITS).record["run"]["status"] == "ok"


def test_cli_runs_on_a_cluster_by_its_address(tmp_path, address, capsys):
    path = write_suite(tmp_path / "tiny.toml", count=3)
    out = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out), "--executor", "dask", "--scheduler",
                 address, "--no-progress"])  # fmt: skip
    assert code == 0
    assert "6 run(s) done, 0 already saved, 0 failed" in capsys.readouterr().out
    assert (out / "runs.csv").exists() and (out / "report.md").exists()


#: What a nanny writes into the environment of the process that runs it (Dask 2026.11).
NANNY_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                   "MALLOC_TRIM_THRESHOLD_", "PYTHONHASHSEED", "__DASK_PARENT_PID")  # fmt: skip


def test_dask_without_an_address_starts_and_closes_its_own_cluster(tmp_path, address,
                                                                   monkeypatch):  # fmt: skip
    """... and gives this process's environment back as it found it (its nannies ran here)."""
    for name in NANNY_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    before = dict(os.environ)
    path = write_suite(tmp_path / "tiny.toml", count=2)
    own = run_scenario(load_scenario(path), tmp_path / "own", jobs=1, progress=False,
                       executor="dask")  # fmt: skip
    assert own.done == 4 and own.failed == 0
    assert dict(os.environ) == before
    run_scenario(load_scenario(path), tmp_path / "ref", progress=False, executor="dask",
                 scheduler=address)  # fmt: skip
    _assert_same(tmp_path / "ref", tmp_path / "own")


def _listening(pids: set[int]) -> set[tuple[str, int]]:
    """The (address, port) of every TCP socket the processes ``pids`` listen on."""
    import psutil

    return {(c.laddr.ip, c.laddr.port) for c in psutil.net_connections(kind="inet")
            if c.pid in pids and c.status == psutil.CONN_LISTEN}  # fmt: skip


def test_the_cluster_started_here_listens_on_the_loopback_interface_only():
    import distributed
    import psutil

    from hqp_compare.runner.dask_executor import _connect

    with _connect(distributed, None, 2) as client:
        client.wait_for_workers(2, timeout=60)
        info = client.scheduler_info()
        ours = {p.pid for p in psutil.Process().children(recursive=True)} | {os.getpid()}
        sockets = _listening(ours)
        http = client.cluster.scheduler.http_server
    ports = {port for _, port in sockets}
    assert {int(w.rsplit(":", 1)[1]) for w in info["workers"]} <= ports  # workers ...
    assert {int(v["nanny"].rsplit(":", 1)[1]) for v in info["workers"].values()} <= ports
    assert int(info["address"].rsplit(":", 1)[1]) in ports  # ... scheduler ...
    assert http.port in ports  # ... and its HTTP pages
    assert len(sockets) >= 6 and {ip for ip, _ in sockets} == {"127.0.0.1"}, sockets


def test_missing_dask_is_one_line_naming_the_fix(tmp_path, monkeypatch, capsys):
    path = write_suite(tmp_path / "tiny.toml", count=2)
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    code = main(["run", str(path), "--out", str(tmp_path / "out"), "--executor", "dask"])
    assert code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert "error: --executor dask needs Dask" in err and 'pip install "hqp_compare[dask]"' in err
    assert not (tmp_path / "out").exists()


def test_scheduler_mistakes_are_one_line(tmp_path, capsys):
    path = write_suite(tmp_path / "tiny.toml", count=2)
    code = main(["run", str(path), "--out", str(tmp_path / "a"), "--scheduler", "tcp://x:1"])
    assert code == 2 and "--scheduler needs --executor dask" in capsys.readouterr().err
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        code = main(["run", str(path), "--out", str(tmp_path / "b"), "--executor", "dask",
                     "--scheduler", "tcp://127.0.0.1:9", "--no-progress"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "cannot reach the Dask scheduler tcp://127.0.0.1:9" in err


def test_the_local_executor_never_imports_dask():
    code = (
        "import sys, hqp_compare, hqp_compare.runner, hqp_compare.cli\n"
        "hqp_compare.cli.build_parser()\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed'))\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
