"""The viable box: exact discrete braking, acceleration and jerk bands that never empty, the
give-up order, the command's projection, and every limit checked from the traces."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT

from hqp_compare import get_strategy
from hqp_compare.errors import RobotError
from hqp_compare.kernels.viable import braking_reach
from hqp_compare.metrics import run_metrics
from hqp_compare.metrics.limit_metrics import joint_limit_rows, limit_columns
from hqp_compare.robots import PlanarArm
from hqp_compare.robots.limits import PositionLimitBox
from hqp_compare.robots.rate_limits import rate_limits
from hqp_compare.robots.viable_box import (
    ACCELERATION,
    JERK,
    KEPT,
    SLACK,
    ViableBox,
    brake_speed,
)
from hqp_compare.scenario import ScenarioError, load_scenario
from hqp_compare.simulation import simulate

pytest.importorskip("pinocchio")

from hqp_compare.robots import load_robot  # noqa: E402

FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]
#: The bounded strategies of the shipped scenarios.
BOUNDED = ["clip", "uniform", "alpha", "hqp", "sns", "sns-optimal", "hqp-daqp", "weighted"]


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda", locked_joints=FINGERS)


def braking_distance(v: float, dt: float, a: float) -> float:
    """``T sum_m max(v - m T a, 0)``, by stepping the braking."""
    total, m = 0.0, 0
    while v - m * dt * a > 0:
        total += dt * (v - m * dt * a)
        m += 1
    return total


def test_brake_speed_is_the_largest_speed_that_stops_in_the_gap(rng):
    for _ in range(500):
        dt, a = rng.choice([1e-3, 5e-3, 2e-2]), rng.uniform(0.5, 50.0)
        gap = rng.uniform(0.0, 0.5) * rng.choice([1.0, 1e-3, 1e-6])
        v = float(brake_speed(np.array(gap), dt, np.array(a)))
        assert braking_distance(v, dt, a) <= gap * (1 + 1e-12) + 1e-15
        assert braking_distance(v * (1 + 1e-8) + 1e-12, dt, a) > gap  # the largest such speed
    # the continuous limit: v -> sqrt(2 a gap) as dt -> 0
    assert brake_speed(np.array(0.2), 1e-6, np.array(10.0)) == pytest.approx(2.0, rel=1e-3)
    edge = brake_speed(np.array([-1.0, 0.3, np.inf]), 1e-3, np.array([5.0, np.inf, 5.0]))
    np.testing.assert_array_equal(edge, [0.0, 300.0, np.inf])


def drive(box: ViableBox, robot, q0, steps: int, dt: float, pick) -> dict[str, np.ndarray]:
    """Commands chosen by ``pick(lo, hi, i)`` in the box, integrated: q, u, boxes, given_up."""
    box.reset()
    lower, upper = -robot.velocity_limit, robot.velocity_limit
    q, u = q0.copy(), np.zeros(robot.nv)
    out: dict[str, list] = {"q": [q.copy()], "u": [], "lo": [], "hi": [], "given": []}
    for i in range(steps):
        lo, hi = box.box(q, u, lower, upper, dt)
        out["lo"].append(lo)
        out["hi"].append(hi)
        out["given"].append(box.given_up.copy())
        u = np.clip(pick(lo, hi, i), lo, hi)
        q = robot.integrate(q, u, dt)
        out["q"].append(q.copy())
        out["u"].append(u)
    return {k: np.array(v) for k, v in out.items()}


def check_limits(robot, run, dt, A, J=None, tol=1e-8):
    """Every limit from the commands and positions: box non-empty, velocity, position,
    acceleration and jerk (from rest), each within ``tol`` relative."""
    u = run["u"]
    assert np.all(run["lo"] <= run["hi"])
    assert np.all(np.abs(u) <= robot.velocity_limit * (1 + tol))
    i = robot.limited_q_index
    assert np.all(run["q"][:, i] <= robot.position_upper[i] + tol)
    assert np.all(run["q"][:, i] >= robot.position_lower[i] - tol)
    a = np.diff(u, axis=0, prepend=0 * u[:1]) / dt
    assert np.all(np.abs(a) <= A * (1 + tol))
    if J is not None:
        jerk = np.diff(a, axis=0, prepend=0 * a[:1]) / dt
        assert np.all(np.abs(jerk) <= J * (1 + tol))


def test_a_joint_at_full_speed_toward_its_limit_stops_inside_it(panda):
    """Joint 4 always commanded to the top of its box: it brakes within its acceleration limit
    and stops at its upper limit, never past it; the acceleration band is never given up."""
    dt, A = 1e-3, rate_limits(panda, "acceleration").limit
    box = ViableBox(panda, A)
    q0 = panda.reference()
    q0[3] = -1.0
    run = drive(box, panda, q0, 1500, dt, lambda lo, hi, i: np.where(np.arange(7) == 3, hi, 0.0))
    check_limits(panda, run, dt, A)
    assert np.all(run["given"] == KEPT)
    assert run["u"][:, 3].max() == pytest.approx(panda.velocity_limit[3])  # full speed
    assert run["q"][-1, 3] == pytest.approx(panda.position_upper[3], abs=1e-9)  # at the limit
    assert abs(run["u"][-1, 3]) <= 1e-12  # and stopped


def test_the_continuous_braking_bound_overshoots_in_discrete_time():
    """The reason for the discrete form: ``sqrt(2 A D)`` with the same band and driving empties
    the box and crosses the limit (docs/limits.md)."""
    dt, A, V = 1e-3, 12.5, 2.175
    for bound, ok in ((lambda D: float(brake_speed(np.array(D), dt, np.array(A))), True),
                      (lambda D: np.sqrt(2 * A * max(D, 0.0)), False)):  # fmt: skip
        q, u, empty = -1.0, 0.0, 0
        for _ in range(2000):
            lo, hi = max(-V, u - dt * A * SLACK), min(V, bound(-q), u + dt * A * SLACK)
            empty += int(lo > hi)
            u = lo if lo > hi else hi
            q += dt * u
        assert bool(empty == 0 and q <= 1e-12) == ok


@pytest.mark.parametrize("jerk_scale, position", [(None, True), (1.0, False), (1.0, True),
                                                  (0.01, True)])  # fmt: skip
def test_random_commands_in_the_box_never_empty_it(panda, rng, jerk_scale, position):
    """Any command in each step's box (corners included, each joint pushed one way for 1.5 s, so
    onto its velocity and position limits) keeps every limit and never makes a box give
    anything up (the viability argument of docs/limits.md); jerk x0.01 makes the ramps long."""
    dt, steps, block = 1e-3, 6000, 1500
    A = rate_limits(panda, "acceleration").limit
    J = None if jerk_scale is None else rate_limits(panda, "jerk", scale=jerk_scale).limit
    box = ViableBox(panda, A, J, position=position)
    sides = rng.random((steps // block + 1, 7)) < 0.5

    def pick(lo, hi, i):
        corner = np.where(sides[i // block], lo, hi)
        return np.where(rng.random(7) < 0.8, corner, rng.uniform(lo, hi))

    run = drive(box, panda, panda.reference(), steps, dt, pick)
    assert np.all(run["given"] == KEPT)
    if position:
        check_limits(panda, run, dt, A, J)
        i = panda.limited_q_index
        near = np.minimum(run["q"][:, i] - panda.position_lower[i],
                          panda.position_upper[i] - run["q"][:, i]).min(axis=0)
        assert np.sum(near < 1e-3) >= 3  # several joints went onto a position limit
    else:
        assert J is not None
        assert np.all(np.abs(run["u"]) <= panda.velocity_limit * (1 + 1e-8))
        a = np.diff(run["u"], axis=0, prepend=0 * run["u"][:1]) / dt
        j = np.diff(a, axis=0, prepend=0 * a[:1]) / dt
        assert np.all(np.abs(a) <= A * (1 + 1e-8)) and np.all(np.abs(j) <= J * (1 + 1e-8))
    assert np.all(np.abs(run["u"]).max(axis=0) > 0.99 * panda.velocity_limit)  # at the limit


def test_braking_reach_is_the_simulated_jerk_limited_braking(rng):
    """The closed form against stepping the braking: increments toward -c by s per step,
    the largest partial sum of the commands (0 when none is positive)."""
    for _ in range(2000):
        dt = float(rng.choice([1e-3, 4e-3]))
        c, s = rng.uniform(1e-3, 0.05), rng.uniform(1e-5, 0.02)
        v, d = rng.uniform(-0.5, 2.5), rng.uniform(-c, c)
        u, inc, total, best = v, d, 0.0, 0.0
        while inc > 0 or u > 0:
            inc = max(inc - s, -c)
            u += inc
            total += dt * u
            best = max(best, total)
        assert braking_reach(v, d, c, s, dt) == pytest.approx(best, rel=1e-9, abs=1e-14)


def test_a_state_outside_the_viable_set_gives_up_jerk_then_acceleration(panda):
    dt, A, J = 1e-3, np.full(7, 10.0), np.full(7, 1000.0)
    box = ViableBox(panda, A, J, position=False)
    lower, upper = -panda.velocity_limit, panda.velocity_limit
    q = panda.reference()
    box.box(q, np.zeros(7), lower, upper, dt)
    # a previous command far outside the velocity box (an unconstrained strategy's)
    u = np.zeros(7)
    u[0] = 5.0 * panda.velocity_limit[0]
    lo, hi = box.box(q, u, lower, upper, dt)
    assert box.given_up[0] == ACCELERATION and np.all(box.given_up[1:] == KEPT)
    assert lo[0] == lower[0] and hi[0] == upper[0]  # the velocity limit is never given up
    # just below the velocity limit while accelerating hard: the jerk set cannot hold it
    box.reset()
    u = np.zeros(7)
    u[1] = upper[1] - 1e-3
    box.box(q, u - dt * A, lower, upper, dt)
    lo, hi = box.box(q, u, lower, upper, dt)  # accelerating at A toward the velocity limit
    assert box.given_up[1] == JERK and lo[1] <= hi[1] <= upper[1]
    assert hi[1] - lo[1] == pytest.approx(min(upper[1], u[1] + dt * A[1]) - (u[1] - dt * A[1]))


def test_without_acceleration_limits_the_box_is_the_position_box(panda, rng):
    """An unlimited acceleration is the gain-1 position box."""
    box = ViableBox(panda, np.full(7, np.inf))
    q = panda.reference()
    lo, hi = box.box(q, rng.normal(size=7), -panda.velocity_limit, panda.velocity_limit, 0.01)
    ref = PositionLimitBox(panda, 1.0)(q, -panda.velocity_limit, panda.velocity_limit, 0.01)
    np.testing.assert_allclose(lo, ref[0], rtol=1e-15)
    np.testing.assert_allclose(hi, ref[1], rtol=1e-15)


def test_published_data_overrides_and_the_planar_arm(panda):
    acc = rate_limits(panda, "acceleration")
    np.testing.assert_array_equal(acc.limit, [15, 7.5, 10, 12.5, 15, 20, 20])
    assert {r.origin for r in acc.rows} == {"published"}
    jerk = rate_limits(panda, "jerk", {"panda_joint2": 100.0}, scale=0.5)
    assert jerk.limit[1] == 50.0 and jerk.limit[0] == 3750.0
    assert jerk.rows[1].origin == "override, scaled x0.5"
    arm = PlanarArm([1.0, 1.0, 1.0])
    none = rate_limits(arm, "acceleration")
    assert np.isinf(none.limit).all() and "no published data" in none.rows[0].note
    np.testing.assert_array_equal(rate_limits(arm, "acceleration", 4.0).limit, [4.0] * 3)
    with pytest.raises(RobotError, match="unknown joint 'panda_joint9'"):
        rate_limits(panda, "jerk", {"panda_joint9": 1.0})
    with pytest.raises(RobotError, match="must be > 0"):
        rate_limits(panda, "acceleration", -1.0)
    with pytest.raises(RobotError, match="needs an acceleration limit"):
        ViableBox(arm, np.array([1.0, np.inf, 1.0]), np.full(3, 10.0))


PAPER_LIMITS = "[limits]\nlower = -10.0     # rad/s, every joint\nupper = 10.0\n"


def paper_with(tmp_path: Path, limits: str) -> Path:
    text = (ROOT / "scenarios" / "paper.toml").read_text()
    head, sep, _ = text.partition("[limits]")
    assert sep, "paper.toml has a [limits] section"
    rest = text[text.index("[[tasks]]"):]
    path = tmp_path / "paper.toml"
    path.write_text(head + limits + "\n" + rest)
    return path


@pytest.mark.parametrize("extra, message", [
    ("acceleration = true", "no published acceleration limits"),
    ("jerk = 100.0", r"\.acceleration: the viable box needs acceleration limits"),
    ("acceleration = 5.0\nposition = true\nposition_gain = 0.5", "position_gain"),
    ("acceleration = 'fast'", "must be true"),
    ("acceleration = 5.0\nacceleration_scale = -1.0", "acceleration_scale"),
])  # fmt: skip
def test_bad_rate_limits_name_the_key(tmp_path, extra, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario(paper_with(tmp_path, "[limits]\nlower = -10.0\nupper = 10.0\n" + extra))


def test_the_planar_arm_takes_acceleration_and_jerk_limits(tmp_path):
    path = paper_with(tmp_path, "[limits]\nlower = -10.0\nupper = 10.0\nacceleration = 50.0\n"
                                "acceleration_scale = 0.5\njerk = { joint1 = 1e4 }\n")
    case = load_scenario(path).cases[0]
    box = case.step_box
    assert isinstance(box, ViableBox) and box.project
    np.testing.assert_array_equal(box.acceleration, [25.0] * 6)
    assert box.jerk is not None and box.jerk[0] == 1e4 and np.isinf(box.jerk[1:]).all()
    assert case.limits["acceleration_scale"] == 0.5
    rows = case.limits["jerk"]
    assert isinstance(rows, list) and [r["origin"] for r in rows][:2] == ["override", "unlimited"]
    # without rate-limit keys the box is the stateless position box, as before
    assert load_scenario(ROOT / "scenarios" / "paper.toml").cases[0].step_box is None


def short_case(name: str, tmp_path: Path, horizon: float):
    text = (ROOT / "scenarios" / name).read_text()
    old = next(line for line in text.splitlines() if line.startswith("horizon"))
    path = tmp_path / name
    path.write_text(text.replace(old, f"horizon = {horizon}"))
    return load_scenario(path).cases[0]


@pytest.mark.parametrize("name", BOUNDED)
def test_every_limit_from_the_traces_of_every_bounded_strategy(tmp_path, name):
    """The joint-limit case at 1 kHz: velocity, position, acceleration and jerk limits at every
    step of the trace (checked from q and qdot alone, from rest), the box non-empty and never
    giving anything up, the applied command inside it; the metrics agree."""
    case = short_case("panda-1khz-joint-limit.toml", tmp_path, 0.8)
    box = case.step_box
    assert isinstance(box, ViableBox) and box.jerk is not None
    trace = simulate(case, get_strategy(name), name)
    robot, dt, u = case.robot, case.dt, trace.qdot
    assert np.all(trace.lower <= trace.upper)
    assert np.all(u >= trace.lower - 1e-15) and np.all(u <= trace.upper + 1e-15)  # projected
    assert np.all(np.abs(u) <= robot.velocity_limit * (1 + 1e-12))
    i = robot.limited_q_index
    assert np.all(trace.q[:, i] <= robot.position_upper[i] + 1e-12)
    assert np.all(trace.q[:, i] >= robot.position_lower[i] - 1e-12)
    a = np.diff(u, axis=0, prepend=0 * u[:1]) / dt
    assert np.all(np.abs(a) <= box.acceleration * (1 + 1e-8))
    jerk = np.diff(a, axis=0, prepend=0 * a[:1]) / dt
    assert np.all(np.abs(jerk) <= box.jerk * (1 + 1e-8))
    assert trace.given_up is not None and np.all(trace.given_up == KEPT)
    assert trace.q[:, 3].max() > robot.position_upper[3] - 1e-3  # it did reach the limit
    run = run_metrics(trace, respects_bounds=True)
    assert run["max_acceleration_ratio"] == pytest.approx((np.abs(a) / box.acceleration).max())
    assert run["jerk_given_up_steps"] == 0 and run["acceleration_given_up_steps"] == 0
    assert run["max_jerk_ratio"] == pytest.approx((np.abs(jerk) / box.jerk).max())
    assert run["max_projection"] == pytest.approx(
        trace.projection.max() if trace.projection is not None else np.nan)


def test_unconstrained_shows_how_far_it_would_trip_the_robot(tmp_path):
    case = short_case("panda-1khz-joint-limit.toml", tmp_path, 0.2)
    trace = simulate(case, get_strategy("unconstrained"))
    cols = limit_columns(trace)
    a = np.diff(trace.qdot, axis=0, prepend=0 * trace.qdot[:1]) / case.dt
    assert isinstance(case.step_box, ViableBox)
    excess = np.maximum(np.abs(a) - case.step_box.acceleration, 0).max()
    assert cols["acceleration_limit_violation"] == pytest.approx(excess) and excess > 100
    assert cols["max_projection"] != cols["max_projection"]  # NaN: unbounded, not projected
    rows = joint_limit_rows(trace)
    assert [r["joint"] for r in rows] == list(case.robot.joint_names)
    j4 = rows[3]
    assert j4["acceleration_time_at_limit"] == pytest.approx(
        case.dt * np.sum(np.abs(a[:, 3]) >= (1 - 1e-6) * 12.5))


def test_metrics_without_rate_limits_are_missing(tmp_path):
    case = load_scenario(ROOT / "scenarios" / "paper.toml").cases[0]
    case.horizon = 0.01
    cols = limit_columns(simulate(case, get_strategy("clip")))
    assert cols["max_acceleration_ratio"] != cols["max_acceleration_ratio"]  # NaN
    assert cols["jerk_given_up_steps"] is None


def test_the_random_robot_suite_takes_acceleration_limits(tmp_path):
    path = ROOT / "scenarios" / "random-robots-acceleration.toml"
    cases = load_scenario(path, cases=6).cases
    for case in cases:
        box = case.step_box
        assert isinstance(box, ViableBox) and box.position and box.jerk is None
        base = int(getattr(case.robot, "base_nv", 0))
        assert np.isinf(box.acceleration[:base]).all() and np.all(box.acceleration[base:] == 10)
        assert "position_gain" not in case.limits and case.limits["position_braking"]
    plain = load_scenario(ROOT / "scenarios" / "random-robots.toml", cases=6).cases
    assert all(isinstance(c.step_box, PositionLimitBox) for c in plain)  # as before
    assert [c.q0.tolist() for c in plain] == [c.q0.tolist() for c in cases]  # the same draws
    bad = tmp_path / "bad.toml"
    bad.write_text(path.read_text().replace("acceleration = 10.0", "acceleration = { a = 1.0 }"))
    with pytest.raises(ScenarioError, match=r"\[random.limits\].acceleration: must be true or"):
        load_scenario(bad, cases=1)
