"""The report of a parameter sweep: tables per scenario point, ranking, line plots, ``report.md``.

Files written into the results folder ``out`` (tables of :mod:`hqp_compare.metrics.sweep`):

- ``sweep_levels.csv``: per scenario point, variant and priority level: success rate with its
  Wilson 95 % band, median charged convergence time with its 25-75 % band, rise rate and band;
- ``sweep_strategies.csv``: per scenario point and variant: runs, failed runs, step time;
- ``sweep_axis_levels.csv``, ``sweep_axis_strategies.csv``: the same per swept axis and value,
  pooled over the other axes' values (the data of the figures);
- ``sweep_ranking.csv``: the verdict at each scenario point (:mod:`hqp_compare.metrics.verdict`,
  over the cases all of the point's variants ran): each variant's rank, keys and why;
- ``figures/sweep_<metric>_<axis>.png`` for each axis, ``metric`` one of ``success_rate``,
  ``convergence_time``, ``rise_rate`` (a panel per priority level) and ``step_time``: the metric
  against the axis's values, per variant a marker with its band as an interval bar, the
  variants side by side around each value and joined by a thin line, the legend right of the
  panels. A strategy axis is drawn for its own strategy only, a variant of it without that
  axis each, pooled over the scenario points. Values that are not all numbers (solver names)
  are evenly spaced categories, drawn without lines (there is nothing between them);
- ``report.md``: header, axes, the ranking per scenario point with each variant's reason (and
  the points an interrupted run left partial, with the cases left out of their ranking), the
  per-point tables, figures.

Every table is sorted by scenario point, variant and priority, so two reports diff cleanly.
"""

from __future__ import annotations

import json
import textwrap
from collections.abc import Mapping, Sequence
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import NullLocator, ScalarFormatter

from ..metrics.applicability import is_not_applicable, unranked_note
from ..metrics.sweep import (
    Axis,
    axes_from_manifest,
    format_value,
    partial_points,
    ranking,
    ranking_wide,
    reasons,
    scenario_keys,
    sweep_tables,
    variant_names,
)
from ..metrics.verdict import RULE
from ..storage import atomic_write
from ..storage.file_names import legacy_safe_name
from .figures import legend_right, palette, panel_title, save_figure
from .markdown import (
    escape_cell,
    header_lines,
    markdown_table,
    not_applicable_section,
    strategy_labels,
    write_report,
)

__all__ = ["Axis", "axes_from_manifest", "plot_sweep_figures", "write_sweep_report"]

#: The figures of each axis: file metric name, table, columns (value, lo, hi), y label, per level.
FIGURES = (
    ("success_rate", "axis_levels", ("success_rate", "success_lo", "success_hi"),
     "success rate (Wilson 95 %)", True),
    ("convergence_time", "axis_levels", ("t_median_s", "t_q25_s", "t_q75_s"),
     "charged convergence time [s] (median, 25-75 %)", True),
    ("rise_rate", "axis_levels", ("rise_rate", "rise_lo", "rise_hi"),
     "share of runs with a rise (Wilson 95 %)", True),
    ("step_time", "axis_strategies", ("step_time_median_us", "step_time_q25_us",
     "step_time_q75_us"), "median step time of a run [us] (median, 25-75 %)", False),
)  # fmt: skip


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


#: Numbers whose gaps differ by more than this factor (e.g. ``0, 1, 5, 20, 1e6``: a linear
#: axis would stack all but the last at one point, and a zero allows no log axis) are placed
#: at even steps in their order, as categories.
UNEVEN = 100.0


def _positions(axis: Axis, values: pd.Series) -> tuple[dict[object, float], bool, bool]:
    """Where each value of ``axis`` goes on the x axis, whether it is categorical, whether the
    x axis is logarithmic (positive numbers spanning more than a factor 10). Numbers that fit
    neither a linear nor a log axis (gaps more than :data:`UNEVEN` apart) are categories in
    increasing order."""
    present = list(dict.fromkeys(values))
    if all(_is_number(v) for v in present):
        x = np.asarray(present, dtype=float)
        log = bool(np.all(x > 0) and x.max() > 10 * x.min())
        gaps = np.diff(np.unique(np.log10(x) if log else x))
        if gaps.size < 2 or gaps.max() <= UNEVEN * gaps.min():
            return {v: float(v) for v in present}, False, log
        return {v: float(i) for i, v in enumerate(sorted(present))}, True, False
    known = [v for v in axis.values if v in present]
    ordered = known + [v for v in present if v not in known]
    return {v: float(i) for i, v in enumerate(ordered)}, True, False


