"""Compiled pieces of the ``hqp`` cascade (:mod:`hqp_compare.strategies.hqp`): the per-level
linear algebra, and the whole cascade of one step solved on the active sets of the previous one.

Every constraint row of a level in null-space form, ``lo - x <= Z z <= hi - x``, belongs to a
joint (row ``i`` of ``Z``; on the first level ``Z`` selects the free joints), so the active set
of a level is a sign per joint: ``+1`` at the upper bound, ``-1`` at the lower one, 0 free.
:func:`warm_cascade` guesses each level's active set from the same level's previous step, solves
its KKT system and accepts the answer only with a certificate of optimality
(:func:`kkt_certificate`); the first level without one sends the whole step back to the
solver path. A certified point is *the* optimum of a level (its Hessian is positive definite), so
the warm path changes nothing but the round-off.
"""

from __future__ import annotations

import numpy as np

from ..qp.certify import certify_loop
from ..qp.one_variable import interval_minimiser
from ..qp.tolerances import ACTIVE_GUESS_TOL, KKT_TOL
from .backend import jit

#: Rows of ``Z`` with a norm below this are dropped from a level's constraints (solvers other
#: than daqp) and never enter an active set.
ZERO_ROW_TOL = 1e-10


@jit
def level_setup(
    J: np.ndarray,
    v: np.ndarray,
    x: np.ndarray,
    Z: np.ndarray,
    identity: bool,
    lo: np.ndarray,
    hi: np.ndarray,
    eps: float,
    rank_tol: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, np.ndarray, np.ndarray]:
    """The QP of one level in ``z`` (``x = x_{k-1} + Z z``), and what the next level needs.

    Returns ``A = J Z``, ``P = A'A + eps I``, ``q = A'(J x - v)``, the right singular vectors
    ``Vt`` of ``A`` (full, ``(d, d)``), its rank ``r = #{s_i > rank_tol max(1, s_1)}``, and
    ``lb = lo - x``, ``ub = hi - x``. ``identity`` says ``Z = I`` (``A = J``). A kernel: its
    ``py_func`` is the numpy backend and, compiled, the numba one.
    """
    A = J.copy() if identity else J @ Z
    Jx_v = J @ x - v
    d = A.shape[1]
    _, s, Vt = np.linalg.svd(A)
    r = 0
    if s.shape[0] > 0:
        threshold = rank_tol * max(1.0, s[0])
        for i in range(s.shape[0]):
            if s[i] > threshold:
                r += 1
    P = A.T @ A
    for i in range(d):
        P[i, i] += eps
    q = A.T @ Jx_v
    return A, P, q, Vt, r, lo - x, hi - x


