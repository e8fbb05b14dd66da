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
    place_panels(fig, rows, cols, gaps=(0.7, 0.6))  # x labels on the last row only
    fig.suptitle(title)
    for ax in axes.flat[count:]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    for ax in axes[:, 0]:
        ax.set_ylabel(ylabel)
    return fig, list(axes.flat[:count])


def errors_figure(traces: pd.DataFrame, task_names: list[str]) -> Figure:
    """Task-error norms ``||e_k||`` over time [s], one panel per strategy (paper Figs. 1, 3,
    5)."""
    strategies, by = _by_strategy(traces)
    fig, axes = _grid(len(strategies), "Task-error norms", "||e_k||")
    for ax, s in zip(axes, strategies, strict=True):
        for k, col in enumerate(_columns(by[s], "error_")):
            ax.plot(by[s]["t"], by[s][col], label=task_names[k])
        ax.set_title(s)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    return fig


def errors_by_task_figure(traces: pd.DataFrame, task_names: list[str]) -> Figure:
    """Each task's error norm under every strategy (log scale), one panel per priority."""
    strategies, by = _by_strategy(traces)
    fig, axes = _grid(len(task_names), "Each task's error under every strategy", "||e_k||")
    for k, ax in enumerate(axes):
        for s in strategies:
            ax.plot(by[s]["t"], by[s][f"error_{k + 1}"], label=s)
        ax.set_title(f"priority {k + 1}: {task_names[k]}")
        ax.set_yscale("log")
        ax.set_ylim(1e-6, None)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    return fig


def joint_velocities_figure(traces: pd.DataFrame, zoom: float = 0.5) -> Figure:
    """Joint velocities [rad/s] over the first ``zoom`` s, one panel per strategy (Figs. 2, 4,
    7)."""
    strategies, by = _by_strategy(traces)
    fig, axes = _grid(len(strategies), f"Joint velocities (first {zoom:g} s)", "qdot [rad/s]")
    for ax, s in zip(axes, strategies, strict=True):
        early = by[s][by[s]["t"] <= zoom]
        for col in _columns(early, "qdot_"):
            ax.plot(early["t"], early[col], lw=1, label=col.replace("qdot_", "joint "))
        ax.set_title(s)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2)
    return fig


def scales_figure(traces: pd.DataFrame, task_names: list[str]) -> Figure | None:
    """The scale factors in [0, 1] of the strategies that have them (alpha: Fig. 6), one panel
    per such strategy; None when no strategy has any."""
    strategies, by = _by_strategy(traces)
    scaled = [s for s in strategies if _columns(by[s], "scale_")]
    if not scaled:
        return None
    fig, axes = _grid(len(scaled), "Scale factors", "scale")
    for ax, s in zip(axes, scaled, strict=True):
        for k, col in enumerate(_columns(by[s], "scale_")):
            ax.plot(by[s]["t"], by[s][col], label=task_names[k])
        ax.set_title(s)
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    return fig


def paper_figures(
    traces: pd.DataFrame, task_names: list[str], zoom: float = 0.5
) -> dict[str, Figure]:
    """The figures of one case's runs by file stem: ``errors``, ``errors_by_task``,
    ``joint_velocities`` and, when a strategy has scale factors, ``scales``."""
    figures = {
        "errors": errors_figure(traces, task_names),
        "errors_by_task": errors_by_task_figure(traces, task_names),
        "joint_velocities": joint_velocities_figure(traces, zoom),
    }
    scales = scales_figure(traces, task_names)
    if scales is not None:
        figures["scales"] = scales
    return figures


def plot_paper_figures(
    traces: pd.DataFrame, task_names: list[str], out: Path, zoom: float = 0.5
) -> list[Path]:
    """Write the figures of :func:`paper_figures` into ``out`` as ``<name>.png``; returns the
    files written."""
    out.mkdir(parents=True, exist_ok=True)
    return [save_figure(fig, out / f"{name}.png")
            for name, fig in paper_figures(traces, task_names, zoom).items()]  # fmt: skip


def _by_strategy(traces: pd.DataFrame) -> tuple[list[str], dict[str, pd.DataFrame]]:
    """The strategies of ``traces`` in order of appearance, and each one's rows."""
    strategies = list(dict.fromkeys(traces["strategy"]))
    return strategies, {s: traces[traces["strategy"] == s] for s in strategies}


def panel_grid(count: int, title: str, width: float = 4.8, height: float = 3.4,
               bottom: float = 0.6, row_gap: float = 0.95) -> tuple[Figure, list]:  # fmt: skip
    """A figure titled ``title`` with ``count`` panels in cells of ``width`` x ``height``
    inches, two per row (the unused ones hidden), ``bottom`` inches below the last row and
    ``row_gap`` between rows (see :func:`place_panels`); returns it and its panels."""
    cols = min(count, 2)
    rows = -(-count // cols)
    fig = Figure(figsize=(width * cols, height * rows))
    axes = fig.subplots(rows, cols, squeeze=False)
    place_panels(fig, rows, cols, bottom=bottom, gaps=(0.95, row_gap))
    fig.suptitle(title)
    for ax in axes.flat[count:]:
        ax.set_visible(False)
    return fig, list(axes.flat[:count])


def place_panels(fig: Figure, rows: int, cols: int, *, bottom: float = 0.6,
                 gaps: tuple[float, float] = (0.95, 0.95)) -> None:  # fmt: skip
    """Place the ``rows x cols`` panels of ``fig`` with fixed margins [in]: 0.85 left (tick
    and axis labels), 0.2 right, 0.75 top (the title and a panel title), ``bottom``, and
    ``gaps`` (width, height) between panels, room for a panel's labels and the title below.

    Fixed margins instead of ``tight_layout``, which measures every text of the figure (about
    as long as drawing it once).
    """
    width, height = fig.get_size_inches()
    panel_w = (width - 0.85 - 0.2 - (cols - 1) * gaps[0]) / cols
    panel_h = (height - 0.75 - bottom - (rows - 1) * gaps[1]) / rows
    fig.subplots_adjust(left=0.85 / width, right=1 - 0.2 / width, bottom=bottom / height,
                        top=1 - 0.75 / height, wspace=gaps[0] / panel_w,
                        hspace=gaps[1] / panel_h)  # fmt: skip


def save_figure(fig: Figure, path: Path) -> Path:
    """Write ``fig`` (laid out by :func:`place_panels`) as a PNG at ``path``, atomically;
    returns ``path``."""
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    return path
