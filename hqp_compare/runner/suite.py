"""Run every selected strategy on every case of a scenario, in parallel, resumably.

Each (case, strategy) run is independent and deterministic, so the metric tables do not depend
on the number of worker processes. A finished run is saved at once (see
:mod:`hqp_compare.storage`); a rerun of the same command skips it. An exception inside a run is
recorded as a failed run with its message and the suite goes on. With ``jobs >= 2`` runs go to a
pool of spawned worker processes, at most ``2 * jobs`` at a time; if a worker dies (segfault,
``os._exit``, out of memory) the pool breaks, the runs it held are retried once, each alone in a
fresh worker, and recorded as failed if that worker dies too; the rest go on in a new pool.
Workers ignore SIGINT: on Ctrl-C the main process cancels what is pending, terminates the
workers and re-raises ``KeyboardInterrupt``; every run saved before stays saved (with ``jobs =
1`` runs happen in this process, where a hard crash stops the suite, and rerunning resumes it).
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

import pandas as pd
from tqdm import tqdm

from ..metrics import run_metrics, task_metrics
from ..scenario.errors import ScenarioError
from ..scenario.loader import Scenario, StrategySpec
from ..schema import failed_run_row, failed_task_row
from ..simulation import Case, simulate
from ..storage import ResultStore


@dataclass(frozen=True)
class RunRecord:
    """Outcome of :func:`run_scenario`: how many runs were done now, skipped, failed."""

    done: int
    skipped: int
    failed: int
    wall_time: float


def failed_record(case: Case, label: str, message: str, steps: int = 0) -> dict:
    """The record of a run that could not finish: tasks unconverged, the error kept."""
    tasks = [failed_task_row(case.id, label, task.name, k + 1) for k, task in enumerate(case.tasks)]
    run = failed_run_row(case.id, label, message, steps)
    return {"case": case.id, "strategy": label, "run": run, "tasks": tasks}


def run_one(
    case: Case, spec: StrategySpec, keep_trace: bool = False
) -> tuple[dict, pd.DataFrame | None]:
    """Simulate one (case, strategy) pair; never raises for a strategy's fault.

    Returns the record (``run`` row and ``tasks`` rows) and, if asked, the trace table. An
    exception (or ``SystemExit``) from building or running the strategy gives a failed record.
    """
    try:
        trace = simulate(case, spec.build(), spec.label)
    except (Exception, SystemExit) as exc:
        detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
        return failed_record(case, spec.label, detail), None
    record = {
        "case": case.id,
        "strategy": spec.label,
        "run": run_metrics(trace),
        "tasks": task_metrics(trace),
    }
    return record, trace.to_frame() if keep_trace else None


def _select(scenario: Scenario, strategies: Iterable[str] | None, case_ids: Iterable[str] | None):
    from ..strategies.registry import StrategyError

    specs = scenario.strategies
    if strategies is not None:
        wanted = list(strategies)
        labels = [s.label for s in specs]
        unknown = [w for w in wanted if w not in labels]
        if unknown:
            raise StrategyError(
                f"strategies {unknown} are not in {scenario.path.name}; it has: {', '.join(labels)}"
            )
        specs = [s for s in specs if s.label in wanted]
    cases = scenario.cases
    if case_ids is not None:
        wanted = list(case_ids)
        ids = {c.id for c in cases}
        unknown = [w for w in wanted if w not in ids]
        if unknown:
            span = f"{cases[0].id!r}..{cases[-1].id!r}" if len(cases) > 1 else repr(cases[0].id)
            raise ScenarioError(
                f"{scenario.path.name}: cases {unknown} are not in this scenario (it has "
                f"{len(cases)} case(s): {span}; a random suite grows with --cases)"
            )
        cases = [c for c in cases if c.id in wanted]
    return cases, specs


def run_scenario(
    scenario: Scenario,
    out: str | os.PathLike,
    jobs: int | None = None,
    rerun: bool = False,
    strategies: Iterable[str] | None = None,
    case_ids: Iterable[str] | None = None,
    keep_traces: bool = False,
    progress: bool = True,
) -> RunRecord:
    """Run the selected (case, strategy) pairs of ``scenario`` into the folder ``out``.

    Parameters
    ----------
    jobs
        Worker processes (default: the number of CPUs; 1 runs in this process).
    rerun
        Recompute runs that are already saved.
    strategies, case_ids
        Restrict to these strategy labels / case ids.
    keep_traces
        Also save every run's time history.
    """
    store = ResultStore(out, scenario=scenario.sha256)
    cases, specs = _select(scenario, strategies, case_ids)
    pairs = [(c, s) for c in cases for s in specs]
    todo = [(c, s) for c, s in pairs if rerun or not store.is_done(c.id, s.label)]
    skipped = len(pairs) - len(todo)
    jobs = max(1, jobs or os.cpu_count() or 1)
    start = time.perf_counter()
    failed = 0
    bar = tqdm(total=len(todo), disable=not progress, unit="run", desc=scenario.name)

    def finish(record: dict, frame: pd.DataFrame | None) -> None:
        nonlocal failed
        if frame is not None:
            store.save_trace(record["case"], record["strategy"], frame)
        store.save(record)  # last: a run counts as done only when its trace is saved too
        failed += record["run"]["status"] != "ok"
        bar.update()

    try:
        if jobs == 1 or len(todo) <= 1:
            for case, spec in todo:
                finish(*run_one(case, spec, keep_traces))
        else:
            _run_parallel(todo, jobs, keep_traces, finish)
    finally:
        bar.close()
    return RunRecord(len(todo), skipped, failed, time.perf_counter() - start)


Finish = Callable[[dict, "pd.DataFrame | None"], None]


def _ignore_sigint() -> None:
    """Worker initializer: Ctrl-C is the main process's business (no worker tracebacks)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _pool(jobs: int) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_ignore_sigint)  # fmt: skip


