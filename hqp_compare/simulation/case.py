"""A case: one robot, initial configuration, task stack, limits and timing."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ..errors import ScenarioError
from ..robots.base import Robot
from ..tasks.base import Task


class StepBox(Protocol):
    """The velocity box of each step (e.g. :class:`~hqp_compare.robots.limits.PositionLimitBox`,
    :class:`~hqp_compare.robots.viable_box.ViableBox`): :meth:`reset` before a run, then
    :meth:`box` once per step, in order. ``project``: the simulator clips a bounded strategy's
    command into the box; ``given_up``: ``(nv,)`` codes of what the last box gave up (None for
    a box that never gives anything up)."""

    @property
    def project(self) -> bool: ...

    @property
    def given_up(self) -> np.ndarray | None: ...

    def reset(self) -> None: ...

    def box(
        self, q: np.ndarray, previous_qdot: np.ndarray, lower: np.ndarray, upper: np.ndarray,
        dt: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)``, ``(nv,)``: the box of the step at ``q`` [rad or m] after the command
        ``previous_qdot`` (zeros at the first step), within ``[lower, upper]`` [rad/s or m/s]."""
        ...


#: How far [steps] ``horizon / dt`` may be from a whole number: decimal round-off only (its
#: error is about 1e-16 relative, 1e-10 steps at the cap of 10^6 steps).
STEP_SLACK = 1e-6


def uneven_horizon(horizon: float, dt: float) -> str:
    """Why ``horizon`` [s] is not a whole number of steps of ``dt`` [s] ("" when it is)."""
    steps = horizon / dt
    if not np.isfinite(steps):
        return f"horizon {horizon:.12g} s / dt {dt:.12g} s = {steps} is not a number of steps"
    if abs(steps - round(steps)) <= STEP_SLACK:
        return ""
    below = int(steps) * dt
    return (f"horizon {horizon:.12g} s is not a whole number of steps of dt = {dt:.12g} s "
            f"({steps:.12g}): give e.g. {below:.12g} or {below + dt:.12g}")  # fmt: skip


@dataclass
class Case:
    """Everything a run needs except the strategy.

    Attributes
    ----------
    id
        Unique identifier within a scenario (used in tables and file names).
    robot
        The robot.
    q0
        Initial configuration, shape ``(nq,)``.
    tasks
        Task stack, highest priority first.
    lower, upper
        Joint-velocity bounds [rad/s or m/s], shape ``(nv,)``.
    dt
        Sampling time ``T`` [s] (explicit Euler on the configuration space,
        ``q <- q (+) T qdot``).
    horizon
        Simulated time [s], a whole number of steps: the run has ``round(horizon / dt)``.
    params
        Parameters that generated the case (recorded so it can be rerun alone).
    priorities
        Priority level of each task, non-decreasing (1 = highest); tasks of equal level form one
        level of the step problem (both feet of a humanoid). Default: one level per task.
    step_box
        A :class:`StepBox`: the velocity box of each step (joint position, acceleration and
        jerk limits folded into ``[lower, upper]``); None keeps ``[lower, upper]``.
    limits
        What the limits are and where each came from (JSON-ready, recorded with the case).
    """

    id: str
    robot: Robot
    q0: np.ndarray
    tasks: list[Task]
    lower: np.ndarray
    upper: np.ndarray
    dt: float
    horizon: float
    params: dict[str, object] = field(default_factory=dict)
    priorities: list[int] = field(default_factory=list)
    step_box: StepBox | None = None
    limits: dict[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        uneven = uneven_horizon(self.horizon, self.dt)
        if uneven:
            raise ScenarioError(f"case {self.id!r}: {uneven}")
        if not self.priorities:
            self.priorities = list(range(1, len(self.tasks) + 1))
        if len(self.priorities) != len(self.tasks) or any(
            b < a for a, b in zip(self.priorities, self.priorities[1:], strict=False)
        ):
            raise ScenarioError(
                f"case {self.id!r}: priorities {self.priorities} must give each of the "
                f"{len(self.tasks)} tasks a level, highest priority (smallest number) first"
            )

    def levels(self) -> list[list[int]]:
        """Indices of the tasks of each priority level, highest level first."""
        levels: dict[int, list[int]] = {}
        for k, level in enumerate(self.priorities):
            levels.setdefault(level, []).append(k)
        return list(levels.values())

    @property
    def steps(self) -> int:
        """Number of control steps."""
        return int(round(self.horizon / self.dt))

    def spec(self) -> dict[str, object]:
        """A JSON-ready description of the case."""
        return {
            "id": self.id,
            **self.robot.spec(),
            "q0": self.q0.tolist(),
            "tasks": [t.spec() for t in self.tasks],
            "lower": self.lower.tolist(),
            "upper": self.upper.tolist(),
            "dt": self.dt,
            "horizon": self.horizon,
            **({"priorities": self.priorities} if len(self.levels()) < len(self.tasks) else {}),
            **({"limits": self.limits} if self.limits else {}),
            **({"params": self.params} if self.params else {}),
        }
