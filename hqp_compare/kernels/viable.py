"""Kernels of the viable per-step box (:mod:`hqp_compare.robots.viable_box`, ``docs/limits.md``).

Velocities in the joint's unit/s; ``T`` the step [s]; per step the command changes by the
increment ``d = u_k - u_{k-1}``: ``|d| <= c = T A`` (acceleration limit ``A``) and
``|d_k - d_{k-1}| <= s = T^2 J`` (jerk limit ``J``).
"""

from __future__ import annotations

import math

import numpy as np

from .backend import jit

#: Relative widening of the acceleration and jerk bands: a round-off guard so that a state that
#: is viable in exact arithmetic is never judged in conflict (limits met to 1e-9 relative).
SLACK = 1.0 + 1e-9
#: Codes of what a joint's box gave up: nothing, the jerk set, the acceleration band (and jerk).
KEPT, JERK, ACCELERATION = 0, 1, 2
#: Bisection steps of the jerk-aware position bound (the bracket shrinks 2^-50).
BISECTIONS = 50


@jit
def brake_speed(gap: float, dt: float, limit: float) -> float:
    """Largest ``v >= 0`` with ``T sum_{m>=0} max(v - m c, 0) <= gap``, ``c = T limit``:
    ``v = B / (K + 1) + c K / 2``, ``B = gap / T``, ``K = floor((sqrt(1 + 8 B / c) - 1) / 2)``;
    0 for ``gap <= 0``, ``gap / T`` for an unlimited ``limit``, ``inf`` for an infinite gap."""
    if not gap > 0.0:
        return 0.0
    B = gap / dt
    if math.isinf(B):
        return math.inf
    c = dt * limit
    if math.isinf(c):
        return B
    K = math.floor((math.sqrt(1.0 + 8.0 * B / c) - 1.0) / 2.0)
    if K <= 0.0:
        return B
    return B / (K + 1.0) + c * K / 2.0


@jit
def braking_reach(v: float, d: float, c: float, s: float, dt: float) -> float:
    """How far [rad or m] the jerk-limited braking goes after the command ``v`` with increment
    ``d``: increments ``d_m = max(d - m s, -c)`` and commands ``u_m = u_{m-1} + d_m``
    (``u_0 = v``), ``T max_M sum_{m=1..M} u_m`` (0 when no partial sum is positive). In closed
    form: ``u_m = v + m d - s m (m + 1) / 2`` while ``d_m > -c`` (``m <= n1``), then
    ``u_{n1} - k c``."""
    n1 = max(math.ceil((d + c) / s) - 1.0, 0.0)
    b = d - s / 2.0
    disc = b * b + 2.0 * s * v
    if disc < 0.0:  # the ramp never makes the command positive, nor does the linear part
        return 0.0
    root = (b + math.sqrt(disc)) / s  # the last ramp index with u_m > 0 is floor(root)
    M = n1 if root >= n1 else max(math.floor(root), 0.0)
    P = M * v + d * M * (M + 1.0) / 2.0 - s * M * (M + 1.0) * (M + 2.0) / 6.0
    if M < n1:
        return dt * max(P, 0.0)
    w = v + n1 * d - s * n1 * (n1 + 1.0) / 2.0  # u_{n1}
    if w > 0.0:
        K = math.floor(w / c)
        P += K * w - c * K * (K + 1.0) / 2.0
    return dt * max(P, 0.0)


@jit(internal=True)
def _largest_viable(lo: float, hi: float, u: float, c: float, s: float, dt: float,
                    gap: float) -> float:  # fmt: skip
    """Largest ``v`` in ``[lo, hi]`` with ``T v + braking_reach(v, v - u) <= gap`` (the reach
    grows with ``v``), ``hi`` when ``hi`` is viable, ``-inf`` when ``lo`` is not."""
    if dt * hi + braking_reach(hi, hi - u, c, s, dt) <= gap:
        return hi
    if dt * lo + braking_reach(lo, lo - u, c, s, dt) > gap * SLACK + 1e-15:
        return -math.inf
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        if dt * mid + braking_reach(mid, mid - u, c, s, dt) <= gap:
            lo = mid
        else:
            hi = mid
    return lo


@jit
def viable_box(q: np.ndarray, u: np.ndarray, u_before: np.ndarray, lower: np.ndarray,
               upper: np.ndarray, dt: float, acceleration: np.ndarray, jerk: np.ndarray,
               q_index: np.ndarray, q_min: np.ndarray, q_max: np.ndarray, lo: np.ndarray,
               hi: np.ndarray, given: np.ndarray) -> None:  # fmt: skip
    """The box ``[lo, hi]`` and the give-up codes ``given`` (outputs, ``(nv,)``) of the step at
    ``q`` after the commands ``u_before``, ``u`` (``docs/limits.md``). Per coordinate ``j``:
    ``acceleration[j]``, ``jerk[j]`` (``inf``: none), ``q_index[j]`` its configuration index
    (``-1``: no position limit) and limits ``q_min[j]``, ``q_max[j]``."""
    for j in range(u.shape[0]):
        A, J, uj = acceleration[j], jerk[j], u[j]
        c = dt * A
        h_lo, h_hi = lower[j], upper[j]
        k = q_index[j]
        gap_hi = gap_lo = math.inf
        if k >= 0:
            gap_hi, gap_lo = q_max[j] - q[k], q[k] - q_min[j]
            h_hi = min(h_hi, brake_speed(gap_hi, dt, A))
            h_lo = max(h_lo, -brake_speed(gap_lo, dt, A))
        a_lo, a_hi = max(h_lo, uj - c * SLACK), min(h_hi, uj + c * SLACK)
        if a_lo > a_hi:
            lo[j], hi[j], given[j] = h_lo, h_hi, ACCELERATION
            continue
        lo[j], hi[j], given[j] = a_lo, a_hi, KEPT
        if math.isinf(J):
            continue
        s, d = dt * dt * J, uj - u_before[j]
        j_lo = max(a_lo, uj + max(d - s * SLACK, -dt * brake_speed(uj - lower[j], dt, J)))
        j_hi = min(a_hi, uj + min(d + s * SLACK, dt * brake_speed(upper[j] - uj, dt, J)))
        if k >= 0 and j_lo <= j_hi:  # the position limits reached with a jerk-limited braking
            top = _largest_viable(j_lo, j_hi, uj, c, s, dt, gap_hi)
            bottom = -_largest_viable(-j_hi, -j_lo, -uj, c, s, dt, gap_lo)
            j_lo, j_hi = max(j_lo, bottom), min(j_hi, top)
        if j_lo <= j_hi:
            lo[j], hi[j] = j_lo, j_hi
        else:
            given[j] = JERK
