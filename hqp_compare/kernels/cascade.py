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
from .linalg import reflect_complement, svd_rows
from .status import OK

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
def level_factor(
    J: np.ndarray, v: np.ndarray, x: np.ndarray, Z: np.ndarray, rank_tol: float
) -> tuple[bool, np.ndarray, np.ndarray, np.ndarray, int]:
    """The level of :func:`warm_cascade` in factored form: ``(ok, A, c, V, r)`` with
    ``A = J Z``, ``c = J x - v`` (the QP is ``min 1/2 |A z + c|^2 + eps/2 |z|^2``), ``V`` the
    ``r`` leading right singular vectors of ``A`` as rows and ``r`` its rank as in
    :func:`level_setup`, through the Jacobi SVD of :func:`~.linalg.svd_rows` (one sweep for a
    posture task in a null space, where LAPACK's full ``Vt`` costs ``O(d^3)``); ``ok`` False
    if the SVD did not converge."""
    A = J @ Z
    d = A.shape[1]
    status, W, _, s, order = svd_rows(A)
    r = 0
    k = s.shape[0]
    if k > 0:
        threshold = rank_tol * max(1.0, s[order[0]])
        for p in range(k):
            if s[order[p]] > threshold:
                r += 1
    V = np.empty((r, d))
    for p in range(r):
        V[p] = W[order[p]] / s[order[p]]
    return status == OK, A, J @ x - v, V, r


