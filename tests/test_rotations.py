"""The kernels' ``log3`` (:mod:`hqp_compare.kernels.rotations`): pinocchio's ``log3`` to the bit on
every branch of its algorithm, the inverse of ``exp3``, its compiled and Python sources the same
bits, and the orientation tasks' errors taking it."""

from __future__ import annotations

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from hqp_compare.kernels.backend import use_backend  # noqa: E402
from hqp_compare.kernels.rotations import PRECISION, log3  # noqa: E402
from hqp_compare.tasks.frame import log3_into  # noqa: E402


def _rotations(seed: int, count: int) -> list[np.ndarray]:
    """Rotations of angles over ``[0, pi]`` and crowded near 0 and near ``pi`` (the series and
    the symmetric-part branches), as exact ``exp3`` values, as BLAS products ``A R A^T`` (the
    round-off the tasks' ``R_des R^T`` carries) and perturbed off orthogonality by up to 1e-9;
    and the half-turns about each axis, whose largest diagonal entry picks the axis."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(count):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = [rng.uniform(0.0, np.pi), 10 ** rng.uniform(-12, -1), rng.uniform(0.0, 1e-5),
                 np.pi - 10 ** rng.uniform(-12, -1), np.pi - rng.uniform(0.0, 1e-2),
                 np.pi][k % 6]  # fmt: skip
        R = pin.exp3(axis * angle)
        A = pin.exp3(rng.normal(size=3))
        noise = rng.normal(size=(3, 3)) * 10 ** rng.uniform(-16, -9)
        out += [np.ascontiguousarray(R), A.dot(R).dot(A.T), R + noise]
    out += [np.diag(d) for d in ([1.0, 1, 1], [1.0, -1, -1], [-1.0, 1, -1], [-1.0, -1, 1])]
    return out


def _branch(P: np.ndarray) -> str:
    """The branch of pinocchio's algorithm that ``P`` takes (from its trace, near enough for
    counting)."""
    tr = np.trace(P)
    if (tr - 1.0) / 2.0 < -1.0 + PRECISION:
        return "half-turn axis " + "xyz"[int(np.argmax(np.diag(P)))]
    if tr > 3.0 - PRECISION:
        return "series" if np.sqrt(max(3.0 - tr, 0.0)) < PRECISION else "near identity"
    return "acos"


def test_log3_gives_pinocchios_bits_on_every_branch():
    """The same operations in the order pinocchio's compiled build does them (its wheels of
    the pinned ``pin`` 4: no fused multiply-adds) and the same ``libm``: the same bits, on
    every branch; NaN where pinocchio gives NaN (of either sign)."""
    out = np.empty(3)
    branches: dict[str, int] = {}
    for P in _rotations(0, 1200):
        expected = pin.log3(P)
        log3.compiled(P, out)
        assert out.tobytes() == expected.tobytes(), (P.tolist(), out - expected)
        branches[_branch(P)] = branches.get(_branch(P), 0) + 1
    assert set(branches) == {"acos", "near identity", "series", "half-turn axis x",
                             "half-turn axis y", "half-turn axis z"}, branches  # fmt: skip
    for P in (np.zeros((3, 3)), np.full((3, 3), np.nan), np.diag([np.inf, 1.0, 1.0])):
        log3.compiled(P, out)
        assert np.isnan(out).all() and np.isnan(pin.log3(P)).all()


def test_log3_inverts_exp3():
    """``log3(exp3(w)) = w`` for ``|w| < pi`` (the closed form, without pinocchio's log3), to
    the round-off of ``acos`` there, about ``eps / sin |w|``."""
    rng = np.random.default_rng(1)
    out = np.empty(3)
    for _ in range(500):
        axis = rng.normal(size=3)
        angle = rng.uniform(0.0, np.pi - 1e-3)
        w = axis / np.linalg.norm(axis) * angle
        log3.compiled(pin.exp3(w), out)
        np.testing.assert_allclose(out, w, rtol=0, atol=1e-13 / max(np.sin(angle), 1e-3))


def test_compiled_and_python_sources_give_the_same_bits():
    """The kernel's Python source (the numpy backend's) calls the same ``libm`` functions and
    does the same IEEE operations as its compilation."""
    compiled, python = np.empty(3), np.empty(3)
    for P in _rotations(2, 300):
        log3.compiled(P, compiled)
        log3.py_func(P, python)
        assert compiled.tobytes() == python.tobytes()


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_the_tasks_take_it_on_either_backend(backend):
    """:func:`~hqp_compare.tasks.frame.log3_into` (the orientation tasks' error) writes the
    kernel's answer into the array it is given, on either backend."""
    R = pin.exp3(np.array([0.3, -1.2, 2.0]))
    target = np.full(5, 7.0)
    with use_backend(backend):
        assert log3_into(R, target[1:4]) is not None
    assert target[0] == target[4] == 7.0
    assert target[1:4].tobytes() == pin.log3(R).tobytes()
