"""QPs of one variable, solved in closed form (step 2 of the pipeline of :mod:`hqp_compare.qp`)."""

from __future__ import annotations

import numpy as np

from ..kernels.backend import jit


@jit
def interval_minimiser(
    p: float, q: float, c: np.ndarray, has_c: bool, lb: np.ndarray, ub: np.ndarray
) -> float:
    """``argmin 1/2 p z^2 + q z`` over ``{z : lb_i <= c_i z <= ub_i}`` for one variable ``z``.

    Rows with ``|c_i| <= 1e-12`` constrain nothing (they hold when the problem is feasible;
    ``has_c=False`` means ``c = 1``); the answer is ``-q/p`` clamped to the intersection of the
    intervals, NaN if it is empty beyond rounding. A kernel: ``.py_func`` is the numpy path.
    """
    z_lo = -np.inf
    z_hi = np.inf
    for i in range(lb.shape[0]):
        ci = c[i] if has_c else 1.0
        if abs(ci) <= 1e-12:
            continue
        a = lb[i] / ci
        b = ub[i] / ci
        if a > b:
            a, b = b, a
        z_lo = max(z_lo, a)
        z_hi = min(z_hi, b)
    if z_lo > z_hi:
        if z_lo - z_hi > 1e-12 * (1.0 + abs(z_lo)):
            return np.nan
        z_lo = z_hi = 0.5 * (z_lo + z_hi)
    return min(max(-q / p, z_lo), z_hi)


def solve_one_variable(
    p: float, q: float, C: np.ndarray | None, lb: np.ndarray, ub: np.ndarray
) -> np.ndarray | None:
    """Exact solution of ``min 1/2 p z^2 + q z  s.t.  lb <= C z <= ub`` for one variable ``z``,
    shape ``(1,)``, or None if the constraints are empty (see :func:`interval_minimiser`)."""
    c = lb if C is None else np.ascontiguousarray(C[:, 0])
    z = interval_minimiser.py_func(p, q, c, C is not None, lb, ub)
    return None if np.isnan(z) else np.array([z])
