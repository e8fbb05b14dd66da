"""The suite runner: same tables whatever --jobs, failures recorded, resumable and loss-free."""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import time

import pandas as pd
import pytest
import tomllib
from suite_helpers import PROBE, fingerprint, log_lines, strategies_toml, write_suite

from hqp_compare import fork_server
from hqp_compare.cli import main
from hqp_compare.runner import process_pool, run_scenario
from hqp_compare.scenario import ScenarioError, load_scenario, scenario_summary
from hqp_compare.scenario.loader import canonical_text
from hqp_compare.schema import TIMING_COLUMNS
from hqp_compare.storage import ResultStore

TIMING = TIMING_COLUMNS


def _tables(out) -> tuple[pd.DataFrame, pd.DataFrame]:
    tasks, runs = ResultStore(out).tables()
    return tasks, runs.drop(columns=TIMING)


def _assert_same(a, b) -> None:
    for x, y in zip(_tables(a), _tables(b), strict=True):
        pd.testing.assert_frame_equal(x, y)


def _mtimes(out) -> dict[str, int]:
    return {str(p.relative_to(out)): p.stat().st_mtime_ns for p in (out / "runs").glob("*/*.json")}


def test_jobs_do_not_change_results_and_reruns_are_identical(tmp_path):
    path = write_suite(tmp_path / "tiny.toml", count=4, strategies=strategies_toml(
        ("clip", "clip", {}), ("alpha", "alpha", {}), ("hqp", "hqp", {})))  # fmt: skip
    scenario = load_scenario(path)
    one = run_scenario(scenario, tmp_path / "j1", jobs=1, progress=False)
    two = run_scenario(load_scenario(path), tmp_path / "j2", jobs=2, progress=False)
    again = run_scenario(load_scenario(path), tmp_path / "j1b", jobs=1, progress=False)
    assert one.done == two.done == again.done == 12 and one.failed == two.failed == 0
    _assert_same(tmp_path / "j1", tmp_path / "j2")
    _assert_same(tmp_path / "j1", tmp_path / "j1b")
    tasks, runs = _tables(tmp_path / "j1")
    assert len(runs) == 12 and set(runs["status"]) == {"ok"}
    assert len(tasks) == 3 * sum(len(c.tasks) for c in scenario.cases)


def test_forked_and_spawned_workers_give_the_same_tables(tmp_path, monkeypatch):
    """Workers forked from the fork server (a process's later pools) and spawned ones (its
    first) compute the same runs."""
    path = write_suite(tmp_path / "tiny.toml", count=3, strategies=strategies_toml(
        ("alpha", "alpha", {}), ("sns", "sns", {}), ("hqp", "hqp", {}),
        ("weighted", "weighted", {})))  # fmt: skip
    methods = []
    choose = process_pool.worker_context

    def recorded(spawn: bool):
        def context(preload: str):
            ctx = multiprocessing.get_context("spawn") if spawn else choose(preload)
            methods.append(ctx.get_start_method())
            return ctx
        return context

    monkeypatch.setattr(fork_server, "_pools", max(fork_server._pools, 1))  # not the first
    for name, spawn in [("spawned", True), ("forked", False)]:
        monkeypatch.setattr(process_pool, "worker_context", recorded(spawn))
        record = run_scenario(load_scenario(path), tmp_path / name, jobs=2, progress=False)
        assert record.done == 12 and record.failed == 0
    assert methods == ["spawn", "forkserver"]
    _assert_same(tmp_path / "spawned", tmp_path / "forked")


