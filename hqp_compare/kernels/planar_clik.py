"""The planar arm's kinematics, the one implementation: link vectors, the position of a link's
end and its Jacobian (used by :class:`~hqp_compare.robots.PlanarArm` and by the simulator's
compiled step), and the compiled CLIK step itself (task evaluation and per-step bookkeeping).

With ``phi_i = q_1 + ... + q_i``: link vectors ``(lc_i, ls_i) = l_i (cos phi_i, sin phi_i)``;
the end of link ``L`` is ``p_L = sum_{i <= L} (lc_i, ls_i)`` and column ``j`` of its Jacobian
``sum_{j <= i <= L} (-ls_i, lc_i)`` (zero for ``j > L``).
"""

from __future__ import annotations

import math

import numpy as np

from .backend import jit

#: Task kinds (``ipar[4 : 4 + p]``) of :func:`clik_step`.
POSITION, ORIENTATION, POSTURE = 0, 1, 2


@jit
def link_vectors(q: np.ndarray, ell: np.ndarray, lc: np.ndarray, ls: np.ndarray) -> None:
    """``lc, ls`` (out, ``(n,)``): the link vectors of an arm of lengths ``ell`` at ``q``."""
    phi = 0.0
    for j in range(ell.size):
        phi += q[j]
        lc[j] = ell[j] * math.cos(phi)
        ls[j] = ell[j] * math.sin(phi)


@jit
def link_end(lc: np.ndarray, ls: np.ndarray, L: int, out: np.ndarray) -> None:
    """``out`` (``(2,)``): the position of the end of link ``L`` (1-based)."""
    x = 0.0
    y = 0.0
    for j in range(L):
        x += lc[j]
        y += ls[j]
    out[0] = x
    out[1] = y


@jit
def link_end_jacobian(lc: np.ndarray, ls: np.ndarray, L: int, J: np.ndarray, a: int) -> None:
    """Rows ``a, a + 1`` of ``J`` (``(M, n)``): the Jacobian of the end of link ``L``."""
    sx = 0.0
    sy = 0.0
    for j in range(lc.size - 1, -1, -1):
        if j < L:
            sx += ls[j]
            sy += lc[j]
            J[a, j] = -sx
            J[a + 1, j] = sy
        else:
            J[a, j] = 0.0
            J[a + 1, j] = 0.0


@jit
def clik_step(
    i: int,
    H: np.ndarray,
    Jprev: np.ndarray,
    Jnew: np.ndarray,
    u: np.ndarray,
    fpar: np.ndarray,
    ipar: np.ndarray,
) -> int:
    """Bookkeeping of step ``i - 1`` and task evaluation of step ``i`` of the CLIK simulator.

    ``H`` is the run's history, one row per sample: columns ``q`` (``n``), ``qdot`` (``n``), the
    stacked errors ``e`` (``M``), the task velocities ``v`` (``M``) and ``J qdot`` (``M``). For
    ``i > 0``, ``u`` is the command of step ``i - 1``: returns 0 (nothing written) if it is not
    finite; else stores it, ``J_{i-1} u`` (``Jprev``) and ``q_i = q_{i-1} + T u``. Then evaluates
    every task at ``q_i``, ``t_i = i T``: ``Jnew``, ``e`` and (``i < N``) ``v = sigma_dot_des +
    gain e``. Returns 1.

    ``ipar = (n, p, M, N, kinds[p], links[p], starts[p + 1])``; ``fpar = (T, lengths[n],
    targets[M], target_velocities[M], gains[p])``.
    """
    n, p, M, N = ipar[0], ipar[1], ipar[2], ipar[3]
    kinds = ipar[4 : 4 + p]
    links = ipar[4 + p : 4 + 2 * p]
    starts = ipar[4 + 2 * p : 5 + 3 * p]
    dt = fpar[0]
    ell = fpar[1 : 1 + n]
    target = fpar[1 + n : 1 + n + M]
    rate = fpar[1 + n + M : 1 + n + 2 * M]
    gains = fpar[1 + n + 2 * M : 1 + n + 2 * M + p]
    cq, cu, ce, cv, cj = 0, n, 2 * n, 2 * n + M, 2 * n + 2 * M
    if i > 0:
        for j in range(n):
            if not (abs(u[j]) < math.inf):
                return 0
        for j in range(n):
            H[i - 1, cu + j] = u[j]
            H[i, cq + j] = H[i - 1, cq + j] + dt * u[j]
        for r in range(M):
            acc = 0.0
            for j in range(n):
                acc += Jprev[r, j] * u[j]
            H[i - 1, cj + r] = acc
    t = i * dt
    lc = np.empty(n)
    ls = np.empty(n)
    link_vectors(H[i, cq : cq + n], ell, lc, ls)
    xy = np.empty(2)
    for k in range(p):
        a = starts[k]
        m = starts[k + 1] - a
        L = links[k]
        kind = kinds[k]
        if kind == POSITION:
            link_end(lc, ls, L, xy)
            link_end_jacobian(lc, ls, L, Jnew, a)
            H[i, ce + a] = (target[a] + rate[a] * t) - xy[0]
            H[i, ce + a + 1] = (target[a + 1] + rate[a + 1] * t) - xy[1]
        elif kind == ORIENTATION:
            ang = 0.0
            for j in range(L):
                ang += H[i, cq + j]
                Jnew[a, j] = 1.0
            for j in range(L, n):
                Jnew[a, j] = 0.0
            raw = (target[a] + rate[a] * t) - ang
            H[i, ce + a] = raw - 2 * np.pi * np.rint(raw / (2 * np.pi))
        else:
            for r in range(m):
                for j in range(n):
                    Jnew[a + r, j] = 0.0
                Jnew[a + r, r] = 1.0
                H[i, ce + a + r] = (target[a + r] + rate[a + r] * t) - H[i, cq + r]
        if i < N:
            g = gains[k]
            for r in range(m):
                H[i, cv + a + r] = rate[a + r] + g * H[i, ce + a + r]
    return 1
