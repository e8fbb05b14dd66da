"""The task interface: ``sigma = f(q)`` with its Jacobian and a (possibly moving) target.

A task reads the :class:`~hqp_compare.robots.Configuration` of the step (kinematics computed
once per step) and gives its error ``e = sigma_des(t) (-) sigma(q)`` and its Jacobian ``J``
(``m x nv``) such that ``d sigma / dt = J v`` along ``q (+) v dt``. A target moves linearly when
``target_velocity`` is given: ``sigma_des(t) = target + target_velocity t``; the CLIK law then
feeds forward ``sigma_dot_des = target_velocity`` (paper eq. 4): ``v = sigma_dot_des + gain e``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar, Generic, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from ..errors import RobotError
from ..robots.base import Configuration, Robot

ConfigT = TypeVar("ConfigT", bound=Configuration)


class Task(ABC, Generic[ConfigT]):
    """A task of dimension ``dim`` on a robot, reading configurations of type ``ConfigT``.

    Parameters
    ----------
    robot
        The robot the task acts on.
    name
        Label used in tables.
    target
        Desired value ``sigma_des`` at ``t = 0``, shape ``(target_size,)``; ``None`` to set it
        later with :meth:`set_target`.
    gain
        CLIK gain ``lambda > 0`` [1/s].
    tolerance
        Error norm under which the task counts as met (task units).
    target_velocity
        Constant rate of the target, shape ``(dim,)`` (default zero: regulation).
    """

    kind: ClassVar[str] = ""

    def __init__(
        self,
        robot: Robot,
        name: str,
        target: ArrayLike | None = None,
        gain: float = 1.0,
        tolerance: float = 1e-3,
        target_velocity: ArrayLike | None = None,
    ) -> None:
        self.robot = robot
        self.name = name
        if not gain > 0:
            raise RobotError(f"task {name!r}: gain must be > 0, got {gain!r}")
        if not tolerance > 0:
            raise RobotError(f"task {name!r}: tolerance must be > 0, got {tolerance!r}")
        self.gain = float(gain)
        self.tolerance = float(tolerance)
        self.target = np.zeros(0)
        self.target_velocity = np.zeros(0)
        if target is not None:
            self.set_target(target, target_velocity)

    def set_target(self, target: ArrayLike, target_velocity: ArrayLike | None) -> None:
        """Set ``sigma_des(0)`` (``target_size`` values) and its rate (``dim`` values, default
        zero); a task built without a target gets it here (e.g. from its value at ``q0``)."""
        value = np.atleast_1d(np.asarray(target, dtype=float))
        if value.shape != (self.target_size,):
            raise RobotError(f"task {self.name!r}: target must have {self.target_size} values")
        rate = np.zeros(self.dim) if target_velocity is None else target_velocity
        rate = np.atleast_1d(np.asarray(rate, dtype=float))
        if rate.shape != (self.dim,):
            raise RobotError(f"task {self.name!r}: target_velocity must have {self.dim} values")
        if self.target_size != self.dim and np.any(rate):
            raise RobotError(f"task {self.name!r}: a moving target needs nq = nv")
        self.target, self.target_velocity = value, rate

    @property
    @abstractmethod
    def dim(self) -> int:
        """Task dimension ``m`` (rows of the Jacobian)."""

    @property
    def target_size(self) -> int:
        """Entries of ``target`` (``dim``, or ``nq`` for a configuration-valued target)."""
        return self.dim

    @abstractmethod
    def value(self, config: ConfigT) -> np.ndarray:
        """``sigma = f(q)``, shape ``(target_size,)``."""

    @abstractmethod
    def jacobian(self, config: ConfigT) -> np.ndarray:
        """``J``, shape ``(m, nv)``."""

    def desired(self, t: float) -> np.ndarray:
        """``sigma_des(t)``, shape ``(target_size,)``."""
        return self.target + self.target_velocity * t

    def error(self, config: ConfigT, t: float) -> np.ndarray:
        """``e = sigma_des(t) - sigma(q)``, shape ``(m,)``."""
        return self.desired(t) - self.value(config)

    def spec(self) -> dict[str, object]:
        """Parameters that rebuild this task through :func:`~hqp_compare.tasks.make_task`."""
        return {
            "kind": self.kind,
            "name": self.name,
            "target": self.target.tolist(),
            "gain": self.gain,
            "tolerance": self.tolerance,
            "target_velocity": self.target_velocity.tolist(),
        }