def test_an_exception_is_a_failed_run_and_the_suite_goes_on(tmp_path):
    scenario = load_scenario(write_suite(tmp_path / "tiny.toml", count=5))
    bad = fingerprint(scenario.cases[3].q0)
    path = write_suite(tmp_path / "tiny.toml", count=5, strategies=strategies_toml(
        ("clip", "clip", {}), (PROBE, "probe", {"fail_q0_sum": bad, "mode": "raise"})))  # fmt: skip
    record = run_scenario(load_scenario(path), tmp_path / "out", jobs=1, progress=False)
    assert record.done == 10 and record.failed == 1
    tasks, runs = _tables(tmp_path / "out")
    failed = runs[runs["status"] != "ok"]
    assert failed[["case", "strategy"]].values.tolist() == [["r0003", "probe"]]
    assert "RuntimeError: probe failure on purpose" in failed["error"].iloc[0]
    assert "step 0" in failed["error"].iloc[0]
    rows = tasks[(tasks["case"] == "r0003") & (tasks["strategy"] == "probe")]
    assert len(rows) == len(scenario.cases[3].tasks) and not rows["converged"].any()


def _probe_suite(tmp_path, mode: str, count: int = 6, case: int = 3,
                 others: tuple = (("clip", "clip", {}),)):  # fmt: skip
    """The tiny suite with ``others`` (default clip) and a probe misbehaving on case ``case``
    (r0003) while ``trigger`` exists (its SIGINT goes to this process)."""
    scenario = load_scenario(write_suite(tmp_path / "tiny.toml", count=count))
    bad = fingerprint(scenario.cases[case].q0)
    log, trigger = tmp_path / "probe.log", tmp_path / "trigger"
    params = {"log": str(log), "fail_q0_sum": bad, "mode": mode, "trigger": str(trigger),
              "pid": os.getpid()}  # fmt: skip
    path = write_suite(tmp_path / "tiny.toml", count=count, strategies=strategies_toml(
        *others, (PROBE, "probe", params)))  # fmt: skip
    return path, log, trigger


