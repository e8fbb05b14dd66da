"""Per inequality task: how far and how long its rows left their bounds, beyond what even an
exact solver of the linearised step permits (the derivation is in ``docs/metrics.md``).

A row ``s(q)`` with a finite lower bound ``s_lo`` (the upper side is the mirror image), its
distance ``d_i = s(q_i) - s_lo`` (positive inside), its violation ``x_i = max(0, -d_i)``, gain
``g`` [1/s] and sample period ``T``. A step keeps the velocity damper when ``c_i = C(q_i)
qdot_i >= -g d_i - delta_i`` (``delta_i = DAMPER_TOL (1 + g |d_i|)``, the solvers' tolerance).
Explicit Euler moves ``s`` by ``s_{i+1} = s_i + T c_i + r_i``, with the linearisation remainder
``r_i = s(q_{i+1}) - s(q_i) - T C(q_i) qdot_i`` (``1/2 T^2 qdot' (d^2 s/dq^2) qdot``: zero on a
flat boundary, ``O(T^2)`` on a curved one), measured along the run. Every step that keeps the
damper gives ``d_{i+1} >= (1 - g T) d_i - |r_i| - T delta_i``, so ``x_{i+1} <= max(0, -(1 - g T)
d_i + |r_i| + T delta_i)``. The envelope of the violation runs this bound along the run, the
actual ``d_i`` where the row is inside its bound and the envelope itself where it is not::

    W_0 = x_0,   W_{i+1} = max(0, m_i + |r_i| + T delta_i),
    m_i = -(1 - g T) d_i  if d_i >= 0,   max(0, 1 - g T) W_i  if d_i < 0

(by induction ``x_i <= W_i`` for a run whose every step keeps the damper). Sliding along a
boundary of curvature ``kappa`` at speed ``u`` (``|r| ~ 1/2 T^2 kappa u^2``) with ``g T <= 1``
the envelope settles at ``|r| / (g T) = T kappa u^2 / (2 g)``: an exact cascade may leave a
curved boundary by ``O(T)``, and a run that broke a damper stays beyond the envelope until it is
back inside. Columns (NaN/NA for an equality task):

- ``max_violation``: ``max_i ||x_i||`` over the task's rows (task units; the traced error);
- ``violation_bound``: ``max_i ||W_i||``, the largest violation the envelope allowed;
- ``violation_time``: ``T #{i >= 1 : x_ij > W_ij for some row and side j}`` [s], the time the
  task spent in violation beyond its envelope (0 for a solver that kept every damper);
- ``violation_disturbed_steps``: steps ``i`` at which the priority check found the task's level
  disturbed by the levels below and ``x_{i+1}`` exceeded ``W_{i+1}``: a lower task pushed the
  inequality out (NA where the run was not checked).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..tasks.inequality import InequalityTask

if TYPE_CHECKING:  # a worker imports no pandas (counted_violations imports it on use)
    import pandas as pd

    from ..simulation.case import Case
    from ..simulation.trace import Trace

#: Relative tolerance of a solver on a damper row: ``delta = DAMPER_TOL (1 + g |d|)``.
DAMPER_TOL = 1e-7
#: The task columns this module fills, in table order.
COLUMNS = ("max_violation", "violation_bound", "violation_time", "violation_disturbed_steps")
#: The tasks column a violated inequality marks as a broken priority (:func:`counted_violations`).
DISTURBED, VIOLATION = "disturbed_steps", "violation_time"


def envelope(d: np.ndarray, r: np.ndarray, gain: float, dt: float) -> np.ndarray:
    """``W`` (``(N + 1, m)``) of the module docstring from the signed distances ``d`` to one
    side (``(N + 1, m)``, positive inside) and the remainders ``r`` (``(N, m)``)."""
    keep = 1.0 - gain * dt
    W = np.empty_like(d)
    W[0] = np.maximum(0.0, -d[0])
    slack = np.abs(r) + dt * DAMPER_TOL * (1.0 + gain * np.abs(d[:-1]))
    inside = d[:-1] >= 0
    for i in range(r.shape[0]):
        m = np.where(inside[i], -keep * d[i], max(0.0, keep) * W[i])
        W[i + 1] = np.maximum(0.0, m + slack[i])
    return W


def row_history(case: Case, k: int, trace: Trace) -> tuple[np.ndarray, np.ndarray]:
    """``s(q_i)`` (``(N + 1, m)``) and ``C(q_i) qdot_i`` (``(N, m)``) of inequality task ``k``
    of ``case`` along ``trace``."""
    task, robot = case.tasks[k], case.robot
    n = trace.qdot.shape[0]
    s = np.empty((n + 1, task.dim))
    c = np.empty((n, task.dim))
    for i, q in enumerate(trace.q):
        config = robot.configuration(q)
        s[i] = task.value(config)
        if i < n:
            c[i] = task.jacobian(config) @ trace.qdot[i]
    return s, c


def excess(s: np.ndarray, c: np.ndarray, lower: np.ndarray, upper: np.ndarray, gain: float,
           dt: float) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Per sample (``(N + 1,)`` each): whether some row's violation of some side exceeds its
    envelope, and the norm over rows of the envelope (the larger side's per row)."""
    r = s[1:] - s[:-1] - dt * c
    beyond = np.zeros(s.shape[0], dtype=bool)
    bound = np.zeros(s.shape)
    for side, sign in ((lower, 1.0), (upper, -1.0)):
        finite = np.isfinite(side)
        if not finite.any():
            continue
        d = sign * (s[:, finite] - side[finite])
        W = envelope(d, sign * r[:, finite], gain, dt)
        beyond |= (np.maximum(0.0, -d) > W).any(axis=1)
        bound[:, finite] = np.maximum(bound[:, finite], W)
    return beyond, np.linalg.norm(bound, axis=1)


