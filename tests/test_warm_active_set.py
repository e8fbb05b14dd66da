"""The warm starts of ``hqp`` and ``weighted`` (:mod:`hqp_compare.qp.active_set`,
:mod:`hqp_compare.qp.cascade`): a QP solved on the previous step's active set is accepted
only with a certificate, and then equals the solver path's answer; and the bench's floor."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import PAPER

from hqp_compare import get_strategy
from hqp_compare.bench.benchmark import bench_strategy, floor_timer
from hqp_compare.kernels.backend import NUMBA_AVAILABLE
from hqp_compare.kernels.jacobi_svd import rotation_store
from hqp_compare.problem import StepProblem
from hqp_compare.qp.active_set import warm_weighted
from hqp_compare.qp.cascade import warm_cascade
from hqp_compare.scenario import load_scenario
from hqp_compare.simulation import Case, simulate
from hqp_compare.strategies.fixed_joints import FIXED_JOINT_TOL
from hqp_compare.strategies.task_scaling import HUGE_TASK, TINY_TASK, balanced
from hqp_compare.testing.problem_generators import KINDS, random_problems

pytestmark = pytest.mark.skipif(not NUMBA_AVAILABLE, reason="numba is not installed")


def paper_case(horizon: float) -> Case:
    return Case(**{**vars(load_scenario(PAPER).cases[0]), "horizon": horizon})


@pytest.mark.parametrize("name", ["hqp", "weighted"])
def test_warm_and_solver_paths_agree_along_a_run(name):
    """The same run with and without warm starts: the commands agree to round-off."""
    case = paper_case(0.3)
    warm = simulate(case, get_strategy(name, backend="numba"), name)
    cold = simulate(case, get_strategy(name, backend="numba", warm_start=False), name)
    scale = 1.0 + np.abs(cold.qdot).max()
    assert np.max(np.abs(warm.qdot - cold.qdot)) <= 1e-8 * scale
    assert not warm.failed.any()


def test_most_paper_steps_skip_the_solver():
    """In steady state the previous active set is the right one: the solver is rarely called."""
    strategy = get_strategy("hqp", backend="numba")
    simulate(paper_case(0.3), strategy, "hqp")
    assert strategy.qp.solver_calls < 0.2 * 300 * 3


def test_a_wrong_active_set_is_never_accepted():
    """Random working sets: a certified warm answer is the solver path's optimum, else False."""
    rng = np.random.default_rng(5)
    reference = get_strategy("hqp", backend="numba", warm_start=False)
    accepted = 0
    for _, problem in random_problems(10 * len(KINDS), seed=77):
        expected = reference.solve(problem)
        if expected.failed:
            continue
        n = problem.n
        signs = rng.integers(-1, 2, size=(problem.num_tasks + 1, n)).astype(np.int8)
        signs[rng.random(signs.shape) < 0.7] = 0
        for guess in (signs, np.zeros_like(signs)):
            x = np.empty(n)
            lo, hi = problem.lower, problem.upper
            store = rotation_store(guess.shape[0], n)
            ok = warm_cascade(problem.stacked_jacobian, problem.stacked_velocity,
                              problem.row_starts, lo, hi, FIXED_JOINT_TOL, 1e-9, 1e-10, True,
                              True, HUGE_TASK, TINY_TASK, guess, *store, x)  # fmt: skip
            if ok:
                accepted += 1
                scale = 1.0 + np.abs(expected.qdot).max()
                assert np.max(np.abs(x - expected.qdot)) <= 1e-7 * scale
    assert accepted > 0


