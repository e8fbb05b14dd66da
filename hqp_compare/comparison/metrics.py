"""The metrics ``hqp-compare diff`` compares, and how a change of each is measured.

Every metric is read per matched pair of runs (its value ``a`` in folder A, ``b`` in folder B),
then summarised per group (strategy and task, or strategy) by one statistic over the pairs where
both values are present: a task that did not converge has no convergence time, a failed run no
violation or step time, so such pairs are left out of those metrics (but count in ``success``).
The change is ``b - a`` (absolute, in the metric's unit) and ``b / a - 1`` (relative); for a
ratio metric the relative change is the median of the per-run ratios ``b / a``, minus 1.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd


@dataclass(frozen=True)
class Metric:
    """A compared metric: its ``name`` in rules, the table ``level`` ('tasks' or 'runs') and
    ``column`` it is read from, the ``statistic`` over runs, its ``unit`` and whether its relative
    change is the median of per-run ratios (``ratio``)."""

    name: str
    level: str
    column: str
    statistic: str
    unit: str
    meaning: str
    ratio: bool = False


#: The metrics, in report order; their names are the ones ``--fail-on`` rules accept.
METRICS: dict[str, Metric] = {
    m.name: m
    for m in (
        Metric("convergence_time", "tasks", "convergence_time", "median", "s",
               "median convergence time over the runs where the task converged in both"),
        Metric("success", "tasks", "converged", "mean", "share",
               "share of runs in which the task converged"),
        Metric("rise_steps", "tasks", "rise_steps", "mean", "steps",
               "mean number of rise steps per run"),
        Metric("inversion_steps", "tasks", "inversion_steps", "mean", "steps",
               "mean number of inversion steps per run"),
        Metric("max_bound_violation", "runs", "max_bound_violation", "max", "rad/s",
               "largest distance of qdot outside the box over the runs"),
        Metric("position_limit_violation", "runs", "position_limit_violation", "max", "rad",
               "largest distance of q outside its limits over the runs"),
        Metric("step_time", "runs", "step_time_median_us", "median", "us",
               "median over runs of the run's median step time; relative: median of the "
               "per-run ratios B/A", ratio=True),
    )
}  # fmt: skip

#: Columns of the long tables of changes, after the group keys.
CHANGE_COLUMNS = ["metric", "a", "b", "change", "relative"]


def metrics_of(level: str) -> list[Metric]:
    """The metrics read from the ``level`` table ('tasks' or 'runs'), in report order."""
    return [m for m in METRICS.values() if m.level == level]


def relative_change(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``b / a - 1`` elementwise: 0 where both are 0, +-inf where only ``a`` is 0, NaN where a
    value is missing."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = (b - a) / np.abs(a)
        rel = np.where(a == 0, np.where(b == 0, 0.0, np.sign(b) * np.inf), rel)
    return np.where(np.isnan(a) | np.isnan(b), np.nan, rel)


def per_run_changes(
    pairs: pd.DataFrame, keys: Sequence[str], metrics: Sequence[Metric]
) -> pd.DataFrame:
    """One row per pair and metric: the ``keys`` columns of ``pairs``, then ``metric``, ``a``,
    ``b``, ``change`` and ``relative`` (``pairs`` holds ``COLUMN_a`` and ``COLUMN_b``)."""
    parts = []
    for m in metrics:
        a = pd.to_numeric(pairs[f"{m.column}_a"].astype(object), errors="coerce").to_numpy(float)
        b = pd.to_numeric(pairs[f"{m.column}_b"].astype(object), errors="coerce").to_numpy(float)
        part = pairs[list(keys)].reset_index(drop=True)
        part = part.assign(metric=m.name, a=a, b=b, change=b - a, relative=relative_change(a, b))
        parts.append(part)
    if not parts:
        return pd.DataFrame(columns=[*keys, *CHANGE_COLUMNS])
    return pd.concat(parts, ignore_index=True)


def summarize(changes: pd.DataFrame, by: Sequence[str], metrics: Sequence[Metric]) -> pd.DataFrame:
    """Per group of ``by`` and metric of :func:`per_run_changes` rows: ``runs`` (pairs),
    ``compared`` (pairs with both values), the statistic of ``a`` and of ``b``, ``change`` and
    ``relative``; sorted by ``by`` then the metrics' order."""
    by = list(by)
    rows = []
    for order, m in enumerate(metrics):
        sub = changes[changes["metric"] == m.name]
        runs = sub.groupby(by, sort=False, dropna=False).size().rename("runs")
        valid = sub[sub["a"].notna() & sub["b"].notna()]
        grouped = valid.groupby(by, sort=False, dropna=False)
        stats = pd.DataFrame({
            "compared": grouped.size(),
            "a": grouped["a"].agg(m.statistic),
            "b": grouped["b"].agg(m.statistic),
        })  # fmt: skip
        if m.ratio:
            stats["relative"] = grouped["relative"].median()
        frame = pd.concat([runs, stats], axis=1).reset_index()
        frame["compared"] = frame["compared"].fillna(0).astype("int64")
        frame["change"] = frame["b"] - frame["a"]
        if not m.ratio:
            frame["relative"] = relative_change(frame["a"].to_numpy(), frame["b"].to_numpy())
        rows.append(frame.assign(metric=m.name, _order=order))
    columns = [*by, "metric", "runs", "compared", "a", "b", "change", "relative"]
    if not rows:
        return pd.DataFrame(columns=columns)
    out = pd.concat(rows, ignore_index=True).sort_values([*by, "_order"], kind="stable")
    return out[columns].reset_index(drop=True)
