"""The compiled step of ``sns`` and ``sns-optimal``: a port of
:mod:`hqp_compare.strategies.sns` (same states, tolerances and decisions, the arithmetic of
:mod:`.jacobi_svd`, :mod:`.pseudo_inverse`, :mod:`.null_space_bases` and :mod:`.linalg` in the
same order), with the saturation states in the slots of the store of
:mod:`.sns_states`.

Call graph: :func:`sns_solve` runs the tasks, the saturation loop and the Opt-SNS refinement
itself and calls leaf helpers only (the state helpers of :mod:`.sns_states`, :func:`sns_whole`,
the Opt-SNS helpers of :mod:`.opt_sns`), each compiled once, for one signature:
numba links every callee into its caller and optimises it again there, so a deep call chain
costs its depth times its size in compile time.
"""

from __future__ import annotations

import math

import numpy as np

from .backend import LEAN_OPT, jit
from .box import max_scale, task_maxima
from .jacobi_svd import svd_rows_from, warm_start
from .linalg import (
    certainly_full_column_rank,
    cholesky_in_place,
    cholesky_solve,
    gram,
    matmul_into,
    matvec_into,
)
from .null_space_bases import complement_basis, reflect_into
from .opt_sns import sns_max_step, sns_worst_multiplier
from .pseudo_inverse import damped_inverse, damping_square, factors_into
from .sns_states import (
    BASE,
    BASIS,
    FIRST,
    FULL,
    INVERSE,
    LEFT,
    LEVEL,
    MATRICES,
    ROWS,
    SCRATCH,
    TASK,
    VALUES,
    VECTORS,
    sns_extend,
    sns_raw,
    sns_restart,
    sns_scale,
    sns_solve_state,
    sns_trim,
    svd_wide_from,
)
from .status import NO_CONVERGENCE, OK, RESCALE, SMALL_WORK
from .tolerances import RANK_TOL
from .unowned import unowned

#: Vectors of ``n`` of :func:`sns_solve`'s own in its float work space, before the store of
#: :mod:`.sns_states`: the widened box (two), the command, the task's answer, and Opt-SNS's
#: working-set minimum and step to it.
OWN_VECTORS = 6


def sns_work(n: int) -> np.ndarray:
    """The work space of :func:`sns_solve` for ``n`` joints, uninitialised: one allocation of
    :data:`OWN_VECTORS` vectors, the store's ``vec`` and ``mat``, then its int64 ``sat`` and
    ``sizes`` (in the same bytes, as int64)."""
    return np.empty(OWN_VECTORS * n + ROWS * (VECTORS * n + MATRICES * n * n) + ROWS * (n + 2))


@jit(internal=True)
def sns_whole(
    J: np.ndarray,
    v: np.ndarray,
    q: np.ndarray,
    hasZ: bool,
    Z: np.ndarray,
    JZ: np.ndarray,
    L: np.ndarray,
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
    vec: np.ndarray,
) -> float:
    """``SNSBase._whole``: the least-squares correction ``u`` of a rank-deficient task (``J Z``
    compressed to its ``rank``, SVD ``W0, G0, s0, order0``), scaled as a whole into the box:
    ``q <- clip(q + s_k u)``; returns ``s_k`` (0: skipped, ``q`` unchanged). A tall ``J Z`` of
    certainly full column rank and undamped comes with the Cholesky factor ``L`` of ``(J Z)'
    (J Z)`` instead (``L``'s size > 0; the SVD's arrays are then not read): ``y = ((J Z)'(J
    Z))^{-1} (J Z)' r``, the same least-squares solution. Work space: ``vec[SCRATCH]`` of the
    store."""
    m, n = J.shape
    f = JZ.shape[1]
    r0 = np.empty(m)  # (m may exceed n here: not in the store)
    for i in range(m):
        acc = 0.0
        for t in range(n):
            acc += J[i, t] * q[t]
        r0[i] = v[i] - acc
    y = vec[SCRATCH, 0]
    for t in range(f):
        y[t] = 0.0
    if L.shape[0] > 0:
        for i in range(m):  # y = (J Z)' r0, then the normal equations
            c = r0[i]
            if c != 0.0:
                for t in range(f):
                    y[t] += JZ[i, t] * c
        cholesky_solve(L, y, y)
    else:
        lam2 = 0.0
        if damped:
            s_min = s0[order0[rank - 1]]
            lam2 = damping_square(s_min, damping, threshold)
        for p in range(rank):
            i = order0[p]
            si = s0[i]
            c = 0.0
            for t in range(m):
                c += G0[i, t] * r0[t]
            if damped:
                coef = damped_inverse(si, lam2) * c / si
            else:
                coef = (c / si) / si
            for t in range(f):
                y[t] += W0[i, t] * coef
    u = vec[SCRATCH, 1]
    if hasZ:
        matvec_into(Z, y, u)
    else:
        for i in range(n):
            u[i] = y[i]
    lo_w = vec[SCRATCH, 2]
    hi_w = vec[SCRATCH, 3]
    for i in range(n):
        lo_w[i] = min(lo[i] - q[i], 0.0)
        hi_w[i] = max(hi[i] - q[i], 0.0)
    scale = max_scale(u, lo_w, hi_w)
    if scale <= 0.0:
        return 0.0
    for i in range(n):
        q[i] = min(max(q[i] + scale * u[i], lo[i]), hi[i])
    return scale


