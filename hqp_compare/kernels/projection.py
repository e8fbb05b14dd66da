"""The compiled step of the projection strategies (``unconstrained``, ``clip``, ``uniform``,
``alpha``): the contributions ``qdot_k`` of :mod:`hqp_compare.strategies.projection` and the
strategy's combination in one call."""

from __future__ import annotations

import math

import numpy as np

from .backend import LEAN_OPT, jit
from .box import clip_into, max_scale, roundoff_slack, task_maxima
from .jacobi_svd import MAX_WARM_CHAIN, decompose_rows, largest_singular_square, redecompose_rows
from .lq import LQ_MIN_ROWS
from .null_space_bases import append_basis, basis_spans, extend_basis, project_out_each
from .pseudo_inverse import apply_factors, invert_rows, lq_inverse_factors
from .status import NO_CONVERGENCE, OK, RESCALE
from .tolerances import RANK_TOL

#: Projection codes (``ipar[0]``): ``N_{1..k-1} J_k^# v_k`` or ``(J_k N_{1..k-1})^# (...)``.
AUGMENTED, SUCCESSIVE = 0, 1
#: Added to a projection code: the transpose ``(J_k N_{1..k-1})^T`` replaces the inverse ``^#``.
TRANSPOSE = 2
#: Bits of a task's flag ``ipar[2 + k]``: its cached factors are valid; its basis rotation is;
#: its factors are an LQ factorisation's (``Q``, ``L^{-1}``: no rotation to start an SVD from).
FACTORS, ROTATION, LQ = 1, 2, 4
#: The bits of the flag above these count the task's steps since its rotations last started
#: cold: at most :data:`~.jacobi_svd.MAX_WARM_CHAIN` warm starts in a row (their round-off drift).
CHAIN_SHIFT = 3
#: Combination codes (``ipar[1]``), one per strategy.
UNCONSTRAINED, CLIP, UNIFORM, ALPHA = 0, 1, 2, 3


