"""The geometry of a case's inequality tasks, as the robot figures draw it.

:func:`regions` turns each geometric inequality task into a JSON-ready record (world frame,
metres) kept in the case's manifest record: ``{"shape": "sphere", "centre", "radius", "clearance",
"name"}`` (an ``obstacle`` with one centre), ``"capsule"`` (``start``, ``end``, ``radius``,
``clearance``), ``"disc"`` (a planar ``keep_out``, 2-D ``centre``), ``"plane"`` (``point``,
``normal``: a ``frame_plane``'s bound, the margin included, or one finite side of a
``frame_bounds`` axis) and ``"polygon"`` (``vertices``, the feet's support hull in world x-y, and
``inner``, the hull shrunk by the margin, whose edges are the rows' bounds). ``clearance`` is
``link_radius + margin``: the link's axis must stay that far outside the obstacle's surface.
Joint ranges have no place in the workspace and give none.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .base import Task
from .frame_region import FrameBounds, FramePlane
from .obstacle import KeepOut, _CapsuleDistance
from .support import SupportPolygon

_AXES = "xyz"


def shrunk(vertices: np.ndarray, margin: float) -> np.ndarray:
    """The convex polygon ``vertices`` (``(k, 2)``, counter-clockwise) with every edge moved
    ``margin`` inwards: vertex ``i`` is where the moved edges ``i - 1`` and ``i`` meet."""
    edges = np.roll(vertices, -1, axis=0) - vertices
    inward = np.column_stack((-edges[:, 1], edges[:, 0]))
    inward /= np.linalg.norm(inward, axis=1, keepdims=True)
    points = vertices + margin * inward  # a point on each moved edge
    out = np.empty_like(vertices)
    for i in range(len(vertices)):
        j = i - 1  # the edge ending at vertex i
        # points[j] + a edges[j] = points[i] + b edges[i]
        A = np.column_stack((edges[j], -edges[i]))
        a, _ = np.linalg.solve(A, points[i] - points[j])
        out[i] = points[j] + a * edges[j]
    return out


def _region(task: Task) -> list[dict[str, object]]:
    name = task.name
    if isinstance(task, _CapsuleDistance):
        start, end = task.obstacle_start, task.obstacle_end
        shape: dict[str, object] = {"radius": task.obstacle_radius,
                                    "clearance": task.link_radius + task.margin}  # fmt: skip
        if isinstance(task, KeepOut):
            return [{"shape": "disc", "name": name, "centre": start.tolist(), **shape}]
        if np.array_equal(start, end):
            return [{"shape": "sphere", "name": name, "centre": start.tolist(), **shape}]
        return [{"shape": "capsule", "name": name, "start": start.tolist(), "end": end.tolist(),
                 **shape}]  # fmt: skip
    if isinstance(task, FramePlane):
        return [{"shape": "plane", "name": name,
                 "point": (task.point + task.margin * task.normal).tolist(),
                 "normal": task.normal.tolist()}]  # fmt: skip
    if isinstance(task, FrameBounds):
        out = []
        for axis, lo, hi in zip(task.axes, task.lower, task.upper, strict=True):
            for side, sign in ((lo, 1.0), (hi, -1.0)):
                if np.isfinite(side):
                    unit = np.eye(3)[_AXES.index(axis)]
                    out.append({"shape": "plane", "name": f"{name} ({axis})",
                                "point": (side * unit).tolist(),
                                "normal": (sign * unit).tolist()})  # fmt: skip
        return out
    if isinstance(task, SupportPolygon):
        return [{"shape": "polygon", "name": name, "vertices": task.polygon.tolist(),
                 "inner": shrunk(task.polygon, task.margin).tolist()}]  # fmt: skip
    return []


def regions(tasks: Sequence[Task]) -> list[dict[str, object]]:
    """The records (module docstring) of the geometric inequality tasks among ``tasks``."""
    return [r for t in tasks if t.inequality for r in _region(t)]
