"""The Markdown report of a :class:`~.compare.Comparison`: header and verdict, regressions,
the task and run changes, the runs found on one side, and (on request) the offending runs.

Every table is sorted (strategy, priority, task) and has a one-line title, so two reports diff
cleanly; missing values print as ``n/a``.
"""

from __future__ import annotations

import math

import pandas as pd

from .compare import LOST_CONVERGENCE, RUN_FAILED, TASK_GROUP, Comparison
from .folders import ResultsFolder
from .metrics import METRICS


def render_markdown(comparison: Comparison, per_run: bool = False) -> str:
    """The report of ``comparison``; with ``per_run`` the offending runs are listed."""
    c = comparison
    lines = _header(c)
    lines += ["", "## Regressions", ""]
    if c.regressions.empty:
        lines.append("None.")
    else:
        lines += [_regression_line(row) for _, row in c.regressions.iterrows()]
        if not per_run:
            lines += ["", f"{len(c.offending)} offending run(s), listed with --per-run."]
    lines += [
        "",
        "## Task changes from A to B (t_conv: median [s] over the runs converged in both, "
        "n of them; success: share of runs converged; rise, inversion: mean steps per run)",
        "",
        _table(_task_table(c.tasks)),
        "",
        "## Run changes from A to B (bound and limit violations: max over runs; step_time: "
        "median over runs of step_time_median_us [us], ratio: median of per-run B/A)",
        "",
        _table(_run_table(c.runs)),
        "",
        "## Runs and tasks in one folder only",
        "",
    ]
    if c.missing.empty:
        lines.append("None.")
    else:
        lines.append(_table(_text(c.missing.rename(columns={"side": "only in"}))))
    if per_run:
        lines += ["", "## Offending runs (values in A and B)", ""]
        if c.offending.empty:
            lines.append("None.")
        else:
            shown = c.offending.assign(a=c.offending["a"].map(_value),
                                       b=c.offending["b"].map(_value))  # fmt: skip
            lines.append(_table(_text(shown.rename(columns={"a": "A", "b": "B"}))))
    return "\n".join(lines) + "\n"


def _header(c: Comparison) -> list[str]:
    name = c.a.scenario.get("name") or c.a.root.name
    scenario = "the same in both"
    if c.scenario_changes:
        scenario = "other scenarios, compared as allowed: " + "; ".join(c.scenario_changes)
    matched = int(c.runs[c.runs["metric"] == "step_time"]["runs"].sum())
    tasks = int(c.tasks[c.tasks["metric"] == "success"]["runs"].sum())
    failures = c.failures
    verdict = "**regression**: " + "; ".join(failures) if failures else "**no regression**"
    if not c.missing.empty and c.allow_missing:
        verdict += f" ({len(c.missing)} run(s) or task(s) in one folder only, allowed)"
    rules = ", ".join(f"`{r.text}`" for r in c.rules) or "none"
    return [
        f"# hqp-compare diff: {name}",
        "",
        f"- A: {_folder_line(c.a)}",
        f"- B: {_folder_line(c.b)}",
        f"- scenario: {scenario}",
        f"- matched on: {', '.join(c.task_identity)}; {matched} run(s) and {tasks} task row(s) "
        f"in both, {len(c.missing)} in one folder only",
        f"- rules: {rules} (a task converged in A and not in B, or a run finished in A and "
        "failed in B, is always a regression)",
        f"- verdict: {verdict}",
    ]


def _folder_line(folder: ResultsFolder) -> str:
    s, m = folder.scenario, folder.manifest
    commit = str(m.get("git_commit") or "n/a")[:12]
    seed = "" if s.get("seed") is None else f"seed {s['seed']}, "
    return (f"`{folder.root}` (scenario `{s.get('file')}`, sha256 {str(s.get('sha256'))[:12]}, "
            f"{seed}created {m.get('created')}, commit {commit})")  # fmt: skip


