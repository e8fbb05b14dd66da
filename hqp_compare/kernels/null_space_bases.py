"""Orthonormal bases of the kernels: a row-space basis extended level by level from rows
already decomposed (:func:`extend_basis`), projections out of it, and the Householder
reflections whose product spans a complement (:func:`complement_basis`).
"""

from __future__ import annotations

import math

import numpy as np

from .backend import jit
from .jacobi_svd import jacobi_rows_into, nonzero_span, rotate_rows, row_dot
from .lq import LQ_MIN_ROWS, clears, lq_rows
from .tolerances import RANK_TOL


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
    spans: np.ndarray,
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
    by first (fewer sweeps; any orthogonal start gives the same row space). From
    :data:`~.lq.LQ_MIN_ROWS` rows, projected rows whose LQ bounds put every singular value
    above the cut (:func:`~.lq.clears`, ``|P|_F`` standing in for ``s_max``) are appended as
    the rows of ``Q`` instead, ``s[:m] = |P|_F`` and ``G = I``
    (``docs/pitfalls.md#lq-factors``).

    ``spans`` (int64, ``(>= top, 2)``) holds each basis row's :func:`basis_spans`: read for
    ``B[:rb]``, written for the rows appended.

    Returns the new number of rows, or -1 without convergence."""
    n = J.shape[1]
    for i in range(m):
        for t in range(n):
            P[i, t] = J[i, t]
    limits = np.full(4, rb)
    for i in range(0, m, 4):
        for _ in range(2):
            project_out_each(B, P, i, min(i + 4, m), limits, spans)
    X = np.empty((m, n))
    lower, upper = 0.0, 0.0
    if m >= LQ_MIN_ROWS:
        lower, upper = lq_rows(P, m, B[rb:], np.empty((m, m)), X, np.empty(n, dtype=np.int64))
    certified = clears(lower, upper, RANK_TOL * max(1.0, scale, upper))
    if certified or not warm:  # the Jacobi rotations start from I; LQ leaves I (no rotation:
        # a warm start from it is a cold one but for the signs of zeros, made +0.0 by I)
        for i in range(m):
            for t in range(m):
                G[i, t] = 0.0
            G[i, i] = 1.0
    if certified:  # of full row rank beyond doubt: every row is appended, Q's rows the new ones
        for i in range(m):
            s[i] = upper
        top = rb + m
    else:
        if warm:
            rotate_rows(G, m, P, X)
            for i in range(m):
                for t in range(n):
                    P[i, t] = X[i, t]
        if jacobi_rows_into(P, m, G, m, s) < 0:
            return -1
        s_max = scale
        for i in range(m):
            s[i] = math.sqrt(s[i])
            s_max = max(s_max, s[i])
        top = append_basis(P, m, s, RANK_TOL * max(1.0, s_max), B, rb)
    # a row of small s carries the round-off of the projection along B over s: it is taken
    # out once more, now relative to the unit row (``B[:r]`` orthonormal): out of the rows
    # above first, four new rows side by side, then out of the new rows before it
    for i in range(rb, top, 4):
        project_out_each(B, B, i, min(i + 4, top), limits, spans)
    for r in range(rb, top):
        project_out(B, rb, r, B[r])
        norm = math.sqrt(row_dot(B, r, r))
        for t in range(n):
            B[r, t] /= norm
    basis_spans(B, rb, top, spans)
    return top


@jit(internal=True)
def basis_spans(B: np.ndarray, first: int, end: int, spans: np.ndarray) -> None:
    """``spans[r] = (start, stop)`` for the rows ``first <= r < end`` of ``B``: the row is
    ``+0.0`` outside columns ``start:stop`` (:func:`~.jacobi_svd.nonzero_span`). A basis row of
    tasks that move a few chains of a humanoid is zero on the other joints."""
    for r in range(first, end):
        spans[r, 0], spans[r, 1] = nonzero_span(B, r)


@jit(internal=True)
def project_out(B: np.ndarray, start: int, stop: int, x: np.ndarray) -> None:
    """``x <- (I - B[start:stop].T B[start:stop]) x`` in place (orthonormal rows ``B``), one
    basis row after the other."""
    n = B.shape[1]
    for i in range(start, stop):
        c = 0.0
        for t in range(n):
            c += B[i, t] * x[t]
        if c != 0.0:
            for t in range(n):
                x[t] -= B[i, t] * c


@jit(internal=True)
def project_out_each(B: np.ndarray, X: np.ndarray, first: int, end: int, limits: np.ndarray,
                     spans: np.ndarray) -> None:  # fmt: skip
    """:func:`project_out` of each row ``X[first + j]`` (``j < end - first <= 4``) out of
    ``B[:limits[j]]``, in place, the rows side by side: each row meets the operations it meets
    alone, in the same order (the same bits), and the four sums of a basis row overlap
    instead of each waiting on its own last addition. Basis row ``r`` is read on its columns
    ``spans[r, 0]:spans[r, 1]`` only (:func:`basis_spans`; its zeros add nothing to a sum and
    take nothing from a finite entry of a row; a ``-0.0`` of ``X`` there stays ``-0.0``, which
    the loop over every column could have made ``+0.0``: no sum downstream sees the
    difference)."""
    rows = end - first
    i0 = first
    i1 = first + 1 if rows > 1 else first
    i2 = first + 2 if rows > 2 else first
    i3 = first + 3 if rows > 3 else first
    top = 0
    for j in range(rows):
        top = max(top, limits[j])
    for r in range(top):
        c0 = 0.0
        c1 = 0.0
        c2 = 0.0
        c3 = 0.0
        start, stop = spans[r, 0], spans[r, 1]
        for t in range(start, stop):
            b = B[r, t]
            c0 += b * X[i0, t]
            c1 += b * X[i1, t]
            c2 += b * X[i2, t]
            c3 += b * X[i3, t]
        for j in range(rows):
            c = c0 if j == 0 else (c1 if j == 1 else (c2 if j == 2 else c3))
            if r < limits[j] and c != 0.0:
                i = first + j
                for t in range(start, stop):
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
