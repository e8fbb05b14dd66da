"""``hqp-daqp``: DAQP's hierarchical mode -- bounds, a feasible primary, its row-normalised
objective, warm starts and the fallback."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from hqp_compare import StepProblem, StrategyError, get_strategy
from hqp_compare.strategies.hqp_daqp import HQPDaqp
from hqp_compare.testing.problem_generators import KINDS, random_problems
from hqp_compare.testing.verification import task_residuals


def test_bounds_respected_on_every_kind():
    strategy = get_strategy("hqp-daqp")
    for kind, problem in random_problems(10 * len(KINDS), seed=21):
        result = strategy.solve(problem)
        assert result.qdot.shape == (problem.n,) and np.isfinite(result.qdot).all(), kind
        assert np.all(result.qdot >= problem.lower) and np.all(result.qdot <= problem.upper), kind


def feasible_primary(rng: np.random.Generator) -> StepProblem:
    """The primary task is reachable inside the box; the lower ones usually are not."""
    n = int(rng.integers(4, 8))
    lo, hi = -rng.uniform(2, 10, n), rng.uniform(2, 10, n)
    J1 = rng.normal(size=(int(rng.integers(1, 3)), n))
    x_in = rng.uniform(0.5 * lo, 0.5 * hi)
    J = [J1, rng.normal(size=(2, n)), rng.normal(size=(1, n))]
    v = [J1 @ x_in, 100 * rng.normal(size=2), 100 * rng.normal(size=1)]
    return StepProblem(J, v, lo, hi)


def test_primary_matches_hqp_when_it_is_feasible():
    rng = np.random.default_rng(22)
    daqp, hqp = get_strategy("hqp-daqp"), get_strategy("hqp")
    for _ in range(100):
        problem = feasible_primary(rng)
        r_daqp = task_residuals(problem, daqp.solve(problem).qdot)[0]
        r_hqp = task_residuals(problem, hqp.solve(problem).qdot)[0]
        scale = 1 + np.abs(problem.velocities[0]).max()
        assert r_hqp <= 1e-8 * scale
        assert abs(r_daqp - r_hqp) <= 1e-5 * scale


def test_it_optimises_a_row_normalised_residual():
    """Level 1 of hqp-daqp is the optimum of sum_i ((J_i x - v_i) / ||J_i||)^2 over the box."""
    strategy = get_strategy("hqp-daqp")
    rng = np.random.default_rng(23)
    differs = 0
    for _ in range(20):
        n = 6
        J = rng.normal(size=(2, n)) * np.array([[5.0], [0.5]])  # rows of very different norms
        v = 200 * rng.normal(size=2)
        problem = StepProblem([J], [v], -np.ones(n), np.ones(n))
        x = strategy.solve(problem).qdot
        norms = np.linalg.norm(J, axis=1)
        y = cp.Variable(n)
        objective = cp.sum_squares(cp.multiply(1 / norms, J @ y - v))
        cp.Problem(cp.Minimize(objective), [y >= -1, y <= 1]).solve(solver="CLARABEL")
        f = np.sum(((J @ x - v) / norms) ** 2)
        assert f <= objective.value * (1 + 1e-6) + 1e-6
        r_exact = task_residuals(problem, get_strategy("hqp").solve(problem).qdot)[0]
        differs += np.linalg.norm(J @ x - v) > r_exact + 1e-6 * (1 + r_exact)
    assert differs > 0  # ... which is not the exact cascade's optimum
    assert "row-normalised" in HQPDaqp.__doc__ or "row-normalised" in HQPDaqp.description


def test_warm_and_cold_agree_along_a_trajectory():
    from conftest import PAPER

    from hqp_compare.scenario import load_scenario
    from hqp_compare.simulation import simulate

    case = load_scenario(PAPER).cases[0]
    case.horizon = 0.3
    warm = simulate(case, get_strategy("hqp-daqp", warm_start=True))
    cold = simulate(case, get_strategy("hqp-daqp", warm_start=False))
    assert not warm.failed.any() and not cold.failed.any()
    assert np.max(np.abs(warm.qdot - cold.qdot)) <= 1e-6


def test_failure_falls_back_to_the_exact_cascade(monkeypatch):
    problem = random_problems(1, seed=24, kinds=["paper"])[0][1]
    monkeypatch.setattr(HQPDaqp, "_run", lambda self, *args: (None, -2))
    result = get_strategy("hqp-daqp").solve(problem)
    assert result.failed and "exit flag -2" in result.message and "hqp cascade" in result.message
    assert np.allclose(result.qdot, get_strategy("hqp").solve(problem).qdot)


def test_reset_drops_the_models():
    strategy = get_strategy("hqp-daqp", warm_start=True)
    problem = random_problems(1, seed=25, kinds=["paper"])[0][1]
    first = strategy.solve(problem).qdot
    assert strategy._models
    strategy.reset()
    assert not strategy._models
    assert np.allclose(strategy.solve(problem).qdot, first)


@pytest.mark.parametrize(
    "params",
    [
        {"regularization": 0.0},
        {"warm_start": 1},
        {"solver_options": {"bogus": 1}},
        {"solver_options": [1]},
    ],  # fmt: skip
)
def test_bad_parameters_raise(params):
    with pytest.raises(StrategyError):
        get_strategy("hqp-daqp", **params)
