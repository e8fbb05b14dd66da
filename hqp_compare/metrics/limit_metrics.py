"""Joint acceleration and jerk of a run against the limits of its step box.

From the commands ``u_i`` of a trace (``(N, nv)``, the robot at rest before step 0:
``u_{-1} = 0``, ``a_{-1} = 0``), per step ``i`` and joint ``j``:

- acceleration ``a_ij = (u_ij - u_i-1,j) / T`` [rad/s^2]; jerk ``(a_ij - a_i-1,j) / T`` [rad/s^3];
- ratio ``|a_ij| / A_j`` over the joints with a finite limit ``A_j``; violation
  ``max(|a_ij| - A_j, 0)``; at the limit: ``|a_ij| >= (1 - AT_LIMIT_TOL) A_j`` (jerk alike).

Unlike ``max_joint_acceleration`` (the smoothness metric) the first step counts: a robot at rest
sees it. Columns (:func:`limit_columns`, NaN or missing without a limit of that kind):
``max_acceleration_ratio``, ``acceleration_limit_violation``, ``acceleration_limit_fraction``
(share of steps with a joint at its limit), the same three for jerk, ``max_projection`` (the
largest clip of a bounded strategy's command into a viable box [rad/s]) and
``jerk_given_up_steps`` / ``acceleration_given_up_steps`` (steps whose box gave that up on some
joint, :mod:`~hqp_compare.robots.viable_box`). :func:`joint_limit_rows`: the same per joint.
"""

from __future__ import annotations

import numpy as np

from ..robots.viable_box import ACCELERATION, JERK
from ..simulation.clik import Trace

#: A joint is at its acceleration (jerk) limit within this share of it.
AT_LIMIT_TOL = 1e-6
#: The rate-limit kinds, their trace attribute and unit.
KINDS = {"acceleration": ("acceleration_limit", "rad/s^2"), "jerk": ("jerk_limit", "rad/s^3")}


def rates(trace: Trace) -> dict[str, np.ndarray]:
    """``{"acceleration": (N, nv), "jerk": (N, nv)}`` of the commands of ``trace``, from rest."""
    dt = float(trace.t[1] - trace.t[0]) if trace.t.size > 1 else 1.0
    u = np.asarray(trace.qdot, dtype=float)
    a = np.diff(u, axis=0, prepend=np.zeros((1, u.shape[1]))) / dt
    return {"acceleration": a, "jerk": np.diff(a, axis=0, prepend=np.zeros((1, u.shape[1]))) / dt}


def _against(value: np.ndarray, limit: np.ndarray | None) -> dict[str, np.ndarray] | None:
    """Ratio, excess and at-limit flags of ``|value|`` (``(N, nv)``) over the limited joints."""
    if limit is None or not np.isfinite(limit).any():
        return None
    limited = np.isfinite(limit)
    x, lim = np.abs(value[:, limited]), limit[limited]
    return {"ratio": x / lim, "excess": np.maximum(x - lim, 0.0),
            "at": x >= (1.0 - AT_LIMIT_TOL) * lim, "joints": np.flatnonzero(limited)}  # fmt: skip


def limit_columns(trace: Trace) -> dict[str, object]:
    """The run columns of the module doc for ``trace``."""
    out: dict[str, object] = {}
    values = rates(trace)
    for kind, (attr, _) in KINDS.items():
        cmp = _against(values[kind], getattr(trace, attr))
        names = (f"max_{kind}_ratio", f"{kind}_limit_violation", f"{kind}_limit_fraction")
        if cmp is None or cmp["ratio"].size == 0:
            out.update(dict.fromkeys(names, np.nan))
            continue
        out.update(zip(names, (float(cmp["ratio"].max()), float(cmp["excess"].max()),
                               float(cmp["at"].any(axis=1).mean())), strict=True))  # fmt: skip
    projection = trace.projection
    out["max_projection"] = (float(np.max(projection)) if projection is not None
                             and projection.size else np.nan)  # fmt: skip
    given = trace.given_up
    for kind, code in (("jerk", JERK), ("acceleration", ACCELERATION)):
        out[f"{kind}_given_up_steps"] = None if given is None else int(
            (given == code).any(axis=1).sum())
    return out


def joint_limit_rows(trace: Trace) -> list[dict[str, object]]:
    """One row per joint with a finite acceleration or jerk limit: ``joint``, per kind
    ``max_<kind>_ratio``, ``<kind>_limit_violation`` and ``<kind>_time_at_limit`` [s]."""
    dt = float(trace.t[1] - trace.t[0]) if trace.t.size > 1 else 0.0
    values = rates(trace)
    rows: dict[int, dict[str, object]] = {}
    for kind, (attr, _) in KINDS.items():
        cmp = _against(values[kind], getattr(trace, attr))
        if cmp is None:
            continue
        for col, j in enumerate(cmp["joints"]):
            row = rows.setdefault(int(j), {"joint": trace.joint_names[j]})
            row[f"max_{kind}_ratio"] = float(cmp["ratio"][:, col].max(initial=0.0))
            row[f"{kind}_limit_violation"] = float(cmp["excess"][:, col].max(initial=0.0))
            row[f"{kind}_time_at_limit"] = float(cmp["at"][:, col].sum() * dt)
    return [rows[j] for j in sorted(rows)]
