"""A planar serial arm of revolute joints (the paper's case study is 6 links of 1 m)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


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
            raise ValueError(f"link_lengths must be a non-empty 1-D list, got {link_lengths!r}")
        if not np.all(np.isfinite(lengths)) or np.any(lengths <= 0):
            raise ValueError(f"link lengths must be finite and > 0, got {lengths.tolist()}")
        self.link_lengths = lengths

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.link_lengths.size

    def _check_link(self, link: int) -> None:
        if not 1 <= link <= self.n:
            raise ValueError(f"link must be in 1..{self.n}, got {link}")

    def point(self, q: np.ndarray, link: int) -> np.ndarray:
        """Position [m] of the end of link ``link`` (1-based), shape ``(2,)``."""
        self._check_link(link)
        phi = np.cumsum(q[:link])
        ell = self.link_lengths[:link]
        return np.array([ell @ np.cos(phi), ell @ np.sin(phi)])

    def point_jacobian(self, q: np.ndarray, link: int) -> np.ndarray:
        """Jacobian of :meth:`point`, shape ``(2, n)``; columns beyond ``link`` are zero.

        Column ``j <= link``: ``sum_{i=j..link} l_i [-sin(phi_i), cos(phi_i)]``.
        """
        self._check_link(link)
        phi = np.cumsum(q[:link])
        ell = self.link_lengths[:link]
        J = np.zeros((2, self.n))
        # reverse cumulative sums give sum_{i >= j}
        J[0, :link] = -np.cumsum((ell * np.sin(phi))[::-1])[::-1]
        J[1, :link] = np.cumsum((ell * np.cos(phi))[::-1])[::-1]
        return J

    def is_singular(self, q: np.ndarray, link: int | None = None, tol: float = 1e-3) -> bool:
        """True when the position Jacobian of ``link`` (default the last) loses rank.

        Judged by its smallest singular value relative to the reach ``sum l_i``.
        """
        J = self.point_jacobian(q, self.n if link is None else link)
        s = np.linalg.svd(J, compute_uv=False)
        return bool(s[-1] < tol * self.link_lengths.sum())
