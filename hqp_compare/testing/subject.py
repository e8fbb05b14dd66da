"""The strategy under test: a factory of fresh instances, and calls that turn its misbehaviour
(an exception, an unusable answer) into a :class:`Failure` naming the problem."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import StrategyError
from ..problem import StepProblem, StepResult
from ..strategies.base import Strategy
from ..strategies.registry import get_strategy
from .problem_set import ContractProblem


class Failure(Exception):
    """One broken promise; its message says which, and on which problem."""


@dataclass
class Subject:
    """The strategy under test.

    Attributes
    ----------
    label
        Name used in messages (the registry name, class name or factory name).
    factory
        Returns a fresh instance on every call (the same one when ``single_instance``).
    single_instance
        True when the user gave an instance: there is no second one to compare with.
    """

    label: str
    factory: Callable[[], Strategy]
    single_instance: bool = False

    def make(self) -> Strategy:
        """A fresh instance; raises :class:`Failure` if the factory fails or returns no Strategy."""
        try:
            strategy = self.factory()
        except Exception as exc:
            raise Failure(f"creating the strategy raised {type(exc).__name__}: {exc}") from exc
        if not isinstance(strategy, Strategy):
            raise Failure(
                f"the factory returned {strategy!r}, not an hqp_compare.Strategy instance"
            )
        return strategy


def make_subject(strategy: object, params: dict[str, object]) -> Subject:
    """Turn a name, spec, class, instance or factory (and its parameters) into a :class:`Subject`.

    Raises
    ------
    StrategyError
        Unknown name or spec, a class that is no Strategy, parameters given with an instance or
        factory, or anything else.
    """
    if isinstance(strategy, str):
        get_strategy(strategy, **params)  # fail here, with the registry's message
        return Subject(strategy, lambda: get_strategy(strategy, **params))
    if inspect.isclass(strategy):
        if not issubclass(strategy, Strategy):
            raise StrategyError(f"{strategy!r} is not a subclass of hqp_compare.Strategy")
        label = strategy.name or strategy.__qualname__
        return Subject(label, lambda: strategy(**params))
    if params:
        raise StrategyError(
            "parameters are only accepted with a name, spec or class; "
            f"put them in the factory instead (got {sorted(params)})"
        )
    if isinstance(strategy, Strategy):
        return Subject(strategy.name or type(strategy).__qualname__, lambda: strategy, True)
    if callable(strategy):
        return Subject(getattr(strategy, "__name__", repr(strategy)), strategy)
    raise StrategyError(
        "strategy must be a registry name or spec, a Strategy subclass, a Strategy instance or "
        f"a callable returning one; got {strategy!r}"
    )


def fresh(strategy: Strategy) -> Strategy:
    """``strategy`` after ``reset()``."""
    strategy.reset()
    return strategy


def solve(strategy: Strategy, cp: ContractProblem, problem: StepProblem | None = None) -> object:
    """``strategy.solve(problem)`` (default ``cp.problem``); an exception becomes a Failure."""
    problem = cp.problem if problem is None else problem
    try:
        return strategy.solve(problem)
    except Exception as exc:
        raise Failure(
            f"solve() raised {type(exc).__name__}: {exc} on {cp.describe()}; a strategy must "
            "return a command (flag failed=True and fall back) instead of raising"
        ) from exc


def qdot_of(result: object, cp: ContractProblem) -> np.ndarray:
    """``result.qdot`` as a float array of shape ``(n,)``; a Failure if it is not a finite one."""
    if not isinstance(result, StepResult):
        raise Failure(f"solve() returned {result!r}, not a StepResult, on {cp.describe()}")
    try:
        qdot = np.asarray(result.qdot, dtype=float)
    except (TypeError, ValueError) as exc:
        raise Failure(f"qdot={result.qdot!r} is not numeric on {cp.describe()}") from exc
    n = cp.problem.n
    if qdot.shape != (n,):
        raise Failure(f"qdot has shape {qdot.shape}, expected ({n},), on {cp.describe()}")
    if not np.all(np.isfinite(qdot)):
        raise Failure(f"qdot is not finite ({qdot}) on {cp.describe()}")
    return qdot


def solved_qdot(
    strategy: Strategy, cp: ContractProblem, problem: StepProblem | None = None
) -> np.ndarray:
    """:func:`qdot_of` :func:`solve`: the checked command for ``problem`` (default ``cp``'s)."""
    return qdot_of(solve(strategy, cp, problem), cp)
