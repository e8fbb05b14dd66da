"""A 3-D stick figure of a robot at the start and at the end of each strategy's run.

A skeleton is the world position of every joint frame's origin, shape ``(J, 3)`` [m], with
``parents[j]`` the index of joint ``j``'s parent (``-1`` for a root); segments join each joint
to its parent. Targets (frame positions the tasks ask for) are drawn as crosses.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from ..storage import atomic_write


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
    """One 3-D panel per strategy: the skeleton at the start (grey) and at the end of that
    strategy's run (blue), the targets as red crosses; equal axis scales. Writes ``path``."""
    labels = list(ends)
    cols = min(len(labels), 3) or 1
    rows = -(-len(labels) // cols) or 1
    fig = Figure(figsize=(4.2 * cols, 4.0 * rows))
    fig.suptitle(title)
    every = np.vstack([start, *ends.values(), targets.reshape(-1, 3)])
    centre = (every.max(axis=0) + every.min(axis=0)) / 2
    half = max(float((every.max(axis=0) - every.min(axis=0)).max()) / 2, 0.1)
    for i, label in enumerate(labels):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d")
        _draw(ax, start, parents, color="0.65", linewidth=1.5)
        _draw(ax, ends[label], parents, color="tab:blue", linewidth=2.0)
        if targets.size:
            t = targets.reshape(-1, 3)
            ax.scatter(t[:, 0], t[:, 1], t[:, 2], marker="x", s=40, color="tab:red")
        for axis, c in zip("xyz", centre, strict=True):
            getattr(ax, f"set_{axis}lim")(c - half, c + half)
            getattr(ax, f"set_{axis}label")(f"{axis} [m]")
        ax.set_title(label, fontsize=9)
        ax.tick_params(labelsize=6)
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=100, format="png"))
    return path


def plot_robot_runs(traces: pd.DataFrame, case: Mapping[str, object], path: Path) -> Path | None:
    """The stick figures of a URDF robot's case from its traces (``q_1..q_nq`` columns) and its
    record in the manifest (robot spec, targets); None for a robot without a skeleton."""
    robot_record: Any = case.get("robot") or {}
    spec = robot_record.get("spec") or {}
    if "model" not in spec and "urdf" not in spec:
        return None
    from ..robots import robot_from_spec

    robot = robot_from_spec(spec)
    columns = [f"q_{j + 1}" for j in range(robot.nq)]
    runs = {s: g.sort_values("step") for s, g in traces.groupby("strategy", sort=False)}
    first = next(iter(runs.values()))
    frames: list[str] = list(dict.fromkeys(case.get("frames") or []))  # type: ignore[call-overload]
    start, parents = robot.skeleton(first[columns].to_numpy()[0], frames)
    ends = {s: robot.skeleton(g[columns].to_numpy()[-1], frames)[0] for s, g in runs.items()}
    targets = np.asarray(case.get("targets") or [], dtype=float).reshape(-1, 3)
    title = f"{robot.name}: start (grey) and end (blue) of each run; targets x"
    return plot_stick_figures(start, ends, parents, targets, path, title)
