"""A 3-D stick figure of a robot at the start and at the end of each strategy's run.

A skeleton is the world position of every joint frame's origin, shape ``(J, 3)`` [m], with
``parents[j]`` the index of joint ``j``'s parent (``-1`` for a root); segments join each joint
to its parent. Targets (frame positions the tasks ask for) are drawn as crosses.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from ..simulation.trace import named_columns
from ..storage import atomic_write

#: Largest distance [m] between two runs' joint positions drawn as one end.
SAME = 1e-3


def _draw(ax, points: np.ndarray, parents: Sequence[int], **style) -> None:
    for j, parent in enumerate(parents):
        if parent >= 0:
            seg = points[[parent, j]]
            ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], **style)
    ax.scatter(points[:, 0], points[:, 1], points[:, 2], s=6, color=style.get("color"))


def plot_stick_figures(
    start: np.ndarray,
    ends: Mapping[str, np.ndarray],
    parents: Sequence[int],
    targets: np.ndarray,
    path: Path,
    title: str,
) -> Path:
    """One 3-D panel per distinct end: the skeleton at the start (grey) and at the end of the
    runs (blue), strategies whose ends lie within ``SAME`` of each other sharing a panel
    (titled with all of them); the targets as red crosses; equal axis scales (a cube).
    Writes ``path``."""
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
    every = np.vstack([start, *ends.values(), targets.reshape(-1, 3)])
    centre = (every.max(axis=0) + every.min(axis=0)) / 2
    half = max(float((every.max(axis=0) - every.min(axis=0)).max()) / 2, 0.1)
    for i, (labels, end) in enumerate(groups):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d")
        ax.set_box_aspect((1, 1, 1), zoom=0.85)  # room for the z label
        _draw(ax, start, parents, color="0.65", linewidth=1.5)
        _draw(ax, end, parents, color="tab:blue", linewidth=2.0)
        if targets.size:
            t = targets.reshape(-1, 3)
            ax.scatter(t[:, 0], t[:, 1], t[:, 2], marker="x", s=40, color="tab:red")
        for axis, c in zip("xyz", centre, strict=True):
            getattr(ax, f"set_{axis}lim")(c - half, c + half)
            getattr(ax, f"set_{axis}label")(f"{axis} [m]")
        ax.set_title(textwrap.fill(", ".join(labels), 40), fontsize=9)
        ax.tick_params(labelsize=6)
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=100, format="png"))
    return path


def plot_robot_runs(traces: pd.DataFrame, case: Mapping[str, object], path: Path) -> Path | None:
    """The stick figures of a URDF robot's case from its traces (``q[...]`` columns, in the
    model's configuration order) and its record in the manifest (robot spec, targets); None
    for a robot without a skeleton."""
    robot_record: Any = case.get("robot") or {}
    spec = robot_record.get("spec") or {}
    if "model" not in spec and "urdf" not in spec:
        return None
    from ..robots import robot_from_spec

    robot = robot_from_spec(spec)
    columns = list(named_columns(traces, "q").values())
    runs = {s: g.sort_values("step") for s, g in traces.groupby("strategy", sort=False)}
    first = next(iter(runs.values()))
    frames: list[str] = list(dict.fromkeys(case.get("frames") or []))  # type: ignore[call-overload]
    start, parents = robot.skeleton(first[columns].to_numpy()[0], frames)
    ends = {s: robot.skeleton(g[columns].to_numpy()[-1], frames)[0] for s, g in runs.items()}
    targets = np.asarray(case.get("targets") or [], dtype=float).reshape(-1, 3)
    title = f"{robot.name}: start (grey) and end (blue) of each run; targets x"
    return plot_stick_figures(start, ends, parents, targets, path, title)
