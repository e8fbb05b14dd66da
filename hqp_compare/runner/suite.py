"""Run every selected strategy on every case of a scenario, resumably.

Each (case, strategy) run is independent and deterministic, so the metric tables do not depend
on the number of worker processes. Runs execute in worker processes (:mod:`.process_pool`, also
for ``jobs = 1``, so that time limits hold and a crash is contained); a finished run is saved at
once (:mod:`hqp_compare.storage`) and a rerun of the same command skips it. An exception inside
a run is recorded as a failed run with its message and the suite goes on.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable
from dataclasses import dataclass

import pandas as pd
from tqdm import tqdm

from ..scenario.errors import ScenarioError
from ..scenario.loader import Scenario
from ..storage import ResultStore
from .process_pool import Limits, run_in_workers


@dataclass(frozen=True)
class RunRecord:
    """Outcome of :func:`run_scenario`: how many runs were done now, skipped, failed."""

    done: int
    skipped: int
    failed: int
    wall_time: float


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
    run_timeout: float | None = None,
    step_timeout: float | None = None,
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
    run_timeout, step_timeout
        Time limits [s] of a run and of one of its steps; a run over them is stopped and
        recorded as failed (see :mod:`.process_pool`).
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
        run_in_workers(todo, jobs, keep_traces, finish, Limits(run_timeout, step_timeout))
    finally:
        bar.close()
    return RunRecord(len(todo), skipped, failed, time.perf_counter() - start)
