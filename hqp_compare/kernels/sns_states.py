"""Saturation states of one SNS task, kept in the slots of a preallocated store: the numba port
of ``_Level`` and ``_State`` of :mod:`hqp_compare.strategies.sns` (same states, tolerances and
decisions, same arithmetic in the same order).

A state is ``qdot(s) = qt + B M^# (s v - J qt) = s a + b`` with ``M^# x = F.T @ (G @ x)`` and
``M = J B``; ``B`` (``n x f``) is an orthonormal basis of what the task may still move, absent on
the first level (``Z = I``: the saturated joints' columns of ``M = J W`` are zeroed instead,
``f = n``); ``sat[:ns]`` are the saturated joints, at ``vals[:ns]``.

The store of one :func:`~hqp_compare.kernels.sns.sns_solve` call is four arrays with one row
per slot (``SLOTS`` states, then ``SCRATCH`` and ``LEVEL``: ``ROWS`` in all), cut from the work
space its caller passes (:func:`~hqp_compare.kernels.sns.sns_work`):

- ``vec`` (``(ROWS, 6, n)``): the vectors ``a, b, qc = qdot(1), qt, r1 = v - J qt`` (first
  ``m`` entries) and ``vals`` (first ``ns``), rows ``SLOPE .. VALUES``;
- ``mat`` (``(ROWS, 4, n * n)``): the matrices ``B`` (``n x f``), ``M`` and ``F``
  (``m x f``) and ``G`` (``m x m``), rows ``BASIS .. LEFT``, each row-major in the first entries
  of its row (entry ``(i, t)`` of ``B`` at ``mat[slot, BASIS, i * f + t]``);
- ``sat`` (``(ROWS, n)``, int64): the saturated joints;
- ``sizes`` (``(ROWS, 2)``, int64): ``ns`` and ``f``.

Slot 0 holds the task's first state, written by the caller: its ``M = J Z`` and ``G`` before
the task's SVD, ``F`` from that SVD, and its ``B`` is ``Z`` itself, kept there from one task to
the next. The work space of the Householder reflections is ``mat[SCRATCH, INVERSE]`` (``Z H_1 ..
H_r``) and ``mat[SCRATCH, LEFT]`` (their vectors).

The helpers index the store directly and make views (``mat[slot, BASIS, : n * f].reshape((n,
f))``, C-contiguous) only for the arguments of the linear-algebra kernels. The store is
:func:`~.unowned.unowned`: its views and the arrays handed to the helpers carry no reference
counts (an atomic increment and decrement each otherwise). Slot indices are passed as int64 values,
never as literals: a literal argument would compile a second specialisation of the callee.
"""

from __future__ import annotations

import math

import numpy as np

from .backend import jit
from .jacobi_svd import finish_rows, rotate_rows
from .linalg import matmul_into, matvec2_into, matvec_into
from .null_space_bases import reflect_into
from .pseudo_inverse import apply_factors, factors_into
from .status import NO_CONVERGENCE, OK, REJECTED
from .tolerances import COND_TOL, SATURABLE_TOL

#: State slots of the store (the task's first state, and the current, best and next states of
#: the saturation loop); after them the helpers' work space ``SCRATCH`` and ``LEVEL``, the SVD
#: of the task's ``J Z`` (``W0`` in ``mat[LEVEL, BASIS]``, ``s0`` in ``vec[LEVEL, 0]``, ``order0``
#: in ``sat[LEVEL]``; ``G0`` is the first state's ``G``), kept for the whole task.
SLOTS = 4
FIRST = 0
SCRATCH = SLOTS
LEVEL = SLOTS + 1
ROWS = SLOTS + 2
#: Rows of ``vec[slot]``: ``a``, ``b``, ``qdot(1)``, ``qt``, ``v - J qt``, the saturated values.
SLOPE, OFFSET, FULL, BASE, RESIDUAL, VALUES = 0, 1, 2, 3, 4, 5
VECTORS = 6
#: Rows of ``mat[slot]``: ``B``, ``M = J B``, ``F`` and ``G`` of ``M^# = F.T G``.
BASIS, TASK, INVERSE, LEFT = 0, 1, 2, 3
MATRICES = 4


@jit(internal=True)
def svd_wide(W: np.ndarray, G: np.ndarray, s: np.ndarray, order: np.ndarray) -> int:
    """:func:`~.jacobi_svd.svd_rows` of a wide ``A`` (``r x L``, ``r <= L``) in caller-owned arrays:
    ``W`` holds ``A`` on entry and its orthogonal rows on exit, ``A = G.T @ W`` (``G``, ``r x r``,
    set here), ``s[:r]`` the row norms and ``order[:r]`` their decreasing order; the status."""
    r = W.shape[0]
    for i in range(r):
        for t in range(r):
            G[i, t] = 0.0
        G[i, i] = 1.0
    return finish_rows(W, r, G, s, order)


