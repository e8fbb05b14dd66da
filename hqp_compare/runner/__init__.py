"""Scenario runner: every (case, strategy) run, in parallel, written durably, resumable."""

from .store import ResultStore
from .suite import RunRecord, run_one, run_scenario

__all__ = ["ResultStore", "RunRecord", "run_one", "run_scenario"]
