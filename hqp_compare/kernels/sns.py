"""The compiled step of ``sns`` and ``sns-optimal``: a line-by-line port of
:mod:`hqp_compare.strategies.sns` (same states, tolerances and decisions) on the states of
:mod:`.sns_states`."""

from __future__ import annotations

import math

import numpy as np

from .backend import jit
from .box import max_scale
from .linalg import factors, matmul, matvec, reflect_complement, svd_rows, vlin
from .sns_states import (
    State,
    sns_at,
    sns_extend,
    sns_make,
    sns_raw,
    sns_saturable,
    sns_scale,
    sns_state,
    sns_trim,
    sns_violated,
)
from .status import NO_CONVERGENCE, OK
from .tolerances import EPS, MULTIPLIER_TOL, RANK_TOL, STEP_TOL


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
    sat: np.ndarray,
    vals: np.ndarray,
    ns: int,
    x: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
) -> int:
    """``OptimalSNS._worst_multiplier``: position in ``sat`` of the saturation with the most
    wrong-signed Lagrange multiplier, or -1 (minimum-norm least squares as ``np.linalg.lstsq``
    with its default ``rcond``)."""
    if ns == 0:
        return -1
    m, n = J.shape
    delta = vlin(x, -1.0, q0)
    if not hasZ:
        L = n
        A = np.zeros((m + ns, n))
        for i in range(m):
            for t in range(n):
                A[i, t] = J[i, t]
        for idx in range(ns):
            A[m + idx, sat[idx]] = 1.0
        y = delta
    else:
        L = Z.shape[1]
        A = np.empty((m + ns, L))
        for i in range(m):
            for t in range(L):
                A[i, t] = JZ[i, t]
        for idx in range(ns):
            for t in range(L):
                A[m + idx, t] = Z[sat[idx], t]
        y = np.empty(L)
        for c in range(L):
            acc = 0.0
            for i in range(n):
                acc += Z[i, c] * delta[i]
            y[c] = acc
    r = m + ns
    status, W, G, s, order = svd_rows(A)
    k = min(r, L)
    cutoff = EPS * max(r, L) * s[order[0]]
    w = np.zeros(r)
    for p in range(k):
        i = order[p]
        if not (s[i] > cutoff):
            break
        coef = 0.0
        for t in range(L):
            coef += W[i, t] * y[t]
        coef /= s[i] * s[i]
        for t in range(r):
            w[t] += G[i, t] * coef
    big = 0.0
    for t in range(L):
        big = max(big, abs(y[t]))
    worst = MULTIPLIER_TOL * max(1.0, big)
    where = -1
    for idx in range(ns):
        j = sat[idx]
        if lo[j] == hi[j]:
            continue  # a fixed joint is never released
        mu = w[m + idx]
        wrong = mu if vals[idx] == hi[j] else -mu
        if wrong > worst:
            worst = wrong
            where = idx
    return where


@jit(internal=True)
def sns_refine(
    J: np.ndarray,
    v: np.ndarray,
    q0: np.ndarray,
    hasZ: bool,
    Z: np.ndarray,
    JZ: np.ndarray,
    st: State,
    st0: State,
    scale: float,
    lo: np.ndarray,
    hi: np.ndarray,
    optimal: bool,
    damped: bool,
    damping: float,
    threshold: float,
) -> tuple[int, np.ndarray]:
    """``_refine``: the task's command from its final state; Opt-SNS releases, one at a time,
    the saturations with wrong-signed multipliers (primal active set at the fixed scale)."""
    x = sns_at(st, scale, v, hasZ, lo, hi)
    if not optimal:
        return OK, x
    n = J.shape[1]
    ns0 = st[11]
    sat = np.empty(n + 1, dtype=np.int64)
    vals = np.empty(n + 1)
    for idx in range(ns0):
        sat[idx] = st[9][idx]
        vals[idx] = st[10][idx]
    ns = ns0
    at_eq = True
    for _ in range(4 * n):
        if not at_eq:
            if ns == 0:
                new = st0
            else:
                status, new = sns_state(J, v, q0, hasZ, Z, sat, vals, ns, damped, damping,
                                        threshold)  # fmt: skip
                if status == NO_CONVERGENCE:
                    return status, x
                if status != OK:
                    break  # ill-conditioned working set: keep the feasible point we have
            x_eq = sns_raw(new, scale, v, hasZ)  # may leave the box: the step stops at it
            d = vlin(x_eq, -1.0, x)
            t, j = sns_max_step(x, d, sat, ns, lo, hi)
            if t >= 1.0:
                x = x_eq
                at_eq = True
            else:
                for i in range(n):
                    x[i] += t * d[i]
                bound = hi[j] if d[j] > 0 else lo[j]
                x[j] = bound
                sat[ns] = j
                vals[ns] = bound
                ns += 1
                continue
        i = sns_worst_multiplier(J, q0, hasZ, Z, JZ, sat, vals, ns, x, lo, hi)
        if i < 0:
            break  # KKT holds: minimum norm at this scale
        for idx in range(i, ns - 1):
            sat[idx] = sat[idx + 1]
            vals[idx] = vals[idx + 1]
        ns -= 1
        at_eq = False
    for i in range(n):
        x[i] = min(max(x[i], lo[i]), hi[i])
    return OK, x


