"""A link kept outside an obstacle: the distance between two capsules stays above a margin.

A link is the capsule of radius ``r_l`` around the segment ``a(q) b(q)`` between two points of
the robot (two frames, or the ends of a planar link), so a link cannot pass through the
obstacle between its end points; the obstacle is the capsule of radius ``r_o`` around a fixed
segment ``c d`` (a sphere, or a disc in the plane, when ``c = d``). One inequality row::

    s(q) = min_{u, w in [0, 1]} | a + u (b - a) - c - w (d - c) |  -  r_l - r_o  >=  margin

With the closest points ``x = a + u* (b - a)``, ``y = c + w* (d - c)`` and ``n = (x - y) / |x -
y|`` the gradient is ``C = n^T ((1 - u*) J_a + u* J_b)`` (``J_a``, ``J_b`` the points' position
Jacobians; the obstacle is fixed): ``u*`` and ``w*`` minimise the distance, so moving them
changes it only to second order. The segments' closest points are those of Ericson, *Real-Time
Collision Detection* (2005), sec. 5.1.9. Where the two segments touch (``|x - y| = 0``) the
gradient is undefined and the row is zero.

Kinds: ``obstacle`` on a URDF robot (``frames = [a, b]``, or one frame: a sphere around its
origin; ``obstacle = {centre, radius}`` or ``{start, end, radius}``), ``keep_out`` on a planar
arm (link ``k`` from the end of link ``k - 1``, the base for ``k = 1``, to the end of link
``k``; a disc ``centre``, ``radius``).
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Mapping, Sequence

import numpy as np

from ..errors import RobotError
from ..robots.planar_arm import PlanarArm
from .frame import _robot, _vec
from .inequality import InequalityTask


def closest_points(a: np.ndarray, b: np.ndarray, c: np.ndarray,
                   d: np.ndarray) -> tuple[float, float]:  # fmt: skip
    """``(u, w)`` in ``[0, 1]^2`` minimising ``|a + u (b - a) - c - w (d - c)|`` (points of any
    dimension; a segment of length 0 is a point)."""
    d1, d2, r = b - a, d - c, a - c
    A, E, F = float(d1 @ d1), float(d2 @ d2), float(d2 @ r)
    tiny = 1e-24
    if A <= tiny and E <= tiny:
        return 0.0, 0.0
    if A <= tiny:
        return 0.0, float(np.clip(F / E, 0.0, 1.0))
    C = float(d1 @ r)
    if E <= tiny:
        return float(np.clip(-C / A, 0.0, 1.0)), 0.0
    B = float(d1 @ d2)
    denom = A * E - B * B
    u = float(np.clip((B * F - C * E) / denom, 0.0, 1.0)) if denom > tiny * A * E else 0.0
    w = (B * u + F) / E
    if w < 0.0:
        w, u = 0.0, float(np.clip(-C / A, 0.0, 1.0))
    elif w > 1.0:
        w, u = 1.0, float(np.clip((B - C) / A, 0.0, 1.0))
    return u, w


class _CapsuleDistance(InequalityTask):
    """One row ``s = |x - y| - r_l - r_o >= margin`` between the link segment and the obstacle
    segment (module docstring); subclasses give the link's end points and their Jacobians."""

    def __init__(self, robot, *, obstacle_start: np.ndarray, obstacle_end: np.ndarray,
                 obstacle_radius: float, link_radius: float, margin: float,
                 **kwargs) -> None:  # fmt: skip
        name = kwargs.get("name", self.kind)
        for what, value in (("obstacle radius", obstacle_radius), ("link_radius", link_radius)):
            if not (np.isfinite(value) and value >= 0):
                raise RobotError(f"task {name!r}: the {what} must be a number >= 0 [m], got "
                                 f"{value!r}")  # fmt: skip
        if not np.isfinite(margin):
            raise RobotError(f"task {name!r}: margin must be a finite number [m], got {margin!r}")
        self.obstacle_start, self.obstacle_end = obstacle_start, obstacle_end
        self.obstacle_radius, self.link_radius = float(obstacle_radius), float(link_radius)
        self.margin = float(margin)
        super().__init__(robot, **kwargs)
        self._set_limits(np.array([self.margin]), np.array([np.inf]))

    @property
    def dim(self) -> int:
        return 1

    @abstractmethod
    def _ends(self, config) -> tuple[np.ndarray, np.ndarray]:
        """The link's end points ``a``, ``b`` (world, m)."""

    @abstractmethod
    def _end_jacobians(self, config) -> tuple[np.ndarray, np.ndarray]:
        """``J_a``, ``J_b``: the end points' position Jacobians, ``(dimension, nv)`` each."""

    def _closest(self, config) -> tuple[float, np.ndarray, np.ndarray]:
        """``(u*, x, y)``: the link's parameter and the two closest points."""
        a, b = self._ends(config)
        c, d = self.obstacle_start, self.obstacle_end
        u, w = closest_points(a, b, c, d)
        return u, a + u * (b - a), c + w * (d - c)

    def value(self, config) -> np.ndarray:
        _, x, y = self._closest(config)
        return np.array([np.linalg.norm(x - y) - self.link_radius - self.obstacle_radius])

    def jacobian(self, config) -> np.ndarray:
        u, x, y = self._closest(config)
        gap = np.linalg.norm(x - y)
        Ja, Jb = self._end_jacobians(config)
        if not gap > 0.0:
            return np.zeros((1, Ja.shape[1]))
        n = (x - y) / gap
        return (n @ ((1.0 - u) * Ja + u * Jb))[None, :]

    def spec(self) -> dict[str, object]:
        return {**super().spec(), "link_radius": self.link_radius, "margin": self.margin}


