"""Run-by-run comparison of two results folders of one scenario, as pandas tables.

:func:`compare` matches the runs and tasks of folder A and folder B (:mod:`.pairing`), measures
the change of each metric (:mod:`.metrics`) per run and per group (strategy and task for task
metrics, strategy for run metrics), and finds the regressions: every task that converged in A
and not in B, every run that finished in A and failed in B, and every group where a
``--fail-on`` rule (:mod:`.rules`) fires.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import pandas as pd

from ..errors import ResultsError
from ..schema import RUN_COLUMNS, TASK_COLUMNS
from .folders import ResultsFolder
from .metrics import METRICS, metrics_of, per_run_changes, summarize
from .pairing import check_unique, identity_columns, lonely_tasks, pair
from .rules import Rule

#: Group keys of the task and run summaries.
TASK_GROUP = ["strategy", "priority", "task"]
RUN_GROUP = ["strategy"]

#: The checks that are regressions whatever the rules.
LOST_CONVERGENCE, RUN_FAILED = "lost convergence", "run failed"

REGRESSION_COLUMNS = ["check", *TASK_GROUP, "metric", "runs", "compared", "offending", "a", "b",
                      "change", "relative"]  # fmt: skip


@dataclass(frozen=True)
class Comparison:
    """What :func:`compare` found. Tables:

    - ``tasks``: per strategy, priority, task and task metric: ``runs`` (pairs), ``compared``
      (pairs with both values), the statistic in A (``a``) and B (``b``), ``change`` and
      ``relative``; ``runs``: the same per strategy and run metric;
    - ``by_run``: per matched pair and metric, ``a``, ``b``, ``change``, ``relative``;
    - ``missing``: the runs (``level`` 'run') and tasks of matched runs (``level`` 'task')
      found in one folder only (``side`` 'A' or 'B');
    - ``regressions``: one row per check and group that regressed, with the number of
      ``offending`` runs; ``offending``: those runs with their values in A and B.
    """

    a: ResultsFolder
    b: ResultsFolder
    rules: tuple[Rule, ...]
    task_identity: list[str]
    run_identity: list[str]
    scenario_changes: list[str]
    tasks: pd.DataFrame
    runs: pd.DataFrame
    by_run: pd.DataFrame
    missing: pd.DataFrame
    regressions: pd.DataFrame
    offending: pd.DataFrame
    allow_missing: bool = False

    @property
    def failures(self) -> list[str]:
        """Why the comparison fails, one phrase each (empty when it passes)."""
        out = []
        if not self.regressions.empty:
            out.append(f"{len(self.regressions)} regression(s)")
        if not self.missing.empty and not self.allow_missing:
            out.append(f"{len(self.missing)} run(s) or task(s) in one folder only")
        return out


def compare(
    a: ResultsFolder,
    b: ResultsFolder,
    rules: Sequence[Rule] = (),
    *,
    allow_other_scenario: bool = False,
    allow_missing: bool = False,
) -> Comparison:
    """Compare folder ``a`` (before) with ``b`` (after) under ``rules``.

    A ResultsError when they hold other scenarios (scenario sha256 or seed differ) unless
    ``allow_other_scenario``, when their tables identify runs by other study columns, or when
    a table repeats an identity. Runs and tasks found in one folder only are listed in
    :attr:`Comparison.missing` and fail the comparison unless ``allow_missing``.
    """
    changed = scenario_changes(a, b)
    if changed and not allow_other_scenario:
        raise ResultsError(f"{a.root} and {b.root} hold other scenarios ({'; '.join(changed)}): "
                           "compare runs of one scenario, or allow it with "
                           "--allow-other-scenario")  # fmt: skip
    task_id = identity_columns(a.tasks, b.tasks, ["case", "strategy", "task"], TASK_COLUMNS,
                               "tasks.csv")  # fmt: skip
    run_id = identity_columns(a.runs, b.runs, ["case", "strategy"], RUN_COLUMNS, "runs.csv")
    for folder in (a, b):
        check_unique(folder.tasks, task_id, folder.root / "tasks.csv")
        check_unique(folder.runs, run_id, folder.root / "runs.csv")
    task_metrics, run_metrics = metrics_of("tasks"), metrics_of("runs")
    task_pairs, task_only = pair(a.tasks, b.tasks, task_id,
                                 ["priority", *(m.column for m in task_metrics)])  # fmt: skip
    run_pairs, run_only = pair(a.runs, b.runs, run_id, ["status", *(m.column for m in run_metrics)])
    task_pairs.insert(len(task_id), "priority", task_pairs.pop("priority_a"))
    by_task = per_run_changes(task_pairs, [*task_id, "priority"], task_metrics)
    by_run = per_run_changes(run_pairs, run_id, run_metrics)
    tasks = summarize(by_task, TASK_GROUP, task_metrics)
    runs = summarize(by_run, RUN_GROUP, run_metrics)
    missing = pd.concat(
        [run_only.assign(level="run"), lonely_tasks(task_only, run_only).assign(level="task")],
        ignore_index=True,
    )
    missing = missing[["level", "side", *task_id, *(c for c in run_id if c not in task_id)]]
    both = pd.concat([by_task, by_run], ignore_index=True).astype({"priority": "Int64"})
    regressions, offending = _regressions(tasks, runs, by_task, by_run, run_pairs, run_id,
                                          tuple(rules))  # fmt: skip
    return Comparison(a, b, tuple(rules), task_id, run_id, changed, tasks, runs, both, missing,
                      regressions, offending, allow_missing)  # fmt: skip


def scenario_changes(a: ResultsFolder, b: ResultsFolder) -> list[str]:
    """How the scenarios of ``a`` and ``b`` differ (their sha256, seed), one phrase each."""
    out = []
    for key in ("sha256", "seed"):
        va, vb = a.scenario.get(key), b.scenario.get(key)
        if va != vb:
            show = [str(v)[:12] if key == "sha256" and v else str(v) for v in (va, vb)]
            out.append(f"{key} {show[0]} in A, {show[1]} in B")
    return out


def _regressions(
    tasks: pd.DataFrame,
    runs: pd.DataFrame,
    by_task: pd.DataFrame,
    by_run: pd.DataFrame,
    run_pairs: pd.DataFrame,
    run_id: list[str],
    rules: tuple[Rule, ...],
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The regressions per check and group, and the offending runs (values as in the tables)."""
    groups, offending = [], []
    success = by_task[by_task["metric"] == "success"]
    lost = success[(success["a"] == 1) & (success["b"] == 0)]
    groups.append(_flagged(LOST_CONVERGENCE, tasks[tasks["metric"] == "success"], lost, TASK_GROUP))
    offending.append(lost.assign(check=LOST_CONVERGENCE, a=True, b=False))
    failed = run_pairs[(run_pairs["status_a"] == "ok") & (run_pairs["status_b"] != "ok")]
    groups.append(_flagged(RUN_FAILED, _finished(run_pairs), failed, RUN_GROUP))
    offending.append(failed[run_id].assign(check=RUN_FAILED, metric="status",
                                           a=failed["status_a"], b=failed["status_b"]))  # fmt: skip
    for rule in rules:
        if METRICS[rule.metric].level == "tasks":
            summary, per_run, group = tasks, by_task, TASK_GROUP
        else:
            summary, per_run, group = runs, by_run, RUN_GROUP
        hits = summary[rule.fires(summary)]
        rows = per_run[rule.fires(per_run)].merge(hits[group], on=group, how="inner")
        if rule.metric == "success":
            rows = rows.assign(a=rows["a"].astype(bool), b=rows["b"].astype(bool))
        groups.append(_flagged(rule.text, hits, rows, group, every_group=True))
        offending.append(rows.assign(check=rule.text))
    regressions = pd.concat([g for g in groups if not g.empty] or groups[:1], ignore_index=True)
    regressions = regressions.reindex(columns=REGRESSION_COLUMNS).astype(
        {"priority": "Int64", "runs": "Int64", "compared": "Int64", "offending": "Int64"}
    )
    return regressions, _listing(offending)


