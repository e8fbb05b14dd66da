"""Checks that an output folder or file can be written, before any work is done.

Each failure is one :class:`~hqp_compare.errors.ResultsError` line naming the path, the cause
(a file in the way, a read-only file system, no permission) and the fix.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import ResultsError
from .atomic import private_temporary
from .guard import Unreadable, parse_json, read_bounded
from .results_folder import MAX_MANIFEST_BYTES

#: The entries of a results folder (its files and folders, by name or pattern), which no
#: other output may land on or in.
FOLDER_ENTRIES = ("manifest.json", "report.md", "cases.jsonl", "tasks.csv", "runs.csv",
                  "tasks.parquet", "runs.parquet", "traces.parquet", ".lock", "aggregate_*.csv",
                  "sweep_*.csv", "bench.csv", "growth.csv", "bench.md", "runs", "traces",
                  "figures", ".*.tmp")  # fmt: skip


def check_outside_results(path: Path, what: str) -> None:
    """ResultsError when ``path`` (as given, or where its links lead) is one of the files or
    folders of a results folder (:data:`FOLDER_ENTRIES`: ``A/manifest.json``, ``A/runs/...``,
    ``A/figures``), where an output would overwrite or mix with that folder's own files; the
    results folder itself (a resume) and other files beside its own are fine."""
    import fnmatch

    seen = set()
    for form in (os.path.abspath(path), os.path.realpath(path)):
        if form in seen:
            continue
        seen.add(form)
        target = Path(form)
        for folder in target.parents:
            if not os.path.isfile(folder / "manifest.json"):
                continue
            entry = target.relative_to(folder).parts[0]
            if any(fnmatch.fnmatch(entry, pattern) for pattern in FOLDER_ENTRIES):
                where = entry if target.parent == folder else f"{entry}/"
                raise ResultsError(f"{what} {path} is inside the results folder {folder} (its "
                                   f"{where}): writing there would break that folder; give a "
                                   "path outside it")  # fmt: skip
            break  # the innermost results folder decides


def writable_folder(path: Path, what: str = "--out") -> Path:
    """Create ``path`` (and its parents) if needed and check a file can be written in it
    (not inside the files of a results folder: :func:`check_outside_results`)."""
    path = Path(path)
    check_outside_results(path, what)
    if path.exists() and not path.is_dir():
        raise ResultsError(f"{what} {path} is a file, not a folder: give a folder path")
    for parent in path.parents:
        if parent.exists() and not parent.is_dir():
            raise ResultsError(f"{what} {path} is under {parent}, which is a file: give a "
                               "folder path")  # fmt: skip
    try:
        path.mkdir(parents=True, exist_ok=True)
        with private_temporary(path / "write-probe"):  # created, then removed
            pass
    except OSError as exc:
        raise ResultsError(f"{what} {path} cannot be written ({exc.strerror or exc}): choose a "
                           "writable folder") from None  # fmt: skip
    return path


def writable_file(path: Path, what: str) -> Path:
    """Check that the file ``path`` can be written (its folder exists or is made, and is
    writable; ``path`` is not a folder, nor inside a results folder, whose files only a run or
    a report writes: any folder above it holding a ``manifest.json``)."""
    path = Path(path)
    if path.is_dir():
        raise ResultsError(f"{what} {path} is a folder: give a file path")
    check_outside_results(path, what)
    for folder in path.absolute().parents:
        if (folder / "manifest.json").is_file():
            raise ResultsError(f"{what} {path} is inside the results folder {folder}: write it "
                               "somewhere else")
    writable_folder(path.parent, what=f"{what} {path}: folder")
    return path


#: What :func:`~hqp_compare.runner.run_scenario` writes in a folder without a manifest.
RUN_SCENARIO_FILES = {"runs", "traces", "cases.jsonl"}


def check_output_kind(path: Path, bench: bool, what: str = "--out") -> None:
    """Refuse to write the results of a run (``bench`` False) or a benchmark into a folder
    ``path`` that holds files but no ``manifest.json`` (not a results folder: a run would mix
    its files with others), or the manifest of the other kind. Hidden files (a lock, the
    temporaries of an interrupted write, ``.DS_Store``, ``.ipynb_checkpoints``) do not count,
    nor the runs of :func:`~hqp_compare.runner.run_scenario` (``runs/``, ``traces/``,
    ``cases.jsonl``: no manifest of their own)."""
    entries = [p.name for p in path.iterdir() if not p.name.startswith(".")]
    if not entries or (not bench and set(entries) <= RUN_SCENARIO_FILES):
        return
    manifest = path / "manifest.json"
    if not os.path.lexists(manifest):
        raise ResultsError(f"{what} {path} holds files ({', '.join(sorted(entries)[:3])}"
                           f"{', ...' if len(entries) > 3 else ''}) but no manifest.json: not "
                           "a results folder; give a new or empty folder")  # fmt: skip
    try:
        recorded = parse_json(read_bounded(manifest, MAX_MANIFEST_BYTES))
    except Unreadable:
        return  # broken: named by whoever reads it (ResultStore.manifest)
    is_bench = isinstance(recorded, dict) and recorded.get("scenario") is None
    if is_bench != bench:
        held = "a benchmark" if is_bench else "the results of a run"
        raise ResultsError(f"{what} {path} holds {held}: give another folder")
