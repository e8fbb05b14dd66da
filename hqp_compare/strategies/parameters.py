"""Validation of strategy parameters: each check returns the value or raises
:class:`~hqp_compare.errors.StrategyError` naming the parameter."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping

import numpy as np

from ..errors import BackendError, StrategyError


def check_positive(name: str, value: object, allow_zero: bool = False) -> float:
    """``value`` as a finite float ``> 0`` (``>= 0`` with ``allow_zero``), else StrategyError."""
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        out = float("nan")
    ok = np.isfinite(out) and (out >= 0 if allow_zero else out > 0)
    if not ok or isinstance(value, bool):
        bound = ">= 0" if allow_zero else "> 0"
        raise StrategyError(f"{name} must be a finite number {bound}, got {value!r}")
    return out


def check_flag(name: str, value: object) -> bool:
    """``value`` if it is ``True`` or ``False`` (not merely truthy), else StrategyError."""
    if not isinstance(value, bool):
        raise StrategyError(f"{name} must be True or False, got {value!r}")
    return value


def check_settings(name: str, value: object) -> dict[str, object]:
    """The settings ``value`` (a mapping; ``None``: none) as a new dict, else StrategyError."""
    if value is not None and not isinstance(value, Mapping):
        raise StrategyError(f"{name} must be a mapping, got {value!r}")
    return dict(value or {})


@contextlib.contextmanager
def as_strategy_error() -> Iterator[None]:
    """Re-raise a :class:`~hqp_compare.errors.BackendError` of the block as a StrategyError with
    the same message: an unusable solver, solver setting or backend is a bad strategy parameter."""
    try:
        yield
    except BackendError as exc:
        raise StrategyError(str(exc)) from None
