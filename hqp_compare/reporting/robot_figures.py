"""A 3-D stick figure of a robot at the start and at the end of each strategy's run.

A skeleton is the world position of every joint frame's origin, shape ``(J, 3)`` [m], with
``parents[j]`` the index of joint ``j``'s parent (``-1`` for a root); segments join each joint
to its parent. Targets (frame positions the tasks ask for) are drawn as crosses. The shapes of
the inequality tasks (the case record's ``regions``, :mod:`hqp_compare.tasks.regions`) are drawn
in every panel, labelled with their task's name: a sphere or capsule obstacle as a wire mesh,
the clearance its link keeps dashed; a plane as a translucent square across the panel; a support
polygon on the ground (solid) with its margin (dashed), and the centre of mass's ground
projection at the start (grey) and end (blue). A planar arm with such shapes gets one x-y panel:
the arm at the start, each run's end and end-effector path, a keep-out disc and its clearance.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from ..simulation.trace import named_columns
from ..storage import atomic_write
from .figures import palette

#: Largest distance [m] between two runs' joint positions drawn as one end.
SAME = 1e-3


def _draw(ax, points: np.ndarray, parents: Sequence[int], **style) -> None:
    for j, parent in enumerate(parents):
        if parent >= 0:
            seg = points[[parent, j]]
            ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], **style)
    ax.scatter(points[:, 0], points[:, 1], points[:, 2], s=6, color=style.get("color"))


def _mesh(centre: np.ndarray, radius: float, n: int = 12) -> tuple[np.ndarray, ...]:
    """The ``x, y, z`` grids (``(n, n)``) of a sphere's surface."""
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, n), np.linspace(0, np.pi, n))
    return (centre[0] + radius * np.cos(u) * np.sin(v), centre[1] + radius * np.sin(u) * np.sin(v),
            centre[2] + radius * np.cos(v))  # fmt: skip


def _draw_region(ax, region: Mapping[str, Any], centre: np.ndarray, half: float,
                 ground: float) -> None:  # fmt: skip
    """One shape of :mod:`hqp_compare.tasks.regions` on a 3-D panel of ``centre`` +- ``half``
    (the ground, where a polygon lies, at height ``ground``)."""
    shape, name = region["shape"], str(region["name"])
    if shape in ("sphere", "capsule"):
        a = np.asarray(region.get("centre", region.get("start")), dtype=float)
        b = np.asarray(region.get("centre", region.get("end")), dtype=float)
        r, clear = float(region["radius"]), float(region["clearance"])
        for i, p in enumerate((a, b) if shape == "capsule" else (a,)):
            ax.plot_wireframe(*_mesh(p, r), color="tab:orange", linewidth=0.5,
                              label=name if i == 0 else None)  # fmt: skip
        if shape == "capsule":
            ax.plot(*np.column_stack((a, b)), color="tab:orange", linewidth=2)
        u = np.linspace(0, 2 * np.pi, 40)  # the clearance, a dashed ring round the middle
        mid = (a + b) / 2
        ax.plot(mid[0] + (r + clear) * np.cos(u), mid[1] + (r + clear) * np.sin(u),
                np.full_like(u, mid[2]), "--", color="tab:orange", linewidth=0.8)  # fmt: skip
    elif shape == "plane":
        point, n = np.asarray(region["point"], dtype=float), np.asarray(region["normal"], float)
        foot = centre - (centre - point) @ n * n  # the panel's centre projected on the plane
        e1 = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        s, t = np.meshgrid([-half, half], [-half, half])
        grid = foot[:, None, None] + e1[:, None, None] * s + e2[:, None, None] * t
        ax.plot_surface(*grid, color="tab:green", alpha=0.2, label=name)
    elif shape == "polygon":
        for key, style in (("vertices", "-"), ("inner", "--")):
            ring = np.asarray(region[key], dtype=float)
            ring = np.vstack([ring, ring[:1]])
            ax.plot(ring[:, 0], ring[:, 1], np.full(len(ring), ground), style,
                    color="tab:green", linewidth=1.2,
                    label=name if key == "vertices" else f"{name} margin")  # fmt: skip


