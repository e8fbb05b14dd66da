"""A case: one robot, initial configuration, task stack, limits and timing."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..kinematics import PlanarArm, Task


@dataclass
class Case:
    """Everything a run needs except the strategy.

    Attributes
    ----------
    id
        Unique identifier within a scenario (used in tables and file names).
    arm
        The robot.
    q0
        Initial configuration [rad], shape ``(n,)``.
    tasks
        Task stack, highest priority first.
    lower, upper
        Joint-velocity bounds [rad/s], shape ``(n,)``.
    dt
        Sampling time ``T`` [s] (explicit Euler ``q += T qdot``).
    horizon
        Simulated time [s]; the run has ``round(horizon / dt)`` steps.
    params
        Parameters that generated the case (recorded so it can be rerun alone).
    """

    id: str
    arm: PlanarArm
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
            "link_lengths": self.arm.link_lengths.tolist(),
            "q0": self.q0.tolist(),
            "tasks": [t.spec() for t in self.tasks],
            "lower": self.lower.tolist(),
            "upper": self.upper.tolist(),
            "dt": self.dt,
            "horizon": self.horizon,
            **({"params": self.params} if self.params else {}),
        }