@pytest.fixture
def ctrl_c():
    """Ctrl-C live in this process (a background job starts it ignored), as in a terminal."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


@pytest.mark.parametrize("jobs", [1, 2])
def test_interrupted_suite_resumes_to_the_same_tables(tmp_path, jobs, ctrl_c):
    path, log, trigger = _probe_suite(tmp_path, "sigint")
    reference = run_scenario(load_scenario(path), tmp_path / "ref", jobs=1, progress=False)
    assert reference.done == 12 and reference.failed == 0
    log.unlink()

    trigger.touch()
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run_scenario(load_scenario(path), out, jobs=jobs, progress=False)
    saved = _mtimes(out)
    assert 0 < len(saved) < 12
    assert "runs/r0003/probe.json" not in saved
    assert not list(out.rglob("*.tmp"))  # nothing half-written
    computed_before = len(log_lines(log))

    trigger.unlink()
    record = run_scenario(load_scenario(path), out, jobs=jobs, progress=False)
    assert record.skipped == len(saved) and record.done == 12 - len(saved)
    after = _mtimes(out)
    assert {k: after[k] for k in saved} == saved  # finished results were not rewritten
    probes_saved_before = sum(k.endswith("/probe.json") for k in saved)
    probe_runs_now = len(log_lines(log)) - computed_before
    assert probe_runs_now == 6 - probes_saved_before  # and not recomputed
    _assert_same(tmp_path / "ref", out)


@pytest.mark.parametrize(("mode", "error", "steps"), [
    ("interrupt", "KeyboardInterrupt", 0),
    ("sysexit", "SystemExit: 4", 3),
    ("badresult", "TypeError: returned dict, not a StepResult", 3),
])  # fmt: skip
def test_a_plugins_own_interrupt_exit_or_bad_result_is_its_runs_failure(tmp_path, mode, error,
                                                                       steps, ctrl_c):  # fmt: skip
    path, log, trigger = _probe_suite(tmp_path, mode)
    trigger.touch()
    record = run_scenario(load_scenario(path), tmp_path / "out", jobs=1, progress=False)
    assert record.done == 12 and record.failed == 1  # the suite went on
    runs = _tables(tmp_path / "out")[1]
    failed = runs[runs["status"] != "ok"]
    assert failed[["case", "strategy"]].values.tolist() == [["r0003", "probe"]]
    assert error in failed["error"].iloc[0] and failed["steps"].iloc[0] == steps
    again = run_scenario(load_scenario(path), tmp_path / "out", jobs=1, progress=False)
    assert (again.skipped, again.done, again.failed) == (11, 1, 1)  # a resume goes on too


def test_in_this_process_only_a_signal_is_the_users_interrupt(tmp_path, ctrl_c):
    """``run_one`` called here: the plugin's own KeyboardInterrupt is its run's failure, a
    SIGINT that reaches the handler (sent by the plugin, as a user's Ctrl-C) propagates."""
    from hqp_compare.runner.worker import Job, run_one

    for mode in ("interrupt", "sigint"):
        path, _, trigger = _probe_suite(tmp_path, mode)
        trigger.touch()
        scenario = load_scenario(path)
        spec = next(s for s in scenario.strategies if s.label == "probe")
        job = Job(scenario.cases[3], spec)
        if mode == "interrupt":
            record, _ = run_one(job)
            assert record["run"]["status"] == "error"
            assert "KeyboardInterrupt" in record["run"]["error"]
        else:
            with pytest.raises(KeyboardInterrupt):
                run_one(job)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored


def test_a_dying_worker_is_a_failed_run(tmp_path):
    path, log, trigger = _probe_suite(tmp_path, "exit", count=5)
    trigger.touch()
    record = run_scenario(load_scenario(path), tmp_path / "out", jobs=2, progress=False)
    assert record.done == 10 and record.failed == 1
    tasks, runs = _tables(tmp_path / "out")
    failed = runs[runs["status"] != "ok"]
    assert failed[["case", "strategy"]].values.tolist() == [["r0003", "probe"]]
    assert "worker process died" in failed["error"].iloc[0]
    bad = fingerprint(load_scenario(path).cases[3].q0)
    assert log_lines(log).count(repr(bad)) == 2  # once in the pool, once alone
    # the other runs equal an undisturbed run
    trigger.unlink()
    run_scenario(load_scenario(path), tmp_path / "ref", jobs=1, progress=False)
    ok = runs["status"] == "ok"
    ref_tasks, ref_runs = _tables(tmp_path / "ref")
    pd.testing.assert_frame_equal(runs[ok].reset_index(drop=True),
                                  ref_runs[ok].reset_index(drop=True))  # fmt: skip
    keep = ~((tasks["case"] == "r0003") & (tasks["strategy"] == "probe"))
    # (the failed run's NaN rows make the integer columns float)
    pd.testing.assert_frame_equal(
        tasks[keep].reset_index(drop=True), ref_tasks[keep].reset_index(drop=True),
        check_dtype=False,
    )  # fmt: skip


def test_cli_ctrl_c_exits_130_and_keeps_results(tmp_path, capsys, ctrl_c):
    path, log, trigger = _probe_suite(tmp_path, "sigint")
    trigger.touch()
    out = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out), "--jobs", "1", "--no-progress"])
    assert code == 130
    assert "interrupted; finished results are kept" in capsys.readouterr().err
    assert 0 < len(_mtimes(out)) < 12


def test_rerun_one_case_alone_gives_the_same_rows(tmp_path):
    path = write_suite(tmp_path / "tiny.toml", count=6)
    assert main(["run", str(path), "--out", str(tmp_path / "all"), "--jobs", "1",
                 "--no-progress", "--no-figures"]) == 0  # fmt: skip
    # with the figures: the report of a one-case selection of a suite is drawn
    assert main(["run", str(path), "--out", str(tmp_path / "one"), "--case", "r0003",
                 "--jobs", "1", "--no-progress"]) == 0  # fmt: skip
    all_tasks, all_runs = _tables(tmp_path / "all")
    one_tasks, one_runs = _tables(tmp_path / "one")
    assert set(one_runs["case"]) == {"r0003"}
    pd.testing.assert_frame_equal(
        all_tasks[all_tasks["case"] == "r0003"].reset_index(drop=True), one_tasks
    )
    # each folder records the cases it ran, with their generation parameters
    assert sorted(ResultStore(tmp_path / "all").case_params()) == [f"r{i:04d}" for i in range(6)]
    params = ResultStore(tmp_path / "one").case_params()
    assert sorted(params) == ["r0003"]
    assert params["r0003"]["index"] == 3 and params["r0003"]["seed"] == 7


