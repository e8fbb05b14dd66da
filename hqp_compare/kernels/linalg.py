"""Dense linear algebra of the kernels: SVDs, pseudo-inverse factors, null-space bases and small
matrix products, as plain loops.

SVDs are one-sided (Hestenes) Jacobi rotations of the rows of a matrix: on the small,
short-and-wide matrices of task-priority IK (a few rows, ``n`` columns) they take a fraction of
a microsecond per task, 5-10x less than LAPACK's ``gesdd`` called from compiled code, and
converge in one sweep on already orthogonal inputs (a posture task restricted to a null space,
orthogonalised by columns). Only dense blocks of :data:`LAPACK_MIN_ROWS` rows or more (the
posture task of the successive projection) go to LAPACK (``np.linalg.svd``), 2-3x faster there.
Singular values and subspaces agree with LAPACK's to round-off (``tests/test_kernels.py``);
rank and damping decisions use the tolerances of :mod:`.tolerances`, as the numpy reference
does.
"""

from __future__ import annotations

import math

import numpy as np

from .backend import jit
from .status import NO_CONVERGENCE, OK
from .tolerances import EPS, RANK_TOL

#: Jacobi sweeps before giving up (quadratic convergence: ~3-6 are used).
MAX_SWEEPS = 60
#: Rows from which :func:`pinv_factors` decomposes with LAPACK instead of Jacobi rotations.
LAPACK_MIN_ROWS = 10
#: Decompositions in a row that :func:`warm_start` lets start from the previous one's rotation
#: before a cold one: the rotation loses orthogonality by round-off, about ``5e-16`` a step
#: (``1e-11`` after 20,000 TALOS steps), which this bounds to ``~5e-13``.
MAX_WARM_CHAIN = 1000


@jit(internal=True)
def row_dot(W: np.ndarray, i: int, j: int) -> float:
    """``W_i . W_j`` with four partial sums (the loop is latency-bound otherwise)."""
    L = W.shape[1]
    c0 = 0.0
    c1 = 0.0
    c2 = 0.0
    c3 = 0.0
    t = 0
    while t + 4 <= L:
        c0 += W[i, t] * W[j, t]
        c1 += W[i, t + 1] * W[j, t + 1]
        c2 += W[i, t + 2] * W[j, t + 2]
        c3 += W[i, t + 3] * W[j, t + 3]
        t += 4
    while t < L:
        c0 += W[i, t] * W[j, t]
        t += 1
    return (c0 + c1) + (c2 + c3)


@jit(internal=True)
def jacobi_rows(W: np.ndarray, r: int, G: np.ndarray, g: int) -> int:
    """:func:`jacobi_rows_into` with its own work vector."""
    return jacobi_rows_into(W, r, G, g, np.empty(max(r, 1)))


@jit(internal=True)
def jacobi_rows_into(W: np.ndarray, r: int, G: np.ndarray, g: int, norm2: np.ndarray) -> int:
    """Orthogonalise rows ``0..r-1`` of ``W`` in place by one-sided Jacobi plane rotations.

    Each rotation of rows ``i, j`` is applied to rows ``i, j`` of ``G[:, :g]`` too (``g = 0``: no
    accumulation). With ``G = I`` on entry, ``A = G.T @ W`` on exit for the input ``A``, with the
    rows of ``W`` mutually orthogonal: ``A = sum_i G_i (x) W_i`` is a singular value
    decomposition with ``s_i = |W_i|``, ``u_i = G_i``, ``v_i = W_i / s_i``.

    A row whose squared norm falls under ``(eps |A|_F)^2 / 100`` is round-off (a dependent row of
    a rank-deficient ``A``): it is left alone, not rotated towards orthogonality it cannot reach.

    ``norm2`` (length >= r): work space, the squared row norms (recomputed when a row rotates).
    Returns the number of sweeps, or -1 without convergence (non-finite input).
    """
    L = W.shape[1]
    tol = EPS * max(1.0, math.sqrt(L))
    fro2 = 0.0
    for i in range(r):
        norm2[i] = row_dot(W, i, i)
        fro2 += norm2[i]
    if not fro2 < math.inf:
        return -1
    tiny = 1e-2 * EPS * EPS * fro2
    for sweep in range(MAX_SWEEPS):
        rotated = False
        for i in range(r - 1):
            for j in range(i + 1, r):
                a = norm2[i]
                b = norm2[j]
                if a <= tiny or b <= tiny:
                    continue
                c = row_dot(W, i, j)
                if c == 0.0 or abs(c) <= tol * math.sqrt(a) * math.sqrt(b):
                    continue
                rotated = True
                zeta = (b - a) / (2.0 * c)
                if abs(zeta) > 1e150:
                    tn = 0.5 / zeta
                else:
                    tn = math.copysign(1.0, zeta) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                cs = 1.0 / math.sqrt(1.0 + tn * tn)
                sn = cs * tn
                for t in range(L):
                    wi = W[i, t]
                    wj = W[j, t]
                    W[i, t] = cs * wi - sn * wj
                    W[j, t] = sn * wi + cs * wj
                for t in range(g):
                    gi = G[i, t]
                    gj = G[j, t]
                    G[i, t] = cs * gi - sn * gj
                    G[j, t] = sn * gi + cs * gj
                norm2[i] = row_dot(W, i, i)
                norm2[j] = row_dot(W, j, j)
        if not rotated:
            return sweep + 1
    return -1


