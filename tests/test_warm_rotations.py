"""The SVDs of ``hqp`` and SNS start from the rotation of the same level's previous step
(:func:`~hqp_compare.kernels.jacobi_svd.svd_rows_from`): any orthogonal start gives an SVD of the
matrix, so the commands do not depend on where the rotations came from, only the sweeps do."""

from __future__ import annotations

import numpy as np
import pytest

from hqp_compare import StepProblem, get_strategy
from hqp_compare.bench.benchmark import scaling_case
from hqp_compare.kernels.backend import NUMBA_AVAILABLE
from hqp_compare.kernels.jacobi_svd import MAX_WARM_CHAIN, svd_rows, svd_rows_from
from hqp_compare.kernels.linalg import certainly_full_column_rank
from hqp_compare.kernels.null_space_bases import complement_basis
from hqp_compare.kernels.projection import CHAIN_SHIFT, LQ
from hqp_compare.kernels.status import OK
from hqp_compare.simulation import Case, simulate

pytestmark = pytest.mark.skipif(not NUMBA_AVAILABLE, reason="numba is not installed")

STRATEGIES = ("hqp", "sns", "sns-optimal")
#: Agreement of two commands that differ by round-off, relative to ``1 + max |qdot|``: ``hqp``'s
#: levels are regularised by ``eps |z|^2`` (``1e-9``), which amplifies round-off along a level's
#: weak directions by up to ``1 / eps`` (the bound ``tests/test_warm_active_set.py`` uses).
AGREEMENT = {"hqp": 1e-7, "sns": 1e-9, "sns-optimal": 1e-9}


def _orthogonal(rng: np.random.Generator, k: int) -> np.ndarray:
    return np.linalg.qr(rng.normal(size=(k, k)))[0]


@pytest.mark.parametrize("shape", [(1, 6), (3, 7), (6, 6), (12, 38), (9, 4), (32, 18)])
def test_a_warm_svd_is_an_svd_whatever_its_start(shape):
    """From the identity it is :func:`svd_rows` to the bit; from a random orthogonal start, and
    from its own rotation on a nearby matrix, it is an SVD to round-off: ``A = G' W``, ``G``
    orthonormal, LAPACK's singular values; the rotation left is orthogonal."""
    rng = np.random.default_rng(11)
    k = min(shape)
    A = rng.normal(size=shape)
    cold = svd_rows(A)
    R = np.empty((k, k))
    again = svd_rows_from(A, R, False)
    for x, y in zip(cold, again, strict=True):
        np.testing.assert_array_equal(x, y)
    reference = np.linalg.svd(A, compute_uv=False)
    starts = {"random": _orthogonal(rng, k), "previous": R.copy()}
    nearby = A + 1e-3 * rng.normal(size=shape)
    for name, start in starts.items():
        B = A if name == "random" else nearby
        R = start.copy()
        status, W, G, s, order = svd_rows_from(B, R, True)
        assert status == OK, name
        np.testing.assert_allclose(G.T @ W, B, atol=1e-13 * max(shape), err_msg=name)
        np.testing.assert_allclose(G @ G.T, np.eye(k), atol=1e-13, err_msg=name)
        ref = reference if name == "random" else np.linalg.svd(B, compute_uv=False)
        np.testing.assert_allclose(s[order], ref, rtol=0, atol=1e-13 * ref[0], err_msg=name)
        np.testing.assert_allclose(R @ R.T, np.eye(k), atol=1e-13, err_msg=name)
        if shape[0] <= shape[1]:  # the rotation left is this decomposition's: of the rows
            np.testing.assert_array_equal(R, G, err_msg=name)
        else:  # of the columns, W = diag(s) R
            np.testing.assert_array_equal(W, s[:, None] * R, err_msg=name)


