"""Frame tasks on some axes only: a position on chosen axes, an axis kept along a direction.

Position on axes [m] (``frame_position_axes``): the frame origin ``p`` held at ``p_des`` (a
world point: ``target``, or the start position plus ``offset``) along the rows ``S`` (``k x
3``, the chosen unit axes, in file order) of

- ``axes_frame = "world"``: ``e = S (p_des - p)``, ``J = S J_lin``, the value's exact
  derivative;
- ``axes_frame = "local"`` (the frame's own, moving axes): ``e = S R^T (p_des - p)``; with
  ``d = p_des - p`` and ``R_dot = [w]x R``, ``e_dot = -S R^T (J_lin - [d]x J_ang) v``, so
  ``J = S R^T (J_lin - [d]x J_ang)`` is the error's exact derivative (``e_dot = -J v``, a
  *curved* task; at ``d = 0`` it is the local linear Jacobian's rows).

Axis alignment [rad] (``axis_alignment``): a frame axis ``a`` (local unit vector: ``"x"``,
``"-z"``, or three numbers), ``u = R a`` in the world, kept parallel to a world direction ``d``
(unit; ``target``/``direction``, default ``u`` at the start). 2 rows: the rotation vector
taking ``u`` to ``d`` is ``theta n``, ``c = u x d``, ``s = |c| = sin theta``, ``cos theta = u.d``,
``n = c / s``; the error is its two components on an orthonormal basis ``T = [t1 t2]`` of the
plane normal to ``d`` (``c`` always lies there): ``e = (theta / s) T^T c``, ``|e| = theta`` in
``[0, pi]`` (anti-parallel is the farthest, never "met"). With ``f = theta / s``,
``g = (s - theta cos theta) / s^3`` (``-> 1/3`` as ``theta -> 0``), ``c_dot = [d]x [u]x w``
and ``theta_dot = -c.w / s``::

    e_dot = T^T (f [d]x [u]x - g c c^T) J_ang v,    J = -T^T (f [d]x [u]x - g c c^T) J_ang

(curved: the error's exact derivative; singular at ``theta = pi``, where ``n`` is undefined).
Rotation about ``d`` is left free, exactly: the null space of the 2 rows is the frame turning
about ``u``. A masked ``log3`` (dropping the third component of ``log3(R_des R^T)``) is not such
a task: the rotation vector's components couple (``log3(Rz(psi) Rx(phi))`` has an ``x`` part
other than ``phi`` once ``psi != 0``), so freeing one of its entries does not free the yaw.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from ..errors import RobotError
from .frame import FramePosition, _FrameTask, _vec

_UNIT = {"x": 0, "y": 1, "z": 2}


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


class FramePositionAxes(FramePosition):
    """A frame's position [m] on chosen ``axes`` (e.g. ``["x", "z"]``) of the world or of the
    frame itself (``axes_frame``): ``e`` ``(k,)``, ``J`` ``(k, nv)`` (module docstring)."""

    kind = "frame_position_axes"
    trajectory_dim: ClassVar[int | None] = None  # type: ignore[assignment]  # no trajectory

    def __init__(self, robot, frame: str | None = None, *, axes=None, axes_frame: str = "world",
                 **kwargs) -> None:  # fmt: skip
        name = kwargs.get("name", self.kind)
        if isinstance(axes, str):
            axes = list(axes)
        if (not isinstance(axes, (list, tuple)) or not axes or len(set(axes)) != len(axes)
                or not all(a in _UNIT for a in axes)):  # fmt: skip
            raise RobotError(f"task {name!r}: axes must be distinct names among 'x', 'y', 'z' "
                             f"(e.g. [\"x\", \"z\"]), got {axes!r}")  # fmt: skip
        if axes_frame not in ("world", "local"):
            raise RobotError(f"task {name!r}: axes_frame must be 'world' or 'local', got "
                             f"{axes_frame!r}")  # fmt: skip
        self.axes, self.axes_frame = list(axes), axes_frame
        self._rows = [_UNIT[a] for a in axes]
        #: ``e_dot = -J v`` holds for the error, not for the value (local axes).
        self._curved = axes_frame == "local"
        super().__init__(robot, frame, **kwargs)

    @property
    def dim(self) -> int:
        return len(self._rows)

    @property
    def target_size(self) -> int:
        return 3

    def error(self, config, t: float) -> np.ndarray:
        M = config.placement(self.frame_id)
        d = self.target - M.translation
        return (d if self.axes_frame == "world" else M.rotation.T @ d)[self._rows]

    def jacobian(self, config) -> np.ndarray:
        J = config.frame_jacobian(self.frame_id)
        if self.axes_frame == "world":
            return J[:3][self._rows]
        M = config.placement(self.frame_id)
        d = self.target - M.translation
        return (M.rotation.T @ (J[:3] - _skew(d) @ J[3:]))[self._rows]

    def spec(self) -> dict[str, object]:
        return {**super().spec(), "axes": list(self.axes), "axes_frame": self.axes_frame}


def _axis(value, task: str) -> np.ndarray:
    """A local unit axis from ``"x"``, ``"-y"``, ... or three numbers."""
    if isinstance(value, str):
        sign, letter = (-1.0, value[1:]) if value.startswith("-") else (1.0, value)
        if letter not in _UNIT:
            raise RobotError(f"task {task!r}: axis must be 'x', 'y', 'z' (or '-x', ...) or three "
                             f"numbers, got {value!r}")  # fmt: skip
        return sign * np.eye(3)[_UNIT[letter]]
    return _unit(_vec(value, 3, "axis", task), "axis", task)


def _unit(a: np.ndarray, what: str, task: str) -> np.ndarray:
    norm = float(np.linalg.norm(a))
    if not norm > 1e-9:
        raise RobotError(f"task {task!r}: {what} must be a non-zero vector, got {a.tolist()}")
    return a / norm


class AxisAlignment(_FrameTask):
    """A frame axis kept parallel to a world direction: value ``u = R a`` (3), target ``d``
    (3, unit), ``e = theta T^T n`` [rad] (2), ``J`` (2, nv) (module docstring)."""

    kind = "axis_alignment"
    _positional = False
    _rotational = False
    #: ``e_dot = -J v`` holds for the error (2 rows), not for the value (3).
    _curved = True

    def __init__(self, robot, frame: str | None = None, *, axis="z", direction=None,
                 **kwargs) -> None:  # fmt: skip
        name = kwargs.get("name", self.kind)
        self.axis = _axis(axis, name)
        if direction is not None:
            if kwargs.get("target") is not None:
                raise RobotError(f"task {name!r}: give `target` or `direction`, not both")
            kwargs["target"] = direction
        self._T = np.zeros((3, 2))
        super().__init__(robot, frame, **kwargs)

    @property
    def dim(self) -> int:
        return 2

    @property
    def target_size(self) -> int:
        return 3

    def set_target(self, target, target_velocity) -> None:
        d = _unit(_vec(target, 3, "direction", self.name), "direction", self.name)
        super().set_target(d, target_velocity)
        helper = np.eye(3)[int(np.argmin(np.abs(d)))]  # the world axis least along d
        t1 = _unit(np.cross(helper, d), "direction", self.name)
        self._T = np.column_stack((t1, np.cross(d, t1)))

    def value(self, config) -> np.ndarray:
        return config.placement(self.frame_id).rotation @ self.axis

    def _angle(self, u: np.ndarray) -> tuple[np.ndarray, float, float]:
        """``(c, s, theta)`` of ``u`` against the target."""
        c = np.cross(u, self.target)
        s = float(np.linalg.norm(c))
        return c, s, math.atan2(s, float(u @ self.target))

    def error(self, config, t: float) -> np.ndarray:
        c, s, theta = self._angle(self.value(config))
        if s > 1e-12:
            return self._T.T @ c * (theta / s)
        return np.array([theta, 0.0])  # u = +-d: n undefined, t1 taken (theta = 0 or pi)

    def jacobian(self, config) -> np.ndarray:
        u = self.value(config)
        c, s, theta = self._angle(u)
        if theta < 1e-4:  # series of theta / sin and (s - theta cos) / s^3 about 0
            f, g = 1.0 + theta**2 / 6.0, 1.0 / 3.0 + 2.0 * theta**2 / 15.0
        else:
            f, g = theta / s, (s - theta * math.cos(theta)) / s**3
        A = f * _skew(self.target) @ _skew(u) - g * np.outer(c, c)
        return -self._T.T @ A @ config.frame_jacobian(self.frame_id)[3:]

    def spec(self) -> dict[str, object]:
        return {**super().spec(), "axis": self.axis.tolist()}

