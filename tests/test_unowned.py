"""Unowned arrays: the same memory as a kernel's argument, without reference counts; and the
SNS kernel's caller-owned work space."""

from __future__ import annotations

import numpy as np
import pytest

from hqp_compare import StepProblem, get_strategy
from hqp_compare.kernels.backend import NUMBA_AVAILABLE, jit
from hqp_compare.kernels.jacobi_svd import rotation_store
from hqp_compare.kernels.sns import sns_solve, sns_work
from hqp_compare.kernels.status import OK, SMALL_WORK
from hqp_compare.kernels.unowned import unowned

needs_numba = pytest.mark.skipif(not NUMBA_AVAILABLE, reason="numba not installed")


@jit
def _fill_rows(a: np.ndarray) -> float:
    """Row ``i`` of ``a`` set to ``i`` through views of an unowned ``a``; the sum of ``a``."""
    b = unowned(a)
    for i in range(b.shape[0]):
        row = b[i]
        for t in range(row.shape[0]):
            row[t] = i
    total = 0.0
    for i in range(a.shape[0]):
        for t in range(a.shape[1]):
            total += a[i, t]
    return total


@jit
def _unowned_of(a: np.ndarray) -> np.ndarray:
    """``unowned(a)`` returned, as no kernel may (a probe: the caller holds ``a``)."""
    return unowned(a)


def test_the_numpy_path_is_the_identity():
    a = np.zeros((2, 3))
    assert unowned(a) is a
    assert _fill_rows.py_func(a) == 3.0 and a[1].tolist() == [1.0, 1.0, 1.0]


@needs_numba
@pytest.mark.parametrize("layout", ["C", "F", "strided"])
def test_compiled_views_write_the_arguments_memory(layout):
    """A C-contiguous argument is viewed without an owner; any other layout is used as it is
    (a pointer to its data would misread it): the same answer either way."""
    base = np.zeros((4, 6))
    a = {"C": base, "F": np.asfortranarray(base), "strided": base[::2, ::2]}[layout]
    expected = a.copy()
    expected[:] = np.arange(a.shape[0])[:, None]
    assert _fill_rows(a) == expected.sum()
    np.testing.assert_array_equal(a, expected)
    view = _unowned_of(a)
    np.testing.assert_array_equal(view, a)
    # C layout: a new array over the same memory, owned by nobody; else a itself
    assert (view is not a and view.base is None) if layout == "C" else view is a
    assert np.shares_memory(view, a)


@needs_numba
def test_sns_refuses_a_work_space_too_small():
    problem = StepProblem([np.eye(2, 4), np.ones((1, 4))], [np.ones(2), np.ones(1)], -1.0, 1.0)
    args = (problem.stacked_jacobian, problem.stacked_velocity, problem.row_starts,
            problem.lower, problem.upper, get_strategy("sns")._fpar, False, np.empty(4),
            np.empty(2))  # fmt: skip
    cold = rotation_store(2, 4)
    assert sns_solve(*args, sns_work(4)[:-1], *cold) == SMALL_WORK
    assert sns_solve(*args, sns_work(4), *cold) == OK


@needs_numba
def test_sns_answers_do_not_depend_on_what_the_work_space_held():
    """The work space comes uninitialised: every entry the kernel reads, it wrote first."""
    rng = np.random.default_rng(7)
    for _ in range(30):
        n = int(rng.integers(3, 9))
        Js = [rng.normal(size=(2, n)), rng.normal(size=(1, n)), np.eye(n)]
        vs = [rng.normal(size=2) * 30, rng.normal(size=1) * 30, rng.normal(size=n) * 30]
        p = StepProblem(Js, vs, -10.0, 10.0)
        for optimal in (False, True):
            answers = []
            for fill in (0.0, np.nan, 1e300, -7.0):
                work = sns_work(n)
                work[:] = fill
                qdot, scales = np.empty(n), np.empty(3)
                status = sns_solve(p.stacked_jacobian, p.stacked_velocity, p.row_starts,
                                   p.lower, p.upper, get_strategy("sns")._fpar, optimal, qdot,
                                   scales, work, *rotation_store(3, n))  # fmt: skip
                assert status == OK
                answers.append(np.concatenate((qdot, scales)))
            for other in answers[1:]:
                np.testing.assert_array_equal(other, answers[0])
