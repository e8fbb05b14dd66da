"""Scenario runner: every (case, strategy) run in worker processes, written durably, resumable."""

from .suite import RunRecord, run_scenario
from .worker import run_one

__all__ = ["RunRecord", "run_one", "run_scenario"]
