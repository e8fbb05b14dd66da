"""Task functions ``sigma = f(q)`` with analytic Jacobians and (possibly moving) targets.

A target moves linearly when ``target_velocity`` is given:
``sigma_des(t) = target + target_velocity * t``; the CLIK law then feeds forward
``sigma_dot_des = target_velocity`` (paper eq. 4): ``v = sigma_dot_des + gain * e``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np

from ..errors import RobotError
from .planar_arm import PlanarArm


class Task(ABC):
    """A task of dimension ``dim`` on a robot.

    Parameters
    ----------
    name
        Label used in tables.
    target
        Desired value ``sigma_des`` at ``t = 0``, shape ``(dim,)``.
    gain
        CLIK gain ``lambda > 0`` [1/s].
    tolerance
        Error norm under which the task counts as met (task units).
    target_velocity
        Constant rate of the target, shape ``(dim,)`` (default zero: regulation).
    """

    kind: str = ""

    def __init__(
        self,
        name: str,
        target: Sequence[float] | float,
        gain: float,
        tolerance: float = 1e-3,
        target_velocity: Sequence[float] | float | None = None,
    ) -> None:
        self.name = name
        self.target = np.atleast_1d(np.asarray(target, dtype=float))
        if self.target.shape != (self.dim,):
            raise RobotError(f"task {name!r}: target must have {self.dim} values")
        rate = np.zeros(self.dim) if target_velocity is None else target_velocity
        self.target_velocity = np.atleast_1d(np.asarray(rate, dtype=float))
        if self.target_velocity.shape != (self.dim,):
            raise RobotError(f"task {name!r}: target_velocity must have {self.dim} values")
        if not gain > 0:
            raise RobotError(f"task {name!r}: gain must be > 0, got {gain!r}")
        if not tolerance > 0:
            raise RobotError(f"task {name!r}: tolerance must be > 0, got {tolerance!r}")
        self.gain = float(gain)
        self.tolerance = float(tolerance)

    @property
    @abstractmethod
    def dim(self) -> int:
        """Task dimension ``m``."""

    @abstractmethod
    def value(self, q: np.ndarray) -> np.ndarray:
        """``sigma = f(q)``, shape ``(m,)``."""

    @abstractmethod
    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """``J = df/dq``, shape ``(m, n)``."""

    def desired(self, t: float) -> np.ndarray:
        """``sigma_des(t)``, shape ``(m,)``."""
        return self.target + self.target_velocity * t

    def error(self, q: np.ndarray, t: float) -> np.ndarray:
        """``e = sigma_des(t) - sigma(q)``, shape ``(m,)``."""
        return self.desired(t) - self.value(q)

    def spec(self) -> dict[str, object]:
        """Parameters that rebuild this task through :func:`make_task`."""
        return {
            "kind": self.kind,
            "name": self.name,
            "target": self.target.tolist(),
            "gain": self.gain,
            "tolerance": self.tolerance,
            "target_velocity": self.target_velocity.tolist(),
        }


class PointPosition(Task):
    """Planar position [m] of the end of link ``link`` (the end effector when ``link = n``)."""

    kind = "position"

    def __init__(self, arm: PlanarArm, link: int | None = None, **kwargs) -> None:
        self.arm = arm
        self.link = arm.n if link is None else int(link)
        arm._check_link(self.link)
        super().__init__(**kwargs)

    @property
    def dim(self) -> int:
        return 2

    def value(self, q: np.ndarray) -> np.ndarray:
        return self.arm.point(q, self.link)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        return self.arm.point_jacobian(q, self.link)

    def spec(self) -> dict[str, object]:
        return {**super().spec(), "link": self.link}


class Orientation(Task):
    """Absolute angle [rad] of link ``link``: ``q_1 + ... + q_link`` (end effector by default).

    The error is wrapped to ``(-pi, pi]``, the shortest rotation to the target.
    """

    kind = "orientation"

    def __init__(self, arm: PlanarArm, link: int | None = None, **kwargs) -> None:
        self.arm = arm
        self.link = arm.n if link is None else int(link)
        arm._check_link(self.link)
        self._J = np.zeros((1, arm.n))
        self._J[0, : self.link] = 1.0
        self._J.flags.writeable = False  # constant: returned as is, strategies cache it
        super().__init__(**kwargs)

    @property
    def dim(self) -> int:
        return 1

    def value(self, q: np.ndarray) -> np.ndarray:
        return np.array([q[: self.link].sum()])

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """The constant ``[1 .. 1 0 .. 0]``, shape ``(1, n)`` (read-only, the same array)."""
        return self._J

    def error(self, q: np.ndarray, t: float) -> np.ndarray:
        raw = super().error(q, t)
        return raw - 2 * np.pi * np.round(raw / (2 * np.pi))

    def spec(self) -> dict[str, object]:
        return {**super().spec(), "link": self.link}


class Posture(Task):
    """Joint posture [rad]: ``sigma = q``, ``J = I`` (usually the lowest priority)."""

    kind = "posture"

    def __init__(self, arm: PlanarArm, **kwargs) -> None:
        self.arm = arm
        self._J = np.eye(arm.n)
        self._J.flags.writeable = False  # constant: returned as is, strategies cache it
        super().__init__(**kwargs)

    @property
    def dim(self) -> int:
        return self.arm.n

    def value(self, q: np.ndarray) -> np.ndarray:
        return q.copy()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """The constant identity, shape ``(n, n)`` (read-only, the same array)."""
        return self._J


TASK_KINDS: dict[str, type[Task]] = {cls.kind: cls for cls in (PointPosition, Orientation, Posture)}


def make_task(arm: PlanarArm, kind: str, **params) -> Task:
    """Build a task of a given ``kind`` (one of :data:`TASK_KINDS`) on ``arm``."""
    try:
        cls = TASK_KINDS[kind]
    except KeyError:
        raise RobotError(f"unknown task kind {kind!r}; choose from {sorted(TASK_KINDS)}") from None
    return cls(arm, **params)