def _extent(region: Mapping[str, Any]) -> np.ndarray:
    """Points (``(k, 3)``) a panel must show to hold ``region`` (none for a plane)."""
    if region["shape"] in ("sphere", "capsule"):
        r = float(region["radius"]) + float(region["clearance"])
        ends = [region[k] for k in ("centre", "start", "end") if k in region]
        return np.vstack([np.asarray(p, float) + d for p in ends for d in (-r, r)])
    if region["shape"] == "polygon":
        v = np.asarray(region["vertices"], dtype=float)
        return np.column_stack((v, np.full(len(v), np.nan)))
    return np.zeros((0, 3))


def stick_figure(
    start: np.ndarray,
    ends: Mapping[str, np.ndarray],
    parents: Sequence[int],
    targets: np.ndarray,
    title: str,
    regions: Sequence[Mapping[str, Any]] = (),
    com: Mapping[str, np.ndarray] | None = None,
) -> Figure:
    """One 3-D panel per distinct end: the skeleton at the start (grey) and at the end of the
    runs (blue), strategies whose ends lie within ``SAME`` of each other sharing a panel
    (titled with all of them); the targets as red crosses; the ``regions`` (module docstring)
    and, with ``com`` (``"start"`` and each run's label -> its centre of mass, ``(3,)``), the
    centre of mass's ground projections; equal axis scales (a cube)."""
    groups: list[tuple[list[str], np.ndarray]] = []
    for label, end in ends.items():
        same = [g for g in groups if np.abs(g[1] - end).max() <= SAME]
        if same:
            same[0][0].append(label)
        else:
            groups.append(([label], end))
    cols = min(len(groups), 3) or 1
    rows = -(-len(groups) // cols) or 1
    fig = Figure(figsize=(4.2 * cols, 4.2 * rows + 0.4), layout="constrained")
    fig.suptitle(title)
    every = np.vstack([start, *ends.values(), targets.reshape(-1, 3),
                       *(_extent(r) for r in regions)])  # fmt: skip
    top, low = np.nanmax(every, axis=0), np.nanmin(every, axis=0)
    centre = (top + low) / 2
    half = max(float((top - low).max()) / 2, 0.1)
    ground = float(start[:, 2].min())  # the feet
    for i, (labels, end) in enumerate(groups):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d")
        ax.set_box_aspect((1, 1, 1), zoom=0.85)  # room for the z label
        _draw(ax, start, parents, color="0.65", linewidth=1.5)
        _draw(ax, end, parents, color="tab:blue", linewidth=2.0)
        if targets.size:
            t = targets.reshape(-1, 3)
            ax.scatter(t[:, 0], t[:, 1], t[:, 2], marker="x", s=40, color="tab:red")
        for region in regions:
            _draw_region(ax, region, centre, half, ground)
        if com is not None:
            for key, colour in (("start", "0.45"), (labels[0], "tab:blue")):
                c = com[key]
                ax.scatter([c[0]], [c[1]], [ground], marker="o", s=25, color=colour,
                           label=f"CoM {'start' if key == 'start' else 'end'} (ground)")
        for axis, c in zip("xyz", centre, strict=True):
            getattr(ax, f"set_{axis}lim")(c - half, c + half)
            getattr(ax, f"set_{axis}label")(f"{axis} [m]")
        ax.set_title(textwrap.fill(", ".join(labels), 40), fontsize=9)
        ax.tick_params(labelsize=6)
    if regions or com is not None:
        handles, names = fig.axes[0].get_legend_handles_labels()
        fig.legend(handles, names, loc="outside lower center", fontsize=8, frameon=False,
                   ncols=min(len(names), 4))  # fmt: skip
    return fig


def plot_stick_figures(
    start: np.ndarray,
    ends: Mapping[str, np.ndarray],
    parents: Sequence[int],
    targets: np.ndarray,
    path: Path,
    title: str,
    regions: Sequence[Mapping[str, Any]] = (),
    com: Mapping[str, np.ndarray] | None = None,
) -> Path:
    """Write :func:`stick_figure` to ``path``; returns it."""
    fig = stick_figure(start, ends, parents, targets, title, regions, com)
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=100, format="png"))
    return path


