"""``hqp-compare run``: run a scenario file into a results folder."""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Iterable
from pathlib import Path

import pandas as pd

from ..errors import UsageError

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
    p.set_defaults(func=run)


def parse_strategy_arg(text: str, taken: Iterable[str] = ()):
    """``"SPEC k=v k=v"`` to a :class:`StrategySpec`. A value is read as JSON where it is JSON
    (``solver_options={"eps_abs": 1e-9}``, quotes and spaces inside kept), else as one word
    (quotes allowed). The label is the spec, or ``SPEC[k=v,...]`` when a strategy of the
    scenario (``taken``) already has that label."""
    from ..scenario import StrategySpec

    name, _, rest = text.strip().partition(" ")
    if not name:
        raise UsageError("--strategy needs a name or spec")
    params: dict[str, object] = {}
    decoder = json.JSONDecoder()
    i, rest = 0, rest.strip()
    while i < len(rest):
        match = re.match(r"([A-Za-z_][A-Za-z0-9_]*)=", rest[i:])
        if match is None:
            word = rest[i:].split(None, 1)[0]
            raise UsageError(f"--strategy {text!r}: parameter {word!r} must look like key=value")
        key, i = match.group(1), i + match.end()
        try:
            value, end = decoder.raw_decode(rest, i)
            if end < len(rest) and not rest[end].isspace():
                raise json.JSONDecodeError("not a whole value", rest, end)
        except json.JSONDecodeError:
            value, end = _word(rest, i, text)
        params[key] = value
        i = end
        while i < len(rest) and rest[i].isspace():
            i += 1
    label = name
    if label in set(taken) and params:
        shown = (f"{k}={v if isinstance(v, str) else json.dumps(v)}" for k, v in params.items())
        label = f"{name}[{','.join(shown)}]"
    return StrategySpec(label=label, name=name, params=params)


def _word(text: str, start: int, whole: str) -> tuple[str, int]:
    """A plain or quoted word of ``text`` from ``start``: ``(word, end)``."""
    if start < len(text) and text[start] in "'\"":
        end = text.find(text[start], start + 1)
        if end < 0:
            raise UsageError(f"--strategy {whole!r}: unbalanced quote {text[start]} in a value")
        return text[start + 1 : end], end + 1
    end = start
    while end < len(text) and not text[end].isspace():
        end += 1
    return text[start:end], end


def run(args: argparse.Namespace) -> int:
    from ..metrics.sweep import ranking_wide
    from ..reporting import build_manifest, write_manifest
    from ..reporting.folder_report import write_results
    from ..runner import run_scenario
    from ..scenario import load_scenario, scenario_summary
    from ..storage import FolderLock, ResultStore, writable_folder

    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {args.jobs}")
    for flag, value in (("--run-timeout", args.run_timeout), ("--step-timeout", args.step_timeout)):
        if value is not None and not value > 0:
            raise UsageError(f"{flag} must be a positive number of seconds, got {value}")
    if args.scheduler is not None and args.executor != "dask":
        raise UsageError("--scheduler needs --executor dask")
    if args.executor == "dask":
        from ..runner.dask_executor import require_dask

        require_dask()  # before the results folder is touched
    scenario = load_scenario(args.scenario, cases=args.cases, seed=args.seed)
    added = []
    for text in args.strategy:
        spec = parse_strategy_arg(text, taken=[s.label for s in scenario.strategies])
        if spec.label in {s.label for s in scenario.strategies}:
            raise UsageError(f"--strategy {spec.label!r} is already in {args.scenario.name}: "
                           "give it parameters or leave it out")  # fmt: skip
        spec.build()  # fail now, with the registry's message, not in a worker
        scenario.strategies.append(spec)
        added.append(spec)
    selected = args.strategies.split(",") if args.strategies else None
    if selected is not None:  # strategies added with --strategy always run
        selected += [spec.label for spec in added]
    single = len(scenario.cases) == 1
    keep_traces = single if args.traces is None else args.traces
    out = writable_folder(args.out)
    summary = scenario_summary(scenario)
    with FolderLock(out):
        store = ResultStore(out, scenario=scenario.sha256)
        store.check_resume(summary)
        store.remove_temporaries()
        manifest = build_manifest(summary, jobs=args.jobs, traces=keep_traces,
                                  strategies_selected=selected, cases_selected=args.case,
                                  executor=args.executor,
                                  scheduler=args.scheduler)  # fmt: skip
        write_manifest(out, manifest)
        record = run_scenario(
            scenario, out, jobs=args.jobs, rerun=args.rerun, strategies=selected,
            case_ids=args.case, keep_traces=keep_traces, progress=not args.no_progress,
            run_timeout=args.run_timeout, step_timeout=args.step_timeout,
            executor=args.executor, scheduler=args.scheduler,
        )  # fmt: skip
        report = write_results(out, manifest, traces=keep_traces)
    tasks, runs, agg = report.tasks, report.runs, report.aggregates
    for message in report.broken:
        print(f"hqp-compare run: warning: {message} (left out)", file=sys.stderr)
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
    if report.axes:
        assert agg is not None
        wide = ranking_wide(agg["ranking"], report.axes)
        print("ranking per grid point (1 = best: higher success rates by priority, then "
              "shorter convergence times):")  # fmt: skip
        with pd.option_context("display.width", 200, "display.max_columns", 50):
            print(wide.to_string(index=False))
        print(f"report: {out / 'report.md'}")
    elif single:
        order = list(dict.fromkeys(tasks.sort_values("priority", kind="stable")["task"]))
        view = tasks.pivot(index="strategy", columns="task", values="convergence_time")[order]
        view.columns = [f"t_conv task {k + 1} [s]" for k in range(len(order))]
        view = view.join(runs.set_index("strategy")[["step_time_median_us", "failed_steps"]])
        with pd.option_context("display.width", 200):
            print(view.to_string(float_format=lambda x: f"{x:.4g}"))
    elif agg is not None:
        view = agg["levels"].pivot(index="strategy", columns="priority", values="success_rate")
        view.columns = [f"success task {c}" for c in view.columns]
        view = view.join(agg["strategies"].set_index("strategy")[["step_time_median_us"]])
        with pd.option_context("display.width", 200):
            print(view.to_string(float_format=lambda x: f"{x:.3g}"))
        print(f"report: {out / 'report.md'}")
    return 1 if record.failed else 0
