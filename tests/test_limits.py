"""The limits grammar: velocity limits with their origin, and the position box of a step."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest

from hqp_compare.errors import RobotError
from hqp_compare.kernels.backend import BACKENDS, NUMBA_AVAILABLE, use_backend
from hqp_compare.robots import PlanarArm
from hqp_compare.robots.limits import (
    POSITION_GAIN,
    PositionLimitBox,
    min_limit_margin,
    position_box,
    position_limit_violation,
    step_box,
    velocity_limits,
)

pytest.importorskip("pinocchio")

from hqp_compare.robots import load_robot, load_urdf  # noqa: E402

URDF = Path(__file__).resolve().parent / "data" / "three_link.urdf"


@pytest.fixture(scope="module")
def robots():
    return {name: load_robot(name) for name in ("panda", "kinova", "talos", "solo12",
                                                "double_pendulum")}  # fmt: skip


def test_model_limits_by_default(robots):
    limits = velocity_limits(robots["panda"])
    np.testing.assert_allclose(limits.limit, robots["panda"].velocity_limit)
    assert {row.origin for row in limits.rows} == {"model"} and not limits.flags


def test_override_by_joint_and_coordinate_name_then_scale(robots):
    talos = robots["talos"]
    limits = velocity_limits(talos, {"arm_left_1_joint": 1.0, "root_joint:x": 0.5},
                             velocity_scale=0.5)  # fmt: skip
    rows = {row.name: row for row in limits.rows}
    assert rows["arm_left_1_joint"].value == 0.5
    assert rows["arm_left_1_joint"].origin == "override, scaled x0.5"
    assert rows["root_joint:x"].value == 0.25
    assert rows["root_joint:y"].value == np.inf and rows["root_joint:y"].origin == "unlimited"
    assert rows["arm_left_2_joint"].value == pytest.approx(3.66 * 0.5)
    assert rows["arm_left_2_joint"].origin == "model, scaled x0.5"
    whole_base = velocity_limits(talos, {"root_joint": 2.0}).limit
    np.testing.assert_allclose(whole_base[:6], 2.0)


def test_a_number_limits_every_joint_but_the_base(robots):
    limits = velocity_limits(robots["talos"], 1.5).limit
    assert np.isinf(limits[:6]).all() and np.all(limits[6:] == 1.5)


def test_unknown_joint_lists_close_matches(robots):
    with pytest.raises(RobotError, match=r"unknown joint 'panda_joint8'; close matches: \["):
        velocity_limits(robots["panda"], {"panda_joint8": 1.0})


@pytest.mark.parametrize(
    "velocity, scale, message",
    [
        ({"panda_joint1": 0.0}, 1.0, "lock the joint"),
        ({"panda_joint1": -1.0}, 1.0, "must be > 0"),
        ({"panda_joint1": "fast"}, 1.0, "must be a number"),
        (None, 0.0, "velocity_scale"),
    ],
)
def test_bad_overrides(robots, velocity, scale, message):
    with pytest.raises(RobotError, match=message):
        velocity_limits(robots["panda"], velocity, velocity_scale=scale)


def test_a_zero_model_limit_is_an_error_not_unlimited(robots):
    robot = robots["double_pendulum"]  # every velocity limit is 0 in its URDF
    with pytest.raises(RobotError, match="velocity limit 0 in the model: lock it"):
        velocity_limits(robot)
    fixed = velocity_limits(robot, {name: 3.0 for name in robot.joint_names})
    assert np.all(fixed.limit == 3.0)


def test_placeholders_and_missing_limits_are_flagged(robots):
    limits = velocity_limits(robots["solo12"])  # 1000 rad/s on every joint
    assert len(limits.flags) == 12 and "placeholder" in limits.flags[0]
    assert "placeholder" in limits.report()
    assert limits.to_dict()[0] == {"name": "root_joint:x", "limit": None,
                                   "origin": "unlimited", "model": None, "note": ""}  # fmt: skip
    planar = velocity_limits(PlanarArm([1.0, 1.0]))
    assert np.isinf(planar.limit).all() and "no velocity limit" in planar.flags[0]


def random_inside(robot, rng):
    lo, hi = robot.position_lower, robot.position_upper
    q = robot.reference()
    i = robot.limited_q_index
    q[i] = rng.uniform(lo[i], hi[i])
    return q


@pytest.mark.parametrize("name", ["panda", "kinova", "talos"])
def test_position_box_contains_zero_and_keeps_every_step_inside(robots, rng, name):
    robot = robots[name]
    vmax = velocity_limits(robot).limit
    dt = 0.01
    for gain in (POSITION_GAIN, 1.0):
        for _ in range(50):
            q = random_inside(robot, rng)
            lower, upper = step_box(robot, q, dt, vmax, gain)
            assert np.all(lower <= 0) and np.all(upper >= 0)
            v = rng.uniform(np.maximum(lower, -10), np.minimum(upper, 10))
            v[rng.random(robot.nv) < 0.3] = 0.0
            corner = np.where(rng.random(robot.nv) < 0.5, lower, upper)  # the box's corners
            v = np.where(np.isfinite(corner), corner, v)
            q1 = robot.integrate(q, v, dt)
            assert position_limit_violation(robot, q1) <= 1e-12
    # continuous joints and the base are never bounded by the position box
    lower, upper = position_box(robot, robot.reference(), dt)
    free = ~robot.position_limited
    assert np.isinf(lower[free]).all() and np.isinf(upper[free]).all()


def test_outside_its_limits_a_joint_may_only_return(robots):
    robot = robots["panda"]
    q = robot.reference()
    q[3] = robot.position_upper[3] + 0.1  # joint 4 above its limit
    q[0] = robot.position_lower[0] - 0.2  # joint 1 below
    lower, upper = step_box(robot, q, 0.01, robot.velocity_limit)
    assert upper[3] == 0 and lower[3] == -robot.velocity_limit[3]
    assert lower[0] == 0 and upper[0] == robot.velocity_limit[0]
    assert np.all(lower <= upper)
    assert position_limit_violation(robot, q) == pytest.approx(0.2)
    assert min_limit_margin(robot, q) == pytest.approx(-0.2)


@pytest.mark.parametrize("name", ["panda", "kinova", "talos"])
def test_the_box_is_never_empty_outside_the_limits(robots, rng, name):
    robot = robots[name]
    vmax = velocity_limits(robot).limit
    i = robot.limited_q_index
    span = robot.position_upper[i] - robot.position_lower[i]
    for _ in range(50):
        q = robot.reference()
        q[i] = robot.position_lower[i] + span * rng.uniform(-1.0, 2.0, i.size)
        lower, upper = step_box(robot, q, 1e-3, vmax)
        assert np.all(lower <= 0) and np.all(upper >= 0)
        assert position_limit_violation(robot, q) == pytest.approx(
            max(0.0, np.max(np.maximum(robot.position_lower[i] - q[i], q[i] -
                                       robot.position_upper[i]))))  # fmt: skip


def test_margin_and_violation_inside():
    robot = load_urdf(URDF)
    q = np.array([1.4, 1.0, 0.0, 0.03])  # shoulder 0.1 from its upper limit, wrist 0.03 from 0
    assert min_limit_margin(robot, q) == pytest.approx(0.03)
    assert position_limit_violation(robot, q) == 0.0
    assert min_limit_margin(PlanarArm([1.0]), np.zeros(1)) == np.inf


@pytest.mark.parametrize("gain, dt", [(0.0, 0.01), (1.5, 0.01), (0.5, 0.0)])
def test_position_box_parameters(robots, gain, dt):
    with pytest.raises(RobotError):
        position_box(robots["panda"], robots["panda"].reference(), dt, gain)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ["panda", "talos", "three_link"])
def test_the_step_box_is_position_box_and_the_intersection_to_the_bit(robots, rng, name, backend):
    """Every coordinate limited (panda), a range of them (talos: not the base), a scattered
    set (three_link: a continuous elbow between): the same bits as position_box then
    ``maximum(lower, .)`` and ``minimum(upper, .)``, in and out of the limits, at them, with
    signed zeros in the velocity box, for any dt, on either backend (numba: one compiled call)."""
    if backend == "numba" and not NUMBA_AVAILABLE:
        pytest.skip("numba is not installed")
    robot = load_urdf(URDF) if name == "three_link" else robots[name]
    i = robot.limited_q_index
    span = robot.position_upper[i] - robot.position_lower[i]
    for gain in (POSITION_GAIN, 1.0):
        box = PositionLimitBox(robot, gain)
        for k in range(60):
            dt = (1e-3, 1e-2)[k % 2]
            q = robot.reference()
            q[i] = robot.position_lower[i] + span * rng.uniform(-0.2, 1.2, i.size)
            if k % 3 == 0:
                q[i] = np.where(rng.random(i.size) < 0.5, robot.position_lower[i], q[i])
            limit = rng.uniform(0.1, 3.0, robot.nv)
            lower, upper = -limit, (limit if k % 4 else limit * rng.uniform(-1, 1, robot.nv))
            if k % 5 == 0:  # signed zeros: ties of maximum/minimum keep the second operand
                lower[::2], upper[1::3] = -0.0, 0.0
            lo, hi = position_box(robot, q, dt, gain)
            expected = np.maximum(lower, lo), np.minimum(upper, hi)
            with use_backend(backend):
                got_both = (box.box(q, None, lower, upper, dt), box(q, lower, upper, dt))
            for got in got_both:
                assert got[0].tobytes() == expected[0].tobytes()
                assert got[1].tobytes() == expected[1].tobytes()
                assert got[0] is not lower and got[1] is not upper
        again = pickle.loads(pickle.dumps(box))  # its cached plan is not pickled
        assert "_plan" not in again.__dict__ and again.gain == box.gain
        got, want = again.box(q, None, lower, upper, dt), box.box(q, None, lower, upper, dt)
        assert got[0].tobytes() == want[0].tobytes() and got[1].tobytes() == want[1].tobytes()
