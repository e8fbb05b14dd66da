"""SVDs of the rows of small matrices by one-sided (Hestenes) Jacobi rotations, as plain loops.

On the small, short-and-wide matrices of task-priority IK (a few rows, ``n`` columns) they take a
fraction of a microsecond per task, 5-10x less than LAPACK's ``gesdd`` called from compiled code,
and converge in one sweep on already orthogonal inputs (a posture task restricted to a null
space, orthogonalised by columns); a decomposition can start from the rotation of the previous
step's (:func:`svd_rows_from`, :func:`warm_start`). Only dense blocks of :data:`LAPACK_MIN_ROWS`
rows or more (the posture task of the successive projection) go to LAPACK (``np.linalg.svd``),
2-3x faster there. Singular values and subspaces agree with LAPACK's to round-off
(``tests/test_kernels.py``); rank decisions use the tolerances of :mod:`.tolerances`, as the
numpy reference does.
"""

from __future__ import annotations

import math

import numpy as np

from .backend import jit
from .status import NO_CONVERGENCE, OK
from .tolerances import EPS

#: Jacobi sweeps before giving up (quadratic convergence: ~3-6 are used).
MAX_SWEEPS = 60


#: Rows from which :func:`decompose_rows` decomposes with LAPACK instead of Jacobi rotations.
LAPACK_MIN_ROWS = 10


#: Decompositions in a row that :func:`warm_start` lets start from the previous one's rotation
#: before a cold one: the rotation loses orthogonality by round-off, about ``5e-16`` a step
#: (``1e-11`` after 20,000 TALOS steps), which this bounds to ``~5e-13``.
MAX_WARM_CHAIN = 1000


@jit(internal=True)
def row_dot(W: np.ndarray, i: int, j: int) -> float:
    """``W_i . W_j`` with four partial sums (the loop is latency-bound otherwise)."""
    return row_dot_span(W, i, j, 0, W.shape[1])


@jit(internal=True)
def row_dot_span(W: np.ndarray, i: int, j: int, start: int, stop: int) -> float:
    """:func:`row_dot` where the rows are zero outside columns ``start:stop`` (``start`` a
    multiple of four, ``stop`` one too or the row's length): column ``t`` goes into the
    partial sum ``t % 4``, the columns past the last multiple of four into the first, so the
    sum is :func:`row_dot`'s to the bit (the zeros it adds change nothing)."""
    c0 = 0.0
    c1 = 0.0
    c2 = 0.0
    c3 = 0.0
    t = start
    while t + 4 <= stop:
        c0 += W[i, t] * W[j, t]
        c1 += W[i, t + 1] * W[j, t + 1]
        c2 += W[i, t + 2] * W[j, t + 2]
        c3 += W[i, t + 3] * W[j, t + 3]
        t += 4
    while t < stop:
        c0 += W[i, t] * W[j, t]
        t += 1
    return (c0 + c1) + (c2 + c3)


@jit(internal=True)
def nonzero_span(W: np.ndarray, i: int) -> tuple[int, int]:
    """``(first, stop)``: row ``W[i]`` is ``+0.0`` outside columns ``first:stop`` (``(0, 0)``
    when it is ``+0.0`` throughout). A ``-0.0`` counts as non-zero: a rotation of two zeros can
    flip its sign (``-0 - (-0) = +0``), which a Householder reflection downstream sees (its
    ``copysign``); a rotation or a projection of ``+0.0`` entries leaves ``+0.0``."""
    L = W.shape[1]
    for t in range(L):
        if W[i, t] != 0.0 or math.copysign(1.0, W[i, t]) < 0.0:
            for u in range(L - 1, t, -1):
                if W[i, u] != 0.0 or math.copysign(1.0, W[i, u]) < 0.0:
                    return t, u + 1
            return t, t + 1
    return 0, 0


@jit(internal=True)
def column_span(W: np.ndarray, r: int) -> tuple[int, int]:
    """``(start, stop)`` for :func:`row_dot_span`: the rows ``W[:r]`` are ``+0.0`` outside
    columns ``start:stop`` (:func:`nonzero_span`), ``start`` rounded down to a multiple of four
    and ``stop`` up (or the rows' length, when a column past its last multiple of four is not
    ``+0.0``)."""
    L = W.shape[1]
    first = L
    last = 0
    for i in range(r):
        a, b = nonzero_span(W, i)
        if b > 0:
            first = min(first, a)
            last = max(last, b)
    if last == 0:
        return 0, 0
    stop = (last + 3) // 4 * 4
    return (first // 4) * 4, (stop if stop <= L - L % 4 else L)


@jit(internal=True)
def rotate_column(W: np.ndarray, i: int, j: int, t: int, cs: float,
                  sn: float) -> tuple[float, float]:  # fmt: skip
    """Column ``t`` of rows ``i, j`` of ``W`` rotated in place: ``(W_it, W_jt) <- (cs W_it -
    sn W_jt, sn W_it + cs W_jt)``; returns the new pair."""
    wi, wj = W[i, t], W[j, t]
    x, y = cs * wi - sn * wj, sn * wi + cs * wj
    W[i, t], W[j, t] = x, y
    return x, y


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
    # the columns zero in every row stay zero: the sums and rotations skip them (a humanoid
    # task's Jacobian is zero on the joints outside its chains)
    start, stop = column_span(W, r)
    fro2 = 0.0
    for i in range(r):
        norm2[i] = row_dot_span(W, i, i, start, stop)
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
                c = row_dot_span(W, i, j, start, stop)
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
                # the rotated rows' squared norms summed as they are written, each sum as
                # row_dot adds it (column t into the partial sum t % 4, the columns past the
                # last multiple of four into the first): the same bits, without reading the
                # rows again
                a0 = 0.0
                a1 = 0.0
                a2 = 0.0
                a3 = 0.0
                b0 = 0.0
                b1 = 0.0
                b2 = 0.0
                b3 = 0.0
                t = start
                while t + 4 <= stop:
                    x, y = rotate_column(W, i, j, t, cs, sn)
                    a0 += x * x
                    b0 += y * y
                    x, y = rotate_column(W, i, j, t + 1, cs, sn)
                    a1 += x * x
                    b1 += y * y
                    x, y = rotate_column(W, i, j, t + 2, cs, sn)
                    a2 += x * x
                    b2 += y * y
                    x, y = rotate_column(W, i, j, t + 3, cs, sn)
                    a3 += x * x
                    b3 += y * y
                    t += 4
                while t < stop:
                    x, y = rotate_column(W, i, j, t, cs, sn)
                    a0 += x * x
                    b0 += y * y
                    t += 1
                for t in range(g):
                    gi = G[i, t]
                    gj = G[j, t]
                    G[i, t] = cs * gi - sn * gj
                    G[j, t] = sn * gi + cs * gj
                norm2[i] = (a0 + a1) + (a2 + a3)
                norm2[j] = (b0 + b1) + (b2 + b3)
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
