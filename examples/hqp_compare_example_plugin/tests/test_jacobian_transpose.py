"""The plugin's own tests: hqp_compare's contract suite, plus what is specific to it."""

import numpy as np
import pytest
from hqp_compare_example_plugin import JacobianTranspose

from hqp_compare import StepProblem
from hqp_compare.testing import check_strategy, contract_cases


@pytest.mark.parametrize("case", contract_cases(), ids=str)
def test_contract(case):
    case.run(JacobianTranspose)


def test_contract_with_parameters():
    report = check_strategy(JacobianTranspose, ratio=1.0, gain=0.5, budget=5)
    assert report.ok and "priority" in report.skipped  # strict_priority = False


def test_one_step_reduces_the_task_error():
    problem = StepProblem([np.diag([2.0, 1.0])], [np.array([1.0, 1.0])], -10.0, 10.0)
    qdot = JacobianTranspose().solve(problem).qdot
    residual = np.linalg.norm(problem.jacobians[0] @ qdot - problem.velocities[0])
    # a line search along J^T v does not invert J, but it reduces the error
    assert residual < np.linalg.norm(problem.velocities[0])


def test_command_is_scaled_into_the_box_keeping_its_direction():
    problem = StepProblem([np.eye(2)], [np.array([30.0, 10.0])], -1.0, 1.0)
    qdot = JacobianTranspose().solve(problem).qdot
    np.testing.assert_allclose(qdot, [1.0, 1.0 / 3.0])


def test_invalid_parameters_are_rejected():
    with pytest.raises(ValueError, match="ratio"):
        JacobianTranspose(ratio=0.0)
    with pytest.raises(ValueError, match="gain"):
        JacobianTranspose(gain=2.0)
