"""Storage: atomic file writes, the results folder of a scenario run, its write lock and
the checks that an output can be written."""

from .atomic import atomic_write, atomic_write_text
from .file_names import point_name, safe_name
from .folder_lock import FolderLock
from .guard import ensure_folder
from .results_folder import FORMAT_VERSION, ResultStore
from .writable import check_output_kind, writable_file, writable_folder

__all__ = [
    "FORMAT_VERSION",
    "FolderLock",
    "ResultStore",
    "atomic_write",
    "atomic_write_text",
    "check_output_kind",
    "ensure_folder",
    "point_name",
    "safe_name",
    "writable_file",
    "writable_folder",
]