def _run_problems(name: str, steps: int = 120) -> list[StepProblem]:
    """The step problems of a run of ``name`` on the 12-joint scaling arm (4 tasks)."""
    case = scaling_case(12)
    case = Case(**{**vars(case), "horizon": steps * case.dt})
    strategy = get_strategy(name, backend="numba")
    problems: list[StepProblem] = []
    solve = strategy.solve

    def recorded(problem: StepProblem):
        problems.append(problem)
        return solve(problem)

    strategy.solve = recorded  # type: ignore[method-assign]
    simulate(case, strategy, name, check_priority=False)
    return problems


@pytest.mark.parametrize("name", STRATEGIES)
def test_commands_do_not_depend_on_the_rotations_carried_over(name):
    """Along a run, a strategy whose rotations are replaced by random orthogonal ones before a
    step, and a fresh one (cold starts), give the command of the one that carried its own."""
    rng = np.random.default_rng(3)
    problems = _run_problems(name)
    carried = get_strategy(name, backend="numba")
    scrambled = get_strategy(name, backend="numba")
    warm_steps = 0
    for i, problem in enumerate(problems):
        expected = carried.solve(problem).qdot
        shapes = getattr(carried, "_shapes", None)
        warm_steps += int(shapes is not None and (shapes[:, 0] >= 0).any())
        if i % 10 == 0:
            fresh = get_strategy(name, backend="numba").solve(problem).qdot
            np.testing.assert_allclose(
                fresh, expected, rtol=0, atol=AGREEMENT[name] * (1 + np.abs(expected).max())
            )
        rotations = getattr(scrambled, "_rotations", None)
        if rotations is not None:  # each level's start: a random k x k rotation
            for level, shape in enumerate(scrambled._shapes):
                k = int(min(shape[:2]))
                if k > 0:
                    rotations[level, :k, :k] = _orthogonal(rng, k)
        got = scrambled.solve(problem).qdot
        np.testing.assert_allclose(got, expected, rtol=0,
                                   atol=AGREEMENT[name] * (1 + np.abs(expected).max()),
                                   err_msg=f"{name} step {i}")  # fmt: skip
    assert warm_steps == len(problems)  # every step had a rotation to start from


@pytest.mark.parametrize("name", STRATEGIES)
def test_after_reset_a_step_is_a_fresh_strategys_to_the_bit(name):
    """``reset`` drops the rotations: the next step starts cold, as a new strategy's does."""
    problems = _run_problems(name, steps=30)
    strategy = get_strategy(name, backend="numba")
    for problem in problems[:-1]:
        strategy.solve(problem)
    strategy.reset()
    got = strategy.solve(problems[-1]).qdot
    fresh = get_strategy(name, backend="numba").solve(problems[-1]).qdot
    np.testing.assert_array_equal(got, fresh)


@pytest.mark.parametrize("name", STRATEGIES)
def test_a_chain_of_warm_starts_is_cut_by_a_cold_one(name):
    """After ``MAX_WARM_CHAIN`` warm starts in a row a level's SVD starts cold (the rotation's
    round-off drift stays bounded): for SNS, whose only state the rotations are, that step's
    command is a fresh strategy's to the bit."""
    problems = _run_problems(name, steps=3)
    problem = problems[-1]
    strategy = get_strategy(name, backend="numba")
    chains = []
    for _ in range(MAX_WARM_CHAIN + 2):
        qdot = strategy.solve(problem).qdot
        chains.append(int(strategy._shapes[0, 2]))
    assert chains[:3] == [0, 1, 2]
    assert chains[MAX_WARM_CHAIN] == MAX_WARM_CHAIN and chains[MAX_WARM_CHAIN + 1] == 0
    if name != "hqp":  # hqp also carries its active sets
        np.testing.assert_array_equal(qdot, get_strategy(name, backend="numba").solve(problem).qdot)