def _listing(parts: list[pd.DataFrame]) -> pd.DataFrame:
    """The offending runs of every check, in check order, then by case, strategy, priority."""
    frames = [p.astype({"a": object, "b": object}).assign(_order=k) for k, p in enumerate(parts)]
    out = pd.concat([f for f in frames if not f.empty] or frames[:1], ignore_index=True)
    for column in ("task", "priority"):
        if column not in out:
            out[column] = pd.NA
    keys = [c for c in out.columns if c not in (*REGRESSION_COLUMNS, "case", "_order")]
    out = out.sort_values(["_order", "case", "strategy", "priority", "task", *keys],
                          kind="stable", ignore_index=True)  # fmt: skip
    return out[["check", "case", "strategy", "task", *keys, "metric", "a", "b"]]


def _finished(run_pairs: pd.DataFrame) -> pd.DataFrame:
    """Per strategy: ``runs`` (pairs) and the share of runs that finished in A and in B."""
    shares = run_pairs.assign(a=(run_pairs["status_a"] == "ok").astype(float),
                              b=(run_pairs["status_b"] == "ok").astype(float))  # fmt: skip
    out = shares.groupby(RUN_GROUP, sort=True).agg(runs=("a", "size"), a=("a", "mean"),
                                                   b=("b", "mean")).reset_index()  # fmt: skip
    out["change"] = out["b"] - out["a"]
    out["relative"] = out["change"] / out["a"].where(out["a"] > 0)
    return out.assign(metric="finished", compared=out["runs"])


def _flagged(
    check: str,
    summary: pd.DataFrame,
    rows: pd.DataFrame,
    group: list[str],
    every_group: bool = False,
) -> pd.DataFrame:
    """The groups of ``summary`` with offending ``rows`` (or all of them, with
    ``every_group``), labelled ``check``, with the number of ``offending`` runs."""
    counts = rows.groupby(group, sort=True).size().rename("offending").reset_index()
    flagged = summary.merge(counts, on=group, how="left" if every_group else "inner")
    flagged["offending"] = flagged["offending"].fillna(0).astype("int64")
    return flagged.assign(check=check).reindex(columns=REGRESSION_COLUMNS)
