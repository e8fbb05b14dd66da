"""The report of a results folder: the tables rebuilt from its run records, the gathered
traces, ``report.md`` and the figures (a single case: the paper-style report; a suite: the
aggregates of :mod:`.suite_report`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import pandas as pd

from ..errors import ResultsError
from ..metrics.aggregate import SHIFT
from ..schema import RUN_SCHEMA, TASK_SCHEMA
from ..simulation.diagnostics import folder_warnings
from ..simulation.trace import joint_names_of, named_trace
from ..storage import ResultStore, atomic_write
from ..storage.guard import check_no_links
from ..storage.results_folder import missing_records, read_csv_table, read_parquet_table
from .figures import plot_paper_figures
from .markdown import in_order, strategy_labels, write_run_report
from .robot_figures import plot_robot_runs
from .suite_report import write_suite_report
from .sweep_report import Axis, axes_from_manifest, write_sweep_report


@dataclass
class FolderReport:
    """What :func:`write_results` wrote: the tables, the aggregates (the suite's, or a
    sweep's tables with its ``ranking``; None for a single case), the swept axes (empty
    without a sweep) and one message per broken run record left out."""

    tasks: pd.DataFrame
    runs: pd.DataFrame
    aggregates: dict[str, pd.DataFrame] | None
    broken: list[str] = field(default_factory=list)
    axes: list[Axis] = field(default_factory=list)
    missing: int = 0


def read_manifest(out: Path) -> dict:
    """``out/manifest.json``; ResultsError if ``out`` is not a results folder."""
    manifest = ResultStore(out).manifest()
    if manifest is None:
        raise ResultsError(f"{out} has no manifest.json: not a folder written by 'hqp-compare run'")
    return manifest


def read_tables(store: ResultStore, axes: list[str]
                ) -> tuple[pd.DataFrame, pd.DataFrame, list[str]]:  # fmt: skip
    """The tables (with the swept columns ``axes``) from the run records or, when ``runs/``
    was removed, from the Parquet (else CSV) files; and the messages of the broken records
    left out."""
    out = store.root
    if (out / "runs").is_dir():
        records, broken = store.records()
        return *ResultStore.tables_of(records, axes), broken
    if (out / "tasks.parquet").is_file() and (out / "runs.parquet").is_file():
        return (read_parquet_table(out / "tasks.parquet", TASK_SCHEMA),
                read_parquet_table(out / "runs.parquet", RUN_SCHEMA), [])  # fmt: skip
    if (out / "tasks.csv").is_file() and (out / "runs.csv").is_file():
        return read_csv_table(out / "tasks.csv", TASK_SCHEMA), read_csv_table(
            out / "runs.csv", RUN_SCHEMA), []  # fmt: skip
    raise ResultsError(f"{out} holds no results (no runs/ folder nor tasks.csv and runs.csv)")


def write_results(
    out: Path, manifest: dict, *, traces: bool, shift: float | None = None, figures: bool = True
) -> FolderReport:
    """Write the tables and the report of ``out``; returns what was written.

    A single-case folder gets ``report.md`` with both tables and the paper-style figures (when
    traces are saved); a multi-case folder gets the suite report
    (:func:`~hqp_compare.reporting.suite_report.write_suite_report`), a sweep the sweep
    report. With ``traces`` the saved time histories of a scenario without a sweep are also
    gathered into ``traces.parquet``. ``figures`` False writes no figure (the tables and
    ``report.md`` only, its header saying so; figures already in ``out`` are left as they
    are). Records that do not parse or belong to another scenario are left out and named in
    :attr:`FolderReport.broken`. The report's header lists the folder's warnings
    (:func:`~hqp_compare.simulation.diagnostics.folder_warnings`).
    """
    scenario = manifest.get("scenario") or {}
    store = ResultStore(out, scenario=scenario.get("sha256"))
    check_no_links(out)
    axes = axes_from_manifest(manifest)
    tasks, runs, broken = read_tables(store, [a.key for a in axes])
    if broken:  # said in the report's header (header_lines), as the folder's state is
        manifest = {**manifest, "left_out": len(broken)}
    missing = missing_records(manifest, len(runs))
    if missing:  # records deleted since the run ended: the folder is not complete
        manifest = {**manifest, "complete": False, "missing": missing}
    warnings = folder_warnings(manifest, store.case_specs(), tasks, runs)
    if warnings:  # recomputed from the folder: its cases' warnings and the tables
        manifest = {**manifest, "warnings": warnings}
    if not figures:  # said in the report's header: figures in the folder are not this report's
        manifest = {**manifest, "figures_not_drawn": True}
    for name, table in (("tasks", tasks), ("runs", runs)):
        atomic_write(out / f"{name}.csv", partial(table.to_csv, index=False))
        atomic_write(out / f"{name}.parquet", partial(table.to_parquet, index=False))
    # a sweep's traces stay one file per run (traces/<point>/<case>/<strategy>.parquet): they
    # are never all held in memory
    frame = store.traces(broken) if traces and not axes else pd.DataFrame()
    if not frame.empty:
        atomic_write(out / "traces.parquet", lambda tmp: frame.to_parquet(tmp, index=False))
    horizon = (scenario.get("settings") or {}).get("horizon")
    if axes:
        tables = write_sweep_report(out, tasks, runs, manifest, axes, _horizon(out, horizon),
                                    figures=figures)  # fmt: skip
        return FolderReport(tasks, runs, tables, broken, axes, missing)
    if scenario.get("cases") == 1:
        written: list[str] = []
        if figures and not frame.empty:
            first = tasks[tasks["strategy"] == tasks["strategy"].iloc[0]]
            first = first.sort_values("priority", kind="stable")
            names, priorities = first["task"].tolist(), first["priority"].tolist()
            case = scenario.get("case") or {}
            frame = named_trace(frame, names, priorities, joint_names_of(case))  # format 2
            frame = in_order(frame, strategy_labels(manifest))
            paths = plot_paper_figures(frame, names, priorities, out / "figures")
            stick = plot_robot_runs(frame, case, out / "figures" / "robot.png")
            paths = ([stick] if stick is not None else []) + paths
            written = [str(p.relative_to(out)) for p in paths]
        write_run_report(out, tasks, runs, manifest, written)
        return FolderReport(tasks, runs, None, broken, missing=missing)
    shift = SHIFT if shift is None else shift
    groups = {cid: p["targets"] for cid, p in store.case_params().items() if "targets" in p}
    agg = write_suite_report(out, tasks, runs, manifest, _horizon(out, horizon), shift=shift,
                             groups=groups or None, figures=figures)  # fmt: skip
    return FolderReport(tasks, runs, agg, broken, missing=missing)


def _horizon(out: Path, horizon: object) -> float:
    """The manifest's horizon [s]; ResultsError when it gives none."""
    if not isinstance(horizon, (int, float)) or not horizon > 0:
        raise ResultsError(f"{out}/manifest.json gives no horizon (scenario.settings.horizon)")
    return float(horizon)
