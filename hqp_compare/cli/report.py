"""``hqp-compare report``: rebuild the tables, aggregates, figures and report of a results folder.

``hqp-compare run`` ends with the same
:func:`~hqp_compare.reporting.folder_report.write_results`, so ``report`` on a finished folder
reproduces its output; on a folder whose run was interrupted it reports what is saved.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..errors import UsageError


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


def run(args: argparse.Namespace) -> int:
    from ..reporting.folder_report import read_manifest, write_results
    from ..reporting.markdown import INCOMPLETE, missing_text
    from ..storage import FolderLock, writable_folder

    out: Path = args.results
    if not 0 <= args.shift_ms < math.inf:
        raise UsageError(f"--shift-ms must be a finite number >= 0, got {args.shift_ms}")
    if out.exists() and not out.is_dir():
        raise UsageError(
            f"{out} is not a folder: give a results folder written by 'hqp-compare run'"
        )
    if not out.is_dir():
        raise UsageError(f"{out}: no such results folder")
    manifest = read_manifest(out)
    writable_folder(out, what="results folder")
    traces = (out / "traces").is_dir()
    with FolderLock(out):
        report = write_results(
            out, manifest, traces=traces, shift=args.shift_ms / 1e3, figures=not args.no_figures
        )
    for message in report.broken:
        print(f"hqp-compare report: warning: {message} (left out)", file=sys.stderr)
    if report.missing:
        print(f"hqp-compare report: warning: {missing_text(report.missing)}", file=sys.stderr)
    elif manifest.get("complete") is False:
        print(f"hqp-compare report: warning: {INCOMPLETE}", file=sys.stderr)
    print(f"{len(report.runs)} run(s), {report.tasks['case'].nunique()} case(s) -> "
          f"{out / 'report.md'}")  # fmt: skip
    return 0
