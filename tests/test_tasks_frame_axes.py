"""Position on chosen axes, axis alignment and relative frame tasks: Jacobians by finite
differences of the errors (and values) along pinocchio's integrate, on every shipped robot."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from hqp_compare.api.scenario_builder import as_scenario  # noqa: E402
from hqp_compare.errors import RobotError  # noqa: E402
from hqp_compare.robots import load_robot  # noqa: E402
from hqp_compare.scenario import ScenarioError, load_scenario  # noqa: E402
from hqp_compare.tasks import make_task  # noqa: E402

DOCS = Path(__file__).resolve().parents[1] / "docs" / "robots.md"
#: robot -> (frame A, frame B): a hand and the other hand, or a frame past the elbow.
FRAMES = {
    "panda": ("panda_hand_tcp", "panda_link5"),
    "ur5": ("tool0", "wrist_1_link"),
    "xarm7": ("link_eef", "link4"),
    "kinova": ("j2s6s200_end_effector", "j2s6s200_link_3"),
    "talos": ("gripper_left_base_link", "gripper_right_base_link"),
    "g1": ("left_rubber_hand", "right_rubber_hand"),
}


@pytest.fixture(scope="module")
def robots():
    return {name: load_robot(name) for name in FRAMES}


def new_tasks(robot, a, b):
    """Every new kind, targets unset (they are set from a configuration by the caller)."""
    return [
        make_task(robot, "frame_position_axes", name="xz_world", frame=a, axes=["x", "z"]),
        make_task(robot, "frame_position_axes", name="xz_local", frame=a, axes=["z", "x"],
                  axes_frame="local"),
        make_task(robot, "frame_position_axes", name="y_local", frame=a, axes=["y"],
                  axes_frame="local"),
        make_task(robot, "axis_alignment", name="align_z", frame=a, axis="z"),
        make_task(robot, "axis_alignment", name="align_v", frame=a, axis=[1.0, -2.0, 0.5]),
        make_task(robot, "relative_position", name="rel_p", frame=a, relative_to=b),
        make_task(robot, "relative_pose", name="rel_pose", frame=a, relative_to=b),
    ]  # fmt: skip


def random_q(robot, rng, spread):
    return robot.integrate(robot.reference(), rng.uniform(-spread, spread, robot.nv), 1.0)


@pytest.mark.parametrize("name", list(FRAMES))
def test_jacobians_are_derivatives_of_the_errors(robots, rng, name):
    """``de/dt = -J v`` along ``q (+) v t`` (the configuration moved by pinocchio's integrate,
    free-flyer base included), far from the targets, for every new kind."""
    robot = robots[name]
    tasks = new_tasks(robot, *FRAMES[name])
    target = robot.configuration(random_q(robot, rng, 0.8))
    for task in tasks:
        task.set_target_from(target)
    h = 1e-6
    for _ in range(3):
        q = random_q(robot, rng, 0.8)
        config = robot.configuration(q)
        for _ in range(2):
            v = rng.normal(size=robot.nv)
            plus = robot.configuration(robot.integrate(q, v, h))
            minus = robot.configuration(robot.integrate(q, v, -h))
            for task in tasks:
                e, J = task.error(config, 0.0), task.jacobian(config)
                assert J.shape == (task.dim, robot.nv) and e.shape == (task.dim,), task.name
                assert np.linalg.norm(e) > 1e-3, task.name  # away from the target
                if task.kind == "relative_pose":
                    continue  # its log3 part is the value's derivative: the next test
                fd = (task.error(plus, 0.0) - task.error(minus, 0.0)) / (2 * h)
                np.testing.assert_allclose(-J @ v, fd, atol=1e-6 * (1 + np.abs(fd).max()),
                                           err_msg=f"{name} {task.name}")  # fmt: skip


@pytest.mark.parametrize("name", list(FRAMES))
def test_relative_jacobians_are_derivatives_of_the_values(robots, rng, name):
    """``d p_rel / dt = J_p v`` and ``R_rel_dot = [J_w v]x R_rel`` by finite differences of
    the relative placement computed from pinocchio's own frame placements."""
    robot = robots[name]
    a, b = FRAMES[name]
    task = make_task(robot, "relative_pose", name="rel", frame=a, relative_to=b)
    ia, ib = robot.frame_id(a), robot.frame_id(b)

    def relative(q):
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, q)
        return data.oMf[ib].actInv(data.oMf[ia])

    h = 1e-6
    for _ in range(3):
        q = random_q(robot, rng, 0.5)
        v = rng.normal(size=robot.nv)
        plus, minus = relative(robot.integrate(q, v, h)), relative(robot.integrate(q, v, -h))
        fd = np.concatenate(((plus.translation - minus.translation) / (2 * h),
                             pin.log3(plus.rotation @ minus.rotation.T) / (2 * h)))
        J = task.jacobian(robot.configuration(q))
        np.testing.assert_allclose(J @ v, fd, atol=1e-6 * (1 + np.abs(fd).max()), err_msg=name)
        value = task.value(robot.configuration(q))
        np.testing.assert_allclose(value[:3], relative(q).translation, atol=1e-12)