@jit(opt=LEAN_OPT)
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
    work: np.ndarray,
    rotations: np.ndarray,
    shapes: np.ndarray,
) -> int:
    """One step of ``sns`` (``optimal = False``) or ``sns-optimal``: writes ``qdot`` (``n``,
    rad/s) and ``scales`` (``p``); returns the status. ``J`` (``M x n``) and ``v`` (``M``) stack
    the tasks, rows ``starts[k]:starts[k + 1]`` for task ``k``; ``work`` is the work space of
    :func:`sns_work` (``SMALL_WORK`` if smaller). The arrays handed to helpers
    or cut into views are used :func:`~.unowned.unowned`, without reference counts.

    ``rotations`` (``(p, n, n)``) and ``shapes`` (int64, ``(p, 3)``) carry the rotation of each
    task's SVD of ``J_k Z`` from step to step: task ``k``'s SVD starts from ``rotations[k]``
    when ``J_k Z`` has the shape in ``shapes[k]`` of the last one (``-1``: none, a cold start)
    and the chain of warm starts is not too long (:func:`~.jacobi_svd.warm_start`,
    :func:`~.jacobi_svd.svd_rows_from`); both are updated. Any orthogonal start gives the same SVD
    to round-off.

    ``fpar = (damping, threshold, tolerance, huge, flush)``, optionally followed by ``f[p]``: task
    ``k`` was rescaled by ``f_k`` and uses ``f_k damping``, ``f_k threshold`` (the same inverses
    as the original task's). A task whose largest ``|J|`` entry is above ``huge`` or non-zero and
    below ``flush`` must be rescaled first (:func:`hqp_compare.strategies.task_scaling.balanced`):
    the step is then ``RESCALE``, ``qdot`` and ``scales`` undefined.
    """
    J, v, lo, hi = unowned(J), unowned(v), unowned(lower), unowned(upper)
    M, n = J.shape
    p = starts.shape[0] - 1
    n_vec = ROWS * VECTORS * n
    n_mat = ROWS * MATRICES * n * n
    n_floats = OWN_VECTORS * n + n_vec + n_mat
    if work.shape[0] < n_floats + ROWS * (n + 2):
        return SMALL_WORK
    if task_maxima(J, starts, fpar[3], 0.0, fpar[4], scales):
        return RESCALE  # a huge or tiny task, to rescale as a whole first
    damping0, threshold0, tolerance = fpar[0], fpar[1], fpar[2]
    per_task = fpar.shape[0] >= 5 + p
    big = 1.0  # over the finite bounds: an unbounded joint has no size
    for i in range(n):
        if lo[i] > -math.inf:
            big = max(big, -lo[i])
        if hi[i] < math.inf:
            big = max(big, hi[i])
    tol = tolerance * big
    floats = unowned(work)
    ints = floats[n_floats : n_floats + ROWS * (n + 2)].view(np.int64)
    rows = floats[: OWN_VECTORS * n].reshape((OWN_VECTORS, n))
    lo_t = rows[0]
    hi_t = rows[1]
    q = rows[2]
    x = rows[3]
    x_eq = rows[4]
    step = rows[5]
    for i in range(n):
        lo_t[i] = lo[i] - tol
        hi_t[i] = hi[i] + tol
        q[i] = min(max(lo[i], 0.0), hi[i])  # the point of the box closest to 0
    for k in range(p):
        scales[k] = 0.0
    # the saturation states of a task (slot 0: its first state)
    start = OWN_VECTORS * n
    vec = floats[start : start + n_vec].reshape((ROWS, VECTORS, n))
    mat = floats[start + n_vec : start + n_vec + n_mat].reshape((ROWS, MATRICES, n * n))
    sat = ints[: ROWS * n].reshape((ROWS, n))
    sizes = ints[ROWS * n : ROWS * (n + 2)].reshape((ROWS, 2))
    first = np.int64(FIRST)  # slot numbers are int64 values, not literals (one specialisation)
    # (initial values computed, not literals: numba would compile every callee once more for
    # the literal types of the first loop iteration)
    hasZ = n < 0
    # orthonormal basis of range(P_{k-1}) once hasZ, in the first state's B (its B for every task)
    Z = mat[first, BASIS, :0].reshape((n, 0))
    d = n
    for k in range(p):
        fk = fpar[5 + k] if per_task else 1.0
        damping = fk * damping0
        threshold = fk * threshold0
        a0 = starts[k]
        m = starts[k + 1] - a0
        if m == 0:
            scales[k] = 1.0
            continue
        if d == 0:
            break  # no freedom left: this task and all below are skipped (scale 0)
        Jk = J[a0 : a0 + m]
        vk = v[a0 : a0 + m]
        # J Z in the store (the first state's M), unless the task has more rows than joints
        JZ = mat[first, TASK, : m * d].reshape((m, d)) if m <= n else np.empty((m, d))
        if hasZ:
            matmul_into(Jk, Z, JZ)
        else:
            for i in range(m):
                for t in range(n):
                    JZ[i, t] = Jk[i, t]
        # a tall task (a posture task in a null space) whose singular values are certainly
        # all above the rank cut and the damping threshold: its least-squares correction from
        # the normal equations, with no SVD (full column rank: nothing is left below)
        L = np.empty((0, 0))
        if m > d and certainly_full_column_rank(JZ, threshold if damping > 0.0 else 0.0,
                                                RANK_TOL):  # fmt: skip
            L = gram(JZ)
            if not cholesky_in_place(L, 0.0):
                L = np.empty((0, 0))
        if L.shape[0] > 0:  # rank d < m: the least-squares correction of sns_whole
            rank = np.int64(d)
            damped = False
            W0 = G0 = np.empty((0, 0))
            s0 = np.empty(0)
            order0 = np.empty(0, dtype=np.int64)
        else:
            warm = warm_start(shapes[k], m, d)  # the same shape at the previous step
            if m <= d:  # in the store: G0 is the first state's G
                W0 = mat[LEVEL, BASIS, : m * d].reshape((m, d))
                G0 = mat[first, LEFT, : m * m].reshape((m, m))
                s0 = vec[LEVEL, 0]
                order0 = sat[LEVEL]
                status = svd_wide_from(JZ, W0, G0, s0, order0, rotations[k], warm)
            else:
                status, W0, G0, s0, order0 = svd_rows_from(JZ, rotations[k], warm)
            if status != OK:
                shapes[k, 0] = -1  # no rotation left there: the next step starts cold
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
            scale = sns_whole(Jk, vk, q, hasZ, Z, JZ, L, W0, G0, s0, order0, rank, lo, hi,
                              damped, damping, threshold, vec)  # fmt: skip
        else:
            # the first state, from the SVD of J Z: B = Z, M = J Z, no saturation
            # (M = J Z, G0 and B = Z are there already: m <= d)
            F0 = mat[first, INVERSE, : m * d].reshape((m, d))
            factors_into(W0, s0, order0, m, damped, damping, threshold, F0)
            for i in range(n):
                vec[first, BASE, i] = q[i]
            sizes[first, 0] = 0
            sizes[first, 1] = d
            sns_solve_state(Jk, vk, hasZ, damped, damping, threshold, vec, mat, sat, sizes, first)
            # SNSBase._saturate: saturate the most critical joint until qdot(1) is in the box
            # or the task cannot go on; then the best state seen, at its (trimmed) scale
            cur, best = first, first
            best_scale = -1.0
            final, final_scale = -first - 1, 1.0  # final < 0: no state, the task is skipped
            alive = True
            for _ in range(2 * n):
                if not alive:
                    break  # rank-deficient or impossible saturation: restore the best state
                s_cur, j = sns_scale(vec, cur, lo_t, hi_t)
                if j < 0:
                    final = cur  # qdot(1) in the box: s_k = 1
                    break
                if s_cur > best_scale:
                    best = cur
                    best_scale = s_cur
                nxt = first + 1
                while nxt == cur or nxt == best:
                    nxt += 1
                value = hi[j] if vec[cur, FULL, j] > hi[j] else lo[j]
                ns = sizes[cur, 0]
                for idx in range(ns):
                    sat[nxt, idx] = sat[cur, idx]
                    vec[nxt, VALUES, idx] = vec[cur, VALUES, idx]
                sat[nxt, ns] = j
                vec[nxt, VALUES, ns] = value
                sizes[nxt, 0] = ns + 1
                if hasZ:
                    status = sns_extend(m, j, value, vec, mat, sizes, cur, nxt)
                else:
                    status = sns_restart(Jk, q, hasZ, Z, vec, mat, sat, sizes, nxt)
                if status == OK:
                    status = sns_solve_state(Jk, vk, hasZ, damped, damping, threshold, vec, mat,
                                             sat, sizes, nxt)  # fmt: skip
                if status == NO_CONVERGENCE:
                    return status
                alive = status == OK
                cur = nxt
            if final < 0 and best_scale > 0.0:
                sns_raw(vk, hasZ, best_scale, vec, mat, sat, sizes, best, x)
                trimmed = sns_trim(vec, best, x, best_scale, lo, hi)
                if trimmed > 0.0:
                    final = best
                    final_scale = trimmed
            scale = 0.0
            if final >= 0:
                scale = final_scale
                sns_raw(vk, hasZ, scale, vec, mat, sat, sizes, final, x)
                for i in range(n):
                    x[i] = min(max(x[i], lo[i]), hi[i])
            if final >= 0 and optimal:
                # OptimalSNS._refine: release the saturations with wrong-signed multipliers one
                # at a time (primal active set at the fixed scale); the working set is kept in
                # the final state's slot (slot 1 for the first state, which stays as it is)
                w = final if final != first else first + 1
                ns = sizes[final, 0]
                sizes[w, 0] = ns
                at_eq = True
                for _ in range(4 * n):
                    if not at_eq:
                        src = first
                        if ns > 0:
                            sizes[w, 0] = ns
                            status = sns_restart(Jk, q, hasZ, Z, vec, mat, sat, sizes, w)
                            if status == OK:
                                status = sns_solve_state(
                                    Jk, vk, hasZ, damped, damping, threshold, vec, mat, sat,
                                    sizes, w,
                                )  # fmt: skip
                            if status == NO_CONVERGENCE:
                                return status
                            if status != OK:
                                break  # ill-conditioned working set: keep the feasible point
                            src = w
                        # the working set's minimum (may leave the box: the step stops at it)
                        sns_raw(vk, hasZ, scale, vec, mat, sat, sizes, src, x_eq)
                        for i in range(n):
                            step[i] = x_eq[i] - x[i]
                        length, jb = sns_max_step(x, step, sat[w], ns, lo, hi)
                        if length >= 1.0:
                            for i in range(n):
                                x[i] = x_eq[i]
                            at_eq = True
                        else:
                            for i in range(n):
                                x[i] += length * step[i]
                            bound = hi[jb] if step[jb] > 0 else lo[jb]
                            x[jb] = bound
                            sat[w, ns] = jb
                            vec[w, VALUES, ns] = bound
                            ns += 1
                            continue
                    i = sns_worst_multiplier(Jk, q, hasZ, Z, JZ, x, lo, hi, vec, mat, sat, w, ns)
                    if i < 0:
                        break  # KKT holds: minimum norm at this scale
                    for idx in range(i, ns - 1):
                        sat[w, idx] = sat[w, idx + 1]
                        vec[w, VALUES, idx] = vec[w, VALUES, idx + 1]
                    ns -= 1
                    at_eq = False
                for i in range(n):
                    x[i] = min(max(x[i], lo[i]), hi[i])
            if scale > 0.0:
                for i in range(n):
                    q[i] = x[i]
        if scale <= 0.0:
            continue  # skipped: qdot_k = qdot_{k-1}, P_k = P_{k-1}
        scales[k] = scale
        if k + 1 < p and rank == d:
            d = 0  # no freedom left: the tasks below are skipped
        elif k + 1 < p:
            V = mat[SCRATCH, BASIS, : rank * d].reshape((rank, d))
            for i in range(rank):
                for t in range(d):
                    V[i, t] = W0[order0[i], t] / s0[order0[i]]
            e = d - rank
            if hasZ:
                X = mat[SCRATCH, INVERSE, : n * d].reshape((n, d))  # Z H_1 .. H_rank
                for i in range(n):
                    for t in range(d):
                        X[i, t] = Z[i, t]
                reflect_into(X, V, rank, mat[SCRATCH, LEFT, : d * rank].reshape((d, rank)),
                             vec[SCRATCH, 5])  # fmt: skip
                for i in range(n):
                    for t in range(e):
                        mat[first, BASIS, i * e + t] = X[i, rank + t]
            else:  # Z = I: the complement of V's rows itself
                C = complement_basis(V, rank)
                for i in range(n):
                    for t in range(e):
                        mat[first, BASIS, i * e + t] = C[i, t]
            Z = mat[first, BASIS, : n * e].reshape((n, e))
            hasZ = True
            d = e
    for i in range(n):
        qdot[i] = q[i]
    return OK
