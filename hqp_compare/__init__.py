"""hqp_compare: compare prioritized inverse-kinematics strategies under joint-velocity limits."""

from .errors import HqpCompareError
from .problem import ProblemError, StepProblem, StepResult
from .strategies import (
    Strategy,
    StrategyError,
    available_strategies,
    get_strategy,
    register_strategy,
)

__version__ = "0.1.0"

__all__ = [
    "HqpCompareError",
    "ProblemError",
    "StepProblem",
    "StepResult",
    "Strategy",
    "StrategyError",
    "available_strategies",
    "get_strategy",
    "register_strategy",
    "__version__",
]
