"""Set-ups that mislead: one-line warnings about a case before it runs, and about a tasks
table after. A warning is not an error: the run goes on.

Checks of a :class:`~hqp_compare.simulation.case.Case` (:func:`case_warnings`), at ``q0``:

- no null space left: the stacked Jacobians ``[J_1; ...; J_k]`` of the levels ``1..k`` have
  rank ``nv`` while levels below ``k`` exist, so those can act only where the levels above
  are already met (a 6-D pose on a 6-DOF arm);
- ``q0`` on or outside a position limit (within :data:`ON_LIMIT_TOL`): with the position limits
  folded into the step box that joint may only move away from the limit, which stalls a
  strategy that keeps directions (``alpha``, ``sns``) when the tasks need the other way;
- a position target out of reach: its distance from the chain's root exceeds the length of
  the chain, ``sum_i |p_{i+1} - p_i|`` over the joint origins from the root joint to the
  frame (constant on revolute and spherical joints; a planar arm: the sum of its link
  lengths up to the link). Chains with a moving root or prismatic joints are not checked.

Check of the tables (:func:`direction_warnings`): a task active at some step (not met from
``t = 0`` on) of a run that finished, whose ``direction_error`` is NaN, i.e. ``J_k qdot`` or its
request was zero at every active step.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from typing import TYPE_CHECKING, cast

import numpy as np

from ..kernels.backend import use_backend
from ..robots.planar_arm import PlanarArm
from ..tasks import FramePose, FramePosition, PointPosition, Task
from .case import Case

if TYPE_CHECKING:
    import pandas as pd

    from ..robots.pinocchio_robot import PinocchioRobot

#: A coordinate within this distance [rad or m] of a position limit is on it.
ON_LIMIT_TOL = 1e-6
#: Target samples over the horizon for the reach check (a moving target may leave the reach).
REACH_SAMPLES = 101
#: Warnings listed for a folder; the rest are counted.
MAX_WARNINGS = 10


def case_warnings(case: Case) -> list[str]:
    """The warnings of ``case`` at ``q0``: no null space left, ``q0`` on a position limit, a
    target out of reach (see the module's docstring).

    Computed with the kernels' Python source (the numpy backend): the process that checks the
    cases before handing the runs to its workers then never imports numba (0.4-0.6 s, before
    the first run's compile stage can start), for a few Jacobians at ``q0``."""
    with use_backend("numpy"):
        return [*_null_space(case), *_on_limits(case), *_out_of_reach(case)]


def _null_space(case: Case) -> Iterator[str]:
    """The first level whose stacked Jacobians with the levels above have rank ``nv``, when
    levels below it exist."""
    config = case.robot.configuration(case.q0)
    levels = case.levels()
    rows: list[np.ndarray] = []
    for n, level in enumerate(levels[:-1]):
        rows += [case.tasks[k].jacobian(config) for k in level]
        rank = int(np.linalg.matrix_rank(np.vstack(rows)))
        if rank >= case.robot.nv:
            below = sum(len(lower) for lower in levels[n + 1 :])
            names = ", ".join(repr(case.tasks[k].name) for k in level)
            first, this = case.priorities[0], case.priorities[level[0]]
            yield (f"priority {this} ({names}) leaves no null space for the {below} task(s) "
                   f"below it: the stacked Jacobians of priorities {first}..{this} have rank "
                   f"{rank} = nv at q0, so a strict hierarchy gives the lower tasks no motion "
                   "of their own")
            return


def _on_limits(case: Case) -> Iterator[str]:
    """The position-limited coordinates of ``q0`` on or outside their limits."""
    robot = case.robot
    v_index, q_index = robot.limited_v_index, robot.limited_q_index
    if v_index is None or q_index is None:
        v_index = q_index = np.flatnonzero(robot.position_limited)
    folded = case.step_box is not None
    for v, i in zip(v_index, q_index, strict=True):
        q = float(case.q0[i])
        for side, limit, gap in (("lower", robot.position_lower[i], q - robot.position_lower[i]),
                                 ("upper", robot.position_upper[i], robot.position_upper[i] - q)):
            if gap > ON_LIMIT_TOL:
                continue
            where = "on" if gap >= -ON_LIMIT_TOL else "outside"
            effect = (": the step box lets it move only away from that limit" if folded
                      else " (position limits are not in the step box)")  # fmt: skip
            yield (f"q0 puts joint {robot.joint_names[v]} {where} its {side} position limit "
                   f"({q:.6g}, limit {limit:.6g}){effect}")


def _out_of_reach(case: Case) -> Iterator[str]:
    """The position targets farther from their chain's root than the chain is long."""
    times = np.linspace(0.0, case.horizon, REACH_SAMPLES)
    for task in case.tasks:
        reach = chain_reach(task)
        if reach is None:
            continue
        root, length, name = reach
        dim = root.size
        far = [(t, float(np.linalg.norm(task.desired(t)[:dim] - root))) for t in times]
        t, distance = max(far, key=lambda item: item[1])
        if distance > length:
            when = "" if task.static else f" at t = {t:.3g} s"
            yield (f"task {task.name!r} is out of reach: its target{when} is {distance:.4g} m "
                   f"from {name}, which the chain reaches at most {length:.4g} m from")


def chain_reach(task: Task) -> tuple[np.ndarray, float, str] | None:
    """``(root, length, root name)`` of the kinematic chain that carries ``task``'s position
    target: the point every reachable target lies within ``length`` [m] of; None for a task
    without a position target or a chain that is not checked (moving root, prismatic joint)."""
    if isinstance(task, PointPosition) and isinstance(task.robot, PlanarArm):
        return np.zeros(2), float(task.robot.link_lengths[: task.link].sum()), "the arm's base"
    if not isinstance(task, (FramePosition, FramePose)):
        return None
    model = cast("PinocchioRobot", task.robot).model  # frame tasks exist on URDF robots only
    frame = model.frames[task.frame_id]
    chain, joint = [], int(frame.parentJoint)
    while joint > 0:
        chain.append(joint)
        joint = int(model.parents[joint])
    if not chain:  # a frame on the fixed world: nothing moves it
        return None
    if not all(model.joints[j].shortname().startswith(("JointModelR", "JointModelSpherical"))
               for j in chain):  # fmt: skip
        return None  # a free flyer or a prismatic joint moves the root or stretches the chain
    root = chain[-1]
    length = float(np.linalg.norm(frame.placement.translation)) + sum(
        float(np.linalg.norm(model.jointPlacements[j].translation)) for j in chain[:-1])
    origin = np.array(model.jointPlacements[root].translation, dtype=float)
    return origin, length, f"joint {model.names[root]}"


def direction_warnings(tasks: pd.DataFrame, runs: pd.DataFrame) -> list[str]:
    """One warning per strategy and task whose ``direction_error`` is NaN in some run where
    the task was active (not met from ``t = 0`` on), in the table's order; the (case,
    strategy) pairs with a failed run in ``runs`` are left out (their failure is said)."""
    failed = runs.loc[runs["status"] != "ok", ["case", "strategy"]].drop_duplicates()
    tasks = tasks.merge(failed, on=["case", "strategy"], how="left", indicator=True)
    tasks = tasks[tasks["_merge"] == "left_only"]
    if tasks.empty:
        return []
    never_active = tasks["converged"].fillna(False).astype(bool) & (tasks["convergence_time"] == 0)
    undefined = tasks["direction_error"].isna() & ~never_active
    out = []
    for (strategy, task), group in tasks[undefined].groupby(["strategy", "task"], sort=False):
        runs = int(((tasks["strategy"] == strategy) & (tasks["task"] == task)).sum())
        cases = ", ".join(dict.fromkeys(str(c) for c in group["case"]))
        out.append(f"{strategy}: the direction error of task {task!r} is undefined in "
                   f"{len(group)}/{runs} run(s) ({cases}): the task was active but its "
                   "achieved velocity J qdot stayed zero (a run that never moved it)")  # fmt: skip
    return out


def _listed(value: object) -> list[object]:
    return list(value) if isinstance(value, list) else []


def folder_warnings(manifest: Mapping[str, object], case_specs: Iterable[Mapping[str, object]],
                    tasks: pd.DataFrame, runs: pd.DataFrame,
                    limit: int = MAX_WARNINGS) -> list[str]:  # fmt: skip
    """The warnings of a results folder: those recorded with its cases (in each spec of
    ``cases.jsonl``, else in the single case's manifest record), prefixed by the case id in a
    suite, then :func:`direction_warnings` of the tables; the first ``limit``, then a count of
    the rest."""
    scenario = dict(manifest.get("scenario") or {})  # type: ignore[call-overload]
    specs = list(case_specs) or [dict(scenario.get("case") or {})]
    several = int(scenario.get("cases") or 0) > 1
    found = [f"case {spec.get('id')}: {w}" if several else str(w)
             for spec in specs for w in _listed(spec.get("warnings"))]  # fmt: skip
    # once each: a case run at several sweep points may repeat its warnings
    found = list(dict.fromkeys([*found, *direction_warnings(tasks, runs)]))
    if len(found) > limit:
        return [*found[:limit], f"... and {len(found) - limit} more warning(s)"]
    return found