@jit(internal=True)
def row_norms(W: np.ndarray, r: int, s: np.ndarray) -> None:
    """``s[i] = |W_i|`` for the first ``r`` rows."""
    L = W.shape[1]
    for i in range(r):
        acc = 0.0
        for t in range(L):
            acc += W[i, t] * W[i, t]
        s[i] = math.sqrt(acc)


@jit(internal=True)
def order_desc(s: np.ndarray, r: int, order: np.ndarray) -> None:
    """``order[:r]``: indices of ``s[:r]`` by decreasing value (stable insertion sort)."""
    for i in range(r):
        order[i] = i
    for i in range(1, r):
        key = order[i]
        j = i - 1
        while j >= 0 and s[order[j]] < s[key]:
            order[j + 1] = order[j]
            j -= 1
        order[j + 1] = key


@jit
def svd_rows(A: np.ndarray) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Jacobi SVD of ``A`` (``m x f``): ``(status, W, G, s, order)`` with ``A = G.T @ W`` and
    ``k = min(m, f)`` rows in ``W`` (``k x f``, mutually orthogonal, ``s_i = |W_i|``) and ``G``
    (``k x m``, orthonormal), ``order`` the rows by decreasing ``s``: ``u_i = G_i``,
    ``v_i = W_i / s_i``. A tall ``A`` is orthogonalised by columns (rows of ``A.T``), so that
    an ``A`` with orthonormal columns (a posture task in a null space) needs a single sweep.
    """
    m, f = A.shape
    if m <= f:
        return _finish_wide(A.copy(), np.eye(m))
    return _finish_tall(_transposed(A), np.eye(f))


def rotation_store(levels: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(rotations, records)`` for ``levels`` SVDs of at most ``n`` rows or columns carried
    from step to step (:func:`svd_rows_from`, :func:`warm_start`): ``(levels, n, n)`` rotations
    and ``(levels, 3)`` int64 records of nothing decomposed yet (every start cold)."""
    return np.empty((levels, n, n)), np.full((levels, 3), -1, dtype=np.int64)


@jit(internal=True)
def warm_start(shape: np.ndarray, m: int, f: int) -> bool:
    """Whether an SVD of an ``m x f`` matrix starts from the rotation a previous one left,
    whose record ``shape = (rows, columns, chain)`` (int64) says what it decomposed (``rows <
    0``: nothing) and after how many warm starts in a row; updates the record for this one."""
    warm = shape[0] == m and shape[1] == f and shape[2] < MAX_WARM_CHAIN
    shape[0], shape[1] = m, f
    shape[2] = shape[2] + 1 if warm else 0
    return warm


