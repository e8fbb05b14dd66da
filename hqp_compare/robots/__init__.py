"""Robots: the model interface, the configuration a step reads, and the models.

The URDF robots (:class:`PinocchioRobot`, :func:`load_robot`, :func:`load_urdf`,
:func:`robot_from_spec`, :func:`known_robots`) import pinocchio, so they are exported lazily:
``import hqp_compare.robots`` stays light until one of them is used.
"""

from __future__ import annotations

import importlib

from .base import Configuration, Robot
from .planar_arm import PlanarArm, PlanarConfiguration

_LAZY = {
    "PinocchioRobot": "pinocchio_robot",
    "PinocchioConfiguration": "pinocchio_robot",
    "load_robot": "catalog",
    "load_urdf": "catalog",
    "robot_from_spec": "catalog",
    "known_robots": "catalog",
}

__all__ = ["Configuration", "PlanarArm", "PlanarConfiguration", "Robot", *sorted(_LAZY)]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
