"""The exact cascade with inequality rows (``hqp``) against its cvxpy oracle and by hand, and
the inequality paths of ``weighted`` and ``hqp-daqp``."""

import numpy as np
import pytest

from hqp_compare import StepProblem, StepResult
from hqp_compare.strategies.base import Strategy
from hqp_compare.strategies.hqp_inequalities import level_objectives
from hqp_compare.strategies.registry import get_strategy
from hqp_compare.testing.problem_generators import INEQUALITY_KINDS, random_problems
from hqp_compare.testing.verification import GAP_TOL, residual_table, summarize_gaps

E2 = np.eye(2)


@pytest.fixture(scope="module")
def mixed():
    """200 random mixed problems (feasible, infeasible and degenerate inequality sets) and the
    oracle's per-level objectives and certificates on them."""
    problems = [p for _, p in random_problems(200, seed=11, kinds=INEQUALITY_KINDS)]
    oracle = get_strategy("hqp-cvxpy")
    answers = []
    for p in problems:
        result = oracle.solve(p)
        assert not result.failed, result.message
        answers.append((level_objectives(p, result.qdot), list(oracle.last_certified)))
    return problems, answers


def gaps(strategy, problems, answers):
    """Relative gaps ``(f_k - f_k^oracle) / (1 + f_k^oracle)`` on the levels whose oracle levels
    above are all exact, concatenated."""
    out = []
    for p, (f_oracle, certified) in zip(problems, answers, strict=True):
        result = strategy.solve(p)
        assert not result.failed, result.message
        assert np.all(result.qdot >= p.lower) and np.all(result.qdot <= p.upper)
        f = level_objectives(p, result.qdot)
        for k in range(p.num_tasks):
            out.append((f[k] - f_oracle[k]) / (1.0 + f_oracle[k]))
            if not certified[k]:
                break
    return np.array(out)


def test_hqp_matches_the_oracle_on_every_level_of_random_mixed_problems(mixed):
    g = gaps(get_strategy("hqp"), *mixed)
    assert g.size > 300
    assert np.abs(g).max() <= GAP_TOL  # measured: 3.4e-8


def test_hqp_daqp_meets_satisfiable_top_levels_and_differs_elsewhere(mixed):
    """daqp normalises rows: where the top level can be met it is met (its objective 0, the
    oracle's too), and where it cannot, the row-normalised optimum differs from the exact one."""
    problems, answers = mixed
    daqp = get_strategy("hqp-daqp")
    met, differ = 0, 0
    for p, (f_oracle, _) in zip(problems, answers, strict=True):
        f = level_objectives(p, daqp.solve(p).qdot)
        assert f[0] >= f_oracle[0] - 1e-6 * (1.0 + f_oracle[0])  # never better than exact
        if f_oracle[0] < 1e-9:
            assert f[0] < 1e-4  # daqp's primal_tol 1e-6 on normalised rows: measured 1.1e-5
            met += 1
        elif f[0] - f_oracle[0] > 1e-3 * (1.0 + f_oracle[0]):
            differ += 1
    assert met > 10 and differ > 10


def one_level(target, C, lo, hi, bound=10.0):
    return StepProblem([E2], [np.asarray(target, float)], -bound, bound,
                       inequalities=[(np.atleast_2d(C), lo, hi)])  # fmt: skip


def test_one_inequality_row_active_and_inactive():
    hqp = get_strategy("hqp")
    # min (x1 - 2)^2 + x2^2 + w^2 with x1 - w <= 1: x1 = 1.5, w = 0.5
    np.testing.assert_allclose(hqp.solve(one_level([2, 0], [1, 0], -np.inf, 1.0)).qdot,
                               [1.5, 0.0], atol=1e-8)  # fmt: skip
    # the row x1 <= 3 does not bind: the target itself
    np.testing.assert_allclose(hqp.solve(one_level([2, 0], [1, 0], -np.inf, 3.0)).qdot,
                               [2.0, 0.0], atol=1e-8)  # fmt: skip


def test_a_feasible_level_of_only_inequalities_leaves_the_lower_level_free_inside_it():
    p = StepProblem([np.zeros((0, 2)), E2], [np.zeros(0), np.array([2.0, 3.0])], -10, 10,
                    inequalities=[(np.array([[1.0, 1.0]]), -1.0, 1.0), None])  # fmt: skip
    x = get_strategy("hqp").solve(p).qdot
    f = level_objectives(p, x)
    assert f[0] <= 1e-9  # residual 0
    # the lower level: the projection of (2, 3) onto x1 + x2 <= 1
    np.testing.assert_allclose(x, [0.0, 1.0], atol=1e-8)
    # without the row, the lower level gets its target
    free = StepProblem([np.zeros((0, 2)), E2], [np.zeros(0), np.array([0.2, 0.3])], -10, 10,
                       inequalities=[(np.array([[1.0, 1.0]]), -1.0, 1.0), None])  # fmt: skip
    np.testing.assert_allclose(get_strategy("hqp").solve(free).qdot, [0.2, 0.3], atol=1e-8)


