"""The Opt-SNS refinement's helpers of :func:`~.sns.sns_solve`: the largest step of a free joint
in the box, and the saturation to release (the multipliers of the working set, from an LQ solve
or the SVD, and the release they decide). Leaf helpers, each compiled once, for one signature.
"""

from __future__ import annotations

import math

import numpy as np

from .backend import jit
from .linalg import rows_least_squares, rows_least_squares_error
from .sns_states import BASIS, INVERSE, SCRATCH, TASK, VALUES, svd_wide
from .tolerances import EPS, MULTIPLIER_RANK_TOL, MULTIPLIER_TOL, STEP_TOL


@jit(internal=True)
def sns_max_step(
    x: np.ndarray, d: np.ndarray, sat: np.ndarray, ns: int, lo: np.ndarray, hi: np.ndarray
) -> tuple[float, int]:
    """``_max_step`` of Opt-SNS: largest ``t`` keeping the free joints of ``x + t d`` in the
    box, and the blocking joint (``inf, -1`` if none)."""
    n = x.shape[0]
    big = 0.0
    for i in range(n):
        big = max(big, abs(d[i]))
    eps = STEP_TOL * (1.0 + big)
    best = math.inf
    j = -1
    for i in range(n):
        if d[i] > eps:
            t = (hi[i] - x[i]) / d[i]
        elif d[i] < -eps:
            t = (lo[i] - x[i]) / d[i]
        else:
            continue
        fixed = False
        for idx in range(ns):
            if sat[idx] == i:
                fixed = True
                break
        if fixed:
            continue
        if t < best:
            best = t
            j = i
    if j < 0 or not (abs(best) < math.inf):
        return math.inf, -1
    return max(best, 0.0), j


@jit(internal=True)
def sns_worst_multiplier(
    J: np.ndarray,
    q0: np.ndarray,
    hasZ: bool,
    Z: np.ndarray,
    JZ: np.ndarray,
    x: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    vec: np.ndarray,
    mat: np.ndarray,
    sat: np.ndarray,
    slot: int,
    ns: int,
) -> int:
    """``OptimalSNS._worst_multiplier``: position in the working set (the saturations
    ``sat[slot, :ns]`` at ``vec[slot, VALUES, :ns]``) of the saturation with the most
    wrong-signed Lagrange multiplier, or -1.

    The multipliers ``w = (lambda, mu)`` solve ``A^T w = y`` in the least-squares sense
    (minimum norm, as ``np.linalg.lstsq`` with its default ``rcond``) for ``A = [J Z; Z_S]``
    (``r = m + ns`` rows, ``L`` columns, ``r <= L``: the working set leaves ``J Z`` its rank)
    and ``y = Z^T (x - q0)``; ``Z = I`` on the first level. Of full row rank (the LQ factor's
    diagonal above :data:`~.tolerances.MULTIPLIER_RANK_TOL` times its largest entry), ``w`` is
    the unique solution, from :func:`~.linalg.rows_least_squares` (``~2 r^2 L`` flops), whose
    release is taken when its margin (:func:`sns_release`) exceeds the solve's error bound
    (:func:`~.linalg.rows_least_squares_error`): the SVD's ``w`` releases the same joint then.
    Otherwise (nearly dependent rows, a multiplier within round-off of the tolerance or a tie)
    ``w`` comes from the Jacobi SVD of ``A`` (``~10 r^2 L`` flops), as it always did.
    """
    if ns == 0:
        return -1
    m, n = J.shape
    L = Z.shape[1] if hasZ else n
    r = m + ns
    A = mat[SCRATCH, BASIS, : r * L].reshape((r, L))  # then the orthogonal rows of its SVD
    delta = vec[SCRATCH, 0]
    y = vec[SCRATCH, 1]
    w = vec[SCRATCH, 2]
    s = vec[SCRATCH, 3]
    for i in range(n):
        delta[i] = x[i] - q0[i]
    if not hasZ:
        for i in range(m):
            for t in range(n):
                A[i, t] = J[i, t]
        for idx in range(ns):
            for t in range(n):
                A[m + idx, t] = 0.0
            A[m + idx, sat[slot, idx]] = 1.0
        y = delta
    else:
        for i in range(m):
            for t in range(L):
                A[i, t] = JZ[i, t]
        for idx in range(ns):
            for t in range(L):
                A[m + idx, t] = Z[sat[slot, idx], t]
        for c in range(L):
            acc = 0.0
            for i in range(n):
                acc += Z[i, c] * delta[i]
            y[c] = acc
    big = 0.0
    for t in range(L):
        big = max(big, abs(y[t]))
    tol = MULTIPLIER_TOL * max(1.0, big)
    # full row rank (the usual case): w from the LQ factorisation of a copy of A, kept when no
    # decision is within the solve's error bound of the tolerance or of a tie; else the SVD
    lq = mat[SCRATCH, INVERSE, : r * L].reshape((r, L))
    u = vec[SCRATCH, 4]
    for i in range(r):
        for t in range(L):
            lq[i, t] = A[i, t]
    for t in range(L):
        u[t] = y[t]
    if rows_least_squares(lq, u[:L], w, MULTIPLIER_RANK_TOL):
        bound = rows_least_squares_error(A, lq, y[:L], w, vec[SCRATCH, 5])
        where, margin = sns_release(w, m, ns, sat[slot], vec[slot, VALUES], lo, hi, tol)
        if margin > bound:
            return where
    G = mat[SCRATCH, TASK, : r * r].reshape((r, r))
    order = sat[SCRATCH]
    svd_wide(A, G, s, order)
    cutoff = EPS * max(r, L) * s[order[0]]
    for t in range(r):
        w[t] = 0.0
    for p in range(r):
        i = order[p]
        if not (s[i] > cutoff):
            break
        coef = 0.0
        for t in range(L):
            coef += A[i, t] * y[t]
        coef /= s[i] * s[i]
        for t in range(r):
            w[t] += G[i, t] * coef
    return sns_release(w, m, ns, sat[slot], vec[slot, VALUES], lo, hi, tol)[0]


@jit(internal=True)
def sns_release(
    w: np.ndarray,
    m: int,
    ns: int,
    sat: np.ndarray,
    values: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    tol: float,
) -> tuple[int, float]:
    """The release of :func:`sns_worst_multiplier` from the multipliers ``w`` (``mu = w[m:m +
    ns]`` of the saturations ``sat[:ns]`` at ``values[:ns]``): the position of the most
    wrong-signed one beyond ``tol`` (-1: none), and the decision's margin, the smallest change
    of a multiplier that could change it (its distance to ``tol``, or half the gap between the
    two most wrong-signed beyond it)."""
    where = -1
    worst = tol
    second = -math.inf
    margin = math.inf
    for idx in range(ns):
        j = sat[idx]
        if lo[j] == hi[j]:
            continue  # a fixed joint is never released
        mu = w[m + idx]
        wrong = mu if values[idx] == hi[j] else -mu
        margin = min(margin, abs(wrong - tol))
        if wrong > worst:
            second = worst
            worst = wrong
            where = idx
        elif wrong > second:
            second = wrong
    if where >= 0 and second > tol:
        margin = min(margin, 0.5 * (worst - second))
    return where, margin
