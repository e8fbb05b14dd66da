"""Run a scenario: the machinery behind :func:`hqp_compare.run` and ``hqp-compare run``.

:func:`execute` runs a loaded scenario into a results folder (locked, resumable, with its
manifest, tables and report, exactly as the CLI does) or in memory; :func:`run` is the public
call, taking a scenario as a file, as Python data or loaded, and strategies of any kind.
"""

from __future__ import annotations

import inspect
import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..errors import UsageError
from ..main_module import leave_if_importing_main
from ..scenario.loader import Scenario, StrategySpec, scenario_summary
from ..strategies.base import Strategy
from ..strategies.contained import load_limit
from .errors import public
from .results import Results, TraceItem
from .scenario_builder import ScenarioLike, as_scenario
from .strategies import add_strategies, spec_summary, split_strategies

#: How an error names an option: ``option(name)``, or ``option(name, value)`` for a setting.
Option = Callable[..., str]

#: A strategy as :func:`run` accepts it.
StrategyLike = str | type[Strategy] | Strategy | StrategySpec


def python_option(name: str, value: object = None) -> str:
    """``jobs``, ``executor='dask'``: options as Python keywords."""
    return name if value is None else f"{name}={value!r}"


def cli_option(name: str, value: object = None) -> str:
    """``--jobs``, ``--executor dask``: options as command-line flags."""
    flag = "--" + name.replace("_", "-")
    return flag if value is None else f"{flag} {value}"


def progress_bar() -> Callable[..., Any]:
    """tqdm's notebook widget where it can show one (a Jupyter kernel with ipywidgets), else
    its text bar."""
    from importlib.util import find_spec

    if find_spec("ipywidgets") is None:
        from tqdm import tqdm
    else:
        from tqdm.auto import tqdm
    return tqdm


def _check_types(fn: Callable[..., Any], **options: tuple[object, type | tuple[type, ...]]) -> None:
    """UsageError naming the first option ``name=(value, types)`` of ``fn`` whose value is not
    of ``types`` (a bool is not an int here); None passes where it is the parameter's default
    only (elsewhere it would quietly mean False)."""
    parameters = inspect.signature(fn).parameters
    for name, (value, types) in options.items():
        wanted = types if isinstance(types, tuple) else (types,)
        wrong_bool = isinstance(value, bool) and bool not in wanted
        if value is None and parameters[name].default is None:
            continue
        if value is None or wrong_bool or not isinstance(value, wanted):
            kinds = " or ".join(t.__name__ for t in wanted)
            raise UsageError(f"{name} must be {kinds}, got {value!r}")


def check_options(*, jobs: int | None, run_timeout: float | None, step_timeout: float | None,
                  executor: str, scheduler: str | None,
                  option: Option = python_option) -> None:  # fmt: skip
    """UsageError (naming the option as ``option`` writes it) for a bad setting; a missing
    Dask a one-line error naming the fix, before anything is loaded or written."""
    from ..runner.process_pool import WORKER_MEMORY, max_jobs, physical_memory
    from ..runner.suite import EXECUTORS

    if jobs is not None and jobs < 1:
        raise UsageError(f"{option('jobs')} must be >= 1, got {jobs}")
    if jobs is not None and scheduler is None and jobs > max_jobs():
        memory = physical_memory()
        held = "" if memory is None else f" and this machine has {memory / 2**30:.3g} GiB"
        raise UsageError(f"{option('jobs')} {jobs:,} is more worker processes than this "
                         f"machine can hold: each is a Python process of about "
                         f"{WORKER_MEMORY // 2**20} MiB{held}; give at most "
                         f"{max_jobs():,}")  # fmt: skip
    for name, value in (("run_timeout", run_timeout), ("step_timeout", step_timeout)):
        if value is not None and not value > 0:
            raise UsageError(f"{option(name)} must be a positive number of seconds, got {value}")
    if executor not in EXECUTORS:
        raise UsageError(f"{option('executor')} must be one of {', '.join(EXECUTORS)}, got "
                         f"{executor!r}")  # fmt: skip
    if scheduler is not None and executor != "dask":
        raise UsageError(f"{option('scheduler')} needs {option('executor', 'dask')}")
    if executor == "dask":
        from ..runner.dask_executor import check_scheduler_address, require_dask

        distributed = require_dask()
        if scheduler is not None:
            check_scheduler_address(distributed, scheduler)