@jit(internal=True)
def svd_wide_from(
    A: np.ndarray,
    W: np.ndarray,
    G: np.ndarray,
    s: np.ndarray,
    order: np.ndarray,
    R: np.ndarray,
    warm: bool,
) -> int:
    """:func:`svd_wide` of ``A`` (``r x L``, ``r <= L``) into ``W``, its rotations started, if
    ``warm``, from the orthogonal ``R[:r, :r]`` a nearby matrix left (the same task's previous
    step; :func:`~.jacobi_svd.svd_rows_from`), and ``R[:r, :r]`` set to this one's ``G``."""
    r, L = A.shape
    if warm:
        for i in range(r):
            for t in range(r):
                G[i, t] = R[i, t]
        rotate_rows(G, r, A, W)
        status = finish_rows(W, r, G, s, order)
    else:
        for i in range(r):
            for t in range(L):
                W[i, t] = A[i, t]
        status = svd_wide(W, G, s, order)
    for i in range(r):
        for t in range(r):
            R[i, t] = G[i, t]
    return status


@jit(internal=True)
def sns_solve_state(
    J: np.ndarray,
    v: np.ndarray,
    hasB: bool,
    damped: bool,
    damping: float,
    threshold: float,
    vec: np.ndarray,
    mat: np.ndarray,
    sat: np.ndarray,
    sizes: np.ndarray,
    slot: int,
) -> int:
    """``_Level._solve``: the state of ``slot`` from its ``qt``, ``B``, ``M`` and saturations.

    ``F`` and ``G`` of ``M^#`` from the Jacobi SVD of ``M`` (``m x f``, ``m <= f``:
    :func:`~.jacobi_svd.svd_rows` in the store; already there for slot ``FIRST``), then
    ``r1 = v - J qt``, ``a = B M^# v``, ``qc = qt + B M^# r1`` and ``b = qc - a``, the saturated
    joints at their values. Returns ``REJECTED`` when ``M`` is rank-deficient (condition number
    above ``1 / COND_TOL``), ``NO_CONVERGENCE`` or ``OK``.
    """
    m, n = J.shape
    ns, f = sizes[slot, 0], sizes[slot, 1]
    F = mat[slot, INVERSE, : m * f].reshape((m, f))
    G = mat[slot, LEFT, : m * m].reshape((m, m))
    if slot != FIRST:
        W = mat[SCRATCH, BASIS, : m * f].reshape((m, f))
        for i in range(m * f):
            mat[SCRATCH, BASIS, i] = mat[slot, TASK, i]
        s = vec[SCRATCH, 0]
        order = sat[SCRATCH]
        if svd_wide(W, G, s, order) != OK:
            return NO_CONVERGENCE
        if s[order[m - 1]] <= COND_TOL * s[order[0]]:
            return REJECTED
        factors_into(W, s, order, m, damped, damping, threshold, F)
    r1 = vec[slot, RESIDUAL]
    for i in range(m):
        acc = 0.0
        for t in range(n):
            acc += J[i, t] * vec[slot, BASE, t]
        r1[i] = v[i] - acc
    y0 = vec[SCRATCH, 0]
    y1 = vec[SCRATCH, 1]
    tmp = vec[SCRATCH, 2]
    apply_factors(F, G, m, v, y0, tmp)
    apply_factors(F, G, m, r1, y1, tmp)
    if hasB:  # a = B y0 and qc = B y1, then qc += qt
        B = mat[slot, BASIS, : n * f].reshape((n, f))
        matvec2_into(B, y0, y1, vec[slot, SLOPE], vec[slot, FULL])
    else:
        for i in range(n):
            vec[slot, SLOPE, i] = y0[i]
            vec[slot, FULL, i] = y1[i]
    for i in range(n):
        vec[slot, FULL, i] = vec[slot, BASE, i] + vec[slot, FULL, i]
    for idx in range(ns):
        vec[slot, SLOPE, sat[slot, idx]] = 0.0
        vec[slot, FULL, sat[slot, idx]] = vec[slot, VALUES, idx]
    for i in range(n):
        vec[slot, OFFSET, i] = vec[slot, FULL, i] - vec[slot, SLOPE, i]
    return OK


