"""Storage: atomic file writes, the results folder of a scenario run, its write lock and
the checks that an output can be written."""

from .atomic import atomic_write, atomic_write_text
from .folder_lock import FolderLock
from .results_folder import ResultStore, safe_name
from .writable import writable_file, writable_folder

__all__ = [
    "FolderLock",
    "ResultStore",
    "atomic_write",
    "atomic_write_text",
    "safe_name",
    "writable_file",
    "writable_folder",
]
