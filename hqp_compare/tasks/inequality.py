"""The inequality-task interface: keep ``s(q)`` within ``[s_lo, s_hi]`` row by row.

An inequality task has ``dim`` rows ``s(q)`` (task units) with constant bounds ``s_lo <= s(q) <=
s_hi`` (``-inf``/``+inf`` leave a side open) and the Jacobian ``C = ds/dq`` along ``q (+) v dt``
(``(dim, nv)``). A step asks the velocity-damper rows (Faverjon and Tournassoud 1987; Kanoun et
al. 2011)::

    gain (s_lo - s) <= C qdot <= gain (s_hi - s)        (task units / s)

so a row far inside its bounds is free, a row approaching a bound may close at most ``gain``
times its distance per second (an exponential approach, never crossing in continuous time), and
a violated row must move back at ``gain`` times its violation. :meth:`InequalityTask.bounds`
gives these two sides. The task's error is its violation ``e = clip(s, s_lo, s_hi) - s`` (zero
inside the bounds), so the traced ``||e||`` is the distance to the feasible set in task units and
the task counts as met while ``||e|| <= tolerance``. An inequality task has no target.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from ..errors import RobotError
from ..robots.base import Configuration
from .base import Task


class InequalityTask(Task):
    """A task of ``dim`` inequality rows ``s_lo <= s(q) <= s_hi`` (see the module docstring).

    Subclasses implement :attr:`dim`, :meth:`value` (``s``, ``(dim,)``) and :meth:`jacobian`
    (``C``, ``(dim, nv)``) and call :meth:`_set_limits` with ``s_lo``, ``s_hi`` before or
    during :meth:`set_target_from` (a limit built from the start configuration, e.g. a support
    polygon)."""

    inequality: ClassVar[bool] = True

    def __init__(self, robot, **kwargs) -> None:
        name = kwargs.get("name", self.kind)
        for key in ("target", "target_velocity", "trajectory"):
            if kwargs.get(key) is not None:
                raise RobotError(f"task {name!r}: an inequality task ({self.kind!r}) takes no "
                                 f"`{key}`: give its bounds")  # fmt: skip
        super().__init__(robot, **kwargs)
        self.lower = np.full(0, -np.inf)
        self.upper = np.full(0, np.inf)

    def _set_limits(self, lower: np.ndarray, upper: np.ndarray) -> None:
        """Set ``s_lo``, ``s_hi`` (``(dim,)`` each, ``-inf``/``+inf`` allowed, no NaN,
        ``s_lo <= s_hi``)."""
        lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        if lo.shape != (self.dim,) or hi.shape != (self.dim,):
            raise RobotError(f"task {self.name!r}: bounds must have {self.dim} values each")
        if np.isnan(lo).any() or np.isnan(hi).any() or np.any(lo > hi):
            raise RobotError(f"task {self.name!r}: bounds must be numbers with lower <= upper, "
                             f"got lower={lo.tolist()}, upper={hi.tolist()}")  # fmt: skip
        if np.any(lo == np.inf) or np.any(hi == -np.inf):
            raise RobotError(f"task {self.name!r}: a bound of lower = +inf or upper = -inf "
                             "leaves nothing admissible")  # fmt: skip
        open_rows = np.flatnonzero(np.isinf(lo) & np.isinf(hi)).tolist()
        if open_rows:
            raise RobotError(f"task {self.name!r}: rows {open_rows} have no finite bound: give "
                             "lower or upper for each")  # fmt: skip
        self.lower, self.upper = lo, hi
        self._rate = np.zeros(self.dim)  # no target: the CLIK feed-forward is zero

    def set_target_from(self, config: Configuration) -> None:
        """An inequality task has no target; subclasses whose bounds come from ``q0`` override
        this to set them."""

    def bounds(self, config: Configuration, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(gain (s_lo - s), gain (s_hi - s))``, the velocity-damper sides of ``C qdot``
        [task units / s], ``(dim,)`` each."""
        s = self.value(config)
        return self.gain * (self.lower - s), self.gain * (self.upper - s)

    def error(self, config: Configuration, t: float) -> np.ndarray:
        """The violation ``clip(s, s_lo, s_hi) - s``, ``(dim,)`` (zero inside the bounds)."""
        s = self.value(config)
        return np.clip(s, self.lower, self.upper) - s

    def spec(self) -> dict[str, object]:
        out: dict[str, object] = {"kind": self.kind, "name": self.name, "gain": self.gain,
                                  "tolerance": self.tolerance}  # fmt: skip
        return out
