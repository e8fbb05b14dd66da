"""Results from a results folder written by ``hqp-compare run`` or :func:`hqp_compare.run`."""

from __future__ import annotations

import os
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import ResultsError, UsageError
from ..metrics.sweep import axes_from_manifest
from ..reporting.folder_report import read_manifest, read_tables
from ..storage import ResultStore
from ..storage.results_folder import missing_records, read_trace
from .errors import public
from .results import Results, TraceItem

if TYPE_CHECKING:
    from ..runner.suite import RunRecord


@public
def load(folder: str | os.PathLike) -> Results:
    """The results of ``folder``: a single case, a suite or a sweep, complete or interrupted.

    Raises
    ------
    ResultsError
        When ``folder`` does not exist, is not a folder, or is not a results folder (no
        ``manifest.json``, no runs).
    """
    if not isinstance(folder, (str, os.PathLike)):
        raise UsageError(f"folder must be a path (str or os.PathLike), got {folder!r}")
    folder = Path(folder)
    if not folder.exists():
        raise ResultsError(f"{folder}: no such results folder")
    if not folder.is_dir():
        raise ResultsError(f"{folder} is not a folder: give a results folder written by "
                           "'hqp-compare run'")  # fmt: skip
    return folder_results(folder, read_manifest(folder))


def folder_results(folder: Path, manifest: dict, tables: tuple | None = None,
                   run_record: RunRecord | None = None) -> Results:  # fmt: skip
    """The :class:`Results` of ``folder`` with its ``manifest``; ``tables`` are its
    ``(tasks, runs, broken)`` when already read, ``run_record`` what a run just did."""
    store = ResultStore(folder, scenario=(manifest.get("scenario") or {}).get("sha256"))
    if tables is None:
        tables = read_tables(store, [a.key for a in axes_from_manifest(manifest)])
    tasks, runs, broken = tables
    missing = missing_records(manifest, len(runs))
    if missing:  # records deleted since the run ended: not complete
        manifest = {**manifest, "complete": False, "missing": missing}
    records = store.records()[0] if (folder / "runs").is_dir() else None
    if records is not None:
        paths = ((r, store.trace_path(r["case"], r["strategy"], r["point"])) for r in records)
        traces = [TraceItem(r["case"], r["strategy"], r["point"], partial(read_trace, p))
                  for r, p in paths if p.is_file()]  # fmt: skip
    elif (folder / "traces.parquet").is_file():
        frame = read_trace(folder / "traces.parquet")
        traces = [TraceItem(str(c), str(s), {}, partial(group.reset_index, drop=True))
                  for (c, s), group in frame.groupby(["case", "strategy"], sort=False)]
    else:
        traces = []
    return Results(tasks, runs, manifest, case_specs=store.case_specs(), traces=traces,
                   records=records, folder=folder, broken=broken, run_record=run_record)
