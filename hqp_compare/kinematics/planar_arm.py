"""A planar serial arm of revolute joints (the paper's case study is 6 links of 1 m)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import RobotError


class PlanarArm:
    """Planar n-link arm; joint ``i`` rotates link ``i`` relative to link ``i - 1``.

    The end of link ``k`` (``k = 1..n``, 1-based) is at::

        p_k(q) = sum_{i=1..k} l_i [cos(phi_i), sin(phi_i)],   phi_i = q_1 + ... + q_i

    Parameters
    ----------
    link_lengths
        Positive link lengths ``l_i`` [m], shape ``(n,)``.
    """

    def __init__(self, link_lengths: Sequence[float]) -> None:
        lengths = np.asarray(link_lengths, dtype=float)
        if lengths.ndim != 1 or lengths.size == 0:
            raise RobotError(f"link_lengths must be a non-empty 1-D list, got {link_lengths!r}")
        if not np.all(np.isfinite(lengths)) or np.any(lengths <= 0):
            raise RobotError(f"link lengths must be finite and > 0, got {lengths.tolist()}")
        self.link_lengths = lengths
        self._fk_last: tuple[bytes | None, tuple[np.ndarray, ...]] = (None, ())

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.link_lengths.size

    def _check_link(self, link: int) -> None:
        if not 1 <= link <= self.n:
            raise RobotError(f"link must be in 1..{self.n}, got {link}")

    def _fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``l_i cos(phi_i)``, ``l_i sin(phi_i)`` and their prefix sums at ``q``.

        The last configuration's values are kept, so that several tasks on the same ``q`` (end
        effector and an intermediate link, position and Jacobian) share one evaluation; the key
        is the content of ``q``, never its identity.
        """
        q = np.asarray(q, dtype=float)[: self.n]
        key = q.tobytes()
        last = self._fk_last  # one (key, value) tuple: consistent even across threads
        if key == last[0]:
            return last[1]
        phi = np.cumsum(q)
        lc = self.link_lengths[: q.size] * np.cos(phi)
        ls = self.link_lengths[: q.size] * np.sin(phi)
        value = (lc, ls, np.cumsum(lc), np.cumsum(ls))
        self._fk_last = (key, value)
        return value

    def point(self, q: np.ndarray, link: int) -> np.ndarray:
        """Position [m] of the end of link ``link`` (1-based), shape ``(2,)``."""
        self._check_link(link)
        _, _, cx, cy = self._fk(q)
        return np.array([cx[link - 1], cy[link - 1]])

    def point_jacobian(self, q: np.ndarray, link: int) -> np.ndarray:
        """Jacobian of :meth:`point`, shape ``(2, n)``; columns beyond ``link`` are zero.

        Column ``j <= link``: ``sum_{i=j..link} l_i [-sin(phi_i), cos(phi_i)]``.
        """
        self._check_link(link)
        lc, ls, _, _ = self._fk(q)
        J = np.zeros((2, self.n))
        # reverse cumulative sums give sum_{i >= j}
        J[0, :link] = np.cumsum(ls[link - 1 :: -1])[::-1]
        np.negative(J[0, :link], out=J[0, :link])
        J[1, :link] = np.cumsum(lc[link - 1 :: -1])[::-1]
        return J

    def is_singular(self, q: np.ndarray, link: int | None = None, tol: float = 1e-3) -> bool:
        """True when the position Jacobian of ``link`` (default the last) loses rank.

        Judged by its smallest singular value relative to the reach ``sum l_i``.
        """
        J = self.point_jacobian(q, self.n if link is None else link)
        s = np.linalg.svd(J, compute_uv=False)
        return bool(s[-1] < tol * self.link_lengths.sum())