@jit(internal=True)
def sns_extend(
    m: int,
    j: int,
    value: float,
    vec: np.ndarray,
    mat: np.ndarray,
    sizes: np.ndarray,
    src: int,
    dst: int,
) -> int:
    """``_Level.extend`` below the first task: ``qt``, ``B`` and ``M`` of ``dst``, the state
    ``src`` with joint ``j`` saturated at ``value`` too, by a Householder reflection ``H`` of
    ``B`` taking its row ``g = B_j`` to the first axis (``B' = (B H)[:, 1:]``) and the smallest
    step in ``range(B)`` putting joint ``j`` on ``value``; ``REJECTED`` when the task cannot
    move joint ``j`` (``|g| <= SATURABLE_TOL``) or would have fewer freedoms than rows."""
    n = vec.shape[2]
    f = sizes[src, 1]
    g = vec[SCRATCH, 0]
    g2 = 0.0
    for t in range(f):
        g[t] = mat[src, BASIS, j * f + t]
        g2 += g[t] * g[t]
    if not g2 > SATURABLE_TOL**2 or f - 1 < m:
        return REJECTED
    B = mat[src, BASIS, : n * f].reshape((n, f))
    Bg = vec[SCRATCH, 1]
    Mg = vec[SCRATCH, 2]
    matvec_into(B, g, Bg)
    alpha = (value - vec[src, BASE, j]) / g2
    for i in range(n):
        vec[dst, BASE, i] = vec[src, BASE, i] + alpha * Bg[i]
    delta = math.copysign(math.sqrt(g2), g[0])
    g[0] += delta
    gg = 0.0
    for t in range(f):
        gg += g[t] * g[t]
    c = 2.0 / gg
    for i in range(n):  # B g for the modified g = g + delta e_1
        Bg[i] += delta * B[i, 0]
    matvec_into(mat[src, TASK, : m * f].reshape((m, f)), g, Mg)
    e = f - 1
    for i in range(n):
        for t in range(1, f):
            mat[dst, BASIS, i * e + t - 1] = B[i, t] - Bg[i] * (c * g[t])
    for i in range(m):
        for t in range(1, f):
            mat[dst, TASK, i * e + t - 1] = mat[src, TASK, i * f + t] - Mg[i] * (c * g[t])
    sizes[dst, 1] = e
    return OK


@jit(internal=True)
def sns_restart(
    J: np.ndarray,
    q0: np.ndarray,
    hasZ: bool,
    Z: np.ndarray,
    vec: np.ndarray,
    mat: np.ndarray,
    sat: np.ndarray,
    sizes: np.ndarray,
    slot: int,
) -> int:
    """``_Level.state`` before the SVD: ``qt``, ``B`` and ``M`` of ``slot`` for its saturations
    (``ns >= 1``) from scratch. First level: ``qt = q0`` with the saturated values, ``M = J W``;
    below (``Z``, ``n x d``): ``qt = q0 + Z Zs^+ (vals - q0_S)``, the smallest move in
    ``range(Z)`` that saturates, and ``B = Z C`` with ``C`` a basis of the complement of the
    rows of ``Zs = Z[sat]``. ``REJECTED`` when that leaves fewer freedoms than rows or the task
    cannot move a saturated joint (``s_min(Zs) <= SATURABLE_TOL``)."""
    m, n = J.shape
    ns = sizes[slot, 0]
    if not hasZ:
        if n - ns < m:
            return REJECTED
        for i in range(n):
            vec[slot, BASE, i] = q0[i]
        for i in range(m):
            for t in range(n):
                mat[slot, TASK, i * n + t] = J[i, t]
        for idx in range(ns):
            j = sat[slot, idx]
            vec[slot, BASE, j] = vec[slot, VALUES, idx]
            for i in range(m):
                mat[slot, TASK, i * n + j] = 0.0
        sizes[slot, 1] = n
        return OK
    d = Z.shape[1]
    if d - ns < m:
        return REJECTED
    W = mat[SCRATCH, BASIS, : ns * d].reshape((ns, d))  # Zs, then its orthogonal rows
    G = mat[SCRATCH, LEFT, : ns * ns].reshape((ns, ns))
    r = vec[SCRATCH, 0]
    s = vec[SCRATCH, 3]
    order = sat[SCRATCH]
    for idx in range(ns):
        j = sat[slot, idx]
        for t in range(d):
            W[idx, t] = Z[j, t]
        r[idx] = vec[slot, VALUES, idx] - q0[j]
    status = svd_wide(W, G, s, order)
    if status != OK:
        return status
    if s[order[ns - 1]] <= SATURABLE_TOL:
        return REJECTED
    Fz = mat[SCRATCH, INVERSE, : ns * d].reshape((ns, d))
    factors_into(W, s, order, ns, not hasZ, 0.0, 1.0, Fz)  # exact: not damped
    y = vec[SCRATCH, 1]
    tmp = vec[SCRATCH, 2]
    Zy = vec[SCRATCH, 4]
    apply_factors(Fz, G, ns, r, y, tmp)
    matvec_into(Z, y, Zy)
    for i in range(n):
        vec[slot, BASE, i] = q0[i] + Zy[i]
    V = mat[SCRATCH, TASK, : ns * d].reshape((ns, d))
    for p in range(ns):
        for t in range(d):
            V[p, t] = W[order[p], t] / s[order[p]]
    X = mat[SCRATCH, INVERSE, : n * d].reshape((n, d))  # Z H_1 .. H_ns (Fz is used)
    for i in range(n):
        for t in range(d):
            X[i, t] = Z[i, t]
    reflect_into(X, V, ns, mat[SCRATCH, LEFT, : d * ns].reshape((d, ns)), vec[SCRATCH, 5])
    f = d - ns
    for i in range(n):  # B = Z C: the orthonormal basis of range(Pbar), columns ns: of X
        for t in range(f):
            mat[slot, BASIS, i * f + t] = X[i, ns + t]
    C = mat[slot, BASIS, : n * f].reshape((n, f))
    matmul_into(J, C, mat[slot, TASK, : m * f].reshape((m, f)))
    sizes[slot, 1] = f
    return OK


