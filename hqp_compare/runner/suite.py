"""Run every selected strategy on every case of a scenario, in parallel, resumably.

Each (case, strategy) run is independent and deterministic, so the metric tables do not depend
on the number of worker processes. A finished run is saved at once (see :mod:`.store`); a rerun
of the same command skips it. An exception inside a run is recorded as a failed run with its
message and the suite goes on; a worker process that dies is retried once, alone, and recorded
as failed if it dies again.
"""

from __future__ import annotations

import multiprocessing
import os
import time
import traceback
from collections.abc import Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

import numpy as np
import pandas as pd
from tqdm import tqdm

from ..metrics import run_metrics, task_metrics
from ..scenario.loader import Scenario, StrategySpec
from ..simulation import Case, Trace, simulate
from .store import ResultStore


@dataclass(frozen=True)
class RunRecord:
    """Outcome of :func:`run_scenario`: how many runs were done now, skipped, failed."""

    done: int
    skipped: int
    failed: int
    wall_time: float


def trace_frame(trace: Trace) -> pd.DataFrame:
    """A trace as a table: one row per sample ``t_0..t_N`` (``qdot`` and rates NaN at ``t_N``)."""
    N = trace.qdot.shape[0]

    def padded(a: np.ndarray) -> np.ndarray:
        return np.vstack((a, np.full((1, a.shape[1]), np.nan)))

    cols: dict[str, object] = {
        "case": trace.case_id,
        "strategy": trace.strategy,
        "step": np.arange(N + 1),
        "t": trace.t,
    }
    for j in range(trace.q.shape[1]):
        cols[f"q_{j + 1}"] = trace.q[:, j]
        cols[f"qdot_{j + 1}"] = padded(trace.qdot)[:, j]
    for k in range(len(trace.task_names)):
        cols[f"error_{k + 1}"] = trace.error_norm[:, k]
        cols[f"scale_{k + 1}"] = padded(trace.scales)[:, k]
    cols["step_time_us"] = np.append(trace.step_time * 1e6, np.nan)
    cols["failed"] = np.append(trace.failed, False)
    return pd.DataFrame(cols)


def failed_record(case: Case, label: str, message: str) -> dict:
    """The record of a run that could not finish: tasks unconverged, the error kept."""
    tasks = [
        {
            "case": case.id, "strategy": label, "task": task.name, "priority": k + 1,
            "converged": False, "convergence_time": np.nan, "final_error": np.nan,
            "iae": np.nan, "rise_steps": np.nan, "inversion_steps": np.nan,
            "direction_error": np.nan, "direction_error_max": np.nan,
        }  # fmt: skip
        for k, task in enumerate(case.tasks)
    ]
    run = {
        "case": case.id, "strategy": label, "status": "error", "steps": 0,
        "max_bound_violation": np.nan, "saturated_fraction": np.nan,
        "step_time_median_us": np.nan, "step_time_p99_us": np.nan, "failed_steps": 0,
        "error": message,
    }  # fmt: skip
    return {"case": case.id, "strategy": label, "run": run, "tasks": tasks}


def run_one(
    case: Case, spec: StrategySpec, keep_trace: bool = False
) -> tuple[dict, pd.DataFrame | None]:
    """Simulate one (case, strategy) pair; never raises for a strategy's fault.

    Returns the record (``run`` row and ``tasks`` rows) and, if asked, the trace table.
    """
    try:
        trace = simulate(case, spec.build(), spec.label)
    except Exception as exc:
        detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
        return failed_record(case, spec.label, detail), None
    record = {
        "case": case.id,
        "strategy": spec.label,
        "run": run_metrics(trace),
        "tasks": task_metrics(trace),
    }
    return record, trace_frame(trace) if keep_trace else None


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
            raise ValueError(f"cases {unknown} are not in this suite (ids like {cases[0].id!r})")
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
    store = ResultStore(out)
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


def _run_parallel(todo, jobs, keep_traces, finish) -> None:
    context = multiprocessing.get_context("spawn")
    retry = []
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        futures: dict[Future, tuple[Case, StrategySpec]] = {
            pool.submit(run_one, c, s, keep_traces): (c, s) for c, s in todo
        }
        try:
            while futures:
                finished, _ = wait(futures, return_when=FIRST_COMPLETED)
                for fut in finished:
                    pair = futures.pop(fut)
                    try:
                        finish(*fut.result())
                    except BrokenProcessPool:
                        retry.append(pair)
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    for case, spec in retry:  # a worker died: rerun each affected pair alone
        with ProcessPoolExecutor(max_workers=1, mp_context=context) as pool:
            try:
                finish(*pool.submit(run_one, case, spec, keep_traces).result())
            except BrokenProcessPool:
                finish(failed_record(case, spec.label, "worker process died (crash)"), None)
