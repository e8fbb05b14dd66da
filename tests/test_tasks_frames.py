"""Tasks on URDF robots: Jacobians by finite differences along integrate, errors, targets,
trajectories."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from hqp_compare.errors import RobotError  # noqa: E402
from hqp_compare.robots import load_robot, load_urdf  # noqa: E402
from hqp_compare.tasks import FrameOrientation, FramePose, Joints, Posture, make_task  # noqa: E402
from hqp_compare.tasks.trajectory import make_trajectory  # noqa: E402

DATA = Path(__file__).resolve().parent / "data"
#: robot -> (end-effector frame, a joint subset for the joints task)
SETUPS = {
    "panda": ("panda_hand_tcp", ["panda_joint2", "panda_joint4", "panda_finger_joint2"]),
    "ur5": ("tool0", ["shoulder_pan_joint", "wrist_3_joint"]),
    "xarm7": ("link_eef", ["joint1", "joint7"]),
    "kinova": ("j2s6s200_end_effector", ["j2s6s200_joint_1", "j2s6s200_joint_2"]),
    "talos": ("left_sole_link", ["root_joint", "arm_left_4_joint"]),
    "g1": ("left_rubber_hand", ["root_joint", "left_knee_joint", "waist_yaw_joint"]),
    "three_link": ("tool", ["elbow", "wrist"]),
}


@pytest.fixture(scope="module")
def robots():
    out = {name: load_robot(name) for name in SETUPS if name != "three_link"}
    out["three_link"] = load_urdf(DATA / "three_link.urdf", srdf=DATA / "three_link.srdf",
                                  reference="ready")  # fmt: skip
    return out


def tasks_on(robot, frame, joints):
    kw = {"gain": 1.0}
    tasks = [
        make_task(robot, "frame_position", name="p", frame=frame, **kw),
        make_task(robot, "frame_orientation", name="o", frame=frame, **kw),
        make_task(robot, "frame_pose", name="pose", frame=frame, **kw),
        make_task(robot, "com", name="com", **kw),
        make_task(robot, "com", name="com_xy", axes="xy", **kw),
        make_task(robot, "joints", name="j", joints=joints, **kw),
        make_task(robot, "posture", name="post", **kw),
    ]
    if robot.base_nv:
        tasks.append(make_task(robot, "posture", name="post_base", include_base=True, **kw))
    return tasks


def rotation(quat_xyzw):
    return pin.Quaternion(np.asarray(quat_xyzw)).matrix()


def tangent(task, robot, a, b):
    """``b (-) a`` in the task's tangent space, for values ``a``, ``b`` of the task."""
    if isinstance(task, FrameOrientation):
        return pin.log3(rotation(b) @ rotation(a).T)
    if isinstance(task, FramePose):
        return np.concatenate((b[:3] - a[:3], pin.log3(rotation(b[3:]) @ rotation(a[3:]).T)))
    if isinstance(task, Posture):
        return robot.difference(a, b)[task.robot.nv - task.dim :]
    if isinstance(task, Joints):
        qa, qb = robot.neutral(), robot.neutral()
        qa[task._q_index], qb[task._q_index] = a, b
        return robot.difference(qa, qb)[task._v_index]
    return b - a


@pytest.mark.parametrize("name", list(SETUPS))
def test_jacobians_are_derivatives_of_the_values_along_integrate(robots, rng, name):
    robot = robots[name]
    frame, joints = SETUPS[name]
    tasks = tasks_on(robot, frame, joints)
    h = 1e-6
    for _ in range(3):
        q = robot.integrate(robot.reference(), rng.uniform(-0.3, 0.3, robot.nv), 1.0)
        config = robot.configuration(q)
        for _ in range(2):
            v = rng.normal(size=robot.nv)
            plus = robot.configuration(robot.integrate(q, v, h))
            values_plus = [t.value(plus) for t in tasks]
            minus = robot.configuration(robot.integrate(q, v, -h))
            values_minus = [t.value(minus) for t in tasks]
            for task, a, b in zip(tasks, values_minus, values_plus, strict=True):
                J = task.jacobian(config)
                assert J.shape == (task.dim, robot.nv), task.name
                if getattr(task, "_curved", False):
                    continue  # J is the error's derivative there: the next test
                fd = tangent(task, robot, a, b) / (2 * h)
                np.testing.assert_allclose(J @ v, fd, atol=1e-7 * (1 + np.abs(fd).max()),
                                           err_msg=f"{name} {task.name}")  # fmt: skip


