"""A frame's position kept in a region: within bounds on chosen world axes, or on one side of
a plane.

Both are linear in the frame origin ``p`` (world, m): rows ``s = A p`` with ``C = A J_lin`` (the
linear rows of the world-aligned frame Jacobian), inequality rows of
:class:`~hqp_compare.tasks.inequality.InequalityTask`:

- ``frame_bounds``: ``A`` the unit rows of ``axes`` (e.g. ``"z"``), ``lower <= p_axes <= upper``
  (one value per axis, ``-inf``/``+inf`` leave a side open; TOML has ``inf``);
- ``frame_plane``: ``A = n^T / |n|`` (one row), ``n^T (p - point) / |n| >= margin``: the frame
  stays on the side of the plane through ``point`` that ``normal`` points to, at least
  ``margin`` [m] away (e.g. above a table top).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import RobotError
from .frame import _robot, _vec
from .inequality import InequalityTask


class _FrameLinear(InequalityTask):
    """Rows ``s = A p`` of a frame origin ``p``: ``C = A J_lin`` (rows of ``A``, nv)."""

    def __init__(self, robot, frame: str | None, frame_type: str | None, rows: np.ndarray,
                 **kwargs) -> None:  # fmt: skip
        name = kwargs.get("name", self.kind)
        self.robot = robot = _robot(robot, self.kind)
        if not isinstance(frame, str):
            raise RobotError(f"task {name!r}: give the `frame` name (e.g. an end-effector link)")
        self.frame, self.frame_type = frame, frame_type
        self.frame_id = robot.frame_id(frame, frame_type)
        self._A = rows
        super().__init__(self.robot, **kwargs)

    @property
    def dim(self) -> int:
        return int(self._A.shape[0])

    def value(self, config) -> np.ndarray:
        return self._A @ config.placement(self.frame_id).translation

    def jacobian(self, config) -> np.ndarray:
        return self._A @ config.frame_jacobian(self.frame_id)[:3]

    def spec(self) -> dict[str, object]:
        typed = {} if self.frame_type is None else {"frame_type": self.frame_type}
        return {**super().spec(), "frame": self.frame, **typed}


class FrameBounds(_FrameLinear):
    """``lower <= p_axes <= upper`` [m] on the world ``axes`` of a frame origin."""

    kind = "frame_bounds"

    def __init__(self, robot, frame: str | None = None, *, frame_type: str | None = None,
                 axes: str = "xyz", lower: Sequence[float] | float | None = None,
                 upper: Sequence[float] | float | None = None, **kwargs) -> None:  # fmt: skip
        name = kwargs.get("name", self.kind)
        if not axes or len(set(axes)) != len(axes) or set(axes) - set("xyz"):
            raise RobotError(f"task {name!r}: axes must be distinct letters of 'xyz' (e.g. 'z'),"
                             f" got {axes!r}")  # fmt: skip
        if lower is None and upper is None:
            raise RobotError(f"task {name!r}: give `lower`, `upper` or both (one value per axis)")
        self.axes = axes
        super().__init__(robot, frame, frame_type, np.eye(3)[["xyz".index(a) for a in axes]],
                         **kwargs)  # fmt: skip
        self._set_limits(_side(lower, len(axes), -np.inf, "lower", name),
                         _side(upper, len(axes), np.inf, "upper", name))  # fmt: skip

    def spec(self) -> dict[str, object]:
        return {**super().spec(), "axes": self.axes, "lower": self.lower.tolist(),
                "upper": self.upper.tolist()}  # fmt: skip


class FramePlane(_FrameLinear):
    """``n^T (p - point) / |n| >= margin`` [m]: the frame origin on the ``normal`` side of a
    plane."""

    kind = "frame_plane"

    def __init__(self, robot, frame: str | None = None, *, frame_type: str | None = None,
                 point: Sequence[float] | None = None, normal: Sequence[float] | None = None,
                 margin: float = 0.0, **kwargs) -> None:  # fmt: skip
        name = kwargs.get("name", self.kind)
        if point is None or normal is None:
            raise RobotError(f"task {name!r}: give the plane's `point` and `normal` (world, 3 "
                             "numbers each)")  # fmt: skip
        self.point = _vec(point, 3, "point", name)
        n = _vec(normal, 3, "normal", name)
        if not np.linalg.norm(n) > 1e-12:
            raise RobotError(f"task {name!r}: normal must be non-zero, got {normal!r}")
        self.normal = n / np.linalg.norm(n)
        self.margin = float(margin)
        if not np.isfinite(self.margin):
            raise RobotError(f"task {name!r}: margin must be a finite number [m], got {margin!r}")
        super().__init__(robot, frame, frame_type, self.normal[None, :].copy(), **kwargs)
        self._set_limits(np.array([self.normal @ self.point + self.margin]), np.array([np.inf]))

    def spec(self) -> dict[str, object]:
        return {**super().spec(), "point": self.point.tolist(), "normal": self.normal.tolist(),
                "margin": self.margin}  # fmt: skip


def _side(value, size: int, default: float, what: str, task: str) -> np.ndarray:
    """One side of the bounds: ``size`` numbers (a scalar is broadcast), ``default`` when
    None; infinities allowed, NaN refused."""
    if value is None:
        return np.full(size, default)
    a = np.atleast_1d(np.asarray(value, dtype=float))
    if a.shape == (1,):
        a = np.full(size, a[0])
    if a.shape != (size,) or np.isnan(a).any():
        raise RobotError(f"task {task!r}: {what} must be {size} numbers (one per axis), got "
                         f"{value!r}")  # fmt: skip
    return a
