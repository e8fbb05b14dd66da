"""Householder LQ factorisation of a block of rows on its non-zero columns, ``A = L Q``, with
``L^{-1}`` and bounds on ``A``'s extreme singular values: a cheaper factorisation than a Jacobi
SVD wherever the bounds certify that the SVD's decisions (rank, damping) are those of a
well-conditioned block of full row rank (``docs/pitfalls.md#lq-factors``).
"""

from __future__ import annotations

import math

import numpy as np

from .backend import jit
from .linalg import reflect_row
from .tolerances import LQ_MARGIN, LQ_MAX_COND

#: Fewest rows of a block whose LQ factors may stand in for its SVD (pseudo-inverse, basis):
#: on fewer, a warm Jacobi SVD's 2-3 sweeps are as cheap (the paper case's 1-3-row tasks: no
#: step faster), and the results of such blocks keep the SVD's bits.
LQ_MIN_ROWS = 6


@jit(internal=True)
def lq_rows(A: np.ndarray, m: int, Q: np.ndarray, Linv: np.ndarray, X: np.ndarray,
            cols: np.ndarray) -> tuple[float, float]:  # fmt: skip
    """``A[:m] = L Q[:m]`` (``A``, ``Q``: ``>= m x n``) with ``Q``'s rows orthonormal and ``L``
    lower-triangular ``m x m``, by Householder reflections of the ``c`` columns where a row of
    ``A[:m]`` is not zero (``Q`` is zero on the others, as ``A``); writes ``Q[:m]`` and
    ``Linv[:m, :m] = L^{-1}`` (zero above the diagonal).

    Returns ``(lower, upper)``: ``lower = 1 / |L^{-1}|_F <= s_min(A)`` and ``upper = |L|_F =
    |A|_F >= s_max(A)`` (round-off apart), or ``(0, upper)`` when the rows are not of full rank
    (fewer non-zero columns than rows, a zero pivot) or not finite. Work space: ``X`` (``>= m x
    n``, the reflections' vectors above the diagonal, ``L`` on and below it) and ``cols``
    (int64, ``>= n``). About ``4 m^2 c - 4 m^3 / 3`` flops against the ``5-8 m^2 c`` per sweep
    of a Jacobi SVD."""
    n = A.shape[1]
    c = 0
    for t in range(n):
        for i in range(m):
            if A[i, t] != 0.0:
                cols[c] = t
                c += 1
                break
    upper2 = 0.0
    for i in range(m):
        for j in range(c):
            x = A[i, cols[j]]
            X[i, j] = x
            upper2 += x * x
    upper = math.sqrt(upper2)
    if c < m or not math.isfinite(upper):
        return 0.0, upper
    beta = np.empty(m)
    head = np.empty(m)  # the first entry of each reflection's vector
    for k in range(m):  # reflect row k's columns k..c-1 onto its diagonal entry
        alpha, b = reflect_row(X, k, m, c)
        if b == 0.0:
            return 0.0, upper
        beta[k] = b
        head[k] = X[k, k]  # v's first entry, the rest of v kept in row k
        X[k, k] = alpha  # L's diagonal
    # Q = [I 0] H_{m-1} .. H_0, the reflections applied last to first; rows i < k are still
    # e_i when H_k comes (it acts on columns k..c-1 only)
    E = np.zeros((m, c))
    for i in range(m):
        E[i, i] = 1.0
    for k in range(m - 1, -1, -1):
        v0 = head[k]
        for i in range(k, m):
            acc = E[i, k] * v0
            for j in range(k + 1, c):
                acc += E[i, j] * X[k, j]
            d = beta[k] * acc
            if d != 0.0:
                E[i, k] -= d * v0
                for j in range(k + 1, c):
                    E[i, j] -= d * X[k, j]
    for i in range(m):
        for t in range(n):
            Q[i, t] = 0.0
        for j in range(c):
            Q[i, cols[j]] = E[i, j]
    # L^{-1} by forward substitution, column by column
    inv2 = 0.0
    for j in range(m):
        for i in range(j):
            Linv[i, j] = 0.0
        Linv[j, j] = 1.0 / X[j, j]
        for i in range(j + 1, m):
            acc = 0.0
            for t in range(j, i):
                acc += X[i, t] * Linv[t, j]
            Linv[i, j] = -acc / X[i, i]
        for i in range(j, m):
            inv2 += Linv[i, j] * Linv[i, j]
    if not (inv2 > 0.0 and math.isfinite(inv2)):
        return 0.0, upper
    return 1.0 / math.sqrt(inv2), upper


@jit(internal=True)
def clears(lower: float, upper: float, cut: float) -> bool:
    """Whether the bounds ``lower <= s_min <= s_max <= upper`` of :func:`lq_rows` put every
    singular value above ``cut`` beyond their round-off: ``lower`` clears it by the relative
    ``LQ_MARGIN``, and ``upper / lower < LQ_MAX_COND``."""
    return lower > cut * (1.0 + LQ_MARGIN) and upper < LQ_MAX_COND * lower
