"""Task-priority contributions ``qdot_k`` shared by the analytic strategies (paper eqs. 6-8).

augmented (the paper's eq. 6):   qdot_k = N_{1..k-1} J_k^# v_k
successive (Siciliano-Slotine):  qdot_k = (J_k N_{1..k-1})^# (v_k - J_k sum_{j<k} qdot_j)

with ``N_{1..k-1}`` the exact projector onto the null space of the stacked ``J_1..J_{k-1}`` and
``^#`` the damped pseudo-inverse of :func:`hqp_compare.linalg.damped_pinv`.
"""

from __future__ import annotations

from abc import abstractmethod

import numpy as np

from ..linalg import DEFAULT_DAMPING, DEFAULT_THRESHOLD, damped_pinv, null_projector
from ..problem import StepProblem, StepResult
from .base import Strategy

PROJECTIONS = ("augmented", "successive")
#: Relative excess over the box that counts as floating-point round-off of a scaling.
BOX_ROUNDOFF = 1e-12


def task_contributions(
    problem: StepProblem,
    projection: str = "augmented",
    damping: float = DEFAULT_DAMPING,
    threshold: float = DEFAULT_THRESHOLD,
) -> list[np.ndarray]:
    """Unscaled per-task joint velocities ``qdot_k``, each shape ``(n,)``, highest priority first."""
    n = problem.n
    contributions: list[np.ndarray] = []
    N = np.eye(n)
    total = np.zeros(n)
    for k, (J, v) in enumerate(zip(problem.jacobians, problem.velocities, strict=True)):
        if projection == "augmented":
            qk = N @ (damped_pinv(J, damping, threshold) @ v)
        else:
            qk = damped_pinv(J @ N, damping, threshold) @ (v - J @ total)
        contributions.append(qk)
        total = total + qk
        if k + 1 < problem.num_tasks:
            N = null_projector(np.vstack(problem.jacobians[: k + 1]))
    return contributions


class ProjectionStrategy(Strategy):
    """Base of the strategies that combine the contributions ``qdot_k`` of eq. (8).

    Parameters
    ----------
    projection
        ``"augmented"`` (the paper, default) or ``"successive"``.
    damping
        Maximal damping factor of the damped least-squares inverse.
    threshold
        Smallest singular value below which damping starts.
    """

    def __init__(
        self,
        projection: str = "augmented",
        damping: float = DEFAULT_DAMPING,
        threshold: float = DEFAULT_THRESHOLD,
    ) -> None:
        if projection not in PROJECTIONS:
            raise ValueError(f"projection must be one of {PROJECTIONS}, got {projection!r}")
        if not (damping >= 0 and np.isfinite(damping)):
            raise ValueError(f"damping must be a finite number >= 0, got {damping!r}")
        if not (threshold > 0 and np.isfinite(threshold)):
            raise ValueError(f"threshold must be a finite number > 0, got {threshold!r}")
        self.projection = projection
        self.damping = float(damping)
        self.threshold = float(threshold)

    def params(self) -> dict[str, object]:
        return {"projection": self.projection, "damping": self.damping, "threshold": self.threshold}

    def solve(self, problem: StepProblem) -> StepResult:
        contributions = task_contributions(problem, self.projection, self.damping, self.threshold)
        return self.combine(contributions, problem)

    @abstractmethod
    def combine(self, contributions: list[np.ndarray], problem: StepProblem) -> StepResult:
        """Turn the contributions ``qdot_k`` into the command."""


def roundoff_slack(problem: StepProblem) -> float:
    """Absolute slack [rad/s] by which a scaled command may leave the box through round-off."""
    return BOX_ROUNDOFF * (
        1.0 + float(np.max(np.abs(np.concatenate((problem.lower, problem.upper)))))
    )


def clip_fallback(
    qdot: np.ndarray, problem: StepProblem, scales: np.ndarray | None = None
) -> StepResult:
    """Clip round-off out of a scaled command; a real violation (the box excludes zero, so no
    scaling fits) is clipped too and reported as a failed step."""
    inside = np.clip(qdot, problem.lower, problem.upper)
    if float(np.max(np.abs(inside - qdot))) <= 2.0 * roundoff_slack(problem):
        return StepResult(qdot=inside, scales=scales)
    return StepResult(
        qdot=inside,
        scales=scales,
        failed=True,
        message="the joint-velocity box excludes zero: no scaling fits, command clipped",
    )
