"""Saturation states of one SNS task: the numba port of ``_Level`` and ``_State`` of
:mod:`hqp_compare.strategies.sns` (same states, tolerances and decisions).

A state is the tuple ``(a, b, qc, qt, r1, B, M, F, G, sat, vals, ns)``: ``qdot(s) = qt + B M^#
(s v - J qt)`` with ``M^# x = F.T @ (G @ x)``; ``B`` has no columns on the first level
(``Z = I``: no basis, the saturated joints' columns of ``M = J W`` are zeroed instead);
``sat[:ns]`` are the saturated joints, at ``vals[:ns]``.
"""

from __future__ import annotations

import math

import numpy as np

from .backend import jit
from .linalg import apply_inv, factors, matmul, matvec, matvec2, reflect_complement, svd_rows, vlin
from .status import OK, REJECTED
from .tolerances import COND_TOL, SATURABLE_TOL

#: A saturation state ``(a, b, qc, qt, r1, B, M, F, G, sat, vals, ns)``.
State = tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, int,
]  # fmt: skip


@jit(internal=True)
def sns_dummy() -> State:
    """A placeholder state (returned with a non-OK status)."""
    e1 = np.empty(0)
    e2 = np.empty((0, 0))
    return (e1, e1, e1, e1, e1, e2, e2, e2, e2, np.empty(0, dtype=np.int64), e1, np.int64(0))


@jit(internal=True)
def sns_make(
    J: np.ndarray,
    v: np.ndarray,
    qt: np.ndarray,
    hasB: bool,
    B: np.ndarray,
    M: np.ndarray,
    F: np.ndarray,
    G: np.ndarray,
    sat: np.ndarray,
    vals: np.ndarray,
    ns: int,
) -> State:
    """The state ``(a, b, qc, ...)`` from its factors (``_Level._solve`` after the SVD)."""
    m, n = J.shape
    r1 = np.empty(m)
    for i in range(m):
        acc = 0.0
        for t in range(n):
            acc += J[i, t] * qt[t]
        r1[i] = v[i] - acc
    y0 = apply_inv(F, G, v)
    y1 = apply_inv(F, G, r1)
    if hasB:
        a, z = matvec2(B, y0, y1)
    else:
        a = y0
        z = y1
    qc = vlin(qt, 1.0, z)
    for idx in range(ns):
        a[sat[idx]] = 0.0
        qc[sat[idx]] = vals[idx]
    b = vlin(qc, -1.0, a)
    return (a, b, qc, qt, r1, B, M, F, G, sat, vals, ns)


@jit(internal=True)
def sns_solve_state(
    J: np.ndarray,
    v: np.ndarray,
    qt: np.ndarray,
    hasB: bool,
    B: np.ndarray,
    M: np.ndarray,
    sat: np.ndarray,
    vals: np.ndarray,
    ns: int,
    damped: bool,
    damping: float,
    threshold: float,
) -> tuple[int, State]:
    """``_Level._solve`` without a given SVD: ``(status, state)``, ``REJECTED`` when ``M`` is
    rank-deficient (condition number above ``1 / COND_TOL``)."""
    m = J.shape[0]
    status, W, G, s, order = svd_rows(M)
    if status != OK:
        return status, sns_dummy()
    if s[order[m - 1]] <= COND_TOL * s[order[0]]:
        return REJECTED, sns_dummy()
    F = factors(W, s, order, m, damped, damping, threshold)
    return OK, sns_make(J, v, qt, hasB, B, M, F, G, sat, vals, ns)


