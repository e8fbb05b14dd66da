"""Damped pseudo-inverse factors of the kernels, from a Jacobi SVD ``A = G.T @ W`` of
:mod:`.jacobi_svd`: factors ``F`` with ``A^# x = F.T @ (G @ x)`` (the singular values inverted
exactly, or with the variable damping of :func:`hqp_compare.linalg.damped_pinv`, the numpy
reference), or from an LQ factorisation where its bounds certify the SVD's decisions
(:func:`lq_inverse_factors`), and their application to a vector.
"""

from __future__ import annotations

import numpy as np

from .backend import jit
from .lq import clears, lq_rows
from .tolerances import RANK_TOL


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
def invert_rows(
    W: np.ndarray, m: int, damping: float, threshold: float, s: np.ndarray, order: np.ndarray
) -> None:
    """Turn the SVD ``A = G.T @ W`` of :func:`~.jacobi_svd.decompose_rows` into factors of the
    damped pseudo-inverse in place: ``W_i <- v_i inv_i`` with ``inv_i = s_i / (s_i^2 +
    lambda^2)`` and the variable damping ``lambda`` of :func:`hqp_compare.linalg.damped_pinv`
    (decided on the ``min(m, n)``-th singular value); with ``lambda = 0``, singular values
    under ``RANK_TOL * max(1, s_max)`` are dropped. Then ``A^# x = W[:m].T @ (G[:m, :m] @ x)``."""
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
def lq_inverse_factors(A: np.ndarray, m: int, damping: float, threshold: float, F: np.ndarray,
                       G: np.ndarray, X: np.ndarray, cols: np.ndarray) -> float:  # fmt: skip
    """Factors ``F = Q``, ``G = L^{-1}`` of ``A[:m]^# = Q' L^{-1}`` (``A = L Q``,
    :func:`~.lq.lq_rows`; work space ``X``, ``cols``) where the bounds on ``A``'s singular values
    certify what :func:`invert_rows` would decide from its SVD: ``s_min`` above the damping
    threshold (no damping: ``lambda = 0``) and above the rank cut ``RANK_TOL max(1, s_max)``
    (no singular value dropped), so that the SVD's factors would give the exact pseudo-inverse
    ``A' (A A')^{-1}``, the same up to round-off. Returns the bound ``|A|_F >= s_max``, or -1
    when not certified (``F`` and ``G`` then hold nothing of use: the SVD decides)."""
    lower, upper = lq_rows(A, m, F, G, X, cols)
    need = RANK_TOL * max(1.0, upper)
    if damping != 0.0 and threshold > need:  # damping_square is 0 from s_min >= threshold on
        need = threshold
    return upper if clears(lower, upper, need) else -1.0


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
