"""Compiled pieces of the ``hqp`` cascade (:mod:`hqp_compare.strategies.hqp`): the per-level
linear algebra, and the whole cascade of one step solved on the active sets of the previous one.

Every constraint row of a level in null-space form, ``lo - x <= Z z <= hi - x``, belongs to a
joint (row ``i`` of ``Z``; on the first level ``Z`` selects the free joints), so the active set
of a level is a sign per joint: ``+1`` at the upper bound, ``-1`` at the lower one, 0 free.
:func:`warm_cascade` guesses each level's active set from the same level's previous step, solves
its KKT system and accepts the answer only with a certificate of optimality
(:func:`~.active_set.box_certificate`, :func:`~.active_set.face_certificate`); a level without
one is solved by primal active-set iterations from ``z = 0``
(:func:`~.active_set.primal_active_set`), and only a level where those fail sends the whole
step back to the solver path. A certified point is *the* optimum of a level (its Hessian is
positive definite), so the kernel path changes nothing but the round-off.
"""

from __future__ import annotations

import numpy as np

from ..kernels.backend import QUICK_OPT, jit
from ..kernels.box import free_mask, task_maxima
from ..kernels.jacobi_svd import svd_rows_from, warm_start
from ..kernels.linalg import certainly_full_column_rank, matmul, matvec
from ..kernels.null_space_bases import complement_basis, reflect_complement
from ..kernels.status import OK
from .active_set import (
    ZERO_ROW_TOL,
    box_certificate,
    box_certified,
    face_certificate,
    primal_active_set,
    svd_step,
)
from .one_variable import interval_minimiser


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
    ``V`` of ``A`` as columns (full, ``(d, d)``, C-ordered whatever ``d``: one specialisation of
    :func:`level_update`), its rank ``r = #{s_i > rank_tol max(1, s_1)}``, and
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
    return A, P, q, Vt.T, r, lo - x, hi - x


