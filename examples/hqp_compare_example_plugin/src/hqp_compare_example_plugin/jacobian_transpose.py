"""``jacobian-transpose``: priority-weighted Jacobian transpose, scaled into the box.

The Jacobian-transpose method (Wolovich and Elliott 1984) moves along the steepest-descent
direction of the task error instead of inverting the Jacobian, so it needs no pseudo-inverse
and never blows up near singularities. Here the tasks are stacked with geometric priority
weights ``w_k = ratio**(k-1)``::

    J_w = [w_1 J_1; ...; w_p J_p],   v_w = [w_1 v_1; ...; w_p v_p]
    d   = J_w^T v_w                                  (steepest descent of ||J_w qdot - v_w||^2)
    a   = gain * (J_w d . v_w) / ||J_w d||^2          (exact line search along d, times gain)
    qdot = c a d,  c = the largest value in (0, 1] with lower <= c a d <= upper

Scaling the whole command keeps its direction inside the joint-velocity box. Priorities are
only soft (a lower task can still slow a higher one), so ``strict_priority`` is False.
"""

from __future__ import annotations

import numpy as np

from hqp_compare import StepProblem, StepResult, Strategy
from hqp_compare.linalg import max_feasible_scale


class JacobianTranspose(Strategy):
    """Weighted Jacobian transpose with an optimal step, scaled uniformly into the box.

    Parameters
    ----------
    ratio
        Weight of each priority level relative to the one above, in ``(0, 1]``
        (``w_k = ratio**(k-1)``; 1 treats all tasks alike).
    gain
        Multiplier of the optimal step length, in ``(0, 2)`` (1: exact line search).
    """

    name = "jacobian-transpose"
    description = "priority-weighted Jacobian transpose with optimal step, scaled into the box"
    strict_priority = False
    respects_bounds = True

    def __init__(self, ratio: float = 0.1, gain: float = 1.0) -> None:
        if not (0.0 < ratio <= 1.0):
            raise ValueError(f"ratio must be in (0, 1], got {ratio!r}")
        if not (0.0 < gain < 2.0):
            raise ValueError(f"gain must be in (0, 2), got {gain!r}")
        self.ratio = float(ratio)
        self.gain = float(gain)

    def params(self) -> dict[str, object]:
        return {"ratio": self.ratio, "gain": self.gain}

    def solve(self, problem: StepProblem) -> StepResult:
        weights = self.ratio ** np.arange(problem.num_tasks)
        J = np.vstack([w * Jk for w, Jk in zip(weights, problem.jacobians, strict=True)])
        v = np.concatenate([w * vk for w, vk in zip(weights, problem.velocities, strict=True)])
        d = J.T @ v
        Jd = J @ d
        denom = float(Jd @ Jd)
        if denom <= np.finfo(float).tiny:  # no task can move (v = 0 or v orthogonal to J)
            return StepResult(qdot=np.clip(np.zeros(problem.n), problem.lower, problem.upper))
        u = (self.gain * float(Jd @ v) / denom) * d
        c = max_feasible_scale(u, problem.lower, problem.upper)
        qdot = np.clip(c * u, problem.lower, problem.upper)  # clip removes round-off only
        if c == 0.0 and np.any(u):
            return StepResult(qdot=qdot, failed=True, message="the box excludes zero: clipped")
        return StepResult(qdot=qdot)