@jit(internal=True)
def sns_saturate(
    J: np.ndarray,
    v: np.ndarray,
    q0: np.ndarray,
    hasZ: bool,
    Z: np.ndarray,
    JZ: np.ndarray,
    st0: State,
    lo: np.ndarray,
    hi: np.ndarray,
    lo_t: np.ndarray,
    hi_t: np.ndarray,
    optimal: bool,
    damped: bool,
    damping: float,
    threshold: float,
) -> tuple[int, float, np.ndarray]:
    """``SNSBase._saturate``: the saturation loop of one full-rank task, ``(status, s_k,
    qdot_k)``; ``s_k = 0``: skipped."""
    n = J.shape[1]
    best = st0
    best_scale = -1.0
    found = False
    st = st0
    alive = True
    for _ in range(2 * n):
        if not alive:
            break  # rank-deficient or impossible saturation: restore the best state
        viol, any_viol = sns_violated(st[2], lo_t, hi_t)
        if not any_viol:
            status, x = sns_refine(J, v, q0, hasZ, Z, JZ, st, st0, 1.0, lo, hi, optimal,
                                   damped, damping, threshold)  # fmt: skip
            return status, 1.0, x
        scale, j = sns_scale(st, lo_t, hi_t, viol)
        if scale > best_scale:
            best = st
            best_scale = scale
            found = True
        if not sns_saturable(st, hasZ, j):
            break
        value = hi[j] if st[2][j] > hi[j] else lo[j]
        status, st = sns_extend(J, v, q0, hasZ, Z, st, j, value, damped, damping, threshold)
        if status == NO_CONVERGENCE:
            return status, 0.0, q0
        alive = status == OK
    if not found or best_scale <= 0.0:
        return OK, 0.0, q0
    best_scale = sns_trim(best, best_scale, v, hasZ, lo, hi)
    if best_scale <= 0.0:
        return OK, 0.0, q0
    status, x = sns_refine(J, v, q0, hasZ, Z, JZ, best, st0, best_scale, lo, hi, optimal,
                           damped, damping, threshold)  # fmt: skip
    return status, best_scale, x


@jit(internal=True)
def sns_whole(
    J: np.ndarray,
    v: np.ndarray,
    q0: np.ndarray,
    hasZ: bool,
    Z: np.ndarray,
    W0: np.ndarray,
    G0: np.ndarray,
    s0: np.ndarray,
    order0: np.ndarray,
    rank: int,
    lo: np.ndarray,
    hi: np.ndarray,
    damped: bool,
    damping: float,
    threshold: float,
) -> tuple[float, np.ndarray]:
    """``SNSBase._whole``: the least-squares correction of a rank-deficient task, scaled as a
    whole into the box; ``(s_k, qdot_k)``."""
    m, n = J.shape
    f = W0.shape[1]
    r0 = np.empty(m)
    for i in range(m):
        acc = 0.0
        for t in range(n):
            acc += J[i, t] * q0[t]
        r0[i] = v[i] - acc
    lam2 = 0.0
    if damped:
        s_min = s0[order0[rank - 1]]
        lam2 = (1.0 - (s_min / threshold) ** 2) * damping**2 if s_min < threshold else 0.0
    y = np.zeros(f)
    for p in range(rank):
        i = order0[p]
        si = s0[i]
        c = 0.0
        for t in range(m):
            c += G0[i, t] * r0[t]
        if damped:
            denom = si * si + lam2
            coef = (si / denom if denom > 0.0 else 0.0) * c / si
        else:
            coef = (c / si) / si
        for t in range(f):
            y[t] += W0[i, t] * coef
    u = matvec(Z, y) if hasZ else y
    lo_w = np.empty(n)
    hi_w = np.empty(n)
    for i in range(n):
        lo_w[i] = min(lo[i] - q0[i], 0.0)
        hi_w[i] = max(hi[i] - q0[i], 0.0)
    scale = max_scale(u, lo_w, hi_w)
    if scale <= 0.0:
        return 0.0, q0
    x = np.empty(n)
    for i in range(n):
        x[i] = min(max(q0[i] + scale * u[i], lo[i]), hi[i])
    return scale, x


