"""The compiled step of the projection strategies (``unconstrained``, ``clip``, ``uniform``,
``alpha``): the contributions ``qdot_k`` of :mod:`hqp_compare.strategies.projection` and the
strategy's combination in one call."""

from __future__ import annotations

import numpy as np

from .backend import jit
from .box import clip_into, max_scale, roundoff_slack
from .linalg import (
    apply_factors,
    largest_singular_square,
    null_basis_update,
    pinv_factors,
    project_out,
)
from .status import NO_CONVERGENCE, OK

#: Projection codes (``ipar[0]``): ``N_{1..k-1} J_k^# v_k`` or ``(J_k N_{1..k-1})^# (...)``.
AUGMENTED, SUCCESSIVE = 0, 1
#: Added to a projection code: the transpose ``(J_k N_{1..k-1})^T`` replaces the inverse ``^#``.
TRANSPOSE = 2
#: Combination codes (``ipar[1]``), one per strategy.
UNCONSTRAINED, CLIP, UNIFORM, ALPHA = 0, 1, 2, 3


@jit
def projection_solve(
    J: np.ndarray,
    v: np.ndarray,
    starts: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    ipar: np.ndarray,
    fpar: np.ndarray,
    cache: np.ndarray,
    cG: np.ndarray,
    qdot: np.ndarray,
    scales: np.ndarray,
    C: np.ndarray,
    sig2: np.ndarray,
) -> int:
    """One step of ``unconstrained``, ``clip``, ``uniform`` or ``alpha``.

    ``J`` (``M x n``) and ``v`` (``M``) stack the tasks, task ``k`` on rows
    ``starts[k]:starts[k+1]``. ``ipar = (projection, combine, valid[p], cached_starts[p+1])``,
    ``fpar = (damping, threshold)`` or ``(damping, threshold, f[p])``: task ``k`` was rescaled by
    ``f_k`` and uses ``f_k damping``, ``f_k threshold`` (the same inverse as the original task's).
    Per task, ``cache[:M]`` keeps the matrix last pseudo-inverted (``J_k``, or ``J_k N`` for the
    successive projection), ``cache[M:]`` and ``cG`` its factors, and ``valid[k] = 1`` marks them
    usable: they are reused while that matrix does not change (the constant Jacobians of orientation
    and posture tasks), with the same result as recomputing. Writes ``qdot``, the contributions
    ``C`` (``p x n``) and (uniform, alpha) ``scales``; returns the status.

    With ``TRANSPOSE`` added to the projection code, ``qdot_k = (J_k N)^T r_k`` with ``r_k = v_k``
    (augmented: ``N J_k^T v_k``) or ``v_k - J_k sum_{j<k} qdot_j`` (successive), divided by
    ``f_k^2`` for a rescaled task, and ``sig2[k] = sigma_max(J_k N)^2`` (the stability bound's);
    no factor is cached. ``sig2`` is not written otherwise.
    """
    M, n = J.shape
    p = starts.shape[0] - 1
    transpose = ipar[0] >= TRANSPOSE
    projection = ipar[0] - TRANSPOSE if transpose else ipar[0]
    combine = ipar[1]
    damping, threshold = fpar[0], fpar[1]
    per_task = fpar.shape[0] >= 2 + p
    cJ = cache[0:M]
    cF = cache[M : 2 * M]
    S = np.empty((M, n))  # the stacked Jacobians above, rows orthogonalised
    B = np.empty((M, n))  # orthonormal basis of their row space
    A = np.empty((M, n))  # the matrix pseudo-inverted
    rhs = np.empty(M)
    sv = np.empty(M)
    tmp = np.empty(M)
    order = np.empty(M, dtype=np.int64)
    W = np.empty((M if transpose else 0, n))  # the rows whose largest singular value is wanted
    cached_starts = ipar[2 + p : 3 + 2 * p]
    for k in range(p + 1):
        if cached_starts[k] != starts[k]:  # another task layout: forget every factor
            for j in range(p):
                ipar[2 + j] = 0
            for j in range(p + 1):
                cached_starts[j] = starts[j]
            break
    total = qdot
    for t in range(n):
        total[t] = 0.0
    rs = np.int64(0)  # not literals (see sns_solve)
    rb = np.int64(0)
    for k in range(p):
        a = starts[k]
        m = starts[k + 1] - a
        x = C[k]
        if m == 0:
            for t in range(n):
                x[t] = 0.0
            continue
        Ak = A[0:m]
        for i in range(m):
            for t in range(n):
                Ak[i, t] = J[a + i, t]
        if projection == AUGMENTED:
            for i in range(m):
                rhs[i] = v[a + i]
        else:
            for i in range(m):  # rhs = v_k - J_k total
                acc = 0.0
                for t in range(n):
                    acc += J[a + i, t] * total[t]
                rhs[i] = v[a + i] - acc
        if projection == SUCCESSIVE or transpose:
            for i in range(m):  # J_k N = J_k - (J_k B^T) B
                for r in range(rb):
                    c = 0.0
                    for t in range(n):
                        c += J[a + i, t] * B[r, t]
                    if c != 0.0:
                        for t in range(n):
                            Ak[i, t] -= c * B[r, t]
        if transpose:
            s2 = largest_singular_square(Ak, m, W, tmp)
            if s2 < 0.0:
                return NO_CONVERGENCE
            for t in range(n):  # x = (J_k N)^T rhs
                x[t] = 0.0
            for i in range(m):
                c = rhs[i]
                if c != 0.0:
                    for t in range(n):
                        x[t] += Ak[i, t] * c
            if per_task:  # (f J)^T (f r) = f^2 J^T r: undone by two exact divisions
                inv = 1.0 / fpar[2 + k]
                for t in range(n):
                    x[t] = x[t] * inv * inv
                s2 = s2 * inv * inv
            sig2[k] = s2
        else:
            Fk = cF[a : a + m]
            Gk = cG[a : a + m]
            same = ipar[2 + k] == 1
            if same:
                for i in range(m):
                    for t in range(n):
                        if Ak[i, t] != cJ[a + i, t]:
                            same = False
                            break
                    if not same:
                        break
            if not same:
                ipar[2 + k] = 0
                fk = fpar[2 + k] if per_task else 1.0
                if pinv_factors(Ak, m, fk * damping, fk * threshold, Fk, Gk, sv, order) != OK:
                    return NO_CONVERGENCE
                for i in range(m):
                    for t in range(n):
                        cJ[a + i, t] = Ak[i, t]
                ipar[2 + k] = 1
            apply_factors(Fk, Gk, m, rhs, x, tmp)
            if projection == AUGMENTED and rb > 0:
                project_out(B, rb, x)
        for t in range(n):
            total[t] += x[t]
        if k + 1 < p:
            for i in range(m):
                for t in range(n):
                    S[rs + i, t] = J[a + i, t]
            rs += m
            rb = null_basis_update(S, rs, B, sv, order)
            if rb < 0:
                return NO_CONVERGENCE
    # qdot (== total) now holds sum_k qdot_k, summed in priority order
    if combine == UNCONSTRAINED:
        return OK
    if combine == CLIP:
        for j in range(n):
            qdot[j] = min(max(qdot[j], lower[j]), upper[j])
        return OK
    slack = roundoff_slack(lower, upper)
    if combine == UNIFORM:
        c = max_scale(qdot, lower, upper)
        for j in range(n):
            qdot[j] = c * qdot[j]
        for k in range(p):
            scales[k] = c
        return clip_into(qdot, lower, upper, slack)
    lo = np.empty(n)  # room left by the tasks above
    hi = np.empty(n)
    lo_t = np.empty(n)  # ... widened by the round-off slack
    hi_t = np.empty(n)
    for j in range(n):
        lo[j] = lower[j]
        hi[j] = upper[j]
        qdot[j] = 0.0
    for k in range(p):
        x = C[k]
        for j in range(n):
            lo_t[j] = lo[j] - slack
            hi_t[j] = hi[j] + slack
        al = max_scale(x, lo_t, hi_t)
        scales[k] = al
        for j in range(n):
            ax = al * x[j]
            qdot[j] += ax
            lo[j] = lo[j] - ax
            hi[j] = hi[j] - ax
    return clip_into(qdot, lower, upper, slack)
