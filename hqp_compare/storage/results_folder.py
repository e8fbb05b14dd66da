"""Durable per-run results: one JSON file per (case, strategy), written atomically.

Layout of a results folder::

    DIR/runs/<case>/<strategy>.json       metrics of one run (written as soon as it is done)
    DIR/traces/<case>/<strategy>.parquet  its time history, when traces are kept
    DIR/cases.jsonl                       the cases of a multi-case scenario, a Case.spec per line
    DIR/tasks.csv, DIR/runs.csv           the tables, rebuilt from runs/ at the end
    DIR/manifest.json                     versions, machine, scenario and settings

Every file is written atomically (:mod:`.atomic`), so an interrupted run never leaves a
half-written file; what is finished stays finished. A run counts as done only when its record
parses and belongs to the folder's scenario (its ``scenario`` field is the scenario's SHA-256):
a truncated, empty, foreign or unreadable record is named and recomputed on resume.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable, Mapping
from pathlib import Path

import pandas as pd

from ..errors import ResultsError
from ..schema import RUN_SCHEMA, RUN_SORT, TASK_SCHEMA, TASK_SORT, table
from .atomic import atomic_write, atomic_write_text


def safe_name(label: str) -> str:
    """A file-name-safe form of a case id or strategy label (injective for safe inputs)."""
    return re.sub(r"[^A-Za-z0-9_.-]", lambda m: f"%{ord(m.group()):02x}", label)


#: Keys every run record has.
RECORD_KEYS = ("case", "strategy", "run", "tasks")


class ResultStore:
    """The results folder of a scenario run.

    Parameters
    ----------
    root
        The folder.
    scenario
        SHA-256 of the scenario the folder holds; records of another scenario are not done
        (None: any record that parses counts).
    """

    def __init__(self, root: str | os.PathLike[str], scenario: str | None = None) -> None:
        self.root = Path(root)
        self.scenario = scenario

    def run_path(self, case_id: str, label: str) -> Path:
        return self.root / "runs" / safe_name(case_id) / f"{safe_name(label)}.json"

    def trace_path(self, case_id: str, label: str) -> Path:
        return self.root / "traces" / safe_name(case_id) / f"{safe_name(label)}.parquet"

    def read_record(self, path: Path) -> dict:
        """The record at ``path`` (``runs/<case>/<strategy>.json``);
        :class:`~hqp_compare.errors.ResultsError` naming the file and what is wrong with it
        (unreadable, not UTF-8, not JSON, keys missing, another run's or another scenario's)."""
        try:
            record = json.loads(path.read_bytes().decode("utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            reason = type(exc).__name__ if not str(exc) else str(exc).splitlines()[0]
            raise ResultsError(f"{path}: broken run record ({reason})") from None
        if not isinstance(record, dict) or any(k not in record for k in RECORD_KEYS):
            raise ResultsError(f"{path}: broken run record (not an object with keys "
                               f"{list(RECORD_KEYS)})")  # fmt: skip
        if not isinstance(record["run"], dict) or not isinstance(record["tasks"], list):
            raise ResultsError(f"{path}: broken run record (malformed 'run' or 'tasks')")
        where = (safe_name(str(record["case"])), f"{safe_name(str(record['strategy']))}.json")
        if where != (path.parent.name, path.name):
            raise ResultsError(f"{path}: the record is of run ({record['case']!r}, "
                               f"{record['strategy']!r}), not of this file's run")  # fmt: skip
        if self.scenario is not None and record.get("scenario", self.scenario) != self.scenario:
            raise ResultsError(f"{path}: the record belongs to another scenario")  # (untagged:
            # written before records carried their scenario, under the folder's manifest)
        return record

    def is_done(self, case_id: str, label: str) -> bool:
        """True when the run's record exists, parses and belongs to this scenario."""
        path = self.run_path(case_id, label)
        if not path.is_file():
            return False
        try:
            self.read_record(path)
        except ResultsError:
            return False
        return True

    def save(self, record: dict) -> None:
        """Write one run's record (``case``, ``strategy``, ``run`` row, ``tasks`` rows),
        tagged with the scenario's hash."""
        if self.scenario is not None:
            record = {**record, "scenario": self.scenario}
        atomic_write_text(
            self.run_path(record["case"], record["strategy"]),
            json.dumps(record, indent=1, sort_keys=True, allow_nan=True),
        )

    def manifest(self) -> dict | None:
        """The folder's ``manifest.json`` (None when there is none); a broken one is a
        :class:`~hqp_compare.errors.ResultsError` naming it."""
        path = self.root / "manifest.json"
        if not path.is_file():
            return None
        try:
            manifest = json.loads(path.read_bytes().decode("utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise ResultsError(f"{path} is broken ({type(exc).__name__}): delete the folder or "
                               "use another --out") from None  # fmt: skip
        if not isinstance(manifest, dict):
            raise ResultsError(f"{path} is broken (not a JSON object): delete the folder or "
                               "use another --out")  # fmt: skip
        return manifest

    def check_resume(self, summary: Mapping[str, object]) -> None:
        """Refuse to extend a folder whose manifest is of another scenario, seed or suite
        size (another selection of the same scenario's strategies or cases is fine)."""
        manifest = self.manifest()
        if manifest is None:
            return
        old = manifest.get("scenario") or {}
        for key in ("sha256", "seed", "cases"):
            if old.get(key) != summary.get(key):
                raise ResultsError(
                    f"{self.root} holds results of another scenario or suite size ({key}: "
                    f"{old.get(key)!r} there, {summary.get(key)!r} now); use another --out "
                    "or delete the folder"
                )

    def remove_temporaries(self) -> int:
        """Delete the temporary files an interrupted write left (``.NAME.*.tmp``); only safe
        while holding the folder's lock. Returns how many were removed."""
        count = 0
        for path in self.root.rglob(".*.tmp"):
            path.unlink(missing_ok=True)
            count += 1
        return count

    def save_trace(self, case_id: str, label: str, frame: pd.DataFrame) -> None:
        atomic_write(self.trace_path(case_id, label), lambda tmp: frame.to_parquet(tmp))

    def update_cases(self, specs: Iterable[Mapping[str, object]]) -> None:
        """Add (or replace, by ``id``) case specs in ``cases.jsonl`` (a
        :meth:`~hqp_compare.simulation.Case.spec` per line, or ``{id, error}`` for a case that
        could not be generated), kept sorted by id."""
        specs = list(specs)
        if not specs:
            return
        known = {spec["id"]: spec for spec in self._case_specs()}
        known.update({str(spec["id"]): dict(spec) for spec in specs})
        lines = [json.dumps(known[k], sort_keys=True) for k in sorted(known)]
        atomic_write_text(self.root / "cases.jsonl", "\n".join(lines) + "\n")

    def _case_specs(self) -> list[dict]:
        path = self.root / "cases.jsonl"
        if not path.is_file():
            return []
        try:
            return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise ResultsError(f"{path} is broken ({type(exc).__name__}): delete it to rebuild "
                               "it from the cases run") from None  # fmt: skip

    def case_params(self) -> dict[str, dict]:
        """Case id -> the ``params`` it was generated with (empty without ``cases.jsonl``)."""
        return {spec["id"]: spec.get("params", {}) for spec in self._case_specs()}

    def records(self) -> tuple[list[dict], list[str]]:
        """The finished run records, sorted by (case, strategy), and one message per broken
        record (which :meth:`is_done` does not count, so a resume recomputes it)."""
        good, broken = [], []
        for path in sorted((self.root / "runs").glob("*/*.json")):
            try:
                record = self.read_record(path)
                good.append(record)
            except ResultsError as exc:
                broken.append(str(exc))
        return sorted(good, key=lambda r: (r["case"], r["strategy"])), broken

    def tables(self) -> tuple[pd.DataFrame, pd.DataFrame]:
        """The per-task and per-run tables of the good records (:mod:`hqp_compare.schema`),
        sorted for stable diffs."""
        return self.tables_of(self.records()[0])

    @staticmethod
    def tables_of(records: list[dict]) -> tuple[pd.DataFrame, pd.DataFrame]:
        """The per-task and per-run tables of ``records``."""
        tasks = table((row for r in records for row in r["tasks"]), TASK_SCHEMA, TASK_SORT)
        runs = table((r["run"] for r in records), RUN_SCHEMA, RUN_SORT)
        return tasks, runs

    def traces(self) -> pd.DataFrame:
        """All saved traces, concatenated (long over steps, wide over joints and tasks)."""
        files = sorted((self.root / "traces").glob("*/*.parquet"))
        if not files:
            return pd.DataFrame()
        return pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