@jit
def svd_rows_from(
    A: np.ndarray, R: np.ndarray, warm: bool
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`svd_rows` of ``A``, its Jacobi rotations started, if ``warm``, from the
    orthogonal ``R[:k, :k]`` (``k = min(m, f)``) that this function left for a nearby matrix
    (the same level's previous step), else from the identity; ``R[:k, :k]`` is overwritten
    with this decomposition's rotation, the next start.

    The rotation acts on the rows of ``A`` (``m <= f``: ``W = R A``, ``A = G.T @ W`` with
    ``G = R`` after the sweeps) or on its columns (``m > f``: the rows of ``A.T``). Any
    orthogonal start gives an SVD of ``A``; a nearby one leaves the rows almost orthogonal, so
    that the sweeps that finish them are 1-3 instead of 5-8.
    """
    m, f = A.shape
    k = min(m, f)
    X = A if m <= f else _transposed(A)
    start = np.eye(k)
    if warm:
        for i in range(k):
            for t in range(k):
                start[i, t] = R[i, t]
        rotated = np.empty(X.shape)
        rotate_rows(start, k, X, rotated)
        X = rotated
    elif m <= f:
        X = A.copy()
    out = _finish_wide(X, start) if m <= f else _finish_tall(X, start)
    for i in range(k):  # the rotation the sweeps accumulated (G, or the columns' H = W / s)
        for t in range(k):
            R[i, t] = start[i, t]
    return out


@jit(internal=True)
def _transposed(A: np.ndarray) -> np.ndarray:
    """``A.T`` as a new C-ordered array."""
    m, f = A.shape
    T = np.empty((f, m))
    for i in range(m):
        for t in range(f):
            T[t, i] = A[i, t]
    return T


@jit(internal=True)
def _finish_wide(
    W: np.ndarray, G: np.ndarray
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`svd_rows` of a wide ``A`` from ``W = G A`` (``G`` orthogonal, ``m x m``): the
    Jacobi rotations of ``W``'s rows, accumulated into ``G`` (both in place), then ``s`` and
    ``order``."""
    m = W.shape[0]
    s = np.empty(m)
    order = np.empty(m, dtype=np.int64)
    status = finish_rows(W, m, G, s, order)
    return status, W, G, s, order


@jit(internal=True)
def _finish_tall(
    T: np.ndarray, H: np.ndarray
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`svd_rows` of a tall ``A`` (``m x f``) from ``T = H A.T`` (``H`` orthogonal, ``f x
    f``): ``A.T = H.T @ T``, ``T``'s rows orthogonalised in place, the rotations accumulated
    into ``H``; then ``A = T.T @ H = sum_i t_i h_i^T``, i.e. ``W_i = s_i H_i``, ``G_i = T_i /
    s_i``."""
    f, m = T.shape
    s = np.empty(f)
    order = np.empty(f, dtype=np.int64)
    status = finish_rows(T, f, H, s, order)
    W = np.empty((f, f))
    G = np.zeros((f, m))
    for i in range(f):
        for t in range(f):
            W[i, t] = s[i] * H[i, t]
        if s[i] > 0.0:
            for t in range(m):
                G[i, t] = T[i, t] / s[i]
    return status, W, G, s, order


@jit(internal=True)
def lapack_rows(
    A: np.ndarray, m: int, W: np.ndarray, G: np.ndarray, s: np.ndarray, order: np.ndarray
) -> bool:
    """What :func:`jacobi_rows` (with ``G = I``), :func:`row_norms` and :func:`order_desc` leave,
    from LAPACK's SVD ``A[:m] = U S V^T``: ``W_p = s_p v_p``, ``G_p = u_p`` (rows ``p >= min(m,
    n)`` zero), ``s`` and the identity ``order`` (decreasing already). False for non-finite
    input (LAPACK would raise)."""
    n = A.shape[1]
    for i in range(m):
        for t in range(n):
            if not abs(A[i, t]) < math.inf:
                return False
    U, sv, Vt = np.linalg.svd(A[:m], full_matrices=False)
    k = sv.shape[0]
    for p in range(m):
        order[p] = p
        s[p] = sv[p] if p < k else 0.0
        for t in range(m):
            G[p, t] = U[t, p] if p < k else 0.0
        for t in range(n):
            W[p, t] = sv[p] * Vt[p, t] if p < k else 0.0
    return True


@jit(internal=True)
def damping_square(s_min: float, damping: float, threshold: float) -> float:
    """``lambda^2`` of the variable damping of :func:`hqp_compare.linalg.damped_pinv`:
    ``(1 - (s_min / threshold)^2) damping^2`` below the threshold, else 0."""
    return (1.0 - (s_min / threshold) ** 2) * damping**2 if s_min < threshold else 0.0


@jit(internal=True)
def damped_inverse(s: float, lam2: float) -> float:
    """``s / (s^2 + lambda^2)``, 0 when both vanish."""
    denom = s * s + lam2
    return s / denom if denom > 0.0 else 0.0


@jit(internal=True)
def decompose_rows(
    A: np.ndarray, m: int, W: np.ndarray, G: np.ndarray, s: np.ndarray, order: np.ndarray
) -> int:
    """SVD of ``A[:m]`` (shape ``(m, n)``) as :func:`jacobi_rows` leaves it: ``A = G[:m, :m].T
    @ W[:m]`` with the rows of ``W`` mutually orthogonal, ``s_i = |W_i|``, ``order`` the rows
    by decreasing ``s``; by LAPACK from :data:`LAPACK_MIN_ROWS` rows. Returns the status."""
    n = A.shape[1]
    if m >= LAPACK_MIN_ROWS:
        return OK if lapack_rows(A, m, W, G, s, order) else NO_CONVERGENCE
    for i in range(m):
        for t in range(n):
            W[i, t] = A[i, t]
        for t in range(m):
            G[i, t] = 0.0
        G[i, i] = 1.0
    if m == 0:
        return OK
    return finish_rows(W, m, G, s, order)


@jit(internal=True)
def finish_rows(W: np.ndarray, m: int, G: np.ndarray, s: np.ndarray, order: np.ndarray) -> int:
    """Orthogonalise the rows ``W[:m]`` by Jacobi rotations accumulated into ``G[:m, :m]``
    (``s``, length ``>= m``, their work space), then ``s`` (the rows' norms) and ``order`` (by
    decreasing ``s``). Returns the status; the Jacobi drivers of every SVD of the kernels."""
    status = OK if jacobi_rows_into(W, m, G, m, s) >= 0 else NO_CONVERGENCE
    row_norms(W, m, s)
    order_desc(s, m, order)
    return status


@jit(internal=True)
def rotate_rows(G: np.ndarray, m: int, A: np.ndarray, W: np.ndarray) -> None:
    """``W[:m] = G[:m, :m] @ A[:m]`` (``W`` and ``A`` distinct arrays)."""
    n = A.shape[1]
    for i in range(m):
        for t in range(n):
            acc = 0.0
            for r in range(m):
                acc += G[i, r] * A[r, t]
            W[i, t] = acc


@jit(internal=True)
def redecompose_rows(
    A: np.ndarray, m: int, W: np.ndarray, G: np.ndarray, s: np.ndarray, order: np.ndarray
) -> int:
    """:func:`decompose_rows` of ``A[:m]`` (``m <= n``) started from the orthogonal ``G[:m, :m]``
    of a nearby matrix's decomposition (the previous step's): the rows of ``W = G A`` are then
    almost orthogonal, and the Jacobi rotations that finish them (accumulated into ``G``, so
    that ``A = G.T @ W`` still) take 2-4 sweeps instead of 6-8 from ``G = I``. Any orthogonal
    ``G`` gives an SVD of ``A``; a nearby one only makes it cheaper. Returns the status."""
    rotate_rows(G, m, A, W)
    return finish_rows(W, m, G, s, order)


@jit(internal=True)
def invert_rows(
    W: np.ndarray, m: int, damping: float, threshold: float, s: np.ndarray, order: np.ndarray
) -> None:
    """Turn the SVD ``A = G.T @ W`` of :func:`decompose_rows` into factors of the damped
    pseudo-inverse in place: ``W_i <- v_i inv_i`` with ``inv_i = s_i / (s_i^2 + lambda^2)`` and
    the variable damping ``lambda`` of :func:`hqp_compare.linalg.damped_pinv` (decided on the
    ``min(m, n)``-th singular value); with ``lambda = 0``, singular values under ``RANK_TOL *
    max(1, s_max)`` are dropped. Then ``A^# x = W[:m].T @ (G[:m, :m] @ x)``."""
    n = W.shape[1]
    if m == 0:
        return
    k = min(m, n)
    s_max = s[order[0]]
    s_min = s[order[k - 1]]
    lam2 = damping_square(s_min, damping, threshold)
    cut = RANK_TOL * max(1.0, s_max)
    for p in range(m):
        i = order[p]
        si = s[i]
        inv = 0.0
        if p < k:
            inv = damped_inverse(si, lam2)
            if lam2 == 0.0 and si <= cut:
                inv = 0.0
        coef = inv / si if inv != 0.0 else 0.0
        for t in range(n):
            W[i, t] *= coef


