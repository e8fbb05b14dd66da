"""The cascade of ``hqp-cvxpy`` on a step problem with inequality rows: the oracle of
:mod:`.hqp_inequalities`, modelled independently.

In the full joint space (no null space, no regularisation), for k = 1..p, with a slack variable
``w_k`` per inequality row of the level:

    minimize_{x, w_k}  ||J_k x - v_k||^2 + ||w_k||^2
    subject to         lo_k <= C_k x - w_k <= hi_k,        lower <= x <= upper,
                       |J_j x - y_j*| <= tol (1 + |y_j*|)  componentwise            (j < k),
                       lo_j + min(w_j*, 0) - b_j <= C_j x <= hi_j + max(w_j*, 0) + b_j  (j < k),

``y_j* = J_j x_j*``, ``w_j*`` the slack the solver returned at level ``j``,
``b_j = tol (1 + |bound|)`` per side and ``tol`` the strategy's ``tolerance`` times
:data:`BAND_FACTOR` (no refinement follows: a thinner band leaves the levels below less to buy
with it); infinite sides are no constraint. Each level's data are
divided by ``1 + max(||v_k||_inf, finite |lo_k|, |hi_k|)``. A final level (``min_norm``)
minimises ``||x||^2`` subject to every held constraint. The levels are solved by the conic
solver to tight tolerances and not refined: a level counts as exact (``last_certified``) when
the solver reports ``optimal``; the held constraints are widened 100 and 10^4 times when it
reports anything else.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..problem import StepProblem, StepResult
from .fixed_joints import free_joints

#: Tolerances of the conic solvers on this path (tighter than the equality path's, which
#: refines its answers).
MIXED_CVXPY_OPTIONS: dict[str, dict[str, object]] = {
    "CLARABEL": {
        "tol_gap_abs": 1e-10,
        "tol_gap_rel": 1e-10,
        "tol_feas": 1e-10,
        "tol_ktratio": 1e-8,
        "max_iter": 400,
    },  # fmt: skip
    "SCS": {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iters": 200_000},
}

#: Factor on the strategy's ``tolerance`` for the held constraints of this path (1e-8 -> 1e-10:
#: the gaps of an exact cascade to it measured on random mixed problems fall from ~1e-6 to ~5e-8).
BAND_FACTOR = 1e-2

#: Factors on ``tolerance`` tried in turn for the constraints holding the levels above.
WIDEN = (1.0, 1e2, 1e4)


def _sides(expr: Any, lo: np.ndarray, hi: np.ndarray, scale: float = 1.0) -> list[Any]:
    """The constraints ``lo / scale <= expr <= hi / scale`` on the rows with a finite side."""
    out = []
    has_lo, has_hi = np.flatnonzero(lo > -np.inf), np.flatnonzero(hi < np.inf)
    if has_lo.size:
        out.append(expr[has_lo] >= lo[has_lo] / scale)
    if has_hi.size:
        out.append(expr[has_hi] <= hi[has_hi] / scale)
    return out


def cvxpy_mixed_cascade(
    problem: StepProblem,
    solver: str,
    options: Mapping[str, object],
    tolerance: float,
    min_norm: bool,
) -> tuple[StepResult, list[bool], str]:
    """The cascade above: ``(result, certified per level, failure)``; on a failure the result
    keeps the levels solved so far and ``failure`` says why (the step is then failed unless
    only the minimum-norm level failed)."""
    import cvxpy as cp

    lo, hi = problem.lower, problem.upper
    n = problem.n
    fixed = ~free_joints(lo, hi)
    x0 = np.minimum(np.maximum(0.0, lo), hi)
    x = cp.Variable(n)
    box = _sides(x[~fixed], lo[~fixed], hi[~fixed]) if (~fixed).any() else []
    if fixed.any():
        box.append(x[fixed] == x0[fixed])
    held: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (rows, lower, upper)
    empty = (np.zeros((0, n)), np.zeros(0), np.zeros(0))
    levels = list(zip(problem.jacobians, problem.velocities, problem.inequalities, strict=True))
    if min_norm:
        levels.append((np.eye(n), np.zeros(n), empty))
    certified: list[bool] = []
    x_k = x0
    for k, (J, v, (C, c_lo, c_hi)) in enumerate(levels):
        finite = np.concatenate((np.abs(v), np.abs(c_lo[np.isfinite(c_lo)]),
                                 np.abs(c_hi[np.isfinite(c_hi)])))  # fmt: skip
        scale = 1.0 + float(finite.max(initial=0.0))
        w = cp.Variable(C.shape[0]) if C.shape[0] else None
        terms = [cp.sum_squares(J @ x / scale - v / scale)] if J.shape[0] else []
        own = []
        if w is not None:
            terms.append(cp.sum_squares(w))
            own = _sides(C @ x / scale - w, c_lo, c_hi, scale)
        if not terms:
            certified.append(True)
            continue
        solved = None
        for widen in WIDEN:
            constraints = box + own
            for E, e_lo, e_hi in held:
                tol = tolerance * BAND_FACTOR * widen
                s_lo = tol * (1.0 + np.where(np.isfinite(e_lo), np.abs(e_lo), 0.0))
                s_hi = tol * (1.0 + np.where(np.isfinite(e_hi), np.abs(e_hi), 0.0))
                constraints += _sides(E @ x, e_lo - s_lo, e_hi + s_hi)
            prob = cp.Problem(cp.Minimize(cp.sum(terms)), constraints)
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    prob.solve(solver=solver, **options)
            except Exception:  # cvxpy.SolverError and numerical trouble: widen
                continue
            if prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and x.value is not None:
                solved = prob.status
                break
        if solved is None:
            return StepResult(qdot=x_k), certified, f"{solver}: no optimal answer"
        certified.append(solved == cp.OPTIMAL and widen == 1.0)
        x_k = np.clip(np.asarray(x.value, dtype=float), lo, hi)
        if k >= problem.num_tasks:
            break
        if J.shape[0]:
            y = J @ x_k
            held.append((J, y, y))
        if w is not None:
            w_star = np.asarray(w.value, dtype=float) * scale
            held.append((C, c_lo + np.minimum(w_star, 0.0), c_hi + np.maximum(w_star, 0.0)))
    return StepResult(qdot=x_k), certified, ""