@pytest.mark.parametrize("factor", [2.0**40, 2.0**-300])
def test_a_task_to_rescale_is_declined_untouched_then_solved_rescaled(factor):
    """A huge (or a numerically zero) task: the warm cascade returns False without writing its
    state, and ``hqp`` then solves the rescaled problem (``balanced``), with the same command as
    its solver path and as the problem scaled back by hand."""
    warm_solved = 0
    for _, problem in random_problems(3 * len(KINDS), seed=12):
        J = problem.stacked_jacobian.copy()
        v = problem.stacked_velocity.copy()
        a, b = problem.row_starts[:2]
        J[a:b] *= factor
        v[a:b] *= factor
        scaled = StepProblem._from_stacked(J, v, problem.row_starts, problem.lower,
                                           problem.upper)  # fmt: skip
        assert balanced(scaled)[0] is not scaled
        n = problem.n
        signs = np.ones((problem.num_tasks + 1, n), dtype=np.int8)
        rotations, shapes = rotation_store(signs.shape[0], n)
        rotations[:] = 0.5
        before = (rotations.copy(), shapes.copy())
        assert not warm_cascade(J, v, problem.row_starts, problem.lower, problem.upper,
                                FIXED_JOINT_TOL, 1e-9, 1e-10, True, True, HUGE_TASK, TINY_TASK,
                                signs, rotations, shapes, np.empty(n))  # fmt: skip
        assert (signs == 1).all()
        assert np.array_equal(rotations, before[0]) and np.array_equal(shapes, before[1])
        strategy = get_strategy("hqp", backend="numba")
        got = strategy.solve(scaled)
        warm_solved += strategy.qp.solver_calls == 0  # the warm cascade on the rescaled problem
        expected = get_strategy("hqp", backend="numba", warm_start=False).solve(scaled)
        assert got.failed == expected.failed
        close(got.qdot, expected.qdot)
        if factor > 1.0 and not expected.failed:  # the same minimisers as the unscaled problem
            close(got.qdot, get_strategy("hqp", backend="numba", warm_start=False)
                  .solve(problem).qdot)  # fmt: skip
    assert warm_solved > 0


@pytest.mark.parametrize("factor", [2.0**40, 2.0**-40])
def test_weighted_declines_a_task_to_rescale_untouched(factor):
    """A task above ``HUGE_TASK`` or below its inverse: ``warm_weighted`` returns False with
    nothing written, and ``weighted`` gives its solver path's command (the rescaled QP)."""
    for _, problem in random_problems(3 * len(KINDS), seed=13):
        J = problem.stacked_jacobian.copy()
        a, b = problem.row_starts[:2]
        J[a:b] *= factor * 2.0**32 / max(np.abs(J[a:b]).max(), 1e-300) if factor > 1 else factor
        scaled = StepProblem._from_stacked(J, problem.stacked_velocity, problem.row_starts,
                                           problem.lower, problem.upper)  # fmt: skip
        n = problem.n
        signs = np.ones(n, dtype=np.int8)
        x = np.full(n, 7.0)
        sw = np.ones(J.shape[0])
        assert not warm_weighted(J, scaled.stacked_velocity, scaled.row_starts, sw, scaled.lower,
                                 scaled.upper, -1.0, 1e-9, HUGE_TASK, 1.0 / HUGE_TASK, signs,
                                 x)  # fmt: skip
        assert (signs == 1).all() and (x == 7.0).all()
        got = get_strategy("weighted", backend="numba").solve(scaled)
        expected = get_strategy("weighted", backend="numba", warm_start=False).solve(scaled)
        assert got.failed == expected.failed
        # the rescaled weights put 2^80 between the tasks: the solver's tolerance (test_edges)
        close(got.qdot, expected.qdot, 1e-6)


def close(x: np.ndarray, y: np.ndarray, tol: float = 1e-7) -> None:
    assert np.max(np.abs(x - y)) <= tol * (1.0 + np.abs(y).max())


def test_independent_problems_are_solved_in_the_kernel():
    """Without a previous step (a fresh instance per problem), the kernel's primal active-set
    iterations find the optimum of nearly every level: the solver is called for few problems,
    and every answer equals the solver path's."""
    reference = get_strategy("hqp", backend="numba", warm_start=False)
    solved_alone = tried = 0
    for _, problem in random_problems(20 * len(KINDS), seed=31):
        expected = reference.solve(problem)
        if expected.failed:
            continue
        strategy = get_strategy("hqp", backend="numba")
        result = strategy.solve(problem)
        tried += 1
        solved_alone += strategy.qp.solver_calls == 0
        scale = 1.0 + np.abs(expected.qdot).max()
        assert np.max(np.abs(result.qdot - expected.qdot)) <= 1e-7 * scale
    assert solved_alone >= 0.9 * tried, (solved_alone, tried)


def test_bench_floor_columns():
    """QP strategies on daqp get the bare solver time of their steps; the others NaN."""
    case = load_scenario(PAPER).cases[0]
    for name in ("hqp", "weighted", "hqp-daqp"):
        row = bench_strategy(case, name, 20, 5)
        floor = row["floor_median_us"]
        assert isinstance(floor, float) and 0.0 < floor < np.inf
        assert row["vs_floor"] == pytest.approx(row["strategy_median_us"] / floor)
    row = bench_strategy(case, "alpha", 20, 5)
    assert np.isnan(row["floor_median_us"]) and np.isnan(row["vs_floor"])
    assert floor_timer("sns") is None