@jit(internal=True)
def factors_into(
    W: np.ndarray,
    s: np.ndarray,
    order: np.ndarray,
    k: int,
    damped: bool,
    damping: float,
    threshold: float,
    F: np.ndarray,
) -> None:
    """``F`` (``m x f``, the shape of ``W``; written here) with ``M^# x = F.T @ (G @ x)`` from
    the Jacobi SVD of ``M``: the exact inverse of the ``k = min(m, f)`` leading singular
    values, or (``damped``) the damped least-squares inverse of
    :func:`hqp_compare.linalg.damped_pinv`."""
    m, f = W.shape
    for i in range(m):
        for t in range(f):
            F[i, t] = 0.0
    lam2 = 0.0
    cut = 0.0
    if damped:
        s_min = s[order[k - 1]]
        lam2 = damping_square(s_min, damping, threshold)
        cut = RANK_TOL * max(1.0, s[order[0]])
    for p in range(k):
        i = order[p]
        si = s[i]
        if damped:
            inv = damped_inverse(si, lam2)
            if lam2 == 0.0 and si <= cut:
                inv = 0.0
        else:
            inv = 1.0 / si
        coef = inv / si if inv != 0.0 else 0.0
        for t in range(f):
            F[i, t] = W[i, t] * coef


@jit(internal=True)
def apply_factors(
    F: np.ndarray, G: np.ndarray, m: int, x: np.ndarray, out: np.ndarray, tmp: np.ndarray
) -> None:
    """``out = F[:m].T @ (G[:m, :m] @ x)`` (``tmp``: work vector of length >= m)."""
    n = F.shape[1]
    for i in range(m):
        acc = 0.0
        for t in range(m):
            acc += G[i, t] * x[t]
        tmp[i] = acc
    for t in range(n):
        out[t] = 0.0
    for i in range(m):
        c = tmp[i]
        if c != 0.0:
            for t in range(n):
                out[t] += F[i, t] * c


