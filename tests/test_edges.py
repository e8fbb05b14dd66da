"""Every built-in strategy at the edges of the step problem: infinite bounds (a free-flyer base),
zero-row tasks, Jacobians of 1e160, 1e200 and 1e-160 entries, boxes such as ``[-1e-9, 1e9]``,
and the validation of :class:`~hqp_compare.StepProblem` (complex, boolean or string values,
non-numeric ``dt``, mismatched lengths, generators, missing arguments).

Exact answers come from closed forms (pseudo-inverses, weighted least squares) and from the cvxpy
oracle ``hqp-cvxpy``; see ``docs/reliability.md`` for what each strategy does at each edge.
"""

from __future__ import annotations

import numpy as np
import pytest

from hqp_compare import ProblemError, StepProblem
from hqp_compare.errors import HqpCompareError
from hqp_compare.kernels.backend import NUMBA_AVAILABLE, use_backend
from hqp_compare.kernels.status import RESCALE
from hqp_compare.qp import backend as qp_backend
from hqp_compare.qp.solvers import installed_solvers
from hqp_compare.strategies import get_strategy, strategy_class
from hqp_compare.strategies.task_scaling import HUGE_TASK, TINY_TASK, balanced
from hqp_compare.strategies.weighted import task_weights

ALL = ["unconstrained", "clip", "uniform", "alpha", "sns", "sns-optimal", "hqp", "hqp-daqp",
       "weighted", "hqp-cvxpy"]  # fmt: skip
#: Strategies whose command, with every bound infinite, is the exact lexicographic least-squares
#: (minimum-norm) solution of the stack.
LEXICOGRAPHIC = ["sns", "sns-optimal", "hqp", "hqp-cvxpy"]
#: eq. (6) with its augmented projection: the same command with and without bounds.
PROJECTION = ["unconstrained", "clip", "uniform", "alpha"]
BOX_TOL = 1e-9
#: weighted's minimiser in the directions no task uses is set by its damping ``1e-9`` relative to
#: its Hessian: a condition number of ~1e9, so round-off moves it by ~1e-7 there.
WEIGHTED_TOL = 1e-6


@pytest.fixture(scope="module")
def oracle():
    return get_strategy("hqp-cvxpy")


def solve(name: str, problem: StepProblem, **params):
    return get_strategy(name, **params).solve(problem)


def assert_valid(name: str, problem: StepProblem, result) -> None:
    """Finite, of shape (n,), in the box for strategies that promise it; scales in [0, 1]."""
    qdot = result.qdot
    assert qdot.shape == (problem.n,), name
    assert np.all(np.isfinite(qdot)), (name, qdot)
    if strategy_class(name).respects_bounds:
        tol = BOX_TOL * (1.0 + np.abs(qdot).max())
        assert np.all(qdot >= problem.lower - tol) and np.all(qdot <= problem.upper + tol), name
    if result.scales is not None:
        assert np.all((result.scales >= 0) & (result.scales <= 1)), (name, result.scales)


def lexicographic(jacobians, velocities) -> np.ndarray:
    """The exact minimum-norm lexicographic least-squares solution (no bounds): each level's
    minimum-norm correction in the null space of the levels above."""
    n = jacobians[0].shape[1]
    x, Z = np.zeros(n), np.eye(n)
    for J, v in zip(jacobians, velocities, strict=True):
        if J.shape[0] == 0 or Z.shape[1] == 0:
            continue
        A = J @ Z
        x = x + Z @ np.linalg.lstsq(A, v - J @ x, rcond=1e-10)[0]
        _, s, Vt = np.linalg.svd(A)
        r = int(np.count_nonzero(s > 1e-10 * max(1.0, s[0])))
        Z = Z @ Vt[r:].T
    return x


