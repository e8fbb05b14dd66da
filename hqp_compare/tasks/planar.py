"""Tasks of a planar arm: the position of a link's end and a link's absolute angle."""

from __future__ import annotations

import numpy as np

from ..robots.planar_arm import PlanarArm, PlanarConfiguration
from .base import Task


class PointPosition(Task[PlanarConfiguration]):
    """Planar position [m] of the end of link ``link`` (the end effector when ``link = n``)."""

    kind = "position"

    def __init__(self, arm: PlanarArm, link: int | None = None, **kwargs) -> None:
        self.arm = arm
        self.link = arm.n if link is None else int(link)
        arm.check_link(self.link)
        super().__init__(arm, **kwargs)

    @property
    def dim(self) -> int:
        return 2

    def value(self, config: PlanarConfiguration) -> np.ndarray:
        return config.point(self.link)

    def jacobian(self, config: PlanarConfiguration) -> np.ndarray:
        return config.point_jacobian(self.link)

    def spec(self) -> dict[str, object]:
        return {**super().spec(), "link": self.link}


class Orientation(Task[PlanarConfiguration]):
    """Absolute angle [rad] of link ``link``: ``q_1 + ... + q_link`` (end effector by default).

    The error is wrapped to ``(-pi, pi]``, the shortest rotation to the target.
    """

    kind = "orientation"

    def __init__(self, arm: PlanarArm, link: int | None = None, **kwargs) -> None:
        self.arm = arm
        self.link = arm.n if link is None else int(link)
        arm.check_link(self.link)
        self._J = np.zeros((1, arm.n))
        self._J[0, : self.link] = 1.0
        self._J.flags.writeable = False  # constant: returned as is, strategies may cache it
        super().__init__(arm, **kwargs)

    @property
    def dim(self) -> int:
        return 1

    def value(self, config: PlanarConfiguration) -> np.ndarray:
        return np.array([config.angle(self.link)])

    def jacobian(self, config: PlanarConfiguration) -> np.ndarray:
        """The constant ``[1 .. 1 0 .. 0]``, shape ``(1, n)`` (read-only, the same array)."""
        return self._J

    def error(self, config: PlanarConfiguration, t: float) -> np.ndarray:
        raw = super().error(config, t)
        return raw - 2 * np.pi * np.round(raw / (2 * np.pi))

    def spec(self) -> dict[str, object]:
        return {**super().spec(), "link": self.link}
