"""A task on a named subset of a pinocchio robot's joints.

``sigma = q_S`` (the configuration coordinates of the joints ``S``), ``e = (q_des (-) q)_S``
(``pinocchio.difference`` restricted to their velocity coordinates: exact for continuous
joints and a free-flyer), ``J = -[d e / d q]_S``: the rows of the identity of those
coordinates, except on curved joints (a free-flyer, a spherical joint), where they are those
of ``-pinocchio.dDifference(q, q_des)``; ``de/dt = -J v`` exactly.
Units: rad for revolute joints, m for prismatic ones. The target is absolute (``target``:
the ``q`` values of ``S`` in joint order), relative to the start configuration
(``offset``: velocity-coordinate values, ``q_des = q0 (+) offset``), or the start value.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import RobotError
from .base import Task
from .frame import _robot, _vec


class Joints(Task):
    """Named joints ``S``: ``e = difference(q, q_des)`` on ``S``'s velocity coordinates,
    ``J`` the matching rows of ``-d e / d q`` (of the identity unless ``S`` has a curved
    joint)."""

    kind = "joints"

    def __init__(self, robot, *, joints: Sequence[str] | None = None,
                 offset: Sequence[float] | None = None, **kwargs) -> None:  # fmt: skip
        name = kwargs.get("name", self.kind)
        self.robot = _robot(robot, self.kind)
        if isinstance(joints, str) or not joints:
            raise RobotError(f"task {name!r}: joints must be a non-empty list of joint names")
        if len(set(joints)) != len(joints):
            raise RobotError(f"task {name!r}: joints {list(joints)} name a joint twice")
        chosen = [robot.joint(j) for j in joints]
        self.joints = tuple(joints)
        self._q_index = np.array([i for j in chosen for i in range(j.idx_q, j.idx_q + j.nq)])
        self._v_index = np.array([i for j in chosen for i in range(j.idx_v, j.idx_v + j.nv)])
        self._J = np.eye(robot.nv)[self._v_index]
        self._J.flags.writeable = False  # constant: returned as is, strategies may cache it
        #: Whether ``S`` has a curved joint: ``J`` then depends on ``q``.
        self._curved = any(j.curved for j in chosen)
        if offset is not None and kwargs.get("target") is not None:
            raise RobotError(f"task {name!r}: give an absolute target or an offset, not both")
        self.offset = (np.zeros(self._v_index.size) if offset is None
                       else _vec(offset, self._v_index.size, "offset", name))  # fmt: skip
        super().__init__(robot, **kwargs)

    @property
    def dim(self) -> int:
        return int(self._v_index.size)

    @property
    def target_size(self) -> int:
        return int(self._q_index.size)

    def set_target_from(self, config) -> None:
        if self.target.size == 0:
            v = np.zeros(self.robot.nv)
            v[self._v_index] = self.offset
            self.set_target(self.robot.integrate(config.q, v, 1.0)[self._q_index], None)

    def value(self, config) -> np.ndarray:
        return config.q[self._q_index]

    def _q_des(self, config, t: float) -> np.ndarray:
        """``q`` with the coordinates of ``S`` at their target, ``(nq,)``."""
        q_des = config.q.copy()
        q_des[self._q_index] = self.desired(t)
        return q_des

    def error(self, config, t: float) -> np.ndarray:
        return self.robot.difference(config.q, self._q_des(config, t))[self._v_index]

    def jacobian(self, config) -> np.ndarray:
        """Shape ``(dim, nv)``: the constant selection (read-only, the same array), or with a
        curved joint the rows of ``-dDifference(q, q_des)`` (such a target never moves)."""
        if not self._curved or not self.target.size:  # no target yet: J at e = 0
            return self._J
        dd = self.robot.difference_jacobian(config.q, self._q_des(config, 0.0))
        return -dd[self._v_index]

    def spec(self) -> dict[str, object]:
        out = {**super().spec(), "joints": list(self.joints)}
        if self.target.size == 0:
            out["offset"] = self.offset.tolist()
        return out