def test_one_case_of_a_huge_suite_is_built_alone(tmp_path):
    path = write_suite(tmp_path / "tiny.toml", count=6)
    start = time.monotonic()
    scenario = load_scenario(path, cases=10**9)
    assert len(scenario.cases) == 10**9
    record = run_scenario(scenario, tmp_path / "out", case_ids=["r0003"], progress=False)
    assert record.done == 2 and time.monotonic() - start < 60
    assert sorted(ResultStore(tmp_path / "out").case_params()) == ["r0003"]


def test_a_case_that_cannot_be_generated_fails_alone(tmp_path):
    text = write_suite(tmp_path / "tiny.toml", count=4).read_text()
    # a margin no configuration meets: every case fails to generate, with its reason
    path = tmp_path / "bad.toml"
    path.write_text(text.replace("singular_margin = 0.02", "singular_margin = 0.9"))
    record = run_scenario(load_scenario(path), tmp_path / "out", jobs=1, progress=False)
    assert record.done == 8 and record.failed == 8
    tasks, runs = ResultStore(tmp_path / "out").tables()
    assert runs["error"].str.contains("case not generated: case r0000: no initial").any()
    specs = [
        json.loads(line) for line in (tmp_path / "out" / "cases.jsonl").read_text().splitlines()
    ]
    assert [s["id"] for s in specs] == ["r0000", "r0001", "r0002", "r0003"]
    assert all("singular_margin" in s["error"] for s in specs)


def test_unknown_case_is_a_clear_error(tmp_path, capsys):
    path = write_suite(tmp_path / "tiny.toml", count=3)
    with pytest.raises(ScenarioError, match=r"cases \['r0009'\] are not in this scenario"):
        run_scenario(load_scenario(path), tmp_path / "x", case_ids=["r0009"], progress=False)
    code = main(["run", str(path), "--out", str(tmp_path / "y"), "--case", "r0009"])
    assert code == 2 and "'r0009'" in capsys.readouterr().err


def test_manifest_records_seed_hash_versions_machine(tmp_path):
    import hashlib

    path = write_suite(tmp_path / "tiny.toml", count=2)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--seed", "11", "--jobs", "1",
                 "--no-progress", "--no-figures"]) == 0  # fmt: skip
    manifest = json.loads((out / "manifest.json").read_text())
    scenario = manifest["scenario"]
    assert scenario["seed"] == 11 and scenario["cases"] == 2
    canonical = canonical_text(tomllib.loads(path.read_text()))  # comments do not count
    assert scenario["sha256"] == hashlib.sha256(canonical.encode()).hexdigest()
    assert scenario["settings"]["random"]["links"] == [5, 7]
    assert scenario == scenario_summary(load_scenario(path, seed=11))
    versions = manifest["versions"]
    assert versions["hqp_compare"] and versions["numpy"] and versions["python"]
    assert "qpsolvers" in versions and "daqp" in versions
    assert manifest["machine"]["cpu"] and manifest["machine"]["cores"] >= 1
    # resuming into a folder of another seed is refused
    code = main(["run", str(path), "--out", str(out), "--seed", "12", "--no-progress"])
    assert code == 2


