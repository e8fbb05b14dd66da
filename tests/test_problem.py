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


def mixed(**over):
    """Two levels on three joints: level 0 equality rows and one inequality row, level 1 only
    two inequality rows (no equality row)."""
    args = dict(
        jacobians=[np.ones((2, 3)), np.zeros((0, 3))],
        velocities=[np.zeros(2), np.zeros(0)],
        lower=-1.0,
        upper=1.0,
        inequalities=[
            (np.array([[1.0, 0.0, 0.0]]), -0.5, np.inf),
            (np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), [-np.inf, -1.0], [0.2, 1.0]),
        ],
    )
    args.update(over)
    return StepProblem(**args)


def test_inequalities_are_stacked_and_viewed_per_level():
    p = mixed()
    assert p.has_inequalities
    assert p.stacked_inequality.shape == (3, 3) and p.stacked_inequality.flags.c_contiguous
    assert p.stacked_inequality.dtype == np.float64
    np.testing.assert_array_equal(p.inequality_starts, [0, 1, 3])
    assert p.inequality_starts.dtype == np.int64
    np.testing.assert_array_equal(p.inequality_lower, [-0.5, -np.inf, -1.0])
    np.testing.assert_array_equal(p.inequality_upper, [np.inf, 0.2, 1.0])
    (C0, lo0, hi0), (C1, lo1, hi1) = p.inequalities
    np.testing.assert_array_equal(C0, [[1.0, 0.0, 0.0]])
    np.testing.assert_array_equal(C1, [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_array_equal(hi1, [0.2, 1.0])
    assert np.shares_memory(C1, p.stacked_inequality)
    assert "inequality rows=[1, 2]" in repr(p)


def test_a_level_without_inequality_has_empty_views():
    p = mixed(inequalities=[None, (np.array([[0.0, 1.0, 0.0]]), 0.0, 1.0)])
    (C0, lo0, hi0), (C1, _, _) = p.inequalities
    assert C0.shape == (0, 3) and lo0.shape == (0,) and hi0.shape == (0,)
    assert C1.shape == (1, 3)
    np.testing.assert_array_equal(p.inequality_starts, [0, 0, 1])


@pytest.mark.parametrize("inequalities", [None, [None, None], [None, (np.zeros((0, 3)), 0, 1)]])
def test_no_inequality_row_means_none_stored(inequalities):
    p = mixed(inequalities=inequalities)
    assert not p.has_inequalities
    assert p.stacked_inequality.shape == (0, 3)
    assert p.inequality_lower.shape == (0,) and p.inequality_upper.shape == (0,)
    np.testing.assert_array_equal(p.inequality_starts, [0, 0, 0])
    assert [C.shape for C, _, _ in p.inequalities] == [(0, 3), (0, 3)]
    assert repr(p) == "StepProblem(n=3, task rows=[2, 0])"


def test_from_stacked_carries_inequalities_or_none():
    p = mixed()
    q = StepProblem._from_stacked(
        p.stacked_jacobian, p.stacked_velocity, p.row_starts, p.lower, p.upper, None, None,
        None, None, None, p.stacked_inequality, p.inequality_lower, p.inequality_upper,
        p.inequality_starts,
    )  # fmt: skip
    assert q.has_inequalities and q.stacked_inequality is p.stacked_inequality
    plain = StepProblem._from_stacked(
        p.stacked_jacobian, p.stacked_velocity, p.row_starts, p.lower, p.upper
    )
    assert not plain.has_inequalities


C1 = np.array([[1.0, 0.0, 0.0]])


@pytest.mark.parametrize(
    "inequalities, message",
    [
        ([None], r"1 entries for 2 levels"),
        ([C1, None], r"inequalities\[0\] must be None or a tuple"),
        ([None, (np.ones((1, 4)), 0, 1)], r"inequalities\[1\] C has 4 columns"),
        ([None, (np.ones(3), 0, 1)], r"inequalities\[1\] C must be 2-D"),
        ([(C1, [0.0, 0.0], 1.0), None], r"inequalities\[0\] lower has shape \(2,\)"),
        ([(C1, np.nan, 1.0), None], r"inequalities\[0\] lower contains NaN"),
        ([(C1, 0.0, np.nan), None], r"inequalities\[0\] upper contains NaN"),
        ([(np.full((1, 3), np.inf), 0.0, 1.0), None], r"inequalities\[0\] C contains NaN or inf"),
        ([(C1, -np.inf, np.inf), None], r"inequalities\[0\] rows \[0\] have no finite side"),
        ([(C1, np.inf, np.inf), None], r"no finite side"),
        ([(C1, 1.0, 0.0), None], r"inequalities\[0\] has lower > upper in rows \[0\]"),
        ([(C1, "a", 1.0), None], r"inequalities\[0\] lower must be numeric"),
    ],
)  # fmt: skip
def test_invalid_inequalities_raise_one_line_errors(inequalities, message):
    with pytest.raises(ProblemError, match=message) as info:
        mixed(inequalities=inequalities)
    assert "\n" not in str(info.value)