def test_an_infeasible_level_minimises_its_slacks_in_the_least_squares_sense():
    # box [-1, 1]^2; rows x1 + x2 >= 5 and x1 - x2 >= 1: best x = (1, 0)... by hand:
    # w1 = 5 - (x1 + x2), w2 = 1 - (x1 - x2) (when positive); at x = (1, 1): w = (3, 1) -> 10;
    # at x = (1, t): (4 - t)^2 + t^2 minimal at t = 1 within the box -> 10
    C = np.array([[1.0, 1.0], [1.0, -1.0]])
    p = StepProblem([np.zeros((0, 2)), E2], [np.zeros(0), np.array([-1.0, -1.0])], -1, 1,
                    inequalities=[(C, [5.0, 1.0], np.inf), None])  # fmt: skip
    x = get_strategy("hqp").solve(p).qdot
    np.testing.assert_allclose(x, [1.0, 1.0], atol=1e-8)
    np.testing.assert_allclose(level_objectives(p, x)[0], np.sqrt(10.0), rtol=1e-9)


def test_a_lower_level_never_increases_a_higher_levels_violation(mixed):
    """Each level's objective (its slacks included) after the whole cascade equals its value
    when the cascade stops at that level: the levels below kept it."""
    problems, _ = mixed
    hqp = get_strategy("hqp")
    checked = 0
    for p in problems[:60]:
        f = level_objectives(p, hqp.solve(p).qdot)
        for k in range(p.num_tasks - 1):
            top = StepProblem(p.jacobians[: k + 1], p.velocities[: k + 1], p.lower, p.upper,
                              inequalities=p.inequalities[: k + 1])  # fmt: skip
            f_top = level_objectives(top, hqp.solve(top).qdot)
            assert f[k] <= f_top[k] + 1e-7 * (1.0 + f_top[k])
            checked += 1
    assert checked > 40


def test_weighted_keeps_the_top_rows_hard_and_records_its_fallback():
    weighted = get_strategy("weighted")
    C = np.array([[1.0, 1.0]])
    p = StepProblem([np.zeros((0, 2)), E2], [np.zeros(0), np.array([2.0, 3.0])], -10, 10,
                    inequalities=[(C, -1.0, 1.0), None])  # fmt: skip
    result = weighted.solve(p)
    assert not result.failed and result.message == ""
    assert C @ result.qdot <= 1.0 + 1e-9
    infeasible = StepProblem([np.zeros((0, 2)), E2], [np.zeros(0), np.array([2.0, 3.0])], -1, 1,
                             inequalities=[(C, 5.0, 6.0), None])  # fmt: skip
    result = weighted.solve(infeasible)
    assert not result.failed
    assert "infeasible together" in result.message and "soft" in result.message
    assert weighted.softened_steps == 1
    np.testing.assert_allclose(result.qdot, [1.0, 1.0], atol=1e-6)
    weighted.reset()
    assert weighted.softened_steps == 0


def test_weighted_penalises_a_lower_levels_slacks_with_its_weight():
    # level 1: x = (2, 3) with weight 1e4; level 2: x1 + x2 <= 1 soft with weight 1e2:
    # minimise 1e4 ||x - (2, 3)||^2 + 1e2 (x1 + x2 - 1)^2: x = (2, 3) - t (1, 1), t = 4/102
    p = StepProblem([E2, np.zeros((0, 2))], [np.array([2.0, 3.0]), np.zeros(0)], -10, 10,
                    inequalities=[None, (np.array([[1.0, 1.0]]), -np.inf, 1.0)])  # fmt: skip
    t = 4.0 / 102.0
    np.testing.assert_allclose(get_strategy("weighted").solve(p).qdot, [2 - t, 3 - t],
                               atol=1e-7)  # fmt: skip


@pytest.mark.parametrize("name", ["hqp", "weighted", "hqp-daqp", "hqp-cvxpy"])
def test_no_inequality_row_gives_the_same_answer_bit_for_bit(name):
    for _, p in random_problems(12, seed=5):
        plain = get_strategy(name).solve(p).qdot
        same = StepProblem(p.jacobians, p.velocities, p.lower, p.upper,
                           inequalities=[None] * p.num_tasks)  # fmt: skip
        assert not same.has_inequalities
        np.testing.assert_array_equal(get_strategy(name).solve(same).qdot, plain)


class NoInequalities(Strategy):
    name = "test-no-inequalities"

    def solve(self, problem):
        return StepResult(qdot=np.clip(np.zeros(problem.n), problem.lower, problem.upper))


def test_verify_records_a_strategy_without_inequalities_as_not_applicable():
    problems = random_problems(6, seed=2, kinds=("generic", "inequality"))
    table = residual_table({"plain": NoInequalities()}, problems, get_strategy("hqp-cvxpy"))
    assert set(table.loc[~table["applicable"], "kind"]) == {"inequality"}
    summary = summarize_gaps(table)
    assert summary["not_applicable"].sum() == (~table["applicable"]).sum() > 0
    assert summary["errors"].sum() == 0
