"""``hqp`` (every installed backend) against the ``hqp-cvxpy`` oracle, degenerate levels, warm
starts, fallbacks and the parameter checks.

The oracle runs once per module on 260 seeded problems (20 of each kind of
:data:`hqp_compare.testing.verification.KINDS`, degenerate ones included); every backend is compared
with it level by level: no exception, no failed step, the box never left, and no level whose
residual differs from the oracle's by more than ``1e-6 (1 + r)`` -- judged lexicographically, the
first differing level deciding (see
:func:`hqp_compare.testing.verification.lexicographic_verdicts`).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from conftest import PAPER

from hqp_compare import StepProblem, StrategyError, get_strategy
from hqp_compare.kernels.backend import NUMBA_AVAILABLE
from hqp_compare.qp import backend as qp_backend
from hqp_compare.qp.certify import certify, certify_loop
from hqp_compare.qp.solvers import installed_solvers, known_solvers
from hqp_compare.strategies.hqp import HQP
from hqp_compare.testing.problem_generators import KINDS, random_problems
from hqp_compare.testing.verification import lexicographic_verdicts, residual_table, task_residuals

TOL = 1e-6  # relative to 1 + residual
PERSISTENT = [s for s in ("daqp", "proxqp", "osqp") if s in installed_solvers()]
BACKENDS = [pytest.param(s, True, id=s) for s in installed_solvers()] + [
    pytest.param(s, False, id=f"{s}-cold") for s in PERSISTENT
]


@pytest.fixture(scope="module")
def problems() -> list[tuple[str, StepProblem]]:
    return random_problems(20 * len(KINDS), seed=2024)


@pytest.fixture(scope="module")
def oracle_runs(problems):
    """(qdot, residuals, certified levels) of the oracle per problem."""
    oracle = get_strategy("hqp-cvxpy")
    out = []
    for _, problem in problems:
        result = oracle.solve(problem)
        out.append((result, task_residuals(problem, result.qdot), list(oracle.last_certified)))
    return out


def compare(strategy, problems, oracle_runs) -> pd.DataFrame:
    """Residual table of ``strategy`` against the cached oracle runs (as residual_table does)."""

    class Cached:
        name = "cached-oracle"

        def __init__(self):
            self.i = 0
            self.last_certified = None

        def reset(self):
            self.i = 0

        def solve(self, problem):
            result, _, certified = oracle_runs[self.i]
            self.last_certified = certified
            self.i += 1
            return result

    return residual_table({"s": strategy}, problems, Cached())


def assert_matches_oracle(table: pd.DataFrame, problems) -> None:
    assert (table["error"] == "").all(), table.loc[table["error"] != "", "error"].unique()
    assert not table["failed"].any(), "failed steps"
    assert (table["bound_violation"] == 0).all(), "bounds violated"
    verdicts = lexicographic_verdicts(table, TOL)
    differing = verdicts[verdicts["verdict"] != "equal"]
    assert differing.empty, differing.head().to_string()
    usable = table[table["comparable"]]
    rel = usable["gap"].abs() / (1.0 + usable["oracle_residual"])
    assert rel.max() <= TOL, usable.loc[rel.idxmax()].to_dict()


# ------------------------------------------------------------------------------- the oracle


def test_oracle_solves_and_certifies_almost_everything(problems, oracle_runs):
    failed = [i for i, (result, _, _) in enumerate(oracle_runs) if result.failed]
    assert not failed
    certified = [all(c) for _, _, c in oracle_runs]
    assert np.mean(certified) >= 0.97
    for (_, problem), (result, _, _) in zip(problems, oracle_runs, strict=True):
        assert np.all(result.qdot >= problem.lower) and np.all(result.qdot <= problem.upper)


def test_oracle_formulations_agree(problems):
    band = get_strategy("hqp-cvxpy", formulation="band")
    residual = get_strategy("hqp-cvxpy", formulation="residual")
    for _, problem in problems[::7]:
        r1 = task_residuals(problem, band.solve(problem).qdot)
        c1 = band.last_certified
        r2 = task_residuals(problem, residual.solve(problem).qdot)
        c2 = residual.last_certified
        for k in range(problem.num_tasks):
            if not (all(c1[:k]) and all(c2[:k])):
                break
            assert abs(r1[k] - r2[k]) <= TOL * (1 + r1[k])


# ------------------------------------------------------------------------------ per backend


@pytest.mark.parametrize("solver, warm", BACKENDS)
def test_backend_matches_oracle(solver, warm, problems, oracle_runs):
    strategy = get_strategy("hqp", solver=solver, warm_start=warm)
    assert_matches_oracle(compare(strategy, problems, oracle_runs), problems)


def _feasible_first_level(seed: int) -> StepProblem:
    """Level 1 exactly feasible inside the box (6 rows, 7 joints), level 2 a far posture."""
    rng = np.random.default_rng(seed)
    J1 = rng.normal(size=(6, 7))
    v1 = J1 @ rng.uniform(-1, 1, 7)
    return StepProblem([J1, np.eye(7)], [v1, rng.normal(size=7) * 3], -np.ones(7), np.ones(7))


@pytest.mark.parametrize("solver", installed_solvers())
def test_a_tiny_regularization_still_meets_a_feasible_level_on_every_backend(solver):
    """daqp's answer at ``eps = 1e-12`` missed level 1 of seed 227 by 1.1e-5 and was taken on
    its multipliers' signs (stationarity 1.4e-8 relative): every certificate checks it now;
    warm started through 60 problems in a row, none misses the oracle by more than TOL."""
    strategy = get_strategy("hqp", solver=solver, regularization=1e-12)
    oracle = get_strategy("hqp-cvxpy")
    for seed in (227, *range(200, 260)):
        problem = _feasible_first_level(seed)
        result = strategy.solve(problem)
        mine = task_residuals(problem, result.qdot)
        exact = task_residuals(problem, oracle.solve(problem).qdot)
        assert not result.failed and exact[0] < 1e-12
        assert np.all(abs(mine - exact) <= TOL * (1 + exact)), (seed, mine - exact)


def test_the_regularization_bias_of_a_near_singular_level_is_at_most_eps_over_s_squared():
    """README's bound: a level of smallest singular value ``s`` misses the oracle by up to
    ``eps / s^2`` of its velocity (well above TOL at s = 0.0015), never more."""
    rng = np.random.default_rng(0)
    eps, s = 1e-9, 1.5e-3
    strategy, oracle = get_strategy("hqp", regularization=eps), get_strategy("hqp-cvxpy")
    gaps = []
    for _ in range(10):
        U = np.linalg.qr(rng.normal(size=(6, 6)))[0]
        V = np.linalg.qr(rng.normal(size=(7, 7)))[0]
        J1 = U @ np.diag([*rng.uniform(0.5, 2, 5), s]) @ V[:, :6].T
        v1 = rng.normal(size=6) * 0.05
        problem = StepProblem([J1, np.eye(7)], [v1, rng.normal(size=7)], np.full(7, -100.0),
                              np.full(7, 100.0))  # fmt: skip
        mine = task_residuals(problem, strategy.solve(problem).qdot)[0]
        exact = task_residuals(problem, oracle.solve(problem).qdot)[0]
        gaps.append((mine - exact) / np.linalg.norm(v1))
    assert max(gaps) <= eps / s**2 and max(gaps) > 100 * TOL


def test_a_certificate_needs_stationarity():
    """Feasible, on the right sides, with the right signs, but not a minimum: refused."""
    P, q = np.eye(2), np.array([-2.0, 0.5])  # the optimum in [-1, 1]^2: (1, -0.5)
    lb, ub = -np.ones(2), np.ones(2)
    assert certify(np.array([1.0, -0.5]), np.array([1.0, 0.0]), None, lb, ub, P, q)
    off = np.array([1.0, -0.5 + 1e-6])  # not stationary in the free coordinate
    assert certify(off, np.array([1.0, 0.0]), None, lb, ub)  # signs and sides alone pass
    assert not certify(off, np.array([1.0, 0.0]), None, lb, ub, P, q)
    assert not certify(np.array([1.0, -0.5]), np.array([0.5, 0.0]), None, lb, ub, P, q)


@pytest.fixture(scope="module")
def many_problems():
    """780 more problems (60 of each kind) and the oracle's runs on them (slow tests only)."""
    problems = random_problems(60 * len(KINDS), seed=7)
    oracle = get_strategy("hqp-cvxpy")
    runs = []
    for _, problem in problems:
        result = oracle.solve(problem)
        runs.append((result, None, list(oracle.last_certified)))
    return problems, runs


