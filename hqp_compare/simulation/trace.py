"""The time history of one run, and its table form (``traces.parquet``).

The table's per-joint and per-task columns are named ``<quantity>[<name>]``:

- ``q[<coordinate>]``: configuration coordinates [rad or m], named by the robot's
  ``coordinate_names`` (``q[panda_joint1]``; a free flyer's ``q[root_joint:qw]``);
- ``qdot[<joint>]``, ``qdot_min[<joint>]``, ``qdot_max[<joint>]``: the command and its step's
  box [rad/s or m/s], by the robot's ``joint_names`` (``qdot[joint1]`` on the planar arm);
- ``error[<task>]``, ``tol[<task>]``: ``||e_k||`` and its tolerance (task units), by task name;
- ``scale[level <l>]``: the strategy's scale of priority level ``l`` (as the tables number
  levels), NaN for a strategy without scales.

Results format 2 named them by index (``q_1``, ``qdot_1``, ``qdot_min_1``, ``error_1``,
``scale_1`` per task); :func:`named_trace` renames such a table.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pandas is imported by to_frame: a worker process needs none
    import pandas as pd

#: A named trace column: quantity and name.
NAMED = re.compile(r"(q|qdot|qdot_min|qdot_max|error|tol|scale)\[(.+)\]")
#: A column of results format 2: quantity and index (from 1).
INDEXED = re.compile(r"(q|qdot|qdot_min|qdot_max|error|scale)_(\d+)")


def column(quantity: str, name: str) -> str:
    """The trace column of ``quantity`` (``q``, ``qdot``, ``error``, ...) for ``name``."""
    return f"{quantity}[{name}]"


def level_name(level: int) -> str:
    """The name of priority level ``level`` in ``scale[...]`` columns: ``level 1``."""
    return f"level {level}"


def named_columns(frame: pd.DataFrame, quantity: str) -> dict[str, str]:
    """``name -> column`` of the ``quantity`` columns of a trace table, in column order."""
    out = {}
    for c in frame.columns:
        m = NAMED.fullmatch(str(c))
        if m and m[1] == quantity:
            out[m[2]] = c
    return out


@dataclass
class Trace:
    """Time history of one run; ``N`` steps, ``nq``/``nv`` coordinates, ``p`` tasks.

    Attributes
    ----------
    priorities
        Priority level of each task (1 = highest; tasks of one level share it).
    joint_names, coordinate_names
        The robot's names of its ``nv`` velocity and ``nq`` configuration coordinates.
    scales
        Strategy scale factors of each task's level, shape ``(N, p)``; NaN when the strategy
        has none.
    lower, upper
        The joint-velocity box: shape ``(nv,)`` when constant, ``(N, nv)`` when it changes at
        every step (position limits folded in).
    t
        Sample times [s], shape ``(N + 1,)``.
    q
        Configurations, shape ``(N + 1, nq)`` (the model's configuration order).
    qdot
        Commands [rad/s or m/s] applied over ``[t_i, t_i+1)``, shape ``(N, nv)``.
    error_norm
        ``||e_k(t_i)||``, shape ``(N + 1, p)``.
    error_rate
        Continuous-time ``d||e_k||/dt = e_k' (sigma_dot_des,k - J_k qdot) / ||e_k||`` under the
        applied command, shape ``(N, p)`` (0 where ``e_k = 0``).
    task_velocity_norm
        ``||v_k||`` requested at each step, shape ``(N, p)``.
    direction_error
        Angle [rad] between ``J_k qdot`` and ``v_k``, shape ``(N, p)``; NaN where either is 0.
    part_norms, part_tolerances
        Per task, the norms (``(N + 1,)``) and tolerances of the parts of its error judged
        separately (a pose's position and orientation); empty dicts for other tasks.
    limit_margin
        Smallest distance of ``q(t_i)`` to a position limit, shape ``(N + 1,)``: negative
        outside the limits, ``inf`` for a robot without position limits.
    step_time
        Wall time [s] of ``strategy.solve`` alone, shape ``(N,)``.
    total_time
        Wall time [s] of the whole simulated step (task evaluation, problem, strategy,
        bookkeeping, integration), shape ``(N,)``.
    failed
        Steps where the strategy used its fallback, shape ``(N,)``.
    messages
        Distinct failure messages.
    noted, notes
        Steps not failed whose result carried a ``message`` (a documented fallback such as
        ``weighted``'s softened rows), shape ``(N,)`` (None: not recorded), and their distinct
        messages.
    task_acceleration
        ``||(J_k qdot)_i - (J_k qdot)_{i-1}|| / T``, the change of each task's achieved velocity
        between consecutive commands, shape ``(N, p)`` (NaN at ``i = 0``).
    disturbed
        ``(N, L)`` for the ``L`` priority levels: at step ``i``, levels ``1..k`` achieved other
        task velocities than the strategy's own answer to the step with the levels below ``k``
        removed (:data:`~hqp_compare.simulation.priority.PRIORITY_TOL`); the lowest level is
        never disturbed. All False where ``priority_checked`` is False.
    priority_checked
        Steps at which that counterfactual check ran, shape ``(N,)``.
    projection
        ``max_j |clip(qdot_j, lo_j, hi_j) - qdot_j|`` of the strategy's command at each step
        [rad/s], ``(N,)``, when the simulator projected it onto a stateful box (the
        :class:`~hqp_compare.robots.viable_box.ViableBox`); None otherwise.
    given_up
        ``(N, nv)`` codes of what each step's box gave up per joint
        (:mod:`~hqp_compare.robots.viable_box`), None for a box that never gives anything up.
    acceleration_limit, jerk_limit
        ``(nv,)`` limits [rad/s^2, rad/s^3] of the step box (``inf``: none), None without.
    """

    case_id: str
    strategy: str
    task_names: list[str]
    priorities: list[int]
    joint_names: list[str]
    coordinate_names: list[str]
    tolerances: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    error_norm: np.ndarray
    error_rate: np.ndarray
    task_velocity_norm: np.ndarray
    direction_error: np.ndarray
    scales: np.ndarray
    part_norms: list[dict[str, np.ndarray]]
    part_tolerances: list[dict[str, float]]
    limit_margin: np.ndarray
    step_time: np.ndarray
    total_time: np.ndarray
    failed: np.ndarray
    messages: list[str]
    task_acceleration: np.ndarray
    disturbed: np.ndarray
    priority_checked: np.ndarray
    projection: np.ndarray | None = None
    given_up: np.ndarray | None = None
    acceleration_limit: np.ndarray | None = None
    jerk_limit: np.ndarray | None = None
    noted: np.ndarray | None = None
    notes: list[str] = field(default_factory=list)

    def to_frame(self) -> pd.DataFrame:
        """The trace as a table: one row per sample ``t_0..t_N`` (``qdot``, its box and the
        scales NaN at ``t_N``), columns named as the module docstring says."""
        import pandas as pd

        N = self.qdot.shape[0]

        def padded(a: np.ndarray) -> np.ndarray:
            return np.vstack((a, np.full((1, a.shape[1]), np.nan)))

        cols: dict[str, object] = {
            "case": self.case_id,
            "strategy": self.strategy,
            "step": np.arange(N + 1),
            "t": self.t,
        }
        first = first_of_levels(self.priorities)  # scales are per level
        box = self.qdot.shape
        named = [("q", self.coordinate_names, self.q), ("qdot", self.joint_names, self.qdot),
                 ("qdot_min", self.joint_names, np.broadcast_to(self.lower, box)),
                 ("qdot_max", self.joint_names, np.broadcast_to(self.upper, box)),
                 ("error", self.task_names, self.error_norm),
                 ("tol", self.task_names, np.broadcast_to(self.tolerances, self.error_norm.shape)),
                 ("scale", [level_name(level) for level in first],
                  self.scales[:, list(first.values())])]  # fmt: skip
        for quantity, names, values in named:
            values = values if values.shape[0] == N + 1 else padded(values)
            cols.update({column(quantity, name): values[:, j] for j, name in enumerate(names)})
        cols["step_time_us"] = np.append(self.step_time * 1e6, np.nan)
        cols["failed"] = np.append(self.failed, False)
        return pd.DataFrame(cols)


def named_trace(frame: pd.DataFrame, task_names: Sequence[str], priorities: Sequence[int],
                joint_names: Sequence[str] | None = None) -> pd.DataFrame:  # fmt: skip
    """``frame`` with the index-named columns of results format 2 renamed as
    :meth:`Trace.to_frame` names them (as it is when it has none).

    ``task_names`` and ``priorities`` are the case's tasks in order (``error_k`` is task ``k``);
    ``joint_names`` name ``qdot_j`` and, when there are as many, ``q_j`` (default:
    ``joint1..``, the planar arm's; a free flyer's ``q_j`` keep their index, ``q[j]``). Format
    2 gave a scale per task (``scale_k``): the first task's of each level is kept. No ``tol``
    columns: format 2 did not save the tolerances.
    """
    indexed = {c: m for c in frame.columns if (m := INDEXED.fullmatch(str(c))) is not None}
    if not indexed:
        return frame
    nq = sum(m[1] == "q" for m in indexed.values())
    nv = sum(m[1] == "qdot" for m in indexed.values())
    joints = list(joint_names) if joint_names and len(joint_names) == nv else [
        f"joint{j + 1}" for j in range(nv)]  # fmt: skip
    coordinates = joints if nq == nv else [str(j + 1) for j in range(nq)]
    levels = {k: level_name(level) for level, k in first_of_levels(priorities).items()}
    names: dict[str, dict[int, str]] = {
        "q": dict(enumerate(coordinates)), "error": dict(enumerate(task_names)),
        **{q: dict(enumerate(joints)) for q in ("qdot", "qdot_min", "qdot_max")},
        "scale": levels}  # fmt: skip
    renamed, dropped = {}, []
    for c, m in indexed.items():
        quantity, i = m[1], int(m[2]) - 1
        if quantity == "scale" and i not in levels:  # kept for the first task of each level
            dropped.append(c)
        else:
            renamed[c] = column(quantity, names[quantity].get(i, str(i + 1)))
    return frame.drop(columns=dropped).rename(columns=renamed)


def first_of_levels(priorities: Sequence[int]) -> dict[int, int]:
    """``level -> index of its first task`` for the tasks' ``priorities``, levels in order."""
    first: dict[int, int] = {}
    for k, level in enumerate(priorities):
        first.setdefault(level, k)
    return first


def joint_names_of(record: Mapping[str, object]) -> list[str] | None:
    """The joint names of a case's record (its manifest entry or spec): its robot's, else those
    of its velocity limits; None when it gives neither."""
    robot = record.get("robot")
    names = robot.get("joint_names") if isinstance(robot, Mapping) else None
    limits = record.get("limits")
    velocity = limits.get("velocity") if isinstance(limits, Mapping) else None
    if names is None and isinstance(velocity, list):
        names = [v.get("name") for v in velocity if isinstance(v, Mapping)] or None
    return list(names) if names else None
