"""A planar serial arm of revolute joints (the paper's case study is 6 links of 1 m)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..errors import RobotError
from ..kernels import backend, planar_clik
from .base import Configuration, Robot


class PlanarArm(Robot):
    """Planar n-link arm; joint ``i`` rotates link ``i`` relative to link ``i - 1``.

    The end of link ``k`` (``k = 1..n``, 1-based) is at::

        p_k(q) = sum_{i=1..k} l_i [cos(phi_i), sin(phi_i)],   phi_i = q_1 + ... + q_i

    ``nq = nv = n``; the configuration space is a vector space (``q (+) v dt = q + v dt``). The
    arm itself has no limits (``inf``); a case's ``[limits]`` give its velocity box.

    Parameters
    ----------
    link_lengths
        Positive link lengths ``l_i`` [m], shape ``(n,)``.
    """

    def __init__(self, link_lengths: ArrayLike) -> None:
        lengths = np.asarray(link_lengths, dtype=float)
        if lengths.ndim != 1 or lengths.size == 0:
            raise RobotError(f"link_lengths must be a non-empty 1-D list, got {link_lengths!r}")
        if not np.all(np.isfinite(lengths)) or np.any(lengths <= 0):
            raise RobotError(f"link lengths must be finite and > 0, got {lengths.tolist()}")
        self.link_lengths = lengths
        n = lengths.size
        self.nq = self.nv = n
        self.joint_names = tuple(f"joint{i + 1}" for i in range(n))
        self.velocity_limit = np.full(n, np.inf)
        self.position_lower = np.full(n, -np.inf)
        self.position_upper = np.full(n, np.inf)
        self.position_limited = np.zeros(n, dtype=bool)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.nv

    def check_link(self, link: int) -> None:
        """Raise :class:`~hqp_compare.errors.RobotError` unless ``1 <= link <= n``."""
        if not 1 <= link <= self.n:
            raise RobotError(f"link must be in 1..{self.n}, got {link}")

    def neutral(self) -> np.ndarray:
        return np.zeros(self.n)

    def integrate(self, q: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
        return q + dt * v

    def difference(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        return q1 - q0

    def configuration(self, q: np.ndarray) -> PlanarConfiguration:
        return PlanarConfiguration(self, q)

    def spec(self) -> dict[str, object]:
        return {"link_lengths": self.link_lengths.tolist()}

    def point(self, q: np.ndarray, link: int) -> np.ndarray:
        """Position [m] of the end of link ``link`` (1-based) at ``q``, shape ``(2,)``."""
        return self.configuration(q).point(link)

    def point_jacobian(self, q: np.ndarray, link: int) -> np.ndarray:
        """Jacobian of :meth:`point`, shape ``(2, n)``; columns beyond ``link`` are zero."""
        return self.configuration(q).point_jacobian(link)

    def is_singular(self, q: np.ndarray, link: int | None = None, tol: float = 1e-3) -> bool:
        """True when the position Jacobian of ``link`` (default the last) loses rank.

        Judged by its smallest singular value relative to the reach ``sum l_i``.
        """
        J = self.point_jacobian(q, self.n if link is None else link)
        s = np.linalg.svd(J, compute_uv=False)
        return bool(s[-1] < tol * self.link_lengths.sum())


class PlanarConfiguration(Configuration):
    """The forward kinematics of a :class:`PlanarArm` at ``q``: the link vectors
    ``l_i (cos phi_i, sin phi_i)``, computed once and shared by every task, by the kernels of
    :mod:`hqp_compare.kernels.planar_clik` (compiled with the numba backend, their Python
    source with the numpy one), the same code as the simulator's compiled step."""

    __slots__ = ("lc", "ls", "_kernels")
    robot: PlanarArm

    def __init__(self, arm: PlanarArm, q: np.ndarray) -> None:
        q = np.asarray(q, dtype=float)
        super().__init__(arm, q)
        self._kernels = _planar_kernels()
        n = arm.n
        self.lc, self.ls = np.empty(n), np.empty(n)
        self._kernels[0](q, arm.link_lengths, self.lc, self.ls)

    def point(self, link: int) -> np.ndarray:
        """Position [m] of the end of link ``link`` (1-based), shape ``(2,)``."""
        self.robot.check_link(link)
        out = np.empty(2)
        self._kernels[1](self.lc, self.ls, link, out)
        return out

    def point_jacobian(self, link: int) -> np.ndarray:
        """Jacobian of :meth:`point`, shape ``(2, n)``; columns beyond ``link`` are zero.

        Column ``j <= link``: ``sum_{i=j..link} l_i [-sin(phi_i), cos(phi_i)]``.
        """
        self.robot.check_link(link)
        J = np.empty((2, self.robot.n))
        self._kernels[2](self.lc, self.ls, link, J, 0)
        return J

    def angle(self, link: int) -> float:
        """Absolute angle [rad] of link ``link``: ``q_1 + ... + q_link``."""
        self.robot.check_link(link)
        return float(self.q[:link].sum())


def _planar_kernels() -> tuple:
    """``(link_vectors, link_end, link_end_jacobian)`` of the current backend."""
    kernels = (planar_clik.link_vectors, planar_clik.link_end, planar_clik.link_end_jacobian)
    if backend.get_backend() == "numba":
        return tuple(k.compiled for k in kernels)
    return tuple(k.py_func for k in kernels)
