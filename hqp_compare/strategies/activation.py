"""Inequality rows for the projection strategies: activated as equalities at their level.

The projection strategies (``unconstrained``, ``clip``, ``uniform``, ``alpha``, ``sns``,
``sns-optimal``) solve equality stacks only. A step with inequality rows ``lo_j <= C_j qdot <=
hi_j`` (the velocity dampers of :mod:`hqp_compare.tasks.inequality`: ``lo_j = gain (s_lo -
s)``) is solved by the usual remedy, activation: an *active* row becomes the equality ``C_j
qdot = lo_j`` (or ``= hi_j``, the side it would break) appended to its level's equality rows.
Which rows are active is found by trial, at most ``R + 1`` solves for ``R`` rows::

    A_0 = {}; qdot_i = solve(equalities + A_i)
    A_{i+1} = A_i + { j candidate, not in A_i : C_j qdot_i < lo_j - tol  or  > hi_j + tol }

until no row is added (``tol = 1e-9 (1 + |side|)``). A row is a *candidate* when it is violated
or within the activation buffer ``b`` [task units / s] of its damper side: ``lo_j > -b`` or
``hi_j < b``, i.e. within ``b / gain`` task units of its bound (the damper side is ``-gain``
times the distance). The default ``b = inf`` makes every row a candidate: each row whose damper
the command breaks is activated, what its guarantee (no crossing in continuous time) needs; a
finite ``b`` leaves rows farther than ``b / gain`` free however fast the command approaches
them. Rows never leave ``A`` within a step; each step starts from ``A_0 = {}``.

Known failure: activation switches a row on and off between steps near its bound, so the
command jumps (chattering), measured by the smoothness metrics. A row weight cannot smooth
it, since ``(h J)^+ (h v) = J^+ v`` for any ``h > 0``; a continuous method needs a continuous
inverse (Mansard et al. 2009), not implemented here.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..errors import StrategyError
from ..problem import StepProblem, StepResult

#: Default activation buffer [task units / s]: every row whose damper the command breaks.
ACTIVATION_BUFFER = float("inf")
#: Relative tolerance of "the command breaks a damper side".
BREAK_TOL = 1e-9


def check_buffer(buffer: float) -> float:
    """The activation buffer as a float ``>= 0`` (``inf`` allowed), else a StrategyError."""
    try:
        value = float(buffer)
    except (TypeError, ValueError):
        value = float("nan")
    if not value >= 0:
        raise StrategyError(f"activation_buffer must be a number >= 0 [task units/s] (inf: "
                            f"every row), got {buffer!r}")  # fmt: skip
    return value


def activated(problem: StepProblem, rows: np.ndarray, sides: np.ndarray) -> StepProblem:
    """The equality problem of ``problem`` with inequality rows ``rows`` (indices into its
    stacked inequality rows, increasing) appended to their levels as ``C_j qdot = sides``."""
    C = problem.stacked_inequality
    level = np.searchsorted(problem.inequality_starts, rows, side="right") - 1
    starts = problem.row_starts
    p = problem.num_tasks
    J_parts, v_parts, e_parts = [], [], []
    error = problem._stacked_error
    for k in range(p):
        a, b = int(starts[k]), int(starts[k + 1])
        mine = level == k
        J_parts += [problem.stacked_jacobian[a:b], C[rows[mine]]]
        v_parts += [problem.stacked_velocity[a:b], sides[mine]]
        if error is not None:
            e_parts += [error[a:b], np.zeros(int(mine.sum()))]
    counts = np.bincount(level, minlength=p)
    new_starts = starts + np.concatenate(([0], np.cumsum(counts))).astype(np.int64)
    return StepProblem._from_stacked(
        np.ascontiguousarray(np.vstack(J_parts)), np.concatenate(v_parts), new_starts,
        problem.lower, problem.upper, problem.q, problem.dt,
        np.concatenate(e_parts) if error is not None else None, problem.gains, problem.names,
    )  # fmt: skip


def solve_activated(solve: Callable[[StepProblem], StepResult], problem: StepProblem,
                    buffer: float = ACTIVATION_BUFFER) -> StepResult:  # fmt: skip
    """``solve`` (an equality-only solver) on ``problem`` with its inequality rows activated by
    trial (module docstring); a problem without inequality rows is solved as it is."""
    if not problem.has_inequalities:
        return solve(problem)
    C, lo, hi = problem.stacked_inequality, problem.inequality_lower, problem.inequality_upper
    low_candidate, high_candidate = lo > -buffer, hi < buffer
    active = np.zeros(lo.size, dtype=bool)
    sides = np.zeros(lo.size)
    while True:
        rows = np.flatnonzero(active)
        sub = activated(problem, rows, sides[rows])
        result = solve(sub)
        c = C @ np.asarray(result.qdot, dtype=float)
        with np.errstate(invalid="ignore"):
            low = ~active & low_candidate & (c < lo - BREAK_TOL * (1.0 + np.abs(lo)))
            high = ~active & high_candidate & (c > hi + BREAK_TOL * (1.0 + np.abs(hi)))
        if not (low.any() or high.any()):
            return result
        sides[low], sides[high] = lo[low], hi[high]
        active |= low | high
