"""Per-task and per-run metrics of one :class:`~hqp_compare.simulation.Trace`.

Per task ``k`` (tolerance ``tol_k``; a pose with separate position and orientation tolerances
is met when both parts are, and reports both final errors):

- ``convergence_time``: earliest ``t_i`` with ``||e_k(t_j)|| <= tol_k`` for every ``j >= i``
  (NaN and ``converged = False`` if the final error is above ``tol_k``);
- ``final_error`` = ``||e_k(t_N)||``; ``iae`` = ``sum_i ||e_k(t_i)|| T``;
- ``rise_steps``: steps with ``||e_k|| > tol_k`` whose continuous-time rate
  ``d||e_k||/dt`` under the applied command exceeds ``rise_tol * ||v_k||`` (a relative
  round-off guard), not differences of ``e_k`` between steps;
- ``inversion_steps``: rise steps of task ``k`` during which some lower-priority task's error
  falls (rate below ``-rise_tol * ||v_j||``);
- ``direction_error`` (mean) and ``direction_error_max`` [rad]: angle between ``J_k qdot`` and
  ``v_k`` over the steps with ``||e_k|| > tol_k`` (steps where either is zero are left out);
- ``disturbed_steps``: checked steps at which the levels below the task's level changed what
  the levels ``1..k`` achieve (:mod:`~hqp_compare.simulation.priority`; 0 for the lowest level,
  missing when a run of several levels was not checked);
- ``max_task_acceleration``: ``max_i ||(J_k qdot)_i - (J_k qdot)_{i-1}|| / T`` (task units/s^2).

Per run: ``max_bound_violation`` = max over steps and joints of the distance of ``qdot`` outside
the step's ``[lower, upper]``; ``contract_violation``: the strategy claims ``respects_bounds``
and ``max_bound_violation`` exceeds :data:`BOUND_TOL` ``(1 + max |bound|)``;
``saturated_fraction`` = share of steps with a joint at (or beyond) a bound;
``position_limit_violation`` = max over the run of how far ``q`` left its position limits and
``min_limit_margin`` its smallest distance to them (NaN without position limits); strategy step time
median, p99 and max [us]; ``failed_steps`` (strategy fallbacks); ``priority_checked_steps``
(steps of the counterfactual priority check); smoothness: ``max_joint_acceleration`` =
``max_{i>=1,j} |qdot_i,j - qdot_i-1,j| / T`` and ``max_joint_jerk`` =
``max_{i>=2,j} |qdot_i,j - 2 qdot_i-1,j + qdot_i-2,j| / T^2`` (the start from rest is not
counted), ``saturation_switches`` = number of (step, joint) pairs whose joint changes between
at a bound and free; ``frozen``: the command is 0 (``|qdot| <= FROZEN_TOL``) at every step
while a task is unmet at the start. Against acceleration and jerk limits (a viable box): the
columns of :mod:`~hqp_compare.metrics.limit_metrics`.
"""

from __future__ import annotations

import numpy as np

from ..simulation.clik import Trace
from .limit_metrics import limit_columns

#: Relative tolerance of the rise test: a rate counts only above ``rise_tol * ||v_k||``.
RISE_TOL = 1e-6
#: A joint is at a bound when within ``SATURATION_TOL * (1 + |bound|)`` of it.
SATURATION_TOL = 1e-9
#: A strategy that claims ``respects_bounds`` breaks its contract beyond
#: ``BOUND_TOL * (1 + max |bound|)`` (the tolerance of the contract kit's bounds check).
BOUND_TOL = 1e-9
#: A run is frozen when every command is within ``FROZEN_TOL`` [rad/s] of zero.
FROZEN_TOL = 1e-12


def convergence_index(error_norm: np.ndarray, tol: float) -> int | None:
    """First sample index after which ``error_norm <= tol`` holds to the end, or None."""
    return first_met_for_good(error_norm <= tol)


def first_met_for_good(met: np.ndarray) -> int | None:
    """First sample index after which ``met`` (boolean, ``(N + 1,)``) holds to the end, or
    None when it does not hold at the end."""
    unmet = np.flatnonzero(~met)
    if unmet.size == 0:
        return 0
    last = int(unmet[-1])
    return None if last == met.size - 1 else last + 1


def met_matrix(trace: Trace) -> np.ndarray:
    """``(N + 1, p)``: task ``k`` within tolerance at ``t_i``: ``||e_k|| <= tol_k``, or, for a
    task whose error parts have tolerances of their own (a pose), every part within its own."""
    met = trace.error_norm <= trace.tolerances
    for k, parts in enumerate(trace.part_norms):
        if parts:
            tols = trace.part_tolerances[k]
            met[:, k] = np.logical_and.reduce([norm <= tols[name] for name, norm in parts.items()])
    return met


