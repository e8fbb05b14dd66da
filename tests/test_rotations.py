"""The kernels' ``log3`` (:mod:`hqp_compare.kernels.rotations`): pinocchio's ``log3`` to the bit on
every branch of its algorithm, the inverse of ``exp3``, its compiled and Python sources the same
bits, and the orientation tasks' errors taking it."""

from __future__ import annotations

import itertools
import warnings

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


def _ties() -> list[np.ndarray]:
    """Half-turns about axes of components in ``{0, +-1, +-2}`` (ties between the diagonal
    entries that pick the axis), exact (``2 u u^T - I``), by ``exp3`` and a few ulps to 1e-4
    short of ``pi``."""
    out = []
    for u in itertools.product([0.0, 1.0, -1.0, 2.0, -2.0], repeat=3):
        if not any(u):
            continue
        u = np.array(u) / np.linalg.norm(u)
        out += [2.0 * np.outer(u, u) - np.eye(3), np.ascontiguousarray(pin.exp3(u * np.pi))]
        out += [np.ascontiguousarray(pin.exp3(u * (np.pi - e))) for e in (1e-15, 1e-8, 1e-4)]
    return out


def _threshold_scans(seed: int) -> list[np.ndarray]:
    """Rotations whose trace steps by about one ulp across each of the algorithm's two
    thresholds, ``tr = 3 - eps^(1/3)`` (``acos`` or its expansion) and ``(tr - 1) / 2 = -1 +
    eps^(1/3)`` (the antisymmetric or the symmetric part): about ``z`` and a random axis."""
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    out = []
    for a in (np.array([0.0, 0.0, 1.0]), axis / np.linalg.norm(axis)):
        for cos in (1.0 - PRECISION / 2.0, -1.0 + PRECISION):
            theta = np.arccos(cos)
            step = np.spacing(3.0) / (2.0 * np.sin(theta))  # d tr = -2 sin(theta) d theta
            out += [np.ascontiguousarray(pin.exp3(a * (theta + k * step)))
                    for k in range(-60, 61)]  # fmt: skip
    return out


def _odd_matrices(seed: int, count: int) -> list[np.ndarray]:
    """Matrices that are no rotations: entries from a few values (ties, signed zeros, 1e-300),
    Gaussian ones over 16 decades of scale, rotations scaled so far that their squares
    underflow or overflow (their normalised columns then far from orthonormal: the series
    branch with a large antisymmetric part), a zero column, a NaN or an infinity in one
    entry."""
    rng = np.random.default_rng(seed)
    values = [0.0, -0.0, 1.0, -1.0, 0.5, -0.5, 2**-0.5, -(2**-0.5), 1e-300, -1e-300]
    out = [rng.choice(values, size=(3, 3)) for _ in range(count)]
    out += [rng.normal(size=(3, 3)) * 10 ** rng.uniform(-8, 8) for _ in range(count)]
    for scale in (1e-170, 1e-162, 1e-160, 1e-155, 1e155, 1e160, 1e200, 1e300):
        for _ in range(count // 10):
            w = rng.normal(size=3)
            w *= 10 ** rng.uniform(-4, 0.4) / np.linalg.norm(w)
            out.append(np.ascontiguousarray(pin.exp3(w)) * scale)
    R = np.ascontiguousarray(pin.exp3(np.array([0.4, -1.1, 0.7])))
    out += [R * 1e300, R * 1e-300, np.zeros((3, 3))]
    for bad in (np.nan, np.inf, -np.inf, 0.0):
        for r, c in ((0, 0), (1, 2), (2, 1)):
            P = R.copy()
            P[r, c] = bad
            out.append(P)
    Z = R.copy()
    Z[:, 1] = 0.0
    return out + [Z]


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """The same bits, a NaN of either sign counting as any NaN."""
    nan = np.isnan(a)
    return bool((nan == np.isnan(b)).all()) and a[~nan].tobytes() == b[~nan].tobytes()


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
    the pinned ``pin`` 4: no fused multiply-adds) and the same ``libm``: the same bits on every
    branch, across its thresholds ulp by ulp, at ties of the half-turn's axis and on matrices
    that are no rotations; NaN where pinocchio gives NaN (of either sign)."""
    out = np.empty(3)
    branches: dict[str, int] = {}
    rotations = _rotations(0, 1200) + _ties() + _threshold_scans(1)
    for P in rotations + _odd_matrices(2, 3000):
        with np.errstate(all="ignore"):
            expected = pin.log3(P)
        log3.compiled(P, out)
        assert _same(out, expected), (P.tolist(), out - expected)
    for P in rotations:
        branches[_branch(P)] = branches.get(_branch(P), 0) + 1
    assert set(branches) == {"acos", "near identity", "series", "half-turn axis x",
                             "half-turn axis y", "half-turn axis z"}, branches  # fmt: skip
    scans = _threshold_scans(1)
    traces = np.array([np.trace(P) for P in scans])
    assert ((traces > 3.0 - PRECISION).any() and (traces <= 3.0 - PRECISION).any()
            and ((traces - 1.0) / 2.0 < -1.0 + PRECISION).any())  # fmt: skip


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
    does the same IEEE operations as its compilation, and raises nowhere: where C gives NaN or
    an infinity (a zero column, a NaN entry, the root of a negative), so does it."""
    compiled, python = np.empty(3), np.empty(3)
    inputs = _rotations(3, 300) + _ties() + _threshold_scans(4) + _odd_matrices(5, 300)
    for P in inputs:
        log3.compiled(P, compiled)
        with np.errstate(all="ignore"):
            log3.py_func(P, python)
        assert _same(compiled, python), P.tolist()


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_the_tasks_take_it_on_either_backend(backend):
    """:func:`~hqp_compare.tasks.frame.log3_into` (the orientation tasks' error) writes the
    kernel's answer into the array it is given, on either backend, silently for a degenerate
    matrix (NaN, as pinocchio's, with numpy set to raise and warnings made errors)."""
    R = pin.exp3(np.array([0.3, -1.2, 2.0]))
    target = np.full(5, 7.0)
    with use_backend(backend):
        view = target[1:4]
        assert log3_into(R, view) is view
        with np.errstate(all="raise"), warnings.catch_warnings():
            warnings.simplefilter("error")
            degenerate = log3_into(np.zeros((3, 3)), np.empty(3))
    assert target[0] == target[4] == 7.0
    assert target[1:4].tobytes() == pin.log3(R).tobytes()
    assert np.isnan(degenerate).all()
