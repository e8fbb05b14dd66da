"""The URDF-robot cases of the benchmark (panda, talos, or any model or URDF) and the timing
of their robot side.

The *robot side* of a step, as the issue's target defines it, is what the simulator asks of the
robot and the tasks for step ``i``: the kinematics of ``q_i`` (``robot.configuration``), every
task's error ``e_k`` and Jacobian ``J_k`` (written into stacked arrays, as the simulator writes
its history), and the step's velocity box with the position limits folded in
(``case.step_box``). The simulator does not time these calls apart, so
:func:`robot_side_times` replays them, step by step, on the configurations a run visited
(``trace.q``), timing each step with ``time.perf_counter``: the same calls on the same values,
without the strategy in between (so with warmer caches). Where the simulator's compiled robot
step takes the case (:mod:`~hqp_compare.simulation.robot_step`) that step is replayed, with
the bookkeeping and integration of the previous step and the desired velocities it also does;
otherwise those (a further 1-2 us) are left out.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..kernels import backend
from ..robots.limits import PositionLimitBox, velocity_limits
from ..simulation import Case, Trace
from ..simulation.robot_step import robot_step
from ..tasks import make_task

if TYPE_CHECKING:
    from ..robots.pinocchio_robot import PinocchioRobot

#: Time step of the robot cases [s] (the planar benchmark's).
DT = 1e-3
#: Median robot-side time per step [us] the issue asks for, per robot case.
ROBOT_SIDE_TARGETS: dict[str, float] = {"panda": 20.0, "talos": 50.0}
#: Panda's initial configuration [rad] (that of ``scenarios/panda.toml``) and the displacement
#: [rad] to the configuration whose forward kinematics give the targets.
PANDA_Q0 = (0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8)
PANDA_GOAL = (0.3, 0.25, -0.3, 0.35, 0.2, -0.25, 0.3)
#: Talos's left-arm joints and their displacement [rad] for the hand's target.
TALOS_ARM = {"arm_left_1_joint": 0.3, "arm_left_2_joint": 0.3, "arm_left_4_joint": -0.4,
             "arm_left_5_joint": 0.2}  # fmt: skip


def panda_case() -> Case:
    """Panda (7 joints, fingers locked): hand pose (gain 20) > elbow position (``panda_link4``,
    gain 10) > posture (gain 2), targets from the forward kinematics of ``q0 + PANDA_GOAL`` (so
    all are met there; the elbow's origin stays on a sphere about the shoulder, so its position
    task has rank 2), velocity limits x0.3, position limits on, T = 1 ms."""
    from ..robots import load_robot

    robot = load_robot("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    q0 = np.array(PANDA_Q0)
    goal = robot.configuration(q0 + np.array(PANDA_GOAL))
    tasks = [
        make_task(robot, "frame_pose", name="hand pose", frame="panda_hand_tcp", gain=20.0),
        make_task(robot, "frame_position", name="elbow position", frame="panda_link4",
                  gain=10.0),
        make_task(robot, "posture", name="posture", gain=2.0),
    ]  # fmt: skip
    for task in tasks:
        task.set_target(task.value(goal), None)
    return _case("panda", robot, q0, tasks, [1, 2, 3], scale=0.3)


def talos_case() -> Case:
    """Talos (free-flyer, 38 velocity coordinates) from ``half_sitting``: both feet's poses held
    (one level, gain 10) > centre of mass on the ground plane held (``com``, ``axes = "xy"``,
    gain 10) > left-hand pose (gain 10) to its pose with the left arm moved by
    :data:`TALOS_ARM` > posture to ``half_sitting`` (gain 1); velocity limits x0.5, position
    limits on, T = 1 ms."""
    from ..robots import load_robot

    robot = load_robot("talos")
    q0 = robot.reference()
    goal = q0.copy()
    for name, offset in TALOS_ARM.items():
        goal[robot.joint(name).idx_q] += offset
    start = robot.configuration(q0)
    tasks = [
        *(make_task(robot, "frame_pose", name=f"{side} foot", frame=f"{side}_sole_link",
                    gain=10.0) for side in ("left", "right")),
        make_task(robot, "com", name="com xy", axes="xy", gain=10.0),
        make_task(robot, "frame_pose", name="left hand pose", frame="gripper_left_base_link",
                  gain=10.0),
        make_task(robot, "posture", name="posture", gain=1.0),
    ]  # fmt: skip
    for task in tasks[:3] + tasks[4:]:
        task.set_target(task.value(start), None)
    tasks[3].set_target(tasks[3].value(robot.configuration(goal)), None)
    return _case("talos", robot, q0, tasks, [1, 1, 2, 3, 4], scale=0.5)


def _case(name, robot, q0, tasks, priorities, scale: float) -> Case:
    """A case of ``robot`` with its model's velocity limits times ``scale`` and the position
    box (gain 0.5)."""
    limit = velocity_limits(robot, None, scale).limit
    return Case(id=name, robot=robot, q0=q0, tasks=tasks, lower=-limit, upper=limit, dt=DT,
                horizon=1.0, priorities=priorities, step_box=PositionLimitBox(robot),
                limits={"velocity_scale": scale, "position": True})  # fmt: skip


#: The robot cases by name.
ROBOT_CASES: dict[str, Callable[[], Case]] = {"panda": panda_case, "talos": talos_case}
#: Displacement [rad or m] of each joint of the tip's chain to the target configuration of a
#: :func:`model_case` (at most a quarter of the joint's position range).
MODEL_STEP = 0.2


def tip_frame(robot: PinocchioRobot) -> str:
    """The frame at the end of the model's longest chain (most joints from the root; the last
    such frame in model order): an arm's end effector."""
    model = robot.model
    depth = [len(model.supports[frame.parentJoint]) for frame in model.frames]
    deepest = max(range(len(depth)), key=lambda i: (depth[i], i))
    return str(model.frames[deepest].name)


