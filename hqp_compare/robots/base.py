"""The robot interface every model implements, and the configuration a step reads.

A robot has ``nq`` configuration coordinates and ``nv`` velocity coordinates (``nq = nv`` for
revolute and prismatic chains; a free-flyer base adds one (its unit quaternion), a continuous
joint one (cos, sin)). Configurations move on the robot's configuration space through
:meth:`Robot.integrate` and are compared through :meth:`Robot.difference`, both exact on that
space. Limits: joint velocities ``|v_j| <= velocity_limit_j`` (``inf``: unlimited) and
configuration coordinates in ``[position_lower, position_upper]`` where
``position_limited`` says the limit is meaningful.

A :class:`Configuration` holds the kinematics of one ``q``, computed once per step; every task
reads it and none recomputes forward kinematics.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ..errors import RobotError


class Configuration:
    """The kinematic state of ``robot`` at ``q`` (shape ``(nq,)``), computed once per step."""

    __slots__ = ("robot", "q")

    def __init__(self, robot: Robot, q: np.ndarray) -> None:
        self.robot = robot
        self.q = q


class Robot(ABC):
    """A kinematic model: dimensions, names, configuration-space operations and limits.

    Attributes
    ----------
    nq, nv
        Numbers of configuration and velocity coordinates.
    joint_names
        One name per velocity coordinate, shape ``(nv,)`` (a multi-DoF joint repeats its name
        with a suffix).
    velocity_limit
        ``|v_j|`` bound per velocity coordinate [rad/s or m/s], shape ``(nv,)``; ``inf`` where
        unlimited.
    position_lower, position_upper
        Configuration bounds, shape ``(nq,)`` (meaningful only where ``position_limited``).
    position_limited
        Velocity coordinates whose joint has a meaningful position limit, shape ``(nv,)``.
    """

    nq: int
    nv: int
    joint_names: tuple[str, ...]
    #: Velocity and configuration indices of the position-limited coordinates (aligned), where
    #: they differ (``nq != nv``); None: the ``position_limited`` coordinates of both.
    limited_v_index: np.ndarray | None = None
    limited_q_index: np.ndarray | None = None
    velocity_limit: np.ndarray
    position_lower: np.ndarray
    position_upper: np.ndarray
    position_limited: np.ndarray

    @abstractmethod
    def neutral(self) -> np.ndarray:
        """The model's neutral configuration, shape ``(nq,)``."""

    def reference(self, name: str | None = None) -> np.ndarray:
        """A named reference configuration (``(nq,)``); ``None``: the default one (here the
        neutral configuration; URDF robots read theirs from the SRDF)."""
        if name is None:
            return self.neutral()
        raise RobotError(f"{type(self).__name__} has no reference configuration {name!r}: give "
                         "the configuration as numbers")  # fmt: skip

    @abstractmethod
    def integrate(self, q: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
        """``q (+) v dt``: the configuration reached from ``q`` at constant velocity ``v``
        (shape ``(nv,)``) after ``dt`` seconds, shape ``(nq,)``."""

    @abstractmethod
    def difference(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """``q1 (-) q0``: the velocity (shape ``(nv,)``) that takes ``q0`` to ``q1`` in 1 s."""

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        """One name per configuration coordinate, shape ``(nq,)``: the :attr:`joint_names` on
        a vector space (robots with curved joints override it)."""
        if self.nq != self.nv:
            raise NotImplementedError(f"{type(self).__name__} has nq != nv: name its coordinates")
        return self.joint_names

    def check_configuration(self, q: np.ndarray) -> np.ndarray:
        """``q`` as a configuration of this robot (on a vector space: as it is; robots with
        quaternions normalise them, and refuse ones far from unit norm)."""
        return q

    def difference_jacobian(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """``d(q1 (-) q0) / d q0`` along ``q0 (+) v``, shape ``(nv, nv)``: ``-I`` on a vector
        space (robots with curved joints override it)."""
        return -np.eye(self.nv)

    @abstractmethod
    def configuration(self, q: np.ndarray) -> Configuration:
        """The kinematics of ``q`` (shape ``(nq,)``), for the tasks of one step."""

    @abstractmethod
    def spec(self) -> dict[str, object]:
        """A small JSON-ready description that rebuilds this robot (in a worker process)."""