@jit(internal=True)
def sns_state(
    J: np.ndarray,
    v: np.ndarray,
    q0: np.ndarray,
    hasZ: bool,
    Z: np.ndarray,
    sat: np.ndarray,
    vals: np.ndarray,
    ns: int,
    damped: bool,
    damping: float,
    threshold: float,
) -> tuple[int, State]:
    """``_Level.state`` for a non-empty saturation set ``sat[:ns]`` at ``vals[:ns]``."""
    m, n = J.shape
    sat0, vals0 = sat, vals
    sat = np.empty(ns, dtype=np.int64)
    vals = np.empty(ns)
    for idx in range(ns):
        sat[idx] = sat0[idx]
        vals[idx] = vals0[idx]
    if not hasZ:
        if n - ns < m:
            return REJECTED, sns_dummy()
        qt = q0.copy()
        M = J.copy()
        for idx in range(ns):
            qt[sat[idx]] = vals[idx]
            for i in range(m):
                M[i, sat[idx]] = 0.0
        return sns_solve_state(J, v, qt, hasZ, np.empty((0, 0)), M, sat, vals, ns, damped,
                               damping, threshold)  # fmt: skip
    d = Z.shape[1]
    if d - ns < m:
        return REJECTED, sns_dummy()
    Zs = np.empty((ns, d))
    r = np.empty(ns)
    for idx in range(ns):
        for t in range(d):
            Zs[idx, t] = Z[sat[idx], t]
        r[idx] = vals[idx] - q0[sat[idx]]
    status, W, G, s, order = svd_rows(Zs)
    if status != OK:
        return status, sns_dummy()
    if s[order[ns - 1]] <= SATURABLE_TOL:
        return REJECTED, sns_dummy()
    # qtil = q0 + Z Zs^+ (vals - q0_S): the smallest move in range(P) that saturates
    Fz = factors(W, s, order, ns, not hasZ, 0.0, 1.0)  # exact: not damped
    qt = vlin(q0, 1.0, matvec(Z, apply_inv(Fz, G, r)))
    V = np.empty((ns, d))
    for p in range(ns):
        for t in range(d):
            V[p, t] = W[order[p], t] / s[order[p]]
    B = reflect_complement(Z, V, ns)  # orthonormal basis of range(Pbar)
    return sns_solve_state(J, v, qt, hasZ, B, matmul(J, B), sat, vals, ns, damped, damping,
                           threshold)  # fmt: skip


@jit(internal=True)
def sns_extend(
    J: np.ndarray,
    v: np.ndarray,
    q0: np.ndarray,
    hasZ: bool,
    Z: np.ndarray,
    st: State,
    j: int,
    value: float,
    damped: bool,
    damping: float,
    threshold: float,
) -> tuple[int, State]:
    """``_Level.extend``: ``st`` with joint ``j`` saturated at ``value`` too (Householder
    update of the free-space basis below the first task)."""
    m, n = J.shape
    a, b, qc, qt, r1, B, M, F, G, sat0, vals0, ns0 = st
    ns = ns0 + 1
    sat = np.empty(ns, dtype=np.int64)
    vals = np.empty(ns)
    for idx in range(ns0):
        sat[idx] = sat0[idx]
        vals[idx] = vals0[idx]
    sat[ns0] = j
    vals[ns0] = value
    if not hasZ:
        return sns_state(J, v, q0, hasZ, Z, sat, vals, ns, damped, damping, threshold)
    f = B.shape[1]
    if f - 1 < m:
        return REJECTED, sns_dummy()
    g = B[j].copy()
    g2 = 0.0
    for t in range(f):
        g2 += g[t] * g[t]
    if g2 <= SATURABLE_TOL**2:
        return REJECTED, sns_dummy()
    Bg = matvec(B, g)
    qt2 = vlin(qt, (value - qt[j]) / g2, Bg)
    delta = math.copysign(math.sqrt(g2), g[0])
    g[0] += delta
    gg = 0.0
    for t in range(f):
        gg += g[t] * g[t]
    c = 2.0 / gg
    for i in range(n):  # B g for the modified g = g + delta e_1
        Bg[i] += delta * B[i, 0]
    Mg = matvec(M, g)
    B2 = np.empty((n, f - 1))
    M2 = np.empty((m, f - 1))
    for i in range(n):
        for t in range(1, f):
            B2[i, t - 1] = B[i, t] - Bg[i] * (c * g[t])
    for i in range(m):
        for t in range(1, f):
            M2[i, t - 1] = M[i, t] - Mg[i] * (c * g[t])
    return sns_solve_state(J, v, qt2, True, B2, M2, sat, vals, ns, damped, damping, threshold)


