"""Run every selected strategy on every case of a scenario, resumably.

Each (case, strategy) run is independent and deterministic, so the metric tables do not depend
on the executor or the number of workers. Runs execute in worker processes: a local pool
(:mod:`.process_pool`, also for ``jobs = 1``, so that time limits hold and a crash is contained)
or a Dask cluster (:mod:`.dask_executor`); this process alone saves a finished run, at
once (:mod:`hqp_compare.storage`) and a rerun of the same command skips it. An exception inside
a run is recorded as a failed run with its message and the suite goes on.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from tqdm import tqdm

from ..errors import ScenarioError, StrategyError, UsageError
from ..kernels.backend import get_backend
from ..scenario.loader import Scenario, StrategySpec
from ..simulation import Trace
from ..simulation.diagnostics import case_warnings
from ..storage import ResultStore, point_name
from ..storage.memory_store import Store
from .limits import Limits
from .process_pool import run_in_workers, worker_count
from .worker import Job, failed_case_record, run_tags

#: The executors of :func:`run_scenario`.
EXECUTORS = ("local", "dask")


@dataclass(frozen=True)
class RunRecord:
    """Outcome of :func:`run_scenario`: how many runs were done now, skipped, failed."""

    done: int
    skipped: int
    failed: int
    wall_time: float


#: The most cases one run takes when it runs them all (a huge suite's cases are built only
#: when picked with ``--case``): its list of runs is made before the first one starts.
MAX_CASES = 10_000


def select_runs(
    scenario: Scenario, strategies: Iterable[str] | None, case_ids: Iterable[str] | None
) -> tuple[list[int], list[StrategySpec]]:
    """The indices of the selected cases (none is built) and the selected strategies; a
    StrategyError or ScenarioError for a label or case id the scenario does not have."""
    specs = scenario.strategies
    if strategies is not None:
        wanted = list(strategies)
        labels = [s.label for s in specs]
        unknown = [w for w in wanted if w not in labels]
        if unknown:
            raise StrategyError(
                f"strategies {unknown} are not in {scenario.source}; it has: {', '.join(labels)}"
            )
        specs = [s for s in specs if s.label in wanted]
    cases = scenario.cases
    if case_ids is None:
        if len(cases) > MAX_CASES:
            raise ScenarioError(
                f"{scenario.source}: {len(cases):,} cases are more than the {MAX_CASES:,} one "
                "run takes at once (as a sweep's grid points are capped): split the suite "
                "into seeds, or pick cases with --case"
            )
        return list(range(len(cases))), specs
    wanted = list(dict.fromkeys(case_ids))
    found = {w: cases.index_of(w) for w in wanted}
    unknown = [w for w, i in found.items() if i is None]
    if unknown:
        ids = cases.ids
        span = f"{ids[0]!r}..{ids[-1]!r}" if len(ids) > 1 else repr(ids[0])
        raise ScenarioError(
            f"{scenario.source}: cases {unknown} are not in this scenario (it has "
            f"{len(cases)} case(s): {span}; a random suite grows with --cases)"
        )
    return sorted(i for i in found.values() if i is not None), specs


def _point(values: dict) -> dict:
    """The ``point`` entry of a case spec in a sweep (none without one)."""
    return {"point": values} if values else {}


def run_scenario(
    scenario: Scenario,
    out: str | os.PathLike | Store,
    jobs: int | None = None,
    rerun: bool = False,
    strategies: Iterable[str] | None = None,
    case_ids: Iterable[str] | None = None,
    keep_traces: bool = False,
    progress: bool = True,
    run_timeout: float | None = None,
    step_timeout: float | None = None,
    keep_cases: bool | None = None,
    executor: str = "local",
    scheduler: str | None = None,
    progress_bar: Callable[..., tqdm] = tqdm,
) -> RunRecord:
    """Run the selected (case, strategy) pairs of ``scenario`` into the folder ``out`` (or the
    store ``out``, such as a :class:`~hqp_compare.storage.memory_store.MemoryStore`), at every
    point of its sweep.

    A sweep's run is one (grid point, case, strategy), where the point counts only the
    scenario's axes and the strategy's own (a solver axis of ``hqp`` multiplies hqp's runs
    only). ``strategies`` and ``case_ids`` select across every point.

    Parameters
    ----------
    jobs
        Worker processes (default: the number of CPUs), also for ``jobs = 1``; with a
        ``scheduler`` the cluster's workers are used instead.
    rerun
        Recompute runs that are already saved.
    strategies, case_ids
        Restrict to these strategy labels / case ids.
    keep_traces
        Also save every run's time history.
    run_timeout, step_timeout
        Time limits [s] of a run and of one of its steps; a run over them is stopped and
        recorded as failed (see :mod:`.process_pool` and :mod:`.dask_executor`).
    keep_cases
        Record each case run in ``cases.jsonl`` (default: for random suites and multi-case
        scenarios), with its ``warnings`` (:mod:`hqp_compare.simulation.diagnostics`).
        Cases are built only when one of their runs is to be done; a case that cannot be
        generated gives failed runs naming the reason, and the suite goes on.
    executor
        ``"local"`` (a process pool) or ``"dask"`` (a local Dask cluster of ``jobs`` workers,
        or the one at ``scheduler``, e.g. ``"tcp://host:8786"``).
    progress_bar
        The progress bar's class (a tqdm; its notebook widget in Jupyter).
    """
    if executor not in EXECUTORS:
        raise UsageError(f"executor must be one of {', '.join(EXECUTORS)}, got {executor!r}")
    if scheduler is not None and executor != "dask":
        raise UsageError("a Dask scheduler address needs the dask executor (--executor dask)")
    if executor == "dask":
        from .dask_executor import require_dask

        require_dask()  # before any work: one line naming the fix
    if keep_cases is None:
        keep_cases = (scenario.seed is not None or len(scenario.cases) > 1
                      or scenario.sweep is not None)  # fmt: skip
    store: Store = (ResultStore(out, scenario=scenario.sha256)
                    if isinstance(out, (str, os.PathLike)) else out)  # fmt: skip
    indices, specs = select_runs(scenario, strategies, case_ids)
    todo: list[Job] = []
    unbuilt: list[dict] = []  # records of runs whose case could not be generated
    built: list[dict] = []  # specs of the cases built now, for cases.jsonl
    total = 0
    seen: set[tuple[int, str]] = set()  # (case, point name) already listed
    backend = get_backend()  # every job's (Job.backend), whatever the workers' own default
    for at in scenario.points:
        check = bool(at.settings.get("priority_check", True))
        variants = [(part, spec, run_tags(spec, backend, check))
                    for s in specs for part, spec in at.variants(s)]  # fmt: skip
        for i in indices:
            values = scenario.values_for(at.values, i)  # the axes this case is swept over
            key = (i, point_name(values))
            if key in seen:
                continue  # e.g. a file's own case at another value of random.limits.*
            seen.add(key)
            total += len(variants)
            cid = at.cases.ids[i]
            missing = [(part, spec, tags) for part, spec, tags in variants if rerun
                       or not store.is_done(cid, spec.label, {**values, **part}, tags,
                                            keep_traces)]  # fmt: skip
            if not missing:
                continue
            try:
                case = at.cases[i]
            except ScenarioError as exc:
                unbuilt += [failed_case_record(cid, spec.label, f"case not generated: {exc}",
                                               {**values, **part}, tags)
                            for part, spec, tags in missing]  # fmt: skip
                built.append({"id": cid, "error": str(exc), **_point(values)})
                continue
            warnings = case_warnings(case)  # with the case: a resume keeps them
            built.append({**case.spec(), **({"warnings": warnings} if warnings else {}),
                          **_point(values)})  # fmt: skip
            todo += [Job(case, spec, {**values, **part}, backend, tags)
                     for part, spec, tags in missing]  # fmt: skip
    if keep_cases:
        store.update_cases(built)
    skipped = total - len(todo) - len(unbuilt)
    jobs = worker_count(jobs)
    start = time.perf_counter()
    failed = 0
    bar = progress_bar(total=len(todo) + len(unbuilt), disable=not progress, unit="run",
                       desc=scenario.name)

    def finish(record: dict, trace: Trace | None) -> None:
        nonlocal failed
        if trace is not None:
            store.save_trace(record["case"], record["strategy"], trace.to_frame(),
                             record.get("point"))  # fmt: skip
        store.save(record)  # last: a run counts as done only when its trace is saved too
        failed += record["run"]["status"] != "ok"
        bar.update()

    try:
        for record in unbuilt:
            finish(record, None)
        limits = Limits(run_timeout, step_timeout)
        if executor == "dask":
            from .dask_executor import run_in_dask

            run_in_dask(todo, jobs, keep_traces, finish, limits, scheduler)
        else:
            run_in_workers(todo, jobs, keep_traces, finish, limits, notice=progress)
    finally:
        bar.close()
    return RunRecord(len(todo) + len(unbuilt), skipped, failed, time.perf_counter() - start)
