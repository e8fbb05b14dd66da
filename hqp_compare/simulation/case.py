"""A case: one robot, initial configuration, task stack, limits and timing."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..robots.base import Robot
from ..tasks.base import Task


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
        Simulated time [s]; the run has ``round(horizon / dt)`` steps.
    params
        Parameters that generated the case (recorded so it can be rerun alone).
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
            **({"params": self.params} if self.params else {}),
        }
