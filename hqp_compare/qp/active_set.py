"""Equality-constrained QP faces solved in compiled code and certified optimal: the warm starts
of the QP strategies (``hqp``: :mod:`.cascade`; ``weighted``: :func:`warm_weighted`).

A QP strategy remembers the active set of each of its QPs at the previous step, a sign per
constraint row (``+1`` at the upper bound, ``-1`` at the lower one, 0 free), and first solves the
new QP on that working set. The answer is kept only with a certificate of optimality
(:func:`box_certificate` for box rows, :func:`face_certificate` for general ones: feasibility,
complementarity with the right multiplier signs, stationarity); every QP here has a positive
definite Hessian, so a certified point is *the* optimum and the warm start changes nothing but
the round-off. Without a certificate the strategy calls its solver as before.
"""

from __future__ import annotations

import numpy as np

from ..kernels.backend import QUICK_OPT, jit
from ..kernels.box import free_mask, task_maxima
from ..kernels.jacobi_svd import svd_rows
from ..kernels.linalg import cholesky_in_place, cholesky_solve, dot, gram, matmul, matvec, tmatvec
from ..kernels.null_space_bases import complement_basis
from ..kernels.status import OK
from .certify import certify_loop
from .tolerances import ACTIVE_GUESS_TOL, CERTIFICATE_SLACK, KKT_TOL, STEP_TOL

#: Rows of ``Z`` with a norm below this are dropped from a level's constraints (solvers other
#: than daqp) and never enter an active set.
ZERO_ROW_TOL = 1e-10


@jit
def active_signs(
    Z: np.ndarray, z: np.ndarray, lb: np.ndarray, ub: np.ndarray, out: np.ndarray
) -> None:
    """The active set of an accepted answer ``z`` of a level, per joint, into ``out`` (int8,
    shape ``(n,)``): ``+1`` where ``(Z z)_i`` is within ``ACTIVE_GUESS_TOL (1 + |ub_i|)`` of
    ``ub_i``, ``-1`` likewise at ``lb_i``, 0 elsewhere and on rows of ``Z`` below
    :data:`ZERO_ROW_TOL`. Only a guess for the next step: the certificates decide."""
    for i in range(out.shape[0]):  # (loops, not internal kernels: py_func is the numpy path)
        out[i] = 0
        norm2 = 0.0
        si = 0.0
        for j in range(Z.shape[1]):
            norm2 += Z[i, j] * Z[i, j]
            si += Z[i, j] * z[j]
        if norm2 <= ZERO_ROW_TOL * ZERO_ROW_TOL:
            continue
        if ub[i] < np.inf and abs(si - ub[i]) <= ACTIVE_GUESS_TOL * (1.0 + abs(ub[i])):
            out[i] = 1
        elif lb[i] > -np.inf and abs(si - lb[i]) <= ACTIVE_GUESS_TOL * (1.0 + abs(lb[i])):
            out[i] = -1