def plot_sweep_figures(
    tables: Mapping[str, pd.DataFrame], axes: Sequence[Axis], out: Path
) -> list[Path]:
    """Write the plots of each axis into ``out`` (see the module docstring); returns the files
    written."""
    written = []
    for axis in axes:
        for metric, name, (mid, lo, hi), ylabel, per_level in FIGURES:
            table = tables[name]
            table = table[table["axis"] == axis.key]
            if table.empty:
                continue
            levels = sorted(int(p) for p in table["priority"].unique()) if per_level else [0]
            whose = f" ({axis.strategy} only)" if axis.strategy else ""
            fig = sweep_figure(table, axis, levels, (mid, lo, hi), metric,
                               f"{ylabel} vs {axis.key}{whose}")  # fmt: skip
            name = f"sweep_{metric}_{legacy_safe_name(axis.key)}.png"  # (format 3's names)
            written.append(save_figure(fig, out / name))
    return written


def sweep_figure(table: pd.DataFrame, axis: Axis, levels: list[int],
                 columns: tuple[str, str, str], metric: str, title: str) -> Figure:  # fmt: skip
    """One panel per priority level (``[0]``: one for the whole run) of ``metric`` against the
    values of ``axis``: per variant, markers at ``columns[0]`` with bars from ``columns[1]``
    to ``columns[2]``, side by side around each value (joined by a thin line on a numeric
    axis); the legend right of the panels; ``title`` wrapped to the figure's width. Fixed
    margins (the title's lines, the tick labels of a categorical axis) around the panels, as
    the trace figures' (:func:`~.figures.legend_right`)."""
    where, categorical, log = _positions(axis, table["value"])
    variants = list(dict.fromkeys(table["variant"]))
    colours = dict(zip(variants, palette(len(variants)), strict=True))
    cols = min(len(levels), 2)
    rows = -(-len(levels) // cols)
    fig = Figure(figsize=(4.6 * cols + 2.0, 3.2 * rows + 0.8))
    panels = list(fig.subplots(rows, cols, squeeze=False, sharex=True, sharey=True).flat)
    wrapped = textwrap.fill(title, int(8 * (4.6 * cols + 2.0)))
    fig.suptitle(wrapped)
    x_all = np.unique(np.asarray(list(where.values()), dtype=float))
    x_all = np.log10(x_all) if log else x_all
    cell = float(np.diff(x_all).min()) if x_all.size > 1 else 1.0  # between two values
    for i, (ax, level) in enumerate(zip(panels, levels, strict=False)):
        here = table[table["priority"] == level] if level else table
        for variant, g in here.groupby("variant", sort=False):
            g = g.assign(x=g["value"].map(where)).sort_values("x")
            x = g["x"].to_numpy(dtype=float)
            y, low, high = (g[c].to_numpy(dtype=float) for c in columns)
            shift = 0.25 * cell * ((variants.index(variant) + 0.5) / len(variants) - 0.5)
            x = x * 10**shift if log else x + shift  # side by side in a quarter of a cell
            spread = [np.maximum(y - low, 0), np.maximum(high - y, 0)]  # rounding
            ax.errorbar(x, y, yerr=spread, fmt="o", ms=4, capsize=2, elinewidth=1,
                        color=colours[variant], linestyle="none" if categorical else "-",
                        linewidth=0.6)  # fmt: skip
        if log:
            ax.set_xscale("log")
        if categorical or len(where) <= 8:  # ticks at the values, the groups around them
            ax.set_xticks(list(where.values()))
            ax.set_xticklabels([format_value(v) for v in where], fontsize=8,
                               rotation=20 if categorical else 0)  # fmt: skip
            ax.xaxis.set_minor_locator(NullLocator())
        if metric == "step_time" and (here[columns[0]] > 0).any():
            ax.set_yscale("log")
            ax.yaxis.set_major_formatter(ScalarFormatter())
            ax.yaxis.set_minor_formatter(ScalarFormatter())
        if metric.endswith("_rate"):
            ax.set_ylim(-0.04, 1.04)
        panel_title(ax, f"priority {level}" if level else "strategy step time")
        if i + cols >= len(levels):  # no panel below
            ax.xaxis.set_tick_params(labelbottom=True)
            ax.set_xlabel(axis.key)
        if i % cols == 0:
            ax.set_ylabel(title.split(" (")[0])
        ax.grid(alpha=0.3, which="both")
    for ax in panels[len(levels) :]:
        ax.set_visible(False)
    # the panels share their y axis (no tick labels between columns) and their x axis (tick
    # labels between rows only above a missing panel)
    row_gap = 0.75 if len(levels) % cols else 0.45
    legend_right(fig, [Line2D([], [], color=c, marker="o", ms=4) for c in colours.values()],
                 variants, "variant", top=0.55 + TITLE_LINE * (wrapped.count("\n") + 1),
                 bottom=0.9 if categorical else 0.6, gaps=(0.3, row_gap))  # fmt: skip
    return fig


#: Height [in] of a line of a figure's title.
TITLE_LINE = 0.2


def _missing_as_blank(frame: pd.DataFrame) -> pd.DataFrame:
    return frame.astype(object).where(frame.notna(), "")


def write_sweep_report(
    out: Path,
    tasks: pd.DataFrame,
    runs: pd.DataFrame,
    manifest: dict,
    axes: Sequence[Axis],
    horizon: float,
    figures: bool = True,
) -> dict[str, pd.DataFrame]:
    """Compute the sweep tables and write the CSVs, figures and ``out/report.md``.

    Parameters
    ----------
    tasks, runs
        The results tables, one column per swept key after the schema's.
    manifest
        The folder's manifest (header, sweep size).
    axes
        The swept axes (:func:`axes_from_manifest`).
    horizon
        ``H`` [s] charged to unconverged tasks.
    figures
        Also draw the figures.

    Returns
    -------
    dict
        The tables of :func:`~hqp_compare.metrics.sweep.sweep_tables` and ``ranking``.
    """
    tables = sweep_tables(tasks, runs, axes, horizon)
    order = strategy_labels(manifest)
    tables["ranking"] = ranking(tasks, runs, axes, horizon, order)
    for name, frame in tables.items():
        atomic_write(out / f"sweep_{name}.csv", partial(frame.to_csv, index=False))
    written = plot_sweep_figures(tables, axes, out / "figures") if figures else []

    points = scenario_keys(axes)
    scenario = manifest.get("scenario") or {}
    settings = dict(scenario.get("settings") or {})
    n_points = (scenario.get("sweep") or {}).get("points")
    failed = runs[(runs["status"] != "ok") & ~is_not_applicable(runs)]
    named = runs.assign(variant=variant_names(runs, axes))
    failed = failed.assign(variant=variant_names(failed, axes),
                           error=failed["error"].map(escape_cell))  # fmt: skip
    own = [a.key for a in axes if a.strategy is not None]
    uneven = partial_points(tasks, axes)
    partial_lines = [
        "Partial points (not every variant ran every case there): ranked on the `compared` cases,"
        " those all of the point's variants ran, without the `missing` variants, which ran none;"
        " the tables below keep every run",
        "",
        markdown_table(_missing_as_blank(uneven.drop(columns="missing").assign(
            left_out=uneven["cases"] - uneven["compared"], missing=uneven["missing"]))),
        "",
    ] if len(uneven) else []  # fmt: skip
    axes_table = pd.DataFrame(
        [(a.key, a.strategy or "every strategy", ", ".join(map(format_value, a.values)))
         for a in axes], columns=["key", "applies to", "values"],
    )  # fmt: skip
    lines = [
        *header_lines(manifest, out, "sweep report",
                      [f"- settings: {json.dumps(settings, sort_keys=True)}"],
                      with_seed=True),  # fmt: skip
        f"- sweep: {n_points} point(s); runs saved: {len(runs)}; failed runs: {len(failed)}",
        f"- conventions: unconverged tasks charged at the horizon H = {horizon:g} s; bands: "
        "Wilson 95 % for rates, 25-75 % for times; a variant is a strategy label with the "
        "values of its own axes",
        "",
        "## Swept axes",
        "",
        markdown_table(axes_table) if axes else "none",
        "",
        f"## Ranking of the variants per scenario point ({RULE})",
        "",
        markdown_table(_missing_as_blank(ranking_wide(tables["ranking"], axes, order))),
        "",
        "Why, per scenario point and variant:",
        "",
        *(f"- {line}" for line in reasons(tables["ranking"], axes)),
        *(f"- {line}" for line in unranked_note(named, [*points, "variant"])),
        "",
        *not_applicable_section(named, [*points, "variant"]),
        *partial_lines,
        "## Success rate [Wilson 95 %] and charged convergence time [s] per scenario point, "
        "variant and priority level",
        "",
        markdown_table(_missing_as_blank(tables["levels"][
            [*points, "variant", "priority", "runs", "success_rate", "success_lo", "success_hi",
             "t_median_s", "t_q25_s", "t_q75_s", "rise_rate"]])),
        "",
        "## Failed runs and step time of the strategy [us] per scenario point and variant",
        "",
        markdown_table(_missing_as_blank(tables["strategies"].drop(columns=["strategy", *own]))),
        "",
        "## Failed runs",
        "",
        markdown_table(_missing_as_blank(failed[[*points, "case", "variant", "error"]]))
        if len(failed) else "none",
        "",
    ]  # fmt: skip
    write_report(out, lines, written)
    return tables