def test_the_projection_kernels_rotations_start_cold_every_chain():
    """The projection kernel's cached rotations (``redecompose_rows``, ``extend_basis``) start
    cold every ``MAX_WARM_CHAIN`` steps of a task: with two problems in turn (each step's
    Jacobians differ from the last), the step after a chain is a fresh strategy's to the bit,
    and the one before it is not (it started warm). The damping threshold is above every
    singular value, so that no level's LQ factors stand in for its SVD."""
    problems = _run_problems("clip", steps=40)
    pair = (problems[10], problems[30])
    strategy = get_strategy("clip", backend="numba", threshold=1e3)
    answers = [strategy.solve(pair[i % 2]).qdot for i in range(MAX_WARM_CHAIN + 2)]
    chain = strategy._kernel_state.ipar[2] >> CHAIN_SHIFT
    assert chain == 0  # the last step restarted the chain
    assert strategy._kernel_state.ipar[2] & LQ == 0

    def fresh(i: int) -> np.ndarray:
        return get_strategy("clip", backend="numba", threshold=1e3).solve(pair[i % 2]).qdot

    np.testing.assert_array_equal(answers[MAX_WARM_CHAIN + 1], fresh(MAX_WARM_CHAIN + 1))
    assert not np.array_equal(answers[MAX_WARM_CHAIN], fresh(MAX_WARM_CHAIN))
    np.testing.assert_allclose(answers[MAX_WARM_CHAIN], fresh(MAX_WARM_CHAIN), rtol=0,
                               atol=1e-12 * (1 + np.abs(answers[0]).max()))  # fmt: skip


def test_full_column_rank_is_certified_only_where_the_svd_finds_it():
    """``certainly_full_column_rank`` (the cascade's way past the SVD of a tall level) says True
    only where LAPACK's smallest singular value passes the cascade's rank test, and does say it
    for well-conditioned matrices; over smallest singular values from 1e-14 to 1 relative."""
    rng = np.random.default_rng(23)
    rank_tol = 1e-10
    said = 0
    for trial in range(400):
        m = int(rng.integers(2, 40))
        f = int(rng.integers(1, m + 1))
        U = np.linalg.qr(rng.normal(size=(m, f)))[0]
        V = _orthogonal(rng, f)
        s = np.sort(rng.uniform(0.5, 2.0, size=f))[::-1] * 10.0 ** rng.uniform(-3, 3)
        s[-1] = s[0] * 10.0 ** rng.uniform(-14, 0)
        A = (U * s) @ V.T
        ref = np.linalg.svd(A, compute_uv=False)
        certified = certainly_full_column_rank(A, 0.0, rank_tol)
        if certified:
            said += 1
            assert ref[-1] > rank_tol * max(1.0, ref[0]), (trial, ref[-1], ref[0])
        elif ref[-1] > max(1e-5 * np.linalg.norm(A), 1e3 * rank_tol * max(1.0, ref[0])):
            pytest.fail(f"a well-conditioned matrix was not certified: {trial}, {ref}")
    assert said > 100
    assert not certainly_full_column_rank(np.ones((5, 3)), 0.0, rank_tol)  # rank 1
    assert not certainly_full_column_rank(np.full((4, 2), np.inf), 0.0, rank_tol)
    assert not certainly_full_column_rank(np.zeros((3, 2)), 0.0, rank_tol)


@pytest.mark.parametrize("d", [1, 2, 6, 24, 38])
def test_the_complement_basis_is_orthonormal_and_orthogonal_to_the_rows(d):
    """``complement_basis`` (the first level's null-space basis of ``hqp`` and SNS, and the
    face directions of the certificate), for every number of rows: ``d - r`` orthonormal columns
    orthogonal to the rows, whose projector is ``I - V'V``."""
    rng = np.random.default_rng(d)
    for r in range(d + 1):
        V = np.linalg.qr(rng.normal(size=(d, d)))[0][:, :r].T.copy()
        C = complement_basis(V, r)
        assert C.shape == (d, d - r)
        np.testing.assert_allclose(C.T @ C, np.eye(d - r), atol=1e-14)
        np.testing.assert_allclose(V @ C, 0.0, atol=1e-14)
        np.testing.assert_allclose(C @ C.T, np.eye(d) - V.T @ V, atol=1e-14)
