"""The exact lexicographic cascade of ``hqp`` on a step problem with inequality rows.

Level ``k`` holds equality rows ``J_k x = v_k`` and inequality rows ``lo_k <= C_k x <= hi_k``
(either may be empty). Its violation is measured by a slack ``w_k`` per inequality row, and the
level solves

    minimize_{x, w_k}  1/2 ||J_k x - v_k||^2 + 1/2 ||w_k||^2
    subject to         lo_k <= C_k x - w_k <= hi_k,       lower <= x <= upper,
                       J_j x = J_j x_j*                    (j < k),
                       L_j <= C_j x <= U_j                 (j < k),

with ``L_j = min(lo_j, C_j x_j*)`` and ``U_j = max(hi_j, C_j x_j*)``: the rows of level ``j``
relaxed by exactly their optimal slacks ``w_j* = C_j x_j* - clip(C_j x_j*, lo_j, hi_j)``. The
objective is strictly convex in ``(J_k x, w_k)``, so both are unique at the optimum, and the
constraints above hold a higher level at its optimum exactly: a lower level can change neither
its equality residual nor any of its rows' violations (Kanoun et al. 2011).

As in the equality-only cascade (:mod:`.hqp`), the equality rows are held in null-space form,
``x = x_{k-1} + Z_{k-1} z``; the box and the held inequality rows become general rows on ``z``
(those numerically zero, which ``z`` cannot move, are dropped), and every level's QP in
``(z, w_k)``, with ``P = blockdiag(A'A + eps I, I)``, ``A = J_k Z_{k-1}``, goes through the QP
backend's certified pipeline (:meth:`~hqp_compare.qp.backend.QPBackend.solve`: the KKT
certificate, refined on the active set); an answer with multipliers is also checked for
stationarity, and solved again cold without it. ``(z, w) = (0, w(x_{k-1}))`` is always
feasible: after each level the held bounds are widened to contain ``C_j x_k`` (a
round-off-sized move at most), so no level is ever infeasible. A final minimum-norm level
(``J = I``, ``v = 0``) keeps every held row. Tasks are not rescaled by
:func:`~.task_scaling.balanced` on this path (a level's equality and inequality rows would have
to share one factor).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..problem import StepProblem, StepResult
from ..qp.active_set import ZERO_ROW_TOL
from ..qp.backend import QPBackend
from ..qp.cascade import level_setup
from ..qp.certify import certify
from .fixed_joints import free_joints


def slack(u: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Signed violation ``u - clip(u, lo, hi)`` of rows with values ``u`` (0 inside)."""
    return u - np.minimum(np.maximum(u, lo), hi)


def level_objectives(problem: StepProblem, x: np.ndarray) -> np.ndarray:
    """``sqrt(||J_k x - v_k||^2 + ||w_k(x)||^2)`` per level, shape ``(p,)``: the quantity the
    cascade minimises lexicographically (the equality residual when a level has no
    inequality row) [task units / s]."""
    out = np.empty(problem.num_tasks)
    for k, ((J, v), (C, lo, hi)) in enumerate(
        zip(zip(problem.jacobians, problem.velocities, strict=True), problem.inequalities,
            strict=True)
    ):  # fmt: skip
        w = slack(C @ x, lo, hi)
        out[k] = np.sqrt(np.sum((J @ x - v) ** 2) + np.sum(w**2))
    return out


def _live(rows: np.ndarray) -> np.ndarray:
    """Mask of the rows of ``rows`` that are not numerically zero."""
    return np.einsum("ij,ij->i", rows, rows) > ZERO_ROW_TOL**2