@jit(internal=True)
def append_basis(W: np.ndarray, m: int, s: np.ndarray, cut: float, B: np.ndarray, rb: int) -> int:
    """Append ``W_i / s_i`` for the rows ``i < m`` with ``s_i > cut`` to the basis ``B[:rb]``
    (the rows of ``W`` mutually orthogonal, and orthogonal to ``B[:rb]``, ``s_i = |W_i|``);
    returns the new number of rows."""
    n = W.shape[1]
    for i in range(m):
        if s[i] > cut:
            inv = 1.0 / s[i]
            for t in range(n):
                B[rb, t] = W[i, t] * inv
            rb += 1
    return rb


@jit
def extend_basis(
    J: np.ndarray,
    m: int,
    B: np.ndarray,
    rb: int,
    scale: float,
    P: np.ndarray,
    s: np.ndarray,
    G: np.ndarray,
    warm: bool,
) -> int:
    """Extend the orthonormal basis ``B[:rb]`` of the row space of a stack of rows to that of
    the stack and ``J[:m]``: the rows of ``J`` are projected on the complement of ``B`` twice
    (one projection leaves round-off along ``B`` that a nearly dependent row magnifies; two are
    enough), orthogonalised by Jacobi rotations (in ``P``, ``>= m`` rows) and appended where
    their singular value exceeds ``RANK_TOL * max(1, scale, s_max)`` (``scale``: the largest
    singular value of the stack met so far; ``s``: work vector, ``>= m``).

    Each row appended is projected on the complement of the rows before it once more and
    normalised: a row of small singular value ``s`` is a difference of rows ``1/s`` times
    larger, and keeps their projection's round-off along ``B`` magnified by ``1/s`` (1e-11
    for ``s = 2e-6``, enough for the priority check to see the levels below move the first).

    The rotations are accumulated in ``G[:m, :m]``: from ``G = I``, or (``warm``) from the
    orthogonal ``G`` a nearby matrix left (the previous step's), which the rows are multiplied
    by first (fewer sweeps; any orthogonal start gives the same row space).

    Returns the new number of rows, or -1 without convergence."""
    n = J.shape[1]
    for i in range(m):
        for t in range(n):
            P[i, t] = J[i, t]
    for i in range(0, m, 4):
        for _ in range(2):
            project_out_four(B, rb, P, i, min(i + 4, m))
    if warm:
        X = np.empty((m, n))
        rotate_rows(G, m, P, X)
        for i in range(m):
            for t in range(n):
                P[i, t] = X[i, t]
    else:
        for i in range(m):
            for t in range(m):
                G[i, t] = 0.0
            G[i, i] = 1.0
    if jacobi_rows_into(P, m, G, m, s) < 0:
        return -1
    s_max = scale
    for i in range(m):
        s[i] = math.sqrt(s[i])
        s_max = max(s_max, s[i])
    top = append_basis(P, m, s, RANK_TOL * max(1.0, s_max), B, rb)
    for r in range(rb, top):  # a row of small s carries the round-off of the projection
        project_out(B, r, B[r])  # along B over s: it is taken out once more, now relative
        norm = math.sqrt(row_dot(B, r, r))  # to the unit row (``B[:r]`` orthonormal)
        for t in range(n):
            B[r, t] /= norm
    return top


