"""Inequality tasks: Jacobians by finite differences along integrate on every shipped robot and
the planar arm, the velocity-damper bounds and the violation, the geometry against brute force,
and the one-line errors."""

from __future__ import annotations

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from hqp_compare.errors import RobotError  # noqa: E402
from hqp_compare.robots import PlanarArm, load_robot  # noqa: E402
from hqp_compare.tasks import make_task  # noqa: E402
from hqp_compare.tasks.obstacle import closest_points  # noqa: E402
from hqp_compare.tasks.support import convex_hull  # noqa: E402

#: robot -> (end-effector frame, a mid-chain frame, a one-coordinate joint)
SETUPS = {
    "panda": ("panda_hand_tcp", "panda_link4", "panda_joint4"),
    "ur5": ("tool0", "forearm_link", "elbow_joint"),
    "xarm7": ("link_eef", "link4", "joint4"),
    "kinova": ("j2s6s200_end_effector", "j2s6s200_link_4", "j2s6s200_joint_2"),
    "talos": ("arm_left_7_link", "arm_left_4_link", "arm_left_4_joint"),
    "g1": ("left_rubber_hand", "left_elbow_link", "left_elbow_joint"),
}
FEET = {"talos": ("left_sole_link", "right_sole_link"),
        "g1": ("left_ankle_roll_link", "right_ankle_roll_link")}  # fmt: skip
SOLE = [[0.1, 0.05, 0.0], [0.1, -0.05, 0.0], [-0.1, 0.05, 0.0], [-0.1, -0.05, 0.0]]


@pytest.fixture(scope="module")
def robots():
    return {name: load_robot(name) for name in SETUPS}


def inequality_tasks(robot, name):
    ee, mid, joint = SETUPS[name]
    q0 = robot.reference()
    config = robot.configuration(q0)
    p = config.placement(robot.frame_id(ee)).translation
    j = robot.joint(joint)
    lo, hi = robot.position_lower[j.idx_q], robot.position_upper[j.idx_q]
    centre = 0.5 * (lo + hi) if np.isfinite(lo + hi) else 0.0
    tasks = [
        make_task(robot, "frame_bounds", name="box", frame=ee, axes="xz", lower=[-1.0, 0.1],
                  upper=[1.0, np.inf]),
        make_task(robot, "frame_plane", name="plane", frame=ee, point=[0, 0, 0.2],
                  normal=[0.2, 0.1, 1.0], margin=0.05),
        make_task(robot, "obstacle", name="capsule", frames=[mid, ee], link_radius=0.05,
                  obstacle={"start": (p + [0.3, 0.2, 0.1]).tolist(),
                            "end": (p + [0.3, -0.2, 0.4]).tolist(), "radius": 0.1}),
        make_task(robot, "obstacle", name="sphere", frames=[ee],
                  obstacle={"centre": (p + [0.2, 0.1, -0.1]).tolist(), "radius": 0.05}),
        make_task(robot, "joint_range", name="range", joints=[joint], lower=centre - 0.3,
                  upper=centre + 0.3),
    ]  # fmt: skip
    if name in FEET:
        tasks.append(make_task(robot, "com_support", name="support", margin=0.01,
                               feet=[{"frame": f, "points": SOLE} for f in FEET[name]]))
    for task in tasks:
        task.set_target_from(config)
    return tasks


def finite_difference(task, robot, q, v, h=1e-6):
    plus = task.value(robot.configuration(robot.integrate(q, v, h)))
    minus = task.value(robot.configuration(robot.integrate(q, v, -h)))
    return (plus - minus) / (2 * h)


@pytest.mark.parametrize("name", list(SETUPS))
def test_jacobians_are_derivatives_of_the_values_along_integrate(robots, rng, name):
    robot = robots[name]
    tasks = inequality_tasks(robot, name)
    assert {t.kind for t in tasks} >= {"frame_bounds", "frame_plane", "obstacle", "joint_range"}
    q0 = robot.reference()
    for _ in range(3):
        q = robot.integrate(q0, 0.3 * rng.standard_normal(robot.nv), 1.0)
        v = rng.standard_normal(robot.nv)
        config = robot.configuration(q)
        for task in tasks:
            C = task.jacobian(config)
            assert C.shape == (task.dim, robot.nv)
            expected = finite_difference(task, robot, q, v)
            np.testing.assert_allclose(C @ v, expected, rtol=1e-5, atol=1e-6,
                                       err_msg=f"{name}: {task.name}")  # fmt: skip


def test_keep_out_jacobian_on_the_planar_arm(rng):
    arm = PlanarArm([1.0] * 6)
    for link in (1, 3, 6):
        task = make_task(arm, "keep_out", name="disc", link=link, centre=[2.0, 1.5], radius=0.4,
                         link_radius=0.1, margin=0.05)  # fmt: skip
        for _ in range(5):
            q, v = rng.uniform(-np.pi, np.pi, 6), rng.standard_normal(6)
            C = task.jacobian(arm.configuration(q))
            np.testing.assert_allclose(C @ v, finite_difference(task, arm, q, v), rtol=1e-6,
                                       atol=1e-8)  # fmt: skip