@jit
def level_update(
    x: np.ndarray,
    z: np.ndarray,
    Z: np.ndarray,
    identity: bool,
    V: np.ndarray,
    r: int,
    lo: np.ndarray,
    hi: np.ndarray,
    next_basis: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """``x_k = clip(x + Z z, lo, hi)`` and, if ``next_basis``, ``Z_k = Z V[:, r:]`` (else ``Z``).

    Numba-compatible, like :func:`level_setup`.
    """
    step = z.copy() if identity else Z @ z
    x_new = np.minimum(np.maximum(x + step, lo), hi)
    if not next_basis:
        return x_new, Z
    W = np.ascontiguousarray(V[:, r:])
    return x_new, (W if identity else Z @ W)


@jit(internal=True)
def level_factors(
    Jk: np.ndarray,
    Z: np.ndarray,
    identity: bool,
    rank_tol: float,
    rotation: np.ndarray,
    shape: np.ndarray,
) -> tuple[int, int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A level of :func:`warm_cascade` factored: ``(status, r, A, W, G, s, V)`` with ``A = J_k Z``
    (``identity``: ``Z = I``, ``A`` is ``J_k`` as :func:`~hqp_compare.kernels.linalg.matmul`
    leaves it, ``-0.0 -> 0.0``), its rank ``r`` as in :func:`level_setup` and its ``r`` leading
    right singular vectors ``V`` (rows), from the Jacobi SVD ``A = G' W`` (``s``: the row norms
    of ``W``; one sweep for a posture task in a null space, where LAPACK's full ``Vt`` costs
    ``O(d^3)``) started from ``rotation``, the level's previous step's, when ``shape`` (its
    record, :func:`~hqp_compare.kernels.jacobi_svd.warm_start`) says it fits; both are updated.

    A tall ``A`` certainly of full column rank (a posture task) needs no SVD: ``r = d`` and
    nothing below reads the factors (no freedom is left; a tall level's solve does not use
    them), which are then empty. ``status`` is not ``OK`` if the SVD did not converge (the
    record is then reset: the next step starts cold).
    """
    m = Jk.shape[0]
    d = Z.shape[1]
    if identity:
        A = np.empty((m, d))
        for i in range(m):
            for t in range(d):
                A[i, t] = Jk[i, t] + 0.0
    else:
        A = matmul(Jk, Z)
    if m > d and certainly_full_column_rank(A, 0.0, rank_tol):
        empty = np.empty((0, d))
        return OK, d, A, empty, empty, np.empty(0), empty
    status, W, G, s, order = svd_rows_from(A, rotation, warm_start(shape, m, d))
    if status != OK:
        shape[0] = -1
        return status, 0, A, W, G, s, np.empty((0, d))
    r = 0
    if s.shape[0] > 0:
        threshold = rank_tol * max(1.0, s[order[0]])
        for t in range(s.shape[0]):
            if s[order[t]] > threshold:
                r += 1
    V = np.empty((r, d))
    for t in range(r):
        for i in range(d):
            V[t, i] = W[order[t], i] / s[order[t]]
    return OK, r, A, W, G, s, V


#: Face solves per joint that :func:`~.active_set.primal_active_set` may take on a level of
#: :func:`warm_cascade` before the step goes to the solver path.
MAX_ITERATIONS_PER_ROW = 4


@jit(internal=True)
def _any_active(signs: np.ndarray) -> bool:
    """Whether a working set holds a row."""
    for i in range(signs.shape[0]):
        if signs[i] != 0:
            return True
    return False


@jit(opt=QUICK_OPT)
def warm_cascade(
    J: np.ndarray,
    v: np.ndarray,
    starts: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    fixed_tol: float,
    eps: float,
    rank_tol: float,
    min_norm: bool,
    keep_zero_rows: bool,
    huge: float,
    flush: float,
    signs: np.ndarray,
    rotations: np.ndarray,
    shapes: np.ndarray,
    x_out: np.ndarray,
) -> bool:
    """The whole null-space cascade of ``hqp`` for one step, every QP level solved on the
    active set ``signs[k]`` (int8, shape ``(levels, n)``) of its previous step; True with the
    command in ``x_out`` if every such level is certified, else False (``x_out`` undefined).

    False at once, with nothing written, if a task's largest entry is above ``huge`` or
    non-zero and below ``flush`` (:func:`~hqp_compare.kernels.box.task_maxima`): such a task
    is rescaled first (:func:`~hqp_compare.strategies.task_scaling.balanced`, whose thresholds
    these are) and the rescaled problem solved here with the scan off (``huge = inf``,
    ``flush = 0``).

    Mirrors :meth:`hqp_compare.strategies.hqp.HQP.solve` level by level (the same rank
    decisions, skipped levels, closed-form one-variable level and updates; the SVD from
    :func:`~hqp_compare.kernels.jacobi_svd.svd_rows` and the next basis from
    :func:`~hqp_compare.kernels.null_space_bases.reflect_complement`, the same subspaces to
    round-off);
    ``J``, ``v``, ``starts`` are the stacked task rows, ``fixed_tol`` the tolerance of fixed
    joints (:func:`~hqp_compare.kernels.box.free_mask`), ``keep_zero_rows`` the backend's choice
    for numerically zero rows of ``Z`` on a one-variable level.

    ``rotations`` (``(levels, n, n)``) and ``shapes`` (int64, ``(levels, 3)``) carry each
    level's SVD rotation from step to step (:func:`~hqp_compare.kernels.jacobi_svd.svd_rows_from`):
    level ``k`` starts from ``rotations[k]`` when its ``A = J_k Z`` has the shape in
    ``shapes[k]`` of the last decomposition there (``-1``: none yet, a cold start), and not
    after :data:`~hqp_compare.kernels.jacobi_svd.MAX_WARM_CHAIN` warm starts in a row
    (:func:`~hqp_compare.kernels.jacobi_svd.warm_start`); both are updated. Any orthogonal start
    gives the same SVD to round-off, so a stale rotation only costs sweeps.
    """
    n = lo.shape[0]
    p = starts.shape[0] - 1
    if task_maxima(J, starts, huge, 0.0, flush, np.empty(p)):
        return False
    levels = p + 1 if min_norm else p
    free = free_mask(lo, hi, fixed_tol)
    x = x_out  # the command, level by level
    for i in range(n):
        x[i] = min(max(0.0, lo[i]), hi[i])
    nfree = np.int64(0)  # counters passed on are not literals: one specialisation each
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
    lb = np.empty(n)  # each level's lo - x and hi - x
    ub = np.empty(n)
    for k in range(levels):
        d = Z.shape[1]
        if d == 0:
            break
        if k < p:
            if starts[k + 1] == starts[k]:
                continue
            Jk = J[starts[k] : starts[k + 1]]
            vk = v[starts[k] : starts[k + 1]]
        else:
            Jk, vk = np.eye(n), np.zeros(n)
        boxed = box and nfree == n  # Z selects every joint: Z = I
        status, r, A, W, G, s, V = level_factors(Jk, Z, boxed, rank_tol, rotations[k],
                                                 shapes[k])  # fmt: skip
        if status != OK:
            return False
        if r == 0:
            continue
        c_k = matvec(Jk, x)
        for i in range(c_k.shape[0]):
            c_k[i] -= vk[i]
        for i in range(n):
            lb[i] = lo[i] - x[i]
            ub[i] = hi[i] - x[i]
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
            for i in range(n):
                x[i] = min(max(x[i] + Z[i, 0] * z1, lo[i]), hi[i])
            break
        if boxed and A.shape[0] <= d and not _any_active(signs[k]):
            # no joint at a bound: the face is the whole space, whose minimiser the level's SVD
            # gives (box_certificate would take a second SVD of the same A)
            z = svd_step(W, G, s, c_k, eps)
            ok = box_certified(A, c_k, eps, signs[k], lb, ub, z)
        elif boxed:
            ok, z = box_certificate(A, c_k, eps, signs[k], lb, ub)
        else:
            ok, _, z, _ = face_certificate(A, c_k, eps, Z, lb, ub, signs[k])
        if not ok:  # the previous step's active set is not this one's: iterate from z = 0
            ok, z = primal_active_set(A, c_k, eps, Z, not boxed, lb, ub, signs[k],
                                      MAX_ITERATIONS_PER_ROW * n)  # fmt: skip
            if not ok:
                return False
        step = matvec(Z, z)
        for i in range(n):
            x[i] = min(max(x[i] + step[i], lo[i]), hi[i])
        if r == d:
            break  # no freedom left: the remaining levels are determined
        if k < levels - 1:
            Z = complement_basis(V, r) if boxed else reflect_complement(Z, V, r)
        box = False
    return True