@jit
def level_update(
    x: np.ndarray,
    z: np.ndarray,
    Z: np.ndarray,
    identity: bool,
    Vt: np.ndarray,
    r: int,
    lo: np.ndarray,
    hi: np.ndarray,
    next_basis: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """``x_k = clip(x + Z z, lo, hi)`` and, if ``next_basis``, ``Z_k = Z Vt[r:]'`` (else ``Z``).

    Numba-compatible, like :func:`level_setup`.
    """
    step = z.copy() if identity else Z @ z
    x_new = np.minimum(np.maximum(x + step, lo), hi)
    if not next_basis:
        return x_new, Z
    W = np.ascontiguousarray(Vt[r:].T)
    return x_new, (W if identity else Z @ W)


@jit
def active_signs(
    Z: np.ndarray, z: np.ndarray, lb: np.ndarray, ub: np.ndarray, out: np.ndarray
) -> None:
    """The active set of an accepted answer ``z`` of a level, per joint, into ``out`` (int8,
    shape ``(n,)``): ``+1`` where ``(Z z)_i`` is within ``ACTIVE_GUESS_TOL (1 + |ub_i|)`` of
    ``ub_i``, ``-1`` likewise at ``lb_i``, 0 elsewhere and on rows of ``Z`` below
    :data:`ZERO_ROW_TOL`. Only a guess for the next step: :func:`kkt_certificate` decides."""
    s = Z @ z
    for i in range(out.shape[0]):
        out[i] = 0
        norm2 = 0.0
        for j in range(Z.shape[1]):
            norm2 += Z[i, j] * Z[i, j]
        if norm2 <= ZERO_ROW_TOL * ZERO_ROW_TOL:
            continue
        if ub[i] < np.inf and abs(s[i] - ub[i]) <= ACTIVE_GUESS_TOL * (1.0 + abs(ub[i])):
            out[i] = 1
        elif lb[i] > -np.inf and abs(s[i] - lb[i]) <= ACTIVE_GUESS_TOL * (1.0 + abs(lb[i])):
            out[i] = -1


@jit(internal=True)
def lu_solve(K: np.ndarray, rhs: np.ndarray) -> tuple[bool, np.ndarray]:
    """``K^{-1} rhs`` by Gaussian elimination with partial pivoting (``K`` is overwritten);
    False if a pivot is zero or not finite (``K`` singular)."""
    n = K.shape[0]
    y = rhs.copy()
    for j in range(n):
        piv = j
        best = abs(K[j, j])
        for i in range(j + 1, n):
            if abs(K[i, j]) > best:
                best, piv = abs(K[i, j]), i
        if not (best > 0.0) or not np.isfinite(best):
            return False, y
        if piv != j:
            for t in range(n):
                K[j, t], K[piv, t] = K[piv, t], K[j, t]
            y[j], y[piv] = y[piv], y[j]
        for i in range(j + 1, n):
            f = K[i, j] / K[j, j]
            if f != 0.0:
                for t in range(j + 1, n):
                    K[i, t] -= f * K[j, t]
                y[i] -= f * y[j]
    for i in range(n - 1, -1, -1):
        s = y[i]
        for t in range(i + 1, n):
            s -= K[i, t] * y[t]
        y[i] = s / K[i, i]
    return bool(np.isfinite(y).all()), y


@jit(internal=True)
def kkt_certificate(
    P: np.ndarray,
    q: np.ndarray,
    C: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    signs: np.ndarray,
) -> tuple[bool, np.ndarray]:
    """The optimum of ``min 1/2 z'Pz + q'z  s.t.  lb <= C z <= ub`` (``C``: ``(m, d)``, ``P``
    positive definite) on the working set ``W`` of ``signs`` (``+1``/``-1``: row at its
    upper/lower bound), and whether it is certified.

    Solves the KKT system ``[[P, C_W'], [C_W, 0]] [z; lam_W] = [-q; b_W]`` (the full system:
    ``P`` has eigenvalues near ``eps``, which a range-space method would invert) and certifies
    ``(z, lam)`` as :func:`~hqp_compare.qp.certify.certify` does with ``P`` and ``q`` given:
    feasibility and complementarity with the right multiplier signs to ``CERTIFICATE_SLACK``
    (:func:`~hqp_compare.qp.certify.certify_loop`), and stationarity
    ``||P z + q + C' lam||_inf <= KKT_TOL (1 + ||q||_inf + ||lam||_inf)``.
    """
    d = q.shape[0]
    m = lb.shape[0]
    a = 0
    for i in range(m):
        if signs[i] != 0:
            a += 1
    K = np.zeros((d + a, d + a))
    rhs = np.empty(d + a)
    K[:d, :d] = P
    rhs[:d] = -q
    rows = np.empty(a, dtype=np.int64)
    t = 0
    for i in range(m):
        if signs[i] != 0:
            rows[t] = i
            K[d + t, :d] = C[i]
            K[:d, d + t] = C[i]
            rhs[d + t] = ub[i] if signs[i] > 0 else lb[i]
            t += 1
    ok, sol = lu_solve(K, rhs)
    z = sol[:d].copy()
    if not ok:
        return False, z
    lam = np.zeros(m)
    for t in range(a):
        lam[rows[t]] = sol[d + t]
    if not certify_loop(z, lam, C, True, lb, ub):
        return False, z
    g = P @ z + q + C.T @ lam
    scale = 1.0 + np.abs(q).max() + (np.abs(lam).max() if m > 0 else 0.0)
    return bool(np.abs(g).max() <= KKT_TOL * scale), z


@jit
def warm_cascade(
    J: np.ndarray,
    v: np.ndarray,
    starts: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    free: np.ndarray,
    eps: float,
    rank_tol: float,
    min_norm: bool,
    keep_zero_rows: bool,
    signs: np.ndarray,
    x_out: np.ndarray,
) -> bool:
    """The whole null-space cascade of ``hqp`` for one step, every QP level solved on the
    active set ``signs[k]`` (int8, shape ``(levels, n)``) of its previous step; True with the
    command in ``x_out`` if every such level is certified, else False (``x_out`` undefined).

    Mirrors :meth:`hqp_compare.strategies.hqp.HQP.solve` level by level (the same
    :func:`level_setup`, rank decisions, skipped levels, closed-form one-variable level and
    :func:`level_update`); ``J``, ``v``, ``starts`` are the stacked task rows, ``free`` the mask
    of free joints, ``keep_zero_rows`` the backend's choice for numerically zero rows of ``Z``
    on a one-variable level.
    """
    n = lo.shape[0]
    p = starts.shape[0] - 1
    levels = p + 1 if min_norm else p
    x = np.minimum(np.maximum(0.0, lo), hi)
    nfree = 0
    for i in range(n):
        if free[i]:
            nfree += 1
    Z = np.zeros((n, nfree))
    col = 0
    for i in range(n):
        if free[i]:
            Z[i, col] = 1.0
            col += 1
    identity = nfree == n
    box = True
    eye = np.eye(n)
    zero = np.zeros(n)
    for k in range(levels):
        d = Z.shape[1]
        if d == 0:
            break
        if k < p:
            if starts[k + 1] == starts[k]:
                continue
            Jk = np.ascontiguousarray(J[starts[k] : starts[k + 1]])
            vk = v[starts[k] : starts[k + 1]]
        else:
            Jk, vk = eye, zero
        A, P, q, Vt, r, lb, ub = level_setup(Jk, vk, x, Z, identity, lo, hi, eps, rank_tol)
        if r == 0:
            continue
        if d == 1:
            c = np.empty(n)
            lb1 = np.empty(n)
            ub1 = np.empty(n)
            t = 0
            for i in range(n):
                if box:
                    use = free[i]
                    ci = 1.0
                else:
                    ci = Z[i, 0]
                    use = lo[i] > -np.inf or hi[i] < np.inf
                    if not keep_zero_rows and abs(ci) <= ZERO_ROW_TOL:
                        use = False
                if use:
                    c[t], lb1[t], ub1[t] = ci, lb[i], ub[i]
                    t += 1
            z1 = interval_minimiser(P[0, 0], q[0], c[:t], not box, lb1[:t], ub1[:t])
            if np.isnan(z1):
                return False
            x, Z = level_update(x, np.array([z1]), Z, identity, Vt, r, lo, hi, False)
            break
        ok, z = kkt_certificate(P, q, Z, lb, ub, signs[k])
        if not ok:
            return False
        x, Z = level_update(x, z, Z, identity, Vt, r, lo, hi, k < levels - 1)
        identity = box = False
    x_out[:] = x
    return True
