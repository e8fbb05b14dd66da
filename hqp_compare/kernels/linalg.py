"""Small dense products, Cholesky factorisations, a least-squares solve by an LQ factorisation
and a full-column-rank certificate without an SVD, as plain loops (the numpy path runs the same
source). The SVDs of the kernels are in :mod:`.jacobi_svd`, their pseudo-inverse factors in
:mod:`.pseudo_inverse`, their bases in :mod:`.null_space_bases`.
"""

from __future__ import annotations

import math

import numpy as np

from .backend import jit
from .tolerances import EPS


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
    solve_transposed_lower(L, f, w, w)


@jit(internal=True)
def solve_transposed_lower(L: np.ndarray, f: int, b: np.ndarray, w: np.ndarray) -> None:
    """``w = L'^{-1} b`` by back substitution, ``L`` the lower triangle of ``L[:f, :f]`` (``w``
    and ``b`` may be one array)."""
    for i in range(f - 1, -1, -1):
        acc = b[i]
        for t in range(i + 1, f):
            acc -= L[t, i] * w[t]
        w[i] = acc / L[i, i]


@jit(internal=True)
def reflect_row(X: np.ndarray, k: int, rows: int, cols: int) -> tuple[float, float]:
    """The Householder reflection ``H = I - beta v v'`` of row ``k`` of ``X[:rows, :cols]``
    onto its diagonal entry (``v = X[k, k:cols] - alpha e_1``, ``alpha = -sign(X[k, k])
    |X[k, k:cols]|``), applied to the rows ``k+1..rows-1`` on columns ``k..cols-1``; ``v`` is
    left in ``X[k, k:cols]``. Returns ``(alpha, beta)``; ``beta = 0`` and nothing applied or
    written when that part of the row is zero, not finite or too large for ``v'v``."""
    norm2 = 0.0
    for t in range(k, cols):
        norm2 += X[k, t] * X[k, t]
    norm = math.sqrt(norm2)
    if not (norm > 0.0) or not math.isfinite(norm):
        return 0.0, 0.0
    x0 = X[k, k]
    alpha = -math.copysign(norm, x0)
    beta = 1.0 / (norm * (norm + abs(x0)))  # 2 / (v'v)
    if not beta > 0.0:  # v'v overflows (a row norm near 1e154)
        return 0.0, 0.0
    X[k, k] = x0 - alpha
    for i in range(k + 1, rows):
        acc = 0.0
        for t in range(k, cols):
            acc += X[i, t] * X[k, t]
        c = beta * acc
        if c != 0.0:
            for t in range(k, cols):
                X[i, t] -= c * X[k, t]
    return alpha, beta


@jit(internal=True)
def rows_least_squares(A: np.ndarray, y: np.ndarray, w: np.ndarray, tol: float) -> bool:
    """``w = argmin |A' w - y|`` for a wide ``A`` (``r x L``, ``r <= L``) of full row rank, by the
    Householder LQ factorisation ``A = [Lo 0] U`` (``U = H_r .. H_1`` orthogonal, ``Lo``
    lower-triangular ``r x r``): ``Lo' w = (U y)[:r]``. ``A`` and ``y`` are overwritten (``Lo`` in
    ``A``'s lower triangle, ``U y`` in ``y``). False, ``w`` unwritten, if some ``|Lo_ii|`` is not
    above ``tol max_i |Lo_ii|`` (``s_min(A) <= min |Lo_ii|``: nearly rank-deficient, or not
    finite): the minimum-norm solution is then the SVD's to give."""
    r, L = A.shape
    big = 0.0
    for k in range(r):
        alpha, beta = reflect_row(A, k, r, L)
        if beta == 0.0:
            return False
        acc = 0.0
        for t in range(k, L):
            acc += y[t] * A[k, t]
        c = beta * acc
        for t in range(k, L):
            y[t] -= c * A[k, t]
        A[k, k] = alpha
        big = max(big, abs(alpha))
    for k in range(r):
        if not abs(A[k, k]) > tol * big:
            return False
    solve_transposed_lower(A, r, y, w)  # Lo' w = (U y)[:r]
    return True


@jit(internal=True)
def rows_least_squares_error(A: np.ndarray, T: np.ndarray, y: np.ndarray, w: np.ndarray,
                             col: np.ndarray) -> float:  # fmt: skip
    """A bound on the error of ``w`` from :func:`rows_least_squares` (``A``, ``r x L``, and ``y``
    as they were; ``T``: the ``A`` it left, ``Lo`` in its lower triangle), the perturbation
    bound of least squares with a backward-stable solve, generously weighted:
    ``|dw| <= 100 (r + L) eps kappa (|w| + kappa |A' w - y| / |A|_F)``, ``kappa =
    |Lo|_F |Lo^-1|_F >= cond(A)`` (``|A|_F = |Lo|_F``: ``U`` is orthogonal). ``col`` (``>= r``):
    work space, the columns of ``Lo^-1`` in turn."""
    r, L = A.shape
    lo2 = 0.0
    for i in range(r):
        for j in range(i + 1):
            lo2 += T[i, j] * T[i, j]
    inv2 = 0.0
    for j in range(r):  # column j of Lo^-1: forward substitution on e_j
        for i in range(j, r):
            acc = 1.0 if i == j else 0.0
            for k in range(j, i):
                acc -= T[i, k] * col[k]
            col[i] = acc / T[i, i]
            inv2 += col[i] * col[i]
    res2 = 0.0
    for t in range(L):
        acc = -y[t]
        for i in range(r):
            acc += A[i, t] * w[i]
        res2 += acc * acc
    w2 = 0.0
    for i in range(r):
        w2 += w[i] * w[i]
    kappa = math.sqrt(lo2 * inv2)
    return 100.0 * (r + L) * EPS * kappa * (math.sqrt(w2) + kappa * math.sqrt(res2 / lo2))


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