def augmented(jacobians, velocities) -> np.ndarray:
    """eq. (6): ``sum_k N_{1..k-1} J_k^+ v_k`` with exact pseudo-inverses and projectors."""
    n = jacobians[0].shape[1]
    x, N = np.zeros(n), np.eye(n)
    for k, (J, v) in enumerate(zip(jacobians, velocities, strict=True)):
        x = x + N @ np.linalg.pinv(J) @ v
        S = np.vstack(jacobians[: k + 1])
        N = np.eye(n) - np.linalg.pinv(S) @ S
    return x


def well_conditioned_stack(seed: int, n: int = 8, dims=(2, 2, 2), speed: float = 3.0):
    """Tasks whose every level has singular values above 0.3 in the freedom left (no damping
    anywhere, so damped and exact inverses coincide)."""
    rng = np.random.default_rng(seed)
    while True:
        Js = [rng.normal(size=(m, n)) for m in dims]
        Z, ok = np.eye(n), True
        for J in Js:
            s = np.linalg.svd(J @ Z, compute_uv=False)
            ok &= bool(s.min() > 0.3)
            _, _, Vt = np.linalg.svd(J @ Z)
            Z = Z @ Vt[J.shape[0] :].T
        if ok:
            return Js, [speed * rng.normal(size=m) for m in dims]


def free_flyer(seed: int, n: int = 12, base: int = 6, bound: float = 1.0, speed: float = 5.0):
    """A humanoid-like step: ``base`` unbounded coordinates (a floating base), the others in
    ``[-bound, bound]``; the tasks ask for more than the box allows."""
    rng = np.random.default_rng(seed)
    Js = [rng.normal(size=(3, n)), rng.normal(size=(3, n)), np.eye(n)]
    vs = [speed * rng.normal(size=3), speed * rng.normal(size=3), rng.normal(size=n)]
    lo = np.full(n, -bound)
    hi = np.full(n, bound)
    lo[:base], hi[:base] = -np.inf, np.inf
    return StepProblem(Js, vs, lo, hi)


# -- infinite bounds ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize("seed", range(3))
def test_free_flyer_bounds_are_respected_and_the_base_is_free(name, seed):
    problem = free_flyer(seed)
    result = solve(name, problem)
    assert not result.failed, (name, result.message)
    assert_valid(name, problem, result)


@pytest.mark.parametrize("seed", [0, 1, 3, 4])
def test_hqp_with_infinite_bounds_matches_the_oracle(seed, oracle):
    problem = free_flyer(seed)
    exact = oracle.solve(problem)
    assert all(oracle.last_certified), "the oracle certifies every level of these seeds"
    result = solve("hqp", problem)
    assert not result.failed
    gap = float(np.abs(result.qdot - exact.qdot).max())
    assert gap <= 1e-8 * (1.0 + np.abs(exact.qdot).max()), gap
    # the unbounded base moves beyond any finite bound: it is used, not boxed
    assert np.abs(exact.qdot[:6]).max() > 1.0


@pytest.mark.parametrize("solver", installed_solvers())
def test_every_qp_backend_handles_infinite_bounds(solver, oracle):
    problem = free_flyer(1)
    exact = oracle.solve(problem).qdot
    for warm in (False, True):
        strategy = get_strategy("hqp", solver=solver, warm_start=warm)
        for _ in range(2):  # the second step is warm-started
            result = strategy.solve(problem)
            assert not result.failed, (solver, result.message)
            assert np.abs(result.qdot - exact).max() <= 1e-7 * (1.0 + np.abs(exact).max())


def test_one_sided_infinite_bounds(oracle):
    rng = np.random.default_rng(3)
    n = 7
    Js = [rng.normal(size=(3, n)), rng.normal(size=(2, n)), np.eye(n)]
    vs = [5 * rng.normal(size=3), 5 * rng.normal(size=2), rng.normal(size=n)]
    lo = np.where(rng.random(n) < 0.5, -np.inf, -0.5)
    hi = np.where(lo == -np.inf, 0.5, np.where(rng.random(n) < 0.5, np.inf, 0.5))
    problem = StepProblem(Js, vs, lo, hi)
    exact = oracle.solve(problem).qdot
    for name in ALL:
        result = solve(name, problem)
        assert_valid(name, problem, result)
    for name in ("hqp",):
        gap = np.abs(solve(name, problem).qdot - exact).max()
        assert gap <= 1e-8 * (1.0 + np.abs(exact).max()), (name, gap)


