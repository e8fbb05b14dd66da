"""Inequality rows end to end: the projection strategies' activation against closed forms, the
simulator's split of the rows, the priority check across an inequality, and the runs a
strategy without inequality rows cannot take."""

from __future__ import annotations

import numpy as np
import pytest

from hqp_compare.errors import StrategyError
from hqp_compare.problem import StepProblem, StepResult
from hqp_compare.robots import PlanarArm
from hqp_compare.runner.worker import not_applicable
from hqp_compare.simulation.case import Case
from hqp_compare.simulation.clik import simulate
from hqp_compare.simulation.inequality_rows import InequalityRows
from hqp_compare.strategies.activation import (
    TRANSITION_CAP,
    activated,
    check_buffer,
    solve_activated,
    solve_continuous,
)
from hqp_compare.strategies.registry import get_strategy
from hqp_compare.tasks import make_task

PROJECTIONS = ["unconstrained", "clip", "uniform", "alpha", "sns", "sns-optimal"]


def wall_problem(lo: float = 1.0) -> StepProblem:
    """Level 1: ``qdot_1 >= lo`` (an inequality only); level 2: ``qdot = 0``. The hierarchy's
    answer is ``(lo, 0)`` when ``lo > 0`` (the wall pushes), ``(0, 0)`` when ``lo <= 0``."""
    return StepProblem([np.zeros((0, 2)), np.eye(2)], [np.zeros(0), np.zeros(2)], -5.0, 5.0,
                       inequalities=[(np.array([[1.0, 0.0]]), [lo], [np.inf]), None])  # fmt: skip


