"""Tasks: the interface, the task kinds, and the vocabulary of scenario files."""

from .base import Task
from .com import CenterOfMass
from .frame import FrameOrientation, FramePose, FramePosition
from .joints import Joints
from .kinds import POOL_ALIASES, TASK_KINDS, make_task
from .planar import Orientation, PointPosition
from .posture import Posture
from .trajectory import Circle, Line, Trajectory, make_trajectory

__all__ = [
    "POOL_ALIASES",
    "TASK_KINDS",
    "CenterOfMass",
    "Circle",
    "FrameOrientation",
    "FramePose",
    "FramePosition",
    "Joints",
    "Line",
    "Orientation",
    "PointPosition",
    "Posture",
    "Task",
    "Trajectory",
    "make_task",
    "make_trajectory",
]
