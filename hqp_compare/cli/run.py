"""``hqp-compare run``: run a scenario file into a results folder."""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Iterable
from pathlib import Path

#: Failed runs listed at the end of a run (the rest are in runs.csv).
MAX_LISTED = 5


def add_parser(sub) -> None:
    p = sub.add_parser(
        "run",
        help="run a scenario (one case or a random suite) and write tables, report, figures",
        description="Run every selected strategy on every case of SCENARIO into --out. "
        "Finished runs are saved at once; rerunning the same command resumes.",
    )
    p.add_argument("scenario", type=Path, help="scenario file (TOML), e.g. scenarios/paper.toml")
    p.add_argument("--out", type=Path, required=True, help="results folder")
    p.add_argument("--strategies", help="comma-separated labels to run (default: all in the file)")
    p.add_argument(
        "--strategy",
        action="append",
        default=[],
        metavar="SPEC",
        help="add a strategy: a registered name, 'file.py:Class' or 'module:Class', "
        'optionally followed by key=value parameters, e.g. "mine.py:Mine gain=2" (repeatable)',
    )
    p.add_argument("--cases", type=int, help="number of cases of a random suite")
    p.add_argument("--seed", type=int, help="seed of a random suite")
    p.add_argument("--case", action="append", metavar="ID", help="run only this case (repeatable)")
    p.add_argument("--jobs", type=int, default=None,
                   help="worker processes (default: all CPUs); with --scheduler: unused, the "
                   "cluster's workers run")  # fmt: skip
    p.add_argument("--executor", choices=("local", "dask"), default="local",
                   help="where runs execute: a local process pool (default) or a Dask cluster "
                   "(a local one of --jobs workers, or the one at --scheduler)")  # fmt: skip
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="with --executor dask: the scheduler of a running cluster")  # fmt: skip
    p.add_argument("--rerun", action="store_true", help="recompute runs already saved")
    traces = p.add_mutually_exclusive_group()
    traces.add_argument("--traces", dest="traces", action="store_true", default=None,
                        help="save time histories (default for single-case scenarios)")  # fmt: skip
    traces.add_argument("--no-traces", dest="traces", action="store_false",
                        help="do not save time histories")  # fmt: skip
    p.add_argument(
        "--run-timeout",
        type=float,
        metavar="S",
        help="stop a run after S seconds and record it as failed (default: no limit)",
    )
    p.add_argument(
        "--step-timeout",
        type=float,
        metavar="S",
        help="stop a run whose step takes more than S seconds (default: no limit)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-figures", action="store_true",
                   help="tables and report.md only (hqp-compare report draws the figures later)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..runner.process_pool import max_jobs, workers_ahead

    # the local pool's workers start while this process imports and loads the scenario (not
    # for a run that fails at once: no such file, no workers)
    start = (args.executor == "local" and args.scenario.is_file()
             and (args.jobs is None or 1 <= args.jobs <= max_jobs()))  # fmt: skip
    with workers_ahead(args.jobs) if start else contextlib.nullcontext():
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    import pandas as pd

    from ..api.running import check_options, cli_option, execute
    from ..api.strategies import add_strategies, parse_strategy_arg
    from ..metrics.applicability import unranked_note
    from ..metrics.sweep import ranking_wide, reasons, scenario_keys, variant_names
    from ..metrics.verdict import RULE
    from ..scenario import load_scenario
    from ..simulation.diagnostics import folder_warnings
    from ..storage import ResultStore
    from ..strategies.contained import load_limit
    from . import comma_list

    check_options(jobs=args.jobs, run_timeout=args.run_timeout, step_timeout=args.step_timeout,
                  executor=args.executor, scheduler=args.scheduler,
                  option=cli_option)  # fmt: skip
    added = []
    with load_limit(args.run_timeout):  # plugin code at load: bounded as a run is
        scenario = load_scenario(args.scenario, cases=args.cases, seed=args.seed)
        for text in args.strategy:
            spec = parse_strategy_arg(text, taken=[s.label for s in scenario.strategies])
            added += add_strategies(scenario, [spec], what="--strategy")
    selected = comma_list(args.strategies, "--strategies")
    if selected is not None:  # strategies added with --strategy always run
        selected += added
    results = execute(scenario, out=args.out, selected=selected, case_ids=args.case,
                      jobs=args.jobs, rerun=args.rerun, traces=args.traces,
                      progress=not args.no_progress, executor=args.executor,
                      scheduler=args.scheduler, run_timeout=args.run_timeout,
                      step_timeout=args.step_timeout, figures=not args.no_figures,
                      option=cli_option)  # fmt: skip
    tasks, runs, record, out = results.tasks, results.runs, results.run_record, results.folder
    assert record is not None and out is not None
    for message in results.broken:
        print(f"hqp-compare run: warning: {message} (left out)", file=sys.stderr)
    for message in folder_warnings(results.manifest, ResultStore(out).case_specs(), tasks, runs):
        print(f"hqp-compare run: warning: {message}", file=sys.stderr)  # as in report.md
    failed = runs[runs["status"] != "ok"]
    for _, row in failed.head(MAX_LISTED).iterrows():
        print(f"hqp-compare run: failed: {row['case']}/{row['strategy']}: {row['error']}",
              file=sys.stderr)  # fmt: skip
    if len(failed) > MAX_LISTED:
        print(f"hqp-compare run: ... and {len(failed) - MAX_LISTED} more failed runs (runs.csv)",
              file=sys.stderr)  # fmt: skip
    flagged = runs[runs["contract_violation"].fillna(False).astype(bool)]
    for _, row in flagged.head(MAX_LISTED).iterrows():
        print(f"hqp-compare run: contract violation: {row['strategy']} claims respects_bounds "
              f"but left the box by {row['max_bound_violation']:.3g} on {row['case']}",
              file=sys.stderr)  # fmt: skip
    print(
        f"{record.done} run(s) done, {record.skipped} already saved, {record.failed} failed, "
        f"in {record.wall_time:.1f} s -> {out}"
    )
    if not (runs["status"] == "ok").any():
        print("no run finished: nothing to tabulate (the failures are listed above)")
        return 1 if record.failed else 0
    if not results.axes and len(scenario.cases) == 1:  # a sweep: the ranking below says it all
        order = list(dict.fromkeys(tasks.sort_values("priority", kind="stable")["task"]))
        view = tasks.pivot(index="strategy", columns="task", values="convergence_time")[order]
        view.columns = [f"t_conv {name} [s]" for name in order]
        view = view.join(runs.set_index("strategy")[["step_time_median_us", "failed_steps"]])
        view = view.reindex(_in_order(view.index, [s.label for s in scenario.strategies]))
        with pd.option_context("display.width", 200):
            print(view.to_string(float_format=lambda x: f"{x:.4g}"))
    elif not results.axes:
        levels = results.by_priority()
        view = levels.pivot(index="strategy", columns="priority", values="success_rate")
        view.columns = [f"success priority {c}" for c in view.columns]
        if "undisturbed_rate" in levels and levels["undisturbed_rate"].notna().any():
            kept = levels[levels["priority"] == levels["priority"].min()]
            view.insert(0, "undisturbed priority 1", kept.set_index("strategy")["undisturbed_rate"])
        view = view.join(results.by_strategy().set_index("strategy")[["step_time_median_us"]])
        view = view.reindex(_in_order(view.index, [s.label for s in scenario.strategies]))
        with pd.option_context("display.width", 200):
            print(view.to_string(float_format=lambda x: f"{x:.3g}"))
    rank = results.ranking()
    print(f"ranking{' per grid point' if results.axes else ''} ({RULE}):")
    if results.axes:
        wide = ranking_wide(rank, results.axes, [s.label for s in scenario.strategies])
        with pd.option_context("display.width", 200, "display.max_columns", 50):
            print(wide.to_string(index=False))
    named = results.runs.assign(variant=variant_names(results.runs, results.axes))
    for line in [*reasons(rank, results.axes),
                 *unranked_note(named, [*scenario_keys(results.axes), "variant"])]:  # fmt: skip
        print(f"  {line}")
    if results.axes or len(scenario.cases) > 1:
        print(f"report: {out / 'report.md'}")
    return 1 if record.failed else 0


def _in_order(labels: Iterable[str], order: list[str]) -> list[str]:
    """``labels`` in the order of ``order`` (the scenario's strategies), others after."""
    return sorted(labels, key=lambda s: order.index(s) if s in order else len(order))