def test_keep_out_value_is_the_distance_from_the_link_segment_to_the_disc():
    arm = PlanarArm([1.0, 1.0])
    task = make_task(arm, "keep_out", name="disc", link=2, centre=[1.5, 1.0], radius=0.25,
                     link_radius=0.05)  # fmt: skip
    config = arm.configuration(np.array([0.0, np.pi / 2]))  # link 2 from (1, 0) to (1, 1)
    np.testing.assert_allclose(task.value(config), [0.5 - 0.25 - 0.05])
    config = arm.configuration(np.array([0.0, 0.0]))  # link 2 from (1, 0) to (2, 0)
    np.testing.assert_allclose(task.value(config), [1.0 - 0.25 - 0.05])


def test_closest_points_match_a_brute_force_search(rng):
    grid = np.linspace(0.0, 1.0, 401)
    for dim in (2, 3):
        for _ in range(20):
            a, b, c, d = rng.standard_normal((4, dim))
            if rng.random() < 0.2:
                d = c.copy()  # a point obstacle
            u, w = closest_points(a, b, c, d)
            assert 0.0 <= u <= 1.0 and 0.0 <= w <= 1.0
            best = np.linalg.norm(a + u * (b - a) - c - w * (d - c))
            P = a + grid[:, None] * (b - a)
            Q = c + grid[:, None] * (d - c)
            brute = np.min(np.linalg.norm(P[:, None, :] - Q[None, :, :], axis=2))
            assert best <= brute + 1e-12
            assert best >= brute - 2.0 * (np.linalg.norm(b - a) + np.linalg.norm(d - c)) / 400


def test_bounds_are_the_velocity_damper_and_the_error_is_the_violation(robots):
    robot = robots["panda"]
    task = make_task(robot, "frame_bounds", name="z", frame="panda_hand_tcp", axes="z",
                     lower=0.3, upper=0.5, gain=4.0)  # fmt: skip
    config = robot.configuration(robot.reference())
    z = config.placement(robot.frame_id("panda_hand_tcp")).translation[2]
    lo, hi = task.bounds(config, 0.0)
    np.testing.assert_allclose([lo[0], hi[0]], [4.0 * (0.3 - z), 4.0 * (0.5 - z)])
    expected = min(max(z, 0.3), 0.5) - z
    np.testing.assert_allclose(task.error(config, 0.0), [expected])


def test_support_polygon_is_the_shrunk_hull_of_the_soles(robots):
    robot = robots["talos"]
    task = make_task(robot, "com_support", name="s", margin=0.02,
                     feet=[{"frame": f, "points": SOLE} for f in FEET["talos"]])  # fmt: skip
    config = robot.configuration(robot.reference())
    task.set_target_from(config)
    corners = []
    for f in FEET["talos"]:
        R, p = config.frame_placement(robot.frame_id(f))
        corners.append(np.array(SOLE) @ R.T + p)
    pts = np.vstack(corners)[:, :2]
    assert len(task.polygon) == 4  # two aligned soles: a rectangle
    # every corner satisfies each edge's row with equality or slack margin
    slack = task.upper[None, :] + task.margin - pts @ task._A.T
    assert np.all(slack >= -1e-12)
    assert np.allclose(slack.min(axis=0), 0.0)
    # the CoM of the reference stance is inside, and the violation is zero there
    assert np.all(task.value(config) <= task.upper)
    np.testing.assert_array_equal(task.error(config, 0.0), np.zeros(task.dim))


def test_convex_hull_drops_interior_and_collinear_points():
    pts = np.array([[0, 0], [2, 0], [1, 0], [2, 2], [0, 2], [1, 1]], dtype=float)
    hull = convex_hull(pts)
    assert {tuple(p) for p in hull} == {(0, 0), (2, 0), (2, 2), (0, 2)}
    area = 0.5 * sum(hull[i, 0] * hull[(i + 1) % 4, 1] - hull[i, 1] * hull[(i + 1) % 4, 0]
                     for i in range(4))
    assert area == pytest.approx(4.0)  # counter-clockwise


@pytest.mark.parametrize("kind, params, words", [
    ("com_support", {"feet": [{"frame": "left_sole_link"}, {"frame": "right_sole_link"}]},
     "sole corners"),
    ("com_support", {"feet": [{"frame": "left_sole_link", "points": SOLE}], "margin": 0.2},
     "smaller margin"),
    ("joint_range", {"joints": ["arm_left_4_joint"], "lower": -10.0}, "position limits"),
    ("joint_range", {"joints": ["root_joint"], "lower": 0.0}, "more than one coordinate"),
    ("frame_bounds", {"frame": "left_sole_link", "axes": "z"}, "give `lower`"),
    ("frame_bounds", {"frame": "left_sole_link", "axes": "xz", "lower": [-np.inf, 0.0]},
     "no finite bound"),
    ("frame_plane", {"frame": "left_sole_link", "point": [0, 0, 0], "normal": [0, 0, 0]},
     "non-zero"),
    ("obstacle", {"frames": ["left_sole_link"], "obstacle": {"radius": 0.1}}, "centre"),
    ("frame_bounds", {"frame": "left_sole_link", "lower": 0.0, "target": [0, 0, 0]},
     "no `target`"),
])  # fmt: skip
def test_bad_input_is_one_line_naming_the_fix(robots, kind, params, words):
    robot = robots["talos"]
    with pytest.raises(RobotError, match=words) as info:
        task = make_task(robot, kind, name="bad", **params)
        task.set_target_from(robot.configuration(robot.reference()))
    assert "\n" not in str(info.value)