@jit(internal=True)
def largest_singular_square(A: np.ndarray, m: int, W: np.ndarray, norm2: np.ndarray) -> float:
    """``sigma_max(A[:m])^2``: the largest squared row norm once a copy of the rows (in ``W``,
    ``>= m`` rows) is orthogonalised by :func:`jacobi_rows_into` (``norm2``: its work vector).
    0 for ``m = 0``; -1 without convergence."""
    n = A.shape[1]
    for i in range(m):
        for t in range(n):
            W[i, t] = A[i, t]
    if jacobi_rows_into(W, m, W, np.int64(0), norm2) < 0:
        return -1.0
    best = 0.0
    for i in range(m):
        best = max(best, norm2[i])
    return best


@jit(internal=True)
def project_out(B: np.ndarray, rb: int, x: np.ndarray) -> None:
    """``x <- (I - B[:rb].T B[:rb]) x`` in place (orthonormal rows ``B``)."""
    n = B.shape[1]
    for i in range(rb):
        c = 0.0
        for t in range(n):
            c += B[i, t] * x[t]
        if c != 0.0:
            for t in range(n):
                x[t] -= B[i, t] * c


@jit(internal=True)
def project_out_four(B: np.ndarray, rb: int, X: np.ndarray, first: int, end: int) -> None:
    """:func:`project_out` of the rows ``X[first:end]`` (at most four) in place, side by side:
    each row meets the operations it meets alone, in the same order (the same bits), and the
    four sums of a basis row overlap instead of each waiting on its own last addition."""
    n = B.shape[1]
    rows = end - first
    i0 = first
    i1 = first + 1 if rows > 1 else first
    i2 = first + 2 if rows > 2 else first
    i3 = first + 3 if rows > 3 else first
    for r in range(rb):
        c0 = 0.0
        c1 = 0.0
        c2 = 0.0
        c3 = 0.0
        for t in range(n):
            b = B[r, t]
            c0 += b * X[i0, t]
            c1 += b * X[i1, t]
            c2 += b * X[i2, t]
            c3 += b * X[i3, t]
        for j in range(rows):
            c = c0 if j == 0 else (c1 if j == 1 else (c2 if j == 2 else c3))
            if c != 0.0:
                i = first + j
                for t in range(n):
                    X[i, t] -= B[r, t] * c


@jit(internal=True)
def reflect_into(X: np.ndarray, V: np.ndarray, r: int, A: np.ndarray, beta: np.ndarray) -> None:
    """``X <- X H_1 .. H_r`` in place (``X``: ``n x d``) for the Householder reflections ``H_j``
    of the QR factorisation of ``V[:r].T`` (``r`` orthonormal rows, ``d`` columns): the columns
    ``r:`` of ``X H_1 .. H_r`` are ``X C``, ``C`` an orthonormal basis of the orthogonal
    complement of ``V[:r]``. Work space: ``A`` (``d x r``, the reflections' vectors) and ``beta``
    (``r``)."""
    n, d = X.shape
    householder_vectors(V, r, A, beta)
    w = np.empty(n)
    for j in range(r):  # X <- X H_j = X - beta_j (X v_j) v_j^T
        if beta[j] == 0.0:
            continue
        # w = X v_j, every row's sum in the order t = j..d-1, with the rows innermost: the n
        # sums are independent (no chain of dependent additions), the same values to the bit
        for i in range(n):
            w[i] = 0.0
        for t in range(j, d):
            a = A[t, j]
            for i in range(n):
                w[i] += X[i, t] * a
        for i in range(n):
            dot = w[i] * beta[j]
            if dot != 0.0:
                for t in range(j, d):
                    X[i, t] -= dot * A[t, j]


@jit(internal=True)
def householder_vectors(V: np.ndarray, r: int, A: np.ndarray, beta: np.ndarray) -> None:
    """The Householder reflections ``H_j = I - beta_j a_j a_j'`` of the QR factorisation of
    ``V[:r].T`` (``r`` orthonormal rows of ``d`` columns): ``a_j`` in ``A[j:, j]`` (``A``:
    ``d x r``, its entries above the diagonal left as work), ``beta_j`` in ``beta`` (0: no
    reflection)."""
    d = V.shape[1]
    for i in range(r):
        for t in range(d):
            A[t, i] = V[i, t]
    for j in range(r):
        beta[j] = 0.0
        nrm = 0.0
        for t in range(j, d):
            nrm += A[t, j] * A[t, j]
        nrm = math.sqrt(nrm)
        if nrm == 0.0:
            continue
        alpha = -math.copysign(nrm, A[j, j])
        A[j, j] -= alpha  # v_j = x - alpha e_1, kept in A[j:, j]
        vv = 0.0
        for t in range(j, d):
            vv += A[t, j] * A[t, j]
        beta[j] = 2.0 / vv
        for c in range(j + 1, r):
            dot = 0.0
            for t in range(j, d):
                dot += A[t, j] * A[t, c]
            dot *= beta[j]
            for t in range(j, d):
                A[t, c] -= dot * A[t, j]


