"""Figures of single-case runs, after the paper's Figs. 1-7."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ..simulation.trace import level_name, named_columns
from ..storage import atomic_write, ensure_folder
from .log_grid import fast_minor_log_grid

#: Largest number of panels in a row of the trace figures.
ROW = 3
#: Opacity of the panels' grid lines.
GRID_ALPHA = 0.3


def palette(count: int) -> list:
    """``count`` distinct colours: tab10, tab20, or tab20, tab20b and tab20c (60) in turn."""
    import matplotlib

    names = ["tab10"] if count <= 10 else ["tab20"] if count <= 20 else ["tab20", "tab20b",
                                                                          "tab20c"]  # fmt: skip
    cycle = [c for n in names for c in matplotlib.colormaps[n].colors]  # type: ignore[attr-defined]
    return [cycle[i % len(cycle)] for i in range(count)]


def _grid(count: int, title: str, ylabel: str, width: float = 4.2, height: float = 3.0):
    """A figure titled ``title`` with ``count`` panels sharing the time axis, ``ROW`` per row
    (x labels on the last row, y labels on the first column), placed when its legend is
    (:func:`legend_right`); returns it and its panels."""
    cols = min(count, ROW)
    rows = -(-count // cols)
    fig = Figure(figsize=(width * cols + 2.2, height * rows + 0.6))
    axes = fig.subplots(rows, cols, squeeze=False, sharex=True)
    fig.suptitle(title)
    for ax in axes.flat[count:]:
        ax.set_visible(False)
    for ax in axes.flat[:count]:
        ax.grid(alpha=GRID_ALPHA, which="both")
    for ax in axes.flat[max(count - cols, 0) : count]:
        ax.xaxis.set_tick_params(labelbottom=True)
        ax.set_xlabel("t [s]")
    for ax in axes[:, 0]:
        ax.set_ylabel(ylabel)
    return fig, list(axes.flat[:count])


def panel_title(ax, title: str) -> None:
    """``title`` above the panel at its top edge: placed, not found (matplotlib would measure
    the tick labels of every panel at each draw to clear labels on top, which none has)."""
    ax.set_title(title, y=1.0)


#: Narrowest panel [in] of the trace figures: a wider legend widens the figure instead.
MIN_PANEL = 2.0
#: Fixed margin [in] left of the panels (tick and axis labels) and gap [in] between two panels
#: of :func:`place_panels`.
LEFT, GAP = 0.85, 0.95


def legend_right(fig: Figure, handles: list, labels: list[str], title: str | None = None, *,
                 top: float = 0.75, bottom: float = 0.6,
                 gaps: tuple[float, float] = (GAP, 0.75)) -> None:  # fmt: skip
    """A figure legend in the top right corner, in columns of at most 20 entries (more columns
    where the figure is too short for them), and the figure's grid of panels placed left of it
    (:func:`place_panels`, with ``top``, ``bottom`` and ``gaps`` [in] and the legend's
    measured width: a constrained layout measures every text of the figure, twice); a legend
    that would leave a panel narrower than :data:`MIN_PANEL` widens the figure."""
    width, height = fig.get_size_inches()
    title_h = top - 0.15  # [in] from the top: the title's height
    cols = -(-len(labels) // 20)
    while True:
        legend = fig.legend(handles, labels, loc="upper right", fontsize=8, title=title,
                            title_fontsize=8, ncols=cols, frameon=False,
                            bbox_to_anchor=(1 - 0.05 / width, 1 - title_h / height))  # fmt: skip
        extent = legend.get_window_extent()
        if extent.height / fig.dpi <= height - title_h - 0.1 or cols >= len(labels):
            break
        legend.remove()
        cols += 1
    spec = fig.axes[0].get_subplotspec()
    assert spec is not None  # a panel of a grid
    rows, panel_cols = spec.get_gridspec().get_geometry()
    room = extent.width / fig.dpi + 0.3
    need = LEFT + room + (panel_cols - 1) * gaps[0] + panel_cols * MIN_PANEL
    if width < need:
        fig.set_size_inches(need, height)
        legend.set_bbox_to_anchor((1 - 0.05 / need, 1 - title_h / height), fig.transFigure)
    place_panels(fig, rows, panel_cols, gaps=gaps, right=room, top=top, bottom=bottom)


def _task_label(name: str, priority: int) -> str:
    return f"{name} (priority {priority})"


def _tolerance(ax, tol: float, **style) -> None:
    ax.axhline(tol, linestyle=(0, (4, 3)), linewidth=1.0, **{"color": "0.3", **style})


def _log_errors(ax, tolerances: list[float]) -> None:
    """Log scale from a hundredth of the smallest tolerance (or 1e-6 without one), the top
    autoscaled to what is drawn so far; its minor grid as :func:`.log_grid.fast_minor_log_grid`
    draws it."""
    ax.set_yscale("log")
    ax.set_ylim(min(tolerances) / 100 if tolerances else 1e-6, None)
    fast_minor_log_grid(ax)


def errors_figure(traces: pd.DataFrame, task_names: Sequence[str],
                  priorities: Sequence[int]) -> Figure:  # fmt: skip
    """Task-error norms ``||e_k||`` (task units, log scale) over time [s], one panel per
    strategy (paper Figs. 1, 3, 5), each task in its colour, its tolerance dashed."""
    strategies, by = _by_strategy(traces)
    fig, axes = _grid(len(strategies), "Task-error norms (tolerances dashed)", "||e_k||")
    colours = palette(len(task_names))
    tols = _tolerances(traces, task_names)
    shared = len(set(tols.values())) == 1
    for ax, s in zip(axes, strategies, strict=True):
        errors = named_columns(by[s], "error")
        for k, name in enumerate(task_names):
            ax.plot(by[s]["t"], by[s][errors[name]], color=colours[k])
            if name in tols and not shared:
                _tolerance(ax, tols[name], color=colours[k])
        if shared:
            _tolerance(ax, next(iter(tols.values())))
        _log_errors(ax, list(tols.values()))
        panel_title(ax, s)
    handles = [Line2D([], [], color=c) for c in colours]
    labels = [_task_label(n, p) for n, p in zip(task_names, priorities, strict=True)]
    if tols:
        handles.append(Line2D([], [], color="0.3" if shared else "0.5", linestyle=(0, (4, 3))))
        labels.append("tolerance" if shared else "tolerance (task's colour)")
    legend_right(fig, handles, labels, "task")
    return fig


def errors_by_task_figure(traces: pd.DataFrame, task_names: Sequence[str],
                          priorities: Sequence[int]) -> Figure:  # fmt: skip
    """Each task's error norm under every strategy (log scale), one panel per task titled
    with its priority level as the tables number it, its tolerance dashed."""
    strategies, by = _by_strategy(traces)
    fig, axes = _grid(len(task_names), "Each task's error under every strategy", "||e_k||")
    colours = dict(zip(strategies, palette(len(strategies)), strict=True))
    tols = _tolerances(traces, task_names)
    for ax, name, priority in zip(axes, task_names, priorities, strict=True):
        for s in strategies:
            ax.plot(by[s]["t"], by[s][named_columns(by[s], "error")[name]], color=colours[s])
        if name in tols:
            _tolerance(ax, tols[name])
        _log_errors(ax, list(tols.values()))
        panel_title(ax, f"priority {priority}: {name}")
    handles = [Line2D([], [], color=c) for c in colours.values()]
    labels = list(strategies)
    if tols:
        handles.append(Line2D([], [], color="0.3", linestyle=(0, (4, 3))))
        labels.append("tolerance")
    legend_right(fig, handles, labels, "strategy")
    return fig


def joint_velocities_figure(traces: pd.DataFrame, zoom: float = 0.5) -> Figure:
    """Joint velocities [rad/s] over the first ``zoom`` s, one panel per strategy (Figs. 2, 4,
    7): each joint in its colour, named in the legend; its bounds dashed in the same colour
    (one grey pair when every joint has the same constant bounds; infinite ones not drawn)."""
    strategies, by = _by_strategy(traces)
    fig, axes = _grid(len(strategies), f"Joint velocities (first {zoom:g} s; bounds dashed)",
                      "qdot [rad/s]")  # fmt: skip
    joints = list(named_columns(traces, "qdot"))
    colours = palette(len(joints))
    for ax, s in zip(axes, strategies, strict=True):
        early = by[s][by[s]["t"] <= zoom]
        qdot = named_columns(early, "qdot")
        bounds = [named_columns(early, q) for q in ("qdot_min", "qdot_max")]
        values = [early[list(b.values())].to_numpy(dtype=float) for b in bounds if b]
        common = bool(values) and all(np.unique(v[np.isfinite(v)]).size <= 1 for v in values)
        for j, joint in enumerate(joints):
            ax.plot(early["t"], early[qdot[joint]], lw=1.2, color=colours[j])
            for b in bounds if not common else ():
                if joint in b and np.isfinite(early[b[joint]]).any():
                    ax.plot(early["t"], early[b[joint]], lw=0.8, linestyle=(0, (4, 3)),
                            color=colours[j], alpha=0.8)  # fmt: skip
        for v in values if common else ():
            finite = v[np.isfinite(v)]
            if finite.size:
                _tolerance(ax, float(finite[0]))
        panel_title(ax, s)
    handles = [Line2D([], [], color=c) for c in colours]
    handles.append(Line2D([], [], color="0.5", linestyle=(0, (4, 3))))
    legend_right(fig, handles, [*joints, "bounds"], "joint")
    return fig


def scales_figure(traces: pd.DataFrame, task_names: Sequence[str],
                  priorities: Sequence[int]) -> Figure | None:  # fmt: skip
    """The scale factors in [0, 1] of the strategies that have them (alpha: Fig. 6), one panel
    per such strategy, a line per priority level; None when no strategy has any."""
    strategies, by = _by_strategy(traces)
    scaled = [s for s in strategies
              if by[s][list(named_columns(by[s], "scale").values())].notna().any().any()]
    if not scaled:
        return None
    fig, axes = _grid(len(scaled), "Scale factors per priority level", "scale")
    levels = list(dict.fromkeys(priorities))
    colours = palette(len(levels))
    for ax, s in zip(axes, scaled, strict=True):
        scales = named_columns(by[s], "scale")
        for level, colour in zip(levels, colours, strict=True):
            ax.plot(by[s]["t"], by[s][scales[level_name(level)]], color=colour)
        panel_title(ax, s)
        ax.set_ylim(-0.05, 1.05)
    names = {level: ", ".join(n for n, p in zip(task_names, priorities, strict=True)
                              if p == level) for level in levels}  # fmt: skip
    legend_right(fig, [Line2D([], [], color=c) for c in colours],
                 [f"{level}: {names[level]}" for level in levels], "priority level")
    return fig


def _tolerances(traces: pd.DataFrame, task_names: Sequence[str]) -> dict[str, float]:
    """Each task's tolerance (task units) from the ``tol[...]`` columns (none in a format-2
    trace)."""
    tol = named_columns(traces, "tol")
    return {n: float(traces[tol[n]].iloc[0]) for n in task_names if n in tol}


def paper_figures(traces: pd.DataFrame, task_names: Sequence[str], priorities: Sequence[int],
                  zoom: float = 0.5) -> dict[str, Figure]:  # fmt: skip
    """The figures of one case's runs by file stem: ``errors``, ``errors_by_task``,
    ``joint_velocities`` and, when a strategy has scale factors, ``scales``; ``task_names``
    and ``priorities`` are the case's tasks in priority order."""
    figures = {
        "errors": errors_figure(traces, task_names, priorities),
        "errors_by_task": errors_by_task_figure(traces, task_names, priorities),
        "joint_velocities": joint_velocities_figure(traces, zoom),
    }
    scales = scales_figure(traces, task_names, priorities)
    if scales is not None:
        figures["scales"] = scales
    return figures


