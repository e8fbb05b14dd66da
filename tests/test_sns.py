"""Tests of ``sns`` and ``sns-optimal`` (Saturation in the Null Space, Flacco et al. 2015).

Oracles: a linear program for the largest primary scale (scipy's HiGHS) and a convex QP for the
minimum-norm command at a fixed scale (cvxpy with Clarabel).
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from scipy.optimize import linprog

from hqp_compare import StepProblem, get_strategy
from hqp_compare.linalg import null_space_basis

NAMES = ("sns", "sns-optimal")
#: Smallest singular value of ``J_k P_{k-1}`` above which a task is far from singular, so its
#: pseudo-inverse is undamped (default threshold 1e-2) and ``J_k qdot = s_k v_k`` must be exact.
WELL_CONDITIONED = 1e-2


def lp_max_scale(J: np.ndarray, v: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """max s s.t. J qdot = s v, lo <= qdot <= hi, 0 <= s <= 1 (variables [qdot, s])."""
    m, n = J.shape
    c = np.zeros(n + 1)
    c[-1] = -1.0
    res = linprog(
        c,
        A_eq=np.hstack((J, -v[:, None])),
        b_eq=np.zeros(m),
        bounds=[*zip(lo, hi, strict=True), (0.0, 1.0)],
        method="highs",
    )
    assert res.status == 0, res.message
    return float(res.x[-1])


def min_norm_oracle(A_eq: np.ndarray, b_eq: np.ndarray, center, lo, hi) -> np.ndarray:
    """argmin ||x - center|| s.t. A_eq x = b_eq, lo <= x <= hi (cvxpy + Clarabel)."""
    x = cp.Variable(len(lo))
    prob = cp.Problem(cp.Minimize(cp.sum_squares(x - center)), [A_eq @ x == b_eq, x >= lo, x <= hi])
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-11, tol_gap_rel=1e-11, tol_feas=1e-11)
    assert prob.status == cp.OPTIMAL, prob.status
    return x.value


def random_sizes(rng: np.random.Generator, n: int, first: tuple[int, int] = (1, 3)) -> list[int]:
    """Row counts of 2-3 tasks: the primary with ``first`` rows (clipped below n)."""
    p = int(rng.integers(2, 4))
    sizes = [int(rng.integers(first[0], min(first[1], n - 1) + 1))]
    sizes += [int(rng.integers(1, 4)) for _ in range(p - 1)]
    return sizes


def random_box(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    return -rng.uniform(1.0, 10.0, n), rng.uniform(1.0, 10.0, n)


def check_result(problem: StepProblem, result, bound_tol: float = 1e-9) -> None:
    """Box, scales in [0, 1], and ``J_k qdot = s_k v_k`` for every well-posed served task."""
    q = result.qdot
    lo, hi = problem.lower, problem.upper
    assert q.shape == (problem.n,) and np.all(np.isfinite(q))
    assert np.all(q >= lo - bound_tol) and np.all(q <= hi + bound_tol), (q - lo, hi - q)
    s = result.scales
    assert s.shape == (problem.num_tasks,)
    assert np.all(s >= 0.0) and np.all(s <= 1.0)
    served: list[np.ndarray] = []
    for k, (J, v) in enumerate(zip(problem.jacobians, problem.velocities, strict=True)):
        if s[k] <= 0.0:
            continue  # skipped: qdot_k = qdot_{k-1}, nothing promised
        Z = null_space_basis(np.vstack(served)) if served else np.eye(problem.n)
        served.append(J)
        sv = np.linalg.svd(J @ Z, compute_uv=False) if Z.shape[1] else np.zeros(1)
        if J.shape[0] > Z.shape[1] or sv[-1] < WELL_CONDITIONED:
            continue  # rank-deficient (scaled as a whole) or damped: direction not exact
        target = s[k] * v
        err = np.abs(J @ q - target).max()
        assert err <= 1e-8 * max(1.0, np.abs(target).max()), (k, err, s)


def planted_problem(rng: np.random.Generator) -> tuple[StepProblem, float]:
    """A stack whose primary task is feasible at the planted scale ``s_p`` by construction."""
    n = int(rng.integers(5, 10))
    sizes = random_sizes(rng, n)
    lo, hi = random_box(rng, n)
    q = rng.uniform(lo, hi)
    idx = rng.choice(n, int(rng.integers(1, n - sizes[0] + 1)), replace=False)
    q[idx] = np.where(rng.random(idx.size) < 0.5, lo[idx], hi[idx])  # some joints at bounds
    s_p = float(rng.uniform(0.05, 1.0))
    Js = [rng.standard_normal((m, n)) for m in sizes]
    vs = [Js[0] @ q / s_p] + [rng.standard_normal(m) * rng.uniform(1, 40) for m in sizes[1:]]
    return StepProblem(Js, vs, lo, hi), s_p


def lp_problem(rng: np.random.Generator) -> StepProblem:
    n = int(rng.integers(5, 10))
    sizes = random_sizes(rng, n)
    lo, hi = random_box(rng, n)
    Js = [rng.standard_normal((m, n)) for m in sizes]
    vs = [rng.standard_normal(m) * rng.uniform(5, 60) for m in sizes]
    return StepProblem(Js, vs, lo, hi)


# ---------------------------------------------------------------- registry and parameters


@pytest.mark.parametrize("name", NAMES)
def test_registered_with_strict_priority(name):
    strategy = get_strategy(name)
    assert strategy.name == name and strategy.strict_priority and strategy.respects_bounds
    assert set(strategy.params()) == {"damping", "threshold", "tolerance"}


@pytest.mark.parametrize(
    "params",
    [
        {"damping": -1e-3},
        {"damping": float("nan")},
        {"threshold": 0.0},
        {"threshold": float("inf")},
        {"tolerance": -1e-12},
        {"tolerance": 0.0},
        {"tolerance": 1.0},
    ],
)
@pytest.mark.parametrize("name", NAMES)
def test_invalid_parameters_raise(name, params):
    with pytest.raises(ValueError):
        get_strategy(name, **params)


# ---------------------------------------------------------------- hand-made cases (the traps)


@pytest.mark.parametrize("name", NAMES)
def test_joint_with_zero_a_is_no_constraint(name):
    # Joints 2, 3 do not enter the task (a_i = 0 with b_i = 0 inside the box): they must not
    # make the task infeasible. Best state is the first one (scale 2/3), not the last candidate.
    p = StepProblem([np.array([[1.0, 1.0, 0.0, 0.0]])], [np.array([30.0])], -10.0, 10.0)
    r = get_strategy(name).solve(p)
    assert r.scales[0] == pytest.approx(2 / 3, abs=1e-12)
    np.testing.assert_allclose(r.qdot, [10.0, 10.0, 0.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_saturated_solution_is_not_scaled_unsaturated_one(name):
    # Unsaturated: (20, 20, 20) breaks joint 0 (scale 1/2); saturating joint 0 at 10 makes the
    # whole task feasible: s = 1 with qdot = (10, 25, 25), joint 0 exactly at its bound.
    p = StepProblem([np.array([[1.0, 1.0, 1.0]])], [np.array([60.0])], -30.0, [10.0, 30.0, 30.0])
    r = get_strategy(name).solve(p)
    assert r.scales[0] == 1.0
    assert r.qdot[0] == 10.0
    np.testing.assert_allclose(r.qdot, [10.0, 25.0, 25.0], atol=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_joint_fixed_by_a_higher_task(name):
    # Task 1 puts joint 0 on its upper bound and fixes it; task 2 cannot move joint 0 and must
    # saturate joint 1 instead: q1 = 30 s - 10 <= 10, so s_2 = 2/3.
    p = StepProblem(
        [np.array([[1.0, 0.0, 0.0]]), np.array([[1.0, 1.0, 0.0]])],
        [np.array([10.0]), np.array([30.0])],
        -10.0,
        10.0,
    )
    r = get_strategy(name).solve(p)
    np.testing.assert_allclose(r.scales, [1.0, 2 / 3], atol=1e-12)
    np.testing.assert_allclose(r.qdot, [10.0, 10.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_joint_determined_by_saturations_and_higher_task(name):
    # Found by search: task 2's loop reaches a violated joint that neither it nor its
    # saturations can move any more (a row of B is zero); the loop must stop there and restore
    # the best state, which here is the LP optimum 14/19 (task 1 kept exactly).
    p = StepProblem(
        [
            np.array([[-1.0, -1.0, 0.0, -1.0, 1.0], [0.0, -1.0, 1.0, 0.0, 0.0]]),
            np.array([[-1.0, 0.0, -1.0, -1.0, -1.0]]),
        ],
        [np.array([-1.0, -1.0]), np.array([-19.0])],
        [-6.0, -6.0, -9.0, -7.0, -9.0],
        [5.0, 5.0, 3.0, 9.0, 7.0],
    )
    r = get_strategy(name).solve(p)
    check_result(p, r)
    np.testing.assert_allclose(r.scales, [1.0, 14 / 19], atol=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_posture_task_scaled_as_a_whole(name):
    rng = np.random.default_rng(11)
    n = 6
    J1, v1 = rng.standard_normal((2, n)), np.array([3.0, -2.5])  # task 1 inside the box
    v2 = rng.standard_normal(n) * 30.0  # posture asks too much: scaled into the box
    strategy = get_strategy(name)
    q1 = strategy.solve(StepProblem([J1], [v1], -10.0, 10.0)).qdot
    r = strategy.solve(StepProblem([J1, np.eye(n)], [v1, v2], -10.0, 10.0))
    check_result(StepProblem([J1, np.eye(n)], [v1, v2], -10.0, 10.0), r)
    P1 = np.eye(n) - np.linalg.pinv(J1) @ J1
    np.testing.assert_allclose(r.qdot, q1 + r.scales[1] * P1 @ (v2 - q1), atol=1e-10)
    assert r.scales[0] == 1.0 and 0.0 < r.scales[1] < 1.0
    assert np.any(np.isclose(np.abs(r.qdot), 10.0, rtol=0, atol=1e-12))


# ---------------------------------------------------------------- planted feasible solutions


@pytest.mark.parametrize("name", NAMES)
def test_planted_scale_is_reached(name):
    rng = np.random.default_rng(2015)
    strategy = get_strategy(name)
    reached, total, reached_single_row = 0, 150, []
    for _ in range(total):
        p, s_p = planted_problem(rng)
        r = strategy.solve(p)
        check_result(p, r)
        ok = r.scales[0] >= s_p - 1e-4
        reached += ok
        if p.jacobians[0].shape[0] == 1:
            reached_single_row.append(ok)
    print(f"\n{name}: planted primary scale reached in {reached}/{total} problems")
    # SNS saturates greedily, so it can stop below a feasible scale (measured: ~0.6% of planted
    # problems with 3-4 primary rows); with one primary row the greedy order is optimal.
    assert all(reached_single_row)
    assert reached >= 0.97 * total


# ---------------------------------------------------------------- LP oracle for s_1


def test_primary_scale_against_lp_oracle():
    rng = np.random.default_rng(7)
    strategies = {name: get_strategy(name) for name in (*NAMES, "alpha")}
    hits = dict.fromkeys(strategies, 0)
    total = 300
    for _ in range(total):
        p = lp_problem(rng)
        s_lp = lp_max_scale(p.jacobians[0], p.velocities[0], p.lower, p.upper)
        results = {name: st.solve(p) for name, st in strategies.items()}
        for name, r in results.items():
            s1 = float(r.scales[0])
            assert s1 <= s_lp + 1e-7, (name, s1, s_lp)  # no strategy beats the LP
            hits[name] += s1 >= s_lp - 1e-6
        check_result(p, results["sns"])
        check_result(p, results["sns-optimal"])
        assert results["sns-optimal"].scales[0] == results["sns"].scales[0]
    rates = {name: hits[name] / total for name in hits}
    print("\nLP-optimal s_1: " + ", ".join(f"{k} {100 * v:.1f}%" for k, v in rates.items()))
    assert rates["sns"] >= 0.95
    assert rates["sns-optimal"] >= 0.95


# ---------------------------------------------------------------- sns-optimal: minimum norm


def test_optimal_is_minimum_norm_single_task():
    rng = np.random.default_rng(3)
    sns, opt = get_strategy("sns"), get_strategy("sns-optimal")
    shorter = 0
    for _ in range(40):
        n = int(rng.integers(5, 10))
        m = int(rng.integers(1, min(4, n - 1) + 1))
        lo, hi = random_box(rng, n)
        J, v = rng.standard_normal((m, n)), rng.standard_normal(m) * rng.uniform(5, 60)
        p = StepProblem([J], [v], lo, hi)
        a, b = sns.solve(p), opt.solve(p)
        check_result(p, b)
        assert b.scales[0] == a.scales[0]
        s = float(b.scales[0])
        norm_sns, norm_opt = np.linalg.norm(a.qdot), np.linalg.norm(b.qdot)
        assert norm_opt <= norm_sns + 1e-9
        shorter += norm_opt < norm_sns - 1e-9
        if s > 0.0:
            x = min_norm_oracle(J, s * v, np.zeros(n), lo, hi)
            assert norm_opt == pytest.approx(np.linalg.norm(x), rel=1e-6, abs=1e-7)
            np.testing.assert_allclose(b.qdot, x, atol=1e-5)
    assert shorter > 0  # the release step did something on these problems


def test_optimal_second_task_is_minimum_norm_increment():
    rng = np.random.default_rng(5)
    opt = get_strategy("sns-optimal")
    checked = 0
    for _ in range(30):
        n = int(rng.integers(6, 10))
        lo, hi = random_box(rng, n)
        J1, J2 = rng.standard_normal((2, n)), rng.standard_normal((2, n))
        v1, v2 = rng.standard_normal(2) * 8, rng.standard_normal(2) * 30
        q1 = opt.solve(StepProblem([J1], [v1], lo, hi)).qdot
        p = StepProblem([J1, J2], [v1, v2], lo, hi)
        r = opt.solve(p)
        check_result(p, r)
        s2 = float(r.scales[1])
        if s2 <= 0.0 or r.scales[0] <= 0.0:
            continue
        # min ||x - q1|| s.t. J1 x = J1 q1 (task 1 untouched), J2 x = s2 v2, the box
        x = min_norm_oracle(np.vstack((J1, J2)), np.concatenate((J1 @ q1, s2 * v2)), q1, lo, hi)
        got = np.linalg.norm(r.qdot - q1)
        assert got == pytest.approx(np.linalg.norm(x - q1), rel=1e-6, abs=1e-7)
        checked += 1
    assert checked >= 10


# ---------------------------------------------------------------- degenerate input


def _degenerate_cases():
    rng = np.random.default_rng(0)
    n = 6
    zero_row = rng.standard_normal((3, n))
    zero_row[1] = 0.0
    R = rng.standard_normal((2, n))
    return {
        "zero Jacobian row": ([zero_row], [np.array([50.0, 3.0, 1.0])]),
        "zero Jacobian": ([np.zeros((2, n)), R], [np.ones(2), np.full(2, 40.0)]),
        "zero velocities": ([R, rng.standard_normal((2, n))], [np.zeros(2), np.zeros(2)]),
        "rank-deficient task": (
            [np.vstack((R, R[0] + R[1])), np.eye(n)],
            [np.array([30.0, -20.0, 10.0]), np.full(n, 50.0)],
        ),
        "all joints saturate": ([R, np.eye(n)], [np.array([1e3, -1e3]), np.full(n, 1e3)]),
        "tiny velocities": (
            [R, rng.standard_normal((3, n))],
            [np.full(2, 1e-10), np.full(3, 1e-10)],
        ),
        "huge velocities": (
            [R, rng.standard_normal((3, n)), np.eye(n)],
            [np.full(2, 1e6), np.full(3, -1e6), np.full(n, 1e6)],
        ),
        "square primary": ([rng.standard_normal((n, n))], [rng.standard_normal(n) * 100]),
        "more rows than freedoms": (
            [rng.standard_normal((4, n)), rng.standard_normal((4, n))],
            [np.full(4, 30.0), np.full(4, 30.0)],
        ),
        "repeated task": ([R, R, R], [np.full(2, 30.0), np.full(2, 30.0), np.ones(2)]),
        "task without rows": ([np.zeros((0, n)), R], [np.zeros(0), np.ones(2)]),
        "single joint": ([np.ones((1, 1))], [np.array([100.0])]),
        "nearly singular": (
            [np.vstack((R[0], R[0] + 1e-7 * R[1])), rng.standard_normal((2, n))],
            [np.array([20.0, -20.0]), np.full(2, 5.0)],
        ),
    }


@pytest.mark.parametrize("box", [(-10.0, 10.0), (0.0, 10.0), (1.0, 2.0), (-10.0, -1.0), (0.0, 0.0)])
@pytest.mark.parametrize("case", sorted(_degenerate_cases()))
@pytest.mark.parametrize("name", NAMES)
def test_degenerate_input_never_raises_and_stays_in_box(name, case, box):
    Js, vs = _degenerate_cases()[case]
    p = StepProblem(Js, vs, *box)
    r = get_strategy(name).solve(p)
    q = r.qdot
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(r.scales))
    assert np.all(q >= p.lower - 1e-12) and np.all(q <= p.upper + 1e-12)
    assert np.all(r.scales >= 0.0) and np.all(r.scales <= 1.0)


@pytest.mark.parametrize("name", NAMES)
def test_huge_and_tiny_velocities_keep_direction(name):
    rng = np.random.default_rng(1)
    J = rng.standard_normal((2, 6))
    for speed in (1e-10, 1.0, 1e6):
        v = rng.standard_normal(2) * speed
        p = StepProblem(
            [J, rng.standard_normal((2, 6))], [v, rng.standard_normal(2) * speed], -1, 1
        )
        r = get_strategy(name).solve(p)
        check_result(p, r)
        assert r.scales[0] > 0.0
