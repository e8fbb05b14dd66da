"""Pairing the rows of two result tables by identity, and naming the rows found on one side.

A row's identity is its table's key (``case, strategy`` for runs, ``case, strategy, task`` for
tasks) followed by every column that is not one of the schema's core columns: the columns a
study adds, such as swept parameters, tell its runs apart and must be the same in both folders.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from ..errors import ResultsError

#: The ``side`` of a row found in one folder only.
ONLY_IN_A, ONLY_IN_B = "A", "B"


def identity_columns(
    a: pd.DataFrame, b: pd.DataFrame, key: Sequence[str], core: Sequence[str], name: str
) -> list[str]:
    """``key`` then the columns of ``a`` not in ``core``; a ResultsError when ``b`` adds
    other columns than ``a`` to its table ``name``."""
    extra_a = [c for c in a.columns if c not in core]
    extra_b = [c for c in b.columns if c not in core]
    if set(extra_a) != set(extra_b):
        shown = [", ".join(extra) or "none" for extra in (extra_a, extra_b)]
        raise ResultsError(f"the {name} tables identify runs by other study columns (A: "
                           f"{shown[0]}; B: {shown[1]}): compare folders of one study")  # fmt: skip
    return [*key, *extra_a]


def check_unique(frame: pd.DataFrame, identity: Sequence[str], path: Path) -> None:
    """A ResultsError naming the first identity that ``frame`` (read from ``path``) repeats."""
    repeated = frame[frame.duplicated(list(identity), keep=False)]
    if not repeated.empty:
        first = describe(repeated.iloc[0], identity)
        raise ResultsError(f"{path}: {len(repeated)} rows share an identity ({', '.join(identity)})"
                           f", e.g. {first}: runs cannot be matched")  # fmt: skip


def pair(
    a: pd.DataFrame, b: pd.DataFrame, identity: Sequence[str], values: Sequence[str]
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The rows of ``a`` and ``b`` matched on ``identity``, with ``values`` as ``VALUE_a`` and
    ``VALUE_b``; and the identities found on one side only, with their ``side`` ('A' or 'B');
    both sorted by identity."""
    identity = list(identity)
    left = a[[*identity, *values]].rename(columns={v: f"{v}_a" for v in values})
    right = b[[*identity, *values]].rename(columns={v: f"{v}_b" for v in values})
    merged = left.merge(right, on=identity, how="outer", indicator=True, sort=False)
    merged = merged.sort_values(identity, kind="stable", ignore_index=True)
    both = merged["_merge"] == "both"
    pairs = merged[both].drop(columns="_merge").reset_index(drop=True)
    side = merged.loc[~both, "_merge"].map({"left_only": ONLY_IN_A, "right_only": ONLY_IN_B})
    lonely = merged.loc[~both, identity].assign(side=side.astype(str)).reset_index(drop=True)
    return pairs, lonely


def lonely_tasks(tasks: pd.DataFrame, runs: pd.DataFrame) -> pd.DataFrame:
    """The one-sided ``tasks`` rows whose run is not itself one-sided on the same side (those
    are named once, as runs)."""
    key = [c for c in runs.columns if c in tasks.columns]
    if tasks.empty or runs.empty:
        return tasks
    marked = tasks.merge(runs[key].drop_duplicates(), on=key, how="left", indicator=True)
    return marked[marked["_merge"] == "left_only"].drop(columns="_merge").reset_index(drop=True)


def describe(row: pd.Series, identity: Sequence[str]) -> str:
    """A row's identity as ``case/strategy[/task]`` then ``[k=v, ...]`` for study columns."""
    names = [c for c in ("case", "strategy", "task") if c in identity]
    text = "/".join(str(row[c]) for c in names)
    extra = [f"{c}={row[c]}" for c in identity if c not in names]
    return f"{text} [{', '.join(extra)}]" if extra else text
