"""Small dense linear-algebra helpers shared by the strategies (the numpy reference path).

Pseudo-inverses are damped near singularities with the variable damping of Nakamura and
Chiaverini: with ``s_min`` the smallest singular value of ``J`` and ``eps`` a threshold,

    lambda^2 = (1 - (s_min / eps)^2) * damping^2   if s_min < eps, else 0,
    J^# = V diag(s_i / (s_i^2 + lambda^2)) U^T,

so away from singularities ``J^#`` is the exact Moore-Penrose pseudo-inverse.
Null-space projectors are exact orthogonal projectors (rank decided by ``RANK_TOL``), so that a
velocity projected in the null space of ``J`` never moves the task of ``J`` to first order.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from .kernels.tolerances import RANK_TOL


@functools.cache
def lapack() -> Any:
    """scipy's LAPACK wrappers (``scipy.linalg.lapack``), imported on first use: importing scipy
    costs about 0.3 s, which ``import hqp_compare`` does not pay."""
    from scipy.linalg import lapack as routines

    return routines


#: Default maximal damping factor ``damping`` of the damped least-squares inverse.
DEFAULT_DAMPING = 1e-2
#: Default singular-value threshold ``eps`` below which damping starts.
DEFAULT_THRESHOLD = 1e-2


def svd(A: np.ndarray, full_matrices: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``U, s, Vt`` of ``A`` like ``np.linalg.svd``, through LAPACK's gesdd directly (several
    microseconds cheaper per call on small matrices); ``np.linalg.svd`` for empty matrices
    and when gesdd fails (it then raises ``LinAlgError`` on non-finite input)."""
    if A.size:
        U, s, Vt, info = lapack().dgesdd(A, compute_uv=1, full_matrices=int(full_matrices))
        if info == 0:
            return U, s, Vt
    return np.linalg.svd(A, full_matrices=full_matrices)


def damped_pinv(
    J: np.ndarray, damping: float = DEFAULT_DAMPING, threshold: float = DEFAULT_THRESHOLD
) -> np.ndarray:
    """Damped least-squares pseudo-inverse ``J^#`` of an ``(m, n)`` matrix, shape ``(n, m)``."""
    U, s, Vt = svd(J)
    s_min = s[-1] if s.size else 0.0
    lam2 = (1.0 - (s_min / threshold) ** 2) * damping**2 if s_min < threshold else 0.0
    denom = s**2 + lam2
    inv = np.divide(s, denom, out=np.zeros_like(s), where=denom > 0)
    if lam2 == 0.0:
        inv[s <= RANK_TOL * max(1.0, s[0] if s.size else 0.0)] = 0.0
    return (Vt.T * inv) @ U.T


def row_space_basis(A: np.ndarray) -> np.ndarray:
    """Orthonormal basis of the row space of ``A`` (shape ``(m, n)``), shape ``(r, n)``."""
    if A.shape[0] == 0:
        return np.zeros((0, A.shape[1]))
    _, s, Vt = svd(A)
    rank = int(np.count_nonzero(s > RANK_TOL * max(1.0, s[0])))
    return Vt[:rank]


def null_space_basis(A: np.ndarray) -> np.ndarray:
    """Orthonormal basis ``Z`` of the null space of ``A`` (shape ``(m, n)``), shape
    ``(n, n - r)``."""
    n = A.shape[1]
    if A.shape[0] == 0:
        return np.eye(n)
    _, s, Vt = svd(A, full_matrices=True)
    rank = int(np.count_nonzero(s > RANK_TOL * max(1.0, s[0])))
    return Vt[rank:].T


def null_projector(A: np.ndarray) -> np.ndarray:
    """Orthogonal projector ``I - A^+ A`` onto the null space of ``A``, shape ``(n, n)``."""
    R = row_space_basis(A)
    return np.eye(A.shape[1]) - R.T @ R


def max_feasible_scale(u: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    """Largest ``beta`` in ``(0, 1]`` with ``lower <= beta * u <= upper``, or 0 if there is none.

    Closed form per joint: ``beta <= upper_j / u_j`` and ``beta >= lower_j / u_j`` for
    ``u_j > 0`` (bounds swapped for ``u_j < 0``); a joint with ``u_j = 0`` constrains nothing
    when ``lower_j <= 0 <= upper_j`` and makes the set empty otherwise.
    """
    pos = u > 0
    neg = u < 0
    zero = ~(pos | neg)
    if np.any(zero & ((lower > 0) | (upper < 0))):
        return 0.0
    hi = np.concatenate((upper[pos] / u[pos], lower[neg] / u[neg]))
    lo = np.concatenate((lower[pos] / u[pos], upper[neg] / u[neg]))
    beta_max = min(1.0, float(hi.min())) if hi.size else 1.0
    beta_min = float(lo.max()) if lo.size else -np.inf
    if beta_max <= 0.0 or beta_max < beta_min:
        return 0.0
    return beta_max
