"""The compile stage before the runs: one shortened run per kernel family, longest first, and
a pool that goes on with the runs when that stage breaks or stalls."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from conftest import COUNT_COMPILES
from suite_helpers import PROBE, fingerprint, log_lines, strategies_toml, write_suite

from hqp_compare.kernels.backend import COMPILE_NOTICE, get_backend
from hqp_compare.runner import compile_ahead, process_pool, run_scenario
from hqp_compare.runner.compile_ahead import STEPS, families_ahead
from hqp_compare.runner.limits import Limits
from hqp_compare.runner.worker import Job, run_tags
from hqp_compare.scenario import load_scenario
from hqp_compare.scenario.loader import StrategySpec
from hqp_compare.storage import ResultStore
from hqp_compare.strategies.registry import strategy_class

ROOT = Path(__file__).resolve().parents[1]


def _jobs(tmp_path, *names: str) -> list[Job]:
    scenario = load_scenario(write_suite(tmp_path / "tiny.toml", count=2))
    return [Job(case, StrategySpec(name, name)) for case in scenario.cases for name in names]


def kernel_family_of(job: Job) -> str:
    return strategy_class(job.spec.name).kernel_family


def test_one_shortened_run_per_family_longest_compile_first(tmp_path):
    todo = _jobs(tmp_path, "clip", "alpha", "hqp-cvxpy", PROBE, "weighted", "sns-optimal",
                 "hqp", "sns", "unconstrained")  # fmt: skip
    ahead = families_ahead(todo)
    family = {name: strategy_class(name).kernel_family for name in
              ("clip", "alpha", "weighted", "sns-optimal", "hqp", "sns", "unconstrained")}
    assert sorted(strategy_class(job.spec.name).kernel_family for job in ahead) == sorted(
        set(family.values()))  # one job per family; none for hqp-cvxpy nor the probe
    # each family's first job of todo (sns-optimal before sns, clip before alpha) ...
    firsts = {}
    for job in todo:
        firsts.setdefault(family.get(job.spec.name), job.spec.name)
    assert {job.spec.name for job in ahead} == {firsts[f] for f in set(family.values())}
    # ... the longest compile first, the second longest third (not at once with the first)
    seconds = [strategy_class(job.spec.name).compile_seconds for job in ahead]
    assert len(set(seconds)) == len(seconds) == 4
    longest = sorted(seconds, reverse=True)
    assert seconds == [longest[0], longest[2], longest[1], *longest[3:]]
    assert [kernel_family_of(job) for job in ahead[:3]] == ["hqp", "projection", "sns"]
    two = families_ahead(_jobs(tmp_path, "sns", "hqp"))  # two families: longest first
    assert [kernel_family_of(job) for job in two] == ["hqp", "sns"]
    first = todo[0].case
    for job in ahead:
        assert job.case.id == first.id and job.case.steps == STEPS
        assert (job.case.q0 == first.q0).all() and job.case.horizon < first.horizon


def test_strategies_without_kernels_compile_nothing_ahead(tmp_path):
    assert families_ahead(_jobs(tmp_path, "hqp-cvxpy", PROBE)) == []


@pytest.mark.parametrize("mode", ["exit", "hang"])
def test_a_compile_stage_that_dies_or_stalls_leaves_the_runs_to_do(tmp_path, monkeypatch, mode):
    """A shortened run that kills its worker or hangs stops the compile stage (after the run
    time limit), and every run is then done in a fresh pool, as without the stage."""
    log, trigger = tmp_path / "log.txt", tmp_path / "trigger"
    path = write_suite(tmp_path / "tiny.toml", count=3, strategies=strategies_toml(
        ("clip", "clip", {}), ("alpha", "alpha", {})))  # fmt: skip
    scenario = load_scenario(path)
    bad = fingerprint(scenario.cases[0].q0)
    params = {"log": str(log), "fail_q0_sum": bad, "mode": mode, "trigger": str(trigger)}
    spec = StrategySpec("probe", PROBE, params)  # the suite's priority check is off: no twins
    breaking = Job(scenario.cases[0], spec, tags=run_tags(spec, get_backend(), False))
    monkeypatch.setattr(process_pool, "families_ahead", lambda todo: [breaking])
    trigger.touch()
    record = run_scenario(scenario, tmp_path / "out", jobs=2, progress=False,
                          run_timeout=5.0 if mode == "hang" else None)  # fmt: skip
    assert log_lines(log) == [repr(bad)]  # the stage ran the breaking run, once
    assert record.done == 6 and record.failed == 0
    _, runs = ResultStore(tmp_path / "out").tables()
    assert set(runs["status"]) == {"ok"} and len(runs) == 6


def test_the_stage_budget_is_the_run_limit_else_its_steps():
    assert process_pool._stage_budget(Limits()) is None
    assert process_pool._stage_budget(Limits(run_timeout=7.0, step_timeout=1.0)) == 7.0
    assert process_pool._stage_budget(Limits(step_timeout=2.0)) == STEPS * 2.0


def test_a_failing_shortened_run_is_left_to_the_run(tmp_path):
    """An exception in the compile stage is not reported there: the real run reports it."""
    job = _jobs(tmp_path, "clip")[0]
    broken = Job(job.case, StrategySpec("clip", "clip", {"projection": "nonsense"}))
    assert compile_ahead.compile_run(broken) is None


@pytest.mark.slow
def test_after_the_stage_the_runs_compile_nothing(tmp_path):
    """With an empty kernel cache, the compile stage of the paper's strategies leaves nothing
    for a full run to compile (checked in a fresh process by numba's compile events)."""
    stage = textwrap.dedent(f"""
        import dataclasses
        from hqp_compare.runner.compile_ahead import compile_run, families_ahead
        from hqp_compare.runner.worker import Job
        from hqp_compare.scenario import load_scenario
        from hqp_compare.simulation import simulate

        paper = load_scenario({str(ROOT / "scenarios" / "paper.toml")!r})
        case = paper.cases[0]
        todo = [Job(case, spec) for spec in paper.strategies]
        for job in families_ahead(todo):
            compile_run(job)
    """)
    runs = textwrap.dedent("""
        short = dataclasses.replace(case, horizon=0.2)
        for spec in paper.strategies:
            simulate(short, spec.build(), spec.label)
        assert compiled == [], compiled
    """)
    code = stage + COUNT_COMPILES + runs
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "kernels")}
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, env=env, timeout=900)