class Obstacle(_CapsuleDistance):
    """A URDF robot's link (the capsule between the origins of ``frames``) outside a sphere
    or capsule obstacle (3-D, world frame)."""

    kind = "obstacle"

    def __init__(self, robot, *, frames: Sequence[str] | None = None,
                 obstacle: Mapping[str, object] | None = None, link_radius: float = 0.0,
                 margin: float = 0.0, frame_type: str | None = None,
                 **kwargs) -> None:  # fmt: skip
        name = kwargs.get("name", self.kind)
        self.robot = robot = _robot(robot, self.kind)
        if isinstance(frames, str) or not frames or len(frames) > 2:
            raise RobotError(f"task {name!r}: frames must list one or two frame names (the "
                             "link's ends)")  # fmt: skip
        self.frames = tuple(frames)
        self.frame_type = frame_type
        self._ids = [robot.frame_id(f, frame_type) for f in self.frames]
        if not isinstance(obstacle, Mapping) or "radius" not in obstacle:
            raise RobotError(f"task {name!r}: obstacle must be {{ centre = [x, y, z], radius = "
                             "m } or { start = [...], end = [...], radius = m }")  # fmt: skip
        keys = set(obstacle) - {"radius"}
        if keys == {"centre"}:
            start = end = _vec(obstacle["centre"], 3, "obstacle centre", name)
        elif keys == {"start", "end"}:
            start = _vec(obstacle["start"], 3, "obstacle start", name)
            end = _vec(obstacle["end"], 3, "obstacle end", name)
        else:
            raise RobotError(f"task {name!r}: obstacle takes `centre` (a sphere) or `start` "
                             f"and `end` (a capsule) with `radius`, got {sorted(obstacle)}")
        super().__init__(self.robot, obstacle_start=start, obstacle_end=end,
                         obstacle_radius=float(obstacle["radius"]),  # type: ignore[arg-type]
                         link_radius=link_radius, margin=margin, **kwargs)  # fmt: skip

    def _ends(self, config):
        p = [config.placement(i).translation for i in self._ids]
        return p[0].copy(), p[-1].copy()

    def _end_jacobians(self, config):
        J = [config.frame_jacobian(i)[:3] for i in self._ids]
        return J[0], J[-1]

    def spec(self) -> dict[str, object]:
        shape: dict[str, object] = {"radius": self.obstacle_radius}
        if np.array_equal(self.obstacle_start, self.obstacle_end):
            shape["centre"] = self.obstacle_start.tolist()
        else:
            shape.update(start=self.obstacle_start.tolist(), end=self.obstacle_end.tolist())
        typed = {} if self.frame_type is None else {"frame_type": self.frame_type}
        return {**super().spec(), "frames": list(self.frames), "obstacle": shape, **typed}


class KeepOut(_CapsuleDistance):
    """A planar arm's link ``link`` (the segment between its two joints' points) outside the
    disc ``centre``, ``radius`` (m)."""

    kind = "keep_out"

    def __init__(self, arm: PlanarArm, link: int | None = None, *,
                 centre: Sequence[float] | None = None, radius: float = 0.0,
                 link_radius: float = 0.0, margin: float = 0.0, **kwargs) -> None:  # fmt: skip
        name = kwargs.get("name", self.kind)
        self.arm = arm
        self.link = arm.n if link is None else int(link)
        arm.check_link(self.link)
        if centre is None:
            raise RobotError(f"task {name!r}: give the disc's `centre` = [x, y] and `radius`")
        c = _vec(centre, 2, "centre", name)
        super().__init__(arm, obstacle_start=c, obstacle_end=c, obstacle_radius=radius,
                         link_radius=link_radius, margin=margin, **kwargs)  # fmt: skip

    def _ends(self, config):
        start = np.zeros(2) if self.link == 1 else config.point(self.link - 1)
        return start, config.point(self.link)

    def _end_jacobians(self, config):
        J_b = config.point_jacobian(self.link)
        J_a = np.zeros_like(J_b) if self.link == 1 else config.point_jacobian(self.link - 1)
        return J_a, J_b

    def spec(self) -> dict[str, object]:
        return {**super().spec(), "link": self.link, "centre": self.obstacle_start.tolist(),
                "radius": self.obstacle_radius}  # fmt: skip