def test_position_axes_select_world_or_local_rows(robots, rng):
    robot = robots["ur5"]
    q_des, q = random_q(robot, rng, 0.5), random_q(robot, rng, 0.5)
    world = make_task(robot, "frame_position_axes", name="w", frame="tool0", axes=["x", "z"])
    local = make_task(robot, "frame_position_axes", name="l", frame="tool0", axes="zx",
                      axes_frame="local")  # fmt: skip
    full = make_task(robot, "frame_position", name="p", frame="tool0")
    for task in (world, local, full):
        task.set_target_from(robot.configuration(q_des))
    config = robot.configuration(q)
    e = full.error(config, 0.0)
    np.testing.assert_allclose(world.error(config, 0.0), e[[0, 2]])
    R = config.placement(robot.frame_id("tool0")).rotation
    np.testing.assert_allclose(local.error(config, 0.0), (R.T @ e)[[2, 0]])
    # at the target the local rows are the frame's LOCAL linear Jacobian's
    at = robot.configuration(q_des)
    J_local = pin.getFrameJacobian(robot.model, _data(robot, q_des), robot.frame_id("tool0"),
                                   pin.ReferenceFrame.LOCAL)[:3]  # fmt: skip
    np.testing.assert_allclose(local.jacobian(at), J_local[[2, 0]], atol=1e-12)


def _data(robot, q):
    data = robot.model.createData()
    pin.computeJointJacobians(robot.model, data, q)
    pin.updateFramePlacements(robot.model, data)
    return data


def test_axis_alignment_error_is_the_angle_and_frees_the_rotation_about_the_axis(robots, rng):
    robot = robots["panda"]
    q = random_q(robot, rng, 0.5)
    config = robot.configuration(q)
    R = config.placement(robot.frame_id("panda_hand_tcp")).rotation
    u = R[:, 2]
    d = pin.exp3(np.array([0.3, -0.4, 0.2])) @ u
    task = make_task(robot, "axis_alignment", name="a", frame="panda_hand_tcp", direction=d)
    angle = np.arccos(np.clip(u @ d, -1, 1))
    assert np.linalg.norm(task.error(config, 0.0)) == pytest.approx(angle, rel=1e-10)
    back = make_task(robot, "axis_alignment", name="b", frame="panda_hand_tcp", direction=-u)
    assert np.linalg.norm(back.error(config, 0.0)) == pytest.approx(np.pi, rel=1e-6)
    # turning the hand about its own z axis leaves the error unchanged: J's null space
    J6 = config.frame_jacobian(robot.frame_id("panda_hand_tcp"))
    spin = np.linalg.lstsq(J6, np.concatenate((np.zeros(3), u)), rcond=None)[0]
    np.testing.assert_allclose(J6 @ spin, np.concatenate((np.zeros(3), u)), atol=1e-9)
    np.testing.assert_allclose(task.jacobian(config) @ spin, 0, atol=1e-9)
    # the CLIK law turns the axis onto d with |e| decaying as exp(-gain t)
    task.gain, dt, steps = 2.0, 1e-3, 500
    e0 = np.linalg.norm(task.error(config, 0.0))
    for _ in range(steps):
        c = robot.configuration(q)
        q = robot.integrate(q, np.linalg.pinv(task.jacobian(c)) @ (task.gain * task.error(c, 0)),
                            dt)  # fmt: skip
    e = np.linalg.norm(task.error(robot.configuration(q), 0.0))
    assert e == pytest.approx(e0 * np.exp(-task.gain * dt * steps), rel=5e-3)


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"kind": "frame_position_axes", "frame": "tool0", "axes": ["x", "w"]}, "axes must be"),
        ({"kind": "frame_position_axes", "frame": "tool0", "axes": ["x"], "axes_frame": "tool"},
         "axes_frame must be"),
        ({"kind": "axis_alignment", "frame": "tool0", "axis": "q"}, "axis must be"),
        ({"kind": "axis_alignment", "frame": "tool0", "direction": [0, 0, 0]}, "non-zero"),
        ({"kind": "relative_position", "frame": "tool0"}, "give `relative_to`"),
        ({"kind": "relative_pose", "frame": "tool0", "relative_to": "tool0"}, "same frame"),
    ],
)  # fmt: skip
def test_bad_parameters_are_named(robots, params, message):
    with pytest.raises(RobotError, match=message):
        make_task(robots["ur5"], name="t", **params)


def docs_example() -> str:
    """The TOML block of the section "Tasks on real arms" of docs/robots.md."""
    section = DOCS.read_text().split("## Tasks on real arms", 1)[1]
    return re.search(r"```toml\n(.*?)```", section, re.S).group(1)


def test_the_documented_scenario_loads_and_runs_its_tasks(tmp_path):
    path = tmp_path / "real-arm.toml"
    path.write_text(docs_example())
    case = load_scenario(path).cases[0]
    kinds = [t.kind for t in case.tasks]
    assert {"frame_position_axes", "axis_alignment", "relative_pose"} <= set(kinds)
    config = case.robot.configuration(case.q0)
    for task in case.tasks:  # targets in the file or held from q0: finite errors, right sizes
        e = task.error(config, 0.0)
        assert e.shape == (task.dim,) and np.all(np.isfinite(e)), task.name
        rebuilt = make_task(case.robot, **task.spec())
        np.testing.assert_allclose(rebuilt.error(config, 0.0), e, atol=1e-12, err_msg=task.name)


def test_python_data_builds_the_same_tasks():
    """The Python API takes the TOML grammar as dicts: the same tasks as the file."""
    import tomllib

    data = tomllib.loads(docs_example())
    data["tasks"][0]["axes"] = tuple(data["tasks"][0]["axes"])  # tuples become lists
    scenario = as_scenario(data)
    from_file = tomllib.loads(docs_example())
    assert [t.spec() for t in scenario.cases[0].tasks] == [
        t.spec() for t in as_scenario(from_file).cases[0].tasks]


def test_grammar_errors_name_the_key(tmp_path):
    text = docs_example().replace('axes = ["x", "z"]', 'axes = ["x", "x"]', 1)
    assert text != docs_example()
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=r"\[\[tasks\]\]\[1\]\.axes: .*axes must be"):
        load_scenario(path)
