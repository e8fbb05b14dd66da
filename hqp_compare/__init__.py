"""hqp_compare: compare prioritized inverse-kinematics strategies under joint-velocity limits.

``run``, ``load`` and ``Results`` (the Python API, :mod:`hqp_compare.api`) are imported on first
use, so that ``import hqp_compare`` stays light (no pandas, matplotlib or numba).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from .errors import HqpCompareError
from .problem import ProblemError, StepProblem, StepResult
from .provenance.version import __version__
from .strategies import (
    Strategy,
    StrategyError,
    available_strategies,
    get_strategy,
    register_strategy,
)

if TYPE_CHECKING:
    from .api import Results, load, run


#: Names imported from :mod:`hqp_compare.api` on first use.
_LAZY = ("Results", "load", "run")


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(f"{__name__}.api"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])


__all__ = [
    "HqpCompareError",
    "ProblemError",
    "Results",
    "StepProblem",
    "StepResult",
    "Strategy",
    "StrategyError",
    "available_strategies",
    "get_strategy",
    "load",
    "register_strategy",
    "run",
    "__version__",
]