@jit(internal=True)
def sns_raw(
    v: np.ndarray,
    hasB: bool,
    scale: float,
    vec: np.ndarray,
    mat: np.ndarray,
    sat: np.ndarray,
    sizes: np.ndarray,
    slot: int,
    out: np.ndarray,
) -> None:
    """``_State.raw``: ``out = qdot(scale) = qt + B M^# (r1 - (1 - scale) v)`` (the residual
    formed before the inverse is applied), the saturated joints exactly at their bounds."""
    n = out.shape[0]
    if scale == 1.0:
        for i in range(n):
            out[i] = vec[slot, FULL, i]
        return
    m = v.shape[0]
    ns, f = sizes[slot, 0], sizes[slot, 1]
    x = vec[SCRATCH, 0]
    y = vec[SCRATCH, 1]
    tmp = vec[SCRATCH, 2]
    for i in range(m):
        x[i] = vec[slot, RESIDUAL, i] - (1.0 - scale) * v[i]
    F = mat[slot, INVERSE, : m * f].reshape((m, f))
    G = mat[slot, LEFT, : m * m].reshape((m, m))
    apply_factors(F, G, m, x, y, tmp)
    if hasB:  # out = B y, then out += qt
        matvec_into(mat[slot, BASIS, : n * f].reshape((n, f)), y, out)
    else:
        for i in range(n):
            out[i] = y[i]
    for i in range(n):
        out[i] = vec[slot, BASE, i] + out[i]
    for idx in range(ns):
        out[sat[slot, idx]] = vec[slot, VALUES, idx]


@jit(internal=True)
def sns_trim(
    vec: np.ndarray, slot: int, q: np.ndarray, scale: float, lo: np.ndarray, hi: np.ndarray
) -> float:
    """``_State.trim``: ``scale`` lowered along the state's slope ``a`` so that
    ``q = qdot(scale)`` (:func:`sns_raw`) is in the box up to the round-off of ``|qdot|``."""
    step = -math.inf
    for i in range(q.shape[0]):
        a = vec[slot, SLOPE, i]
        if a > 0.0:
            e = (q[i] - hi[i]) / a
        elif a < 0.0:
            e = (q[i] - lo[i]) / a
        else:
            e = 0.0
        step = max(step, e)
    if step > 0.0:
        return max(scale - step, 0.0)
    return scale


@jit(internal=True)
def sns_scale(vec: np.ndarray, slot: int, lo_t: np.ndarray, hi_t: np.ndarray) -> tuple[float, int]:
    """``_Level.violated`` and ``_Level.scale``: the state's largest ``s`` in ``[0, 1]`` with
    ``lo_t <= s a + b <= hi_t`` (-1 if none) and the most critical joint outside the widened box
    at ``s = 1`` (the first with the smallest upper end of its interval; -1: none is outside).

    ``a_i = 0`` gives the ends ``+-inf`` (``b_i`` inside the box: no constraint) or an empty
    interval; ``0 / 0`` (``b_i`` on a widened bound) is NaN and, as with ``np.fmax``/``np.fmin``,
    the other end decides.
    """
    up_min = math.inf
    low_max = -math.inf
    best = math.inf
    j = -1
    for i in range(lo_t.shape[0]):
        a, b, qc = vec[slot, SLOPE, i], vec[slot, OFFSET, i], vec[slot, FULL, i]
        r_lo = (lo_t[i] - b) / a
        r_hi = (hi_t[i] - b) / a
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
        if (qc > hi_t[i] or qc < lo_t[i]) and (j < 0 or up < best):
            best = up
            j = i
    s_max = min(up_min, 1.0)
    scale = s_max if (s_max >= 0.0 and s_max >= low_max) else -1.0
    return scale, j