def execute(
    scenario: Scenario,
    *,
    out: str | os.PathLike | None,
    selected: Sequence[str] | None = None,
    case_ids: Sequence[str] | None = None,
    jobs: int | None = None,
    rerun: bool = False,
    traces: bool | None = None,
    progress: bool = True,
    executor: str = "local",
    scheduler: str | None = None,
    run_timeout: float | None = None,
    step_timeout: float | None = None,
    figures: bool = True,
    option: Option = python_option,
    command: str | None = None,
    bar: Callable[..., Any] | None = None,
) -> Results:
    """Run the ``selected`` strategies (default: all) of ``scenario`` on its cases (or
    ``case_ids``) into the results folder ``out``, or in memory when ``out`` is None.

    A folder is written as by ``hqp-compare run``: its lock held throughout, its manifest
    checked against the scenario (a resume of the same scenario skips the saved runs), then
    the tables and the report (its figures unless ``figures`` is False). Traces are kept by
    default for a single case. ``command`` replaces the manifest's command line; ``bar`` is
    the progress bar's class (default: tqdm's text bar).
    """
    from tqdm import tqdm

    from ..kernels.backend import get_backend
    from ..reporting import build_manifest, write_manifest
    from ..reporting.folder_report import write_results
    from ..runner import run_scenario
    from ..runner.suite import select_runs
    from ..storage import FolderLock, ResultStore, check_output_kind, writable_folder
    from ..storage.guard import check_no_links

    keep_traces = len(scenario.cases) == 1 if traces is None else traces
    summary = scenario_summary(scenario)
    summary["strategies"] = [spec_summary(s) for s in scenario.strategies]
    settings = dict(jobs=jobs, traces=keep_traces, strategies_selected=selected,
                    cases_selected=case_ids, executor=executor, scheduler=scheduler,
                    backend=get_backend(), run_timeout=run_timeout,
                    step_timeout=step_timeout)  # fmt: skip
    options = dict(jobs=jobs, rerun=rerun, strategies=selected, case_ids=case_ids,
                   keep_traces=keep_traces, progress=progress, run_timeout=run_timeout,
                   step_timeout=step_timeout, executor=executor, scheduler=scheduler,
                   progress_bar=bar or tqdm)  # fmt: skip

    def manifest() -> dict:
        made = build_manifest(summary, **settings)
        if command is not None:
            made["command"] = command
        return made

    if out is None:
        return _in_memory(scenario, manifest(), options)
    folder = writable_folder(Path(out), what=option("out"))
    check_output_kind(folder, bench=False, what=option("out"))
    with FolderLock(folder):
        store = ResultStore(folder, scenario=scenario.sha256)
        made = manifest()
        store.check_resume(summary)
        check_no_links(folder)
        store.remove_temporaries()
        _, specs = select_runs(scenario, selected, case_ids)  # a wrong label marks nothing
        left = _pending(store.manifest())  # what a call that did not finish left
        this = _selection([s.label for s in specs], case_ids)  # labels: an added strategy
        # is not in the next call's scenario
        _mark(made, this if left is None else _union(left, this))  # until this call ends
        write_manifest(folder, made)
        record = run_scenario(scenario, folder, **options)  # type: ignore[arg-type]
        _mark(made, None if left is None or _covers(this, left) else left)
        write_manifest(folder, made)
        report = write_results(folder, made, traces=keep_traces, figures=figures)
        made["records"] = len(report.runs)  # a record deleted later makes it incomplete
        write_manifest(folder, made)
    from .loading import folder_results

    return folder_results(folder, made, (report.tasks, report.runs, report.broken),
                          run_record=record)  # fmt: skip


#: A selection of runs: (strategy labels, case ids), None for all.
Selection = tuple[list[str] | None, list[str] | None]


def _selection(strategies: Sequence[str] | None, cases: Sequence[str] | None) -> Selection:
    return (None if strategies is None else list(strategies),
            None if cases is None else list(cases))  # fmt: skip


def _pending(manifest: dict | None) -> Selection | None:
    """The selection of runs a call into the folder began and did not finish (the
    manifest's ``pending``; all runs for a manifest marked incomplete without one), or None."""
    if manifest is None or manifest.get("complete") is not False:
        return None
    pending = manifest.get("pending") or {}
    return _selection(pending.get("strategies"), pending.get("cases"))


def _union(a: Selection, b: Selection) -> Selection:
    """A selection holding both (labels and ids joined: it may hold more)."""
    return _selection(*(None if x is None or y is None else sorted({*x, *y})
                        for x, y in zip(a, b, strict=True)))  # fmt: skip


def _covers(a: Selection, b: Selection) -> bool:
    """Whether selection ``a`` holds every run of ``b``."""
    return all(x is None or (y is not None and set(y) <= set(x)) for x, y in zip(a, b, strict=True))


def _mark(manifest: dict, pending: Selection | None) -> None:
    """Set the manifest's ``complete`` and ``pending`` (the runs begun and not known to be
    finished: a call's own until it ends, and those of an earlier call it does not cover)."""
    manifest["complete"] = pending is None
    manifest["pending"] = (None if pending is None
                           else {"strategies": pending[0], "cases": pending[1]})  # fmt: skip