@pytest.mark.slow
@pytest.mark.parametrize("solver", installed_solvers())
def test_backend_matches_oracle_many(solver, many_problems):
    problems, runs = many_problems
    assert_matches_oracle(compare(get_strategy("hqp", solver=solver), problems, runs), problems)


# ------------------------------------------------------------- degenerate levels, one by one


def by_kind(kind, problems, oracle_runs):
    pairs = [(p, r) for p, r in zip(problems, oracle_runs, strict=True) if p[0] == kind]
    return [p for p, _ in pairs], [r for _, r in pairs]


def check_kind(kind, problems, oracle_runs):
    mine, runs = by_kind(kind, problems, oracle_runs)
    assert len(mine) == 20
    assert_matches_oracle(compare(get_strategy("hqp"), mine, runs), mine)
    for _, problem in mine:  # the higher levels stay optimal whatever is added below
        full = task_residuals(problem, get_strategy("hqp").solve(problem).qdot)
        for k in range(1, problem.num_tasks):
            fewer = StepProblem(problem.jacobians[:k], problem.velocities[:k], problem.lower,
                                problem.upper)  # fmt: skip
            alone = task_residuals(fewer, get_strategy("hqp").solve(fewer).qdot)
            assert np.all(np.abs(full[:k] - alone) <= TOL * (1 + alone))