@jit
def sns_solve(
    J: np.ndarray,
    v: np.ndarray,
    starts: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    fpar: np.ndarray,
    optimal: bool,
    qdot: np.ndarray,
    scales: np.ndarray,
) -> int:
    """One step of ``sns`` (``optimal = False``) or ``sns-optimal``: writes ``qdot`` and
    ``scales``; returns the status. ``fpar = (damping, threshold, tolerance)`` or
    ``(damping, threshold, tolerance, f[p])``: task ``k`` was rescaled by ``f_k`` and uses
    ``f_k damping``, ``f_k threshold`` (the same inverses as the original task's)."""
    M, n = J.shape
    p = starts.shape[0] - 1
    damping0, threshold0, tolerance = fpar[0], fpar[1], fpar[2]
    per_task = fpar.shape[0] >= 3 + p
    lo, hi = lower, upper
    big = 1.0  # over the finite bounds: an unbounded joint has no size
    for i in range(n):
        if lo[i] > -math.inf:
            big = max(big, -lo[i])
        if hi[i] < math.inf:
            big = max(big, hi[i])
    tol = tolerance * big
    lo_t = np.empty(n)
    hi_t = np.empty(n)
    q = np.empty(n)
    for i in range(n):
        lo_t[i] = lo[i] - tol
        hi_t[i] = hi[i] + tol
        q[i] = min(max(lo[i], 0.0), hi[i])  # the point of the box closest to 0
    for k in range(p):
        scales[k] = 0.0
    # (initial values computed, not literals: numba would compile every callee once more for
    # the literal types of the first loop iteration)
    hasZ = n < 0
    Z = np.empty((n, 0))  # orthonormal basis of range(P_{k-1}) once hasZ
    d = n
    no_sat = np.empty(0, dtype=np.int64)
    no_val = np.empty(0)
    none = np.int64(0)  # not the literal 0: one compiled specialisation of everything below
    for k in range(p):
        fk = fpar[3 + k] if per_task else 1.0
        damping = fk * damping0
        threshold = fk * threshold0
        a0 = starts[k]
        m = starts[k + 1] - a0
        if m == 0:
            scales[k] = 1.0
            continue
        if d == 0:
            break  # no freedom left: this task and all below are skipped (scale 0)
        Jk = J[a0 : a0 + m].copy()
        vk = v[a0 : a0 + m].copy()
        JZ = matmul(Jk, Z) if hasZ else Jk
        status, W0, G0, s0, order0 = svd_rows(JZ)
        if status != OK:
            return status
        kk = min(m, d)
        cut = RANK_TOL * max(1.0, s0[order0[0]])
        rank = np.int64(0)
        for i in range(kk):
            if s0[order0[i]] > cut:
                rank += 1
        if rank == 0:
            continue
        damped = damping > 0.0 and s0[order0[rank - 1]] < threshold
        if rank < m:
            scale, new = sns_whole(Jk, vk, q, hasZ, Z, W0, G0, s0, order0, rank, lo, hi,
                                   damped, damping, threshold)  # fmt: skip
        else:
            F0 = factors(W0, s0, order0, m, damped, damping, threshold)
            B0 = Z if hasZ else np.empty((0, 0))
            st0 = sns_make(Jk, vk, q, hasZ, B0, JZ, F0, G0, no_sat, no_val, none)
            status, scale, new = sns_saturate(Jk, vk, q, hasZ, Z, JZ, st0, lo, hi, lo_t, hi_t,
                                              optimal, damped, damping, threshold)  # fmt: skip
            if status != OK:
                return status
        if scale <= 0.0:
            continue  # skipped: qdot_k = qdot_{k-1}, P_k = P_{k-1}
        scales[k] = scale
        q = new
        if k + 1 < p:
            V = np.empty((rank, d))
            for i in range(rank):
                for t in range(d):
                    V[i, t] = W0[order0[i], t] / s0[order0[i]]
            Z = reflect_complement(Z if hasZ else np.eye(n), V, rank)
            hasZ = True
            d = Z.shape[1]
    for i in range(n):
        qdot[i] = q[i]
    return OK