def _in_memory(scenario: Scenario, manifest: dict, options: dict) -> Results:
    """Run into a :class:`~hqp_compare.storage.memory_store.MemoryStore`."""
    from ..metrics.sweep import axes_from_manifest
    from ..runner import run_scenario
    from ..storage import ResultStore
    from ..storage.memory_store import MemoryStore

    store = MemoryStore()
    record = run_scenario(scenario, store, **options)
    records = store.records()
    tasks, runs = ResultStore.tables_of(records, [a.key for a in axes_from_manifest(manifest)])
    traces = [TraceItem(case, label, store.runs[case, label, point]["point"], frame.copy)
              for (case, label, point), frame in sorted(store.traces.items())]  # fmt: skip
    return Results(tasks, runs, manifest, case_specs=store.case_specs(), traces=traces,
                   records=records, run_record=record)  # fmt: skip


@public
def run(
    scenario: ScenarioLike,
    *,
    strategies: StrategyLike | Iterable[StrategyLike] | None = None,
    out: str | os.PathLike | None = None,
    jobs: int | None = None,
    cases: int | None = None,
    case_ids: Iterable[str] | None = None,
    seed: int | None = None,
    rerun: bool = False,
    traces: bool | None = None,
    progress: bool = True,
    executor: str = "local",
    scheduler: str | None = None,
    run_timeout: float | None = None,
    step_timeout: float | None = None,
    figures: bool = True,
) -> Results:
    """Run every selected strategy on every case of ``scenario``; returns the :class:`Results`.

    Parameters
    ----------
    scenario
        A scenario file (TOML), a dict in the grammar of scenario files (NumPy arrays
        allowed; it hashes like the same file), or a loaded
        :class:`~hqp_compare.scenario.Scenario`.
    strategies
        Labels of the scenario's strategies select them (like ``--strategies``; default: all);
        anything else is added (like ``--strategy``) and always runs: a registered name, a
        ``"file.py:Class k=v"`` or ``"module:Class"`` spec, a Strategy class (built without
        arguments) or instance; a class or instance defined in a notebook travels to the
        worker processes by cloudpickle.
    out
        The results folder, written (and resumed) as by ``hqp-compare run``; None keeps the
        results in memory.
    jobs
        Worker processes (default: all CPUs); runs always execute in workers.
    cases, seed
        Size and seed of a random suite, overriding the scenario's.
    case_ids
        Run only these cases.
    rerun
        Recompute runs already saved in ``out``.
    traces
        Keep the time histories (default: for a single case only).
    progress
        Show a progress bar (a notebook widget where tqdm supports it).
    executor, scheduler
        ``"local"`` (a process pool) or ``"dask"`` (a local Dask cluster of ``jobs`` workers,
        or the one at ``scheduler``, e.g. ``"tcp://host:8786"``).
    run_timeout, step_timeout
        Time limits [s] of a run and of one of its steps; a run over them is recorded as
        failed.
    figures
        Draw the report's figures into ``out`` (False: tables and ``report.md`` only, like
        ``--no-figures``; ``Results.report()`` or ``hqp-compare report`` draw them later).

    Raises
    ------
    HqpCompareError
        A :class:`~hqp_compare.errors.ScenarioError`, ``StrategyError``, ``ResultsError`` or
        ``UsageError`` with the one-line message the CLI prints.
    """
    leave_if_importing_main()  # a worker importing an unguarded script: the parent says so
    _check_types(run, jobs=(jobs, int), cases=(cases, int), seed=(seed, int),
                 rerun=(rerun, bool), traces=(traces, bool), progress=(progress, bool),
                 executor=(executor, str),
                 scheduler=(scheduler, str), run_timeout=(run_timeout, (int, float)),
                 step_timeout=(step_timeout, (int, float)), figures=(figures, bool),
                 out=(out, (str, os.PathLike)))  # fmt: skip
    check_options(jobs=jobs, run_timeout=run_timeout, step_timeout=step_timeout,
                  executor=executor, scheduler=scheduler)  # fmt: skip
    with load_limit(run_timeout):  # plugin code at load: bounded as a run is
        loaded = as_scenario(scenario, cases=cases, seed=seed)
    loaded = replace(loaded, strategies=list(loaded.strategies))  # the caller's stays as it is
    if strategies is None:
        items: list[StrategyLike] = []
    elif isinstance(strategies, (str, type, Strategy, StrategySpec)):
        items = [strategies]
    elif isinstance(strategies, Iterable):
        items = list(strategies)
    else:
        raise UsageError(f"strategies must be a strategy or a list of them, got {strategies!r}")
    if isinstance(case_ids, str):
        case_ids = [case_ids]  # one id, not its characters
    selected, specs = split_strategies(loaded, items)
    with load_limit(run_timeout):
        added = add_strategies(loaded, specs, what="strategy")
    return execute(loaded, out=out, selected=[*selected, *added] if selected else None,
                   case_ids=None if case_ids is None else list(case_ids), jobs=jobs,
                   rerun=rerun, traces=traces, progress=progress, executor=executor,
                   scheduler=scheduler, run_timeout=run_timeout, step_timeout=step_timeout,
                   figures=figures, command=f"hqp_compare.run({loaded.source!r})",
                   bar=progress_bar())  # fmt: skip
