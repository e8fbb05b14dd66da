"""``hqp-compare report``: rebuild the tables, aggregates, figures and report of a results folder.

``hqp-compare run`` ends with the same :func:`write_results`, so ``report`` on a finished folder
reproduces its output; on a folder whose run was interrupted it reports what is saved.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

from ..schema import RUN_SCHEMA, TASK_SCHEMA, read_table
from . import CLIError


def add_parser(sub) -> None:
    from ..metrics.aggregate import SHIFT

    p = sub.add_parser(
        "report",
        help="rebuild tables, aggregates, figures and report.md of a results folder",
        description="Rebuild tasks.csv and runs.csv from RESULTS/runs, then the report: for a "
        "suite, aggregates per strategy and priority level (aggregate_*.csv), performance "
        "profiles and box plots (figures/) and report.md; for a single case, the run report "
        "and its figures (from saved traces).",
    )
    p.add_argument("results", type=Path, help="results folder written by 'hqp-compare run'")
    p.add_argument("--shift-ms", type=float, default=SHIFT * 1e3,
                   help="shift of the shifted geometric mean and of the profile ratios, in ms "
                   "(default %(default)g, the qpbenchmark convention)")  # fmt: skip
    p.add_argument("--no-figures", action="store_true", help="tables and report.md only")
    p.set_defaults(func=run)


def read_manifest(out: Path) -> dict:
    """``out/manifest.json``; CLIError if ``out`` is not a results folder."""
    path = out / "manifest.json"
    if not path.is_file():
        raise CLIError(f"{out} has no manifest.json: not a folder written by 'hqp-compare run'")
    return json.loads(path.read_text())


def _tables(out: Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The tables from ``out/runs`` or, when that folder was removed, from the CSV files."""
    from ..storage import ResultStore

    if (out / "runs").is_dir():
        return ResultStore(out).tables()
    if (out / "tasks.csv").is_file() and (out / "runs.csv").is_file():
        return read_table(out / "tasks.csv", TASK_SCHEMA), read_table(out / "runs.csv", RUN_SCHEMA)
    raise CLIError(f"{out} holds no results (no runs/ folder nor tasks.csv and runs.csv)")


def write_results(
    out: Path, manifest: dict, *, traces: bool, shift: float | None = None, figures: bool = True
) -> tuple[pd.DataFrame, pd.DataFrame, dict[str, pd.DataFrame] | None]:
    """Write the tables and the report of ``out``; returns the tables and the suite aggregates.

    A single-case folder gets ``report.md`` with both tables and the paper-style figures (when
    traces are saved); a multi-case folder gets the suite report
    (:func:`~hqp_compare.reporting.suite_report.write_suite_report`). With ``traces`` the saved
    time histories are also gathered into ``traces.parquet``.
    """
    from ..metrics.aggregate import SHIFT
    from ..reporting import plot_paper_figures, write_run_report
    from ..reporting.suite_report import write_suite_report
    from ..storage import ResultStore, atomic_write

    store = ResultStore(out)
    tasks, runs = _tables(out)
    atomic_write(out / "tasks.csv", lambda tmp: tasks.to_csv(tmp, index=False))
    atomic_write(out / "runs.csv", lambda tmp: runs.to_csv(tmp, index=False))
    frame = store.traces() if traces else pd.DataFrame()
    if not frame.empty:
        atomic_write(out / "traces.parquet", lambda tmp: frame.to_parquet(tmp, index=False))
    scenario = manifest.get("scenario") or {}
    if scenario.get("cases") == 1:
        written: list[str] = []
        if figures and not frame.empty:
            first = tasks[tasks["strategy"] == tasks["strategy"].iloc[0]]
            names = first.sort_values("priority")["task"].tolist()
            paths = plot_paper_figures(frame, names, out / "figures")
            written = [str(p.relative_to(out)) for p in paths]
        write_run_report(out, tasks, runs, manifest, written)
        return tasks, runs, None
    horizon = (scenario.get("settings") or {}).get("horizon")
    if not isinstance(horizon, (int, float)) or not horizon > 0:
        raise CLIError(f"{out}/manifest.json gives no horizon (scenario.settings.horizon)")
    shift = SHIFT if shift is None else shift
    groups = {cid: p["targets"] for cid, p in store.case_params().items() if "targets" in p}
    agg = write_suite_report(out, tasks, runs, manifest, float(horizon), shift=shift,
                             groups=groups or None, figures=figures)  # fmt: skip
    return tasks, runs, agg


def run(args: argparse.Namespace) -> int:
    out: Path = args.results
    if not out.is_dir():
        raise CLIError(f"{out}: no such results folder")
    if not args.shift_ms >= 0:
        raise CLIError(f"--shift-ms must be >= 0, got {args.shift_ms}")
    manifest = read_manifest(out)
    traces = (out / "traces").is_dir()
    tasks, runs, _ = write_results(
        out, manifest, traces=traces, shift=args.shift_ms / 1e3, figures=not args.no_figures
    )
    print(f"{len(runs)} run(s), {tasks['case'].nunique()} case(s) -> {out / 'report.md'}")
    return 0
