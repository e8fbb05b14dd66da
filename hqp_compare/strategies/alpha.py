"""``alpha``: the per-priority scaling of Antonelli, Indiveri and Chiaverini (eqs. 9-15)."""

from __future__ import annotations

import numpy as np

from ..kernels.projection import ALPHA
from ..linalg import max_feasible_scale
from ..problem import StepProblem, StepResult
from .projection import ProjectionStrategy, clip_fallback, roundoff_slack
from .registry import register_strategy


@register_strategy
class Alpha(ProjectionStrategy):
    """Scale each priority's contribution into what the higher ones left of the box.

    With ``lo_1 = lower``, ``hi_1 = upper``, for k = 1..p::

        alpha_k = max {beta in (0, 1] : lo_k <= beta qdot_k <= hi_k}   (0 if empty)
        lo_{k+1} = lo_k - alpha_k qdot_k ;  hi_{k+1} = hi_k - alpha_k qdot_k
        qdot = sum_k alpha_k qdot_k

    ``scales`` holds ``alpha_k`` (paper Fig. 6). As every ``qdot_k`` with ``k > 1`` lies in the
    null space of ``J_1``, ``J_1 qdot = alpha_1 v_1``.
    """

    name = "alpha"
    description = "the paper's per-priority scaling alpha_k (eqs. 9-15)"
    strict_priority = True
    combine_code = ALPHA

    def combine(self, contributions: list[np.ndarray], problem: StepProblem) -> StepResult:
        # each level's room widened by round-off: a joint a higher task left exactly at its
        # bound (lo or hi ~ +-1e-16) must not block a lower task whose contribution there is
        # round-off too (the same arithmetic in the compiled kernel)
        slack = roundoff_slack(problem)
        lo, hi = problem.lower, problem.upper  # the room the tasks above left
        qdot = np.zeros(problem.n)
        scales = np.zeros(problem.num_tasks)
        for k, qk in enumerate(contributions):
            a = max_feasible_scale(qk, lo - slack, hi + slack)
            scales[k] = a
            qdot += a * qk
            lo = lo - a * qk
            hi = hi - a * qk
        return clip_fallback(qdot, problem, scales)
