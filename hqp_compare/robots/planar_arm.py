"""A planar serial arm of revolute joints (the paper's case study is 6 links of 1 m)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..errors import RobotError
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
    """The forward kinematics of a :class:`PlanarArm` at ``q``: ``l_i cos(phi_i)``,
    ``l_i sin(phi_i)`` and their prefix sums, computed once and shared by every task."""

    __slots__ = ("lc", "ls", "cx", "cy")
    robot: PlanarArm

    def __init__(self, arm: PlanarArm, q: np.ndarray) -> None:
        q = np.asarray(q, dtype=float)
        super().__init__(arm, q)
        phi = np.cumsum(q)
        self.lc = arm.link_lengths * np.cos(phi)
        self.ls = arm.link_lengths * np.sin(phi)
        self.cx = np.cumsum(self.lc)
        self.cy = np.cumsum(self.ls)

    def point(self, link: int) -> np.ndarray:
        """Position [m] of the end of link ``link`` (1-based), shape ``(2,)``."""
        self.robot.check_link(link)
        return np.array([self.cx[link - 1], self.cy[link - 1]])

    def point_jacobian(self, link: int) -> np.ndarray:
        """Jacobian of :meth:`point`, shape ``(2, n)``; columns beyond ``link`` are zero.

        Column ``j <= link``: ``sum_{i=j..link} l_i [-sin(phi_i), cos(phi_i)]``.
        """
        self.robot.check_link(link)
        J = np.zeros((2, self.robot.n))
        # reverse cumulative sums give sum_{i >= j}
        J[0, :link] = np.cumsum(self.ls[link - 1 :: -1])[::-1]
        np.negative(J[0, :link], out=J[0, :link])
        J[1, :link] = np.cumsum(self.lc[link - 1 :: -1])[::-1]
        return J

    def angle(self, link: int) -> float:
        """Absolute angle [rad] of link ``link``: ``q_1 + ... + q_link``."""
        self.robot.check_link(link)
        return float(self.q[:link].sum())