def test_a_worker_imports_no_pandas():
    """What a worker process does (the compile stage, a run with its trace) needs neither
    pandas nor the progress bar: both cost a worker about 0.4 s to import."""
    code = textwrap.dedent(f"""
        import sys
        from hqp_compare.runner.compile_ahead import compile_run, families_ahead
        from hqp_compare.runner.worker import Job, run_one
        from hqp_compare.scenario import load_scenario

        paper = load_scenario({str(ROOT / "scenarios" / "paper.toml")!r})
        todo = [Job(paper.cases[0], spec) for spec in paper.strategies]
        for job in families_ahead(todo):
            compile_run(job)
        record, trace = run_one(families_ahead(todo)[0], True)
        assert record["run"]["status"] == "ok" and trace is not None
        heavy = sorted(m for m in ("pandas", "tqdm", "matplotlib") if m in sys.modules)
        assert heavy == [], heavy
    """)
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, timeout=600)


@pytest.mark.parametrize("notice_after, progress, shown",
                         [(0.0, True, 1), (600.0, True, 0), (0.0, False, 0)])  # fmt: skip
def test_one_compile_notice_for_a_stage_that_compiles(tmp_path, monkeypatch, notice_after,
                                                      progress, shown):  # fmt: skip
    """The parent prints the notice once when the stage outlasts loading cached kernels (the
    workers print none), not when it ends before, nor in a run without progress output."""
    calls = []
    monkeypatch.setattr(process_pool, "NOTICE_AFTER", notice_after)
    monkeypatch.setattr(process_pool, "_announce_compilation", lambda: calls.append(1))
    path = write_suite(tmp_path / "tiny.toml", count=2, strategies=strategies_toml(
        ("clip", "clip", {}), ("sns", "sns", {})))  # fmt: skip
    record = run_scenario(load_scenario(path), tmp_path / "out", jobs=2, progress=progress)
    assert record.done == 4 and record.failed == 0
    assert len(calls) == shown


def test_the_notice_goes_to_stderr_terminal_or_not(monkeypatch):
    """A log (stderr not a terminal) says why the first run waits, as a terminal does."""

    class Stream(io.StringIO):
        def __init__(self, tty: bool) -> None:
            super().__init__()
            self.tty = tty

        def isatty(self) -> bool:
            return self.tty

    for tty in (True, False):
        stream = Stream(tty)
        monkeypatch.setattr(sys, "stderr", stream)
        process_pool._announce_compilation()
        assert COMPILE_NOTICE in stream.getvalue()


def test_pool_workers_leave_the_notice_to_their_parent():
    code = textwrap.dedent("""
        import multiprocessing
        import os
        from hqp_compare.kernels import backend
        from hqp_compare.runner.worker import init_worker

        assert backend._notice_here
        init_worker(None, multiprocessing.Value("i", 0), multiprocessing.Value("i", 0),
                    dict(os.environ))
        assert not backend._notice_here
    """)
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, timeout=120)


def test_a_run_waits_for_its_own_family_only(tmp_path, monkeypatch):
    """The stage holds a run while its kernel family compiles, not while another does; a
    strategy of no family (a plugin) waits for none. It breaks when a compile run raised (its
    worker died) or outlasts the budget, and prints the notice once while it compiles."""
    from concurrent.futures import Future

    clip, sns, probe = _jobs(tmp_path, "clip", "sns", PROBE)[:3]
    stage = object.__new__(process_pool._CompileStage)
    compiling, compiled = Future(), Future()
    compiled.set_result(None)
    stage.futures = {"sns": compiling, "projection": compiled}
    stage.start, stage.budget, stage.notice = 0.0, None, True
    calls = []
    monkeypatch.setattr(process_pool, "_announce_compilation", lambda: calls.append(1))
    assert stage.waits(sns) and not stage.waits(clip) and not stage.waits(probe)
    assert stage.pending() == [compiling]
    assert not stage.broken() and not stage.broken()
    assert calls == [1]  # once, the stage being past NOTICE_AFTER
    stage.budget = 1.0  # started at monotonic 0: long over
    assert stage.broken()
    stage.budget = None
    compiling.set_exception(RuntimeError("worker died"))
    assert stage.broken() and not stage.waits(sns)
