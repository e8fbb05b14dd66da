"""Durable per-run results: one JSON file per (case, strategy), written atomically.

Layout of a results folder::

    DIR/runs/<case>/<strategy>.json       metrics of one run (written as soon as it is done)
    DIR/runs/<point>/<case>/<strategy>.json   ... of a sweep's run at grid point <point>
    DIR/traces/[<point>/]<case>/<strategy>.parquet  its time history, when traces are kept
    DIR/cases.jsonl                       the cases of a multi-case scenario, a Case.spec per line
    DIR/tasks.csv, DIR/runs.csv           the tables, rebuilt from runs/ at the end (and the
    DIR/tasks.parquet, DIR/runs.parquet   same as Parquet, typed)
    DIR/manifest.json                     versions, machine, scenario, settings, format_version

A sweep's run is identified by (point, case, strategy): ``<point>`` names the run's values on
the scenario axes and on its strategy's own axes (:func:`~hqp_compare.scenario.sweep.point_name`,
e.g. ``limits.velocity_scale=0.5,simulation.dt=0.001``); the record holds them as ``point``.

Every file is written atomically (:mod:`.atomic`), so an interrupted run never leaves a
half-written file; what is finished stays finished. A run counts as done only when its record
parses, fits the schema of the tables (:func:`record_problem`) and belongs to the folder's
scenario (its ``scenario`` field is the scenario's SHA-256): a truncated, empty, wrong-typed,
foreign or unreadable record is named and recomputed on resume.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import pandas as pd

from ..errors import ResultsError
from ..schema import (
    RUN_SCHEMA,
    RUN_SORT,
    TASK_SCHEMA,
    TASK_SORT,
    row_problem,
    sweep_dtypes,
    swept_text,
    table,
)
from .atomic import atomic_write, atomic_write_text


def safe_name(label: str) -> str:
    """A file-name-safe form of a case id or strategy label (injective for safe inputs). A
    leading ``.`` is escaped too: ``..`` or ``.`` would name the folder above or the folder
    itself (``name = ".."`` wrote run records beside the manifest), and a hidden name would
    be skipped as a temporary."""
    name = re.sub(r"[^A-Za-z0-9_.-]", lambda m: f"%{ord(m.group()):02x}", label)
    return f"%2e{name[1:]}" if name.startswith(".") else name


#: Longest readable point name; longer ones are hashed (file systems allow 255 bytes).
MAX_POINT_NAME = 200


def point_name(point: Mapping[str, object]) -> str:
    """A file-name-safe, injective name of a sweep point's values ``{key: value}``, keys
    sorted: ``limits.velocity_scale=0.5,simulation.dt=0.001``. In keys and values, characters
    other than lower-case letters, digits and ``_.+-`` are escaped as ``%xx`` (upper case too,
    so that names differ on case-insensitive file systems); hashed when longer than
    :data:`MAX_POINT_NAME`."""
    text = ",".join(f"{k}={swept_text(point[k])}" for k in sorted(point))

    def escape(part: str) -> str:
        return re.sub(r"[^a-z0-9_.+-]", lambda m: "".join(f"%{b:02x}" for b in m.group().encode()),
                      part)  # fmt: skip

    name = ",".join(f"{escape(k)}={escape(swept_text(point[k]))}" for k in sorted(point))
    if len(name) > MAX_POINT_NAME:
        return "point-" + hashlib.sha256(text.encode()).hexdigest()[:32]
    return name


#: Keys every run record has (``point`` too in a sweep; absent means no sweep).
RECORD_KEYS = ("case", "strategy", "run", "tasks")
#: Version of the folder layout and record format (absent in a manifest means 1: the layout
#: before sweeps, which is the layout of a scenario without a sweep; 3: trace columns named by
#: joint, task and level, :mod:`hqp_compare.simulation.trace`, where 2 numbered them).
FORMAT_VERSION = 3


def record_problem(record: Mapping) -> str | None:
    """What keeps a run ``record`` (with the :data:`RECORD_KEYS`) out of the tables:
    ``case`` or ``strategy`` not a string, ``run`` not a row of the run schema, ``tasks`` not a
    list of task rows, or empty though the run is ok (a run whose case could not be built has
    none); None when nothing does."""
    if not isinstance(record["case"], str) or not isinstance(record["strategy"], str):
        return "'case' or 'strategy' not a string"
    run, tasks = record["run"], record["tasks"]
    problem = row_problem(run, RUN_SCHEMA)
    if problem is not None:
        return f"'run': {problem}"
    if not isinstance(tasks, list):
        return "'tasks' not a list"
    if not tasks and run["status"] == "ok":
        return "'tasks' empty, of a run that is ok"
    for i, row in enumerate(tasks):
        problem = row_problem(row, TASK_SCHEMA)
        if problem is not None:
            return f"'tasks'[{i}]: {problem}"
    return None


def reusable(record: Mapping, tags: Mapping[str, str] | None) -> bool:
    """Whether a saved run's ``record`` stands in a resume: the run finished (a failed one is
    run again, its cause may have been the machine's: a killed worker, a time limit) and was
    computed with the strategy spec, the kernel backend and the package versions of ``tags``
    (those of the job to do, :func:`~hqp_compare.runner.worker.run_tags`; a record without
    them, written before records carried them, is run again)."""
    run = record.get("run")
    if not isinstance(run, Mapping) or run.get("status") != "ok":
        return False
    return all(record.get(key) == value for key, value in (tags or {}).items())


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

    def _run_dir(self, kind: str, case_id: str, point: Mapping[str, object] | None) -> Path:
        base = self.root / kind
        if point:
            base = base / point_name(point)
        return base / safe_name(case_id)

    def run_path(self, case_id: str, label: str, point: Mapping | None = None) -> Path:
        return self._run_dir("runs", case_id, point) / f"{safe_name(label)}.json"

    def trace_path(self, case_id: str, label: str, point: Mapping | None = None) -> Path:
        return self._run_dir("traces", case_id, point) / f"{safe_name(label)}.parquet"

    def read_record(self, path: Path) -> dict:
        """The record at ``path`` (``runs/<case>/<strategy>.json``);
        :class:`~hqp_compare.errors.ResultsError` naming the file and what is wrong with it
        (unreadable, not UTF-8, not JSON, keys missing, not fitting the schema
        (:func:`record_problem`), another run's or another scenario's)."""
        try:
            record = json.loads(path.read_bytes().decode("utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            reason = type(exc).__name__ if not str(exc) else str(exc).splitlines()[0]
            raise ResultsError(f"{path}: broken run record ({reason})") from None
        if not isinstance(record, dict) or any(k not in record for k in RECORD_KEYS):
            raise ResultsError(f"{path}: broken run record (not an object with keys "
                               f"{list(RECORD_KEYS)})")  # fmt: skip
        problem = record_problem(record)
        if problem is not None:
            raise ResultsError(f"{path}: broken run record ({problem})")
        point = record.setdefault("point", {})
        if not isinstance(point, dict):
            raise ResultsError(f"{path}: broken run record (malformed 'point')")
        if self.run_path(str(record["case"]), str(record["strategy"]), point) != path:
            raise ResultsError(f"{path}: the record is of run ({record['case']!r}, "
                               f"{record['strategy']!r}), not of this file's run")  # fmt: skip
        if self.scenario is not None and record.get("scenario", self.scenario) != self.scenario:
            raise ResultsError(f"{path}: the record belongs to another scenario")  # (untagged:
            # written before records carried their scenario, under the folder's manifest)
        return record

    def is_done(self, case_id: str, label: str, point: Mapping | None = None,
                tags: Mapping[str, str] | None = None, trace: bool = False) -> bool:  # fmt: skip
        """True when the run's record exists, parses, belongs to this scenario and is
        :func:`reusable` for ``tags``, and (with ``trace``) its trace is saved."""
        path = self.run_path(case_id, label, point)
        if not path.is_file():
            return False
        try:
            record = self.read_record(path)
        except ResultsError:
            return False
        if trace and not self.trace_path(case_id, label, point).is_file():
            return False
        return reusable(record, tags)

    def save(self, record: dict) -> None:
        """Write one run's record (``case``, ``strategy``, ``run`` row, ``tasks`` rows),
        tagged with the scenario's hash."""
        if self.scenario is not None:
            record = {**record, "scenario": self.scenario}
        atomic_write_text(
            self.run_path(record["case"], record["strategy"], record.get("point")),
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
        version = manifest.get("format_version", 1)
        if not isinstance(version, int) or version > FORMAT_VERSION:
            raise ResultsError(f"{self.root} was written in results format {version!r}, newer "
                               f"than this hqp_compare's {FORMAT_VERSION}: upgrade hqp_compare "
                               "or use another --out")  # fmt: skip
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

    def save_trace(self, case_id: str, label: str, frame: pd.DataFrame,
                   point: Mapping | None = None) -> None:  # fmt: skip
        atomic_write(self.trace_path(case_id, label, point), lambda tmp: frame.to_parquet(tmp))

    def update_cases(self, specs: Iterable[Mapping[str, object]]) -> None:
        """Add (or replace, by ``id`` and sweep ``point``) case specs in ``cases.jsonl`` (a
        :meth:`~hqp_compare.simulation.Case.spec` per line, with the scenario-axis values
        ``point`` in a sweep, or ``{id, error}`` for a case that could not be generated), kept
        sorted."""
        specs = list(specs)
        if not specs:
            return

        def key(spec: Mapping[str, object]) -> tuple[str, str]:
            point = spec.get("point")
            return str(spec["id"]), point_name(point) if isinstance(point, Mapping) else ""

        known = {key(spec): spec for spec in self.case_specs()}
        known.update({key(spec): dict(spec) for spec in specs})
        lines = [json.dumps(known[k], sort_keys=True) for k in sorted(known)]
        atomic_write_text(self.root / "cases.jsonl", "\n".join(lines) + "\n")

    def case_specs(self) -> list[dict]:
        """The case specs of ``cases.jsonl`` (none without it)."""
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
        return {spec["id"]: spec.get("params", {}) for spec in self.case_specs()}

    def records(self) -> tuple[list[dict], list[str]]:
        """The finished run records, sorted by (case, strategy), and one message per broken
        record (which :meth:`is_done` does not count, so a resume recomputes it)."""
        good, broken = [], []
        for path in sorted((self.root / "runs").rglob("*.json")):
            try:
                record = self.read_record(path)
                good.append(record)
            except ResultsError as exc:
                broken.append(str(exc))
        good.sort(key=lambda r: (r["case"], r["strategy"], point_name(r["point"])))
        return good, broken

    def tables(self) -> tuple[pd.DataFrame, pd.DataFrame]:
        """The per-task and per-run tables of the good records (:mod:`hqp_compare.schema`),
        sorted for stable diffs."""
        return self.tables_of(self.records()[0])

    @staticmethod
    def tables_of(records: list[dict], axes: Sequence[str] | None = None
                  ) -> tuple[pd.DataFrame, pd.DataFrame]:  # fmt: skip
        """The per-task and per-run tables of ``records``, with one column per swept key
        (``axes``, default: the keys of the records' points in order of appearance), missing
        where a run's point has no value for it."""
        if axes is None:
            axes = list(dict.fromkeys(k for r in records for k in r.get("point", {})))

        def rows(r: dict, key: str) -> Iterable[dict]:
            point = r.get("point") or {}
            rows = r[key] if key == "tasks" else [r[key]]
            return ({**row, **{k: point.get(k) for k in axes}} for row in rows)

        tasks = table((row for r in records for row in rows(r, "tasks")), TASK_SCHEMA,
                      [*TASK_SORT[:2], *axes, *TASK_SORT[2:]], extra=axes)  # fmt: skip
        runs = table((row for r in records for row in rows(r, "run")), RUN_SCHEMA,
                     [*RUN_SORT, *axes], extra=axes)  # fmt: skip
        return sweep_dtypes(tasks, axes), sweep_dtypes(runs, axes)

    def traces(self) -> pd.DataFrame:
        """All saved traces, concatenated (long over steps, wide over joints and tasks)."""
        files = sorted((self.root / "traces").rglob("*.parquet"))
        if not files:
            return pd.DataFrame()
        return pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
