"""The LQ factors that stand in for a level's Jacobi SVD in the projection kernel
(``hqp_compare/kernels/lq.py``, ``pseudo_inverse.lq_inverse_factors``, ``extend_basis``): the
factorisation against LAPACK, its certificate against the SVD's decisions, and the kernel's
choice between the two along a run."""

from __future__ import annotations

import numpy as np
import pytest

from hqp_compare import StepProblem, get_strategy, linalg
from hqp_compare.kernels.backend import NUMBA_AVAILABLE
from hqp_compare.kernels.lq import LQ_MIN_ROWS, lq_rows
from hqp_compare.kernels.projection import LQ
from hqp_compare.kernels.pseudo_inverse import lq_inverse_factors
from hqp_compare.kernels.tolerances import RANK_TOL
from hqp_compare.strategies.projection import task_contributions

THRESHOLD = linalg.DEFAULT_THRESHOLD
DAMPING = linalg.DEFAULT_DAMPING


def _planted(rng: np.random.Generator, m: int, n: int, s: np.ndarray) -> np.ndarray:
    """An ``m x n`` matrix (``m <= n``) with singular values ``s``, zero on some columns."""
    keep = np.sort(rng.choice(n, size=int(rng.integers(m, n + 1)), replace=False))
    U = np.linalg.qr(rng.normal(size=(m, m)))[0]
    V = np.linalg.qr(rng.normal(size=(keep.size, m)))[0]
    A = np.zeros((m, n))
    A[:, keep] = (U * s) @ V.T
    return A


def _lq(A: np.ndarray, m: int | None = None):
    m = A.shape[0] if m is None else m
    n = A.shape[1]
    Q, Linv = np.full((m + 1, n), np.nan), np.full((m + 1, m + 1), np.nan)
    lower, upper = lq_rows.py_func(A, m, Q, Linv, np.empty((m, n)), np.empty(n, np.int64))
    return lower, upper, Q[:m], Linv[:m, :m]


def test_lq_rows_factors_the_rows_on_their_non_zero_columns():
    """``A = L Q`` to round-off with ``Q``'s rows orthonormal and ``+0.0`` wherever ``A``'s
    column is, ``L^{-1}`` lower-triangular, and the bounds around LAPACK's extreme singular
    values: ``lower <= s_min``, ``upper = |A|_F >= s_max``. (Compiled, it gives the bits of its
    Python source: ``tests/test_kernels.py``'s basis test runs both inside ``extend_basis``.)"""
    rng = np.random.default_rng(41)
    for trial in range(300):
        m = int(rng.integers(1, 13))
        n = int(rng.integers(m, 40))
        s = np.sort(10.0 ** rng.uniform(-6, 2, m))[::-1]
        A = _planted(rng, m, n, s)
        lower, upper, Q, Linv = _lq(A)
        scale = np.abs(A).max()
        L = np.linalg.inv(Linv)
        np.testing.assert_allclose(L @ Q, A, rtol=0, atol=1e-13 * scale * n, err_msg=trial)
        np.testing.assert_allclose(Q @ Q.T, np.eye(m), rtol=0, atol=1e-14 * n, err_msg=trial)
        zero = ~np.any(A != 0.0, axis=0)
        assert not np.signbit(Q[:, zero]).any() and not Q[:, zero].any(), trial
        np.testing.assert_array_equal(np.triu(Linv, 1), 0.0)
        ref = np.linalg.svd(A, compute_uv=False)
        roundoff = 1e-15 * n * ref[0]  # LAPACK's own error in s_min
        assert 0.0 < lower <= ref[-1] + roundoff, (trial, lower, ref[-1])
        assert upper == pytest.approx(np.linalg.norm(A), rel=1e-14)
        assert upper >= ref[0] * (1 - 1e-14)


