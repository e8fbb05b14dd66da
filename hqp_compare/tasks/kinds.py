"""The task vocabulary shared by scenario files and the random suites: kind name -> class.

``make_task(robot, kind, **params)`` builds a task of a kind on a robot: ``position`` and
``orientation`` on the planar arm; ``frame_position``, ``frame_orientation``, ``frame_pose``,
``frame_position_axes``, ``axis_alignment``, ``relative_position``, ``relative_pose``,
``com`` and ``joints`` on a URDF robot (:class:`~hqp_compare.robots.PinocchioRobot`);
``posture`` on both; the inequality kinds (:mod:`~hqp_compare.tasks.inequality`)
``frame_bounds``, ``frame_plane``, ``obstacle``, ``com_support``, ``joint_range`` on a URDF
robot and ``keep_out`` on the planar arm. The random suites draw
their stacks from the same kinds; the names their pools used before (``ee_position``,
``ee_orientation``, ``point_position``) stay accepted as aliases of a kind and a link choice.
"""

from __future__ import annotations

from ..errors import RobotError
from ..robots.base import Robot
from .base import Task
from .com import CenterOfMass
from .frame import FrameOrientation, FramePose, FramePosition
from .frame_axes import AxisAlignment, FramePositionAxes
from .frame_region import FrameBounds, FramePlane
from .joint_range import JointRange
from .joints import Joints
from .obstacle import KeepOut, Obstacle
from .planar import Orientation, PointPosition
from .posture import Posture
from .relative import RelativePose, RelativePosition
from .support import SupportPolygon

#: Task kinds by name.
TASK_KINDS: dict[str, type[Task]] = {
    cls.kind: cls
    for cls in (
        PointPosition,
        Orientation,
        Posture,
        FramePosition,
        FrameOrientation,
        FramePose,
        FramePositionAxes,
        AxisAlignment,
        RelativePosition,
        RelativePose,
        CenterOfMass,
        Joints,
        FrameBounds,
        FramePlane,
        Obstacle,
        KeepOut,
        SupportPolygon,
        JointRange,
    )  # fmt: skip
}

#: Old random-pool names: alias -> (kind, link choice); ``"end"`` is the end effector,
#: ``"inner"`` a link drawn per case.
POOL_ALIASES: dict[str, tuple[str, str]] = {
    "ee_position": ("position", "end"),
    "ee_orientation": ("orientation", "end"),
    "point_position": ("position", "inner"),
}


def make_task(robot: Robot, kind: str, **params) -> Task:
    """Build a task of a given ``kind`` (one of :data:`TASK_KINDS`) on ``robot``."""
    try:
        cls = TASK_KINDS[kind]
    except KeyError:
        raise RobotError(f"unknown task kind {kind!r}; choose from {sorted(TASK_KINDS)}") from None
    return cls(robot, **params)
