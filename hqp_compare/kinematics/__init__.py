"""Robots and tasks: forward kinematics, task functions and their analytic Jacobians."""

from .planar_arm import PlanarArm
from .tasks import TASK_KINDS, Orientation, PointPosition, Posture, Task, make_task

__all__ = [
    "TASK_KINDS",
    "Orientation",
    "PlanarArm",
    "PointPosition",
    "Posture",
    "Task",
    "make_task",
]
