"""``weighted`` on a step problem with inequality rows: hard at the top level, soft below.

With level weights ``w_k`` (:func:`~.level_weights.task_weights`, over the levels with rows of
either kind) and a slack ``s_k`` per inequality row of level ``k >= 2``, one QP over the free
joints:

    minimize    sum_k w_k ||J_k x - v_k||^2 + sum_{k>=2} w_k ||s_k||^2 + eps ||x||^2
    subject to  lo_1 <= C_1 x <= hi_1                 (the top level's rows: hard)
                lo_k <= C_k x - s_k <= hi_k            (k >= 2: soft, weighted as the level)
                lower <= x <= upper

scaled by ``1 / max(diag P)`` with ``eps = rho`` after scaling, as the equality-only QP.

Fallback: when the top level's rows and the box are infeasible together (the state already
violates an inequality the box cannot recover this step) the backend fails on the hard QP; the
step is then solved with the top level's rows soft too, their slacks weighted
:data:`SOFTENED_WEIGHT` times ``w_1``. That step is not failed: its command is the documented
answer; the result's ``message`` says so and the strategy counts it in ``softened_steps``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Protocol

import numpy as np

from ..problem import StepProblem, StepResult
from .fixed_joints import eliminate_fixed_joints
from .hqp_inequalities import slack
from .level_weights import task_weights

if TYPE_CHECKING:
    from ..qp.backend import QPBackend


class WeightedLike(Protocol):
    """What this module reads of a :class:`~.weighted.Weighted` (typed here, not imported:
    ``weighted`` imports this module)."""

    softened_steps: int

    @property
    def weights(self) -> Sequence[float]: ...

    @property
    def regularization(self) -> float: ...

    @property
    def qp(self) -> QPBackend: ...

#: Weight of the top level's softened rows in the fallback, relative to ``w_1``.
SOFTENED_WEIGHT = 1e6


def weighted_mixed(strategy: WeightedLike, problem: StepProblem) -> StepResult:
    """The weighted QP above for one step (the hard version, else the softened fallback)."""

    free, x0, jacobians, velocities = eliminate_fixed_joints(problem)
    if not free.any():
        return StepResult(qdot=x0)
    fixed = ~free
    rows = np.diff(problem.row_starts) + np.diff(problem.inequality_starts)
    w = np.ones(problem.num_tasks)
    w[rows > 0] = task_weights(strategy.weights, int(np.count_nonzero(rows)))
    ineq = [(C[:, free], lo - C[:, fixed] @ x0[fixed], hi - C[:, fixed] @ x0[fixed])
            for C, lo, hi in problem.inequalities]  # fmt: skip
    answer = _solve(strategy, problem, free, x0, jacobians, velocities, ineq, w, soft_top=False)
    if answer.z is not None:
        return _command(answer.z, free, x0, problem)
    reason = answer.message
    answer = _solve(strategy, problem, free, x0, jacobians, velocities, ineq, w, soft_top=True)
    if answer.z is None:
        return StepResult(qdot=x0, failed=True, message=f"weighted: {answer.message}")
    strategy.softened_steps += 1
    result = _command(answer.z, free, x0, problem)
    result.message = (
        f"weighted: the top level's inequality rows and the box are infeasible together "
        f"({reason}); solved with them soft, weighted {SOFTENED_WEIGHT:g} x w_1"
    )
    return result


def _command(z: np.ndarray, free: np.ndarray, x0: np.ndarray, problem: StepProblem) -> StepResult:
    x = x0.copy()
    x[free] = np.minimum(np.maximum(z[: int(free.sum())], problem.lower[free]),
                         problem.upper[free])  # fmt: skip
    return StepResult(qdot=x)


def _solve(strategy, problem, free, x0, jacobians, velocities, ineq, w, soft_top):
    """One QP in ``(x_free, s)``: the top level's rows hard unless ``soft_top``."""
    d = int(free.sum())
    sw = np.repeat(np.sqrt(w), [J.shape[0] for J in jacobians])
    Jw = np.vstack(jacobians) * sw[:, None]
    vw = np.concatenate(velocities) * sw
    hard = [] if soft_top else [0]
    soft = [k for k in range(len(ineq)) if k not in hard and ineq[k][0].shape[0]]
    slack_w = np.concatenate([np.full(ineq[k][0].shape[0], w[k] * (SOFTENED_WEIGHT if k == 0
                                                                  else 1.0)) for k in soft]
                             or [np.zeros(0)])  # fmt: skip
    r = slack_w.shape[0]
    P = np.zeros((d + r, d + r))
    P[:d, :d] = Jw.T @ Jw
    P[d:, d:] = np.diag(slack_w)
    c = 1.0 / max(float(P.diagonal().max()), 1e-300)
    P *= c
    P[np.arange(d), np.arange(d)] += strategy.regularization
    q = np.concatenate((-(Jw.T @ vw) * c, np.zeros(r)))
    lo, hi = problem.lower[free], problem.upper[free]
    blocks = [np.hstack((np.eye(d), np.zeros((d, r))))]
    lbs, ubs = [lo], [hi]
    for k in hard:
        C, c_lo, c_hi = ineq[k]
        blocks.append(np.hstack((C, np.zeros((C.shape[0], r)))))
        lbs.append(c_lo)
        ubs.append(c_hi)
    start = d
    for k in soft:
        C, c_lo, c_hi = ineq[k]
        S = np.zeros((C.shape[0], r))
        S[:, start - d : start - d + C.shape[0]] = -np.eye(C.shape[0])
        start += C.shape[0]
        blocks.append(np.hstack((C, S)))
        lbs.append(c_lo)
        ubs.append(c_hi)
    rows = np.vstack(blocks)
    z_ref = None
    if not hard or ineq[0][0].shape[0] == 0:  # (clip(0), its slacks) is feasible
        x_ref = x0[free]
        s_ref = [slack(ineq[k][0] @ x_ref, ineq[k][1], ineq[k][2]) for k in soft]
        z_ref = np.concatenate([x_ref, *s_ref])
    slot = ("weighted-inequalities", d, r, rows.shape[0], soft_top)
    return strategy.qp.solve(slot, P, q, rows, np.concatenate(lbs), np.concatenate(ubs), z_ref)
