"""The centre-of-mass task of a pinocchio robot, in 3-D or projected on the ground.

``sigma = c`` (world frame [m], or the coordinates named by ``axes``, e.g. ``"xy"`` for the
ground projection), ``e = c_des(t) - c``, ``J = J_com`` restricted to those rows:
``c_dot = J_com v``. The target is absolute (``target``), relative to the start configuration
(``offset`` [m], world axes, set by :meth:`~hqp_compare.tasks.Task.set_target_from`), or the
start value itself; it may follow a line or a circle (:mod:`~hqp_compare.tasks.trajectory`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import RobotError
from .base import Task
from .frame import _robot, _vec


class CenterOfMass(Task):
    """Centre of mass [m]: ``e = c_des(t) - c`` on ``axes`` (``"xyz"`` or a subset such as
    ``"xy"``), ``J`` the matching rows of ``J_com`` (``len(axes)``, nv)."""

    kind = "com"

    def __init__(self, robot, *, axes: str = "xyz", offset: Sequence[float] | None = None,
                 **kwargs) -> None:  # fmt: skip
        name = kwargs.get("name", self.kind)
        self.robot = _robot(robot, self.kind)
        if robot.total_mass <= 0:
            raise RobotError(f"task {name!r}: robot {robot.name!r} has no mass: its URDF links "
                             "need <inertial> elements for a centre of mass")  # fmt: skip
        if not axes or len(set(axes)) != len(axes) or set(axes) - set("xyz"):
            raise RobotError(f"task {name!r}: axes must be distinct letters of 'xyz' (e.g. 'xy'),"
                             f" got {axes!r}")  # fmt: skip
        self.axes = axes
        rows = ["xyz".index(a) for a in axes]
        contiguous = rows == list(range(rows[0], rows[0] + len(rows)))
        self._rows = slice(rows[0], rows[-1] + 1) if contiguous else np.array(rows)
        if offset is not None and kwargs.get("target") is not None:
            raise RobotError(f"task {name!r}: give an absolute target or an offset, not both")
        self.offset = np.zeros(len(axes)) if offset is None else _vec(offset, len(axes),
                                                                      "offset", name)  # fmt: skip
        super().__init__(robot, **kwargs)

    @property
    def dim(self) -> int:
        return len(self.axes)

    @property
    def trajectory_dim(self) -> int:  # type: ignore[override]
        return len(self.axes)

    def set_target_from(self, config) -> None:
        if self.target.size == 0:
            self.set_target(self.value(config) + self.offset, None)

    def value(self, config) -> np.ndarray:
        return config.com()[self._rows].copy()

    def error(self, config, t: float) -> np.ndarray:
        c_des = self.target if self.static else self.desired(t)
        return np.subtract(c_des, config.com()[self._rows])

    def jacobian(self, config) -> np.ndarray:
        return config.com_jacobian()[self._rows]

    def spec(self) -> dict[str, object]:
        out = {**super().spec(), "axes": self.axes}
        if self.target.size == 0:
            out["offset"] = self.offset.tolist()
        return out
