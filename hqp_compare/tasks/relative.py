"""Tasks on one frame relative to another: the hands of a dual arm or a humanoid.

Frame ``A`` (``frame``) relative to frame ``B`` (``relative_to``), both world placements
``(R_A, p_A)``, ``(R_B, p_B)``, expressed in ``B``'s axes:

- ``p_rel = R_B^T (p_A - p_B)`` [m], ``R_rel = R_B^T R_A``;
- with ``R_dot = [w]x R``: ``p_rel_dot = R_B^T (J_A,lin - J_B,lin + [p_A - p_B]x J_B,ang) v``
  and ``R_rel_dot = [w_rel]x R_rel``, ``w_rel = R_B^T (J_A,ang - J_B,ang) v``.

``relative_position``: ``e = p_des - p_rel`` (3), ``J`` the first expression (3, nv), the
value's exact derivative. ``relative_pose``: ``e = [p_des - p_rel; log3(R_des R_rel^T)]``
([m; rad], 6), ``J = [J_p; J_w]`` (6, nv), like ``frame_pose`` in ``B``'s axes (the same
``log3`` convention: ``|e_orientation|`` decays exactly under ``w_rel = gain e``). Targets:
absolute in ``B``'s axes (``target`` / ``position`` + ``rpy``), or the relative placement at
the start plus ``offset`` / ``offset_rpy`` (composed in ``offset_frame``, where ``"world"``
means ``B``'s axes), the default: hold the start's relative placement.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from ..errors import RobotError
from .frame import FramePose, FramePosition, _robot, log3_into
from .frame_axes import _skew


class _Relative:
    """The frame ``relative_to`` and the relative placement and Jacobian."""

    kind: ClassVar[str]
    frame_id: int

    def __init__(self, robot, frame: str | None = None, *, relative_to: str | None = None,
                 frame_type: str | None = None, **kwargs) -> None:  # fmt: skip
        name = kwargs.get("name", self.kind)
        if not isinstance(relative_to, str):
            raise RobotError(f"task {name!r}: give `relative_to`, the frame the position of "
                             "`frame` is taken from (e.g. the other hand)")  # fmt: skip
        self.relative_to = relative_to
        self.relative_id = _robot(robot, self.kind).frame_id(relative_to)
        if isinstance(frame, str) and robot.frame_id(frame, frame_type) == self.relative_id:
            raise RobotError(f"task {name!r}: `frame` and `relative_to` are the same frame")
        super().__init__(robot, frame, frame_type=frame_type, **kwargs)  # type: ignore[call-arg]

    def _relative(self, config) -> tuple[np.ndarray, np.ndarray]:
        """``(R_rel, p_rel)``."""
        A, B = config.placement(self.frame_id), config.placement(self.relative_id)
        return B.rotation.T @ A.rotation, B.rotation.T @ (A.translation - B.translation)

    def _anchor(self, config) -> tuple[np.ndarray, np.ndarray]:
        R0, p0 = self._relative(config)
        if self.offset_frame == "world":  # type: ignore[attr-defined]
            return p0 + self.offset, self.offset_rotation @ R0  # type: ignore[attr-defined]
        return p0 + R0 @ self.offset, R0 @ self.offset_rotation  # type: ignore[attr-defined]

    def _relative_jacobian(self, config) -> np.ndarray:
        """``[J_p; J_w]`` (6, nv) of the module docstring."""
        JA, JB = config.frame_jacobian(self.frame_id), config.frame_jacobian(self.relative_id)
        A, B = config.placement(self.frame_id), config.placement(self.relative_id)
        lever = _skew(A.translation - B.translation)
        Rt = B.rotation.T
        return np.vstack((Rt @ (JA[:3] - JB[:3] + lever @ JB[3:]), Rt @ (JA[3:] - JB[3:])))

    def spec(self) -> dict[str, object]:
        return {**super().spec(), "relative_to": self.relative_to}  # type: ignore[misc]


class RelativePosition(_Relative, FramePosition):
    """``frame``'s origin in ``relative_to``'s axes [m]: ``e = p_des - p_rel``, ``J`` (3, nv)."""

    kind = "relative_position"
    trajectory_dim: ClassVar[int | None] = None  # type: ignore[assignment]  # no trajectory

    def value(self, config) -> np.ndarray:
        return self._relative(config)[1]

    def error(self, config, t: float) -> np.ndarray:
        return self.target - self._relative(config)[1]

    def jacobian(self, config) -> np.ndarray:
        return self._relative_jacobian(config)[:3]


class RelativePose(_Relative, FramePose):
    """``frame``'s pose in ``relative_to``'s: value ``[p_rel; quaternion]`` (7), ``e`` (6),
    ``J`` (6, nv); tolerances as ``frame_pose``'s."""

    kind = "relative_pose"
    trajectory_dim: ClassVar[int | None] = None  # type: ignore[assignment]  # no trajectory

    def value(self, config) -> np.ndarray:
        R, p = self._relative(config)
        return np.concatenate((p, self._quat(R)))

    def error(self, config, t: float) -> np.ndarray:
        R, p = self._relative(config)
        e = np.empty(6)
        np.subtract(self.target[:3], p, out=e[:3])
        log3_into(self._R_des @ R.T, e[3:])
        return e

    def jacobian(self, config) -> np.ndarray:
        return self._relative_jacobian(config)
