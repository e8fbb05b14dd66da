"""``uniform``: infinity-norm uniform scaling of eq. (6) (paper, Conclusions)."""

from __future__ import annotations

import numpy as np

from ..kernels.projection import UNIFORM
from ..linalg import max_feasible_scale
from ..problem import StepProblem, StepResult
from .projection import ProjectionStrategy, clip_fallback, summed
from .registry import register_strategy


@register_strategy
class Uniform(ProjectionStrategy):
    """``qdot = c u`` with ``u = sum_k qdot_k`` and ``c`` the largest in ``(0, 1]`` inside the box.

    ``scales`` holds ``c`` for every task: all tasks, the primary too, are slowed alike.
    """

    name = "uniform"
    description = "eq. 6 scaled as a whole into the box: keeps direction, slows every task"
    strict_priority = False  # a lower task's demand slows the primary too
    combine_code = UNIFORM

    def combine(self, contributions: list[np.ndarray], problem: StepProblem) -> StepResult:
        u = summed(contributions, problem.n)
        c = max_feasible_scale(u, problem.lower, problem.upper)
        return clip_fallback(c * u, problem, np.full(problem.num_tasks, c))