@pytest.mark.parametrize("seed", range(3))
def test_all_bounds_infinite_give_the_closed_forms(seed):
    Js, vs = well_conditioned_stack(seed)
    problem = StepProblem(Js, vs, -np.inf, np.inf)
    lexi = lexicographic(Js, vs)
    aug = augmented(Js, vs)
    scale = 1.0 + np.abs(lexi).max()
    for name in PROJECTION:
        result = solve(name, problem)
        np.testing.assert_allclose(result.qdot, aug, rtol=0, atol=1e-10 * scale, err_msg=name)
        if result.scales is not None:
            np.testing.assert_array_equal(result.scales, 1.0)
    for name in LEXICOGRAPHIC:
        result = solve(name, problem)
        np.testing.assert_allclose(result.qdot, lexi, rtol=0, atol=1e-8 * scale, err_msg=name)
    # hqp-daqp: every level is achievable here, so row normalisation changes nothing, but its
    # soft constraints are met to daqp's tolerances only
    gap = np.abs(solve("hqp-daqp", problem).qdot - lexi).max()
    assert gap <= 1e-3 * scale, gap
    # weighted: the weighted least squares with its relative damping (on a square stack, whose
    # Hessian is well conditioned: see WEIGHTED_TOL otherwise)
    Js, vs = well_conditioned_stack(seed, n=6)
    strategy = get_strategy("weighted")
    w = np.repeat(task_weights(strategy.weights, 3), [J.shape[0] for J in Js])
    J, v = np.vstack(Js), np.concatenate(vs)
    H = J.T @ (w[:, None] * J)
    eps = strategy.regularization * H.diagonal().max()
    closed = np.linalg.solve(H + eps * np.eye(J.shape[1]), J.T @ (w * v))
    result = strategy.solve(StepProblem(Js, vs, -np.inf, np.inf)).qdot
    np.testing.assert_allclose(result, closed, rtol=0, atol=1e-9 * (1.0 + np.abs(closed).max()))


def test_unconstrained_ignores_infinite_bounds():
    problem = free_flyer(2)
    bounded = StepProblem(problem.jacobians, problem.velocities, -1.0, 1.0)
    np.testing.assert_array_equal(
        solve("unconstrained", problem).qdot, solve("unconstrained", bounded).qdot
    )


def test_unbounded_variables_never_reach_the_qp_solver(monkeypatch):
    """Rows of joints unbounded on both sides are dropped, never replaced by big numbers."""
    seen = []
    run = qp_backend.QPBackend.solve

    def spy(self, slot, P, q, C, lb, ub, *args, **kwargs):
        seen.append((C is None, lb.copy(), ub.copy()))
        return run(self, slot, P, q, C, lb, ub, *args, **kwargs)

    monkeypatch.setattr(qp_backend.QPBackend, "solve", spy)
    problem = free_flyer(0)
    for name in ("hqp", "weighted"):
        seen.clear()
        get_strategy(name, warm_start=False).solve(problem)  # the solver path (no kernel)
        assert seen, name
        for box, lb, ub in seen:
            finite = np.concatenate((lb[np.isfinite(lb)], ub[np.isfinite(ub)]))
            assert finite.size == 0 or np.abs(finite).max() < 1e3, (name, finite)
            if not box:  # general rows: only those of bounded joints
                assert lb.shape[0] <= problem.n - 6 and np.all(np.isfinite(lb) | np.isfinite(ub))


