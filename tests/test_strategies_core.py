"""The paper's four strategies and the hqp cascade against closed forms and oracles."""

import cvxpy as cp
import numpy as np
import pytest

from hqp_compare import StepProblem, get_strategy
from hqp_compare.strategies.projection import roundoff_slack, task_contributions
from hqp_compare.testing.problem_generators import random_stack as random_problem

LIMITED = ["clip", "uniform", "alpha", "hqp"]


def problems(rng, count=100, **kw):
    return [random_problem(rng, asymmetric=bool(i % 2), **kw) for i in range(count)]


@pytest.mark.parametrize("name", LIMITED)
def test_limited_strategies_respect_bounds(rng, name):
    strategy = get_strategy(name)
    for p in problems(rng):
        qdot = strategy.solve(p).qdot
        assert qdot.shape == (p.n,)
        assert np.all(qdot <= p.upper + 1e-12) and np.all(qdot >= p.lower - 1e-12)


def test_unconstrained_is_augmented_projection_closed_form(rng):
    """Paper eq. 6 with full-rank Jacobians: J_a^+ v_a + N_a J_b^+ v_b + N_ab J_c^+ v_c."""
    for p in problems(rng, 30):
        pinv = np.linalg.pinv
        expected = np.zeros(p.n)
        for k, (J, v) in enumerate(zip(p.jacobians, p.velocities, strict=True)):
            above = np.vstack(p.jacobians[:k]) if k else np.zeros((0, p.n))
            N = np.eye(p.n) - (pinv(above) @ above if k else 0)
            expected += N @ pinv(J) @ v
        np.testing.assert_allclose(get_strategy("unconstrained").solve(p).qdot, expected,
                                   atol=1e-9)  # fmt: skip
        # the primary task is met exactly without limits
        np.testing.assert_allclose(p.jacobians[0] @ expected, p.velocities[0], atol=1e-8)


def test_clip_closed_form(rng):
    for p in problems(rng, 50):
        u = get_strategy("unconstrained").solve(p).qdot
        np.testing.assert_array_equal(get_strategy("clip").solve(p).qdot,
                                      np.minimum(np.maximum(u, p.lower), p.upper))  # fmt: skip


def test_uniform_closed_form(rng):
    for p in problems(rng, 50):
        u = get_strategy("unconstrained").solve(p).qdot
        ratios = [(p.upper[j] if u[j] > 0 else p.lower[j]) / u[j] for j in range(p.n) if u[j]]
        c = min([1.0, *ratios])
        res = get_strategy("uniform").solve(p)
        np.testing.assert_allclose(res.qdot, c * u, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(res.scales, c)


def brute_force_omega(qk, lo, hi, tol, grid=100_001):
    """max {beta in (0, 1]: lo - tol <= beta qk <= hi + tol} by exhaustive search on a grid."""
    betas = np.linspace(0, 1, grid)[1:]
    inside = np.all((np.outer(betas, qk) >= lo - tol) & (np.outer(betas, qk) <= hi + tol), axis=1)
    return betas[inside].max() if inside.any() else 0.0


def test_alpha_scales_match_brute_force_and_keep_primary_direction(rng):
    alpha = get_strategy("alpha")
    for p in problems(rng, 60):
        res = alpha.solve(p)
        contributions = task_contributions(p)
        lo, hi = p.lower.copy(), p.upper.copy()
        tol = roundoff_slack(p)  # alpha's documented round-off slack
        for k, qk in enumerate(contributions):  # paper eqs. 10-15, recomputed by search
            beta = brute_force_omega(qk, lo, hi, tol)
            assert abs(res.scales[k] - beta) <= 2e-5, (k, res.scales[k], beta)
            lo, hi = lo - res.scales[k] * qk, hi - res.scales[k] * qk
        combined = sum(a * q for a, q in zip(res.scales, contributions, strict=True))
        np.testing.assert_allclose(res.qdot, combined, atol=1e-12)
        J1, v1 = p.jacobians[0], p.velocities[0]
        np.testing.assert_allclose(
            J1 @ res.qdot, res.scales[0] * v1, atol=1e-9 * (1 + abs(v1).max())
        )


def test_alpha_is_unconstrained_when_feasible(rng):
    p = random_problem(rng, n=6, speed=0.01)
    np.testing.assert_allclose(get_strategy("alpha").solve(p).qdot,
                               get_strategy("unconstrained").solve(p).qdot)  # fmt: skip
    np.testing.assert_array_equal(get_strategy("alpha").solve(p).scales, 1.0)


def oracle_cascade(p: StepProblem, band=1e-7):
    """Lexicographic cascade in cvxpy: minimal residual per level, fixing the levels above."""
    x = cp.Variable(p.n)
    fixed, residuals = [], []
    for J, v in zip(p.jacobians, p.velocities, strict=True):
        cons = [x >= p.lower, x <= p.upper, *fixed]
        cp.Problem(cp.Minimize(cp.sum_squares(J @ x - v)), cons).solve(solver=cp.CLARABEL)
        y = J @ x.value
        residuals.append(float(np.linalg.norm(y - v)))
        # fix the achieved task velocity (a band on y, not on the residual: a residual band
        # lets y drift by ~sqrt(band) along the optimal face)
        fixed.append(cp.abs(J @ x - y) <= band * (1 + np.abs(y).max()))
    return np.array(residuals)


def test_hqp_is_lexicographically_optimal_against_cvxpy(rng):
    hqp = get_strategy("hqp")
    for p in problems(rng, 25):
        qdot = hqp.solve(p).qdot
        mine = np.array([np.linalg.norm(J @ qdot - v) for J, v in zip(p.jacobians, p.velocities,
                                                                      strict=True)])  # fmt: skip
        oracle = oracle_cascade(p)
        scale = 1 + np.array([np.linalg.norm(v) for v in p.velocities])
        assert np.all(mine <= oracle + 1e-5 * scale), (mine, oracle)
        # and it is not better than optimal at the first level (the oracle is a true optimum)
        assert mine[0] >= oracle[0] - 1e-5 * scale[0]


def test_hqp_degenerate_levels_do_not_crash():
    n = 4
    J = np.ones((2, n))  # rank 1, dependent rows
    p = StepProblem([J, J, np.eye(n)], [np.array([100.0, 100.0]), np.array([1.0, -1.0]),
                                        np.zeros(n)], -np.ones(n), np.ones(n))  # fmt: skip
    res = get_strategy("hqp").solve(p)
    assert not res.failed
    np.testing.assert_allclose(res.qdot, 1.0, atol=1e-8)  # all joints saturated toward 100
