"""Acceptance of QP answers: the checks (b)-(d) of :mod:`hqp_compare.qp` and the KKT
certificate of optimality (numpy, and its compiled loop)."""

from __future__ import annotations

import numpy as np

from ..kernels.backend import jit
from .tolerances import CERTIFICATE_SLACK, FEASIBILITY_TOL, KKT_TOL, OBJECTIVE_TOL

#: ``C`` argument of :func:`certify_loop` for box constraints (``has_C=False``).
NO_ROWS = np.zeros((0, 0))


def side_scales(lb: np.ndarray, ub: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(1 + |lb_i|, 1 + |ub_i|)`` per row: the scales of the relative tolerances of each side
    of a row, 1 for an infinite side (it is never active).

    Each side has its own scale: in a box such as ``[-1e-9, 1e9]`` a tolerance relative to
    ``1 + max(|lb|, |ub|)`` would be 1e9 times too loose on the lower bound.
    """
    return (
        1.0 + np.where(lb > -np.inf, np.abs(lb), 0.0),
        1.0 + np.where(ub < np.inf, np.abs(ub), 0.0),
    )


def rejection_reason(
    z: np.ndarray | None,
    P: np.ndarray,
    q: np.ndarray,
    C: np.ndarray | None,
    lb: np.ndarray,
    ub: np.ndarray,
    z_ref: np.ndarray | None,
    feasibility_tol: float = FEASIBILITY_TOL,
    objective_tol: float = OBJECTIVE_TOL,
) -> str | None:
    """Why ``z`` is not an acceptable answer (checks (b)-(d) of :mod:`hqp_compare.qp`), or None."""
    d = q.shape[0]
    if z is None:
        return "no solution returned"
    if z.shape != (d,):
        return f"solution has shape {z.shape}, expected ({d},)"
    if not np.all(np.isfinite(z)):
        return "solution is not finite"
    Cz = z if C is None else C @ z
    s_lo, s_hi = side_scales(lb, ub)
    violation = float(np.max(np.maximum((lb - Cz) / s_lo, (Cz - ub) / s_hi), initial=0.0))
    if violation > feasibility_tol:
        return f"solution violates the constraints by {violation:.3g} (relative)"
    if z_ref is not None:
        f = 0.5 * z @ P @ z + q @ z
        f_ref = 0.5 * z_ref @ P @ z_ref + q @ z_ref
        if f > f_ref + objective_tol * (1.0 + abs(f_ref)):
            return f"objective {f:.6g} is worse than the reference point's {f_ref:.6g}"
    return None


def certify(
    z: np.ndarray,
    lam: np.ndarray,
    C: np.ndarray | None,
    lb: np.ndarray,
    ub: np.ndarray,
    P: np.ndarray | None = None,
    q: np.ndarray | None = None,
    slack: float | None = None,
) -> bool:
    """True if ``(z, lam)`` satisfy the KKT conditions of the QP (a certificate of optimality).

    ``lam`` are multipliers in daqp's convention, one per row: ``> 0`` at an active upper bound,
    ``< 0`` at an active lower bound, ``0`` for an inactive row. With the slack of each side
    ``s = CERTIFICATE_SLACK (1 + |b|)`` of its own bound ``b`` (:func:`side_scales`) it checks
    primal feasibility, every row within ``[lb - s_lo, ub + s_hi]``, and complementarity with
    dual feasibility: a row with ``lam > 0`` on its *upper* bound to ``s_hi``, one with
    ``lam < 0`` on its *lower* bound to ``s_lo``; a multiplier on an infinite side fails.
    Stationarity (:func:`stationary`) is checked when ``P`` and ``q`` are given, as every
    acceptance of a solver's answer does: ``z = -P^{-1}(q + C_W' lam_W)`` holds by construction
    only in exact arithmetic, and on a level of condition number ``1 / eps`` (the cascade's,
    ``eps <= 1e-12``) daqp's answer misses it by far more than rounding. ``slack``, if given, is
    one absolute slack for every side instead. NaNs fail every test.
    """
    Cz = z if C is None else C @ z
    below = lb - Cz
    above = Cz - ub
    if slack is None:
        s_lo, s_hi = side_scales(lb, ub)
        s_lo *= CERTIFICATE_SLACK
        s_hi *= CERTIFICATE_SLACK
    else:
        s_lo = s_hi = np.full(lb.shape[0], slack)
    if not ((below <= s_lo).all() and (above <= s_hi).all()):
        return False
    if not ((above[lam > 0] >= -s_hi[lam > 0]).all() and (below[lam < 0] >= -s_lo[lam < 0]).all()):
        return False
    return P is None or q is None or stationary(z, lam, C, P, q)


def stationary(z: np.ndarray, lam: np.ndarray, C: np.ndarray | None, P: np.ndarray,
               q: np.ndarray) -> bool:  # fmt: skip
    """Stationarity of a KKT point: ``||P z + q + C' lam||_inf <= KKT_TOL (1 + ||q||_inf +
    ||lam||_inf)`` (False for NaN)."""
    g = P @ z + q
    g += lam if C is None else C.T @ lam
    return bool(abs(g).max() <= KKT_TOL * (1.0 + abs(q).max() + abs(lam).max()))


@jit
def certify_loop(
    z: np.ndarray,
    lam: np.ndarray,
    C: np.ndarray,
    has_C: bool,
    lb: np.ndarray,
    ub: np.ndarray,
) -> bool:
    """:func:`certify` without stationarity (its callers check that too), as one loop
    (``has_C=False``: box rows, ``C`` is :data:`NO_ROWS`); compiled, it saves the numpy
    temporaries of a per-level check."""
    Cz = C @ z if has_C else z
    for i in range(lb.shape[0]):
        below = lb[i] - Cz[i]
        above = Cz[i] - ub[i]
        s_lo = CERTIFICATE_SLACK * (1.0 + abs(lb[i])) if lb[i] > -np.inf else CERTIFICATE_SLACK
        s_hi = CERTIFICATE_SLACK * (1.0 + abs(ub[i])) if ub[i] < np.inf else CERTIFICATE_SLACK
        if not (below <= s_lo and above <= s_hi):  # NaN fails too
            return False
        if lam[i] > 0.0 and not (above >= -s_hi):
            return False
        if lam[i] < 0.0 and not (below >= -s_lo):
            return False
    return True