def planar_figure(arm: Any, runs: Mapping[str, np.ndarray],
                  regions: Sequence[Mapping[str, Any]]) -> Figure:  # fmt: skip
    """One x-y panel of a planar ``arm``: its links at the start (grey), each run's end
    configuration and end-effector path in the run's colour (``runs``: label -> ``(N + 1, n)``
    joint angles), the keep-out discs (filled) and their clearance (dashed); equal scales."""
    fig = Figure(figsize=(7.5, 5.0), layout="constrained")
    ax = fig.subplots()

    def chain(q: np.ndarray) -> np.ndarray:
        config = arm.configuration(q)
        return np.vstack([np.zeros(2), *(config.point(k) for k in range(1, arm.n + 1))])

    first = next(iter(runs.values()))
    start = chain(first[0])
    ax.plot(start[:, 0], start[:, 1], "o-", color="0.6", linewidth=2, markersize=3,
            label="start")  # fmt: skip
    for (label, q), colour in zip(runs.items(), palette(len(runs)), strict=True):
        end = chain(q[-1])
        path = np.array([arm.configuration(x).point(arm.n) for x in q])
        ax.plot(end[:, 0], end[:, 1], "o-", color=colour, linewidth=1, markersize=2, alpha=0.8)
        ax.plot(path[:, 0], path[:, 1], color=colour, linewidth=1.2, label=label)
    for region in regions:
        if region["shape"] != "disc":
            continue
        c, r = np.asarray(region["centre"], dtype=float), float(region["radius"])
        ax.add_patch(Circle(tuple(c), r, color="0.3", alpha=0.5, hatch="//",
                            label=region["name"]))  # fmt: skip
        ax.add_patch(Circle(tuple(c), r + float(region["clearance"]), fill=False,
                            linestyle="--", color="0.2",
                            label=f"{region['name']} + link radius + margin"))  # fmt: skip
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.set_title("Planar arm: start (grey); each run's end and end-effector path", fontsize=10)
    fig.legend(loc="outside right upper", fontsize=8, frameon=False)
    return fig


def plot_robot_runs(traces: pd.DataFrame, case: Mapping[str, object], path: Path) -> Path | None:
    """The stick figures of a URDF robot's case from its traces (``q[...]`` columns, in the
    model's configuration order) and its record in the manifest (robot spec, targets); None
    for a robot without a skeleton."""
    robot_record: Any = case.get("robot") or {}
    spec = robot_record.get("spec") or {}
    regions: Any = case.get("regions") or []
    planar = "link_lengths" in spec and bool(regions)  # the plain paper arm: no figure
    if "model" not in spec and "urdf" not in spec and not planar:
        return None
    from ..robots import PlanarArm, robot_from_spec

    columns = list(named_columns(traces, "q").values())
    runs = {s: g.sort_values("step") for s, g in traces.groupby("strategy", sort=False)}
    if planar:
        arm = PlanarArm(spec["link_lengths"])
        fig = planar_figure(arm, {s: g[columns].to_numpy() for s, g in runs.items()}, regions)
        atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=100, format="png"))
        return path
    robot = robot_from_spec(spec)
    first = next(iter(runs.values()))
    frames: list[str] = list(dict.fromkeys(case.get("frames") or []))  # type: ignore[call-overload]
    start, parents = robot.skeleton(first[columns].to_numpy()[0], frames)
    ends = {s: robot.skeleton(g[columns].to_numpy()[-1], frames)[0] for s, g in runs.items()}
    targets = np.asarray(case.get("targets") or [], dtype=float).reshape(-1, 3)
    title = f"{robot.name}: start (grey) and end (blue) of each run; targets x"
    com = None
    if any(r["shape"] == "polygon" for r in regions):
        com = {"start": robot.configuration(first[columns].to_numpy()[0]).com(),
               **{s: robot.configuration(g[columns].to_numpy()[-1]).com()
                  for s, g in runs.items()}}  # fmt: skip
    return plot_stick_figures(start, ends, parents, targets, path, title, regions, com)