def _abandon(pool: ProcessPoolExecutor) -> None:
    """Cancel pending work and stop the workers now (they ignore SIGINT)."""
    terminate = getattr(pool, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
        return
    # before 3.14 there is no public way: take the processes before shutdown forgets them
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:  # gone before we return: no run goes on behind the caller's back
        process.join(timeout=5)


def _outcome(fut: Future, case: Case, spec: StrategySpec):
    """The result of a finished future; None if its worker died (the pool is broken)."""
    try:
        return fut.result()
    except BrokenProcessPool:
        return None
    except (Exception, SystemExit) as exc:  # e.g. a result that cannot be unpickled
        return failed_record(case, spec.label, f"run failed in its worker: "
                             f"{type(exc).__name__}: {exc}"), None  # fmt: skip


def _run_parallel(todo, jobs: int, keep_traces: bool, finish: Finish) -> None:
    queue = deque(todo)
    while queue:
        for case, spec in _run_pool(queue, jobs, keep_traces, finish):
            _run_alone(case, spec, keep_traces, finish)


def _run_pool(queue: deque, jobs: int, keep_traces: bool, finish: Finish) -> list:
    """Run from ``queue`` until it is empty or the pool breaks; returns the runs it lost."""
    lost: list[tuple[Case, StrategySpec]] = []
    pool = _pool(jobs)
    try:
        running: dict[Future, tuple[Case, StrategySpec]] = {}
        while running or (queue and not lost):
            while queue and not lost and len(running) < 2 * jobs:
                case, spec = queue.popleft()
                try:
                    running[pool.submit(run_one, case, spec, keep_traces)] = (case, spec)
                except BrokenProcessPool:
                    lost.append((case, spec))
            if not running:
                break
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in finished:
                case, spec = running.pop(fut)
                outcome = _outcome(fut, case, spec)
                if outcome is None:
                    lost.append((case, spec))
                else:
                    finish(*outcome)
    except BaseException:
        _abandon(pool)
        raise
    pool.shutdown(wait=True)
    return lost


def _run_alone(case: Case, spec: StrategySpec, keep_traces: bool, finish: Finish) -> None:
    """Retry a run whose worker died, alone in a fresh worker; failed if it dies again."""
    pool = _pool(1)
    try:
        outcome = _outcome(pool.submit(run_one, case, spec, keep_traces), case, spec)
    except BaseException:
        _abandon(pool)
        raise
    pool.shutdown(wait=True)
    if outcome is None:
        outcome = failed_record(case, spec.label, "worker process died (crash), twice: once "
                                "in the pool and once alone"), None  # fmt: skip
    finish(*outcome)
