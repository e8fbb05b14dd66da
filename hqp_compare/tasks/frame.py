"""Tasks on a frame of a pinocchio robot: its position, its orientation, or both (its pose).

All in the world frame, world-aligned (never the frame's local axes):

- position [m]: ``sigma = p`` (the frame origin), ``e = p_des(t) - p``, ``J = J_lin`` (the
  linear rows of the ``LOCAL_WORLD_ALIGNED`` frame Jacobian): ``p_dot = J_lin v``.
- orientation [rad]: ``sigma = R`` (frame to world; reported as the quaternion ``[x, y, z, w]``),
  ``e = log3(R_des R^T)`` (the rotation vector taking ``R`` to ``R_des``, in world axes),
  ``J = J_ang`` (the angular rows): ``R_dot = [w]x R`` with ``w = J_ang v``. ``J`` is the exact
  derivative of the value along ``q (+) v dt``; the error's own derivative is
  ``e_dot = -Jlog3(E) E w`` with ``E = R_des R^T``, which differs from ``-w`` only off the axis
  of ``e``: ``e`` is an eigenvector of ``Jlog3(E) E`` with eigenvalue 1, so
  ``d|e|/dt = -(e / |e|) . (J v)`` exactly, and ``w = gain e`` turns the frame about the fixed
  axis of ``e`` with ``|e|`` decaying as ``exp(-gain t)`` (no ``Jlog3`` correction needed).
- pose: ``e = [p_des - p; log3(R_des R^T)]``, ``J = [J_lin; J_ang]`` (6, ``nv``): position and
  orientation decoupled (not ``log6``), so their tolerances can differ.

A frame is named by ``frame``; ``frame_type`` (``"body"``, ``"joint"``, ``"fixed_joint"``,
``"op_frame"``, ``"sensor"``) picks one when several frames share the name.

Targets: absolute (``target``, or ``position``/``rpy``/``quaternion``), or relative to the
frame's pose at the start configuration (``offset`` [m], ``offset_rpy`` [rad], composed in
``offset_frame``: ``"world"``: ``p_des = p0 + d``, ``R_des = R_off R0``; ``"local"``:
``p_des = p0 + R0 d``, ``R_des = R0 R_off``), set by :meth:`Task.set_target_from`. ``rpy`` is
roll-pitch-yaw about the fixed world axes: ``R = Rz(yaw) Ry(pitch) Rx(roll)``. Positions may
follow a trajectory (line or circle, :mod:`~hqp_compare.tasks.trajectory`).

pinocchio is imported when a task is built (the robot has already imported it).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..errors import RobotError
from ..kernels import backend, rotations
from .base import Task

_Vector = Sequence[float] | np.ndarray | None


_pin: Any = None
#: numpy's subtraction called as a function: the ``-`` operator's result, with less overhead.
_subtract = np.subtract


def _pinocchio():
    """pinocchio, imported on the first task built (kept in a module global: tasks pickle)."""
    global _pin
    if _pin is None:
        import pinocchio

        _pin = pinocchio
    return _pin


def log3_into(P: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``out = log3(P)`` [rad] (``(3,)``) of the rotation ``P`` (``(3, 3)``) by
    :func:`hqp_compare.kernels.rotations.log3` (pinocchio's algorithm and bits) on the current
    backend (its Python source silent, as the compiled code, where a degenerate ``P`` makes a
    NaN); returns ``out``."""
    if backend.get_backend() == "numba":
        rotations.log3.compiled(P, out)
    else:
        with np.errstate(all="ignore"):
            rotations.log3.py_func(P, out)
    return out


def _robot(robot, kind: str):
    from ..robots.pinocchio_robot import PinocchioRobot

    if not isinstance(robot, PinocchioRobot):
        raise RobotError(f"task kind {kind!r} needs a URDF robot (PinocchioRobot), got "
                         f"{type(robot).__name__}")  # fmt: skip
    return robot


