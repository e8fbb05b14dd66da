"""The two sides of a comparison: a results folder's manifest and tables, read and checked.

A folder is read through its published tables, ``tasks.csv`` and ``runs.csv`` (the columns a
study adds to them, such as swept parameters, are kept), typed by :mod:`hqp_compare.schema`.
After an interrupted run, ``hqp-compare report DIR`` rebuilds them from ``DIR/runs``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from ..errors import ResultsError
from ..schema import RUN_SCHEMA, TASK_SCHEMA, Column, read_table
from ..storage import ResultStore
from ..storage.guard import open_regular

#: The columns a comparison reads from each table.
TASK_NEEDS = ("case", "strategy", "task", "priority", "converged", "convergence_time",
              "rise_steps", "inversion_steps")  # fmt: skip
RUN_NEEDS = ("case", "strategy", "status", "max_bound_violation", "position_limit_violation",
             "step_time_median_us")  # fmt: skip


@dataclass(frozen=True)
class ResultsFolder:
    """A results folder read for comparison: its ``root``, ``manifest`` and the two tables."""

    root: Path
    manifest: dict
    tasks: pd.DataFrame
    runs: pd.DataFrame

    @property
    def scenario(self) -> dict:
        """The manifest's scenario summary (empty when it has none)."""
        scenario = self.manifest.get("scenario")
        return scenario if isinstance(scenario, dict) else {}


def load_folder(root: str | os.PathLike[str]) -> ResultsFolder:
    """Read the results folder ``root``; a :class:`~hqp_compare.errors.ResultsError` naming
    what is wrong (no such folder, no or a broken manifest, a table missing, unreadable or
    lacking a column)."""
    root = Path(root)
    if root.exists() and not root.is_dir():
        raise ResultsError(f"{root} is not a folder: give a results folder written by "
                           "'hqp-compare run'")  # fmt: skip
    if not root.is_dir():
        raise ResultsError(f"{root}: no such results folder")
    manifest = ResultStore(root).manifest()
    if manifest is None:
        raise ResultsError(f"{root} has no manifest.json: not a folder written by "
                           "'hqp-compare run'")  # fmt: skip
    tasks = _read(root / "tasks.csv", TASK_SCHEMA, TASK_NEEDS)
    runs = _read(root / "runs.csv", RUN_SCHEMA, RUN_NEEDS)
    return ResultsFolder(root, manifest, tasks, runs)


def _read(path: Path, schema: Sequence[Column], needs: Sequence[str]) -> pd.DataFrame:
    """The table at ``path`` typed by ``schema``, checked to hold the columns ``needs``."""
    if not path.is_file():
        raise ResultsError(f"{path.parent} has no {path.name}: rebuild the tables with "
                           f"'hqp-compare report {path.parent}'")  # fmt: skip
    try:
        fd = open_regular(path, follow=True)
        with os.fdopen(fd, "rb") as fh:
            frame = read_table(fh, schema)
    except (OSError, ValueError, TypeError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ResultsError(f"{path} cannot be read as a result table ({reason})") from None
    absent = [name for name in needs if name not in frame]
    if absent:
        raise ResultsError(f"{path} lacks the column(s) {', '.join(absent)}")
    return frame
