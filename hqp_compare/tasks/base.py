"""The task interface: ``sigma = f(q)`` with its Jacobian and a (possibly moving) target.

A task reads the :class:`~hqp_compare.robots.Configuration` of the step (kinematics computed
once per step) and gives its error ``e = sigma_des(t) (-) sigma(q)`` and its Jacobian ``J``
(``m x nv``) such that ``d sigma / dt = J v`` along ``q (+) v dt``. A target moves linearly when
``target_velocity`` is given: ``sigma_des(t) = target + target_velocity t``; a position task may
instead follow a :mod:`~hqp_compare.tasks.trajectory` (a line or a circle) anchored at its
target. The CLIK law feeds forward ``sigma_dot_des(t)`` (:meth:`Task.desired_velocity`, paper
eq. 4): ``v = sigma_dot_des(t) + gain e``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import ClassVar, Generic, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from ..errors import RobotError
from ..robots.base import Configuration, Robot
from .trajectory import Trajectory, check_trajectory, make_trajectory

ConfigT = TypeVar("ConfigT", bound=Configuration)


class Task(ABC, Generic[ConfigT]):
    """A task of dimension ``dim``.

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
    trajectory
        A line or circle spec (:mod:`~hqp_compare.tasks.trajectory`) for the task's position
        entries, anchored at the target; only kinds with a :attr:`trajectory_dim` take one.
    """

    kind: ClassVar[str] = ""
    #: True for the rows ``s_lo <= s(q) <= s_hi`` of an :mod:`~hqp_compare.tasks.inequality`
    #: task; False for an equality task ``e -> 0``.
    inequality: ClassVar[bool] = False
    #: Entries of the target that a trajectory moves (the leading ones); None: no trajectory.
    trajectory_dim: ClassVar[int | None] = None

    def __init__(
        self,
        robot: Robot,
        name: str,
        target: Sequence[float] | float | None = None,
        gain: float = 1.0,
        tolerance: float = 1e-3,
        target_velocity: Sequence[float] | float | None = None,
        trajectory: Mapping[str, object] | None = None,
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
        self._rate = np.zeros(0)
        self.static = True
        #: The trajectory followed by the target (None: ``target + target_velocity t``).
        self.trajectory: Trajectory | None = None
        self._trajectory_spec = None if trajectory is None else dict(trajectory)
        if self._trajectory_spec is not None:
            dim = self.trajectory_dim
            if dim is None:
                raise RobotError(f"task {name!r}: kind {self.kind!r} takes no trajectory")
            check_trajectory(self._trajectory_spec, dim, f"task {name!r}")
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
            raise RobotError(
                f"task {self.name!r}: its {self.target_size} target values cannot move at a "
                f"constant rate of {self.dim} values: give a trajectory, or no target_velocity"
            )
        if self._trajectory_spec is not None and np.any(rate):
            raise RobotError(
                f"task {self.name!r}: give a trajectory or a target_velocity, not both"
            )
        self.target, self._rate = value, rate
        #: The target never moves (``desired(t) = target``): a fast path for the tasks.
        self.static = self._trajectory_spec is None and not np.any(rate)
        if self._trajectory_spec is not None:
            start = value[: self.trajectory_dim]
            self.trajectory = make_trajectory(self._trajectory_spec, start, f"task {self.name!r}")

    def set_target_from(self, config: ConfigT) -> None:
        """Give a task built without a target its target from the start configuration: here
        ``sigma_des = sigma(q0)``; tasks with a relative target (an offset) override this. A
        task that already has a target keeps it."""
        if self.target.size == 0:
            self.set_target(self.value(config), None)

    @property
    def target_velocity(self) -> np.ndarray:
        """The constant rate ``sigma_dot_des``, ``(dim,)``; raises for a trajectory whose rate
        varies (read :meth:`desired_velocity` then)."""
        if self.trajectory is None:
            return self._rate
        if not self.trajectory.constant:
            raise RobotError(f"task {self.name!r}: its desired velocity varies along its "
                             "trajectory: read desired_velocity(t)")  # fmt: skip
        return self.desired_velocity(0.0)

    @property
    def parts(self) -> dict[str, tuple[slice, float]]:
        """Parts of the error judged against tolerances of their own, ``name -> (rows of e,
        tolerance)`` (empty: the whole ``||e||`` against :attr:`tolerance`)."""
        return {}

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
        if self.trajectory is None:
            if self._rate.shape != self.target.shape:  # nq != nv: such a target never moves
                return self.target.copy()
            return self.target + self._rate * t
        p = self.trajectory.position(t)
        return p if p.size == self.target.size else np.concatenate((p, self.target[p.size :]))

    def desired_velocity(self, t: float) -> np.ndarray:
        """``sigma_dot_des(t)``, the feed-forward of the CLIK law, shape ``(dim,)``."""
        if self.trajectory is None:
            return self._rate
        v = self.trajectory.velocity(t)
        return v if v.size == self.dim else np.concatenate((v, np.zeros(self.dim - v.size)))

    def error(self, config: ConfigT, t: float) -> np.ndarray:
        """``e = sigma_des(t) - sigma(q)``, shape ``(m,)``."""
        return self.desired(t) - self.value(config)

    def spec(self) -> dict[str, object]:
        """Parameters that rebuild this task through :func:`~hqp_compare.tasks.make_task` (no
        ``target`` while it has none)."""
        out: dict[str, object] = {"kind": self.kind, "name": self.name}
        if self.target.size:
            out["target"] = self.target.tolist()
        out.update(gain=self.gain, tolerance=self.tolerance)
        if self.trajectory is not None:
            out["trajectory"] = self.trajectory.spec()
        elif self._trajectory_spec is not None:  # not anchored yet
            out["trajectory"] = dict(self._trajectory_spec)
        else:
            out["target_velocity"] = self._rate.tolist()
        return out
