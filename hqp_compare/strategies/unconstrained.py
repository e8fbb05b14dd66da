"""``unconstrained``: the paper's eq. (6), ignoring the joint-velocity limits."""

from __future__ import annotations

import numpy as np

from ..kernels.projection import UNCONSTRAINED
from ..problem import StepProblem, StepResult
from .projection import ProjectionStrategy, summed
from .registry import register_strategy


@register_strategy
class Unconstrained(ProjectionStrategy):
    """``qdot = sum_k qdot_k`` (paper eq. 6): the reference run without limits."""

    name = "unconstrained"
    description = "task-priority IK without limits (paper eq. 6); ignores the bounds"
    strict_priority = True
    respects_bounds = False
    combine_code = UNCONSTRAINED

    def combine(self, contributions: list[np.ndarray], problem: StepProblem) -> StepResult:
        return StepResult(qdot=summed(contributions, problem.n))
