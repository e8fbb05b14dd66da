"""Scenario runner: every (case, strategy) run in worker processes, written durably, resumable.

The exports are imported on first use: a worker process imports :mod:`.worker` only (no
pandas, no progress bar).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .suite import RunRecord, run_scenario
    from .worker import run_one

__all__ = ["RunRecord", "run_one", "run_scenario"]

_HOMES = {"RunRecord": ".suite", "run_scenario": ".suite", "run_one": ".worker"}


def __getattr__(name: str) -> Any:
    if name in _HOMES:
        return getattr(importlib.import_module(_HOMES[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
