"""Durable per-run results: one JSON file per (case, strategy), written atomically.

Layout of a results folder::

    DIR/runs/<case>/<strategy>.json       metrics of one run (written as soon as it is done)
    DIR/traces/<case>/<strategy>.parquet  its time history, when traces are kept
    DIR/cases.jsonl                       the cases of a multi-case scenario, a Case.spec per line
    DIR/tasks.csv, DIR/runs.csv           the tables, rebuilt from runs/ at the end
    DIR/manifest.json                     versions, machine, scenario and settings

Every file is written atomically (:mod:`.atomic`), so an interrupted run never leaves a
half-written file; what is finished stays finished.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable
from pathlib import Path

import pandas as pd

from ..schema import RUN_SCHEMA, RUN_SORT, TASK_SCHEMA, TASK_SORT, table
from .atomic import atomic_write, atomic_write_text


def safe_name(label: str) -> str:
    """A file-name-safe form of a case id or strategy label (injective for safe inputs)."""
    return re.sub(r"[^A-Za-z0-9_.-]", lambda m: f"%{ord(m.group()):02x}", label)


class ResultStore:
    """The results folder of a scenario run."""

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root)

    def run_path(self, case_id: str, label: str) -> Path:
        return self.root / "runs" / safe_name(case_id) / f"{safe_name(label)}.json"

    def trace_path(self, case_id: str, label: str) -> Path:
        return self.root / "traces" / safe_name(case_id) / f"{safe_name(label)}.parquet"

    def is_done(self, case_id: str, label: str) -> bool:
        return self.run_path(case_id, label).is_file()

    def save(self, record: dict) -> None:
        """Write one run's record (``case``, ``strategy``, ``run`` row, ``tasks`` rows)."""
        atomic_write_text(
            self.run_path(record["case"], record["strategy"]),
            json.dumps(record, indent=1, sort_keys=True, allow_nan=True),
        )

    def save_trace(self, case_id: str, label: str, frame: pd.DataFrame) -> None:
        atomic_write(self.trace_path(case_id, label), lambda tmp: frame.to_parquet(tmp))

    def save_cases(self, cases: Iterable) -> None:
        """Write ``cases.jsonl``: the :meth:`~hqp_compare.simulation.Case.spec` of each case."""
        lines = [json.dumps(case.spec(), sort_keys=True) for case in cases]
        atomic_write_text(self.root / "cases.jsonl", "\n".join(lines) + "\n")

    def case_params(self) -> dict[str, dict]:
        """Case id -> the ``params`` it was generated with (empty without ``cases.jsonl``)."""
        path = self.root / "cases.jsonl"
        if not path.is_file():
            return {}
        specs = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
        return {spec["id"]: spec.get("params", {}) for spec in specs}

    def records(self) -> list[dict]:
        """All finished run records, sorted by (case, strategy)."""
        out = [json.loads(p.read_text()) for p in sorted((self.root / "runs").glob("*/*.json"))]
        return sorted(out, key=lambda r: (r["case"], r["strategy"]))

    def tables(self) -> tuple[pd.DataFrame, pd.DataFrame]:
        """The per-task and per-run tables (:mod:`hqp_compare.schema`), sorted for stable
        diffs."""
        records = self.records()
        tasks = table((row for r in records for row in r["tasks"]), TASK_SCHEMA, TASK_SORT)
        runs = table((r["run"] for r in records), RUN_SCHEMA, RUN_SORT)
        return tasks, runs

    def traces(self) -> pd.DataFrame:
        """All saved traces, concatenated (long over steps, wide over joints and tasks)."""
        files = sorted((self.root / "traces").glob("*/*.parquet"))
        if not files:
            return pd.DataFrame()
        return pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
