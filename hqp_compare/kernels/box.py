"""Joint-velocity box helpers of the kernels: the largest feasible scaling, the round-off slack
of a box, the final clip, the free joints and the bounds of ``hqp-daqp``'s rows."""

from __future__ import annotations

import math

import numpy as np

from .backend import jit
from .status import BOX_FAILED, GENERAL, OK, RESCALE
from .tolerances import BOX_ROUNDOFF


@jit
def max_scale(u: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """:func:`hqp_compare.linalg.max_feasible_scale`: largest ``beta`` in ``(0, 1]`` with
    ``lo <= beta u <= hi``, or 0."""
    h_min = math.inf
    l_max = -math.inf
    found = False
    for j in range(u.shape[0]):
        uj = u[j]
        if uj > 0.0:
            h = hi[j] / uj
            lw = lo[j] / uj
        elif uj < 0.0:
            h = lo[j] / uj
            lw = hi[j] / uj
        else:
            if lo[j] > 0.0 or hi[j] < 0.0:
                return 0.0
            continue
        found = True
        h_min = min(h_min, h)
        l_max = max(l_max, lw)
    beta_max = min(1.0, h_min) if found else 1.0
    beta_min = l_max if found else -math.inf
    if beta_max <= 0.0 or beta_max < beta_min:
        return 0.0
    return beta_max


@jit(internal=True)
def roundoff_slack(lower: np.ndarray, upper: np.ndarray) -> float:
    """:func:`hqp_compare.strategies.projection.roundoff_slack` (finite bounds only)."""
    big = 0.0
    for j in range(lower.shape[0]):
        if abs(lower[j]) < math.inf:
            big = max(big, abs(lower[j]))
        if abs(upper[j]) < math.inf:
            big = max(big, abs(upper[j]))
    return BOX_ROUNDOFF * (1.0 + big)


@jit(internal=True)
def clip_into(qdot: np.ndarray, lower: np.ndarray, upper: np.ndarray, slack: float) -> int:
    """Clip ``qdot`` into the box in place; ``BOX_FAILED`` if it moved by more than
    ``2 slack`` (a real violation), else ``OK``."""
    dev = 0.0
    for j in range(qdot.shape[0]):
        x = qdot[j]
        y = min(max(x, lower[j]), upper[j])
        dev = max(dev, abs(y - x))
        qdot[j] = y
    return OK if dev <= 2.0 * slack else BOX_FAILED


@jit
def finite_bound_scale(lower: np.ndarray, upper: np.ndarray) -> float:
    """``max |bound|`` over the finite entries of ``lower`` and ``upper`` (0 when none)."""
    big = 0.0
    for b in (lower, upper):
        for j in range(b.shape[0]):
            a = abs(b[j])
            if a < math.inf and a > big:
                big = a
    return big


@jit
def task_maxima(
    J: np.ndarray, starts: np.ndarray, huge: float, tiny: float, flush: float, out: np.ndarray
) -> bool:
    """``out[k] = max |J[starts[k]:starts[k+1]]|`` (0 for a task without rows); True when a task
    is above ``huge``, or non-zero and below ``tiny`` or ``flush`` (it needs rescaling)."""
    n = J.shape[1]
    act = False
    for k in range(starts.shape[0] - 1):
        # four running maxima (one chain of dependent comparisons is latency-bound): a maximum
        # is exact whatever the order, so the same value; NaN entries are skipped by each
        b0 = b1 = b2 = b3 = 0.0
        for r in range(starts[k], starts[k + 1]):
            j = 0
            while j + 4 <= n:
                a0, a1, a2, a3 = abs(J[r, j]), abs(J[r, j + 1]), abs(J[r, j + 2]), abs(J[r, j + 3])
                if a0 > b0:
                    b0 = a0
                if a1 > b1:
                    b1 = a1
                if a2 > b2:
                    b2 = a2
                if a3 > b3:
                    b3 = a3
                j += 4
            while j < n:
                a0 = abs(J[r, j])
                if a0 > b0:
                    b0 = a0
                j += 1
        big = b0
        for b in (b1, b2, b3):
            if b > big:
                big = b
        out[k] = big
        if big > huge or (big > 0.0 and (big < tiny or big < flush)):
            act = True
    return act


@jit(internal=True)
def free_mask(lo: np.ndarray, hi: np.ndarray, fixed_tol: float) -> np.ndarray:
    """:func:`hqp_compare.strategies.fixed_joints.free_joints` (``fixed_tol``: its
    ``FIXED_JOINT_TOL``): ``hi - lo > fixed_tol (1 + max(|lo|, |hi|))`` or infinite."""
    n = lo.shape[0]
    free = np.empty(n, dtype=np.bool_)
    for i in range(n):
        width = hi[i] - lo[i]
        scale = 1.0 + max(abs(lo[i]), abs(hi[i]))
        free[i] = width > fixed_tol * scale or width == np.inf
    return free


@jit
def stack_bounds(
    J: np.ndarray,
    v: np.ndarray,
    starts: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    fixed_tol: float,
    zero_row_tol: float,
    huge: float,
    flush: float,
    bupper: np.ndarray,
    blower: np.ndarray,
) -> int:
    """``bupper = [hi; v]``, ``blower = [lo; v]`` (shapes ``(n + M,)``) and ``OK`` if no joint
    is fixed (:func:`free_mask`), every task has rows and every row of ``J`` (``M x n``) has a
    norm above ``zero_row_tol``; else ``GENERAL`` (the bounds then undefined), or at once
    ``RESCALE`` if a task is to be rescaled first, its largest entry above ``huge`` or non-zero
    and below ``flush`` (:func:`task_maxima`); codes of :mod:`.status`."""
    n = lo.shape[0]
    if task_maxima(J, starts, huge, 0.0, flush, np.empty(starts.shape[0] - 1)):
        return RESCALE
    free = free_mask(lo, hi, fixed_tol)
    for j in range(n):
        if not free[j]:
            return GENERAL
    for j in range(n):
        bupper[j] = hi[j]
        blower[j] = lo[j]
    for i in range(v.shape[0]):
        bupper[n + i] = v[i]
        blower[n + i] = v[i]
    for k in range(starts.shape[0] - 1):
        if starts[k + 1] <= starts[k]:
            return GENERAL
    for i in range(J.shape[0]):
        norm2 = 0.0
        for j in range(J.shape[1]):
            norm2 += J[i, j] * J[i, j]
        if not norm2 > zero_row_tol * zero_row_tol:
            return GENERAL
    return OK


@jit
def clip_checked(
    x: np.ndarray, lo: np.ndarray, hi: np.ndarray, tol: float, out: np.ndarray
) -> bool:
    """``out = clip(x, lo, hi)``; True if ``x`` is finite and within
    ``tol (1 + max |finite bound|)`` of the box."""
    slack = tol * (1.0 + finite_bound_scale(lo, hi))
    ok = True
    for j in range(x.shape[0]):
        xj = x[j]
        if not (abs(xj) < math.inf) or xj < lo[j] - slack or xj > hi[j] + slack:
            ok = False
        out[j] = min(max(xj, lo[j]), hi[j])
    return ok


@jit
def fold_position_limits(
    q: np.ndarray,
    q_index: np.ndarray,
    v_index: np.ndarray,
    q_min: np.ndarray,
    q_max: np.ndarray,
    k: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
) -> None:
    """The position limits folded into the box ``[lo, hi]`` in place (``lo`` and ``hi`` hold
    the velocity bounds on entry): on each limited coordinate ``v_index[j]`` (configuration
    coordinate ``q_index[j]``), ``lo = max(lo, min((q_min - q) k, 0))`` and ``hi = min(hi,
    max((q_max - q) k, 0))`` (:class:`~hqp_compare.robots.limits.PositionLimitBox`). ``min``
    and ``max`` are numpy's ``minimum`` and ``maximum`` (the second operand on a tie, so signed
    zeros too; NaN propagated): the numpy path's bits."""
    for j in range(q_index.shape[0]):
        qj = q[q_index[j]]
        v = v_index[j]
        gap = (q_min[j] - qj) * k[j]
        gap = gap if (gap < 0.0 or gap != gap) else 0.0
        b = lo[v]
        lo[v] = b if (b > gap or b != b) else gap
        gap = (q_max[j] - qj) * k[j]
        gap = gap if (gap > 0.0 or gap != gap) else 0.0
        b = hi[v]
        hi[v] = b if (b < gap or b != b) else gap