def test_rank_deficient_levels(problems, oracle_runs):
    check_kind("rank_deficient", problems, oracle_runs)


def test_dependent_levels(problems, oracle_runs):
    check_kind("dependent", problems, oracle_runs)


def test_levels_determined_by_the_levels_above(problems, oracle_runs):
    check_kind("determined", problems, oracle_runs)


def test_zero_jacobian_columns(problems, oracle_runs):
    check_kind("zero_columns", problems, oracle_runs)


def test_zero_task(problems, oracle_runs):
    check_kind("zero_task", problems, oracle_runs)


def test_all_joints_saturated(problems, oracle_runs):
    check_kind("saturated", problems, oracle_runs)
    rng = np.random.default_rng(5)
    J = [rng.normal(size=(2, 6)), rng.normal(size=(1, 6)), rng.normal(size=(2, 6))]
    v = [1e5 * rng.normal(size=2), 1e5 * rng.normal(size=1), 1e5 * rng.normal(size=2)]
    problem = StepProblem(J, v, -np.ones(6), np.ones(6))
    result = get_strategy("hqp").solve(problem)
    assert not result.failed
    assert np.allclose(np.abs(result.qdot), 1.0)  # every joint at a bound


def test_pinned_joints(problems, oracle_runs):
    check_kind("pinned", problems, oracle_runs)


def test_all_joints_pinned(problems, oracle_runs):
    check_kind("all_pinned", problems, oracle_runs)
    problem = StepProblem([np.ones((2, 4))], [np.ones(2)], np.full(4, 0.5), np.full(4, 0.5))
    strategy = get_strategy("hqp")
    result = strategy.solve(problem)
    assert not result.failed and np.array_equal(result.qdot, np.full(4, 0.5))
    assert strategy.qp.solver_calls == 0  # no freedom: no level is solved


def test_tiny_velocities(problems, oracle_runs):
    check_kind("tiny", problems, oracle_runs)
    rng = np.random.default_rng(1)
    J = [rng.normal(size=(2, 6)), rng.normal(size=(2, 6))]
    problem = StepProblem(J, [1e-10 * rng.normal(size=2), 1e-10 * rng.normal(size=2)],
                          -10 * np.ones(6), 10 * np.ones(6))  # fmt: skip
    r = task_residuals(problem, get_strategy("hqp").solve(problem).qdot)
    assert np.all(r <= 1e-15)  # both tasks met exactly at that scale