@jit(opt=LEAN_OPT)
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
    cR: np.ndarray,
    qdot: np.ndarray,
    scales: np.ndarray,
    C: np.ndarray,
    sig2: np.ndarray,
) -> int:
    """One step of ``unconstrained``, ``clip``, ``uniform`` or ``alpha``.

    ``J`` (``M x n``) and ``v`` (``M``) stack the tasks, task ``k`` on rows
    ``starts[k]:starts[k+1]``. ``ipar = (projection, combine, valid[p], cached_starts[p+1])``,
    ``fpar = (damping, threshold, huge, flush)``, optionally followed by ``f[p]``: task ``k`` was
    rescaled by ``f_k`` and uses ``f_k damping``, ``f_k threshold`` (the same inverse as the
    original task's). A task whose largest ``|J|`` entry is above ``huge`` or non-zero and below
    ``flush`` is to be rescaled first (:func:`hqp_compare.strategies.task_scaling.balanced`): the
    step is then ``RESCALE``, nothing else written (``scales`` undefined).
    Per task, ``cache[:M]`` keeps the matrix last pseudo-inverted (``J_k``, or ``J_k N`` for the
    successive projection), ``cache[M:]`` and ``cG`` its factors, and the bit :data:`FACTORS` of
    ``valid[k]`` marks them usable: they are reused while that matrix does not change (the
    constant Jacobians of orientation and posture tasks), with the same result as recomputing.
    A changed matrix of at least :data:`~.lq.LQ_MIN_ROWS` rows whose LQ bounds certify the
    SVD's decisions (:func:`~.pseudo_inverse.lq_inverse_factors`) is factored ``Q``,
    ``L^{-1}`` (bit :data:`LQ`); any other starts its SVD from the cached rotation
    (:func:`~.jacobi_svd.redecompose_rows`), cold after LQ factors. ``cR`` (like ``cG``)
    keeps the rotation that orthogonalised the task's rows in the null space of those above
    (:func:`~.null_space_bases.extend_basis`, the identity when LQ factors did; bit
    :data:`ROTATION`), the next step's start.
    Every :data:`~.jacobi_svd.MAX_WARM_CHAIN` steps of a task both start cold (bits from
    :data:`CHAIN_SHIFT` count them).
    Writes ``qdot``, the contributions ``C`` (``p x n``) and (uniform, alpha) ``scales``
    (the other combinations leave the task maxima there); returns the status.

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
    per_task = fpar.shape[0] >= 4 + p
    if task_maxima(J, starts, fpar[2], 0.0, fpar[3], scales):
        return RESCALE  # a huge or tiny task, to rescale as a whole first
    cJ = cache[0:M]
    cF = cache[M : 2 * M]
    B = np.empty((M, n))  # orthonormal basis of the row space of the Jacobians above
    spans = np.empty((M, 2), dtype=np.int64)  # the columns where each row of B is not zero
    P = np.empty((M, n))  # work space of extend_basis and of the LQ factors
    cols = np.empty(n, dtype=np.int64)
    Linv = np.empty((M, M))  # the inverse of a task's LQ triangle, until it is certified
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
    # augmented: x_k is projected on N_{1..k-1}, the complement of B[:above[k]], once every
    # level is done (the levels' projections side by side), then summed in priority order;
    # above[k] < 0: the level adds nothing
    deferred = projection == AUGMENTED and not transpose
    above_of = np.full(p, -1, dtype=np.int64)
    rb = np.int64(0)  # not a literal (see sns_solve)
    scale = 0.0  # the largest singular value of the stack met so far
    for k in range(p):
        a = starts[k]
        m = starts[k + 1] - a
        x = C[k]
        if m == 0 or rb == n:  # no row, or no null space left: nothing to add
            for t in range(n):
                x[t] = 0.0
            if transpose:
                sig2[k] = 0.0
            continue
        flags = ipar[2 + k] & (FACTORS | ROTATION | LQ)
        chain = ipar[2 + k] >> CHAIN_SHIFT  # warm starts in a row before this step
        restart = chain >= MAX_WARM_CHAIN  # this step's SVDs start cold
        chain = 0 if restart or flags == 0 else chain + 1
        ipar[2 + k] = flags | (chain << CHAIN_SHIFT)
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
        basis = k + 1 < p  # the levels below need the null space of J_1..J_k
        above = rb  # rows of B spanning J_1..J_{k-1}
        if transpose:
            s2 = largest_singular_square(Ak, m, W, tmp)
            if s2 < 0.0:
                return NO_CONVERGENCE
            if basis and rb == 0:  # W: J_1's rows orthogonalised, tmp their squared norms
                for i in range(m):
                    tmp[i] = math.sqrt(tmp[i])
                    scale = max(scale, tmp[i])
                rb = append_basis(W, m, tmp, RANK_TOL * max(1.0, scale), B, rb)
                basis_spans(B, 0, rb, spans)
                basis = False
            for t in range(n):  # x = (J_k N)^T rhs
                x[t] = 0.0
            for i in range(m):
                c = rhs[i]
                if c != 0.0:
                    for t in range(n):
                        x[t] += Ak[i, t] * c
            if per_task:  # (f J)^T (f r) = f^2 J^T r: undone by two exact divisions
                inv = 1.0 / fpar[4 + k]
                for t in range(n):
                    x[t] = x[t] * inv * inv
                s2 = s2 * inv * inv
            sig2[k] = s2
        else:
            Fk = cF[a : a + m]
            Gk = cG[a : a + m]
            same = ipar[2 + k] & FACTORS != 0
            if same:
                for i in range(m):
                    for t in range(n):
                        if Ak[i, t] != cJ[a + i, t]:
                            same = False
                            break
                    if not same:
                        break
            if not same:
                # Gk of the previous step's SVD (valid factors of this layout) is a warm
                # start: the Jacobian moved little since
                warm = ipar[2 + k] & (FACTORS | LQ) == FACTORS and m <= n and not restart
                ipar[2 + k] &= ~(FACTORS | LQ)
                fk = fpar[4 + k] if per_task else 1.0
                s_bound = -1.0  # |Ak|_F >= s_max once LQ factors are certified
                if m >= LQ_MIN_ROWS:
                    s_bound = lq_inverse_factors(Ak, m, fk * damping, fk * threshold, Fk, Linv,
                                                 P, cols)  # fmt: skip
                if s_bound >= 0.0:  # certified: Fk = Q (orthonormal rows), Gk = L^{-1}
                    for i in range(m):  # (Gk, a warm start of the SVD, is kept until now)
                        for t in range(m):
                            Gk[i, t] = Linv[i, t]
                    ipar[2 + k] |= LQ
                    if basis and rb == 0:  # Ak = J_1 of full row rank: Q is the first basis
                        scale = max(scale, s_bound)
                        for i in range(m):
                            for t in range(n):
                                B[i, t] = Fk[i, t]
                        rb = m
                        basis_spans(B, 0, rb, spans)
                        basis = False
                else:
                    if warm:
                        status = redecompose_rows(Ak, m, Fk, Gk, sv, order)
                    else:
                        status = decompose_rows(Ak, m, Fk, Gk, sv, order)
                    if status != OK:
                        return NO_CONVERGENCE
                    if basis and rb == 0:  # Ak = J_1: its SVD gives the first basis
                        scale = max(scale, sv[order[0]])
                        rb = append_basis(Fk, m, sv, RANK_TOL * max(1.0, scale), B, rb)
                        basis_spans(B, 0, rb, spans)
                        basis = False
                    invert_rows(Fk, m, fk * damping, fk * threshold, sv, order)
                for i in range(m):
                    for t in range(n):
                        cJ[a + i, t] = Ak[i, t]
                ipar[2 + k] |= FACTORS
            apply_factors(Fk, Gk, m, rhs, x, tmp)
        if deferred:
            above_of[k] = above
        else:
            for t in range(n):
                total[t] += x[t]
        if basis:
            warm = ipar[2 + k] & ROTATION != 0 and m <= n and not restart
            rb2 = extend_basis(J[a : a + m], m, B, rb, scale, P, sv, cR[a : a + m], warm,
                               spans)  # fmt: skip
            ipar[2 + k] |= ROTATION
            if rb2 < 0:
                return NO_CONVERGENCE
            for i in range(m):
                scale = max(scale, sv[i])
            rb = rb2
    if deferred:
        for k in range(0, p, 4):
            project_out_each(B, C, k, min(k + 4, p), above_of[k : k + 4], spans)
        for k in range(p):
            if above_of[k] >= 0:
                x = C[k]
                for t in range(n):
                    total[t] += x[t]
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