@pytest.mark.parametrize("name", ["talos", "g1", "kinova"])
def test_joint_space_jacobians_are_derivatives_of_the_errors(robots, rng, name):
    """``de/dt = -J v`` for posture and joints tasks far from their targets, free-flyer and
    continuous joints included (the identity is exact only at ``e = 0`` on a free-flyer),
    and the norm rate the simulator reports is the finite difference of ``|e|``."""
    robot = robots[name]
    q_des = robot.integrate(robot.reference(), rng.uniform(-0.8, 0.8, robot.nv), 1.0)
    joints = [j.name for j in robot.joints[:2]]
    tasks = [make_task(robot, "posture", name="post", target=q_des),
             make_task(robot, "joints", name="j", joints=joints, target=np.concatenate(
                 [q_des[j.idx_q : j.idx_q + j.nq] for j in robot.joints[:2]]))]  # fmt: skip
    if robot.base_nv:
        tasks.append(make_task(robot, "posture", name="base", target=q_des, include_base=True))
        assert tasks[1]._curved and tasks[2]._curved
    h = 1e-6
    for _ in range(4):
        q = robot.integrate(robot.reference(), rng.uniform(-0.8, 0.8, robot.nv), 1.0)
        v = rng.normal(size=robot.nv)
        config = robot.configuration(q)
        plus = robot.configuration(robot.integrate(q, v, h))
        minus = robot.configuration(robot.integrate(q, v, -h))
        for task in tasks:
            e, J = task.error(config, 0.0), task.jacobian(config)
            assert J.shape == (task.dim, robot.nv), task.name
            fd = (task.error(plus, 0.0) - task.error(minus, 0.0)) / (2 * h)
            np.testing.assert_allclose(-J @ v, fd, atol=1e-7 * (1 + np.abs(fd).max()),
                                       err_msg=f"{name} {task.name}")  # fmt: skip
            norms = [np.linalg.norm(task.error(c, 0.0)) for c in (plus, minus)]
            assert (norms[0] - norms[1]) / (2 * h) == pytest.approx(
                -e @ (J @ v) / np.linalg.norm(e), rel=1e-6, abs=1e-9), task.name


@pytest.mark.parametrize("name", ["panda", "talos"])
def test_errors_vanish_at_the_start_and_point_to_the_target(robots, rng, name):
    robot = robots[name]
    frame, joints = SETUPS[name]
    tasks = tasks_on(robot, frame, joints)
    q0 = robot.reference()
    start = robot.configuration(q0)
    for task in tasks:
        task.set_target_from(start)
        np.testing.assert_allclose(task.error(start, 0.0), 0, atol=1e-12, err_msg=task.name)
    q = robot.integrate(q0, rng.uniform(-0.2, 0.2, robot.nv), 1.0)
    config = robot.configuration(q)
    for task in tasks:
        # one small step along J^+ e reduces |e| at rate |e| (the first-order model)
        e, J = task.error(config, 0.0), task.jacobian(config)
        v = np.linalg.lstsq(J, e, rcond=None)[0]
        h = 1e-6
        after = task.error(robot.configuration(robot.integrate(q, v, h)), 0.0)
        rate = (np.linalg.norm(after) - np.linalg.norm(e)) / h
        assert rate == pytest.approx(-np.linalg.norm(e), rel=1e-4, abs=1e-8), task.name


def test_orientation_error_decays_exponentially_under_clik(robots):
    robot = load_robot("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    task = make_task(robot, "frame_orientation", name="o", frame="panda_hand_tcp", gain=2.0,
                     offset_rpy=[0.8, -0.5, 1.2], offset_frame="local")  # fmt: skip
    q = robot.reference()
    task.set_target_from(robot.configuration(q))
    e0 = np.linalg.norm(task.error(robot.configuration(q), 0.0))
    assert e0 > 1.0
    dt, steps = 1e-3, 1000
    for _ in range(steps):
        config = robot.configuration(q)
        v = np.linalg.pinv(task.jacobian(config)) @ (task.gain * task.error(config, 0.0))
        q = robot.integrate(q, v, dt)
    e = np.linalg.norm(task.error(robot.configuration(q), 0.0))
    assert e == pytest.approx(e0 * np.exp(-task.gain * dt * steps), rel=5e-3)