@jit
def complement_basis(V: np.ndarray, r: int) -> np.ndarray:
    """An orthonormal basis of the orthogonal complement of the ``r`` orthonormal rows ``V[:r]``
    (``d`` columns), as columns: ``(H_1 .. H_r)[:, r:]`` for the reflections of
    :func:`householder_vectors`, accumulated backwards on those ``d - r`` columns only (``H_j``
    touches rows ``j:``), in ``4 (d - r) sum_j (d - j)`` flops instead of the ``4 d sum_j (d -
    j)`` of :func:`reflect_complement` of the identity; the same subspace (round-off apart)."""
    d = V.shape[1]
    A = np.empty((d, r))
    beta = np.empty(r)
    householder_vectors(V, r, A, beta)
    e = d - r
    Y = np.zeros((d, e))
    for c in range(e):
        Y[r + c, c] = 1.0
    w = np.empty(e)
    for j in range(r - 1, -1, -1):  # Y <- H_j Y = Y - beta_j a_j (a_j' Y)
        if beta[j] == 0.0:
            continue
        for c in range(e):
            w[c] = 0.0
        for t in range(j, d):
            a = A[t, j]
            if a != 0.0:
                for c in range(e):
                    w[c] += a * Y[t, c]
        for c in range(e):
            w[c] *= beta[j]
        for t in range(j, d):
            a = A[t, j]
            if a != 0.0:
                for c in range(e):
                    Y[t, c] -= a * w[c]
    return Y


@jit(internal=True)
def reflect_complement(Z: np.ndarray, V: np.ndarray, r: int) -> np.ndarray:
    """``Z @ C`` (``n x (d - r)``) with ``C`` an orthonormal basis of the orthogonal complement
    of the ``r`` orthonormal rows ``V[:r]`` (``d`` columns): the Householder reflections
    ``H_1..H_r`` of the QR factorisation of ``V[:r].T`` are applied to ``Z``'s columns
    (:func:`reflect_into`), ``C = (H_1 .. H_r)[:, r:]``, in ``O(n d r)`` instead of a product
    with ``C``."""
    n, d = Z.shape
    X = Z.copy()
    reflect_into(X, V, r, np.empty((d, r)), np.empty(r))
    C = np.empty((n, d - r))
    for i in range(n):
        for c in range(d - r):
            C[i, c] = X[i, r + c]
    return C


@jit
def certainly_full_column_rank(A: np.ndarray, floor: float, rank_tol: float) -> bool:
    """Whether every singular value of ``A`` (``m x f``, ``m >= f``) is certainly above both
    ``floor`` and ``rank_tol max(1, s_1)`` (the rank test of the cascade's SVD), without an SVD:
    True when the Cholesky factorisation of ``A'A - mu I`` succeeds for ``mu = tau^2 + delta``,
    ``tau = max(floor, rank_tol max(1, |A|_F))`` (``|A|_F >= s_1``) and ``delta = 2 (m + f (f +
    1)) eps |A|_F^2``, the round-off of forming ``A'A`` and of factoring it: then ``s_f^2 =
    lambda_min(A'A) > tau^2``. False says nothing (the SVD decides then): a matrix near rank
    deficiency, or with ``s_f`` under ``~2e-7 |A|_F``, is left to it."""
    m, f = A.shape
    H = gram(A)
    fro2 = 0.0
    for i in range(f):
        fro2 += H[i, i]
    if not fro2 < math.inf:
        return False
    tau = max(floor, rank_tol * max(1.0, math.sqrt(fro2)))
    return cholesky_in_place(H, -(tau * tau + 2.0 * (m + f * (f + 1)) * EPS * fro2))


@jit(internal=True)
def cholesky_in_place(H: np.ndarray, shift: float) -> bool:
    """``H + shift I = L L'`` (``H`` symmetric, ``f x f``): ``L`` left in the lower triangle of
    ``H``; False if a pivot is not positive and finite (``H + shift I`` not numerically positive
    definite)."""
    f = H.shape[0]
    for j in range(f):
        acc = H[j, j] + shift
        for t in range(j):
            acc -= H[j, t] * H[j, t]
        if not (acc > 0.0) or not math.isfinite(acc):
            return False
        H[j, j] = math.sqrt(acc)
        for i in range(j + 1, f):
            acc = H[i, j]
            for t in range(j):
                acc -= H[i, t] * H[j, t]
            H[i, j] = acc / H[j, j]
    return True