@pytest.mark.parametrize(
    "label, A",
    [
        ("more rows than non-zero columns", np.array([[1.0, 0.0, 2.0], [3.0, 0.0, 1.0],
                                                      [1.0, 0.0, 1.0]])),
        ("a zero row", np.array([[1.0, 2.0, 3.0], [0.0, 0.0, 0.0]])),
        ("a repeated row", np.array([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]])),
        ("NaN", np.array([[1.0, np.nan, 3.0]])),
        ("inf", np.array([[1.0, np.inf, 3.0]])),
    ],
)  # fmt: skip
def test_rows_not_of_full_rank_get_no_certificate(label, A):
    """Rows that are not of full rank, or not finite, get a lower bound of 0 or of round-off
    size, and no certificate."""
    lower, upper, _, _ = _lq(A)
    assert lower <= 1e-15 * max(1.0, upper) or not np.isfinite(upper), (label, lower)
    m, n = A.shape
    F, G = np.empty((m, n)), np.empty((m, m))
    top = lq_inverse_factors.py_func(A, m, DAMPING, THRESHOLD, F, G, np.empty((m, n)),
                                     np.empty(n, np.int64))  # fmt: skip
    assert top < 0.0, label


def test_the_certificate_takes_the_decisions_of_the_svd():
    """Where :func:`lq_inverse_factors` certifies a block, LAPACK's smallest singular value is
    above the damping threshold (with damping) and the rank cut, so that the SVD's factors
    would be the undamped, untruncated pseudo-inverse, and the LQ factors give
    ``np.linalg.pinv`` to round-off; well-conditioned blocks away from the threshold are
    certified. Smallest singular values from 1e-14 to 10, some within a relative 1e-12 to 1e-6 of
    the threshold."""
    rng = np.random.default_rng(42)
    certified = clear = 0
    for trial in range(600):
        m = int(rng.integers(1, 13))
        n = int(rng.integers(m, 40))
        damping = DAMPING if trial % 3 else 0.0
        s_max = 10.0 ** rng.uniform(-1, 3)
        if trial % 5 == 0:  # at the threshold, either side
            s_min = THRESHOLD * (1 + rng.choice([-1, 1]) * 10.0 ** rng.uniform(-12, -6))
        else:
            s_min = 10.0 ** rng.uniform(-14, 1)
        s_min = min(s_min, s_max)
        s = np.concatenate(([s_max], np.sort(rng.uniform(s_min, s_max, m - 1))[::-1]))
        s[-1] = s_min if m > 1 else s[-1]
        A = _planted(rng, m, n, s)
        F, G = np.empty((m, n)), np.empty((m, m))
        top = lq_inverse_factors.py_func(A, m, damping, THRESHOLD, F, G, np.empty((m, n)),
                                         np.empty(n, np.int64))  # fmt: skip
        ref = np.linalg.svd(A, compute_uv=False)
        need = max(RANK_TOL * max(1.0, ref[0]), THRESHOLD if damping else 0.0)
        if top >= 0.0:
            certified += 1
            assert ref[-1] > need, (trial, ref[-1], need)
            assert top >= ref[0] * (1 - 1e-14)
            pinv = np.linalg.pinv(A)
            cond = ref[0] / ref[-1]
            np.testing.assert_allclose(F.T @ G, pinv, rtol=0,
                                       atol=1e-14 * n * cond * np.abs(pinv).max())  # fmt: skip
        if ref[-1] > 2 * need and ref[0] / ref[-1] < 1e4:
            clear += 1
            assert top >= 0.0, (trial, ref[-1], need)
    assert certified >= 150 and clear >= 100, (certified, clear)


@pytest.mark.parametrize(
    "label, s, damping, certified",
    [
        ("undamped, above the rank cut", [1e-5, 1e-9], 0.0, True),
        ("undamped, under the rank cut (a tiny block)", [1e-5, 5e-11], 0.0, False),
        ("damped, clear of the threshold", [1.0, THRESHOLD * 1.01], DAMPING, True),
        ("damped, within the margin above the threshold", [THRESHOLD * (1 + 1e-8)], DAMPING,
         False),
        ("undamped, well clear but too ill-conditioned", [1e3, 1e-4], 0.0, False),
        ("undamped, conditioned under the cap", [1e3, 1e-2], 0.0, True),
    ],
)  # fmt: skip
def test_each_clause_of_the_certificate(label, s, damping, certified):
    """The rank cut (binding only for a block of tiny norm, the condition cap aside), the
    relative margin above the damping threshold, and the cap on the bounds' condition number
    each refuse a block on their own."""
    rng = np.random.default_rng(44)
    m, n = len(s), 9
    A = _planted(rng, m, n, np.array(s))
    F, G = np.empty((m, n)), np.empty((m, m))
    top = lq_inverse_factors.py_func(A, m, damping, THRESHOLD, F, G, np.empty((m, n)),
                                     np.empty(n, np.int64))  # fmt: skip
    assert (top >= 0.0) == certified, (label, top)


