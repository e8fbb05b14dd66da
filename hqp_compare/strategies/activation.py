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
it, since ``(h J)^+ (h v) = J^+ v`` for any ``h > 0``.

``activation = "continuous"``: the continuous inverse of Mansard, Khatib and Kheddar (2009, IEEE
T-RO, "A unified approach to integrate unilateral constraints in the stack of tasks"). Each row
gets an activation from its distance ``d_j = min(-lo_j, hi_j)`` [task units / s] to its damper
side (``<= 0``: violated or at its bound) and the buffer ``b`` (finite, ``> 0``)::

    h_j = 1 - 3 t^2 + 2 t^3,   t = clip(d_j / b, 0, 1)      (C^1: h' = 0 at d = 0 and d = b)

Rows with ``h_j = 0`` are left out, rows with ``h_j = 1`` are activated by trial as above, and
the ``r`` rows in transition, ``T`` (``0 < h_j < 1``), are blended over their ``2^r``
subsets ``P``::

    qdot = sum_P  prod_{j in P} h_j  prod_{j in T, not P} (1 - h_j)  solve(rows P equal to r_P)
    r_j  = clip(C_j qdot_0, lo_j, hi_j),   qdot_0 = the command with no row of T

(for one level and the pseudo-inverse this is ``J^(+H) = sum_P w_P J_P^+`` applied to the
level's request, the rows outside ``P`` zeroed). A row in ``P`` is held at the velocity the
command without it gives it, clamped into its damper interval: a row that command breaks is held
at its side (as the switch holds it), one it keeps is not pulled towards its bound. The weights
sum to 1 and are C^1 in the distances, so the command is continuous in every distance in
``(0, b]`` and across ``b``; at ``d_j = 0`` the row passes to the trial, which agrees with the
blend where the command breaks it. Cost: ``2^r`` solves (with their trials); above
:data:`TRANSITION_CAP` rows in transition the step is solved by the switch and says so in its
``message`` (not failed). With every ``h_j`` in ``{0, 1}`` the command is the switch's.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from ..errors import StrategyError
from ..problem import StepProblem, StepResult

#: Default activation buffer [task units / s]: every row whose damper the command breaks.
ACTIVATION_BUFFER = float("inf")
#: Relative tolerance of "the command breaks a damper side".
BREAK_TOL = 1e-9
#: The activation modes: trial activation (default) or Mansard et al.'s continuous inverse.
ACTIVATIONS = ("switch", "continuous")
#: Most rows in transition the continuous inverse blends (``2^r`` solves); beyond: the switch.
TRANSITION_CAP = 6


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


def check_activation(activation: str, buffer: float) -> str:
    """The activation mode (one of :data:`ACTIVATIONS`; ``"continuous"`` needs a finite buffer
    ``> 0``, its ramp's width), else a StrategyError."""
    if activation not in ACTIVATIONS:
        raise StrategyError(f"activation must be one of {ACTIVATIONS}, got {activation!r}")
    if activation == "continuous" and not 0 < buffer < float("inf"):
        raise StrategyError(f"activation='continuous' needs a finite activation_buffer > 0 "
                            f"[task units/s] (the width of its ramp), got {buffer!r}")  # fmt: skip
    return activation


def activation_params(activation: str, buffer: float) -> dict[str, object]:
    """The strategy parameters that differ from the defaults (the default's records stay)."""
    params: dict[str, object] = {}
    if buffer != ACTIVATION_BUFFER:
        params["activation_buffer"] = buffer
    if activation != "switch":
        params["activation"] = activation
    return params


def activation_weights(lower: np.ndarray, upper: np.ndarray, buffer: float) -> np.ndarray:
    """``h_j = 1 - 3 t^2 + 2 t^3``, ``t = clip(min(-lo_j, hi_j) / b, 0, 1)`` (module docstring)."""
    with np.errstate(invalid="ignore"):
        t = np.clip(np.minimum(-lower, upper) / buffer, 0.0, 1.0)
    return 1.0 - t * t * (3.0 - 2.0 * t)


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


def solve_inequalities(solve: Callable[[StepProblem], StepResult], problem: StepProblem,
                       buffer: float, activation: str) -> StepResult:  # fmt: skip
    """``solve`` on ``problem`` with its inequality rows activated by ``activation``."""
    if activation == "continuous":
        return solve_continuous(solve, problem, buffer)
    return solve_activated(solve, problem, buffer)


def solve_activated(solve: Callable[[StepProblem], StepResult], problem: StepProblem,
                    buffer: float = ACTIVATION_BUFFER) -> StepResult:  # fmt: skip
    """``solve`` (an equality-only solver) on ``problem`` with its inequality rows activated by
    trial (module docstring); a problem without inequality rows is solved as it is."""
    if not problem.has_inequalities:
        return solve(problem)
    lo, hi = problem.inequality_lower, problem.inequality_upper
    return _trial(solve, problem, lo > -buffer, hi < buffer, np.zeros(lo.size, dtype=bool),
                  np.zeros(lo.size))  # fmt: skip


def _trial(solve: Callable[[StepProblem], StepResult], problem: StepProblem,
           low_candidate: np.ndarray, high_candidate: np.ndarray, active: np.ndarray,
           sides: np.ndarray) -> StepResult:  # fmt: skip
    """The trial activation of the candidate rows, from the rows ``active`` held at ``sides``."""
    C, lo, hi = problem.stacked_inequality, problem.inequality_lower, problem.inequality_upper
    active, sides = active.copy(), sides.copy()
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


def solve_continuous(solve: Callable[[StepProblem], StepResult], problem: StepProblem,
                     buffer: float) -> StepResult:  # fmt: skip
    """``solve`` on ``problem`` through the continuous inverse (module docstring): the blend
    ``sum_P w_P solve(rows P at r_P)`` of the rows in transition, the others by trial."""
    if not problem.has_inequalities:
        return solve(problem)
    C, lo, hi = problem.stacked_inequality, problem.inequality_lower, problem.inequality_upper
    h = activation_weights(lo, hi, buffer)
    full = h == 1.0
    transition = np.flatnonzero((h > 0.0) & (h < 1.0))
    low_candidate, high_candidate = full & (lo > -buffer), full & (hi < buffer)
    held, sides = np.zeros(lo.size, dtype=bool), np.zeros(lo.size)
    base = _trial(solve, problem, low_candidate, high_candidate, held, sides)
    r = transition.size
    if r == 0:
        return base
    if r > TRANSITION_CAP:
        switched = solve_activated(solve, problem, buffer)
        note = (f"continuous activation: {r} rows in transition > {TRANSITION_CAP} "
                f"(2^{r} solves), solved by the switch")  # fmt: skip
        return dataclasses.replace(switched, message="; ".join(
            m for m in (switched.message, note) if m))  # fmt: skip
    with np.errstate(invalid="ignore"):
        sides[transition] = np.clip(C[transition] @ base.qdot, lo[transition], hi[transition])
    results, weights = [base], [float(np.prod(1.0 - h[transition]))]
    for mask in range(1, 2**r):
        inside = (mask >> np.arange(r)) & 1 == 1
        held[:] = False
        held[transition[inside]] = True
        results.append(_trial(solve, problem, low_candidate, high_candidate, held, sides))
        h_in, h_out = h[transition[inside]], h[transition[~inside]]
        weights.append(float(np.prod(h_in) * np.prod(1.0 - h_out)))
    w = np.array(weights)
    qdot = w @ np.array([x.qdot for x in results], dtype=float)
    scales = None
    if all(x.scales is not None for x in results):
        scales = w @ np.array([x.scales for x in results], dtype=float)
    failed = [x for x in results if x.failed]
    message = failed[0].message if failed else ""
    return StepResult(qdot=qdot, scales=scales, failed=bool(failed), message=message)