def _vec(value, size: int, what: str, task: str) -> np.ndarray:
    a = np.atleast_1d(np.asarray(value, dtype=float))
    if a.shape != (size,) or not np.all(np.isfinite(a)):
        raise RobotError(f"task {task!r}: {what} must be {size} finite numbers, got {value!r}")
    return a


def _quaternion(rpy: _Vector, quaternion: _Vector, task: str) -> np.ndarray | None:
    """The target quaternion ``[x, y, z, w]`` from ``rpy`` [rad] or ``quaternion``, or None."""
    if rpy is not None and quaternion is not None:
        raise RobotError(f"task {task!r}: give `rpy` or `quaternion`, not both")
    if rpy is not None:
        pin = _pinocchio()
        R = pin.rpy.rpyToMatrix(_vec(rpy, 3, "rpy", task))
        return np.array(pin.Quaternion(R).coeffs())
    if quaternion is not None:
        return _vec(quaternion, 4, "quaternion [x, y, z, w]", task)
    return None


def _normalised(quat: np.ndarray, task: str) -> np.ndarray:
    norm = float(np.linalg.norm(quat))
    if not norm > 1e-9:
        raise RobotError(f"task {task!r}: the target quaternion [x, y, z, w] must be non-zero")
    return quat / norm


class _FrameTask(Task):
    """Shared parts: the frame, the relative-target offsets and the start anchoring."""

    #: The task has a position part (takes ``offset``) / an orientation part (``offset_rpy``).
    _positional = True
    _rotational = True

    def __init__(
        self,
        robot,
        frame: str | None = None,
        *,
        frame_type: str | None = None,
        offset: _Vector = None,
        offset_rpy: _Vector = None,
        offset_frame: str = "world",
        **kwargs,
    ) -> None:
        name = kwargs.get("name", self.kind)
        self.robot = _robot(robot, self.kind)
        if not isinstance(frame, str):
            raise RobotError(f"task {name!r}: give the `frame` name (e.g. an end-effector link)")
        self.frame, self.frame_type = frame, frame_type
        self.frame_id = robot.frame_id(frame, frame_type)
        pin = _pinocchio()
        if offset_frame not in ("world", "local"):
            raise RobotError(f"task {name!r}: offset_frame must be 'world' or 'local', got "
                             f"{offset_frame!r}")  # fmt: skip
        if offset is not None and not self._positional:
            raise RobotError(f"task {name!r}: an orientation task takes `offset_rpy`, not `offset`")
        if offset_rpy is not None and not self._rotational:
            raise RobotError(f"task {name!r}: a position task takes `offset`, not `offset_rpy`")
        if (offset is not None or offset_rpy is not None) and kwargs.get("target") is not None:
            raise RobotError(f"task {name!r}: give an absolute target or an offset, not both")
        self.offset = np.zeros(3) if offset is None else _vec(offset, 3, "offset", name)
        self.offset_rotation = np.eye(3)
        if offset_rpy is not None:
            self.offset_rotation = pin.rpy.rpyToMatrix(_vec(offset_rpy, 3, "offset_rpy", name))
        self.offset_frame = offset_frame
        self._R_des = np.eye(3)
        self._p_des = np.zeros(0)  # a pose task's target position (a view of its target)
        super().__init__(self.robot, **kwargs)

    @property
    def target_rotation(self) -> np.ndarray:
        """``R_des`` (3, 3), frame to world axes, of a task with an orientation part (the
        identity until its target is set)."""
        return self._R_des

    def __setstate__(self, state: dict) -> None:
        _pinocchio()  # unpickled in a fresh process: no task was built there yet
        self.__dict__.update(state)

    def _anchor(self, config) -> tuple[np.ndarray, np.ndarray]:
        """``(p_des, R_des)`` from the frame's start pose and the offsets."""
        R0, p0 = config.frame_placement(self.frame_id)
        if self.offset_frame == "world":
            return p0 + self.offset, self.offset_rotation @ R0
        return p0 + R0 @ self.offset, R0 @ self.offset_rotation

    def _quat(self, R: np.ndarray) -> np.ndarray:
        return np.array(_pin.Quaternion(R).coeffs())

    def _relative_spec(self) -> dict[str, object]:
        """Offsets, for the spec of a task not yet anchored."""
        if self.target.size:
            return {}
        out: dict[str, object] = {"offset_frame": self.offset_frame}
        if self._positional:
            out["offset"] = self.offset.tolist()
        if self._rotational:
            out["offset_rpy"] = _pinocchio().rpy.matrixToRpy(self.offset_rotation).tolist()
        return out

    def spec(self) -> dict[str, object]:
        typed = {} if self.frame_type is None else {"frame_type": self.frame_type}
        return {**super().spec(), "frame": self.frame, **typed, **self._relative_spec()}


