"""The compiled (numba) kernels equal the numpy reference to round-off.

Every accelerated strategy is solved by both backends on a few hundred random step problems,
planted and LP-style SNS problems, and the degenerate stacks of ``test_sns`` in five boxes
(zero rows, repeated tasks, rank-deficient and nearly singular tasks, empty tasks, boxes that
exclude zero); the simulator's fused task evaluation is checked against the tasks' own methods.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import threading
from unittest import mock

import numpy as np
import pytest
from conftest import PAPER, ROOT
from test_sns import _degenerate_cases, lp_problem, planted_problem

from hqp_compare import StepProblem, get_strategy, linalg
from hqp_compare.bench.benchmark import scaling_case
from hqp_compare.kernels.backend import (
    BACKENDS,
    NUMBA_AVAILABLE,
    _package_fingerprint,
    get_backend,
    jit,
    resolve_backend,
    set_backend,
    use_backend,
)
from hqp_compare.kernels.box import max_scale, roundoff_slack, stack_bounds, task_maxima
from hqp_compare.kernels.jacobi_svd import LAPACK_MIN_ROWS, rotation_store, svd_rows
from hqp_compare.kernels.linalg import rows_least_squares, rows_least_squares_error
from hqp_compare.kernels.null_space_bases import extend_basis
from hqp_compare.kernels.planar_clik import clik_step
from hqp_compare.kernels.sns import sns_work
from hqp_compare.kernels.status import GENERAL, NO_CONVERGENCE, OK, RESCALE
from hqp_compare.kernels.tolerances import MULTIPLIER_RANK_TOL, MULTIPLIER_TOL
from hqp_compare.robots import PlanarArm
from hqp_compare.scenario import load_scenario
from hqp_compare.simulation import Case, simulate
from hqp_compare.simulation.clik import _fused_parameters, _Layout
from hqp_compare.strategies.fixed_joints import FIXED_JOINT_TOL
from hqp_compare.strategies.hqp_daqp import ZERO_ROW_TOL
from hqp_compare.strategies.projection import task_contributions
from hqp_compare.strategies.task_scaling import HUGE_TASK, TINY_TASK, balanced
from hqp_compare.tasks import PointPosition, make_task
from hqp_compare.testing.problem_generators import random_stack as random_problem

pytestmark = pytest.mark.skipif(not NUMBA_AVAILABLE, reason="numba is not installed")

PROJECTION = ("unconstrained", "clip", "uniform", "alpha")
BOXES = [(-10.0, 10.0), (0.0, 10.0), (1.0, 2.0), (-10.0, -1.0), (0.0, 0.0)]


def degenerate_problems() -> list[tuple[str, StepProblem]]:
    return [
        (f"{case} {box}", StepProblem(Js, vs, *box))
        for case, (Js, vs) in sorted(_degenerate_cases().items())
        for box in BOXES
    ]


def random_problems(seed: int, count: int = 300) -> list[tuple[str, StepProblem]]:
    rng = np.random.default_rng(seed)
    problems = []
    for i in range(count):
        p = random_problem(rng, asymmetric=bool(i % 2))
        if i % 10 == 0:  # a repeated task or a zero row: rank-deficient stacks
            Js = list(p.jacobians)
            Js[-1] = Js[0].copy() if i % 20 == 0 else np.vstack((Js[-1][:1], 0 * Js[-1][:1]))
            vs = [v if J.shape[0] == v.size else np.resize(v, J.shape[0])
                  for J, v in zip(Js, p.velocities, strict=True)]  # fmt: skip
            p = StepProblem(Js, vs, p.lower, p.upper)
        problems.append((f"random {i}", p))
    return problems


def close(a: np.ndarray, b: np.ndarray, rtol: float) -> float:
    """Largest difference relative to ``max(1, |b|)``."""
    return float(np.abs(a - b).max() / max(1.0, float(np.abs(b).max()))) if a.size else 0.0


def nearly_singular(label: str) -> bool:
    return label.startswith("nearly singular")


def damped(p: StepProblem, projection_kind: str) -> bool:
    """Whether a level's pseudo-inverse is damped (smallest singular value of ``J_k`` or
    ``J_k N`` under the threshold): the damping then amplifies round-off (for the successive
    projection, the ~1e-16 singular values of ``J_k N`` once ``N = 0``) to ~1e-9."""
    N = np.eye(p.n)
    for k, J in enumerate(p.jacobians):
        A = J if projection_kind == "augmented" else J @ N
        if A.size and np.linalg.svd(A, compute_uv=False)[-1] < linalg.DEFAULT_THRESHOLD:
            return True
        N = linalg.null_projector(np.vstack(p.jacobians[: k + 1]))
    return False


def test_backend_switch_and_parameter():
    assert get_backend() in BACKENDS
    with use_backend("numpy"):
        assert get_backend() == "numpy"
        assert resolve_backend(None) == "numpy"
        assert resolve_backend("numba") == "numba"
    with pytest.raises(ValueError, match="backend must be one of"):
        set_backend("fortran")
    for name in (*PROJECTION, "sns", "sns-optimal"):
        assert "backend" not in get_strategy(name).params()  # manifests unchanged by default
        s = get_strategy(name, backend="numpy")
        assert s.params()["backend"] == "numpy"
        assert type(s)(**s.params()).params() == s.params()
        with pytest.raises(Exception, match="backend must be one of"):
            get_strategy(name, backend="cuda")


def test_backend_blocks_belong_to_their_thread():
    """Two threads' ``use_backend`` blocks, the first to enter ending first: each sees its own,
    the main thread neither, and the default is back afterwards (with one global swapped in
    and out, the first block saw the second's backend, and the second's end restored the
    first's for good)."""
    default = get_backend()
    other = "numpy" if default == "numba" else "numba"
    if other == "numba" and not NUMBA_AVAILABLE:
        pytest.skip("numba is not installed")
    entered_1, entered_2, checked, left_1 = (threading.Event() for _ in range(4))
    seen: dict[str, str] = {}

    def first() -> None:
        with use_backend(other):
            entered_1.set()
            checked.wait(10)
            seen["first"] = get_backend()
        left_1.set()

    def second() -> None:
        entered_1.wait(10)
        with use_backend(default):
            entered_2.set()
            left_1.wait(10)
            seen["second"] = resolve_backend(None)

    threads = [threading.Thread(target=first), threading.Thread(target=second)]
    for thread in threads:
        thread.start()
    entered_2.wait(10)
    seen["main"] = get_backend()  # both blocks open
    checked.set()
    for thread in threads:
        thread.join(10)
    assert seen == {"main": default, "first": other, "second": default}
    assert get_backend() == default


def test_backend_environment_variable():
    code = "from hqp_compare.kernels import backend; print(backend.get_backend())"
    env = {**os.environ, "HQP_COMPARE_BACKEND": "numpy"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True, cwd=ROOT)  # fmt: skip
    assert out.stdout.strip() == "numpy"


def test_jacobi_svd_matches_lapack():
    rng = np.random.default_rng(3)
    shapes = [(1, 6), (2, 6), (5, 6), (6, 6), (3, 48), (9, 4), (48, 43), (1, 1), (4, 1)]
    for shape in shapes:
        for scale in (1.0, 1e-6, 1e6):
            A = rng.normal(size=shape) * scale
            if shape[0] > 2:
                A[-1] = A[0] - A[1]  # rank-deficient
            status, W, G, s, order = svd_rows(A)
            assert status == OK
            k = min(shape)
            np.testing.assert_allclose(G.T @ W, A, atol=1e-14 * scale * max(shape))
            ref = np.linalg.svd(A, compute_uv=False)
            np.testing.assert_allclose(s[order[:k]], ref, rtol=0, atol=1e-14 * scale * 10)
            np.testing.assert_allclose(G @ G.T, np.eye(G.shape[0]), atol=1e-13)
    Z = np.linalg.qr(rng.normal(size=(48, 43)))[0]  # orthonormal columns: one sweep
    status, W, G, s, order = svd_rows(Z)
    np.testing.assert_allclose(s, 1.0, atol=1e-14)
    status = svd_rows(np.full((2, 3), np.nan))[0]
    assert status == NO_CONVERGENCE


def _sign_free_distance(x: np.ndarray, y: np.ndarray) -> float:
    """Distance between unit vectors ``x`` and ``+-y`` (about the sine of their angle)."""
    return float(min(np.linalg.norm(x - y), np.linalg.norm(x + y)))


def test_jacobi_svd_subspaces_match_the_library_svd():
    """Singular values, singular vectors (each to round-off over its gap to the others) and the
    row and column spaces of the Jacobi SVD equal LAPACK's, on random and rank-deficient
    matrices of the shapes the strategies use; so does the basis of ``extend_basis``, built at
    once or in two stacked blocks."""
    rng = np.random.default_rng(5)
    shapes = [(1, 6), (2, 6), (3, 6), (6, 6), (2, 48), (5, 48), (6, 48), (12, 12), (48, 48),
              (48, 43), (9, 4)]  # fmt: skip
    for shape in shapes:
        k = min(shape)
        for deficient in (False, True):
            for scale in (1.0, 1e-6, 1e6):
                if deficient and k > 1:
                    r = k - 1 if k < 4 else k - 2
                    A = rng.normal(size=(shape[0], r)) @ rng.normal(size=(r, shape[1]))
                else:
                    A = rng.normal(size=shape)
                A *= scale
                status, W, G, s, order = svd_rows(A)
                assert status == OK
                U, sv, Vt = np.linalg.svd(A, full_matrices=False)
                label = (shape, deficient, scale)
                np.testing.assert_allclose(s[order[:k]], sv, rtol=0, atol=1e-13 * sv[0],
                                           err_msg=str(label))  # fmt: skip
                rank = int(np.count_nonzero(sv > 1e-10 * sv[0]))
                assert rank == (k if not deficient or k == 1 else r), label
                top = order[:rank]
                V, Ul = W[top] / s[top][:, None], G[top]
                for j in range(rank):
                    others = np.delete(sv, j)
                    gap = float(np.abs(others - sv[j]).min()) / sv[0] if others.size else 1.0
                    assert _sign_free_distance(V[j], Vt[j]) * gap <= 1e-13, (label, j)
                    assert _sign_free_distance(Ul[j], U[:, j]) * gap <= 1e-13, (label, j)
                row_space = Vt[:rank].T @ Vt[:rank]
                np.testing.assert_allclose(V.T @ V, row_space, rtol=0, atol=1e-13)
                np.testing.assert_allclose(Ul.T @ Ul, U[:, :rank] @ U[:, :rank].T, rtol=0,
                                           atol=1e-13)  # fmt: skip
                B, P, work = np.empty_like(A), np.empty_like(A), np.empty(shape[0])
                G = np.empty((shape[0], shape[0]))
                spans = np.empty((shape[0], 2), dtype=np.int64)
                assert extend_basis(A, shape[0], B, 0, 0.0, P, work, G, False, spans) == rank, \
                    label
                np.testing.assert_allclose(B[:rank].T @ B[:rank], row_space, rtol=0, atol=1e-13)
                top = shape[0] // 2
                rb = extend_basis(A[:top], top, B, 0, 0.0, P, work, G, False, spans)
                scale = float(work[:top].max(initial=0.0))  # the first block's largest s
                rb = extend_basis(A[top:], shape[0] - top, B, rb, scale, P, work, G, False, spans)
                assert rb == rank, label
                np.testing.assert_allclose(B[:rank].T @ B[:rank], row_space, rtol=0, atol=1e-13)
                # from a random orthogonal start (a nearby matrix's rotation)
                start = np.linalg.qr(np.random.default_rng(0).normal(size=G.shape))[0]
                G = np.ascontiguousarray(start)
                assert extend_basis(A, shape[0], B, 0, 0.0, P, work, G, True, spans) == rank, label
                np.testing.assert_allclose(B[:rank].T @ B[:rank], row_space, rtol=0, atol=1e-13)


def test_a_nearly_dependent_block_extends_the_basis_orthonormally():
    """A block whose rows lie within 1e-6 of the row space above: its new basis row is still
    orthogonal to the rows above to round-off (the rows above then leave no trace in
    ``N``), as the library's SVD of the whole stack gives it."""
    rng = np.random.default_rng(12)
    n = 6
    for i in range(50):
        top = rng.normal(size=(3, n))
        near = rng.normal(size=(2, 3)) @ top + 1e-6 * rng.normal(size=(2, n))
        B, P, work, G = np.empty((5, n)), np.empty((5, n)), np.empty(5), np.empty((5, 5))
        spans = np.empty((5, 2), dtype=np.int64)
        rb = extend_basis(top, 3, B, 0, 0.0, P, work, G, False, spans)
        scale = float(work[:3].max())
        rb = extend_basis(near, 2, B, rb, scale, P, work, G, False, spans)
        assert rb == 5, i
        np.testing.assert_allclose(B @ B.T, np.eye(5), rtol=0, atol=1e-14, err_msg=str(i))
        N = np.eye(n) - B.T @ B
        assert np.abs(top @ N).max() <= 1e-14 * np.abs(top).max(), i


def _chain_rows(rng: np.random.Generator, m: int, n: int, signed_zeros: bool = False) -> np.ndarray:
    """``m x n`` rows that are zero outside a few column blocks (the joints of some chains of
    a humanoid), with the blocks' edges at every offset from a multiple of four; with
    ``signed_zeros`` some of the zeros are ``-0.0``."""
    A = np.zeros((m, n))
    if signed_zeros:
        A[rng.random((m, n)) < 0.3] = -0.0
    for _ in range(int(rng.integers(1, 4))):
        a = int(rng.integers(0, n))
        b = int(rng.integers(a + 1, n + 1))
        A[:, a:b] = rng.normal(size=(m, b - a))
    return A


def test_sums_over_the_non_zero_columns_only_give_the_bits_of_the_dense_sums(monkeypatch):
    """The kernels skip the columns where every row is ``+0.0`` (``column_span``,
    ``basis_spans``): the Jacobi SVD (``-0.0`` zeros included), the row dots and the
    projections out of a basis give the same bits as the loops over every column, on rows zero
    outside blocks at every alignment, with per-row spans in the basis."""
    import hqp_compare.kernels.jacobi_svd as jacobi
    from hqp_compare.kernels.null_space_bases import basis_spans, project_out, project_out_each

    rng = np.random.default_rng(8)
    column_span = jacobi.column_span
    spans_taken = []

    def skipping(W, r):
        spans_taken.append(True)
        return column_span.py_func(W, r)

    for trial in range(150):
        m, n = int(rng.integers(1, 7)), int(rng.integers(1, 40))
        A = _chain_rows(rng, m, n, signed_zeros=trial % 2 == 1)
        start, stop = column_span(A, m)
        assert start % 4 == 0 and (stop % 4 == 0 or stop == n), (trial, start, stop)
        outside = np.concatenate((A[:, :start], A[:, stop:]), axis=1)
        assert not outside.any() and not np.signbit(outside).any(), trial
        for i in range(m):
            for j in range(m):
                assert jacobi.row_dot_span(A, i, j, start, stop) == jacobi.row_dot(A, i, j)
        runs = []
        for span in (skipping, lambda W, r: (0, W.shape[1])):
            monkeypatch.setattr(jacobi, "column_span", span)
            W, G, norms = A.copy(), np.eye(m), np.empty(m)
            sweeps = jacobi.jacobi_rows_into(W, m, G, m, norms)  # its source: an internal kernel
            runs.append((sweeps, W, G, norms))
        assert spans_taken, "the kernel ran compiled: the spans were not the test's"
        assert runs[0][0] == runs[1][0] >= 1, trial
        for skipped, dense in zip(runs[0][1:], runs[1][1:], strict=True):
            assert skipped.tobytes() == dense.tobytes(), trial
        # a basis of rows on spans of their own, and up to four rows projected out of its
        # first rows (without -0.0: a -0.0 of X outside a row's span keeps its sign)
        B = np.vstack([_chain_rows(rng, 1, n, signed_zeros=True) for _ in range(6)])
        spans = np.empty((6, 2), dtype=np.int64)
        basis_spans(B, 0, 6, spans)
        for r in range(6):
            row = B[r]
            assert not row[: spans[r, 0]].any() and not np.signbit(row[: spans[r, 0]]).any()
            assert not row[spans[r, 1] :].any() and not np.signbit(row[spans[r, 1] :]).any()
        X = rng.normal(size=(4, n))
        limits = rng.integers(-1, 7, size=4)
        rows = int(rng.integers(1, 5))
        alone = X.copy()
        for r in range(rows):
            project_out(B, 0, max(int(limits[r]), 0), alone[r])
        project_out_each(B, X, 0, rows, limits, spans)
        assert X.tobytes() == alone.tobytes(), trial


def _project_dense(B: np.ndarray, rb: int, x: np.ndarray) -> None:
    """``x <- (I - B[:rb].T B[:rb]) x`` over every column, one basis row after the other."""
    for i in range(rb):
        c = 0.0
        for t in range(B.shape[1]):
            c += B[i, t] * x[t]
        if c != 0.0:
            for t in range(B.shape[1]):
                x[t] -= B[i, t] * c


def _extend_basis_dense(J, m, B, rb, scale, P, s, G, paths=None) -> int:
    """``extend_basis`` (cold start) as it was before the spans, every projection over every
    column and one row after the other: the reference of the kernel's bits (``paths`` gets
    ``"lq"`` or ``"jacobi"``, the factorisation that decided the rows appended; the LQ
    factorisation and its certificate are checked on their own in tests/test_lq_factors.py)."""
    import math

    from hqp_compare.kernels.jacobi_svd import jacobi_rows_into, row_dot
    from hqp_compare.kernels.lq import LQ_MIN_ROWS, clears, lq_rows
    from hqp_compare.kernels.null_space_bases import append_basis
    from hqp_compare.kernels.tolerances import RANK_TOL

    P[:m] = J[:m]
    for i in range(m):
        for _ in range(2):
            _project_dense(B, rb, P[i])
    n = J.shape[1]
    lower, upper = 0.0, 0.0
    if m >= LQ_MIN_ROWS:
        lower, upper = lq_rows.py_func(P, m, B[rb:], np.empty((m, m)), np.empty((m, n)),
                                       np.empty(n, dtype=np.int64))  # fmt: skip
    if clears.py_func(lower, upper, RANK_TOL * max(1.0, scale, upper)):
        s[:m] = upper
        top = rb + m
        paths is None or paths.append("lq")
    else:
        paths is None or paths.append("jacobi")
        G[:m, :m] = np.eye(m)
        if jacobi_rows_into(P, m, G, m, s) < 0:
            return -1
        s_max = scale
        for i in range(m):
            s[i] = math.sqrt(s[i])
            s_max = max(s_max, s[i])
        top = append_basis(P, m, s, RANK_TOL * max(1.0, s_max), B, rb)
    for r in range(rb, top):
        _project_dense(B, r, B[r])
        norm = math.sqrt(row_dot(B, r, r))
        for t in range(B.shape[1]):
            B[r, t] /= norm
    return top


def test_a_basis_extended_on_spans_is_the_one_of_the_dense_loops():
    """``extend_basis`` (compiled) projects the new rows out of the basis four at a time on
    each basis row's span, then out of the new rows before each: the same bits as the loops
    over every column, every row projected alone, as before the spans; the new rows' LQ
    factors (``LQ_MIN_ROWS`` rows or more, certified) or Jacobi SVD decide alike in both."""
    rng = np.random.default_rng(9)
    paths: list[str] = []
    for trial in range(60):
        n = int(rng.integers(6, 40))
        top_rows, rows = int(rng.integers(1, 13)), int(rng.integers(1, 13))
        J1, J2 = _chain_rows(rng, top_rows, n), _chain_rows(rng, rows, n)
        M = top_rows + rows
        results = []
        for extend in (extend_basis, _extend_basis_dense):
            B, P, work = np.zeros((M, n)), np.empty((M, n)), np.empty(M)
            G, spans = np.empty((M, M)), np.empty((M, 2), dtype=np.int64)
            dense = (P, work, G, paths)
            args = (P, work, G, False, spans) if extend is extend_basis else dense
            rb = extend(J1, top_rows, B, 0, 0.0, *args)
            rb = extend(J2, rows, B, rb, float(work[:top_rows].max()), *args)
            results.append((rb, B[:rb].copy()))
        assert results[0][0] == results[1][0], trial
        assert results[0][1].tobytes() == results[1][1].tobytes(), trial
    assert paths.count("lq") >= 20 and paths.count("jacobi") >= 20, paths  # 30 and 90


def test_max_scale_equals_the_reference():
    rng = np.random.default_rng(9)
    for _ in range(500):
        n = int(rng.integers(1, 8))
        u = rng.normal(size=n) * rng.choice([0.0, 1.0, 1e3], n)
        lo = -rng.uniform(0, 2, n) + rng.choice([0.0, 0.5], n)  # some boxes exclude zero
        hi = lo + rng.uniform(0, 3, n)
        assert max_scale(u, lo, hi) == linalg.max_feasible_scale(u, lo, hi), (u, lo, hi)


def test_task_maxima_equal_the_reference():
    """``max |J_k|`` per task, exactly (a maximum has no round-off whatever its order), NaN
    entries skipped, 0 for a task without rows; and the rescaling decision."""
    rng = np.random.default_rng(10)
    for _ in range(300):
        n = int(rng.integers(1, 12))
        rows = rng.integers(0, 5, size=int(rng.integers(1, 5)))
        starts = np.concatenate(([0], np.cumsum(rows))).astype(np.int64)
        J = rng.normal(size=(int(starts[-1]), n)) * 10.0 ** rng.integers(-300, 300)
        J[rng.random(J.shape) < 0.1] = np.nan
        out = np.empty(rows.shape[0])
        act = task_maxima.compiled(J, starts, HUGE_TASK, 0.0, TINY_TASK, out)
        expected = [np.nanmax(np.abs(J[a:b]), initial=0.0)
                    for a, b in zip(starts[:-1], starts[1:], strict=True)]  # fmt: skip
        np.testing.assert_array_equal(out, expected)
        assert act == any(m > HUGE_TASK or 0.0 < m < TINY_TASK for m in expected)


def test_stack_bounds_sends_tasks_to_rescale_back_first():
    """``hqp-daqp``'s stack: ``RESCALE`` for a task above ``HUGE_TASK`` or below ``TINY_TASK``
    (as ``balanced`` decides), ``GENERAL`` for a fixed joint or a zero row, else ``OK`` with
    the bounds ``[hi; v]`` and ``[lo; v]``."""
    rng = np.random.default_rng(3)
    J, v = rng.normal(size=(5, 4)), rng.normal(size=5)
    starts = np.array([0, 2, 5], dtype=np.int64)
    lo, hi = -np.ones(4), np.ones(4)

    def status(J, lo=lo, hi=hi):
        up, down = np.empty(9), np.empty(9)
        code = stack_bounds.compiled(J, v, starts, lo, hi, FIXED_JOINT_TOL, ZERO_ROW_TOL,
                                     HUGE_TASK, TINY_TASK, up, down)  # fmt: skip
        if code == OK:
            np.testing.assert_array_equal(up, np.concatenate((hi, v)))
            np.testing.assert_array_equal(down, np.concatenate((lo, v)))
        return code

    assert status(J) == OK
    for factor in (2.0**40, 2.0**-300):
        scaled = J.copy()
        scaled[:2] *= factor
        problem = StepProblem._from_stacked(scaled, v, starts, lo, hi)
        assert balanced(problem)[0] is not problem and status(scaled) == RESCALE
    zero_row = J.copy()
    zero_row[3] = 0.0
    assert status(zero_row) == GENERAL
    empty_task = np.array([0, 0, 5], dtype=np.int64)
    assert stack_bounds.compiled(J, v, empty_task, lo, hi, FIXED_JOINT_TOL, ZERO_ROW_TOL,
                                 HUGE_TASK, TINY_TASK, np.empty(9), np.empty(9)) == GENERAL
    huge = J * 2.0**40  # the scan off (a problem already rescaled): stacked as it is
    assert stack_bounds.compiled(huge, v, starts, lo, hi, FIXED_JOINT_TOL, ZERO_ROW_TOL, np.inf,
                                 0.0, np.empty(9), np.empty(9)) == OK
    assert status(J, lo=np.array([-1.0, 0.5, -1, -1]), hi=np.array([1.0, 0.5, 1, 1])) == GENERAL


def _posture_problems() -> list[tuple[str, StepProblem]]:
    """Posture tasks of ``n >= LAPACK_MIN_ROWS`` rows below position tasks: the large blocks
    that ``pinv_factors`` hands to LAPACK."""
    rng = np.random.default_rng(21)
    problems = []
    for n in (LAPACK_MIN_ROWS, 12, 24, 48):
        for i in range(8):
            Js = [rng.normal(size=(2, n)), np.ones((1, n)), rng.normal(size=(2, n)), np.eye(n)]
            vs = [rng.normal(size=J.shape[0]) * 30 for J in Js]
            problems.append((f"posture n={n} {i}", StepProblem(Js, vs, -10.0, 10.0)))
    return problems


@pytest.mark.parametrize("projection_kind", ["augmented", "successive"])
@pytest.mark.parametrize("name", PROJECTION)
def test_large_posture_tasks_equal_the_numpy_reference(name, projection_kind):
    fast = get_strategy(name, projection=projection_kind, backend="numba")
    ref = get_strategy(name, projection=projection_kind, backend="numpy")
    for label, p in _posture_problems():
        a, b = fast.solve(p), ref.solve(p)
        tol = 1e-7 if damped(p, projection_kind) else 1e-11
        assert close(a.qdot, b.qdot, tol) <= tol, label
        assert a.failed == b.failed, label


@pytest.mark.parametrize("projection_kind", ["augmented", "successive"])
@pytest.mark.parametrize("name", PROJECTION)
def test_projection_strategies_equal_the_numpy_reference(name, projection_kind):
    fast = get_strategy(name, projection=projection_kind, backend="numba")
    ref = get_strategy(name, projection=projection_kind, backend="numpy")
    worst = 0.0
    for label, p in random_problems(11) + degenerate_problems():
        a, b = fast.solve(p), ref.solve(p)
        loose = damped(p, projection_kind)
        tol = 1e-7 if loose else 1e-11
        d = close(a.qdot, b.qdot, tol)
        assert d <= tol, (label, d, a.qdot, b.qdot)
        worst = max(worst, d if not loose else 0.0)
        assert a.failed == b.failed and a.message == b.message, label
        assert (a.scales is None) == (b.scales is None), label
        if b.scales is not None:
            # a contribution that is pure round-off (no freedom left) gets a scale decided by
            # the sign of that round-off in both backends: compare the others only
            C = task_contributions(p, projection_kind, backend="numpy")
            scale = max(1.0, *(float(np.abs(x).max(initial=0.0)) for x in (*p.velocities, *C)))
            real = np.array([np.abs(c).max(initial=0.0) > 1e-9 * scale for c in C])
            first_noise = int(np.argmin(real)) if not real.all() else len(real)
            np.testing.assert_allclose(a.scales[:first_noise], b.scales[:first_noise],
                                       atol=1e-7 if loose else 1e-9, err_msg=label)  # fmt: skip
    print(f"\n{name} {projection_kind}: largest relative difference {worst:.1e} (undamped)")


@pytest.mark.parametrize("projection_kind", ["augmented", "successive"])
def test_task_contributions_follow_the_backend(projection_kind):
    for label, p in random_problems(5, 60):
        a = task_contributions(p, projection_kind, backend="numba")
        b = task_contributions(p, projection_kind, backend="numpy")
        assert len(a) == len(b) == p.num_tasks
        for x, y in zip(a, b, strict=True):
            assert close(x, y, 1e-9) <= 1e-9, label


def test_cached_pseudo_inverses_are_transparent():
    """Reusing a strategy (constant posture/orientation Jacobians cached between steps) gives
    the result of a fresh instance, also when the arrays change in place or the task layout
    changes with the same total size: bit for bit on the numpy path; to round-off on the
    compiled one, whose SVD of a changed Jacobian starts from the previous step's rotation."""
    rng = np.random.default_rng(8)
    n = 7
    for name in PROJECTION:
        for backend in BACKENDS:
            reused = get_strategy(name, backend=backend)
            J = np.vstack((rng.normal(size=(2, n)), np.ones((1, n)), np.eye(n)))
            v = rng.normal(size=n + 3) * 20
            lo, hi = -np.ones(n) * 5, np.ones(n) * 5
            for step in range(6):
                starts = np.array([0, 2, 3, n + 3]) if step != 4 else np.array([0, 1, 3, n + 3])
                p = StepProblem._from_stacked(J, v, starts, lo, hi)
                a = reused.solve(p)
                b = get_strategy(name, backend=backend).solve(p)
                if backend == "numpy":
                    np.testing.assert_array_equal(a.qdot, b.qdot)
                else:
                    scale = max(1.0, float(np.abs(b.qdot).max()))
                    np.testing.assert_allclose(a.qdot, b.qdot, rtol=0, atol=1e-12 * scale)
                J[:2] += 0.01 * rng.normal(size=(2, n))  # in place: the cache must notice
                if step == 2:
                    J[3:] = 2.0 * np.eye(n)


@pytest.mark.parametrize("name", ["sns", "sns-optimal"])
def test_sns_equals_the_numpy_reference(name):
    rng = np.random.default_rng(2015)
    problems = random_problems(17)
    problems += [(f"planted {i}", planted_problem(rng)[0]) for i in range(150)]
    problems += [(f"lp {i}", lp_problem(rng)) for i in range(150)]
    # posture below position tasks (SNS scales it as a whole) and a 2-joint-deficient stack
    for i in range(40):
        n = int(rng.integers(4, 12))
        Js = [rng.normal(size=(2, n)), rng.normal(size=(1, n)), np.eye(n)]
        vs = [rng.normal(size=2) * 30, rng.normal(size=1) * 30, rng.normal(size=n) * 30]
        problems.append((f"posture {i}", StepProblem(Js, vs, -10.0, 10.0)))
    problems += degenerate_problems()
    fast, ref = get_strategy(name, backend="numba"), get_strategy(name, backend="numpy")
    worst = 0.0
    for label, p in problems:
        a, b = fast.solve(p), ref.solve(p)
        tol = 1e-7 if nearly_singular(label) else 1e-10
        d = close(a.qdot, b.qdot, tol)
        assert d <= tol, (label, d, a.qdot, b.qdot, a.scales, b.scales)
        np.testing.assert_allclose(a.scales, b.scales, rtol=0, atol=tol, err_msg=label)
        assert np.all(a.qdot >= p.lower) and np.all(a.qdot <= p.upper), label
        worst = max(worst, d if not nearly_singular(label) else 0.0)
    print(f"\n{name}: largest relative difference {worst:.1e} on {len(problems)} problems")


def test_rows_least_squares_is_the_least_squares_solution_of_full_rank_rows():
    """The LQ solve of Opt-SNS's multipliers equals ``lstsq`` on wide and square rows of full rank
    (to round-off times the condition number), within its error bound, and refuses (``w``
    unwritten) rows that are dependent, nearly so relative to the largest, zero or not
    finite."""
    rng = np.random.default_rng(7)
    for _ in range(400):
        r = int(rng.integers(1, 9))
        L = int(rng.integers(r, 13))
        A = rng.standard_normal((r, L)) * 10.0 ** rng.uniform(-3, 3)
        A[0] *= 10.0 ** rng.uniform(-4, 4)  # rows of unequal size: conditions up to ~1e5
        y = rng.standard_normal(L) * 10.0 ** rng.uniform(-3, 3)
        ref = np.linalg.lstsq(A.T, y, rcond=None)[0]
        cond = np.linalg.cond(A)
        w = np.full(r, np.nan)
        T = A.copy()
        assert rows_least_squares(T, y.copy(), w, MULTIPLIER_RANK_TOL)
        error = float(np.abs(w - ref).max())
        assert error <= 1e-14 * cond * float(np.abs(ref).max()), (r, L)
        bound = rows_least_squares_error(A, T, y, w, np.empty(r))
        assert error <= bound <= 1e3 * (r + L) * 2.3e-16 * cond * (  # within its weights
            np.linalg.norm(w) + cond * np.linalg.norm(A.T @ w - y) / np.linalg.norm(A))
    A = rng.standard_normal((4, 6))
    dependent = A.copy()
    dependent[3] = dependent[0] - 2.0 * dependent[1]
    nearly = dependent.copy()
    nearly[3] += 1e-10 * rng.standard_normal(6)
    zero = A.copy()
    zero[2] = 0.0
    nan, inf = A.copy(), A.copy()
    nan[1, 2], inf[0, 0] = np.nan, np.inf
    for label, B in [("dependent", dependent), ("nearly", nearly), ("zero row", zero),
                     ("nan", nan), ("inf", inf)]:  # fmt: skip
        w = np.full(4, 7.0)
        assert not rows_least_squares(B, np.ones(6), w, MULTIPLIER_RANK_TOL), label
        assert np.all(w == 7.0), label
    # a small first row: the test is relative to the largest diagonal entry, the first's too
    small = A.copy()
    small[0] *= 1e-3
    small[3] = small[1] + 3e-9 * rng.standard_normal(6)  # 3e-9 of the largest: refused
    tiny = A.copy()
    tiny[0] *= 1e-9  # the first diagonal entry under 1e-8 of the largest: refused
    for label, B in [("small first row", small), ("tiny first row", tiny)]:
        assert not rows_least_squares(B.copy(), np.ones(6), np.empty(4), MULTIPLIER_RANK_TOL), label
    small[3] = small[1] + 3e-7 * rng.standard_normal(6)
    assert rows_least_squares(small.copy(), np.ones(6), np.empty(4), MULTIPLIER_RANK_TOL)
    nearly[3] = dependent[3] + 1e-6 * rng.standard_normal(6)  # conditioned ~1e6: solved
    w = np.empty(4)
    assert rows_least_squares(nearly.copy(), np.ones(6), w, MULTIPLIER_RANK_TOL)
    assert close(w, np.linalg.lstsq(nearly.T, np.ones(6), rcond=None)[0], 0.0) < 1e-8


def test_opt_sns_multipliers_by_lq_take_the_decisions_of_the_svd(monkeypatch):
    """Opt-SNS's kernel takes the multipliers of a full-rank working set from the LQ solve, not
    the SVD, when its decision's margin exceeds the solve's error bound: its Python source run
    four ways (as it is; the LQ solve refused; the LQ solve run, then refused; its bound made
    infinite) releases the same saturations in the same order and gives the same commands to
    the bit, on problems whose refinement releases some."""
    from hqp_compare.kernels import opt_sns
    from hqp_compare.kernels import sns as sns_kernel

    rng = np.random.default_rng(2015)
    problems = [planted_problem(rng)[0] for _ in range(150)] + [lp_problem(rng) for _ in range(150)]
    fpar = get_strategy("sns-optimal", backend="numba")._fpar
    real_worst = opt_sns.sns_worst_multiplier.py_func
    real_lq, real_bound = opt_sns.rows_least_squares, opt_sns.rows_least_squares_error
    real_svd = opt_sns.svd_wide
    releases: list[int] = []
    svds: list[bool] = []

    def worst(*args):
        releases.append(real_worst(*args))
        return releases[-1]

    def svd(*args):
        svds.append(True)
        return real_svd(*args)

    def refused_after(*args):
        real_lq(*args)
        return False

    monkeypatch.setattr(sns_kernel, "sns_worst_multiplier", worst)
    monkeypatch.setattr(opt_sns, "svd_wide", svd)
    modes = {"lq": (real_lq, real_bound), "svd": (lambda *args: False, real_bound),
             "lq refused": (refused_after, real_bound),
             "no margin": (real_lq, lambda *args: np.inf)}  # fmt: skip
    runs = {}
    for mode, (lq, bound) in modes.items():
        monkeypatch.setattr(opt_sns, "rows_least_squares", lq)
        monkeypatch.setattr(opt_sns, "rows_least_squares_error", bound)
        releases.clear()
        svds.clear()
        commands = []
        for p in problems:
            n, k = p.n, len(p.jacobians)
            qdot, scales = np.empty(n), np.empty(k)
            status = sns_kernel.sns_solve.py_func(
                p.stacked_jacobian, p.stacked_velocity, p.row_starts, p.lower, p.upper, fpar,
                True, qdot, scales, sns_work(n), *rotation_store(k, n))  # fmt: skip
            assert status == OK
            commands.append(np.concatenate((qdot, scales)))
        runs[mode] = (list(releases), np.concatenate(commands).tobytes(), len(svds))
    for mode in ("svd", "lq refused", "no margin"):
        assert runs[mode][:2] == runs["lq"][:2], mode
    assert sum(i >= 0 for i in runs["lq"][0]) >= 5  # saturations were released
    assert runs["lq"][2] == 0 < runs["svd"][2]  # the LQ solve decided every one


@pytest.mark.parametrize("margin", ["tie", "at the tolerance", "clear"])
def test_a_release_within_round_off_of_a_tie_or_the_tolerance_is_the_svds(monkeypatch, margin):
    """Two saturated joints acting alike (equal multipliers, a tie) or a multiplier exactly at
    the release tolerance: the LQ solve does not decide, the SVD does, as before the LQ solve
    (``sns_worst_multiplier``'s source, the SVD counted); a clear release is the LQ solve's."""
    from hqp_compare.kernels import opt_sns
    from hqp_compare.kernels.sns_states import MATRICES, ROWS, VALUES, VECTORS

    rng = np.random.default_rng(3)
    m, n = 3, 7
    J = rng.normal(size=(m, n))
    J[:, 1] = J[:, 0]  # joints 0 and 1 alike
    lo, hi = -np.ones(n), np.ones(n)
    q0 = np.zeros(n)
    tol = MULTIPLIER_TOL * 1.0  # |y| below 1 here
    mu = {"tie": (0.3, 0.3), "at the tolerance": (0.3, tol), "clear": (0.3, -0.2)}[margin]
    y = 0.1 * J.T @ rng.normal(size=m)
    y[0] += mu[0]
    y[1] += mu[1]  # A' w = y for w = (lambda, mu): both joints at their upper bounds
    slot = 1
    vec = np.zeros((ROWS, VECTORS, n))
    mat = np.zeros((ROWS, MATRICES, n * n))
    sat = np.zeros((ROWS, n), dtype=np.int64)
    sat[slot, :2] = 0, 1
    vec[slot, VALUES, :2] = hi[0], hi[1]
    svds = []
    real_svd = opt_sns.svd_wide

    def svd(*args):
        svds.append(True)
        return real_svd(*args)

    monkeypatch.setattr(opt_sns, "svd_wide", svd)
    args = (J, q0, False, np.zeros((n, 0)), J, q0 + y, lo, hi, vec, mat, sat, slot, 2)
    where = opt_sns.sns_worst_multiplier.py_func(*args)
    assert len(svds) == (margin != "clear"), margin
    monkeypatch.setattr(opt_sns, "rows_least_squares", lambda *a: False)
    assert opt_sns.sns_worst_multiplier.py_func(*args) == where
    if margin == "clear":
        assert where == 0  # mu_0 > 0 at the upper bound: wrong-signed; mu_1 < 0 is right


@pytest.mark.parametrize("name", [*PROJECTION, "sns", "sns-optimal"])
def test_non_finite_jacobian_raises_like_numpy(name):
    J = np.array([[1.0, np.nan, 0.0]])
    p = StepProblem._from_stacked(J, np.ones(1), np.array([0, 1]), -np.ones(3), np.ones(3))
    for backend in BACKENDS:
        with pytest.raises(np.linalg.LinAlgError):
            get_strategy(name, backend=backend).solve(p)


@pytest.mark.parametrize("name", PROJECTION)
def test_an_infinite_entry_still_fails_the_svd_once_rescaled(name):
    """Through the unchecked fast path, an infinite entry asks for rescaling and is still
    infinite once rescaled: the rescaled run skips the scan, so its SVD fails (LinAlgError),
    as before the scan moved into the kernel, instead of returning an unwritten command."""
    J = np.array([[1.0, np.inf, 0.0]])
    p = StepProblem._from_stacked(J, np.ones(1), np.array([0, 1]), -np.ones(3), np.ones(3))
    with pytest.raises(np.linalg.LinAlgError, match="non-finite"):
        get_strategy(name, backend="numba").solve(p)


def test_an_internal_kernel_called_from_python_runs_its_source():
    """A kernel compiled without a Python wrapper (``internal``) would crash the interpreter
    if called from Python: there its source runs instead (the numpy path of its callers)."""
    lower, upper = np.array([-2.0, -np.inf]), np.array([3.0, 1.0])
    assert roundoff_slack.internal
    assert roundoff_slack(lower, upper) == roundoff_slack.py_func(lower, upper) > 0


def test_fused_task_evaluation_equals_task_methods():
    rng = np.random.default_rng(4)
    for n in (1, 2, 6, 13, 48):
        arm = PlanarArm(rng.uniform(0.3, 1.5, n))
        tasks = [make_task(arm, "position", name="ee", target=[1.0, 2.0], gain=3.0,
                           target_velocity=[0.5, -0.2]),
                 make_task(arm, "orientation", name="phi", link=max(1, n // 2), target=3.0,
                           gain=5.0, target_velocity=0.7),
                 make_task(arm, "position", name="mid", link=max(1, n // 3), target=[0.1, 0.2],
                           gain=7.0),
                 make_task(arm, "posture", name="post", target=rng.normal(size=n),
                           gain=2.0)]  # fmt: skip
        case = Case(id="c", robot=arm, q0=rng.uniform(-3, 3, n), tasks=tasks, lower=-np.ones(n),
                    upper=np.ones(n), dt=1e-3, horizon=0.002)  # fmt: skip
        starts = np.zeros(len(tasks) + 1, dtype=np.int64)
        np.cumsum([t.dim for t in tasks], out=starts[1:])
        lay = _Layout(n, n, starts)
        N = 10
        fpar, ipar = _fused_parameters(case, lay, N)
        for i in (0, 3, N):
            q = rng.uniform(-7, 7, n)
            H = np.zeros((N + 1, lay.width))
            H[max(i - 1, 0), :n] = q  # with u = 0, q_i = q_{i-1} exactly
            J = np.zeros((lay.M, n))
            assert clik_step(i, H, np.zeros((lay.M, n)), J, np.zeros(n), fpar, ipar)
            t = i * case.dt
            for task, a, b in zip(tasks, starts[:-1], starts[1:], strict=True):
                e = task.error(arm.configuration(q), t)
                np.testing.assert_allclose(H[i, lay.e][a:b], e, rtol=0, atol=1e-12)
                np.testing.assert_allclose(
                    J[a:b], task.jacobian(arm.configuration(q)), rtol=0, atol=1e-13
                )
                if i < N:
                    np.testing.assert_allclose(H[i, lay.v][a:b],
                                               task.target_velocity + task.gain * e,
                                               rtol=0, atol=1e-11)  # fmt: skip
        bad = np.full(n, np.nan)
        assert not clik_step(1, H, J, J, bad, fpar, ipar)


@pytest.mark.parametrize("name", ["unconstrained", "alpha", "sns", "sns-optimal"])
def test_simulation_backends_agree(name):
    paper = load_scenario(PAPER).cases[0]
    for case in (Case(**{**vars(paper), "horizon": 0.4}),
                 Case(**{**vars(scaling_case(12)), "horizon": 0.2})):  # fmt: skip
        traces = {}
        for backend in BACKENDS:
            with use_backend(backend):
                traces[backend] = simulate(case, get_strategy(name), name)
        a, b = traces["numba"], traces["numpy"]
        for field in ("q", "qdot", "error_norm", "error_rate", "task_velocity_norm", "scales"):
            np.testing.assert_allclose(getattr(a, field), getattr(b, field), rtol=1e-9,
                                       atol=1e-9, err_msg=field)  # fmt: skip
        np.testing.assert_allclose(a.direction_error, b.direction_error, atol=1e-6)
        np.testing.assert_array_equal(a.failed, b.failed)


def test_custom_task_uses_the_task_methods():
    """A task subclass (not a built-in kind) is evaluated through its own methods."""

    class Doubled(PointPosition):
        def value(self, q):
            return 2.0 * super().value(q)

        def jacobian(self, q):
            return 2.0 * super().jacobian(q)

    arm = PlanarArm([1.0, 1.0, 1.0])
    task = Doubled(arm, name="x2", target=[1.0, 1.0], gain=10.0)
    case = Case(id="c", robot=arm, q0=np.array([0.3, 0.2, 0.1]), tasks=[task], lower=-np.ones(3),
                upper=np.ones(3), dt=1e-3, horizon=0.05)  # fmt: skip
    trace = simulate(case, get_strategy("unconstrained"))
    e = [np.linalg.norm(task.error(arm.configuration(q), 0.0)) for q in trace.q]
    np.testing.assert_allclose(trace.error_norm[:, 0], e, rtol=1e-12)


def _cached(x):
    return x + 1.0


def test_jit_falls_back_without_a_cache_location(monkeypatch):
    """No writable cache directory: the kernel is compiled without the on-disk cache."""
    from numba.core import caching

    monkeypatch.setattr(caching.CacheImpl, "_locator_classes", [])
    fn = jit(_cached)
    assert fn(1.0) == 2.0
    assert fn.compiled._cache.__class__.__name__ == "NullCache"


def test_kernel_cache_is_keyed_on_the_package_sources():
    """A cached kernel embeds the kernels it calls and the constants it reads: its cache must
    go stale when any file of hqp_compare/kernels changes, not only its own."""
    fn = jit(_cached)
    stamp = fn.compiled._cache._cache_file._source_stamp
    assert isinstance(stamp, tuple) and stamp[1] == _package_fingerprint()


def test_warm_up_compiles_what_the_strategies_and_the_simulator_call():
    """After warm_up, a real run compiles nothing more: the synthetic inputs have the argument
    types of the real calls (checked in a fresh process, where nothing else compiled them)."""
    code = textwrap.dedent(f"""
        from hqp_compare.kernels.planar_clik import clik_step
        from hqp_compare.kernels.projection import projection_solve
        from hqp_compare.kernels.sns import sns_solve
        from hqp_compare.kernels.warm_up import warm_up
        from hqp_compare.scenario import load_scenario
        from hqp_compare.simulation import Case, simulate
        from hqp_compare.strategies import get_strategy

        assert set(warm_up()) == {{"projection", "sns", "clik"}}
        kernels = (projection_solve, sns_solve, clik_step)
        before = [k.compiled.signatures for k in kernels]
        paper = load_scenario({str(PAPER)!r}).cases[0]
        for name in ("alpha", "sns", "sns-optimal"):
            simulate(Case(**{{**vars(paper), "horizon": 0.01}}), get_strategy(name), name)
        after = [k.compiled.signatures for k in kernels]
        assert after == before, (before, after)
    """)
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, timeout=600)


@pytest.mark.slow
def test_cold_process_without_cache_location_works():
    """A fresh process whose numba finds no writable cache location compiles and runs."""
    code = textwrap.dedent("""
        from numba.core import caching
        caching.CacheImpl._locator_classes = []
        import numpy as np
        from hqp_compare import StepProblem, get_strategy
        p = StepProblem([np.ones((1, 3)), np.eye(3)], [np.ones(1), np.ones(3)], -1, 1)
        for name in ("alpha", "sns"):
            print(name, get_strategy(name, backend="numba").solve(p).qdot)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT, timeout=600)  # fmt: skip
    assert "alpha" in out.stdout and "sns" in out.stdout


def test_a_kernels_opt_level_holds_for_its_compilation_only():
    """``jit(opt=1)`` compiles its kernel (and what compiles inside it) at LLVM level 1 and puts
    numba's level back afterwards; a kernel without ``opt`` compiles at numba's."""
    import numba.core.config as config
    from numba.core import event

    seen: list[tuple[str, int]] = []

    class Listener(event.Listener):
        def on_start(self, ev):
            seen.append((ev.data["dispatcher"].py_func.__name__, int(config.OPT)))

        def on_end(self, ev):
            pass

    # functions without a source file: numba cannot cache them, so they compile in this test
    namespace: dict = {}
    exec("def inner_add(x):\n    return x + 1.0\n", namespace)
    inner = jit(namespace["inner_add"], internal=True)
    namespace["inner"] = inner
    exec("def outer_twice(x):\n    return inner(x) * 2.0\n", namespace)
    exec("def plain_less(x):\n    return x - 1.0\n", namespace)
    outer = jit(namespace["outer_twice"], opt=1)
    plain = jit(namespace["plain_less"])
    before = int(config.OPT)
    listener = Listener()
    event.register("numba:compile", listener)
    try:
        assert outer(1.5) == 5.0 and plain(1.5) == 0.5
    finally:
        event.unregister("numba:compile", listener)
    assert int(config.OPT) == before
    levels = dict(seen)
    assert levels["outer_twice"] == 1 and levels["inner_add"] == 1
    assert levels["plain_less"] == before


def test_a_kernel_typed_for_its_arguments_is_its_compilation_for_their_types():
    """``typed_for(*args)`` hands back the compilation the dispatcher itself picks for such
    arguments (the same entry point, so the same answer), compiling none of its own; and the
    source without numba."""
    namespace: dict = {}
    exec("def scaled_sum(x, y, k):\n    return (x * k).sum() + y[0]\n", namespace)
    kernel = jit(namespace["scaled_sum"])
    x, y = np.arange(4.0), np.array([0.5, 9.0])
    typed = kernel.typed_for(x, y, 3)
    assert typed(x, y, 2) == kernel(x, y, 2) == 12.5
    assert len(kernel.compiled.overloads) == 1
    assert typed is next(iter(kernel.compiled.overloads.values())).entry_point
    with mock.patch("hqp_compare.kernels.backend.NUMBA_AVAILABLE", False):
        plain = jit(namespace["scaled_sum"])
        assert plain.typed_for(x, y, 3) is plain.py_func