@pytest.mark.skipif(not NUMBA_AVAILABLE, reason="numba is not installed")
@pytest.mark.parametrize("size", [1e10, 1e-12])
def test_a_rescaled_task_is_certified_on_its_rescaled_threshold(size):
    """A huge or tiny first task is rescaled by a power of two ``f`` before the kernel runs
    (its damping and threshold times ``f``): it takes the LQ factors where the original would
    (the huge one; the tiny one is under the damping threshold and keeps its SVD), and its
    contributions are the numpy reference's to round-off."""
    rng = np.random.default_rng(45)
    p = _problem(rng, 0.3)
    Js = [p.jacobians[0] * size, *p.jacobians[1:]]
    problem = StepProblem(Js, list(p.velocities), p.lower, p.upper)
    strategy = get_strategy("clip", backend="numba")
    strategy.solve(problem)
    assert bool(strategy._kernel_state.ipar[2] & LQ) == (size > 1.0)
    want = np.array(task_contributions(problem, backend="numpy"))
    got = strategy._kernel_state.C
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-11 * np.abs(want).max())


def _problem(rng: np.random.Generator, weak: float) -> StepProblem:
    """Three tasks of a 14-joint arm: two of ``LQ_MIN_ROWS`` rows, the first with smallest
    singular value ``weak``, the second well-conditioned, and a posture task."""
    n, m = 14, LQ_MIN_ROWS
    J1 = _planted(rng, m, n, np.array([*np.linspace(1.5, 0.5, m - 1), weak]))
    J2, J3 = rng.normal(size=(m, n)), np.eye(n)
    v = [rng.normal(size=m), rng.normal(size=m), rng.normal(size=n)]
    return StepProblem([J1, J2, J3], v, -0.5 * np.ones(n), 0.5 * np.ones(n))


@pytest.mark.skipif(not NUMBA_AVAILABLE, reason="numba is not installed")
@pytest.mark.parametrize("name", ["unconstrained", "clip", "uniform", "alpha"])
@pytest.mark.parametrize("projection", ["augmented", "successive"])
def test_the_kernel_takes_lq_factors_where_certified_and_the_svd_elsewhere(name, projection):
    """Along a sequence whose first task is well-conditioned at some steps and under the damping
    threshold at others, one strategy instance uses the LQ factors exactly where the task is
    clear of the threshold (its flag), gives the numpy reference's contributions (SVDs) to
    round-off, and (augmented) the command of a fresh instance to the bit wherever no SVD came
    just before (an LQ step leaves no warm start, and the SVD after one starts cold)."""
    rng = np.random.default_rng(43)
    weak = [0.3, 0.3, 1e-3, 0.3, 1e-3, 1e-3, 0.2, 5e-3, 0.4]
    problems = [_problem(rng, w) for w in weak]
    carried = get_strategy(name, projection=projection, backend="numba")
    previous = THRESHOLD  # no step before the first: a cold start
    for w, p in zip(weak, problems, strict=True):
        got = carried.solve(p).qdot
        assert bool(carried._kernel_state.ipar[2] & LQ) == (w > THRESHOLD), w
        contributions = carried._kernel_state.C.copy()
        fresh = get_strategy(name, projection=projection, backend="numba")
        qdot = fresh.solve(p).qdot
        # damping amplifies round-off; with the successive projection the posture level's
        # J N is rank-deficient (damped), an SVD at every step
        undamped = projection == "augmented" and w > THRESHOLD
        tol = 1e-11 if undamped else 1e-7
        want = np.array(task_contributions(p, projection, backend="numpy"))
        atol = tol * (1 + np.abs(want).max())
        if projection == "augmented" and (w > THRESHOLD or previous > THRESHOLD):
            assert got.tobytes() == qdot.tobytes(), w
        else:  # an SVD after an SVD: its warm start moves the round-off only
            np.testing.assert_allclose(contributions, fresh._kernel_state.C, rtol=0, atol=atol)
        # (the contributions: alpha's scales can turn on round-off, whichever factorisation)
        np.testing.assert_allclose(contributions, want, rtol=0, atol=atol)
        previous = w
