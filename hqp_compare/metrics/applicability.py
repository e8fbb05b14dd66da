"""Runs recorded *not applicable*: named in the reports, left out of the ranking, never failed.

A run whose strategy cannot take its case (a case with inequality tasks and a strategy without
``handles_inequalities``, :func:`~hqp_compare.runner.worker.not_applicable`) is recorded with
status :data:`NOT_APPLICABLE` and the reason in ``error``; it has no metrics. Such a run is
not a failure: the ranking leaves out, at each scenario point, every variant with an n/a run
there (so the others stay compared over all their cases) and says so in a note; the suite's
aggregates drop the n/a runs (so ``failed_runs`` counts only runs that could not finish); the
reports name them in a section ``not applicable: strategy X on cases ... (reason)``.
"""

from __future__ import annotations

from collections.abc import Sequence

import pandas as pd

from ..schema import RUN_COLUMNS, TASK_COLUMNS

#: The runs' status of a run the strategy cannot take.
NOT_APPLICABLE = "n/a"
#: At most this many case ids are named on a report line (then how many in all).
NAMED_CASES = 8
#: The prefix the runner puts before the reason (dropped where the report says it already).
_PREFIX = "not applicable: "


def is_not_applicable(runs: pd.DataFrame) -> pd.Series:
    """Per run row: its status is :data:`NOT_APPLICABLE` (bool)."""
    return (runs["status"] == NOT_APPLICABLE).fillna(False).astype(bool)


def _pairs(runs: pd.DataFrame, keys: Sequence[str]) -> pd.MultiIndex:
    """The distinct ``keys`` tuples (a point's values and the variant) of n/a runs."""
    na = runs[is_not_applicable(runs)]
    return pd.MultiIndex.from_frame(na[list(keys)].drop_duplicates()) if len(na) else \
        pd.MultiIndex.from_tuples([], names=list(keys))  # fmt: skip


def without_unranked(frame: pd.DataFrame, runs: pd.DataFrame, keys: Sequence[str]) -> pd.DataFrame:
    """``frame`` (tasks or runs, both with the ``keys`` columns: the scenario point's and
    ``variant``) without the rows of a (point, variant) that has an n/a run in ``runs``."""
    pairs = _pairs(runs, keys)
    if not len(pairs):
        return frame
    here = pd.MultiIndex.from_frame(frame[list(keys)])
    return frame[~here.isin(pairs)]


def without_not_applicable(tasks: pd.DataFrame, runs: pd.DataFrame
                           ) -> tuple[pd.DataFrame, pd.DataFrame]:  # fmt: skip
    """``tasks`` and ``runs`` without the n/a runs' rows (matched on ``case``, ``strategy`` and
    any other column the two share, such as a swept key)."""
    na = is_not_applicable(runs)
    if not na.any():
        return tasks, runs
    keys = ["case", "strategy", *_shared_keys(tasks, runs)]
    dropped = pd.MultiIndex.from_frame(runs.loc[na, keys].astype(object))
    here = pd.MultiIndex.from_frame(tasks[keys].astype(object))
    return tasks[~here.isin(dropped)], runs[~na]


def _shared_keys(tasks: pd.DataFrame, runs: pd.DataFrame) -> list[str]:
    """The columns beyond the schemas' that both tables carry (the swept keys)."""
    core = {*RUN_COLUMNS, *TASK_COLUMNS}
    return [c for c in runs.columns if c in tasks and c not in core]


def _cases_text(cases: Sequence[str]) -> str:
    shown = ", ".join(cases[:NAMED_CASES])
    return shown if len(cases) <= NAMED_CASES else f"{shown}, ... ({len(cases)} in all)"


def not_applicable_lines(runs: pd.DataFrame, keys: Sequence[str] = ("strategy",)) -> list[str]:
    """One line per (point, variant) with n/a runs: ``not applicable: strategy X on cases a, b
    (reason)`` (the point's values first: ``keys`` lists the point's columns, then the column
    naming the variant); the distinct reasons joined by `` / ``. Empty when none."""
    na = runs[is_not_applicable(runs)]
    lines = []
    point = keys[:-1]
    for values, g in na.groupby(list(keys), sort=False, dropna=False):
        values = values if isinstance(values, tuple) else (values,)
        where = ", ".join(f"{k} = {v}" for k, v in zip(point, values, strict=False))
        reasons = " / ".join(dict.fromkeys(str(e).removeprefix(_PREFIX) for e in g["error"]))
        cases = sorted(map(str, g["case"].unique()))
        lines.append(f"{where + ': ' if where else ''}not applicable: strategy {values[-1]} on "
                     f"{len(cases)} case(s) {_cases_text(cases)} ({reasons})")  # fmt: skip
    return lines


def unranked_note(runs: pd.DataFrame, keys: Sequence[str] = ("strategy",)) -> list[str]:
    """The verdict's note on the variants it left out: one line per (point, variant) with n/a
    runs, ``not ranked: X (not applicable on k/N of its cases; neither failed nor counted)``."""
    na = is_not_applicable(runs)
    lines = []
    point = keys[:-1]
    for values, g in runs.groupby(list(keys), sort=False, dropna=False):
        mine = na[g.index]
        if not mine.any():
            continue
        values = values if isinstance(values, tuple) else (values,)
        where = ", ".join(f"{k} = {v}" for k, v in zip(point, values, strict=False))
        lines.append(f"{where + ': ' if where else ''}not ranked: {values[-1]} (not applicable "
                     f"on {int(mine.sum())}/{len(g)} of its cases; neither failed nor counted)")
    return lines