def plot_paper_figures(traces: pd.DataFrame, task_names: Sequence[str],
                       priorities: Sequence[int], out: Path, zoom: float = 0.5
                       ) -> list[Path]:  # fmt: skip
    """Write the figures of :func:`paper_figures` into ``out`` as ``<name>.png``; returns the
    files written."""
    ensure_folder(out)
    figures = paper_figures(traces, task_names, priorities, zoom)
    return [save_figure(fig, out / f"{name}.png") for name, fig in figures.items()]


def _by_strategy(traces: pd.DataFrame) -> tuple[list[str], dict[str, pd.DataFrame]]:
    """The strategies of ``traces`` in order of appearance, and each one's rows."""
    strategies = list(dict.fromkeys(traces["strategy"]))
    return strategies, {s: traces[traces["strategy"] == s] for s in strategies}


def panel_grid(count: int, title: str, width: float = 4.8, height: float = 3.4,
               bottom: float = 0.6, row_gap: float = GAP,
               legend: float = 0.0) -> tuple[Figure, list]:  # fmt: skip
    """A figure titled ``title`` with ``count`` panels in cells of ``width`` x ``height``
    inches, two per row (the unused ones hidden), ``bottom`` inches below the last row,
    ``row_gap`` between rows and ``legend`` inches right of the panels for a figure legend (see
    :func:`place_panels`); returns it and its panels."""
    cols = min(count, 2)
    rows = -(-count // cols)
    fig = Figure(figsize=(width * cols + legend, height * rows))
    axes = fig.subplots(rows, cols, squeeze=False)
    place_panels(fig, rows, cols, bottom=bottom, gaps=(GAP, row_gap), right=0.2 + legend)
    fig.suptitle(title)
    for ax in axes.flat[count:]:
        ax.set_visible(False)
    return fig, list(axes.flat[:count])


def place_panels(fig: Figure, rows: int, cols: int, *, bottom: float = 0.6,
                 gaps: tuple[float, float] = (GAP, GAP), right: float = 0.2,
                 top: float = 0.75) -> None:  # fmt: skip
    """Place the ``rows x cols`` panels of ``fig`` with fixed margins [in]: :data:`LEFT` (tick
    and axis labels), ``right``, ``top`` (the title and a panel title), ``bottom``, and
    ``gaps`` (width, height) between panels, room for a panel's labels and the title below.

    Fixed margins instead of ``tight_layout``, which measures every text of the figure (about
    as long as drawing it once).
    """
    width, height = fig.get_size_inches()
    panel_w = (width - LEFT - right - (cols - 1) * gaps[0]) / cols
    panel_h = (height - top - bottom - (rows - 1) * gaps[1]) / rows
    fig.subplots_adjust(left=LEFT / width, right=1 - right / width, bottom=bottom / height,
                        top=1 - top / height, wspace=gaps[0] / panel_w,
                        hspace=gaps[1] / panel_h)  # fmt: skip


def save_figure(fig: Figure, path: Path) -> Path:
    """Write ``fig`` (laid out by :func:`place_panels`) as a PNG at ``path``, atomically;
    returns ``path``."""
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    return path
