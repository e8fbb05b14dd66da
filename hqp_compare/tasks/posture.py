"""The posture task: drive the configuration to a reference one, ``e = q_des (-) q``."""

from __future__ import annotations

import math

import numpy as np

from ..errors import RobotError
from ..robots.base import Configuration, Robot
from .base import Task


class Posture(Task):
    """Joint posture: ``e = difference(q, q_des(t))`` (``q_des - q`` on a vector space) and
    ``J = -d e / d q`` (``nv x nv``), so that ``de/dt = -J v`` exactly: the identity, except
    on the blocks of curved joints (a free-flyer's ``log6``, a spherical joint's ``log3``),
    where it is ``-pinocchio.dDifference(q, q_des)``. Usually the lowest priority. The
    target is a configuration (``nq`` values), or the name of one of the robot's reference
    configurations (``reference = "half_sitting"``).

    On a robot with a floating base (``robot.base_nv > 0``, e.g. a free-flyer's 6 velocity
    coordinates) the base is left out unless ``include_base``: then ``e`` and ``J`` keep only
    the joints' rows (``nv - base_nv``) and the base entries of the target are ignored.
    """

    kind = "posture"

    def __init__(self, robot: Robot, include_base: bool = False, reference: str | None = None,
                 **kwargs) -> None:  # fmt: skip
        self.robot = robot
        self._skip = 0 if include_base else int(getattr(robot, "base_nv", 0))
        self._J = np.eye(robot.nv)[self._skip :]
        self._J.flags.writeable = False  # constant: returned as is, strategies may cache it
        #: ``desired(t)`` of a static target at any time ``t >= 0`` (None: none yet).
        self._still: np.ndarray | None = None
        #: Whether the rows include a curved joint: ``J`` then depends on ``q``.
        self._curved = any(j.curved and j.idx_v >= self._skip for j in getattr(robot, "joints", ()))
        if reference is not None:
            if not hasattr(robot, "reference"):
                raise RobotError(
                    f"task {kwargs.get('name')!r}: {type(robot).__name__} has no "
                    "reference configurations: give the target as a configuration"
                )
            kwargs["target"] = robot.reference(reference)
        super().__init__(robot, **kwargs)

    @property
    def dim(self) -> int:
        return self.robot.nv - self._skip

    @property
    def target_size(self) -> int:
        return self.robot.nq

    def set_target(self, target, target_velocity) -> None:
        super().set_target(target, target_velocity)
        # what desired(t) gives for t >= 0 when the target is static, computed once: its rate
        # is +-0, so rate * t is rate * 1.0 to the bit
        same = self._rate.shape == self.target.shape
        still = self.target + self._rate * 1.0 if same else self.target.view()
        still.flags.writeable = False
        self._still = still

    def value(self, config: Configuration) -> np.ndarray:
        return config.q.copy()

    def jacobian(self, config: Configuration) -> np.ndarray:
        """Shape ``(dim, nv)``: the constant identity rows (read-only, the same array), or
        with curved joints ``-dDifference(q, q_des)``'s rows (a target of ``nq != nv``
        values never moves)."""
        if not self._curved or not self.target.size:  # no target yet: J at e = 0
            return self._J
        return -self.robot.difference_jacobian(config.q, self.target)[self._skip :]

    def error(self, config: Configuration, t: float) -> np.ndarray:
        q_des = self._still  # desired(t), for t >= 0 (not -0.0) and finite
        later = 0.0 < t < math.inf or (t == 0.0 and math.copysign(1.0, t) > 0.0)
        if q_des is None or not self.static or not later:
            q_des = self.desired(t)
        e = self.robot.difference(config.q, q_des)
        return e[self._skip :] if self._skip else e

    def spec(self) -> dict[str, object]:
        out = super().spec()
        if getattr(self.robot, "base_nv", 0):
            out["include_base"] = not self._skip
        return out
