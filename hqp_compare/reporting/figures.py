"""Figures of single-case runs, after the paper's Figs. 1-7."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
from matplotlib.figure import Figure

from ..storage import atomic_write


def _columns(frame: pd.DataFrame, prefix: str) -> list[str]:
    cols = [c for c in frame.columns if c.startswith(prefix) and frame[c].notna().any()]
    return sorted(cols, key=lambda c: int(c.rsplit("_", 1)[1]))


def _grid(count: int, title: str, ylabel: str):
    cols = min(count, 3)
    rows = -(-count // cols)
    fig = Figure(figsize=(4.6 * cols, 3.2 * rows))
    axes = fig.subplots(rows, cols, squeeze=False, sharex=True)
    fig.suptitle(title)
    for ax in axes.flat[count:]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    for ax in axes[:, 0]:
        ax.set_ylabel(ylabel)
    return fig, list(axes.flat[:count])


def plot_paper_figures(
    traces: pd.DataFrame, task_names: list[str], out: Path, zoom: float = 0.5
) -> list[Path]:
    """Write the figures of one case's runs into ``out``; returns the files written.

    - ``errors.png``: task-error norms per strategy (paper Figs. 1, 3, 5);
    - ``errors_by_task.png``: each task's error under every strategy (the comparison at a glance);
    - ``joint_velocities.png``: joint velocities per strategy over the first ``zoom`` s
      (Figs. 2, 4, 7);
    - ``scales.png``: the scale factors of the strategies that have them (alpha: Fig. 6).
    """
    out.mkdir(parents=True, exist_ok=True)
    strategies = list(dict.fromkeys(traces["strategy"]))
    by = {s: traces[traces["strategy"] == s] for s in strategies}
    written = []

    fig, axes = _grid(len(strategies), "Task-error norms", "||e_k||")
    for ax, s in zip(axes, strategies, strict=True):
        for k, col in enumerate(_columns(by[s], "error_")):
            ax.plot(by[s]["t"], by[s][col], label=task_names[k])
        ax.set_title(s)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    written.append(_save(fig, out / "errors.png"))

    fig, axes = _grid(len(task_names), "Each task's error under every strategy", "||e_k||")
    for k, ax in enumerate(axes):
        for s in strategies:
            ax.plot(by[s]["t"], by[s][f"error_{k + 1}"], label=s)
        ax.set_title(f"priority {k + 1}: {task_names[k]}")
        ax.set_yscale("log")
        ax.set_ylim(1e-6, None)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    written.append(_save(fig, out / "errors_by_task.png"))

    fig, axes = _grid(len(strategies), f"Joint velocities (first {zoom:g} s)", "qdot [rad/s]")
    for ax, s in zip(axes, strategies, strict=True):
        early = by[s][by[s]["t"] <= zoom]
        for col in _columns(early, "qdot_"):
            ax.plot(early["t"], early[col], lw=1, label=col.replace("qdot_", "joint "))
        ax.set_title(s)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2)
    written.append(_save(fig, out / "joint_velocities.png"))

    scaled = [s for s in strategies if _columns(by[s], "scale_")]
    if scaled:
        fig, axes = _grid(len(scaled), "Scale factors", "scale")
        for ax, s in zip(axes, scaled, strict=True):
            for k, col in enumerate(_columns(by[s], "scale_")):
                ax.plot(by[s]["t"], by[s][col], label=task_names[k])
            ax.set_title(s)
            ax.set_ylim(-0.05, 1.05)
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=8)
        written.append(_save(fig, out / "scales.png"))
    return written


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    return path