def inequality_rows(case: Case, trace: Trace) -> dict[str, dict[str, object]]:
    """Task name -> the :data:`COLUMNS` of each inequality task of ``case`` run as ``trace``."""
    dt = float(case.dt)
    levels = np.searchsorted(np.unique(trace.priorities), trace.priorities)
    checked = trace.disturbed.shape[1] == 1 or bool(trace.priority_checked.any())
    out: dict[str, dict[str, object]] = {}
    for k, task in enumerate(case.tasks):
        if not isinstance(task, InequalityTask):
            continue
        s, c = row_history(case, k, trace)
        beyond, bound = excess(s, c, task.lower, task.upper, task.gain, dt)
        pushed = trace.disturbed[:, levels[k]] & trace.priority_checked & beyond[1:]
        out[task.name] = {
            "max_violation": float(trace.error_norm[:, k].max()),
            "violation_bound": float(bound.max()),
            "violation_time": float(beyond[1:].sum() * dt),
            "violation_disturbed_steps": int(pushed.sum()) if checked else None,
        }
    return out


def with_inequality_metrics(rows: Sequence[dict[str, object]], case: Case,
                            trace: Trace) -> list[dict[str, object]]:  # fmt: skip
    """The task rows of :func:`~.run_metrics.task_metrics` with the :data:`COLUMNS` of the
    inequality tasks (the other rows leave them missing)."""
    extra = inequality_rows(case, trace) if any(t.inequality for t in case.tasks) else {}
    return [{**row, **extra.get(str(row["task"]), {})} for row in rows]


def counted_violations(tasks: pd.DataFrame) -> pd.Series:
    """``disturbed_steps`` with a violated higher-level inequality counted as a broken priority:
    a task row of an inequality with ``violation_time > 0`` above its run's lowest level counts
    at least 1 disturbed step (rows not checked stay missing; tables without the column pass)."""
    import pandas as pd

    disturbed = tasks[DISTURBED].astype("Float64") if DISTURBED in tasks else pd.Series(
        pd.NA, index=tasks.index, dtype="Float64")  # fmt: skip
    if VIOLATION not in tasks:
        return disturbed
    lowest = tasks.groupby(["case", "strategy"], dropna=False)["priority"].transform("max")
    broken = (tasks[VIOLATION].astype(float) > 0).to_numpy() & (tasks["priority"] < lowest)
    return disturbed.where(~(broken & disturbed.notna()), disturbed.clip(lower=1.0))
