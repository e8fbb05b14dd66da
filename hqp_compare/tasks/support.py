"""The centre of mass kept inside the support polygon of the feet, shrunk by a margin.

The contact points are given per foot (``feet = [{ frame, points }]``: the sole's corners in
the foot frame [m], default its origin); at the start configuration they are placed in the
world and their ground projections' convex hull (Andrew's monotone chain) is the support
polygon, fixed for the run (the feet are meant to stay in contact). Each counter-clockwise edge
``p_i -> p_i+1`` with outward unit normal ``a_i`` gives one row::

    s_i = a_i^T c_xy  <=  a_i^T p_i - margin,        C_i = a_i^T J_com[x, y]

so ``c_xy`` stays at least ``margin`` [m] inside every edge. Points spanning no area (e.g. the
two foot origins: their hull is a segment) are refused: give the soles' corners.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..errors import RobotError
from .frame import _robot, _vec
from .inequality import InequalityTask


def convex_hull(points: np.ndarray) -> np.ndarray:
    """The convex hull's vertices of planar ``points`` (``(k, 2)``), counter-clockwise, without
    collinear ones (Andrew's monotone chain)."""
    pts = sorted(map(tuple, np.unique(points, axis=0)))

    def chain(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for p in seq:
            while len(out) >= 2 and _cross(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out[:-1]

    return np.array(chain(pts) + chain(pts[::-1]), dtype=float).reshape(-1, 2)


def _cross(o, a, b) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


class SupportPolygon(InequalityTask):
    """``a_i^T c_xy <= a_i^T p_i - margin`` per edge of the feet's support polygon (module
    docstring); one row per edge, set at the start configuration."""

    kind = "com_support"

    def __init__(self, robot, *, feet: Sequence[Mapping[str, object]] | None = None,
                 margin: float = 0.0, **kwargs) -> None:  # fmt: skip
        name = kwargs.get("name", self.kind)
        self.robot = robot = _robot(robot, self.kind)
        if robot.total_mass <= 0:
            raise RobotError(f"task {name!r}: robot {robot.name!r} has no mass: its URDF links "
                             "need <inertial> elements for a centre of mass")  # fmt: skip
        if isinstance(feet, (str, Mapping)) or not feet:
            raise RobotError(f"task {name!r}: feet must be a list of {{ frame = name, "
                             "points = [[x, y, z], ...] } (the sole corners, foot frame)")
        self.feet: list[tuple[str, np.ndarray]] = []
        for foot in feet:
            if not isinstance(foot, Mapping) or not isinstance(foot.get("frame"), str) or set(
                foot
            ) - {"frame", "points"}:
                raise RobotError(f"task {name!r}: each entry of feet is {{ frame = name, points = "
                                 f"[[x, y, z], ...] }}, got {foot!r}")  # fmt: skip
            points: Any = foot.get("points", [[0.0, 0.0, 0.0]])
            pts = np.array([_vec(p, 3, "a contact point", name) for p in points])
            self.feet.append((str(foot["frame"]), pts.reshape(-1, 3)))
        self._ids = [robot.frame_id(f) for f, _ in self.feet]
        self.margin = float(margin)
        if not (np.isfinite(self.margin) and self.margin >= 0):
            raise RobotError(f"task {name!r}: margin must be a number >= 0 [m], got {margin!r}")
        self._A = np.zeros((0, 2))
        #: The support polygon's vertices (world x-y, counter-clockwise), set at ``q0``.
        self.polygon = np.zeros((0, 2))
        super().__init__(self.robot, **kwargs)

    @property
    def dim(self) -> int:
        return int(self._A.shape[0])

    def set_target_from(self, config) -> None:
        """Place the contact points at ``q0`` and build the shrunk polygon's rows."""
        placed = []
        for i, (_, pts) in zip(self._ids, self.feet, strict=True):
            R, p = config.frame_placement(i)
            placed.append(pts @ R.T + p)
        world = np.vstack(placed)
        hull = convex_hull(world[:, :2])
        area = 0.5 * sum(_cross(hull[0], hull[i], hull[i + 1]) for i in range(1, len(hull) - 1))
        if len(hull) < 3 or area < 1e-8:
            raise RobotError(f"task {self.name!r}: the contact points span no area (their hull "
                             "is a point or a segment): give the sole corners as `points` "
                             "of each entry of feet")  # fmt: skip
        edges = np.roll(hull, -1, axis=0) - hull
        normals = np.column_stack((edges[:, 1], -edges[:, 0]))
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        upper = np.einsum("ij,ij->i", normals, hull) - self.margin
        if np.any(normals @ hull.mean(axis=0) > upper):
            raise RobotError(f"task {self.name!r}: margin {self.margin} m leaves (almost) no "
                             "polygon: the vertices' centroid is within it of an edge; give a "
                             "smaller margin")  # fmt: skip
        self._A, self.polygon = normals, hull
        self._set_limits(np.full(len(hull), -np.inf), upper)

    def value(self, config) -> np.ndarray:
        return self._A @ config.com()[:2]

    def jacobian(self, config) -> np.ndarray:
        return self._A @ config.com_jacobian()[:2]

    def spec(self) -> dict[str, object]:
        return {**super().spec(), "margin": self.margin,
                "feet": [{"frame": f, "points": p.tolist()} for f, p in self.feet]}  # fmt: skip
