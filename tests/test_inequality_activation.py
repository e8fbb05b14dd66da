"""Inequality rows end to end: the projection strategies' activation against closed forms, the
simulator's split of the rows, the priority check across an inequality, and the runs a
strategy without inequality rows cannot take."""

from __future__ import annotations

import numpy as np
import pytest

from hqp_compare.problem import StepProblem
from hqp_compare.robots import PlanarArm
from hqp_compare.runner.worker import not_applicable
from hqp_compare.simulation.case import Case
from hqp_compare.simulation.clik import simulate
from hqp_compare.simulation.inequality_rows import InequalityRows
from hqp_compare.strategies.activation import activated, check_buffer, solve_activated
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
