"""Strategies: one module per strategy, all registered in :mod:`.registry`.

Importing this package registers the built-ins; plugins are found through entry points.
"""

from . import alpha, clip, hqp, hqp_cvxpy, hqp_daqp, sns, unconstrained, uniform, weighted  # noqa: F401, E501  (registers built-ins)
from .base import Strategy
from .registry import (
    StrategyError,
    available_strategies,
    get_strategy,
    plugin_errors,
    register_strategy,
    strategy_class,
)

__all__ = [
    "Strategy",
    "StrategyError",
    "available_strategies",
    "get_strategy",
    "plugin_errors",
    "register_strategy",
    "strategy_class",
]
