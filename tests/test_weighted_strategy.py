"""``weighted``: one weighted QP -- the primary task really leaks, and the QP is solved exactly."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from hqp_compare import StepProblem, StrategyError, get_strategy
from hqp_compare.strategies.weighted import task_weights
from hqp_compare.testing.problem_generators import random_problems
from hqp_compare.testing.verification import task_residuals


@pytest.fixture(scope="module")
def problems():
    kinds = ["generic", "paper", "saturated", "dependent", "zero_columns", "pinned"]
    return [p for _, p in random_problems(120, seed=11, kinds=kinds)]


def weighted_objective(problem: StepProblem, strategy, x: np.ndarray) -> float:
    w = task_weights(strategy.weights, problem.num_tasks)
    r = task_residuals(problem, x)
    return float(w @ r**2 + strategy.damping(problem) * (x @ x))


def test_the_primary_task_leaks(problems):
    weighted, hqp = get_strategy("weighted"), get_strategy("hqp")
    gaps = []
    for problem in problems:
        r_w = task_residuals(problem, weighted.solve(problem).qdot)[0]
        r_h = task_residuals(problem, hqp.solve(problem).qdot)[0]
        assert r_w >= r_h - 1e-7 * (1 + r_h)  # never better than the exact cascade's optimum
        gaps.append(r_w - r_h)
    assert max(gaps) > 1e-2  # and clearly worse on some problems
    assert np.mean(np.array(gaps) > 1e-6) > 0.1


@pytest.mark.filterwarnings("ignore:Solution may be inaccurate")
def test_optimum_matches_cvxpy(problems):
    strategy = get_strategy("weighted")
    for problem in problems[:40]:
        x = strategy.solve(problem).qdot
        w = task_weights(strategy.weights, problem.num_tasks)
        y = cp.Variable(problem.n)
        tasks = zip(w, problem.jacobians, problem.velocities, strict=True)
        cost = sum(wk * cp.sum_squares(J @ y - v) for wk, J, v in tasks)
        cost = cost + strategy.damping(problem) * cp.sum_squares(y)
        scale = 1.0 + sum(wk * float(v @ v) for wk, v in zip(w, problem.velocities, strict=True))
        cost = cost / scale  # O(1) data for the interior point
        pinned = problem.lower == problem.upper
        box = [y[~pinned] >= problem.lower[~pinned], y[~pinned] <= problem.upper[~pinned]]
        if pinned.any():
            box.append(y[pinned] == problem.lower[pinned])
        cp.Problem(cp.Minimize(cost), box).solve(
            solver="CLARABEL", tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10
        )
        y_val = np.clip(y.value, problem.lower, problem.upper)
        f_mine = weighted_objective(problem, strategy, x)
        f_cvx = weighted_objective(problem, strategy, y_val)
        f_zero = weighted_objective(problem, strategy, np.clip(0.0, problem.lower, problem.upper))
        assert f_mine <= f_cvx + 1e-10 * (1 + f_zero)  # ours is the optimum ...
        assert f_cvx <= f_mine + 1e-6 * (1 + f_zero)  # ... cvxpy's agrees to its accuracy
        assert np.all(x >= problem.lower) and np.all(x <= problem.upper)


@pytest.mark.parametrize("solver", ["quadprog", "proxqp", "osqp", "clarabel"])
def test_every_backend_gives_the_same_optimum(problems, solver):
    reference, other = get_strategy("weighted"), get_strategy("weighted", solver=solver)
    for problem in problems[:30]:
        f_ref = weighted_objective(problem, reference, reference.solve(problem).qdot)
        result = other.solve(problem)
        assert not result.failed
        f = weighted_objective(problem, other, result.qdot)
        assert abs(f - f_ref) <= 1e-9 * (1 + abs(f_ref))


def test_weights_extend_geometrically():
    assert np.allclose(task_weights((1e4, 1e2, 1.0), 5), [1e4, 1e2, 1.0, 1e-2, 1e-4])
    assert np.allclose(task_weights((1e4, 1e2, 1.0), 2), [1e4, 1e2])
    assert np.allclose(task_weights((5.0,), 3), [5.0, 5e-2, 5e-4])
    strategy = get_strategy("weighted", weights=[3.0, 1.0])
    assert strategy.weights == (3.0, 1.0) and type(strategy)(**strategy.params()).weights == (3, 1)


@pytest.mark.parametrize("weights", [[], [1.0, -1.0], "heavy", [float("nan")], 3.0, [True]])
def test_bad_weights_raise(weights):
    with pytest.raises(StrategyError):
        get_strategy("weighted", weights=weights)


def test_unknown_solver_raises():
    with pytest.raises(StrategyError, match="installed"):
        get_strategy("weighted", solver="nosuchsolver")


def test_heavier_primary_leaks_less(problems):
    light = get_strategy("weighted", weights=[1e2, 1e1, 1.0])
    heavy = get_strategy("weighted", weights=[1e6, 1e3, 1.0])
    hqp = get_strategy("hqp")
    leak_light = leak_heavy = 0.0
    for problem in problems[:40]:
        r = task_residuals(problem, hqp.solve(problem).qdot)[0]
        leak_light += task_residuals(problem, light.solve(problem).qdot)[0] - r
        leak_heavy += task_residuals(problem, heavy.solve(problem).qdot)[0] - r
    assert leak_heavy < leak_light


def test_pinned_joints_stay_put():
    problem = StepProblem([np.ones((1, 3))], [np.array([5.0])], [-1.0, 0.5, -1.0], [1.0, 0.5, 1.0])
    x = get_strategy("weighted").solve(problem).qdot
    assert x[1] == 0.5 and np.allclose(x, [1.0, 0.5, 1.0])