def test_targets_absolute_relative_and_rpy(robots):
    robot = robots["ur5"]
    q = robot.reference()
    config = robot.configuration(q)
    fid = robot.frame_id("tool0")
    R0, p0 = config.frame_placement(fid)
    rpy = np.array([0.1, -0.2, 0.3])
    Roff = pin.rpy.rpyToMatrix(rpy)
    world = make_task(robot, "frame_pose", name="w", frame="tool0", offset=[0.1, 0, 0],
                      offset_rpy=rpy)  # fmt: skip
    local = make_task(robot, "frame_pose", name="l", frame="tool0", offset=[0.1, 0, 0],
                      offset_rpy=rpy, offset_frame="local")  # fmt: skip
    for task in (world, local):
        task.set_target_from(config)
    np.testing.assert_allclose(world.target[:3], p0 + [0.1, 0, 0])
    np.testing.assert_allclose(rotation(world.target[3:]), Roff @ R0, atol=1e-12)
    np.testing.assert_allclose(local.target[:3], p0 + R0 @ [0.1, 0, 0])
    np.testing.assert_allclose(rotation(local.target[3:]), R0 @ Roff, atol=1e-12)
    absolute = make_task(robot, "frame_pose", name="a", frame="tool0", position=p0, rpy=rpy)
    np.testing.assert_allclose(rotation(absolute.target[3:]), Roff, atol=1e-12)
    assert absolute.error_parts(config, 0.0)[0] == pytest.approx(0, abs=1e-12)
    # the orientation error is the world rotation vector from R0 to Roff
    np.testing.assert_allclose(absolute.error(config, 0.0)[3:], pin.log3(Roff @ R0.T))
    rebuilt = make_task(robot, **absolute.spec())
    np.testing.assert_allclose(rebuilt.error(config, 0.0), absolute.error(config, 0.0))


def test_pose_tolerances_are_separate(robots):
    robot = robots["ur5"]
    config = robot.configuration(robot.reference())
    task = make_task(robot, "frame_pose", name="pose", frame="tool0", offset=[0.002, 0, 0],
                     tolerance={"position": 1e-3, "orientation": 1e-2})  # fmt: skip
    task.set_target_from(config)
    assert task.tolerance == 1e-3
    position, orientation = task.error_parts(config, 0.0)
    assert position == pytest.approx(0.002) and orientation == pytest.approx(0, abs=1e-12)
    assert not task.met(config, 0.0)
    assert task.spec()["tolerance"] == {"position": 1e-3, "orientation": 1e-2}


def test_posture_leaves_the_base_out_unless_asked(robots):
    robot = robots["talos"]
    q0 = robot.reference()
    post = make_task(robot, "posture", name="post", reference="half_sitting")
    full = make_task(robot, "posture", name="full", target=q0, include_base=True)
    assert (post.dim, full.dim) == (32, 38)
    q = robot.integrate(q0, np.r_[np.ones(6), np.zeros(32)], 1.0)  # move the base only
    np.testing.assert_allclose(post.error(robot.configuration(q), 0.0), 0, atol=1e-12)
    assert np.linalg.norm(full.error(robot.configuration(q), 0.0)) > 1


@pytest.mark.parametrize("name", ["panda", "talos"])
def test_a_static_posture_error_is_that_of_its_desired_configuration(robots, rng, name):
    """The error's shortcut for a target that does not move gives what ``difference(q,
    desired(t))`` gives, to the bit (a target with -0.0 entries too), and a moving target
    still moves."""
    robot = robots[name]
    target = robot.reference()
    target[-2:] = -0.0
    tasks = [
        make_task(robot, "posture", name="post", target=target),
        make_task(robot, "posture", name="full", target=target, include_base=True),
    ]
    if robot.nq == robot.nv:
        rate = rng.uniform(-1, 1, robot.nv)
        tasks.append(make_task(robot, "posture", name="go", target=target, target_velocity=rate))
    config = robot.configuration(
        robot.integrate(robot.reference(), rng.uniform(-0.3, 0.3, robot.nv), 1.0)
    )
    for task in tasks:
        for t in (0.0, -0.0, 1e-3, 0.5, -0.25, np.inf):
            with np.errstate(invalid="ignore"):  # a rate of 0 times inf
                e = robot.difference(config.q, task.desired(t))[robot.nv - task.dim :]
                assert task.error(config, t).tobytes() == e.tobytes()


