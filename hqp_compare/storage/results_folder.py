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
the scenario axes and on its strategy's own axes (:func:`~.file_names.point_name`,
e.g. ``limits.velocity_scale=0.5,simulation.dt=0.001``); the record holds them as ``point``.

Every file is written atomically (:mod:`.atomic`), so an interrupted run never leaves a
half-written file; what is finished stays finished. A run counts as done only when its record
parses, fits the schema of the tables (:func:`record_problem`) and belongs to the folder's
scenario (its ``scenario`` field is the scenario's SHA-256): a truncated, empty, wrong-typed,
foreign or unreadable record is named and recomputed on resume.
"""

from __future__ import annotations

import json
import os
import reprlib
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import pandas as pd

from ..errors import ResultsError
from ..schema import (
    RUN_SCHEMA,
    RUN_SORT,
    TASK_SCHEMA,
    TASK_SORT,
    Column,
    read_table,
    row_problem,
    sweep_dtypes,
    table,
)
from .atomic import atomic_write, atomic_write_text
from .file_names import SAFE_CHARACTERS, legacy_safe_name, point_name, safe_name
from .guard import Unreadable, open_regular, parse_json, read_bounded


def legacy_names_agree(root: Path) -> bool:
    """Whether every run record and trace of the folder ``root`` has the same name in this
    format as in formats 1 to 3: each case folder and file name is made of
    :data:`SAFE_CHARACTERS` only (a name such a label gives alike in both)."""
    for kind in ("runs", "traces"):
        for path in walk_files(root / kind):
            if path.name.startswith("."):  # a temporary (removed before the run writes)
                continue
            names = [path.name.rpartition(".")[0], path.parent.name]
            if not all(name and set(name) <= SAFE_CHARACTERS for name in names):
                return False
    return True


def walk_files(folder: Path, pattern: str = "*", folders: bool = False) -> list[Path]:
    """The entries below ``folder`` (files, links, FIFOs, ...; with ``folders`` also the
    folders) whose names match ``pattern``, sorted. Links are not followed: a linked folder in
    a results folder is foreign, its files are not the folder's."""
    import fnmatch

    found = []
    for here, dirs, files in os.walk(folder, followlinks=False):
        names = [*files, *(dirs if folders else ())]
        found += [Path(here, name) for name in names if fnmatch.fnmatch(name, pattern)]
    return sorted(found)


#: Keys every run record has (``point`` too in a sweep; absent means no sweep).
RECORD_KEYS = ("case", "strategy", "run", "tasks")
#: Version of the folder layout and record format (absent in a manifest means 1: the layout
#: before sweeps, which is the layout of a scenario without a sweep; 3: trace columns named by
#: joint, task and level, :mod:`hqp_compare.simulation.trace`, where 2 numbered them; 4: file
#: names of :func:`safe_name`, injective, where 1 to 3 had :func:`legacy_safe_name`'s).
FORMAT_VERSION = 4
#: The first format whose file names are :func:`safe_name`'s.
SAFE_NAMES_FORMAT = 4

#: The largest run record read (a record holds a run's row and its task rows: kilobytes).
MAX_RECORD_BYTES = 16 * 2**20
#: The largest ``manifest.json`` read (the scenario's summary and settings: kilobytes).
MAX_MANIFEST_BYTES = 16 * 2**20
#: The largest ``cases.jsonl`` read (a few kilobytes per case and sweep point).
MAX_CASES_BYTES = 1024 * 2**20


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


#: The type of each manifest field that is read back (a field may be absent, or None but for
#: :data:`MANIFEST_NOT_NULL`).
MANIFEST_TYPES: dict[str, type | tuple[type, ...]] = {
    "format_version": int, "complete": bool, "scenario": dict, "settings": dict,
    "pending": dict, "versions": dict, "machine": dict, "created": str, "command": str,
    "git_commit": str, "warnings": list, "left_out": int, "records": int,
}  # fmt: skip
#: The manifest fields that are never None when present (``scenario`` is None in a benchmark's
#: manifest, ``pending`` in a finished run's).
MANIFEST_NOT_NULL = ("format_version", "complete", "settings", "versions", "machine")
#: ... and of the fields of its ``scenario`` summary.
SCENARIO_TYPES: dict[str, type | tuple[type, ...]] = {
    "name": str, "file": str, "sha256": str, "seed": int, "settings": dict, "strategies": list,
    "cases": int, "sweep": dict, "case": dict,
}  # fmt: skip


def _type_problem(table: Mapping, types: Mapping[str, type | tuple[type, ...]], where: str,
                  required: Sequence[str] = ()) -> str | None:  # fmt: skip
    for key, kind in types.items():
        value = table.get(key)
        if key not in table or value is None and key not in required:
            continue
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if isinstance(value, bool) and bool not in kinds or not isinstance(value, kinds):
            names = " or ".join("an integer" if k is int else f"a {k.__name__}" for k in kinds)
            return f"{where}{key!r} is {reprlib.repr(value)}, not {names}"
    return None


def manifest_problem(manifest: object) -> str | None:
    """What is wrong with a parsed ``manifest.json`` (not an object, a field of the wrong type,
    a ``format_version`` below 1, a ``pending`` selection that is not lists of names), or
    None."""
    if not isinstance(manifest, dict):
        return "not a JSON object"
    problem = _type_problem(manifest, MANIFEST_TYPES, "", required=MANIFEST_NOT_NULL)
    if problem is not None:
        return problem
    if manifest.get("format_version", 1) < 1:
        return f"'format_version' is {manifest['format_version']!r}, not a version >= 1"
    scenario = manifest.get("scenario")
    if scenario is not None:
        problem = _type_problem(scenario, SCENARIO_TYPES, "'scenario'.")
        if problem is not None:
            return problem
        strategies = scenario.get("strategies") or []
        if not all(isinstance(s, dict) and isinstance(s.get("label"), str) for s in strategies):
            return "'scenario'.'strategies' is not a list of strategies with labels"
        axes = (scenario.get("sweep") or {}).get("axes") or []
        if not isinstance(axes, list) or not all(isinstance(a, dict) for a in axes):
            return "'scenario'.'sweep'.'axes' is not a list of axes"
    pending = manifest.get("pending") or {}
    for key in ("strategies", "cases"):
        names = pending.get(key)
        if names is not None and not (isinstance(names, list)
                                      and all(isinstance(n, str) for n in names)):  # fmt: skip
            return f"'pending'.{key!r} is {reprlib.repr(names)}, not a list of names"
    return None


def missing_records(manifest: Mapping[str, object], found: int) -> int:
    """How many of the run records a finished run left (the manifest's ``records``, counted at
    its end) are no longer there, ``found`` being those read now; 0 for a folder whose manifest
    does not count them, or whose run did not finish."""
    expected = manifest.get("records")
    if manifest.get("complete") is False or not isinstance(expected, int):
        return 0
    return max(0, expected - found)


def case_spec_problem(spec: object) -> str | None:
    """What keeps a line of ``cases.jsonl`` from being a case spec (an object with a string
    ``id``, and a ``point``, ``params`` and ``warnings`` of their types), or None."""
    if not isinstance(spec, dict):
        return f"{reprlib.repr(spec)} is not a case (a JSON object)"
    if not isinstance(spec.get("id"), str):
        return f"'id' is {reprlib.repr(spec.get('id'))}, not a case id"
    return _type_problem(spec, {"point": dict, "params": dict, "warnings": list,
                                "error": str}, "")  # fmt: skip


def read_trace(path: Path) -> pd.DataFrame:
    """The trace (a Parquet file) at ``path``; a ResultsError naming it when it is not a regular
    file or not a Parquet table."""
    try:
        fd = open_regular(path)
    except Unreadable as exc:
        raise ResultsError(f"{path}: broken trace ({exc})") from None
    try:
        with os.fdopen(fd, "rb") as fh:
            return pd.read_parquet(fh)
    except Exception as exc:  # pyarrow's errors are of its own classes
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ResultsError(f"{path}: broken trace (not a Parquet table: {reason})") from None


def trace_readable(path: Path) -> bool:
    """Whether ``path`` is a regular file with a Parquet footer that parses (the data is not
    read: the check of a resume costs a few hundred bytes per run)."""
    import pyarrow.parquet as pq

    try:
        fd = open_regular(path)
    except Unreadable:
        return False
    try:
        with os.fdopen(fd, "rb") as fh:
            pq.read_metadata(fh)
        return True
    except Exception:  # noqa: BLE001 (pyarrow's errors are of its own classes)
        return False


def read_parquet_table(path: Path, schema: Sequence[Column]) -> pd.DataFrame:
    """The Parquet table ``path`` (``tasks.parquet``, ``runs.parquet``), checked to hold the
    columns of ``schema`` with their dtypes; ResultsError naming it otherwise (garbage, the
    other table, a foreign file)."""
    return _checked_table(path, schema, lambda fh: pd.read_parquet(fh))


#: How many of a schema's first columns make a table the per-task or the per-run one (case,
#: strategy, task, priority; case, strategy, status, steps): a table lacking one is another.
IDENTITY_COLUMNS = 4


def read_csv_table(path: Path, schema: Sequence[Column]) -> pd.DataFrame:
    """The CSV table ``path`` (``tasks.csv``, ``runs.csv``) typed by ``schema``
    (:func:`~hqp_compare.schema.read_table`), checked as :func:`read_parquet_table` does."""
    return _checked_table(path, schema, lambda fh: read_table(fh, schema))


def _checked_table(path: Path, schema: Sequence[Column], read) -> pd.DataFrame:
    try:
        fd = open_regular(path, follow=True)
    except Unreadable as exc:
        raise ResultsError(f"{path} cannot be read as a result table ({exc})") from None
    try:
        with os.fdopen(fd, "rb") as fh:
            frame = read(fh)
    except Exception as exc:  # pyarrow's and pandas' errors are of their own classes
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ResultsError(f"{path} cannot be read as a result table ({reason})") from None
    missing = [c.name for c in schema[:IDENTITY_COLUMNS] if c.name not in frame]
    if missing:
        raise ResultsError(f"{path} is not a table of this kind (no column(s) "
                           f"{', '.join(missing)}): put the folder's own table back, or rebuild "
                           "the tables from its runs/ with 'hqp-compare report'")  # fmt: skip
    for c in schema:  # a column a later version added is missing, as in a record without it
        if c.name not in frame:
            frame[c.name] = pd.Series(pd.NA, index=frame.index, dtype=object)
        try:
            frame[c.name] = frame[c.name].astype(c.dtype)
        except (TypeError, ValueError) as exc:
            raise ResultsError(f"{path} has a column of the wrong type: {c.name} is not "
                               f"{c.dtype} ({str(exc).splitlines()[0][:80]})") from None
    return frame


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
        self._format: int | None = None  # of the file names: read from the manifest

    @property
    def format(self) -> int:
        """The results format of the folder's file names: its manifest's ``format_version``
        (1 when absent), this one's for a new folder or an unreadable manifest."""
        if self._format is None:
            try:
                manifest = self.manifest()
            except ResultsError:
                manifest = None
            version = FORMAT_VERSION if manifest is None else manifest.get("format_version", 1)
            self._format = version if isinstance(version, int) else FORMAT_VERSION
        return self._format

    def name(self, label: str) -> str:
        """The file name of a case id or strategy label in this folder's format."""
        return safe_name(label) if self.format >= SAFE_NAMES_FORMAT else legacy_safe_name(label)

    def _run_dir(self, kind: str, case_id: str, point: Mapping[str, object] | None) -> Path:
        base = self.root / kind
        if point:
            base = base / point_name(point)
        return base / self.name(case_id)

    def run_path(self, case_id: str, label: str, point: Mapping | None = None) -> Path:
        return self._run_dir("runs", case_id, point) / f"{self.name(label)}.json"

    def trace_path(self, case_id: str, label: str, point: Mapping | None = None) -> Path:
        return self._run_dir("traces", case_id, point) / f"{self.name(label)}.parquet"

    def read_record(self, path: Path) -> dict:
        """The record at ``path`` (``runs/<case>/<strategy>.json``);
        :class:`~hqp_compare.errors.ResultsError` naming the file and what is wrong with it
        (unreadable, not a regular file, larger than :data:`MAX_RECORD_BYTES`, not UTF-8, not
        JSON or nested too deeply, keys missing, not fitting the schema
        (:func:`record_problem`), another run's or another scenario's)."""
        try:
            record = parse_json(read_bounded(path, MAX_RECORD_BYTES))
        except Unreadable as exc:
            raise ResultsError(f"{path}: broken run record ({exc})") from None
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
        try:
            record = self.read_record(path)
        except ResultsError:
            return False
        if trace and not trace_readable(self.trace_path(case_id, label, point)):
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
        if not os.path.lexists(path):
            return None
        try:
            manifest = parse_json(read_bounded(path, MAX_MANIFEST_BYTES))
        except Unreadable as exc:
            raise ResultsError(f"{path} is broken ({exc}): delete the folder or use another "
                               "--out") from None  # fmt: skip
        problem = manifest_problem(manifest)
        if problem is not None:
            raise ResultsError(f"{path} is broken ({problem}): delete the folder or use "
                               "another --out")  # fmt: skip
        assert isinstance(manifest, dict)
        return manifest

    def check_resume(self, summary: Mapping[str, object]) -> None:
        """Refuse to extend a folder whose manifest is of another scenario, seed or suite
        size (another selection of the same scenario's strategies or cases is fine)."""
        manifest = self.manifest()
        if manifest is None:
            return
        version = manifest.get("format_version", 1)
        if version > FORMAT_VERSION:
            raise ResultsError(f"{self.root} was written in results format {version!r}, newer "
                               f"than this hqp_compare's {FORMAT_VERSION}: upgrade hqp_compare "
                               "or use another --out")  # fmt: skip
        if version < SAFE_NAMES_FORMAT:
            if not legacy_names_agree(self.root):
                raise ResultsError(
                    f"{self.root} was written in results format {version}, whose file names "
                    f"differ from format {FORMAT_VERSION}'s for some of its runs: report, load "
                    "and diff still read it; to run more, use another --out"
                )
            self._format = FORMAT_VERSION  # its names are this format's: it is extended so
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
        for path in walk_files(self.root, ".*.tmp"):
            if path.is_symlink() or path.is_file():  # a folder of that name is not one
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
        if not os.path.lexists(path):
            return []
        specs: list[dict] = []
        try:
            lines = read_bounded(path, MAX_CASES_BYTES).splitlines()
            for number, line in enumerate(lines, 1):
                if not line.strip():
                    continue
                spec = parse_json(line)
                problem = case_spec_problem(spec)
                if problem is not None or not isinstance(spec, dict):
                    raise Unreadable(f"line {number}: {problem}")
                specs.append(spec)
        except Unreadable as exc:
            raise ResultsError(f"{path} is broken ({exc}): delete it to rebuild it from the "
                               "cases run") from None  # fmt: skip
        return specs

    def case_params(self) -> dict[str, dict]:
        """Case id -> the ``params`` it was generated with (empty without ``cases.jsonl``)."""
        return {spec["id"]: spec.get("params", {}) for spec in self.case_specs()}

    def records(self) -> tuple[list[dict], list[str]]:
        """The finished run records, sorted by (case, strategy), and one message per broken
        record (which :meth:`is_done` does not count, so a resume recomputes it)."""
        good, broken = [], []
        runs = self.root / "runs"
        for path in walk_files(runs, folders=True):
            if not path.name.endswith(".json"):  # (a folder named so is where a record goes)
                if path.is_symlink() and path.is_dir():
                    broken.append(f"{path}: a symbolic link to a folder, not read (the results "
                                  "folder never makes links): replace it by a folder")  # fmt: skip
                continue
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

    def traces(self, broken: list[str] | None = None) -> pd.DataFrame:
        """All saved traces, concatenated (long over steps, wide over joints and tasks); a
        trace that cannot be read is a ResultsError naming it, or, with a list ``broken``, is
        left out and named there."""
        frames = []
        for path in walk_files(self.root / "traces", "*.parquet"):
            try:
                frames.append(read_trace(path))
            except ResultsError as exc:
                if broken is None:
                    raise
                broken.append(str(exc))
        return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