@jit(internal=True)
def working_rows(
    C: np.ndarray, lb: np.ndarray, ub: np.ndarray, signs: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(rows, C_W, b_W)``: the rows of the working set ``signs`` and their bounds."""
    a = np.int64(0)  # not a literal: no speculative specialisation of np.empty for 0 rows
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
            for j in range(C.shape[1]):
                CW[t, j] = C[i, j]
            b[t] = ub[i] if signs[i] > 0 else lb[i]
            t += 1
    return rows, CW, b


@jit(internal=True)
def residual(A: np.ndarray, z: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``A z + c``."""
    r = matvec(A, z)
    for i in range(r.shape[0]):
        r[i] += c[i]
    return r


@jit(internal=True)
def gradient(A: np.ndarray, z: np.ndarray, c: np.ndarray, eps: float) -> np.ndarray:
    """``-(A'(A z + c) + eps z)``: minus the objective's gradient."""
    g = tmatvec(A, residual(A, z, c))
    for i in range(g.shape[0]):
        g[i] = -(g[i] + eps * z[i])
    return g


@jit(internal=True)
def svd_step(W: np.ndarray, G: np.ndarray, s: np.ndarray, r: np.ndarray, eps: float) -> np.ndarray:
    """The minimiser ``w = -sum_i v_i s_i (u_i' r) / (s_i^2 + eps)`` of ``|B w + r|^2 + eps
    |w|^2`` from the SVD ``B = G.T @ W`` of :func:`~hqp_compare.kernels.jacobi_svd.svd_rows`
    (``W_i = s_i v_i``, ``G_i = u_i``)."""
    w = np.zeros(W.shape[1])
    for i in range(s.shape[0]):
        if s[i] > 0.0:
            coef = dot(G[i], r) / (s[i] * s[i] + eps)
            for t in range(W.shape[1]):
                w[t] -= coef * W[i, t]
    return w


@jit(internal=True)
def face_step(B: np.ndarray, r: np.ndarray, eps: float) -> tuple[bool, np.ndarray]:
    """``(ok, w)``: the minimiser of ``|B w + r|^2 + eps |w|^2`` (``B``: ``(m, f)``).

    With at most ``f`` rows, from the Jacobi SVD ``B = sum_i s_i u_i v_i'``:
    ``w = -sum_i v_i s_i (u_i' r) / (s_i^2 + eps)``, stable where ``B`` is rank-deficient (the
    Hessian's eigenvalues near ``eps``); with more rows, from the Cholesky factor of
    ``B'B + eps I`` (backward stable: a small KKT residual, which is what is certified), in
    ``O(m f^2)`` instead of Jacobi sweeps over long columns. False if the SVD does not converge
    or a Cholesky pivot is not positive.
    """
    m, f = B.shape
    if m <= f:
        status, W, G, s, _ = svd_rows(B)
        if status != OK:
            return False, np.zeros(f)
        return True, svd_step(W, G, s, r, eps)
    w = np.zeros(f)
    H = gram(B)
    y = tmatvec(B, r)
    for j in range(f):
        y[j] = -y[j]
    if not cholesky_in_place(H, eps):  # H + eps I = L L', then L L' w = y
        return False, w
    cholesky_solve(H, y, w)
    return True, w


@jit(internal=True)
def stationary(
    A: np.ndarray, c: np.ndarray, g: np.ndarray, Clam: np.ndarray, lam: np.ndarray
) -> bool:
    """Stationarity of a KKT point: ``||C' lam - g||_inf <= KKT_TOL (max(1, 1 + ||q||_inf) +
    ||lam||_inf)`` with ``q = A'c``, ``g = -(P z + q)`` (:func:`gradient`) and ``Clam = C' lam``
    (shape ``(d,)``)."""
    q = tmatvec(A, c)
    scale = 1.0
    worst = 0.0
    for i in range(g.shape[0]):
        scale = max(scale, 1.0 + abs(q[i]))
        worst = max(worst, abs(Clam[i] - g[i]))
    top = 0.0
    for i in range(lam.shape[0]):
        top = max(top, abs(lam[i]))
    return worst <= KKT_TOL * (scale + top)


@jit(internal=True)
def box_certificate(
    A: np.ndarray, c: np.ndarray, eps: float, signs: np.ndarray, lb: np.ndarray, ub: np.ndarray
) -> tuple[bool, np.ndarray]:
    """The optimum ``z`` (shape ``(d,)``) of ``min 1/2 z'Pz + q'z  s.t.  lb <= z <= ub`` with
    ``P = A'A + eps I``, ``q = A'c`` on the working set ``W`` of ``signs`` (``+1``/``-1``:
    coordinate at its upper/lower bound), and whether it is certified.

    ``z`` from :func:`box_face`; the multipliers ``lam = g_W`` (0 on ``F``), ``g = -(A'(A z +
    c) + eps z)``; certified as :func:`~hqp_compare.qp.certify.certify` does with ``P`` and
    ``q`` given: feasibility and complementarity to ``CERTIFICATE_SLACK``
    (:func:`~hqp_compare.qp.certify.certify_loop`) and :func:`stationary`. False too if
    :func:`box_face` cannot solve the face.
    """
    solved, z = box_face(A, c, eps, signs, lb, ub)
    return solved and box_certified(A, c, eps, signs, lb, ub, z), z


@jit(internal=True)
def box_face(
    A: np.ndarray, c: np.ndarray, eps: float, signs: np.ndarray, lb: np.ndarray, ub: np.ndarray
) -> tuple[bool, np.ndarray]:
    """The minimiser ``z`` of the box QP of :func:`box_certificate` on the face of ``signs``:
    ``z_W`` at its bounds, ``z_F`` (the other coordinates) from :func:`face_step` on
    ``A[:, F]``; False if a bound of ``W`` is infinite or :func:`face_step` fails."""
    d = A.shape[1]
    z = np.zeros(d)
    f = np.int64(0)  # (not a literal, as in working_rows)
    for i in range(d):
        if signs[i] > 0:
            z[i] = ub[i]
        elif signs[i] < 0:
            z[i] = lb[i]
        else:
            f += 1
    for i in range(d):
        if not abs(z[i]) < np.inf:
            return False, z
    cols = np.empty(f, dtype=np.int64)
    t = 0
    for i in range(d):
        if signs[i] == 0:
            cols[t] = i
            t += 1
    if f > 0:
        AF = np.empty((A.shape[0], f))
        for i in range(A.shape[0]):
            for t in range(f):
                AF[i, t] = A[i, cols[t]]
        ok, w = face_step(AF, residual(A, z, c), eps)
        if not ok:
            return False, z
        for t in range(f):
            z[cols[t]] = w[t]
    return True, z


@jit(internal=True)
def box_multipliers(
    A: np.ndarray, c: np.ndarray, eps: float, signs: np.ndarray, z: np.ndarray
) -> np.ndarray:
    """The multipliers of the box rows at a face point ``z``: ``g_i`` on the working set of
    ``signs``, 0 elsewhere, ``g = -(A'(A z + c) + eps z)``."""
    g = gradient(A, z, c, eps)
    for i in range(g.shape[0]):
        if signs[i] == 0:
            g[i] = 0.0
    return g


@jit(internal=True)
def primal_active_set(
    A: np.ndarray,
    c: np.ndarray,
    eps: float,
    C: np.ndarray,
    general: bool,
    lb: np.ndarray,
    ub: np.ndarray,
    signs: np.ndarray,
    max_iterations: int,
) -> tuple[bool, np.ndarray]:
    """The optimum of ``min 1/2 |A z + c|^2 + eps/2 |z|^2  s.t.  lb <= C z <= ub`` by a primal
    active-set method from ``z = 0`` (feasible: ``lb <= 0 <= ub`` on every row), and whether it
    was certified within ``max_iterations`` face solves. ``general = False``: box rows
    (``C = I``, :func:`box_face`), else general rows (:func:`face_certificate`).

    The working set starts as the rows of ``signs`` already at that bound at ``z = 0``. Each
    iteration minimises on the face of the working set and moves towards that minimiser until
    a row outside the set blocks (it enters the set); at the minimiser, the row with the most
    wrong-signed multiplier leaves the set, until the point is certified as in
    :func:`box_certificate`. ``signs`` ends as the final working set. False if a face cannot
    be solved, if a point is not certified with every multiplier of the right sign (its
    failure is not the working set's), or after ``max_iterations``: the caller's solver
    decides then.
    """
    d = A.shape[1]
    m = lb.shape[0]
    z = np.zeros(d)
    Cz = np.zeros(m)
    for i in range(m):
        at_hi = ub[i] < np.inf and abs(ub[i]) <= CERTIFICATE_SLACK
        at_lo = lb[i] > -np.inf and abs(lb[i]) <= CERTIFICATE_SLACK
        if signs[i] > 0 and not at_hi or signs[i] < 0 and not at_lo:
            signs[i] = 0
    for _ in range(max_iterations):
        if general:
            certified, solved, z_eq, lam = face_certificate(A, c, eps, C, lb, ub, signs)
        else:
            solved, z_eq = box_face(A, c, eps, signs, lb, ub)
            certified = solved and box_certified(A, c, eps, signs, lb, ub, z_eq)
        if not solved:
            return False, z
        step = np.empty(d)
        for t in range(d):
            step[t] = z_eq[t] - z[t]
        Cs = matvec(C, step) if general else step
        big = 0.0
        for i in range(m):
            big = max(big, abs(Cs[i]))
        tiny = STEP_TOL * (1.0 + big)
        length = 1.0
        block = -1
        for i in range(m):
            if signs[i] != 0:
                continue
            ti = np.inf
            if Cs[i] > tiny and ub[i] < np.inf:
                ti = max(0.0, (ub[i] - Cz[i]) / Cs[i])
            elif Cs[i] < -tiny and lb[i] > -np.inf:
                ti = max(0.0, (lb[i] - Cz[i]) / Cs[i])
            if ti < length:
                length = ti
                block = i
        if block >= 0:  # a row outside the set blocks the way: it enters
            for t in range(d):
                z[t] += length * step[t]
            for i in range(m):
                Cz[i] += length * Cs[i]
            signs[block] = 1 if Cs[block] > 0 else -1
            continue
        if certified:
            return True, z_eq
        for t in range(d):
            z[t] = z_eq[t]
        for i in range(m):
            Cz[i] += Cs[i]
        if not general:  # (face_certificate gave them; a box face's, needed only now)
            lam = box_multipliers(A, c, eps, signs, z_eq)
        worst = -1
        wrong = 0.0
        for i in range(m):
            w = -lam[i] if signs[i] > 0 else (lam[i] if signs[i] < 0 else 0.0)
            if w > wrong:
                wrong = w
                worst = i
        if worst < 0:
            return False, z
        signs[worst] = 0
    return False, z


@jit(internal=True)
def box_certified(
    A: np.ndarray,
    c: np.ndarray,
    eps: float,
    signs: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    z: np.ndarray,
) -> bool:
    """Whether ``z`` is the optimum of the box QP of :func:`box_certificate` with the working
    set ``signs``: multipliers ``lam = g_W`` (0 elsewhere), ``g = -(A'(A z + c) + eps z)``,
    then :func:`~hqp_compare.qp.certify.certify_loop` and :func:`stationary`."""
    d = A.shape[1]
    g = gradient(A, z, c, eps)
    lam = np.zeros(d)
    for i in range(d):
        if signs[i] != 0:
            lam[i] = g[i]
    # C unused (has_C False); a writable array and a run-time flag, as on the solver path's
    # check: one specialisation of certify_loop
    if not certify_loop(z, lam, np.zeros((0, 0)), np.bool_(False), lb, ub):
        return False
    return stationary(A, c, g, lam, lam)


@jit(internal=True)
def face_certificate(
    A: np.ndarray,
    c: np.ndarray,
    eps: float,
    C: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    signs: np.ndarray,
) -> tuple[bool, bool, np.ndarray, np.ndarray]:
    """:func:`box_certificate` for general rows ``lb <= C z <= ub`` (``C``: ``(m, d)``), on the
    working set ``W`` of ``signs`` (one per row).

    The face ``C_W z = b_W`` (:func:`working_rows`): its rows ``K`` independent of the rows
    before them (a Gram-Schmidt pivot over ``1e-12`` of the row's norm) give ``C_K' = Q' R``
    (Gram-Schmidt, twice; ``Q``: orthonormal rows); with ``N`` an orthonormal basis of the
    face's directions (:func:`~hqp_compare.kernels.null_space_bases.complement_basis`) and
    ``z_p = Q' R'^{-1} b_K`` (the face's point orthogonal to them), ``z = z_p + N w`` with ``w`` the
    solution of ``min |A N w + r|^2 + eps |w|^2``, ``r = A z_p + c`` (:func:`face_step`);
    ``lam_K = R^{-1} Q g`` and 0 on the dependent rows (a degenerate vertex: more rows at their
    bounds than directions; the point is certified only if it meets them too). Certified as in
    :func:`box_certificate`.

    Returns ``(certified, solved, z, lam)``; ``solved`` is False (and ``z``, ``lam``
    meaningless) if :func:`face_step` fails.
    """
    d = A.shape[1]
    lam = np.zeros(lb.shape[0])
    rows, CW, bW = working_rows(C, lb, ub, signs)
    Q = np.empty((min(bW.shape[0], d), d))
    a = np.int64(0)  # the rows kept (independent of those before them)
    kept = np.empty(Q.shape[0], dtype=np.int64)
    R = np.zeros((Q.shape[0], Q.shape[0]))  # C_K = R' Q (R upper triangular)
    for j in range(bW.shape[0]):
        w = np.empty(d)
        for t in range(d):
            w[t] = CW[j, t]
        norm0 = np.sqrt(dot(w, w))
        h2 = np.zeros(a)
        for _ in range(2):
            for i in range(a):
                h = dot(Q[i], w)
                h2[i] += h
                for t in range(d):
                    w[t] -= h * Q[i, t]
        nrm = np.sqrt(dot(w, w))
        if not (nrm > 1e-12 * norm0):
            continue  # dependent on the rows kept: its multiplier is 0 (if consistent)
        if a == Q.shape[0]:
            return False, False, np.zeros(d), lam  # (unreachable: d independent rows fill d)
        for i in range(a):
            R[i, a] = h2[i]
        R[a, a] = nrm
        for t in range(d):
            Q[a, t] = w[t] / nrm
        kept[a] = j
        a += 1
    u = np.empty(a)  # R' u = b_K (forward substitution)
    for j in range(a):
        acc = bW[kept[j]]
        for i in range(j):
            acc -= R[i, j] * u[i]
        u[j] = acc / R[j, j]
    z = tmatvec(Q[:a], u)  # z_p
    if a < d:
        N = complement_basis(Q, a)
        ok, w = face_step(matmul(A, N), residual(A, z, c), eps)
        if not ok:
            return False, False, z, lam
        Nw = matvec(N, w)
        for t in range(d):
            z[t] += Nw[t]
    g = gradient(A, z, c, eps)
    h = matvec(Q[:a], g)  # R lam_K = Q g (back substitution)
    lam_w = np.zeros(a)
    for j in range(a - 1, -1, -1):
        acc = h[j]
        for i in range(j + 1, a):
            acc -= R[j, i] * lam_w[i]
        lam_w[j] = acc / R[j, j]
    for t in range(a):
        lam[rows[kept[t]]] = lam_w[t]
    if not certify_loop(z, lam, C, np.bool_(True), lb, ub):  # (a run-time flag, as above)
        return False, True, z, lam
    return stationary(A, c, g, tmatvec(C, lam), lam), True, z, lam


@jit(opt=QUICK_OPT)
def warm_weighted(
    J: np.ndarray,
    v: np.ndarray,
    starts: np.ndarray,
    sw: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    fixed_tol: float,
    rho: float,
    huge: float,
    tiny: float,
    signs: np.ndarray,
    x_out: np.ndarray,
) -> bool:
    """The QP of ``weighted`` on the working set ``signs`` (int8, one per joint): with
    ``Jw = diag(sw) J``, ``vw = sw * v`` and ``c = 1 / max(max_i (Jw'Jw)_ii, 1e-300)``,
    ``min 1/2 z'(c Jw'Jw + rho I) z - c vw'Jw z  s.t.  lo <= z <= hi``, i.e. ``A = sqrt(c) Jw``,
    ``c_vec = -sqrt(c) vw``, ``eps = rho`` in :func:`box_certificate`, then, if that working
    set is not certified, :func:`primal_active_set` from ``z = 0``. True with ``clip(z, lo,
    hi)`` in ``x_out`` if certified (``signs`` then holds its working set); False at once,
    nothing written, if a joint is fixed (:func:`free_mask`) or a task of the rows ``starts``
    is to be rescaled first, its largest entry above ``huge`` or non-zero and below ``tiny``
    (:func:`~hqp_compare.kernels.box.task_maxima`; ``weighted`` rescales it, then solves the
    QP on the solver path)."""
    M, n = J.shape
    free = free_mask(lo, hi, fixed_tol)
    for i in range(n):
        if not free[i]:
            return False
    if task_maxima(J, starts, huge, tiny, 0.0, np.empty(starts.shape[0] - 1)):
        return False
    A = np.empty((M, n))
    cv = np.empty(M)
    for i in range(M):
        for j in range(n):
            A[i, j] = sw[i] * J[i, j]
        cv[i] = -sw[i] * v[i]
    top = 0.0
    for j in range(n):
        acc = 0.0
        for i in range(M):
            acc += A[i, j] * A[i, j]
        top = max(top, acc)
    root = np.sqrt(1.0 / max(top, 1e-300))
    for i in range(M):
        cv[i] *= root
        for j in range(n):
            A[i, j] *= root
    ok, z = box_certificate(A, cv, rho, signs, lo, hi)
    if not ok:  # another active set than the previous step's: iterate from z = 0
        box = np.bool_(False)  # not a literal: hqp's specialisation of the iterations
        ok, z = primal_active_set(A, cv, rho, np.zeros((0, 0)), box, lo, hi, signs, 4 * n)
    if ok:
        for i in range(n):
            x_out[i] = min(max(z[i], lo[i]), hi[i])
    return ok
