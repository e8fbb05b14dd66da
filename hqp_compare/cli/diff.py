"""``hqp-compare diff A B``: compare two results folders of one scenario, run by run.

The comparison is :func:`hqp_compare.comparison.compare`; this verb parses the rules, prints
the Markdown report (and writes it to ``--out``) and turns the verdict into the exit code:
0 no regression, 1 regressions or runs in one folder only, 2 a user mistake.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_parser(sub) -> None:
    from ..comparison import METRICS

    p = sub.add_parser(
        "diff",
        help="compare two results folders of one scenario run by run; exit 1 on a regression",
        description="Match the runs of results folders A (before) and B (after) on case, "
        "strategy, task and any study columns, report the change of each metric per strategy "
        "and task as Markdown, and exit 1 when a task converged in A and not in B, a run "
        "finished in A and failed in B, a --fail-on rule fires, or a run or task is in one "
        "folder only.",
    )
    p.add_argument("a", type=Path, metavar="A", help="results folder before (the reference)")
    p.add_argument("b", type=Path, metavar="B", help="results folder after")
    p.add_argument("--fail-on", action="append", default=[], metavar="RULE",
                   help="regression rule METRIC>+X%%, METRIC>+X, METRIC<-X%% or METRIC<-X, "
                   "on the change of the metric per strategy and task, e.g. "
                   "'convergence_time>+5%%' or 'success<-0.05' (repeatable); METRIC is one of "
                   + ", ".join(METRICS))  # fmt: skip
    p.add_argument(
        "--per-run",
        action="store_true",
        help="list the offending runs (case, strategy, task, value in A and B)",
    )
    p.add_argument(
        "--allow-missing",
        action="store_true",
        help="runs or tasks in one folder only are listed but do not fail",
    )
    p.add_argument(
        "--allow-other-scenario",
        action="store_true",
        help="compare folders of different scenarios (sha256 or seed), matching "
        "their runs by case and strategy, e.g. after editing the scenario file",
    )
    p.add_argument("--out", type=Path, metavar="FILE.md", help="also write the report here")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..comparison import compare, load_folder, parse_rule, render_markdown
    from ..storage import atomic_write_text, writable_file

    rules = [parse_rule(text) for text in args.fail_on]
    if args.out is not None:
        writable_file(args.out, what="--out")
    comparison = compare(
        load_folder(args.a), load_folder(args.b), rules,
        allow_other_scenario=args.allow_other_scenario, allow_missing=args.allow_missing,
    )  # fmt: skip
    text = render_markdown(comparison, per_run=args.per_run)
    sys.stdout.write(text)
    if args.out is not None:
        atomic_write_text(args.out, text)
    if comparison.failures:
        print(f"hqp-compare diff: {'; '.join(comparison.failures)}", file=sys.stderr)
        return 1
    return 0
