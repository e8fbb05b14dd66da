"""Scenario runner: every (case, strategy) run, in parallel, written durably, resumable."""

from .suite import RunRecord, run_one, run_scenario

__all__ = ["RunRecord", "run_one", "run_scenario"]
