import numpy as np
import pytest

from hqp_compare import ProblemError, StepProblem


def ok(**over):
    args = dict(jacobians=[np.ones((2, 3))], velocities=[np.zeros(2)], lower=-1.0, upper=1.0)
    args.update(over)
    return StepProblem(**args)


def test_valid_problem_broadcasts_scalar_bounds():
    p = ok()
    assert p.n == 3 and p.num_tasks == 1
    np.testing.assert_array_equal(p.lower, -np.ones(3))
    np.testing.assert_array_equal(p.upper, np.ones(3))


@pytest.mark.parametrize(
    "over, message",
    [
        ({"jacobians": []}, "at least one task"),
        ({"velocities": []}, "one desired velocity per task"),
        ({"velocities": [np.zeros(3)]}, r"expected shape \(2,\)"),
        ({"jacobians": [np.ones((2, 3)), np.ones((1, 4))], "velocities": [np.zeros(2), [0.0]]},
         "same joints"),
        ({"jacobians": [np.ones(3)]}, "must be 2-D"),
        ({"velocities": [np.array([np.nan, 0.0])]}, "NaN"),
        ({"jacobians": [np.full((2, 3), np.inf)]}, "NaN or infinite"),
        ({"lower": [1.0, 0.0, 0.0], "upper": [0.0, 1.0, 1.0]}, r"lower > upper for joints \[0\]"),
        ({"lower": np.zeros(4)}, r"expected \(3,\)"),
        ({"velocities": [["a", "b"]]}, "numeric"),
        ({"dt": -1.0}, "dt must be a positive"),
        ({"q": np.zeros(2)}, "q has shape"),
    ],
)  # fmt: skip
def test_invalid_problems_raise_clear_errors(over, message):
    with pytest.raises(ProblemError, match=message):
        ok(**over)
