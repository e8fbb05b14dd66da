"""The Strategy interface: one class per strategy, one instance per run."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

from ..problem import StepProblem, StepResult


class Strategy(ABC):
    """Maps a :class:`~hqp_compare.StepProblem` to a joint-velocity command.

    Subclasses set the class attributes below, take their parameters as keyword arguments of
    ``__init__`` (validated there, eagerly), and implement :meth:`solve`. A strategy that keeps
    state between steps (warm starts, persistent solver objects) resets it in :meth:`reset`,
    which the simulator calls at the start of every run.

    Attributes
    ----------
    name
        Registry name, e.g. ``"alpha"``.
    description
        One line shown by ``hqp-compare strategies``.
    strict_priority
        True when a lower-priority task can never change what a higher one achieves (the
        contract tests then check it).
    respects_bounds
        True when every command lies in the joint-velocity box.
    kernel_family
        Strategies of one family call the same compiled kernels (every projection strategy
        calls ``projection_solve``); before the runs, the runner compiles one short run of each
        family of its strategies, the families in parallel across its workers
        (:mod:`hqp_compare.runner.compile_ahead`). Empty (the default): no compiled kernels.
    compile_seconds
        Rough cold compile time [s] of the family's kernels on a 2-core machine: the families
        are compiled longest first.
    handles_inequalities
        True when :meth:`solve` takes the inequality rows of a level
        (:attr:`~hqp_compare.StepProblem.inequalities`). A strategy that cannot leaves it False:
        the runner records its runs on cases with inequality levels as not applicable (never
        failed, never silently dropped).
    """

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    strict_priority: ClassVar[bool] = False
    respects_bounds: ClassVar[bool] = True
    kernel_family: ClassVar[str] = ""
    compile_seconds: ClassVar[float] = 0.0
    handles_inequalities: ClassVar[bool] = False

    @abstractmethod
    def solve(self, problem: StepProblem) -> StepResult:
        """Joint-velocity command for one step."""

    def reset(self) -> None:  # noqa: B027  (an optional hook, not abstract)
        """Forget any state kept from previous steps (no-op for stateless strategies)."""

    def params(self) -> dict[str, object]:
        """Parameters of this instance, recorded in manifests."""
        return {}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params().items())
        return f"{type(self).__name__}({args})"