def mixed_cascade(
    problem: StepProblem,
    qp: QPBackend,
    eps: float,
    rank_tol: float,
    min_norm: bool,
    failed: Callable[[int, np.ndarray, str], StepResult],
) -> StepResult:
    """The cascade above for one step; ``failed(k, x, why)`` builds the result of a level ``k``
    the backend cannot solve (``x``: the command of the levels above)."""
    lo, hi = problem.lower, problem.upper
    n = problem.n
    x = np.minimum(np.maximum(0.0, lo), hi)
    free = free_joints(lo, hi)
    bounded = (lo > -np.inf) | (hi < np.inf)
    Z = np.eye(n)[:, free]
    # held inequality rows of the levels above and their relaxed bounds
    F, FL, FU = np.zeros((0, n)), np.zeros(0), np.zeros(0)
    empty = (np.zeros((0, n)), np.zeros(0), np.zeros(0))
    levels = list(zip(problem.jacobians, problem.velocities, problem.inequalities, strict=True))
    if min_norm:
        levels.append((np.eye(n), np.zeros(n), empty))
    for k, (J, v, (C, c_lo, c_hi)) in enumerate(levels):
        d = Z.shape[1]
        r = C.shape[0]
        if d > 0 and (J.shape[0] or r):
            A, Pz, qz, V, rank, _, _ = level_setup.py_func(J, v, x, Z, False, lo, hi, eps,
                                                          rank_tol)  # fmt: skip
            G = C @ Z
            if rank > 0 or _live(G).any():
                z = _solve_level(qp, k, x, Z, Pz, qz, G, C @ x, c_lo, c_hi, F, FL, FU, lo, hi,
                                 bounded)  # fmt: skip
                if isinstance(z, str):
                    return failed(k, x, z)
                x = np.minimum(np.maximum(x + Z @ z, lo), hi)
            if rank > 0:
                Z = Z @ V[:, rank:]
        if r:  # hold this level's rows at their achieved violation
            u = C @ x
            F = np.vstack((F, C))
            FL = np.concatenate((FL, np.minimum(c_lo, u)))
            FU = np.concatenate((FU, np.maximum(c_hi, u)))
        if F.shape[0]:  # round-off: keep x inside every held row
            Fx = F @ x
            FL, FU = np.minimum(FL, Fx), np.maximum(FU, Fx)
    return StepResult(qdot=x)


def _solve_level(
    qp: QPBackend,
    k: int,
    x: np.ndarray,
    Z: np.ndarray,
    Pz: np.ndarray,
    qz: np.ndarray,
    G: np.ndarray,
    g: np.ndarray,
    c_lo: np.ndarray,
    c_hi: np.ndarray,
    F: np.ndarray,
    FL: np.ndarray,
    FU: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    bounded: np.ndarray,
) -> np.ndarray | str:
    """The step ``z`` of level ``k`` (the QP in ``(z, w)`` of the module docstring), or the
    backend's message when it fails. ``G = C_k Z``, ``g = C_k x`` (``r`` rows); ``F`` the held
    rows with bounds ``[FL, FU]``."""
    d, r = Z.shape[1], G.shape[0]
    box = bounded & _live(Z)
    H = F @ Z
    held = _live(H)
    rows = np.vstack((
        np.hstack((Z[box], np.zeros((int(box.sum()), r)))),
        np.hstack((H[held], np.zeros((int(held.sum()), r)))),
        np.hstack((G, -np.eye(r))),
    ))  # fmt: skip
    Fx = F[held] @ x
    lb = np.concatenate((lo[box] - x[box], FL[held] - Fx, c_lo - g))
    ub = np.concatenate((hi[box] - x[box], FU[held] - Fx, c_hi - g))
    P = np.zeros((d + r, d + r))
    P[:d, :d] = Pz
    P[d:, d:] = np.eye(r)
    q = np.concatenate((qz, np.zeros(r)))
    z_ref = np.concatenate((np.zeros(d), slack(g, c_lo, c_hi)))
    slot = ("inequalities", k, d, r, rows.shape[0])
    answer = qp.solve(slot, P, q, rows, lb, ub, z_ref)
    if (answer.z is not None and answer.lam is not None
            and not certify(answer.z, answer.lam, rows, lb, ub, P, q)):  # fmt: skip
        # a warm-started daqp answer can meet every check but stationarity (its model keeps
        # data of the previous step): solve again from scratch
        qp._slots.pop(slot, None)
        answer = qp.solve(slot, P, q, rows, lb, ub, z_ref)
    if answer.z is None:
        return answer.message
    return answer.z[:d]
