"""The transpose task mapping of the projection strategies (``inverse = "transpose"``).

Closed forms are written here independently of the package: ``N_{1..k-1} = I - A^+ A`` with
``A`` the stacked Jacobians above (numpy's pseudo-inverse), and

    augmented:   qdot = sum_k N_{1..k-1} J_k^T v_k
    successive:  qdot_k = (J_k N_{1..k-1})^T (v_k - J_k sum_{j<k} qdot_j)
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import ROOT

from hqp_compare import StepProblem, Strategy, get_strategy
from hqp_compare.errors import StrategyError
from hqp_compare.kernels.backend import BACKENDS, NUMBA_AVAILABLE
from hqp_compare.scenario import load_scenario
from hqp_compare.strategies.projection import StabilityWarning, task_contributions
from hqp_compare.testing.problem_generators import random_stack

PROJECTION = ("unconstrained", "clip", "uniform", "alpha")
backends = pytest.mark.parametrize(
    "backend", [b for b in BACKENDS if b == "numpy" or NUMBA_AVAILABLE]
)


def null(above: list[np.ndarray], n: int) -> np.ndarray:
    if not above:
        return np.eye(n)
    A = np.vstack(above)
    return np.eye(n) - np.linalg.pinv(A) @ A


def closed_form(Js: list[np.ndarray], vs: list[np.ndarray], projection: str) -> np.ndarray:
    n = Js[0].shape[1]
    total = np.zeros(n)
    for k, (J, v) in enumerate(zip(Js, vs, strict=True)):
        N = null(Js[:k], n)
        if projection == "augmented":
            total = total + N @ J.T @ v
        else:
            total = total + (J @ N).T @ (v - J @ total)
    return total


def problems(seed: int, count: int = 60) -> list[StepProblem]:
    rng = np.random.default_rng(seed)
    return [random_stack(rng, asymmetric=bool(i % 2)) for i in range(count)]


def transpose(name: str, backend: str, projection: str = "augmented", **kw) -> Strategy:
    return get_strategy(name, projection=projection, backend=backend, inverse="transpose", **kw)


@backends
def test_one_task_is_the_transpose_exactly(backend):
    rng = np.random.default_rng(1)
    J, v = rng.normal(size=(3, 7)), rng.normal(size=3)
    for projection in ("augmented", "successive"):
        s = transpose("unconstrained", backend, projection)
        qdot = s.solve(StepProblem([J], [v], -np.inf, np.inf)).qdot
        np.testing.assert_allclose(qdot, J.T @ v, rtol=0, atol=1e-14)


@backends
@pytest.mark.parametrize("projection", ["augmented", "successive"])
def test_unconstrained_matches_the_closed_form(backend, projection):
    for p in problems(2):
        Js, vs = list(p.jacobians), list(p.velocities)
        expected = closed_form(Js, vs, projection)
        qdot = transpose("unconstrained", backend, projection).solve(p).qdot
        np.testing.assert_allclose(qdot, expected, rtol=0, atol=1e-10 * (1 + abs(expected).max()))


@backends
def test_two_tasks_successive_form(backend):
    """qdot = J1^T v1 + (J2 N1)^T (v2 - J2 J1^T v1), written out."""
    rng = np.random.default_rng(3)
    J1, J2 = rng.normal(size=(2, 6)), rng.normal(size=(2, 6))
    v1, v2 = rng.normal(size=2), rng.normal(size=2)
    N1 = np.eye(6) - np.linalg.pinv(J1) @ J1
    expected = J1.T @ v1 + N1 @ J2.T @ (v2 - J2 @ J1.T @ v1)
    p = StepProblem([J1, J2], [v1, v2], -np.inf, np.inf)
    qdot = transpose("unconstrained", backend, "successive").solve(p).qdot
    np.testing.assert_allclose(qdot, expected, atol=1e-13)


@pytest.mark.skipif(not NUMBA_AVAILABLE, reason="numba is not installed")
@pytest.mark.parametrize("projection", ["augmented", "successive"])
@pytest.mark.parametrize("name", PROJECTION)
def test_numba_equals_numpy(name, projection):
    huge = StepProblem([np.full((2, 5), 2.0**40) * np.arange(1, 6), np.eye(5)],
                       [np.array([1.0, -1.0]), np.ones(5)], -1.0, 1.0)  # fmt: skip
    empty = StepProblem([np.ones((1, 4)), np.zeros((0, 4)), np.eye(4)],
                        [np.ones(1), np.zeros(0), np.ones(4)], -1.0, 2.0)  # fmt: skip
    fast, ref = transpose(name, "numba", projection), transpose(name, "numpy", projection)
    for p in [*problems(4, 150), huge, empty]:
        a, b = fast.solve(p), ref.solve(p)
        scale = max(1.0, float(np.abs(b.qdot).max()))
        assert np.abs(a.qdot - b.qdot).max() <= 1e-11 * scale
        assert a.failed == b.failed and (a.scales is None) == (b.scales is None)
        if a.scales is not None and b.scales is not None:  # a round-off contribution (no
            # freedom left) has a scale decided by its sign: compare the others
            C = task_contributions(p, projection, backend="numpy", inverse="transpose")
            real = [float(np.abs(c).max(initial=0.0)) > 1e-9 * scale for c in C]
            keep = real.index(False) if not all(real) else len(real)
            np.testing.assert_allclose(a.scales[:keep], b.scales[:keep], atol=1e-9)


@backends
def test_huge_tasks_are_rescaled_exactly(backend):
    """A task above 2^32 is rescaled by f for the kernels: (f J)^T (f v) / f^2 = J^T v."""
    rng = np.random.default_rng(5)
    J1, J2 = rng.normal(size=(2, 6)) * 2.0**40, rng.normal(size=(1, 6))
    v1, v2 = rng.normal(size=2), rng.normal(size=1)
    p = StepProblem([J1, J2], [v1, v2], -np.inf, np.inf)
    expected = closed_form([J1, J2], [v1, v2], "augmented")
    qdot = transpose("unconstrained", backend).solve(p).qdot
    np.testing.assert_allclose(qdot, expected, rtol=1e-10)


@backends
@pytest.mark.parametrize("projection", ["augmented", "successive"])
@pytest.mark.parametrize("name", ["unconstrained", "alpha"])
def test_lower_levels_leave_the_primary_alone(backend, projection, name):
    """J_1 qdot = a_1 J_1 J_1^T v_1 (a_1 = alpha_1, or 1 without limits): what the levels
    below add lies in the null space of J_1."""
    s = transpose(name, backend, projection)
    for p in problems(6):
        res = s.solve(p)
        J1, v1 = p.jacobians[0], p.velocities[0]
        a1 = 1.0 if res.scales is None else res.scales[0]
        own = a1 * J1 @ J1.T @ v1
        np.testing.assert_allclose(J1 @ res.qdot, own, atol=1e-9 * (1 + abs(own).max()))


@backends
@pytest.mark.parametrize("projection", ["augmented", "successive"])
def test_alpha_scales_and_box(backend, projection):
    s = transpose("alpha", backend, projection)
    for p in problems(7, 100):
        res = s.solve(p)
        assert res.scales is not None and np.all((res.scales >= 0) & (res.scales <= 1))
        assert np.all(res.qdot >= p.lower - 1e-12) and np.all(res.qdot <= p.upper + 1e-12)
        # the primary keeps the transpose command's own direction, J_1 J_1^T v_1
        J1, v1 = p.jacobians[0], p.velocities[0]
        w = J1 @ J1.T @ v1
        achieved = J1 @ res.qdot
        if res.scales[0] > 1e-6:
            cos = achieved @ w / (np.linalg.norm(achieved) * np.linalg.norm(w))
            assert cos > 1 - 1e-9


def paper_like(gain: float, dt: float = 1e-3, **kw) -> StepProblem:
    """One 2-row task with sigma_max(J) = 3 and a posture task below it."""
    J1 = np.array([[3.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    return StepProblem([J1, np.eye(3)], [np.ones(2), np.zeros(3)], -10.0, 10.0, dt=dt,
                       gains=[gain, 1.0], **kw)  # fmt: skip


@backends
def test_stability_bound_warns_once_per_run(backend):
    s = transpose("alpha", backend)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        s.solve(paper_like(200.0, names=["hand", "posture"]))  # 200 * 1e-3 * 9 = 1.8: stable
        assert not caught
        s.solve(paper_like(250.0, names=["hand", "posture"]))  # 2.25: unstable
        s.solve(paper_like(250.0))  # the same run: no second warning
        assert len(caught) == 1 and caught[0].category is StabilityWarning
        text = str(caught[0].message)
        assert "\n" not in text and "'hand'" in text and "sigma_max(J N)^2 < 2" in text
        assert "largest stable gain is 222" in text  # 2 / (1e-3 * 9)
        s.reset()  # a new run warns again
        s.solve(paper_like(250.0))
        assert len(caught) == 2 and "level 1 " in str(caught[1].message)


@backends
def test_stability_needs_gains_and_dt_and_the_transpose(backend):
    unstable = paper_like(1e4)
    no_gains = StepProblem(unstable.jacobians, unstable.velocities, -10.0, 10.0, dt=1e-3)
    no_dt = StepProblem(unstable.jacobians, unstable.velocities, -10.0, 10.0, gains=[1e4, 1.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for p in (no_gains, no_dt):
            transpose("uniform", backend).solve(p)
        get_strategy("uniform", backend=backend).solve(unstable)  # the pseudo-inverse: K T < 2


@backends
def test_the_bound_uses_the_projected_jacobian(backend):
    """Level 2 is checked on sigma_max(J_2 N_1), not on sigma_max(J_2)."""
    J1 = np.array([[1.0, 0.0, 0.0]])
    J2 = np.array([[10.0, 0.0, 0.0], [0.0, 0.5, 0.0]])  # sigma_max(J2) = 10, of J2 N1: 0.5
    p = StepProblem([J1, J2], [np.ones(1), np.ones(2)], -1.0, 1.0, dt=1e-2, gains=[1.0, 100.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # 100 * 1e-2 * 0.25 = 0.25: stable
        transpose("clip", backend).solve(p)


def test_unknown_inverse_is_one_line_naming_the_choices():
    with pytest.raises(StrategyError) as info:
        get_strategy("alpha", inverse="jacobian")
    text = str(info.value)
    assert "\n" not in text and "'pseudoinverse'" in text and "'transpose'" in text
    assert "'jacobian'" in text


@backends
@pytest.mark.parametrize("projection", ["augmented", "successive"])
@pytest.mark.parametrize("name", PROJECTION)
def test_the_default_is_unchanged(backend, projection, name):
    default = get_strategy(name, projection=projection, backend=backend)
    explicit = get_strategy(name, projection=projection, backend=backend,
                            inverse="pseudoinverse")  # fmt: skip
    assert default.params() == explicit.params() and "inverse" not in default.params()
    for p in problems(8, 40):
        a, b = default.solve(p), explicit.solve(p)
        np.testing.assert_array_equal(a.qdot, b.qdot)
        assert (a.scales is None) == (b.scales is None)
        if a.scales is not None:
            np.testing.assert_array_equal(a.scales, b.scales)
    t = transpose(name, backend, projection)
    assert t.params()["inverse"] == "transpose"
    twin = type(t)(**t.params())
    assert twin.params() == t.params()


def test_the_study_scenario_loads():
    scenario = load_scenario(ROOT / "scenarios" / "study-transpose.toml")
    assert scenario.sweep is not None
    keys = {axis.key for axis in scenario.sweep.axes}
    for name in PROJECTION:
        assert f"strategies.{name}.inverse" in keys