def task_metrics(trace: Trace, rise_tol: float = RISE_TOL) -> list[dict[str, object]]:
    """One row per task of ``trace`` with the columns of :data:`hqp_compare.schema.TASK_SCHEMA`."""
    dt = float(trace.t[1] - trace.t[0]) if trace.t.size > 1 else 0.0
    met = met_matrix(trace)
    active = ~met[:-1]  # (N, p): task not yet within tolerance
    guard = rise_tol * trace.task_velocity_norm + 1e-12
    rising = (trace.error_rate > guard) & active
    falling = trace.error_rate < -guard
    rows = []
    prio = np.asarray(trace.priorities)
    level = np.searchsorted(np.unique(prio), prio)
    checked = trace.disturbed.shape[1] == 1 or bool(trace.priority_checked.any())
    disturbed = trace.disturbed[trace.priority_checked].sum(axis=0)
    for k, name in enumerate(trace.task_names):
        idx = first_met_for_good(met[:, k])
        lower = prio > prio[k]
        lower_falls = falling[:, lower].any(axis=1) if lower.any() else np.zeros(len(rising), bool)
        angles = trace.direction_error[active[:, k], k]
        angles = angles[np.isfinite(angles)]
        parts = trace.part_norms[k]
        rows.append(
            {
                "case": trace.case_id,
                "strategy": trace.strategy,
                "task": name,
                "priority": int(prio[k]),
                "converged": idx is not None,
                "convergence_time": float(trace.t[idx]) if idx is not None else np.nan,
                "final_error": float(trace.error_norm[-1, k]),
                "final_position_error": float(parts["position"][-1]) if parts else np.nan,
                "final_orientation_error": float(parts["orientation"][-1]) if parts else np.nan,
                "iae": float(trace.error_norm[:-1, k].sum() * dt),
                "rise_steps": int(rising[:, k].sum()),
                "inversion_steps": int((rising[:, k] & lower_falls).sum()),
                "direction_error": float(angles.mean()) if angles.size else np.nan,
                "direction_error_max": float(angles.max()) if angles.size else np.nan,
                "disturbed_steps": int(disturbed[level[k]]) if checked else None,
                "max_task_acceleration": _nanmax(trace.task_acceleration[:, k]),
            }
        )
    return rows


def _nanmax(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.max()) if x.size else np.nan


def run_metrics(trace: Trace, respects_bounds: bool = True) -> dict[str, object]:
    """One row for the run with the columns of :data:`hqp_compare.schema.RUN_SCHEMA`;
    ``respects_bounds``: the strategy's claim, checked into ``contract_violation``."""
    lo, hi, u = trace.lower, trace.upper, trace.qdot
    violation = np.maximum(np.maximum(u - hi, lo - u), 0.0)
    finite = np.abs(np.concatenate((np.ravel(lo), np.ravel(hi))))
    finite = finite[np.isfinite(finite)]
    worst = float(violation.max()) if violation.size else 0.0
    broken = respects_bounds and worst > BOUND_TOL * (1.0 + (finite.max() if finite.size else 0.0))
    with np.errstate(invalid="ignore"):  # an infinite bound (inf - inf) is never reached
        at_bound = (u >= hi - SATURATION_TOL * (1 + np.abs(hi))) | (
            u <= lo + SATURATION_TOL * (1 + np.abs(lo))
        )
    us = trace.step_time * 1e6
    margin = float(trace.limit_margin.min())
    dt = float(trace.t[1] - trace.t[0]) if trace.t.size > 1 else 1.0
    change = np.abs(np.diff(u, axis=0)) / dt
    jerk = np.abs(np.diff(u, n=2, axis=0)) / dt**2
    switches = int((at_bound[1:] != at_bound[:-1]).sum()) if u.shape[0] > 1 else 0
    still = bool(u.size == 0 or np.abs(u).max() <= FROZEN_TOL)
    checked = int(trace.priority_checked.sum())
    return {
        "case": trace.case_id,
        "strategy": trace.strategy,
        "status": "ok",
        "steps": int(u.shape[0]),
        "max_bound_violation": worst,
        "contract_violation": bool(broken),
        "saturated_fraction": float(at_bound.any(axis=1).mean()) if u.size else 0.0,
        "position_limit_violation": float(max(0.0, -margin)) if np.isfinite(margin) else 0.0,
        "min_limit_margin": float(margin) if np.isfinite(margin) else np.nan,
        "step_time_median_us": float(np.median(us)) if us.size else np.nan,
        "step_time_p99_us": float(np.percentile(us, 99)) if us.size else np.nan,
        "step_time_max_us": float(us.max()) if us.size else np.nan,
        "failed_steps": int(trace.failed.sum()),
        "error": "; ".join(trace.messages),
        "noted_steps": 0 if trace.noted is None else int(trace.noted.sum()),
        "notes": "; ".join(trace.notes),
        "priority_checked_steps": checked,
        "frozen": still and not bool(met_matrix(trace)[0].all()),
        "max_joint_acceleration": float(change.max()) if change.size else np.nan,
        "max_joint_jerk": float(jerk.max()) if jerk.size else np.nan,
        "saturation_switches": switches,
        **limit_columns(trace),
    }