def _regression_line(row: pd.Series) -> str:
    group = _group(row)
    if row["check"] == LOST_CONVERGENCE:
        return (f"- {LOST_CONVERGENCE}: {group}: converged in A, not in B, in "
                f"{row['offending']} of {row['runs']} run(s)")  # fmt: skip
    if row["check"] == RUN_FAILED:
        return (f"- {RUN_FAILED}: {group}: finished in A, failed in B, in {row['offending']} of "
                f"{row['runs']} run(s)")  # fmt: skip
    metric = METRICS[row["metric"]]
    unit = "" if metric.unit == "share" else f" {metric.unit}"
    return (f"- `{row['check']}`: {group}: {metric.statistic} {metric.name} "
            f"{_num(row['a'])} -> {_num(row['b'])}{unit} ({_signed(row['change'])}{unit}, "
            f"{_percent(row['relative'])}) over {row['compared']} run(s); "
            f"{row['offending']} offending run(s)")  # fmt: skip


def _group(row: pd.Series) -> str:
    if pd.isna(row["task"]):
        return str(row["strategy"])
    return f"{row['strategy']}, priority {row['priority']} `{row['task']}`"


def _task_table(tasks: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for (strategy, priority, task), group in tasks.groupby(TASK_GROUP, sort=True):
        m = group.set_index("metric")
        t, s = m.loc["convergence_time"], m.loc["success"]
        r, i = m.loc["rise_steps"], m.loc["inversion_steps"]
        rows.append({
            "strategy": strategy, "priority": str(priority), "task": task, "runs": str(s["runs"]),
            "t_conv A": _num(t["a"]), "t_conv B": _num(t["b"]),
            "t_conv B-A": _signed(t["change"]), "t_conv B/A-1": _percent(t["relative"]),
            "t_conv n": str(t["compared"]),
            "success A": _num(s["a"]), "success B": _num(s["b"]),
            "success B-A": _signed(s["change"]),
            "rise A": _num(r["a"]), "rise B": _num(r["b"]), "rise B-A": _signed(r["change"]),
            "inversion A": _num(i["a"]), "inversion B": _num(i["b"]),
            "inversion B-A": _signed(i["change"]),
        })  # fmt: skip
    return pd.DataFrame(rows)


def _run_table(runs: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for strategy, group in runs.groupby("strategy", sort=True):
        m = group.set_index("metric")
        v, p = m.loc["max_bound_violation"], m.loc["position_limit_violation"]
        t = m.loc["step_time"]
        rows.append({
            "strategy": strategy, "runs": str(v["runs"]),
            "bound violation A": _num(v["a"]), "bound violation B": _num(v["b"]),
            "bound violation B-A": _signed(v["change"]),
            "limit violation A": _num(p["a"]), "limit violation B": _num(p["b"]),
            "limit violation B-A": _signed(p["change"]),
            "step_time A [us]": _num(t["a"]), "step_time B [us]": _num(t["b"]),
            "step_time ratio B/A": _num(t["relative"] + 1),
        })  # fmt: skip
    return pd.DataFrame(rows)


def _table(frame: pd.DataFrame) -> str:
    """``frame`` (already formatted as text) as a GitHub Markdown table."""
    if frame.empty:
        return "None."
    return frame.to_markdown(index=False, disable_numparse=True)


def _text(frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` as text, missing values empty."""
    return frame.astype(object).where(frame.notna(), "").astype(str)


def _num(x: float) -> str:
    return "n/a" if pd.isna(x) else f"{x:.4g}"


def _signed(x: float) -> str:
    return "n/a" if pd.isna(x) else f"{x:+.4g}"


def _percent(x: float) -> str:
    if pd.isna(x):
        return "n/a"
    return f"{math.copysign(math.inf, x):+}%" if math.isinf(x) else f"{100 * x:+.1f}%"


def _value(x: object) -> str:
    """A per-run value: yes/no for a flag, text as is, a number to 4 digits."""
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (int, float)):
        return _num(float(x))
    return str(x)