@jit(internal=True)
def sns_raw(st: State, scale: float, v: np.ndarray, hasB: bool) -> np.ndarray:
    """``_State.raw``: ``qdot(scale)``, the saturated joints exactly at their bounds."""
    a, b, qc, qt, r1, B, M, F, G, sat, vals, ns = st
    if scale == 1.0:
        return qc.copy()
    m = r1.shape[0]
    x = np.empty(m)
    for i in range(m):
        x[i] = r1[i] - (1.0 - scale) * v[i]
    y = apply_inv(F, G, x)
    if hasB:
        y = matvec(B, y)
    q = vlin(qt, 1.0, y)
    for idx in range(ns):
        q[sat[idx]] = vals[idx]
    return q


@jit(internal=True)
def sns_trim(
    st: State, scale: float, v: np.ndarray, hasB: bool, lo: np.ndarray, hi: np.ndarray
) -> float:
    """``_State.trim``: ``scale`` lowered so that :func:`sns_raw` is in the box up to the
    round-off of ``|qdot|``."""
    q = sns_raw(st, scale, v, hasB)
    a = st[0]
    step = -math.inf
    for i in range(q.shape[0]):
        if a[i] > 0.0:
            e = (q[i] - hi[i]) / a[i]
        elif a[i] < 0.0:
            e = (q[i] - lo[i]) / a[i]
        else:
            e = 0.0
        step = max(step, e)
    if step > 0.0:
        return max(scale - step, 0.0)
    return scale


@jit(internal=True)
def sns_at(
    st: State, scale: float, v: np.ndarray, hasB: bool, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """``_State.at``: :func:`sns_raw` clipped into the box."""
    q = sns_raw(st, scale, v, hasB)
    for i in range(q.shape[0]):
        q[i] = min(max(q[i], lo[i]), hi[i])
    return q


@jit(internal=True)
def sns_scale(st: State, lo_t: np.ndarray, hi_t: np.ndarray, viol: np.ndarray) -> tuple[float, int]:
    """``_Level.scale``: the state's largest ``s`` in ``[0, 1]`` (-1 if none) and the most
    critical violated joint (the first with the smallest upper end of its interval).

    ``a_i = 0`` gives the ends ``+-inf`` (``b_i`` inside the box: no constraint) or an empty
    interval; ``0 / 0`` (``b_i`` on a widened bound) is NaN and, as with ``np.fmax``/``np.fmin``,
    the other end decides.
    """
    a, b = st[0], st[1]
    n = a.shape[0]
    up_min = math.inf
    low_max = -math.inf
    best = math.inf
    j = -1
    for i in range(n):
        r_lo = (lo_t[i] - b[i]) / a[i]
        r_hi = (hi_t[i] - b[i]) / a[i]
        if math.isnan(r_lo):
            up = r_hi
            lw = r_hi
        elif math.isnan(r_hi):
            up = r_lo
            lw = r_lo
        else:
            up = max(r_lo, r_hi)
            lw = min(r_lo, r_hi)
        up_min = min(up_min, up)
        low_max = max(low_max, lw)
        if viol[i] and (j < 0 or up < best):
            best = up
            j = i
    s_max = min(up_min, 1.0)
    scale = s_max if (s_max >= 0.0 and s_max >= low_max) else -1.0
    return scale, j


@jit(internal=True)
def sns_violated(qc: np.ndarray, lo_t: np.ndarray, hi_t: np.ndarray) -> tuple[np.ndarray, bool]:
    """Mask of the joints outside the widened box, and whether there is any."""
    n = qc.shape[0]
    viol = np.zeros(n, dtype=np.bool_)
    found = False
    for i in range(n):
        if qc[i] > hi_t[i] or qc[i] < lo_t[i]:
            viol[i] = True
            found = True
    return viol, found


@jit(internal=True)
def sns_saturable(st: State, hasB: bool, j: int) -> bool:
    """``_Level.saturable``: whether the task can still move joint ``j``."""
    if not hasB:
        return True
    B = st[5]
    acc = 0.0
    for t in range(B.shape[1]):
        acc += B[j, t] * B[j, t]
    return acc > SATURABLE_TOL**2