@jit(internal=True)
def working_rows(
    C: np.ndarray, lb: np.ndarray, ub: np.ndarray, signs: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(rows, C_W, b_W)``: the rows of the working set ``signs`` and their bounds."""
    a = 0
    for i in range(signs.shape[0]):
        if signs[i] != 0:
            a += 1
    rows = np.empty(a, dtype=np.int64)
    CW = np.empty((a, C.shape[1]))
    b = np.empty(a)
    t = 0
    for i in range(signs.shape[0]):
        if signs[i] != 0:
            rows[t] = i
            CW[t] = C[i]
            b[t] = ub[i] if signs[i] > 0 else lb[i]
            t += 1
    return rows, CW, b


@jit(internal=True)
def kkt_face(
    A: np.ndarray, c: np.ndarray, eps: float, CW: np.ndarray, b: np.ndarray
) -> tuple[bool, np.ndarray, np.ndarray]:
    """``(ok, z, lam_W)`` of ``min 1/2 |A z + c|^2 + eps/2 |z|^2  s.t.  C_W z = b_W``.

    With ``C_W' = Q' R`` (Gram-Schmidt, twice; ``Q``: orthonormal rows), ``N`` an orthonormal
    basis of the face's directions (:func:`~.linalg.reflect_complement`) and
    ``z_p = Q' R'^{-1} b_W`` (the face's point orthogonal to them), ``z = z_p + N w`` with ``w``
    the Tikhonov solution of ``min |A N w + r|^2 + eps |w|^2``, ``r = A z_p + c``, from the
    Jacobi SVD ``A N = sum_i s_i u_i v_i'``: ``w = -sum_i v_i s_i (u_i' r) / (s_i^2 + eps)``,
    stable where ``A N`` is rank-deficient (the Hessian's eigenvalues near ``eps``), which the
    normal equations are not. ``lam_W = R^{-1} Q g`` with ``g = -(A'(A z + c) + eps z)``.
    False if the rows of ``C_W`` are dependent (a pivot of ``R`` under ``1e-12`` of its row's
    norm) or the SVD does not converge.
    """
    d = A.shape[1]
    a = b.shape[0]
    z = np.zeros(d)
    lam = np.zeros(a)
    Q = np.empty((a, d))
    R = np.zeros((a, a))  # C_W = R' Q (R upper triangular)
    for j in range(a):
        w = CW[j].copy()
        norm0 = np.sqrt(w @ w)
        for _ in range(2):
            for i in range(j):
                h = Q[i] @ w
                R[i, j] += h
                w -= h * Q[i]
        nrm = np.sqrt(w @ w)
        if not (nrm > 1e-12 * norm0):
            return False, z, lam
        R[j, j] = nrm
        Q[j] = w / nrm
    u = np.empty(a)  # R' u = b (forward substitution)
    for j in range(a):
        acc = b[j]
        for i in range(j):
            acc -= R[i, j] * u[i]
        u[j] = acc / R[j, j]
    zp = Q.T @ u
    if a < d:
        N = reflect_complement(np.eye(d), Q, a)
        AN = A @ N if a > 0 else A
        r = A @ zp + c
        status, W, G, s, _ = svd_rows(AN)
        if status != OK:
            return False, z, lam
        w = np.zeros(d - a)
        for i in range(s.shape[0]):
            if s[i] > 0.0:
                w -= W[i] * ((G[i] @ r) / (s[i] * s[i] + eps))
        z = zp + N @ w if a > 0 else zp + w
    else:
        z = zp
    g = -(A.T @ (A @ z + c) + eps * z)
    h = Q @ g  # R lam = Q g (back substitution)
    for j in range(a - 1, -1, -1):
        acc = h[j]
        for i in range(j + 1, a):
            acc -= R[j, i] * lam[i]
        lam[j] = acc / R[j, j]
    return True, z, lam


@jit(internal=True)
def kkt_certificate(
    A: np.ndarray,
    c: np.ndarray,
    eps: float,
    C: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    signs: np.ndarray,
) -> tuple[bool, np.ndarray]:
    """The optimum of ``min 1/2 z'Pz + q'z  s.t.  lb <= C z <= ub`` with ``P = A'A + eps I``,
    ``q = A'c`` (``C``: ``(m, d)``) on the working set ``W`` of ``signs`` (``+1``/``-1``: row at
    its upper/lower bound), and whether it is certified.

    The face optimum comes from :func:`kkt_face`; ``(z, lam)`` is certified as
    :func:`~hqp_compare.qp.certify.certify` does with ``P`` and ``q`` given: feasibility and
    complementarity with the right multiplier signs to ``CERTIFICATE_SLACK``
    (:func:`~hqp_compare.qp.certify.certify_loop`), and stationarity
    ``||P z + q + C' lam||_inf <= KKT_TOL (1 + ||q||_inf + ||lam||_inf)``.
    """
    d = A.shape[1]
    rows, CW, b = working_rows(C, lb, ub, signs)
    if rows.shape[0] > d:
        return False, np.zeros(d)
    ok, z, lam_w = kkt_face(A, c, eps, CW, b)
    if not ok:
        return False, z
    lam = np.zeros(lb.shape[0])
    for t in range(rows.shape[0]):
        lam[rows[t]] = lam_w[t]
    if not certify_loop(z, lam, C, True, lb, ub):
        return False, z
    q = A.T @ c
    g = A.T @ (A @ z) + eps * z + q + C.T @ lam
    scale = 1.0 + np.abs(q).max() + (np.abs(lam).max() if lam.shape[0] > 0 else 0.0)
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

    Mirrors :meth:`hqp_compare.strategies.hqp.HQP.solve` level by level (the same rank
    decisions, skipped levels, closed-form one-variable level and updates; the SVD and the next
    basis from :func:`level_factor` and :func:`~.linalg.reflect_complement`, the same subspaces
    to round-off); ``J``, ``v``, ``starts`` are the stacked task rows, ``free`` the mask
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
        ok, A, c_k, V, r = level_factor(Jk, vk, x, Z, rank_tol)
        if not ok:
            return False
        if r == 0:
            continue
        lb, ub = lo - x, hi - x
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
            p00 = eps
            q0 = 0.0
            for i in range(A.shape[0]):
                p00 += A[i, 0] * A[i, 0]
                q0 += A[i, 0] * c_k[i]
            z1 = interval_minimiser(p00, q0, c[:t], not box, lb1[:t], ub1[:t])
            if np.isnan(z1):
                return False
            x = np.minimum(np.maximum(x + Z[:, 0] * z1, lo), hi)
            break
        ok, z = kkt_certificate(A, c_k, eps, Z, lb, ub, signs[k])
        if not ok:
            return False
        x = np.minimum(np.maximum(x + Z @ z, lo), hi)
        if r == d:
            break  # no freedom left: the remaining levels are determined
        if k < levels - 1:
            Z = reflect_complement(Z, V, r)
        box = False
    x_out[:] = x
    return True
