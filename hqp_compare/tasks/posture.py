"""The posture task: drive the configuration to a reference one, ``e = q_des (-) q``."""

from __future__ import annotations

import numpy as np

from ..robots.base import Configuration, Robot
from .base import Task


class Posture(Task[Configuration]):
    """Joint posture: ``e = difference(q, q_des(t))`` (``q_des - q`` on a vector space) and
    ``J = I`` (``nv x nv``); usually the lowest priority. The target is a configuration
    (``nq`` values)."""

    kind = "posture"

    def __init__(self, robot: Robot, **kwargs) -> None:
        self._J = np.eye(robot.nv)
        self._J.flags.writeable = False  # constant: returned as is, strategies may cache it
        super().__init__(robot, **kwargs)

    @property
    def dim(self) -> int:
        return self.robot.nv

    @property
    def target_size(self) -> int:
        return self.robot.nq

    def value(self, config: Configuration) -> np.ndarray:
        return config.q.copy()

    def jacobian(self, config: Configuration) -> np.ndarray:
        """The constant identity, shape ``(nv, nv)`` (read-only, the same array)."""
        return self._J

    def error(self, config: Configuration, t: float) -> np.ndarray:
        return self.robot.difference(config.q, self.desired(t))