def test_huge_velocities(problems, oracle_runs):
    check_kind("huge", problems, oracle_runs)


def test_boxes_excluding_zero(problems, oracle_runs):
    check_kind("shifted_box", problems, oracle_runs)


def test_paper_configurations(problems, oracle_runs):
    check_kind("paper", problems, oracle_runs)


def test_levels_without_freedom_are_skipped():
    rng = np.random.default_rng(3)
    J1 = rng.normal(size=(5, 5))  # rank 5 = n: everything below is determined
    problem = StepProblem([J1, rng.normal(size=(2, 5)), np.eye(5)],
                          [0.1 * rng.normal(size=5), rng.normal(size=2), np.ones(5)],
                          -10 * np.ones(5), 10 * np.ones(5))  # fmt: skip
    strategy = get_strategy("hqp")
    result = strategy.solve(problem)
    assert not result.failed
    assert np.allclose(J1 @ result.qdot, problem.velocities[0], atol=1e-9)
    assert strategy.qp.solver_calls <= 1


# -------------------------------------------------------------- warm starts and persistence


def _simulate(strategy, horizon=None):
    from hqp_compare.scenario import load_scenario
    from hqp_compare.simulation import simulate

    case = load_scenario(PAPER).cases[0]
    if horizon is not None:
        case.horizon = horizon
    return simulate(case, strategy)


@pytest.mark.parametrize("solver", PERSISTENT)
def test_warm_started_and_cold_simulations_agree(solver):
    horizon = None if solver == "daqp" else 0.3
    warm = _simulate(get_strategy("hqp", solver=solver, warm_start=True), horizon)
    cold = _simulate(get_strategy("hqp", solver=solver, warm_start=False), horizon)
    assert not warm.failed.any() and not cold.failed.any()
    assert np.max(np.abs(warm.qdot - cold.qdot)) <= 1e-6
    assert np.max(np.abs(warm.q - cold.q)) <= 1e-8
    assert np.all(np.abs(warm.qdot) <= 10.0)


def test_reset_forgets_the_solver_objects():
    strategy = get_strategy("hqp", backend="numpy")  # the solver path, whose models persist
    problem = random_problems(1, seed=4, kinds=["paper"])[0][1]
    first = strategy.solve(problem).qdot
    assert strategy.qp._slots  # persistent daqp models, one per level
    strategy.reset()
    assert not strategy.qp._slots and strategy.qp.solver_calls == 0
    assert np.array_equal(strategy.solve(problem).qdot, first)


def test_rejected_warm_answer_is_solved_cold(monkeypatch):
    strategy = get_strategy("hqp")
    problems = [p for _, p in random_problems(20, seed=8, kinds=["paper"])]
    reference = [get_strategy("hqp", warm_start=False).solve(p).qdot for p in problems]
    backend = strategy.qp
    run = type(backend)._run

    def corrupted(self, slot, P, q, C, lb, ub, warm):  # warm answers are garbage
        z, status, lam = run(self, slot, P, q, C, lb, ub, warm)
        return (np.full_like(z, np.nan), None, lam) if warm else (z, status, lam)

    monkeypatch.setattr(type(backend), "_run", corrupted)
    for problem, expected in zip(problems, reference, strict=True):
        result = strategy.solve(problem)
        assert not result.failed
        assert np.allclose(result.qdot, expected, atol=1e-8)
    assert backend.cold_retries > 0


# --------------------------------------------------------------------------------- fallback


def test_solver_failure_falls_back_to_the_levels_above(monkeypatch):
    problem = random_problems(1, seed=9, kinds=["paper"])[0][1]
    strategy = get_strategy("hqp", warm_start=False)  # the solver path, whose level 2 fails
    run = type(strategy.qp)._run

    def fail_level_2(self, slot, P, q, C, lb, ub, warm):
        key = slot[1] if slot and slot[0] == "widened" else slot
        if key[0] == 1:
            raise RuntimeError("solver exploded")
        return run(self, slot, P, q, C, lb, ub, warm)

    monkeypatch.setattr(type(strategy.qp), "_run", fail_level_2)
    monkeypatch.setattr(qp_backend, "polish", lambda *args, **kwargs: None)
    result = strategy.solve(problem)
    assert result.failed
    assert "solver exploded" in result.message and "level 2" in result.message
    alone = HQP(min_norm=False).solve(
        StepProblem(problem.jacobians[:1], problem.velocities[:1], problem.lower, problem.upper)
    )
    assert np.allclose(problem.jacobians[0] @ result.qdot, problem.jacobians[0] @ alone.qdot,
                       atol=1e-9)  # fmt: skip
    assert np.all(result.qdot >= problem.lower) and np.all(result.qdot <= problem.upper)


