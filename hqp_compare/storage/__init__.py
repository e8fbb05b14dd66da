"""Storage: atomic file writes and the results folder of a scenario run."""

from .atomic import atomic_write, atomic_write_text
from .results_folder import ResultStore, safe_name

__all__ = ["ResultStore", "atomic_write", "atomic_write_text", "safe_name"]