@pytest.mark.parametrize("name", PROJECTIONS)
def test_a_broken_row_is_activated_at_its_side_and_a_slack_one_is_not(name):
    strategy = get_strategy(name)
    assert strategy.handles_inequalities
    np.testing.assert_allclose(strategy.solve(wall_problem(1.0)).qdot, [1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(strategy.solve(wall_problem(-1.0)).qdot, [0.0, 0.0], atol=1e-12)


def test_a_finite_buffer_leaves_far_rows_free():
    strategy = get_strategy("alpha", activation_buffer=0.5)
    assert strategy.params()["activation_buffer"] == 0.5
    # the row is within 0.5 of its side: activated; here lo = -0.4 and the level below asks
    # qdot = 0, which keeps it: nothing broken, nothing activated
    np.testing.assert_allclose(strategy.solve(wall_problem(-0.4)).qdot, [0.0, 0.0], atol=1e-12)
    problem = StepProblem([np.zeros((0, 2)), np.eye(2)], [np.zeros(0), np.array([-3.0, 0.0])],
                          -5.0, 5.0, inequalities=[(np.array([[1.0, 0.0]]), [-1.0], [np.inf]),
                                                   None])  # fmt: skip
    # the command -3 breaks the side -1; the buffer 0.5 < 1 leaves the row free
    np.testing.assert_allclose(strategy.solve(problem).qdot, [-3.0, 0.0], atol=1e-12)
    # the default (inf) activates it: C qdot = -1
    np.testing.assert_allclose(get_strategy("alpha").solve(problem).qdot, [-1.0, 0.0], atol=1e-9)
    assert "activation_buffer" not in get_strategy("alpha").params()


def test_activated_appends_rows_to_their_levels():
    C = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    problem = StepProblem([np.ones((1, 2)), 2 * np.ones((1, 2))], [[1.0], [2.0]], -1.0, 1.0,
                          inequalities=[(C[:1], [-1.0], [1.0]), (C[1:], [-1.0, -2.0],
                                                                 [1.0, 2.0])])  # fmt: skip
    sub = activated(problem, np.array([0, 2]), np.array([0.5, -2.0]))
    assert not sub.has_inequalities
    np.testing.assert_array_equal(sub.row_starts, [0, 2, 4])
    np.testing.assert_array_equal(sub.stacked_jacobian, [[1, 1], C[0], [2, 2], C[2]])
    np.testing.assert_array_equal(sub.stacked_velocity, [1.0, 0.5, 2.0, -2.0])


def test_an_equality_problem_is_solved_as_it_is():
    problem = StepProblem([np.eye(2)], [[1.0, 2.0]], -5.0, 5.0)
    seen = []
    solve_activated(lambda p: seen.append(p) or get_strategy("alpha").solve(p), problem)
    assert seen == [problem]


def test_bad_buffer_is_refused_in_one_line():
    with pytest.raises(Exception, match="activation_buffer must be a number >= 0"):
        check_buffer(-1.0)


def keep_out_case(horizon: float = 3.0) -> Case:
    """The paper's arm reaching past a disc that its end effector must go around."""
    arm = PlanarArm([1.0] * 6)
    q0 = np.array([0.3, 0.4, 0.3, 0.2, 0.2, 0.1])
    disc = make_task(arm, "keep_out", name="disc", link=6, centre=[1.5, 4.2], radius=0.5,
                     gain=5.0)  # fmt: skip
    ee = make_task(arm, "position", name="ee", gain=2.0, target=[-1.0, 4.0])
    return Case("disc", arm, q0, [disc, ee], -np.ones(6), np.ones(6), 0.01, horizon)


def test_the_split_keeps_equality_rows_in_the_problem_and_inequality_rows_aside():
    case = keep_out_case()
    starts = np.array([0, 1, 3])
    rows = InequalityRows.of(case.tasks, starts, case.levels())
    assert rows is not None
    np.testing.assert_array_equal(rows.equality, [1, 2])
    np.testing.assert_array_equal(rows.inequality, [0])
    np.testing.assert_array_equal(rows.level_starts, [0, 0, 2])
    np.testing.assert_array_equal(rows.inequality_starts, [0, 1, 1])
    assert InequalityRows.of(case.tasks[1:], starts[1:] - 1, [[0]]) is None


def test_the_exact_cascade_and_alpha_keep_the_disc_and_reach_the_target():
    case = keep_out_case(6.0)
    for name in ("hqp", "alpha"):
        trace = simulate(case, get_strategy(name))
        distance = trace.error_norm[:, 0]
        # O(T^2) of a linearised curved boundary: (gain T)^2 |curvature| scale, far below 1e-2
        assert distance.max() < 1e-3, name
        assert trace.error_norm[-1, 1] < 1e-3, name
        assert not trace.disturbed[:, 0].any(), name


def test_a_strategy_without_inequality_rows_is_not_applicable():
    case = keep_out_case()

    class Plugin(type(get_strategy("alpha"))):
        handles_inequalities = False

    reason = not_applicable(case, Plugin())
    assert "not applicable" in reason and "'disc'" in reason
    assert not_applicable(case, get_strategy("alpha")) == ""
    equality_only = Case("eq", case.robot, case.q0, case.tasks[1:], case.lower, case.upper,
                         case.dt, case.horizon)  # fmt: skip
    assert not_applicable(equality_only, Plugin()) == ""


def approach_problem(d: float, u: float = -3.0, lo2: float = -np.inf) -> StepProblem:
    """Level 1: ``qdot_1 >= -d`` (a row at distance ``d`` [units/s] from its damper side);
    level 2: ``qdot = (u, 0)``, which breaks the row when ``u < -d``."""
    return StepProblem([np.zeros((0, 2)), np.eye(2)], [np.zeros(0), np.array([u, 0.0])],
                       -5.0, 5.0, inequalities=[(np.array([[1.0, 0.0]]), [-d], [np.inf]),
                                                None])  # fmt: skip


def ramp(t: np.ndarray) -> np.ndarray:
    """The activation of a row at ``t = d / b``: 1 at the bound, 0 at the buffer's edge, C^1."""
    t = np.clip(t, 0.0, 1.0)
    return 1.0 - 3.0 * t**2 + 2.0 * t**3


@pytest.mark.parametrize("name", PROJECTIONS)
def test_the_continuous_inverse_is_continuous_where_the_switch_jumps(name):
    b, u, delta = 1.0, -3.0, 1e-6
    continuous = get_strategy(name, activation="continuous", activation_buffer=b)
    switch = get_strategy(name, activation_buffer=b)
    # qdot_1 = (1 - h) u + h (-d): |d qdot_1 / d d| <= max|h'| |u + d| + max h = 1.5 |u| / b + 1
    lipschitz = 1.5 * abs(u) / b + 1.0
    for d in (b, 0.5 * b, 0.1 * b):  # the buffer's edge and inside the ramp
        a, c = (continuous.solve(approach_problem(x, u)).qdot for x in (d - delta, d + delta))
        assert np.abs(a - c).max() <= lipschitz * 2 * delta * (1 + 1e-6), (name, d)
    # the switch activates the row at the edge: from (u, 0) to (-b, 0)
    a, c = (switch.solve(approach_problem(x, u)).qdot for x in (b - delta, b + delta))
    np.testing.assert_allclose(c - a, [u + b, 0.0], atol=1e-6)


@pytest.mark.parametrize("name", PROJECTIONS)
def test_the_continuous_inverse_of_two_rows_in_transition_is_the_closed_form(name):
    """Level 1: rows ``x_1 >= lo_1``, ``x_1 + x_2 >= lo_2``; level 2: ``x = u`` (which breaks
    both, so each row is held at its side): the blend of the four subsets' hierarchies."""
    C, u, lo, b = np.array([[1.0, 0.0], [1.0, 1.0]]), np.array([-2.0, -1.0]), [-0.3, -0.6], 1.0
    problem = StepProblem([np.zeros((0, 2)), np.eye(2)], [np.zeros(0), u], -5.0, 5.0,
                          inequalities=[(C, lo, [np.inf, np.inf]), None])  # fmt: skip
    h1, h2 = ramp(-np.array(lo) / b)
    only_1 = np.array([lo[0], u[1]])  # x_1 = lo_1, x_2 free: u_2
    # x_1 + x_2 = lo_2, then u projected on the null space of (1, 1)
    only_2 = lo[1] / 2 + np.array([u[0] - u[1], u[1] - u[0]]) / 2
    both = np.linalg.solve(C, lo)
    expected = ((1 - h1) * (1 - h2) * u + h1 * (1 - h2) * only_1 + (1 - h1) * h2 * only_2
                + h1 * h2 * both)  # fmt: skip
    result = get_strategy(name, activation="continuous", activation_buffer=b).solve(problem)
    np.testing.assert_allclose(result.qdot, expected, atol=1e-9)
    assert not result.failed and result.message == ""


def random_problem(rng: np.random.Generator, b: float, violated: np.ndarray) -> StepProblem:
    """Three levels on 5 joints; level 1 and 2 carry two inequality rows each, each row
    violated (``lo > 0``, h = 1) where ``violated`` says, else beyond the buffer (h = 0)."""
    rows = []
    for k in range(2):
        lo = np.where(violated[2 * k: 2 * k + 2], rng.uniform(0.1, 1.0, 2),
                      -b - rng.uniform(0.0, 2.0, 2))  # fmt: skip
        rows.append((rng.normal(size=(2, 5)), lo, np.full(2, np.inf)))
    sizes = (1, 2, 5)
    return StepProblem([rng.normal(size=(m, 5)) for m in sizes],
                       [rng.normal(size=m) for m in sizes], -2.0, 2.0,
                       inequalities=rows + [None])  # fmt: skip


@pytest.mark.parametrize("name", PROJECTIONS)
def test_with_every_activation_at_0_or_1_the_continuous_inverse_is_the_switch(name):
    rng = np.random.default_rng(5)
    b = 0.5
    continuous = get_strategy(name, activation="continuous", activation_buffer=b)
    switch = get_strategy(name, activation_buffer=b)
    for _ in range(10):
        problem = random_problem(rng, b, rng.random(4) < 0.5)
        expected = switch.solve(problem)
        result = continuous.solve(problem)
        np.testing.assert_array_equal(result.qdot, expected.qdot)
        assert result.failed == expected.failed and result.message == expected.message


def test_the_cost_is_two_to_the_rows_in_transition_and_the_cap_falls_back_to_the_switch():
    alpha = get_strategy("alpha")
    seen: list[StepProblem] = []

    def counted(problem: StepProblem) -> StepResult:
        seen.append(problem)
        return alpha.solve(problem)

    def wall(r: int) -> StepProblem:  # r rows qdot_1 >= -0.5, all in transition with b = 1
        C = np.zeros((r, 2))
        C[:, 0] = 1.0
        return StepProblem([np.zeros((0, 2)), np.eye(2)], [np.zeros(0), np.zeros(2)], -5.0, 5.0,
                           inequalities=[(C, np.full(r, -0.5), np.full(r, np.inf)),
                                         None])  # fmt: skip

    result = solve_continuous(counted, wall(3), 1.0)
    assert len(seen) == 2**3 and result.message == ""
    seen.clear()
    r = TRANSITION_CAP + 1
    result = solve_continuous(counted, wall(r), 1.0)
    expected = solve_activated(alpha.solve, wall(r), 1.0)
    np.testing.assert_array_equal(result.qdot, expected.qdot)
    assert not result.failed and f"{r} rows in transition" in result.message
    assert len(seen) < 2**r


def test_bad_activation_is_refused_in_one_line():
    with pytest.raises(StrategyError, match="activation must be one of"):
        get_strategy("alpha", activation="smooth")
    for buffer in (float("inf"), 0.0):  # the ramp needs a finite, positive width
        with pytest.raises(StrategyError, match="needs a finite activation_buffer > 0"):
            get_strategy("sns", activation="continuous", activation_buffer=buffer)
    assert "activation" not in get_strategy("alpha", activation_buffer=1.0).params()
    assert get_strategy("alpha", activation="continuous",
                        activation_buffer=1.0).params()["activation"] == "continuous"
