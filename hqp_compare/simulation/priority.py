"""Was a priority kept? The counterfactual check of one step.

The paper's own sense of a broken priority is that "lower priority tasks may end up disturbing
higher ones". At step ``i`` with ``L`` priority levels the strategy's command ``qdot`` answers
the whole stack. For each ``k < L`` a twin instance of the strategy (its own warm starts, never
shared with the run's) answers the same step with the levels below ``k`` removed, ``qdot^(k)``.
Levels ``1..k`` are *disturbed* at step ``i`` when, for some task ``j`` of those levels,

    || J_j (qdot - qdot^(k)) ||  >  PRIORITY_TOL (||v_j|| + ||J_j||_F ||qdot||) + PRIORITY_ATOL

i.e. what the lower levels were given changed what a higher one achieves; an inequality row
``lo <= C_j qdot <= hi`` of those levels is disturbed when ``qdot`` violates it by more than
``qdot^(k)`` does (beyond the same tolerance; moving within its bounds disturbs nothing).
The scale is the request plus a bound on what the command can make of the task's rows:
round-off in ``J_j qdot`` grows with ``||J_j|| ||qdot||``, which lower levels moving fast make
large next to a small ``||v_j||`` (a task near its target). A strictly
prioritized strategy is never disturbed; the lowest level has nothing below it. The check costs
``L - 1`` extra solves per step (they are not part of the step time).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence

import numpy as np

from ..problem import StepProblem
from ..strategies.base import Strategy
from ..strategies.registry import get_strategy

#: Relative tolerance of the disturbance test, against ``||v_j|| + ||J_j||_F ||qdot||``: far
#: above the exact strategies' round-off and QP tolerances (about 1e-9 relative), far below a
#: weighted QP's leak (its weights 1e4 : 1e2 leak about 1e-2).
PRIORITY_TOL = 1e-6
#: Absolute floor of the disturbance test [task units / s].
PRIORITY_ATOL = 1e-9


def twin_of(strategy: Strategy) -> Strategy:
    """A fresh instance like ``strategy``: rebuilt from the registry with its recorded
    ``params()`` when that gives its class (solver objects cannot be copied), else a deep copy
    of it (a plugin registered nowhere)."""
    try:
        twin = get_strategy(strategy.name, **strategy.params())
    except Exception:
        twin = None
    if type(twin) is not type(strategy):
        twin = copy.deepcopy(strategy)
    return twin


def _more_violated(C: np.ndarray, lo: np.ndarray, hi: np.ndarray, qdot: np.ndarray,
                   answer: np.ndarray) -> bool:
    """Whether ``qdot`` violates some inequality row ``lo <= C qdot <= hi`` (``(r, n)``, ``(r,)``)
    by more than ``answer`` does, beyond the disturbance test's tolerance on the row's scale
    ``|finite side| + ||C_j|| ||qdot||``: what the lower levels were given pushed a higher
    inequality out of its bounds (a change within them disturbs nothing)."""

    def violation(x: np.ndarray) -> np.ndarray:
        c = C @ x
        return np.maximum(np.maximum(lo - c, c - hi), 0.0)

    side = np.where(np.isfinite(lo), np.abs(lo), 0.0) + np.where(np.isfinite(hi), np.abs(hi), 0.0)
    scale = side + np.linalg.norm(C, axis=1) * np.linalg.norm(qdot)
    excess = violation(qdot) - violation(answer)
    return bool(np.any(excess > PRIORITY_TOL * scale + PRIORITY_ATOL))


class PriorityCheck:
    """Counterfactual solves of one run: ``L - 1`` twins of the strategy, one per truncated stack.

    ``twin()`` makes a fresh instance of the run's strategy (the runner builds it from the
    strategy's spec, as it built the run's own); ``task_starts`` are the stacked rows of each
    task (``(p + 1,)``), ``level_tasks`` the tasks of each level.
    """

    def __init__(self, twin: Callable[[], Strategy], task_starts: np.ndarray,
                 level_tasks: Sequence[Sequence[int]]) -> None:  # fmt: skip
        levels = len(level_tasks)
        self.twins = [twin() for _ in range(levels - 1)]
        for strategy in self.twins:
            strategy.reset()
        self.task_starts = task_starts
        first = [ks[0] for ks in level_tasks]
        #: stacked rows and task count of levels ``1..k`` (``k = 1..L-1``)
        self.cuts = [(int(task_starts[f]), f) for f in first[1:]]
        self.level_starts = task_starts[[*first, len(task_starts) - 1]]

    @property
    def levels(self) -> int:
        return len(self.twins) + 1

    def disturbed(self, problem: StepProblem, qdot: np.ndarray, out: np.ndarray) -> bool:
        """Fill ``out`` (``(L,)`` booleans) with the levels disturbed at this step; False (and
        ``out`` all False) when a twin raised or gave no finite command, so the step is not
        checked."""
        out[:] = False
        J, v = problem.stacked_jacobian, problem.stacked_velocity
        error = problem._stacked_error
        gains, names = problem.gains, problem.names
        starts = self.task_starts
        ineq = problem.has_inequalities
        C, c_lo, c_hi = (problem.stacked_inequality, problem.inequality_lower,
                         problem.inequality_upper)  # fmt: skip
        c_starts = problem.inequality_starts
        for k, (strategy, (rows, tasks)) in enumerate(zip(self.twins, self.cuts, strict=True)):
            r = int(c_starts[k + 1])  # inequality rows of levels 1..k
            truncated = (C[:r], c_lo[:r], c_hi[:r], c_starts[: k + 2]) if ineq and r else ()
            sub = StepProblem._from_stacked(
                J[:rows], v[:rows], self.level_starts[: k + 2], problem.lower, problem.upper,
                problem.q, problem.dt, None if error is None else error[:rows],
                None if gains is None else gains[: k + 1],
                None if names is None else names[: k + 1], *truncated,
            )  # fmt: skip
            try:
                answer = np.asarray(strategy.solve(sub).qdot, dtype=float)
            except Exception:  # a strategy's fault on a smaller stack: this step is unchecked
                out[:] = False
                return False
            if answer.shape != qdot.shape or not np.all(np.isfinite(answer)):
                out[:] = False
                return False
            gap = J[:rows] @ (qdot - answer)
            speed = np.linalg.norm(qdot)
            for j in range(tasks):
                a, b = int(starts[j]), int(starts[j + 1])
                scale = np.linalg.norm(v[a:b]) + np.linalg.norm(J[a:b]) * speed
                if np.linalg.norm(gap[a:b]) > PRIORITY_TOL * scale + PRIORITY_ATOL:
                    out[k] = True
                    break
            if truncated and not out[k]:
                out[k] = _more_violated(C[:r], c_lo[:r], c_hi[:r], qdot, answer)
        return True