# ------------------------------------------------------------------------------- parameters


def test_unknown_solver_lists_the_installed_ones():
    with pytest.raises(StrategyError) as info:
        get_strategy("hqp", solver="nosuchsolver")
    for name in installed_solvers():
        assert name in str(info.value)


def test_uninstalled_solver_says_so():
    missing = [s for s in known_solvers() if s not in installed_solvers()]
    if not missing:
        pytest.skip("every qpsolvers backend is installed")
    with pytest.raises(StrategyError, match="not installed"):
        get_strategy("hqp", solver=missing[0])


@pytest.mark.parametrize(
    "params",
    [
        {"solver_options": {"no_such_setting": 1}},
        {"solver": "proxqp", "solver_options": {"no_such_setting": 1}},
        {"solver_options": "tight"},
        {"regularization": 0.0},
        {"regularization": float("nan")},
        {"rank_tol": -1.0},
        {"warm_start": "yes"},
        {"min_norm": 1},
    ],
)
def test_bad_parameters_fail_eagerly(params):
    with pytest.raises(StrategyError):
        get_strategy("hqp", **params)


def test_solver_options_reach_the_solver():
    strategy = get_strategy("hqp", solver="osqp", solver_options={"eps_abs": 1e-6})
    assert strategy.qp.options["eps_abs"] == 1e-6
    assert strategy.qp.options["polishing"] is True  # defaults kept
    assert type(strategy)(**strategy.params()).qp.options == strategy.qp.options


def test_numba_and_numpy_kernels_agree(problems):
    if not NUMBA_AVAILABLE:
        pytest.skip("numba is not installed")
    fast, reference = get_strategy("hqp", backend="numba"), get_strategy("hqp", backend="numpy")
    assert fast.params()["backend"] == "numba" and "backend" not in get_strategy("hqp").params()
    for _, problem in problems[::3]:
        a, b = fast.solve(problem), reference.solve(problem)
        assert a.failed == b.failed
        assert np.max(np.abs(a.qdot - b.qdot)) <= 1e-9 * (1 + np.abs(b.qdot).max())


def test_compiled_certificate_equals_the_numpy_one():
    rng = np.random.default_rng(12)
    for _ in range(300):
        box = bool(rng.integers(2))
        d = int(rng.integers(1, 5))
        m = d if box else int(rng.integers(1, 7))
        C = None if box else rng.normal(size=(m, d))
        z = rng.normal(size=d)
        Cz = z if box else C @ z
        # on, at, beyond, off or infinitely far from the bound (an unbounded side)
        lb = Cz - rng.choice([0.0, 1e-14, -1e-9, 0.3, np.inf], m)
        ub = Cz + rng.choice([0.0, 1e-14, -1e-9, 0.3, np.inf], m)
        lam = rng.choice([-1.0, 0.0, 1.0], m)
        expected = certify(z, lam, C, lb, ub)
        rows = np.zeros((0, 0)) if box else C
        assert certify_loop(z, lam, rows, not box, lb, ub) == expected
        if np.any((lam > 0) & (ub == np.inf)) or np.any((lam < 0) & (lb == -np.inf)):
            assert not expected  # a multiplier on an unbounded side certifies nothing


@pytest.mark.parametrize("backend", ["numpy", "fortran"])
def test_backend_parameter(backend):
    if backend == "fortran":
        with pytest.raises(StrategyError, match="backend"):
            get_strategy("hqp", backend=backend)
    else:
        strategy = get_strategy("hqp", backend=backend)
        assert type(strategy)(**strategy.params()).backend == "numpy"