class FramePosition(_FrameTask):
    """World position [m] of a frame's origin: ``e = p_des(t) - p``, ``J = J_lin`` (3, nv)."""

    kind = "frame_position"
    trajectory_dim = 3
    _rotational = False

    @property
    def dim(self) -> int:
        return 3

    def set_target_from(self, config) -> None:
        if self.target.size == 0:
            self.set_target(self._anchor(config)[0], None)

    def value(self, config) -> np.ndarray:
        return config.placement(self.frame_id).translation.copy()

    def error(self, config, t: float) -> np.ndarray:
        p_des = self.target if self.static else self.desired(t)
        return _subtract(p_des, config.frame_arrays(self.frame_id)[2])

    def jacobian(self, config) -> np.ndarray:
        return config.frame_jacobian(self.frame_id)[:3]


class FrameOrientation(_FrameTask):
    """World orientation of a frame: value ``[x, y, z, w]`` (quaternion, 4), ``e = log3(R_des
    R^T)`` [rad] in world axes, ``J = J_ang`` (3, nv). The target is constant."""

    kind = "frame_orientation"
    _positional = False

    def __init__(self, robot, frame: str | None = None, *, rpy: _Vector = None,
                 quaternion: _Vector = None, **kwargs) -> None:  # fmt: skip
        quat = _quaternion(rpy, quaternion, kwargs.get("name", self.kind))
        if quat is not None:
            if kwargs.get("target") is not None:
                raise RobotError(f"task {kwargs.get('name')!r}: give `target` or `rpy`/"
                                 "`quaternion`, not both")  # fmt: skip
            kwargs["target"] = quat
        super().__init__(robot, frame, **kwargs)

    @property
    def dim(self) -> int:
        return 3

    @property
    def target_size(self) -> int:
        return 4

    def set_target(self, target, target_velocity) -> None:
        quat = _normalised(_vec(target, 4, "target quaternion [x, y, z, w]", self.name),
                           self.name)  # fmt: skip
        super().set_target(quat, target_velocity)
        self._R_des = _pin.Quaternion(quat).matrix()

    def set_target_from(self, config) -> None:
        if self.target.size == 0:
            self.set_target(self._quat(self._anchor(config)[1]), None)

    def value(self, config) -> np.ndarray:
        return self._quat(config.placement(self.frame_id).rotation)

    def error(self, config, t: float) -> np.ndarray:
        # np.dot: the same BLAS product as ``@``, with less overhead per call
        return log3_into(self._R_des.dot(config.frame_arrays(self.frame_id)[1]), np.empty(3))

    def jacobian(self, config) -> np.ndarray:
        return config.frame_jacobian(self.frame_id)[3:]


