"""Joints whose box has no room: detected, and removed from a step problem before a QP."""

from __future__ import annotations

import numpy as np

from ..problem import StepProblem

#: Box widths ``upper - lower`` at most this (relative to ``1 + max|bound|``) mark a fixed joint.
FIXED_JOINT_TOL = 1e-12


def free_joints(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Boolean mask, shape ``(n,)``, of the joints whose box has room (``upper > lower``).

    A joint with ``upper - lower <= FIXED_JOINT_TOL * (1 + max(|lower|, |upper|))`` is fixed at
    ``clip(0, lower, upper)``: the QP strategies give it no variable, since a zero-width box is a
    degenerate constraint for every solver. A joint with an infinite bound is free.
    """
    width = upper - lower
    scale = 1.0 + np.maximum(np.abs(lower), np.abs(upper))
    return (width > FIXED_JOINT_TOL * scale) | (width == np.inf)


def eliminate_fixed_joints(
    problem: StepProblem,
) -> tuple[np.ndarray, np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """Remove the fixed joints (:func:`free_joints`) from a problem.

    Returns
    -------
    free
        Mask of the free joints, shape ``(n,)``.
    x0
        ``clip(0, lower, upper)``, shape ``(n,)``: the fixed joints' values.
    jacobians, velocities
        ``J_k[:, free]`` and ``v_k - J_k[:, fixed] x0[fixed]`` per task.
    """
    lo, hi = problem.lower, problem.upper
    x0 = np.minimum(np.maximum(0.0, lo), hi)
    free = free_joints(lo, hi)
    if free.all():
        return free, x0, list(problem.jacobians), list(problem.velocities)
    fixed = ~free
    jacobians = [J[:, free] for J in problem.jacobians]
    velocities = [
        v - J[:, fixed] @ x0[fixed]
        for J, v in zip(problem.jacobians, problem.velocities, strict=True)
    ]
    return free, x0, jacobians, velocities
