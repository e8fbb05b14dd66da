"""``clip``: the paper's eq. (6) saturated joint by joint (paper Figs. 3-4)."""

from __future__ import annotations

import numpy as np

from ..kernels.projection import CLIP
from ..problem import StepProblem, StepResult
from .projection import ProjectionStrategy, summed
from .registry import register_strategy


@register_strategy
class Clip(ProjectionStrategy):
    """``qdot = clamp(sum_k qdot_k, lower, upper)`` componentwise."""

    name = "clip"
    description = "eq. 6 clamped joint by joint: naive saturation, breaks priorities"
    combine_code = CLIP

    def combine(self, contributions: list[np.ndarray], problem: StepProblem) -> StepResult:
        u = summed(contributions, problem.n)
        return StepResult(qdot=np.clip(u, problem.lower, problem.upper))
