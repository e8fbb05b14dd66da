"""The simulator's compiled step on a pinocchio robot: pinocchio's kinematics, then one
compiled call for every task's error, Jacobian and desired velocity and the step's box
(:mod:`hqp_compare.kernels.robot_clik`), instead of a configuration object and a method call
per task and per step.

It takes the runs whose every task is a frame position, orientation or pose, a posture or a
centre of mass, with a constant target, on a :class:`~hqp_compare.robots.PinocchioRobot`
whose frame placements pinocchio keeps as one array (:meth:`~hqp_compare.robots.
PinocchioRobot.placement_table`); other runs take the tasks' methods. Both give the same bits
(``tests/test_robot_step.py``). The targets are read when the run starts: a target set again
during the run (from ``simulate``'s ``on_step``) is not seen by this step.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from ..kernels import robot_clik
from ..robots.limits import PositionLimitBox
from ..tasks.base import Task
from ..tasks.com import CenterOfMass
from ..tasks.frame import FrameOrientation, FramePose, FramePosition
from ..tasks.posture import Posture
from .case import Case

if TYPE_CHECKING:
    from ..robots.pinocchio_robot import PinocchioRobot

_KINDS = {FramePosition: robot_clik.FRAME_POSITION, FrameOrientation: robot_clik.FRAME_ORIENTATION,
          FramePose: robot_clik.FRAME_POSE, Posture: robot_clik.POSTURE,
          CenterOfMass: robot_clik.COM}  # fmt: skip


def _pinocchio_robot(case: Case) -> PinocchioRobot | None:
    """The case's robot if it is a :class:`PinocchioRobot` itself (not a subclass, whose
    kinematics or integration may be its own; without importing pinocchio for the others)."""
    module = sys.modules.get("hqp_compare.robots.pinocchio_robot")
    robot = case.robot
    if module is None or not isinstance(robot, module.PinocchioRobot):
        return None
    return robot if type(robot) is module.PinocchioRobot else None


def _posture_rows(task: Posture, robot: PinocchioRobot) -> list[int] | None:
    """The configuration coordinate of each row of a posture task, or None when a row is
    not a sum-integrated joint at ``nq - nv`` past its velocity coordinate (a curved or
    continuous joint, or a base kept in the rows)."""
    skip, offset = robot.nv - task.dim, robot.nq - robot.nv
    rows: list[int] = []
    for joint in robot.joints:
        if joint.idx_v + joint.nv <= skip:
            continue
        if joint.idx_v < skip or not joint.additive or joint.idx_q != joint.idx_v + offset:
            return None
        rows.extend(range(joint.idx_q, joint.idx_q + joint.nq))
    return rows if len(rows) == task.dim else None


def _task_rows(task: Task, robot: PinocchioRobot,
               support: np.ndarray) -> tuple[int, int, list[int], np.ndarray] | None:  # fmt: skip
    """``(kind, frame, index, target)`` of one task for :func:`~hqp_compare.kernels.
    robot_clik.evaluate_tasks` (its frame id or -1, the ``index`` of its rows, the target of
    its rows), marking in ``support`` (``(nv,)``) the columns of the joints that move its
    frame; None for a task the compiled step does not take."""
    kind = _KINDS.get(type(task))
    if kind is None or task.robot is not robot or not task.static or not task.target.size:
        return None
    if type(task).desired_velocity is not Task.desired_velocity:
        return None
    if isinstance(task, Posture):
        rows = _posture_rows(task, robot)
        if rows is None:
            return None
        return kind, -1, rows, task.desired(1.0)[rows]  # the target its error reads, t >= 0
    if isinstance(task, CenterOfMass):
        return kind, -1, ["xyz".index(axis) for axis in task.axes], task.target
    frame = task.frame_id  # type: ignore[attr-defined]
    model = robot.model
    for joint in model.supports[model.frames[frame].parentJoint][1:]:
        j = model.joints[joint]
        support[j.idx_v : j.idx_v + j.nv] = 1
    position = task.target[:3] if kind != robot_clik.FRAME_ORIENTATION else np.zeros(0)
    rotation = np.zeros(3 if kind != robot_clik.FRAME_POSITION else 0)
    return kind, frame, [0] * task.dim, np.concatenate((position, rotation))


def robot_step(case: Case, starts: np.ndarray, N: int,
               boxes: np.ndarray | None) -> tuple[Callable[..., bool], bool] | None:  # fmt: skip
    """``(step, boxed)``: the step of :func:`~hqp_compare.simulation.clik.simulate`'s loop
    (``step(i, H, Jprev, Jnew, u, fpar, ipar)``, the signature of its other steps; ``fpar``
    and ``ipar`` unused) for ``case`` with the task rows ``starts`` and ``N`` steps, and
    whether it writes the step's box into ``boxes`` itself (a :class:`PositionLimitBox`); None
    when the case is not one it takes (see the module).

    Its compiled calls are typed at step 0 (:meth:`~hqp_compare.kernels.backend.Kernel.
    typed_for`), so every call of a run must pass arrays of the types of the first: ``H`` the
    same, ``Jnew`` float64 ``(M, n)`` and ``u`` float64 ``(n,)``, both C-ordered (as
    ``simulate`` makes the strategy's command); another ``u`` would be misread."""
    robot = _pinocchio_robot(case)
    table = None if robot is None or not case.tasks else robot.placement_table()
    if robot is None or table is None:
        return None
    support = np.zeros((len(case.tasks), robot.nv), dtype=np.int64)
    rows = [_task_rows(task, robot, support[t]) for t, task in enumerate(case.tasks)]
    if any(row is None for row in rows):
        return None
    kinds, frames, index, targets = zip(*rows, strict=True)
    # (R_des, R^T) per orientation: R is stored by columns, so its 9 values row by row are R^T
    # (a C-contiguous view, as the tasks' frame_arrays give it: the same BLAS product)
    rotations = [(task.target_rotation, table[frame, :9].reshape(3, 3))
                 for task, frame in zip(case.tasks, frames, strict=True)
                 if isinstance(task, FrameOrientation | FramePose)]  # fmt: skip
    M, n, nq = int(starts[-1]), robot.nv, robot.nq
    box = case.step_box if boxes is not None and type(case.step_box) is PositionLimitBox else None
    lower = np.broadcast_to(np.asarray(case.lower, dtype=float), (n,))
    upper = np.broadcast_to(np.asarray(case.upper, dtype=float), (n,))
    if isinstance(box, PositionLimitBox) and boxes is not None:
        q_index, v_index, q_min, q_max, k = box.limit_arrays(case.dt)
    else:
        q_min = q_max = k = np.zeros(0)
        q_index = v_index = np.zeros(0, dtype=np.int64)
        boxes = np.zeros((2, 0, n))
    head = [n, nq, int(robot.additive), len(kinds), M, N, q_index.size]
    ipar = np.concatenate((head, kinds, frames, starts, support.ravel(), *index, q_index,
                           v_index)).astype(np.int64)  # fmt: skip
    feeds = [task.desired_velocity(0.0) for task in case.tasks]
    fpar = np.concatenate(([case.dt], *targets, *feeds, [task.gain for task in case.tasks],
                           lower, upper, q_min, q_max, k)).astype(float)  # fmt: skip
    used = sorted({f for f in frames if f >= 0})
    with_com = any(isinstance(task, CenterOfMass) for task in case.tasks)
    step = _stepper(robot, table, used, rotations, with_com, fpar, ipar, boxes, case.dt)
    return step, box is not None


def _stepper(robot: PinocchioRobot, table: np.ndarray, frame_ids: list[int],
             rotations: list[tuple[np.ndarray, np.ndarray]], with_com: bool, fpar: np.ndarray,
             ipar: np.ndarray, boxes: np.ndarray, dt: float) -> Callable[..., bool]:  # fmt: skip
    """The step itself (see :func:`robot_step`): pinocchio's joint Jacobians and the
    placements of the frames in ``frame_ids`` (one call per frame when they are few, one for
    all otherwise: the same products), the centre of mass with ``with_com``, the orientation
    errors' products ``R_des R^T`` of ``rotations`` (``(R_des, R^T)`` pairs; numpy's BLAS
    product, as the tasks'), then the compiled calls."""
    import pinocchio as pin

    model, data = robot.model, robot.data
    nq, n, M = robot.nq, robot.nv, int(ipar[4])
    # the compiled calls, typed at step 0 for the run's arrays (every later call passes them
    # or their like: a new ``Jnew``, the command ``u``, float64 and C-ordered)
    record: Callable[..., int] = robot_clik.record_step.compiled
    evaluate: Callable[..., None] = robot_clik.evaluate_tasks.compiled
    integrate, com_jacobian = pin.integrate, pin.jacobianCenterOfMass
    joint_jacobians = pin.computeJointJacobians
    frame_placements, frame_placement = pin.updateFramePlacements, pin.updateFramePlacement
    one_by_one = len(frame_ids) * FEW_FRAMES <= len(robot.frames)
    products = np.zeros((max(len(rotations), 1), 3, 3))
    # (R_des, R^T, the product's slot) per orientation task
    factors = [(R_des, Rt, products[s]) for s, (R_des, Rt) in enumerate(rotations)]
    com, Jcom = robot.com_arrays() if with_com else (np.zeros(3), np.zeros((3, n)))
    Jo = robot.joint_jacobians()
    additive = robot.additive
    q = np.empty(nq)  # q_i, contiguous and owned: what pinocchio reads fastest
    cq = slice(0, nq)
    JU = np.zeros((0, M))  # the rows J_{i-1} u of the run's history (its columns ``J qdot``)

    def step(i: int, H: np.ndarray, Jprev: np.ndarray, Jnew: np.ndarray, u: np.ndarray,
             _fpar: None = None, _ipar: None = None) -> bool:  # fmt: skip
        nonlocal JU, q, record, evaluate
        if i > 0:
            if not record(i, H, u, q, fpar, ipar):
                return False
            Jprev.dot(u, JU[i - 1])  # the BLAS product of the tasks' path: the same bits
            if not additive:
                q = integrate(model, H[i - 1, cq], u * dt)
                H[i, cq] = q
        else:
            JU = H[:, nq + n + 2 * M : nq + n + 3 * M]
            q[:] = H[0, cq]
            record = robot_clik.record_step.typed_for(1, H, u, q, fpar, ipar)
            evaluate = robot_clik.evaluate_tasks.typed_for(i, H, Jnew, fpar, ipar, Jo, table,
                                                           products, com, Jcom, boxes)
        joint_jacobians(model, data, q)
        if one_by_one:
            for f in frame_ids:
                frame_placement(model, data, f)
        else:
            frame_placements(model, data)
        robot.invalidate()
        if with_com:
            com_jacobian(model, data, False)
        for R_des, Rt, product in factors:
            R_des.dot(Rt, product)  # R_des R^T, the tasks' BLAS product
        evaluate(i, H, Jnew, fpar, ipar, Jo, table, products, com, Jcom, boxes)
        return True

    return step


#: Placements are updated one frame at a time when the tasks use at most one frame in this
#: many (pinocchio's call for every frame costs about as much as eight calls for one).
FEW_FRAMES = 8
