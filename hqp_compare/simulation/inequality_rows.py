"""The inequality rows of a run: which stacked task rows are equalities, which inequalities.

The run's history keeps every task's rows in task order (:class:`~hqp_compare.simulation.clik.
_Layout`): an equality task's error, velocity ``v`` and ``J qdot``; an inequality task's
violation ``clip(s, s_lo, s_hi) - s``, the least velocity its velocity-damper rows demand,
``clip(0, lo, hi)`` (0 while they are slack), and ``C qdot``. A step's
:class:`~hqp_compare.problem.StepProblem` takes the equality rows of each level as its stacked
task rows and the inequality rows ``lo <= C qdot <= hi`` as its inequality rows.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..problem import StepProblem
from ..tasks.base import Task


def _starts(sizes: Sequence[int]) -> np.ndarray:
    out = np.zeros(len(sizes) + 1, dtype=np.int64)
    np.cumsum(sizes, out=out[1:])
    return out


class InequalityRows:
    """The split of a run's ``M`` stacked rows (``starts``: each task's, ``(p + 1,)``) into
    equality and inequality rows, level by level (``levels``: the tasks of each level).

    Attributes
    ----------
    bounds
        ``(2, M)``: ``lo``, ``hi`` of each inequality row at the current step (filled by the
        step's task evaluation; unused on equality rows).
    task_starts
        Each task's rows in the equality stack (an inequality task has none), ``(p + 1,)``.
    """

    def __init__(self, tasks: Sequence[Task], starts: np.ndarray,
                 levels: Sequence[Sequence[int]]) -> None:  # fmt: skip
        rows = [np.arange(starts[k], starts[k + 1]) for k in range(len(tasks))]
        empty = np.zeros(0, dtype=np.int64)
        order = [k for ks in levels for k in ks]
        self.equality = np.concatenate([rows[k] for k in order if not tasks[k].inequality]
                                       + [empty]).astype(np.int64)  # fmt: skip
        self.inequality = np.concatenate([rows[k] for k in order if tasks[k].inequality]
                                         + [empty]).astype(np.int64)  # fmt: skip
        self.task_starts = _starts([0 if t.inequality else t.dim for t in tasks])
        first = [ks[0] for ks in levels]
        self.level_starts = self.task_starts[[*first, len(tasks)]]
        self.inequality_starts = _starts(
            [sum(tasks[k].dim for k in ks if tasks[k].inequality) for ks in levels])
        self.bounds = np.zeros((2, int(starts[-1])))

    @classmethod
    def of(cls, tasks: Sequence[Task], starts: np.ndarray,
           levels: Sequence[Sequence[int]]) -> InequalityRows | None:  # fmt: skip
        """The split, or None when no task is an inequality (the run's rows are then the
        problem's rows as they are)."""
        return cls(tasks, starts, levels) if any(t.inequality for t in tasks) else None

    def problem(self, J: np.ndarray, v: np.ndarray, e: np.ndarray, lower: np.ndarray,
                upper: np.ndarray, q: np.ndarray, dt: float, gains: tuple[float, ...] | None,
                names: tuple[str, ...]) -> StepProblem:  # fmt: skip
        """The step's problem from the run's stacked rows ``J`` (``(M, n)``), ``v``, ``e``
        (``(M,)``) and :attr:`bounds`."""
        eq, iq = self.equality, self.inequality
        return StepProblem._from_stacked(
            np.ascontiguousarray(J[eq]), v[eq], self.level_starts, lower, upper, q, dt, e[eq],
            gains, names, np.ascontiguousarray(J[iq]), self.bounds[0, iq], self.bounds[1, iq],
            self.inequality_starts,
        )  # fmt: skip
