"""The viable per-step box: velocity, position with braking, acceleration and jerk limits.

The derivation is in ``docs/limits.md``. Per coordinate ``j`` (arrays over joints), with the
previous command ``u`` (0 at the start: the robot is at rest), the previous acceleration
``a = (u - u_prev) / T`` (0 at the start), the velocity box ``[lower, upper]``, acceleration
limit ``A``, jerk limit ``J`` and the braking speed :func:`brake_speed`:

- hard (never given up): ``[lower, upper]`` and, on position-limited coordinates,
  ``-brake_speed(q - q_min, T, A) <= qdot <= brake_speed(q_max - q, T, A)``;
- acceleration: ``u - T A <= qdot <= u + T A``;
- jerk: ``qdot = u + T a'`` with ``a - T J <= a' <= a + T J`` and
  ``-brake_speed(u - lower, T, J) <= a' <= brake_speed(upper - u, T, J)`` (the velocity
  limit reached with a jerk-limited acceleration).

The box is the intersection. Where it is empty on a joint, that joint gives up the jerk set,
then the acceleration band (:attr:`ViableBox.given_up` says which, at the last step); the hard
box always contains 0, so no strategy is handed an empty box. From rest inside the position
limits, following the box never gives up the acceleration band, nor the jerk set without
position limits (``docs/limits.md``); with position limits and jerk the braking bound is a moving
velocity limit and the jerk set may be given up near a position limit.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..errors import RobotError
from .base import Robot
from .limits import _limited
from .rate_limits import rate_limits

#: Relative widening of the acceleration and jerk bands: a round-off guard so that a state that
#: is viable in exact arithmetic is never judged in conflict (limits met to 1e-9 relative).
SLACK = 1.0 + 1e-9
#: :attr:`ViableBox.given_up` codes: nothing, the jerk set, the acceleration band (and jerk).
KEPT, JERK, ACCELERATION = 0, 1, 2


def brake_speed(gap: np.ndarray, dt: float, limit: np.ndarray) -> np.ndarray:
    """The largest ``v >= 0`` from which braking by ``c = T limit`` per step,
    ``v, v - c, v - 2c, ...`` (stopping at the first value ``<= 0``), travels at most ``gap``:
    ``T sum_m max(v - m c, 0) <= gap``. Exactly ``v = B / (K + 1) + c K / 2`` with
    ``B = gap / T`` and ``K = floor((sqrt(1 + 8 B / c) - 1) / 2)``; 0 for ``gap <= 0``,
    ``gap / T`` for an unlimited ``limit``, ``inf`` for an infinite ``gap``. Shapes broadcast."""
    B = np.maximum(gap, 0.0) / dt
    c = dt * np.asarray(limit, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        K = np.floor((np.sqrt(1.0 + 8.0 * B / c) - 1.0) / 2.0)
        v = B / (K + 1.0) + c * K / 2.0
    v = np.where(K == 0, B, v)  # also an unlimited ``limit`` (K = 0, c K = nan)
    return np.where(np.isinf(B), np.inf, v)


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
        a = (u - self._u) / dt
        self._u = u
        lo, hi = np.array(lower, dtype=float), np.array(upper, dtype=float)
        if self.position:
            v, i, q_min, q_max = _limited(self.robot)
            qi, A = q[i], self.acceleration[v]
            lo[v] = np.maximum(lo[v], -brake_speed(qi - q_min, dt, A))
            hi[v] = np.minimum(hi[v], brake_speed(q_max - qi, dt, A))
        step = dt * self.acceleration * SLACK
        lo_a, hi_a = np.maximum(lo, u - step), np.minimum(hi, u + step)
        given = np.where(lo_a > hi_a, ACCELERATION, KEPT).astype(np.int8)
        kept = given == KEPT
        lo[kept], hi[kept] = lo_a[kept], hi_a[kept]
        if self.jerk is not None:
            J = self.jerk
            jump = dt * J * SLACK
            a_lo = np.maximum(a - jump, -brake_speed(u - lower, dt, J))
            a_hi = np.minimum(a + jump, brake_speed(upper - u, dt, J))
            with np.errstate(invalid="ignore"):  # inf * 0 where unlimited: no bound
                lo_j = np.where(np.isfinite(J), np.maximum(lo, u + dt * a_lo), lo)
                hi_j = np.where(np.isfinite(J), np.minimum(hi, u + dt * a_hi), hi)
            jerk_ok = kept & (lo_j <= hi_j)
            given[kept & ~jerk_ok] = JERK
            lo[jerk_ok], hi[jerk_ok] = lo_j[jerk_ok], hi_j[jerk_ok]
        self.given_up = given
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
