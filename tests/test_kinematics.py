import numpy as np
import pytest

from hqp_compare.robots import PlanarArm
from hqp_compare.tasks import make_task


def finite_difference(f, q, h=1e-6):
    return np.array([(f(q + h * e) - f(q - h * e)) / (2 * h) for e in np.eye(q.size)]).T


@pytest.mark.parametrize("n", [2, 6, 11])
def test_task_jacobians_match_finite_differences(rng, n):
    arm = PlanarArm(rng.uniform(0.3, 1.5, n))
    tasks = [
        make_task(arm, "position", name="ee", target=[0, 0], gain=1),
        make_task(arm, "position", name="mid", link=max(1, n // 2), target=[0, 0], gain=1),
        make_task(arm, "orientation", name="phi", target=0.0, gain=1),
        make_task(arm, "orientation", name="phi2", link=1, target=0.0, gain=1),
        make_task(arm, "posture", name="post", target=np.zeros(n), gain=1),
    ]
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, n)
        for task in tasks:
            J = task.jacobian(arm.configuration(q))
            assert J.shape == (task.dim, n)
            value = lambda x, task=task: task.value(arm.configuration(x))  # noqa: E731
            np.testing.assert_allclose(J, finite_difference(value, q), atol=1e-7)


def test_forward_kinematics_closed_form():
    arm = PlanarArm([1.0, 2.0])
    np.testing.assert_allclose(arm.point(np.array([np.pi / 2, -np.pi / 2]), 2), [2.0, 1.0])
    np.testing.assert_allclose(arm.point(np.array([np.pi / 2, -np.pi / 2]), 1), [0.0, 1.0],
                               atol=1e-15)  # fmt: skip


def test_singularity_detection():
    arm = PlanarArm([1.0] * 6)
    assert arm.is_singular(np.zeros(6))  # all links aligned
    assert not arm.is_singular(np.array([np.pi / 2] + [-0.4] * 5))


def test_orientation_error_is_wrapped():
    arm = PlanarArm([1.0, 1.0])
    task = make_task(arm, "orientation", name="phi", target=np.pi - 0.1, gain=1)
    np.testing.assert_allclose(
        task.error(arm.configuration(np.array([-np.pi + 0.1, 0.0])), 0.0), [-0.2]
    )


@pytest.mark.parametrize(
    "kind, params, message",
    [
        ("position", {"target": [1.0]}, "2 values"),
        ("position", {"target": [1.0, 1.0], "link": 7}, "link must be in 1..6"),
        ("orientation", {"target": 0.0, "gain": -1.0}, "gain must be > 0"),
        ("wrist", {"target": 0.0}, "unknown task kind 'wrist'"),
    ],
)
def test_bad_tasks_raise(kind, params, message):
    arm = PlanarArm([1.0] * 6)
    with pytest.raises(ValueError, match=message):
        make_task(arm, kind, **{"name": "t", "gain": 1.0, **params})


def test_bad_arms_raise():
    with pytest.raises(ValueError, match="> 0"):
        PlanarArm([1.0, -1.0])
    with pytest.raises(ValueError, match="non-empty"):
        PlanarArm([])