def test_a_stalled_step_is_stopped_recorded_and_the_suite_goes_on(tmp_path):
    path, log, trigger = _probe_suite(tmp_path, "hang", count=4)
    trigger.touch()
    start = time.monotonic()
    record = run_scenario(load_scenario(path), tmp_path / "out", jobs=1, progress=False,
                          step_timeout=1.0)  # fmt: skip
    assert time.monotonic() - start < 40  # not the 60 s the plugin sleeps
    assert record.done == 8 and record.failed == 1
    runs = ResultStore(tmp_path / "out").tables()[1]
    failed = runs[runs["status"] != "ok"]
    assert failed[["case", "strategy"]].values.tolist() == [["r0003", "probe"]]
    bad = failed.iloc[0]
    assert "step 3 exceeded --step-timeout 1 s" in bad["error"]
    assert bad["steps"] == 3  # the steps it ran before it stalled
    ok = runs[runs["status"] == "ok"]
    assert len(ok) == 7 and (ok["step_time_max_us"] < 1e6).all()


def test_run_timeout_and_the_longest_step_is_recorded(tmp_path):
    path, log, trigger = _probe_suite(tmp_path, "hang", count=4)
    trigger.touch()
    record = run_scenario(load_scenario(path), tmp_path / "out", jobs=2, progress=False,
                          run_timeout=2.0)  # fmt: skip
    assert record.failed == 1
    runs = ResultStore(tmp_path / "out").tables()[1]
    bad = runs[runs["status"] != "ok"].iloc[0]
    assert "exceeded --run-timeout 2 s at step 3" in bad["error"]


def test_jobs_1_dying_worker_names_the_run(tmp_path, capsys):
    path, log, trigger = _probe_suite(tmp_path, "exit", count=4)
    trigger.touch()
    code = main(["run", str(path), "--out", str(tmp_path / "out"), "--jobs", "1",
                 "--no-progress", "--no-figures"])  # fmt: skip
    assert code == 1
    err = capsys.readouterr().err
    assert "r0003/probe: worker process died" in err


def test_killed_at_random_points_then_resumed_gives_the_same_tables(tmp_path):
    """SIGKILL of the whole run (parent and workers), twice, while a run is in progress (a
    probe stalled on a seeded case) and a seeded pause later (wherever the other worker then
    is: in a run, writing one, or done); then the same command to the end: the tables equal an
    undisturbed run's."""
    import contextlib
    import subprocess
    import sys

    import numpy as np

    rng = np.random.default_rng(12)
    case = int(rng.integers(4))
    path, log, trigger = _probe_suite(tmp_path, "hang", count=4, case=case, others=(
        ("clip", "clip", {}), ("alpha", "alpha", {}), ("sns", "sns", {})))  # fmt: skip
    stalled = fingerprint(load_scenario(path).cases[case].q0)
    run_scenario(load_scenario(path), tmp_path / "ref", jobs=1, progress=False)  # no trigger
    log.unlink()
    trigger.touch()  # the probe now stalls in its run of that case
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "hqp_compare", "run", str(path), "--out", str(out),
            "--jobs", "2", "--no-progress"]  # fmt: skip
    for kill, pause in enumerate(rng.uniform(0.0, 0.05, size=2), start=1):  # pause [s]
        proc = subprocess.Popen(argv, start_new_session=True, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)  # fmt: skip
        try:
            deadline = time.monotonic() + 120
            while log_lines(log).count(repr(stalled)) < kill:  # the kill-th stalled run began
                assert proc.poll() is None, "the run ended before its kill"
                assert time.monotonic() < deadline, "the probe's run never began"
                time.sleep(0.01)
            time.sleep(pause)
            assert proc.poll() is None, "the run ended before its kill"
        finally:  # the parent and its workers, mid-run or mid-write
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert 0 < len(_mtimes(out)) < 16  # the stalled run is never saved
    trigger.unlink()
    assert subprocess.run(argv, capture_output=True, timeout=300).returncode == 0
    _assert_same(tmp_path / "ref", out)
    assert not list(out.rglob("*.tmp"))
