"""The viable per-step box: velocity, position with braking, acceleration and jerk limits.

The derivation is in ``docs/limits.md``; the arithmetic in :mod:`hqp_compare.kernels.viable`.
Per coordinate, with the previous commands ``u_before``, ``u`` (0 at the start: the robot is at
rest), the velocity box ``[lower, upper]``, the acceleration limit ``A`` (``c = T A``), the jerk
limit ``J`` (``s = T^2 J``) and the braking speed :func:`brake_speed`:

- hard (never given up): ``[lower, upper]`` and, on position-limited coordinates,
  ``-brake_speed(q - q_min, T, A) <= qdot <= brake_speed(q_max - q, T, A)``;
- acceleration band: ``u - c <= qdot <= u + c``;
- jerk set: ``qdot = u + d'`` with ``|d' - (u - u_before)| <= s``,
  ``-T brake_speed(u - lower, T, J) <= d' <= T brake_speed(upper - u, T, J)`` (the velocity
  limit reached with a jerk-limited acceleration) and, on position-limited coordinates,
  ``T qdot + braking_reach(qdot, d') <= q_max - q`` (and its mirror at ``q_min``): the
  jerk-limited braking from ``qdot`` stops inside the limit.

The box is the intersection. Where it is empty on a joint, that joint gives up the jerk set,
then the acceleration band (:attr:`ViableBox.given_up`); the hard box always contains 0, so no
strategy is handed an empty box. From rest inside the position limits, a command anywhere in
each step's box never makes a later box give anything up (``docs/limits.md``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..errors import RobotError
from ..kernels import viable as kernel
from ..kernels.viable import ACCELERATION, JERK, KEPT, SLACK
from .base import Robot
from .limits import _limited
from .rate_limits import rate_limits

__all__ = ["ACCELERATION", "JERK", "KEPT", "SLACK", "ViableBox", "brake_speed", "rate_box"]


def brake_speed(gap: np.ndarray, dt: float, limit: np.ndarray) -> np.ndarray:
    """:func:`hqp_compare.kernels.viable.brake_speed` elementwise (shapes broadcast): the largest
    ``v >= 0`` from which braking by ``T limit`` per step stops within ``gap``."""
    return np.vectorize(kernel.brake_speed.compiled, otypes=[float])(gap, dt, limit)


@dataclass
class ViableBox:
    """A stateful per-step box (``docs/limits.md``): call :meth:`reset` before a run and
    :meth:`box` once per step, in order. ``acceleration`` and ``jerk`` are ``(nv,)`` [per
    coordinate unit/s^2, /s^3], ``inf`` where unlimited (``jerk`` None: none); ``position``
    folds the position limits in with braking. Commands are projected onto it
    (:attr:`project`)."""

    robot: Robot
    acceleration: np.ndarray
    jerk: np.ndarray | None = None
    position: bool = True
    #: The simulator clips a bounded strategy's command into this box.
    project: bool = field(default=True, init=False)
    #: Per coordinate, what the last :meth:`box` gave up (:data:`KEPT`, :data:`JERK`,
    #: :data:`ACCELERATION`), ``(nv,)``.
    given_up: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        nv = self.robot.nv
        self.acceleration = np.asarray(self.acceleration, dtype=float)
        if self.acceleration.shape != (nv,) or not np.all(self.acceleration > 0):
            raise RobotError(f"acceleration limits must be {nv} values > 0 (inf: none), got "
                             f"{self.acceleration.tolist()}")  # fmt: skip
        if self.jerk is not None:
            self.jerk = np.asarray(self.jerk, dtype=float)
            if self.jerk.shape != (nv,) or not np.all(self.jerk > 0):
                raise RobotError(f"jerk limits must be {nv} values > 0 (inf: none), got "
                                 f"{self.jerk.tolist()}")  # fmt: skip
            if np.any(np.isfinite(self.jerk) & ~np.isfinite(self.acceleration)):
                raise RobotError("a jerk limit needs an acceleration limit on the same joint: "
                                 "give acceleration = ... for it")  # fmt: skip
        self._jerk = np.full(nv, np.inf) if self.jerk is None else self.jerk
        # per coordinate: its configuration index (-1: no position limit) and limits
        self._q_index = np.full(nv, -1, dtype=np.int64)
        self._q_min, self._q_max = np.full(nv, -np.inf), np.full(nv, np.inf)
        if self.position:
            v, i, q_min, q_max = _limited(self.robot)
            self._q_index[v] = np.arange(self.robot.nq)[i]
            self._q_min[v], self._q_max[v] = q_min, q_max
        self.reset()

    def reset(self) -> None:
        """Start of a run: at rest (previous command and acceleration 0)."""
        self._u = np.zeros(self.robot.nv)
        self.given_up = np.zeros(self.robot.nv, dtype=np.int8)

    def box(
        self, q: np.ndarray, previous_qdot: np.ndarray, lower: np.ndarray, upper: np.ndarray,
        dt: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)``, ``(nv,)``, ``lo <= hi``: the box of the step at ``q`` after the
        command ``previous_qdot`` (zeros at the first step); advances the state."""
        u = np.array(previous_qdot, dtype=float)
        lo, hi = np.empty_like(u), np.empty_like(u)
        given = np.empty(u.shape, dtype=np.int8)
        kernel.viable_box(np.ascontiguousarray(q, dtype=float), u, self._u,
                          np.ascontiguousarray(lower, dtype=float),
                          np.ascontiguousarray(upper, dtype=float), float(dt), self.acceleration,
                          self._jerk, self._q_index, self._q_min, self._q_max, lo, hi,
                          given)  # fmt: skip
        self._u, self.given_up = u, given
        return lo, hi


#: A rate-limit setting: True (the published data), a number (every joint but a floating
#: base), ``{joint = limit}`` (over the published data), or None (off).
RateSetting = bool | float | Mapping[str, float] | None


def rate_box(
    robot: Robot,
    acceleration: RateSetting,
    acceleration_scale: float = 1.0,
    jerk: RateSetting = None,
    jerk_scale: float = 1.0,
    position: bool = True,
) -> tuple[ViableBox, dict[str, object]]:
    """The :class:`ViableBox` of ``robot`` for these settings
    (:func:`~hqp_compare.robots.rate_limits.rate_limits`) and the JSON-ready record of the
    limits used per coordinate (``acceleration``, ``jerk`` rows and scales).

    Raises
    ------
    RobotError
        No acceleration setting, or the errors of
        :func:`~hqp_compare.robots.rate_limits.rate_limits` and :class:`ViableBox`.
    """
    if acceleration is None or acceleration is False:
        raise RobotError("the viable box needs acceleration limits: acceleration = true "
                         "(published data), a number or {joint = limit}")  # fmt: skip
    record: dict[str, object] = {"position_braking": position}
    resolved: dict[str, np.ndarray] = {}
    for kind, value, scale in (("acceleration", acceleration, acceleration_scale),
                               ("jerk", jerk, jerk_scale)):  # fmt: skip
        if value is None or value is False:
            continue
        limits = rate_limits(robot, kind, None if value is True else value, scale)
        resolved[kind] = limits.limit
        record[kind], record[f"{kind}_scale"] = limits.to_dict(), float(scale)
    return ViableBox(robot, resolved["acceleration"], resolved.get("jerk"), position), record