class FramePose(_FrameTask):
    """World pose of a frame: value ``[p; x, y, z, w]`` (7), ``e = [p_des(t) - p; log3(R_des
    R^T)]`` ([m; rad], 6), ``J = [J_lin; J_ang]`` (6, nv).

    ``tolerance`` is one number for both parts or ``{"position": m, "orientation": rad}``;
    :attr:`tolerance` is then the smaller one (a 6-D norm below it meets both), and
    :meth:`error_parts` and :meth:`met` judge the parts separately.
    """

    kind = "frame_pose"
    trajectory_dim = 3

    def __init__(
        self,
        robot,
        frame: str | None = None,
        *,
        position: _Vector = None,
        rpy: _Vector = None,
        quaternion: _Vector = None,
        tolerance: float | Mapping[str, float] = 1e-3,
        **kwargs,
    ) -> None:
        name = kwargs.get("name", self.kind)
        if isinstance(tolerance, Mapping):
            extra = sorted(set(tolerance) - {"position", "orientation"})
            if extra or len(tolerance) != 2:
                raise RobotError(f"task {name!r}: tolerance must be a number or {{position = m, "
                                 f"orientation = rad}}, got {dict(tolerance)!r}")  # fmt: skip
            self.position_tolerance = float(tolerance["position"])
            self.orientation_tolerance = float(tolerance["orientation"])
        else:
            self.position_tolerance = self.orientation_tolerance = float(tolerance)
        if not (self.position_tolerance > 0 and self.orientation_tolerance > 0):
            raise RobotError(f"task {name!r}: tolerances must be > 0, got {tolerance!r}")
        quat = _quaternion(rpy, quaternion, name)
        if (position is None) != (quat is None):
            raise RobotError(f"task {name!r}: an absolute pose needs both `position` and "
                             "`rpy` (or `quaternion`)")  # fmt: skip
        if position is not None:
            if kwargs.get("target") is not None:
                raise RobotError(f"task {name!r}: give `target` or `position` + `rpy`, not both")
            assert quat is not None  # both or neither, checked above
            kwargs["target"] = np.concatenate((_vec(position, 3, "position", name), quat))
        super().__init__(robot, frame,
                         tolerance=min(self.position_tolerance, self.orientation_tolerance),
                         **kwargs)  # fmt: skip

    @property
    def dim(self) -> int:
        return 6

    @property
    def target_size(self) -> int:
        return 7

    def set_target(self, target, target_velocity) -> None:
        value = _vec(target, 7, "target [x, y, z, qx, qy, qz, qw]", self.name)
        value[3:] = _normalised(value[3:], self.name)
        super().set_target(value, target_velocity)
        self._R_des = _pin.Quaternion(value[3:]).matrix()
        self._p_des = self.target[:3]

    def set_target_from(self, config) -> None:
        if self.target.size == 0:
            p, R = self._anchor(config)
            self.set_target(np.concatenate((p, self._quat(R))), None)

    def value(self, config) -> np.ndarray:
        M = config.placement(self.frame_id)
        return np.concatenate((M.translation, self._quat(M.rotation)))

    def error(self, config, t: float) -> np.ndarray:
        _, Rt, p = config.frame_arrays(self.frame_id)
        e = np.empty(6)
        p_des = self._p_des if self.trajectory is None else self.trajectory.position(t)
        _subtract(p_des, p, out=e[:3])
        # np.dot: the same BLAS product as ``@``, with less overhead per call
        log3_into(self._R_des.dot(Rt), e[3:])
        return e

    def jacobian(self, config) -> np.ndarray:
        return config.frame_jacobian(self.frame_id)

    @property
    def parts(self) -> dict[str, tuple[slice, float]]:
        """Position [m] and orientation [rad], each against its own tolerance."""
        return {"position": (slice(0, 3), self.position_tolerance),
                "orientation": (slice(3, 6), self.orientation_tolerance)}  # fmt: skip

    def error_parts(self, config, t: float) -> tuple[float, float]:
        """``(|e_position| [m], |e_orientation| [rad])`` at ``t``."""
        e = self.error(config, t)
        return float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))

    def met(self, config, t: float) -> bool:
        """Both parts within their tolerances."""
        position, orientation = self.error_parts(config, t)
        return position <= self.position_tolerance and orientation <= self.orientation_tolerance

    def spec(self) -> dict[str, object]:
        return {
            **super().spec(),
            "tolerance": {
                "position": self.position_tolerance,
                "orientation": self.orientation_tolerance,
            },
        }