@jit(internal=True)
def cholesky_solve(L: np.ndarray, y: np.ndarray, w: np.ndarray) -> None:
    """``w = (L L')^{-1} y`` for the factor ``L`` of :func:`cholesky_in_place` (``w`` and ``y``
    may be one array)."""
    f = L.shape[0]
    for i in range(f):
        acc = y[i]
        for t in range(i):
            acc -= L[i, t] * w[t]
        w[i] = acc / L[i, i]
    for i in range(f - 1, -1, -1):
        acc = w[i]
        for t in range(i + 1, f):
            acc -= L[t, i] * w[t]
        w[i] = acc / L[i, i]


@jit(internal=True)
def matmul_into(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> None:
    """``C = A @ B`` (``m x f``; plain loops: the matrices are small)."""
    m, k = A.shape
    f = B.shape[1]
    for i in range(m):
        for c in range(f):
            C[i, c] = 0.0
    for i in range(m):
        for t in range(k):
            a = A[i, t]
            if a != 0.0:
                for c in range(f):
                    C[i, c] += a * B[t, c]


@jit(internal=True)
def matmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A @ B`` (``m x f``, a new array)."""
    C = np.empty((A.shape[0], B.shape[1]))
    matmul_into(A, B, C)
    return C


@jit(internal=True)
def matvec_into(A: np.ndarray, x: np.ndarray, y: np.ndarray) -> None:
    """``y[:m] = A @ x`` (``A``: ``m x k``; four partial sums per row: the loop is
    latency-bound otherwise)."""
    m, k = A.shape
    for i in range(m):
        c0 = 0.0
        c1 = 0.0
        c2 = 0.0
        c3 = 0.0
        t = 0
        while t + 4 <= k:
            c0 += A[i, t] * x[t]
            c1 += A[i, t + 1] * x[t + 1]
            c2 += A[i, t + 2] * x[t + 2]
            c3 += A[i, t + 3] * x[t + 3]
            t += 4
        while t < k:
            c0 += A[i, t] * x[t]
            t += 1
        y[i] = (c0 + c1) + (c2 + c3)


@jit(internal=True)
def matvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``A @ x`` (``m``, a new array)."""
    y = np.empty(A.shape[0])
    matvec_into(A, x, y)
    return y


@jit(internal=True)
def matvec2_into(
    A: np.ndarray, x: np.ndarray, y: np.ndarray, ax: np.ndarray, ay: np.ndarray
) -> None:
    """``ax[:m] = A @ x`` and ``ay[:m] = A @ y`` in one pass over ``A`` (``m x k``)."""
    m, k = A.shape
    for i in range(m):
        c0 = 0.0
        c1 = 0.0
        d0 = 0.0
        d1 = 0.0
        t = 0
        while t + 2 <= k:
            c0 += A[i, t] * x[t]
            c1 += A[i, t + 1] * x[t + 1]
            d0 += A[i, t] * y[t]
            d1 += A[i, t + 1] * y[t + 1]
            t += 2
        if t < k:
            c0 += A[i, t] * x[t]
            d0 += A[i, t] * y[t]
        ax[i] = c0 + c1
        ay[i] = d0 + d1


@jit(internal=True)
def dot(x: np.ndarray, y: np.ndarray) -> float:
    """``x . y`` (plain loop)."""
    acc = 0.0
    for i in range(x.shape[0]):
        acc += x[i] * y[i]
    return acc


@jit(internal=True)
def tmatvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``A.T @ x`` (plain loops over the rows of ``A``)."""
    m, k = A.shape
    y = np.zeros(k)
    for i in range(m):
        xi = x[i]
        if xi != 0.0:
            for t in range(k):
                y[t] += A[i, t] * xi
    return y


@jit(internal=True)
def gram(B: np.ndarray) -> np.ndarray:
    """``B.T @ B`` (plain loops; the lower triangle mirrored)."""
    m, f = B.shape
    H = np.zeros((f, f))
    for i in range(m):
        for s in range(f):
            b = B[i, s]
            if b != 0.0:
                for t in range(s + 1):
                    H[s, t] += b * B[i, t]
    for s in range(f):
        for t in range(s):
            H[t, s] = H[s, t]
    return H