def test_joints_on_a_continuous_joint(robots):
    robot = robots["kinova"]
    task = make_task(robot, "joints", name="j", joints=["j2s6s200_joint_1"], offset=[0.5])
    q0 = robot.reference()
    task.set_target_from(robot.configuration(q0))
    assert task.target_size == 2 and task.dim == 1
    np.testing.assert_allclose(task.error(robot.configuration(q0), 0.0), [0.5], atol=1e-12)


def test_trajectories_and_their_feed_forward(robots):
    robot = robots["panda"]
    config = robot.configuration(robot.reference())
    circle = make_task(robot, "frame_position", name="c", frame="panda_hand_tcp",
                       trajectory={"type": "circle", "radius": 0.1, "rate": 2.0,
                                   "normal": [0, 1, 1]})  # fmt: skip
    circle.set_target_from(config)
    p0 = config.frame_placement(robot.frame_id("panda_hand_tcp"))[1]
    np.testing.assert_allclose(circle.desired(0.0), p0, atol=1e-15)  # starts where the frame is
    h = 1e-6
    for t in (0.0, 0.3, 1.7):
        fd = (circle.desired(t + h) - circle.desired(t - h)) / (2 * h)
        np.testing.assert_allclose(circle.desired_velocity(t), fd, atol=1e-8)
        centre = np.asarray(circle.trajectory.centre)
        assert np.linalg.norm(circle.desired(t) - centre) == pytest.approx(0.1)
        assert (circle.desired(t) - centre) @ [0, 1, 1] == pytest.approx(0, abs=1e-12)
    with pytest.raises(RobotError, match="desired_velocity"):
        _ = circle.target_velocity
    pose = make_task(robot, "frame_pose", name="line", frame="panda_hand_tcp",
                     trajectory={"type": "line", "velocity": [0.1, 0, 0]})  # fmt: skip
    pose.set_target_from(config)
    np.testing.assert_allclose(pose.target_velocity, [0.1, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(pose.desired(2.0)[:3], p0 + [0.2, 0, 0])
    np.testing.assert_allclose(pose.desired(2.0)[3:], pose.target[3:])
    com = make_task(robot, "com", name="com", axes="xy", target=[0.1, 0.0],
                    trajectory={"type": "circle", "radius": 0.05, "rate": 1.0,
                                "centre": [0.0, 0.0]})  # fmt: skip
    np.testing.assert_allclose(com.desired(np.pi / 2), [0.0, 0.05], atol=1e-15)
    rebuilt = make_task(robot, **circle.spec())
    np.testing.assert_allclose(rebuilt.desired(0.7), circle.desired(0.7))


def test_a_2d_circle_in_its_own_plane():
    circle = make_trajectory({"type": "circle", "radius": 1.0, "rate": 1.0}, np.zeros(2), "t")
    np.testing.assert_allclose(circle.position(0.0), [0, 0], atol=1e-15)
    np.testing.assert_allclose(circle.position(np.pi), [-2, 0], atol=1e-12)


@pytest.mark.parametrize(
    "kind, params, message",
    [
        ("frame_position", {"frame": "hand"}, "has no frame 'hand'"),
        ("frame_pose", {"frame": "tool0", "position": [0, 0, 0]}, "needs both `position`"),
        ("frame_pose", {"frame": "tool0", "tolerance": {"position": 1}}, "tolerance must be"),
        ("frame_orientation", {"frame": "tool0", "quaternion": [0, 0, 0, 0]}, "non-zero"),
        (
            "frame_orientation",
            {"frame": "tool0", "rpy": [0, 0, 0], "quaternion": [0, 0, 0, 1]},
            "not both",
        ),
        (
            "frame_position",
            {"frame": "tool0", "target": [0, 0, 0], "offset": [0, 0, 1]},
            "not both",
        ),
        (
            "frame_orientation",
            {"frame": "tool0", "trajectory": {"type": "line"}},
            "takes no trajectory",
        ),
        ("frame_position", {"frame": "tool0", "trajectory": {"type": "spiral"}}, "'line' or"),
        (
            "frame_position",
            {"frame": "tool0", "trajectory": {"type": "circle", "radius": 0, "rate": 1}},
            "radius` must be > 0",
        ),
        ("com", {"axes": "xx"}, "distinct letters"),
        ("joints", {"joints": ["elbow"]}, "close matches"),
        ("posture", {"reference": "up"}, "none (no SRDF)"),
    ],
)
def test_task_errors_are_one_line(robots, kind, params, message):
    with pytest.raises(RobotError) as info:
        make_task(robots["ur5"], kind, name="t", **params)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_urdf_kinds_refuse_the_planar_arm():
    from hqp_compare.robots import PlanarArm

    with pytest.raises(RobotError, match="needs a URDF robot"):
        make_task(PlanarArm([1.0, 1.0]), "frame_position", name="p", frame="tool0")


def _errors(tasks, q):
    """Worker: the tasks' errors at ``q`` in a fresh process (tasks and robot unpickled)."""
    config = tasks[0].robot.configuration(q)
    return [task.error(config, 0.1) for task in tasks]


def test_tasks_pickle_to_a_spawned_process(robots):
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    robot = robots["talos"]
    tasks = tasks_on(robot, "left_sole_link", ["arm_left_4_joint"])
    q0 = robot.reference()
    for task in tasks:
        task.set_target_from(robot.configuration(q0))
    q = robot.integrate(q0, np.full(robot.nv, 0.1), 1.0)
    here = _errors(tasks, q)
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=1, mp_context=context) as pool:
        there = pool.submit(_errors, tasks, q).result()
    for a, b in zip(here, there, strict=True):
        np.testing.assert_array_equal(a, b)


def test_orientation_error_norm_rate_is_exact_for_any_velocity(robots, rng):
    robot = robots["xarm7"]
    task = make_task(robot, "frame_orientation", name="o", frame="link_eef", rpy=[2.0, -1.0, 0.5])
    h = 1e-6
    for _ in range(5):
        q = robot.integrate(robot.reference(), rng.uniform(-1, 1, robot.nv), 1.0)
        v = rng.normal(size=robot.nv)
        config = robot.configuration(q)
        e, J = task.error(config, 0.0), task.jacobian(config)
        norm = [np.linalg.norm(task.error(robot.configuration(robot.integrate(q, v, s)), 0.0))
                for s in (h, -h)]  # fmt: skip
        rate = (norm[0] - norm[1]) / (2 * h)
        assert rate == pytest.approx(-e @ (J @ v) / np.linalg.norm(e), rel=1e-6)


def test_an_unanchored_spec_keeps_its_offsets(robots):
    robot = robots["ur5"]
    config = robot.configuration(robot.reference())
    for kind, params in [("frame_position", {"offset": [0, 0.1, 0]}),
                         ("frame_orientation", {"offset_rpy": [0.2, 0, 0]}),
                         ("frame_pose", {"offset": [0.1, 0, 0], "offset_rpy": [0, 0, 0.3],
                                         "offset_frame": "local"}),
                         ("frame_position", {"trajectory": {"type": "circle", "radius": 0.1,
                                                            "rate": 1.0}})]:  # fmt: skip
        task = make_task(robot, kind, name="t", frame="tool0", **params)
        rebuilt = make_task(robot, **task.spec())
        task.set_target_from(config)
        rebuilt.set_target_from(config)
        np.testing.assert_allclose(rebuilt.target, task.target, atol=1e-12)
        np.testing.assert_allclose(rebuilt.desired(0.5), task.desired(0.5), atol=1e-12)
    with pytest.raises(RobotError, match="takes `offset`, not `offset_rpy`"):
        make_task(robot, "frame_position", name="p", frame="tool0", offset_rpy=[0, 0, 1])
