"""Joints kept within a range narrower than their limits (a comfort range).

``s = q_S`` (the configuration coordinates of the named one-coordinate joints ``S``: revolute,
prismatic), ``lower <= q_S <= upper`` (rad or m, one value per joint, ``-inf``/``+inf`` leave a
side open), ``C`` the rows of the identity of their velocity coordinates. A range must lie within
the joint's position limits where it has them (a wider one is the limit itself: the box already
keeps it).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import RobotError
from .frame import _robot
from .frame_region import _side
from .inequality import InequalityTask


class JointRange(InequalityTask):
    """``lower <= q_S <= upper`` on named joints ``S`` (one coordinate each)."""

    kind = "joint_range"

    def __init__(self, robot, *, joints: Sequence[str] | None = None,
                 lower: Sequence[float] | float | None = None,
                 upper: Sequence[float] | float | None = None, **kwargs) -> None:  # fmt: skip
        name = kwargs.get("name", self.kind)
        self.robot = robot = _robot(robot, self.kind)
        if isinstance(joints, str) or not joints or len(set(joints)) != len(joints):
            raise RobotError(f"task {name!r}: joints must be a non-empty list of distinct joint "
                             "names")  # fmt: skip
        chosen = [robot.joint(j) for j in joints]
        wide = [j.name for j in chosen if j.nq != 1 or j.nv != 1]
        if wide:
            raise RobotError(f"task {name!r}: joints {wide} have more than one coordinate: a "
                             "range takes revolute or prismatic joints")  # fmt: skip
        if lower is None and upper is None:
            raise RobotError(f"task {name!r}: give `lower`, `upper` or both (one per joint)")
        self.joints = tuple(joints)
        self._q_index = np.array([j.idx_q for j in chosen])
        self._C = np.eye(self.robot.nv)[[j.idx_v for j in chosen]]
        self._C.flags.writeable = False  # constant: returned as is
        super().__init__(self.robot, **kwargs)
        lo = _side(lower, len(joints), -np.inf, "lower", name)
        hi = _side(upper, len(joints), np.inf, "upper", name)
        v_index = [j.idx_v for j in chosen]
        limited = self.robot.position_limited[v_index]
        q_lo = self.robot.position_lower[self._q_index]
        q_hi = self.robot.position_upper[self._q_index]
        outside = [j for j, m, a, b, la, lb in zip(self.joints, limited, lo, hi, q_lo, q_hi,
                                                   strict=True)
                   if m and (a < la or b > lb)]  # fmt: skip
        if outside:
            raise RobotError(f"task {name!r}: the range lower..upper of joints {outside} "
                             "leaves their position limits: give a range within them")  # fmt: skip
        self._set_limits(lo, hi)

    @property
    def dim(self) -> int:
        return int(self._q_index.size)

    def value(self, config) -> np.ndarray:
        return config.q[self._q_index]

    def jacobian(self, config) -> np.ndarray:
        return self._C

    def spec(self) -> dict[str, object]:
        return {**super().spec(), "joints": list(self.joints), "lower": self.lower.tolist(),
                "upper": self.upper.tolist()}  # fmt: skip