def model_case(robot: PinocchioRobot, name: str | None = None) -> Case:
    """A case of any URDF robot: the pose of its :func:`tip_frame` (gain 10) > posture (gain
    1), from the default reference configuration to the kinematics of the tip's chain moved
    by :data:`MODEL_STEP` on each joint (towards the middle of its position range, at most a
    quarter of it; so both tasks are met there); velocity limits x0.5, position limits on,
    T = 1 ms."""
    q0 = robot.reference()
    goal = q0.copy()
    model = robot.model
    tip = tip_frame(robot)
    lower, upper = robot.position_lower, robot.position_upper
    for joint in model.supports[model.frames[robot.frame_id(tip)].parentJoint]:
        j = model.joints[joint]
        if j.nq == 1 and j.nv == 1:
            i = j.idx_q
            bounded = np.isfinite(upper[i] - lower[i])
            step = min(MODEL_STEP, (upper[i] - lower[i]) / 4) if bounded else MODEL_STEP
            goal[i] += step if not bounded or q0[i] <= (lower[i] + upper[i]) / 2 else -step
    tasks = [make_task(robot, "frame_pose", name=f"{tip} pose", frame=tip, gain=10.0),
             make_task(robot, "posture", name="posture", gain=1.0)]  # fmt: skip
    at_goal = robot.configuration(goal)
    for task in tasks:
        task.set_target(task.value(at_goal), None)
    return _case(name or robot.name, robot, q0, tasks, [1, 2], scale=0.5)


def robot_case(name: str) -> Case:
    """The bench case ``name``: one of :data:`ROBOT_CASES`, else a :func:`model_case` of the
    example-robot-data robot ``name`` (:func:`~hqp_compare.robots.known_robots`) or of the URDF
    file at the path ``name`` (ending in ``.urdf``); a RobotError names what it cannot load."""
    if name in ROBOT_CASES:
        return ROBOT_CASES[name]()
    from ..robots import load_robot, load_urdf

    if name.endswith(".urdf"):
        return model_case(load_urdf(Path(name)), Path(name).stem)
    return model_case(load_robot(name), name)


def robot_side_times(case: Case, trace: Trace) -> np.ndarray:
    """Wall time [s] of the robot side of each of the ``N`` steps of ``trace`` (a run of
    ``case``), shape ``(N,)``, replayed as the module doc says: through the simulator's
    compiled step when it takes the case (:mod:`~hqp_compare.simulation.robot_step`, the
    bookkeeping and integration of the previous step included), else through the tasks'
    methods."""
    N = trace.qdot.shape[0]
    starts = np.cumsum([0] + [task.dim for task in case.tasks]).astype(np.int64)
    boxes = np.empty((2, N, case.robot.nv)) if case.step_box is not None else None
    compiled = robot_step(case, starts, N, boxes) if backend.get_backend() == "numba" else None
    if compiled is not None:
        return _compiled_times(case, trace, compiled, starts)
    robot, tasks, dt = case.robot, case.tasks, case.dt
    lower, upper = np.asarray(case.lower, float), np.asarray(case.upper, float)
    box = case.step_box
    blocks = list(zip(tasks, starts[:-1], starts[1:], strict=True))
    errors, jacobian = np.empty(starts[-1]), np.empty((starts[-1], robot.nv))
    clock = time.perf_counter
    times = np.empty(N)
    zero = np.zeros(robot.nv)
    if box is not None:
        box.reset()
    for i in range(N):
        q, t = trace.q[i], i * dt
        start = clock()
        config = robot.configuration(q)
        for task, a, b in blocks:
            errors[a:b] = task.error(config, t)
            jacobian[a:b] = task.jacobian(config)
        if box is not None:
            box.box(q, trace.qdot[i - 1] if i else zero, lower, upper, dt)
        times[i] = clock() - start
    return times


def _compiled_times(case: Case, trace: Trace, compiled: tuple[Callable[..., bool], bool],
                    starts: np.ndarray) -> np.ndarray:  # fmt: skip
    """:func:`robot_side_times` through the simulator's compiled step ``compiled``: step ``i``
    from the recorded ``q_{i-1}`` and ``qdot_{i-1}`` (a box the step does not write itself
    is computed as the simulator does)."""
    step, boxed = compiled
    robot, N, M = case.robot, trace.qdot.shape[0], int(starts[-1])
    H = np.zeros((N + 1, robot.nq + robot.nv + 3 * M))
    H[:, : robot.nq] = trace.q
    lower, upper = np.asarray(case.lower, float), np.asarray(case.upper, float)
    box = None if boxed else case.step_box
    if box is not None:
        box.reset()
    Jprev, u = np.zeros((M, robot.nv)), np.zeros(robot.nv)
    clock = time.perf_counter
    times = np.empty(N)
    for i in range(N):
        Jnew = np.empty((M, robot.nv))
        start = clock()
        step(i, H, Jprev, Jnew, u)
        if box is not None:
            box.box(H[i, : robot.nq], u, lower, upper, case.dt)
        times[i] = clock() - start
        Jprev, u = Jnew, trace.qdot[i]
    return times