# -- zero-row tasks ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", ALL)
def test_a_zero_row_task_asks_nothing(name):
    v = np.array([3.0, 0.2, -1.0])
    with_empty = StepProblem([np.ones((0, 3)), np.eye(3)], [np.zeros(0), v], -1.0, 1.0)
    without = StepProblem([np.eye(3)], [v], -1.0, 1.0)
    a, b = solve(name, with_empty), solve(name, without)
    assert not a.failed, a.message
    assert_valid(name, with_empty, a)
    np.testing.assert_allclose(a.qdot, b.qdot, rtol=0, atol=1e-9)
    if a.scales is not None:
        assert a.scales.shape == (2,)
        np.testing.assert_allclose(a.scales[1], b.scales[0], atol=1e-12)
        if name in ("alpha", "sns", "sns-optimal"):
            assert a.scales[0] == 1.0  # documented: an empty task is fully served
        else:  # uniform: one factor for every task
            assert a.scales[0] == a.scales[1]


@pytest.mark.parametrize("name", ALL)
def test_zero_row_tasks_between_and_below_others(name):
    rng = np.random.default_rng(8)
    J1, J2 = rng.normal(size=(2, 5)), rng.normal(size=(2, 5))
    v1, v2 = 4 * rng.normal(size=2), 4 * rng.normal(size=2)
    empty = np.zeros((0, 5))
    padded = StepProblem([J1, empty, J2, empty], [v1, [], v2, []], -0.7, 0.7)
    plain = StepProblem([J1, J2], [v1, v2], -0.7, 0.7)
    a, b = solve(name, padded), solve(name, plain)
    assert_valid(name, padded, a)
    tol = WEIGHTED_TOL if name == "weighted" else 1e-9
    np.testing.assert_allclose(a.qdot, b.qdot, rtol=0, atol=tol)


# -- huge and tiny Jacobians -------------------------------------------------------------------


def huge_primary(factor: float, scale_velocity: bool, seed: int = 4):
    Js, vs = well_conditioned_stack(seed, n=7, dims=(3, 2))
    v1 = vs[0] * factor if scale_velocity else vs[0]
    return Js, vs, StepProblem([Js[0] * factor, Js[1]], [v1, vs[1]], -1.0, 1.0)


@pytest.mark.parametrize("factor", [1e160, 1e200, 1e300])
@pytest.mark.parametrize("name", ALL)
def test_huge_jacobians_are_rescaled_not_refused(name, factor):
    """``(f J_1, f v_1)`` is the same task as ``(J_1, v_1)``: the same command, no LinAlgError."""
    Js, vs, problem = huge_primary(factor, scale_velocity=True)
    plain = StepProblem(Js, vs, -1.0, 1.0)
    result = solve(name, problem)
    assert not result.failed, result.message
    assert_valid(name, problem, result)
    if name == "weighted":  # the weights see the factor: task 1 outweighs task 2 by 1e300+
        assert (
            np.abs(Js[0] @ result.qdot - vs[0]).max()
            <= np.abs(Js[0] @ solve(name, plain).qdot - vs[0]).max() + 1e-9
        )
        return
    reference = solve(name, plain).qdot
    tol = 1e-6 if name in ("hqp", "hqp-cvxpy", "hqp-daqp") else 1e-9
    np.testing.assert_allclose(result.qdot, reference, rtol=0, atol=tol, err_msg=name)


