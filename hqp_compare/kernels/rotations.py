"""The logarithm of a rotation, ``log3``: pinocchio's algorithm (``log3_impl`` of pinocchio 4,
``pinocchio/src/spatial/log.hxx``) in its compiled build's order of operations, so the same
bits as ``pinocchio.log3`` on the same ``libm`` (tested on random, near-identity and
near-``pi`` rotations; ``docs/pitfalls.md#log3``).

The orientation tasks' errors ``log3(R_des R^T)`` take it from Python
(:mod:`hqp_compare.tasks.frame`) and the simulator's compiled step from
:func:`hqp_compare.kernels.robot_clik.evaluate_tasks`, which thus needs no call into
pinocchio per orientation and step.
"""

from __future__ import annotations

import math

import numpy as np

from .backend import jit

#: Machine epsilon of float64.
EPS = float(np.finfo(np.float64).eps)
#: pinocchio's ``TaylorSeriesExpansion<double>::precision<2>()``, ``eps^(1/3)`` (``libm``'s
#: ``pow``): below it an angle takes the series of ``theta / sin(theta)``, and a cosine
#: within it of -1 the axis of the symmetric part.
PRECISION = math.pow(EPS, 1.0 / 3.0)


@jit
def _root(x: float) -> float:
    """``sqrt(x)``, NaN for ``x < 0`` as in C (Python's ``math.sqrt`` raises there)."""
    return math.sqrt(x) if x >= 0.0 else math.nan


@jit
def log3(P: np.ndarray, out: np.ndarray) -> None:
    """Write ``log3(P)`` (the rotation vector ``theta u`` [rad], ``|theta| <= pi``) of the
    rotation matrix ``P`` (``(3, 3)``) into ``out`` (``(3,)``).

    As pinocchio: the first two columns of ``P`` are normalised, the third is their cross
    product and the first is made again from the other two (``R``); with
    ``c = (tr R - 1) / 2``, ``theta = acos(c)`` (or ``sqrt(2 (1 - c) + eps^2)`` within
    :data:`PRECISION` of the trace's ends) and ``out = theta / sin(theta) w`` with ``w`` the
    axial vector of ``(R - R^T) / 2`` (the series ``1 + |w|^2 / 6 + 3 |w|^4 / 40`` below
    :data:`PRECISION`); for ``c < -1 + PRECISION`` (``theta`` near ``pi``) the axis comes
    from the column of ``R + R^T`` with the largest ``2 R_kk - tr R + 1``. The trace is
    summed as ``(R_22 + R_11) + R_00``, the squared norms in index order, as the compiled
    pinocchio does.
    """
    x, y, z = P[0, 0], P[1, 0], P[2, 0]
    norm = math.sqrt(x * x + y * y + z * z)
    a0, a1, a2 = x / norm, y / norm, z / norm
    x, y, z = P[0, 1], P[1, 1], P[2, 1]
    norm = math.sqrt(x * x + y * y + z * z)
    b0, b1, b2 = x / norm, y / norm, z / norm
    c0, c1, c2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    a0, a1, a2 = b1 * c2 - b2 * c1, b2 * c0 - b0 * c2, b0 * c1 - b1 * c0
    # R = [[a0, b0, c0], [a1, b1, c1], [a2, b2, c2]]
    tr = (c2 + b1) + a0
    cos = (tr - 1.0) / 2.0
    if cos >= -1.0 + PRECISION:
        expansion = _root(2.0 * (1.0 - cos) + EPS * EPS)
        if tr > 3.0 - PRECISION:
            theta = expansion
        elif tr >= -1.0 + PRECISION:
            theta = math.acos(cos)
        else:
            theta = math.pi - expansion
        w0, w1, w2 = 0.5 * (b2 - c1), 0.5 * (c0 - a2), 0.5 * (a1 - b0)
        if theta >= PRECISION:
            t = theta / math.sin(theta)
        else:
            n2 = w0 * w0 + w1 * w1 + w2 * w2
            t = 1.0 + n2 / 6.0 + n2 * n2 * 3.0 / 40.0
        out[0], out[1], out[2] = t * w0, t * w1, t * w2
        return
    v0, v1, v2 = 2.0 * a0 - tr + 1.0, 2.0 * b1 - tr + 1.0, 2.0 * c2 - tr + 1.0
    if v0 >= v1:
        k = 0 if v0 >= v2 else 2
    else:
        k = 1 if v1 >= v2 else 2
    # (R_kk-based value, R[k+2, k+1], R[k+1, k+2], R[k+1, k] + R[k, k+1],
    # R[k+2, k] + R[k, k+2]) of pinocchio's compute_theta_axis<k>
    if k == 0:
        val, upper, lower, s1, s2 = v0, b2, c1, a1 + b0, a2 + c0
    elif k == 1:
        val, upper, lower, s1, s2 = v1, c0, a2, b2 + c1, b0 + a1
    else:
        val, upper, lower, s1, s2 = v2, a1, b0, c0 + a2, c1 + b2
    s = _root(val + EPS + EPS * EPS) * (1.0 if upper >= lower else -1.0)
    half = 1.0 / (2.0 * s)
    e0, e1, e2 = s / 2.0, half * s1, half * s2
    w = half * (upper - lower)
    # e is (axis[k], axis[k + 1], axis[k + 2]) cyclically; the norm sums in index order
    out[k], out[(k + 1) % 3], out[(k + 2) % 3] = e0, e1, e2
    norm = math.sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2])
    theta = 2.0 * math.atan2(norm, w)
    for r in range(3):
        out[r] = theta * (out[r] / norm)
