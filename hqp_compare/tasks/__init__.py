"""Tasks: the interface, the task kinds, and the vocabulary of scenario files."""

from .base import Task
from .kinds import POOL_ALIASES, TASK_KINDS, make_task
from .planar import Orientation, PointPosition
from .posture import Posture

__all__ = [
    "POOL_ALIASES",
    "TASK_KINDS",
    "Orientation",
    "PointPosition",
    "Posture",
    "Task",
    "make_task",
]