@pytest.mark.skipif(not NUMBA_AVAILABLE, reason="numba is not installed")
@pytest.mark.parametrize("name", ["unconstrained", "clip", "uniform", "alpha"])
def test_the_projection_kernel_declines_a_task_to_rescale_untouched(name):
    """After a step that cached its factors, a huge task: the kernel returns ``RESCALE`` with
    nothing written (factors, flags, contributions), and the strategy, which then solves the
    rescaled problem, gives the plain problem's command."""
    Js, vs, huge = huge_primary(1e200, scale_velocity=True)
    plain = StepProblem(Js, vs, -1.0, 1.0)
    strategy = get_strategy(name, backend="numba")
    strategy.solve(plain)
    state = strategy._kernel_state
    before = [a.copy() for a in (state.ipar, state.cache, state.cG, state.cR, state.C)]
    assert state.run(huge)[0] == RESCALE
    for a, b in zip(before, (state.ipar, state.cache, state.cG, state.cR, state.C), strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(strategy.solve(huge).qdot, solve(name, plain).qdot, rtol=0,
                               atol=1e-9)  # fmt: skip


@pytest.mark.parametrize("name", ALL)
def test_a_huge_jacobian_with_a_modest_velocity_holds_its_task_still(name):
    """``J_1 = 1e200 A`` asking ``v_1 ~ 1`` is ``A qdot = 1e-200 v_1``: the task stays still."""
    Js, vs, problem = huge_primary(1e200, scale_velocity=False)
    result = solve(name, problem)
    assert_valid(name, problem, result)
    # the oracle holds each level to its band (1e-8 relative) where its polish is not certified
    still = 1e-7 if name == "hqp-cvxpy" else 1e-9
    assert np.abs(Js[0] @ result.qdot).max() <= still, name
    if name in LEXICOGRAPHIC + ["hqp-daqp"]:
        still = StepProblem(Js, [np.zeros(3), vs[1]], -1.0, 1.0)
        # the oracle's polish certifies level 1 only here: the levels below are exact to its
        # interior point's tolerance (1e-8 relative on the residual, ~1e-6 on qdot)
        tol = 1e-5 if name == "hqp-cvxpy" else 1e-6
        np.testing.assert_allclose(result.qdot, solve(name, still).qdot, rtol=0, atol=tol)


@pytest.mark.parametrize("name", ALL)
def test_tiny_jacobians_are_numerically_zero_tasks(name):
    """1e-160 entries: singular values below RANK_TOL, a task that cannot be served; the other
    tasks behave as if it were absent."""
    Js, vs = well_conditioned_stack(5, n=7, dims=(3, 2))
    problem = StepProblem([Js[0] * 1e-160, Js[1]], vs, -1.0, 1.0)
    without = StepProblem([Js[1]], [vs[1]], -1.0, 1.0)
    result = solve(name, problem)
    assert_valid(name, problem, result)
    reference = solve(name, without).qdot
    tol = WEIGHTED_TOL if name == "weighted" else 1e-9
    np.testing.assert_allclose(result.qdot, reference, rtol=0, atol=tol)
    assert np.abs(Js[1] @ (result.qdot - reference)).max() <= 1e-9  # the real task: exact


def test_balanced_rescales_by_powers_of_two_only():
    rng = np.random.default_rng(0)
    J = rng.normal(size=(3, 4))
    problem = StepProblem([J * 1e200, J, J * 1e-200], [np.ones(3)] * 3, -1.0, 1.0)
    scaled, factors = balanced(problem)
    assert factors is not None and factors[1] == factors[2] == 1.0
    assert np.log2(factors[0]) == np.round(np.log2(factors[0]))
    big = np.abs(scaled.jacobians[0]).max()
    assert 1.0 <= big < 2.0
    np.testing.assert_array_equal(scaled.jacobians[0] / factors[0], problem.jacobians[0])
    np.testing.assert_array_equal(scaled.jacobians[2], 0.0)  # below TINY_TASK: flushed
    np.testing.assert_array_equal(scaled.velocities[2], problem.velocities[2])
    at_limit = J / np.abs(J).max() * HUGE_TASK
    assert balanced(StepProblem([at_limit], [np.ones(3)], -1, 1))[1] is None
    assert balanced(StepProblem([at_limit * 2], [np.ones(3)], -1, 1))[1] is not None
    small = J / np.abs(J).max() * TINY_TASK
    assert np.all(balanced(StepProblem([small / 2], [np.ones(3)], -1, 1))[0].jacobians[0] == 0)
    assert balanced(StepProblem([small], [np.ones(3)], -1, 1))[0].jacobians[0].any()


def test_no_linalg_error_escapes_on_extreme_problems():
    rng = np.random.default_rng(2)
    J = rng.normal(size=(3, 6))
    cases = [
        StepProblem([J * 1e300, J * 1e-300], [np.ones(3), np.ones(3)], -1, 1),
        StepProblem([J / np.abs(J).max() * 1.7e308], [np.ones(3) * 1e300], -np.inf, np.inf),
        StepProblem([J * 1e160, np.eye(6)], [np.ones(3), np.ones(6)], -1e-9, 1e9),
    ]
    for problem in cases:
        for name in ALL:
            try:
                result = solve(name, problem)
            except HqpCompareError:
                continue
            assert_valid(name, problem, result)


# -- lopsided boxes ----------------------------------------------------------------------------


def lopsided(seed: int, lower: float = -1e-9, upper: float = 1e9):
    """n = 60 joints, three tasks of many rows, a box ``[-1e-9, 1e9]``: joints can only move
    forward and nothing else bounds them."""
    rng = np.random.default_rng(seed)
    n = 60
    shape = [int(rng.integers(5, 40)) for _ in range(3)]
    Js = [rng.normal(size=(m, n)) for m in shape]
    vs = [10 ** rng.uniform(0, 2) * rng.normal(size=m) for m in shape]
    return StepProblem(Js, vs, lower, upper)


#: Seeds of :func:`lopsided` whose every level the oracle certifies (others: the oracle is
#: exact to its interior point's tolerance only).
CERTIFIED_LOPSIDED = (0, 2, 7, 8, 10)


@pytest.mark.parametrize("seed", CERTIFIED_LOPSIDED)
def test_lopsided_boxes_are_exact(seed, oracle):
    """Before per-side tolerances the gap to the oracle was 1e-5..7e-4 on these (and the oracle
    certified nothing); now both are certified and agree to 1e-7 relative."""
    problem = lopsided(seed)
    result = get_strategy("hqp").solve(problem)
    assert not result.failed, result.message
    assert_valid("hqp", problem, result)
    exact = oracle.solve(problem)
    assert all(oracle.last_certified)
    gap = np.abs(result.qdot - exact.qdot).max()
    assert gap <= 1e-7 * (1.0 + np.abs(exact.qdot).max()), (seed, gap)


# -- StepProblem at the edges ------------------------------------------------------------------


def args(**over):
    base = dict(jacobians=[np.ones((2, 3))], velocities=[np.zeros(2)], lower=-1.0, upper=1.0)
    base.update(over)
    return base


@pytest.mark.parametrize(
    "over, message",
    [
        ({"jacobians": [np.ones((2, 3)) * (1 + 1j)]}, r"jacobians\[0\] must be real"),
        ({"velocities": [np.array([1j, 0.0])]}, r"velocities\[0\] must be real"),
        ({"lower": -1 + 0j}, "lower must be real"),
        ({"upper": np.ones(3, dtype=complex)}, "upper must be real"),
        ({"q": [0.0, 1j, 0.0]}, "q must be real"),
        ({"errors": [np.array([0.0, 2j])]}, r"errors\[0\] must be real"),
        ({"jacobians": [[[True, False, True], [False, True, True]]]}, "booleans"),
        ({"velocities": [["1.5", "2"]]}, r"velocities\[0\] must be numeric"),
        ({"lower": [1e400, 0, 0]}, "lower"),
        ({"jacobians": [[[10**400, 0, 0], [0, 0, 0]]]}, r"jacobians\[0\]"),
        ({"dt": "0.01"}, "dt must be a positive number"),
        ({"dt": True}, "dt must be a positive number"),
        ({"dt": np.bool_(True)}, "dt must be a positive number"),
        ({"dt": 0.01j}, "dt must be a positive number"),
        ({"dt": float("nan")}, "dt must be a positive number"),
        ({"dt": float("inf")}, "dt must be a positive number"),
        ({"dt": 0}, "dt must be a positive number"),
        ({"dt": 10**400}, "dt must be a positive number"),
        ({"errors": [np.zeros(2), np.zeros(2)]}, "errors has 2 entries for 1 tasks"),
        ({"gains": [1.0, 2.0]}, "gains has 2 entries for 1 tasks"),
        ({"gains": ["fast"]}, r"gains\[0\] must be a real number"),
        ({"gains": [float("nan")]}, r"gains\[0\] must be a finite number"),
        ({"gains": 2.0}, "gains must be a sequence"),
        ({"names": ["a", "b"]}, "names has 2 entries for 1 tasks"),
        ({"names": "ab"}, "names must be a sequence of task names"),
        ({"names": [None]}, r"names\[0\] must be a string"),
        ({"lower": None}, "lower is missing"),
        ({"upper": None}, "upper is missing"),
        ({"velocities": None}, "velocities is missing"),
        ({"jacobians": None}, "jacobians is missing"),
        ({"jacobians": [None]}, r"jacobians\[0\] is missing"),
        ({"jacobians": 3.0}, "jacobians must be a sequence"),
        ({"lower": np.inf}, r"lower = inf for joints \[0, 1, 2\]"),
        ({"upper": [1.0, -np.inf, 1.0]}, r"upper = -inf for joints \[1\]"),
    ],
)  # fmt: skip
def test_step_problem_names_the_bad_argument(over, message):
    with pytest.raises(ProblemError, match=message) as info:
        StepProblem(**args(**over))
    assert "\n" not in str(info.value)


def test_step_problem_accepts_any_iterable_of_tasks():
    rows = (np.ones((1, 3)) * k for k in range(1, 4))
    problem = StepProblem(rows, (np.ones(1) for _ in range(3)), -1.0, 1.0,
                          errors=iter([[0.0], [1.0], [2.0]]), gains=(g for g in (1, 2, 3)),
                          names=(f"t{k}" for k in range(3)))  # fmt: skip
    assert problem.num_tasks == 3 and problem.names == ("t0", "t1", "t2")
    assert problem.gains == (1.0, 2.0, 3.0)
    np.testing.assert_array_equal(problem.errors[2], [2.0])


def test_step_problem_accepts_infinite_bounds_zero_rows_and_long_configurations():
    problem = StepProblem([np.ones((0, 3)), np.eye(3)], [[], np.zeros(3)], [-np.inf, -1, 0],
                          [np.inf, 1, np.inf], q=np.zeros(4), dt=np.float32(0.01))  # fmt: skip
    assert problem.n == 3 and problem.num_tasks == 2 and problem.dt == pytest.approx(0.01)
    assert problem.jacobians[0].shape == (0, 3)


@pytest.mark.parametrize("name", ALL)
def test_a_problem_without_tasks_gets_the_same_command_on_both_backends(name):
    """No task asks anything: zero when the box holds it; where the box excludes zero, the
    strategy's own answer for the box alone, the same on the numpy reference path as compiled
    (the numpy path of the projection strategies and of ``weighted`` summed or stacked no
    contributions, and failed)."""
    n = 5
    for lower in (-np.ones(n), np.array([0.1, -1.0, -1.0, -1.0, -1.0])):
        starts = np.array([0], dtype=np.int64)
        problem = StepProblem._from_stacked(np.zeros((0, n)), np.zeros(0), starts, lower,
                                            np.ones(n))  # fmt: skip
        answers = []
        for backend in ("numba", "numpy"):
            with use_backend(backend):
                answers.append(get_strategy(name).solve(problem))
        for result in answers:
            assert result.qdot.shape == (n,)
        np.testing.assert_allclose(answers[0].qdot, answers[1].qdot, rtol=0, atol=1e-9)
        assert answers[0].failed == answers[1].failed
        if lower[0] < 0:
            np.testing.assert_allclose(answers[1].qdot, 0.0, rtol=0, atol=1e-9)
