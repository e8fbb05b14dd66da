"""The figures' labels: joints, tasks and levels by name, bounds and tolerances drawn as such,
titles whole; and a results-format-2 folder (index-named trace columns) still loads and
reports."""

from __future__ import annotations

import shutil

import numpy as np
import pandas as pd
import pytest
from conftest import ROOT, short_paper
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

import hqp_compare as hc
from hqp_compare.cli import main
from hqp_compare.metrics.sweep import Axis
from hqp_compare.reporting.figures import (
    errors_by_task_figure,
    joint_velocities_figure,
    scales_figure,
)
from hqp_compare.reporting.robot_figures import plot_stick_figures
from hqp_compare.reporting.sweep_report import sweep_figure
from hqp_compare.scenario import load_scenario

PAPER_TASKS = ["a: EE position", "b: EE orientation", "c: link-2 position"]


def legend_texts(fig: Figure) -> list[str]:
    """The entries of the figure's legends and of its panels' legends."""
    legends = [*fig.legends, *(ax.get_legend() for ax in fig.axes if ax.get_legend())]
    return [t.get_text() for legend in legends for t in legend.get_texts()]


def titles(fig: Figure) -> list[str]:
    return [ax.get_title() for ax in fig.axes if ax.get_visible()]


def dashed_levels(ax) -> list[float]:
    """The heights of the dashed horizontal lines of a panel."""
    return [float(line.get_ydata()[0]) for line in ax.get_lines()
            if line.get_linestyle() != "-" and np.ptp(line.get_ydata()) == 0]  # fmt: skip


def inside(fig: Figure) -> bool:
    """Whether everything ``fig`` draws (titles, tick and axis labels, legend) lies inside
    it: nothing clipped."""
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    drawn, box = fig.get_tightbbox(canvas.get_renderer()), fig.bbox_inches  # inches
    tol = 0.01
    return (drawn.x0 >= box.x0 - tol and drawn.x1 <= box.x1 + tol and drawn.y0 >= box.y0 - tol
            and drawn.y1 <= box.y1 + tol)  # fmt: skip


def apart(fig: Figure) -> bool:
    """Whether the drawn boxes of ``fig``'s visible panels (with their tick labels, axis labels
    and titles), its legends and its title overlap none of one another."""
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    boxes = [ax.get_tightbbox(renderer) for ax in fig.axes if ax.get_visible()]
    boxes += [legend.get_window_extent(renderer) for legend in fig.legends]
    if fig._suptitle is not None:
        boxes.append(fig._suptitle.get_window_extent(renderer))
    return not any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1 :])


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("paper")
    return hc.run(short_paper(tmp), strategies=["alpha", "clip", "hqp"], progress=False)


def test_paper_figures_name_tasks_levels_and_draw_tolerances(paper):
    fig = paper.plot_errors(by_task=True)
    assert titles(fig) == [f"priority {k + 1}: {name}" for k, name in enumerate(PAPER_TASKS)]
    assert legend_texts(fig) == ["clip", "alpha", "hqp", "tolerance"]  # the scenario's order
    assert all(1e-3 in dashed_levels(ax) for ax in fig.axes)
    fig = paper.plot_errors()
    assert titles(fig) == ["clip", "alpha", "hqp"]
    assert legend_texts(fig) == [f"{n} (priority {k + 1})" for k, n in enumerate(PAPER_TASKS)] + [
        "tolerance"]  # fmt: skip
    assert all(1e-3 in dashed_levels(ax) for ax in fig.axes)
    assert all(ax.get_yscale() == "log" for ax in fig.axes)
    assert inside(fig)


def test_joint_velocities_draw_bounds_as_bounds(paper):
    fig = paper.plot_joint_velocities(zoom=0.05)
    entries = legend_texts(fig)
    assert entries == [f"joint{j}" for j in range(1, 7)] + ["bounds"]
    assert not any("min" in e or "max" in e for e in entries)
    for ax in fig.axes:  # the paper's box is +-10 rad/s on every joint: one grey pair
        assert sorted(dashed_levels(ax)) == [-10.0, 10.0]
        colours = {line.get_color() for line in ax.get_lines() if line.get_linestyle() == "-"}
        assert len(colours) == 6


def test_scales_are_per_level(paper):
    fig = paper.plot_scales()
    assert titles(fig) == ["alpha"]
    assert legend_texts(fig) == [f"{k + 1}: {n}" for k, n in enumerate(PAPER_TASKS)]


def test_traces_are_named_by_joint_task_and_level(paper):
    wide = paper.traces(strategy="alpha")
    assert {"q[joint1]", "qdot[joint6]", "qdot_min[joint1]", "qdot_max[joint6]",
            "error[b: EE orientation]", "tol[c: link-2 position]",
            "scale[level 3]"} <= set(wide.columns)  # fmt: skip
    assert not any(c.startswith(("q_", "qdot_1", "error_", "scale_")) for c in wide.columns)
    long = paper.traces(strategy="alpha", wide=False)
    assert set(long.loc[long["quantity"] == "scale", "name"]) == {"level 1", "level 2",
                                                                  "level 3"}  # fmt: skip


@pytest.fixture(scope="module")
def talos(tmp_path_factory):
    """Ten steps of alpha and hqp on Talos: both feet at priority 1, a free-flyer base."""
    tmp = tmp_path_factory.mktemp("talos")
    text = (ROOT / "scenarios" / "talos.toml").read_text()
    old = next(line for line in text.splitlines() if line.startswith("horizon"))
    path = tmp / "talos.toml"
    path.write_text(text.replace(old, "horizon = 0.05"))
    case = load_scenario(path).cases[0]
    return case, hc.run(path, strategies=["alpha", "hqp"], progress=False).traces()


def test_shared_levels_are_labelled_as_the_tables_number_them(talos):
    case, frame = talos
    names = [t.name for t in case.tasks]
    fig = errors_by_task_figure(frame, names, case.priorities)
    assert titles(fig) == [f"priority {p}: {n}" for n, p in zip(names, case.priorities,
                                                                 strict=True)]  # fmt: skip
    assert titles(fig)[:3] == ["priority 1: left foot", "priority 1: right foot",
                               "priority 2: com xy"]  # fmt: skip
    fig = scales_figure(frame, names, case.priorities)
    assert fig is not None and legend_texts(fig)[0] == "1: left foot, right foot"
    assert len(legend_texts(fig)) == 4  # four levels, not five tasks
    assert [c for c in frame.columns if c.startswith("scale[")] == [
        f"scale[level {k}]" for k in (1, 2, 3, 4)]  # fmt: skip


def test_robot_joint_velocities_are_named_with_their_bounds(talos):
    case, frame = talos
    fig = joint_velocities_figure(frame, zoom=0.05)
    entries = legend_texts(fig)
    assert entries == [*case.robot.joint_names, "bounds"]
    assert "root_joint:wz" in entries and "leg_left_1_joint" in entries
    colours = [line.get_color() for line in fig.axes[0].get_lines() if line.get_linestyle() == "-"]
    assert len({tuple(np.round(c, 3)) for c in colours}) == case.robot.nv  # one each
    assert frame.filter(like="q[root_joint:q").shape[1] == 4  # the base quaternion


def test_trace_figures_keep_panels_legend_and_title_apart_and_inside(paper, talos):
    """Laid out with fixed margins and the legend's measured width: a 38-joint legend of two
    columns, a grid whose last row is short, one panel alone, a legend wider than the figure
    (a 300-character label)."""
    case, frame = talos
    names = [t.name for t in case.tasks]
    long = paper.traces().replace({"strategy": {"clip": "x" * 300}})
    figures = [paper.plot_errors(), paper.plot_errors(by_task=True), paper.plot_scales(),
               joint_velocities_figure(frame, zoom=0.05),
               errors_by_task_figure(frame, names, case.priorities),
               errors_by_task_figure(long, PAPER_TASKS, [1, 2, 3])]  # fmt: skip
    assert [len([ax for ax in f.axes if ax.get_visible()]) for f in figures] == [3, 3, 1, 2, 5, 3]
    assert [len(legend_texts(f)) for f in figures[3:]] == [case.robot.nv + 1, 3, 4]
    assert figures[-1].get_size_inches()[0] > figures[1].get_size_inches()[0] + 10
    for fig in figures:
        assert apart(fig) and inside(fig), fig._suptitle.get_text()


def test_sweep_figure_keeps_the_whole_title_and_its_labels_inside():
    axis = Axis("random.limits.velocity_scale", (0.25, 0.5, 1.0, 2.0))
    rows = [{"axis": axis.key, "value": v, "variant": f"variant-{i}", "priority": p,
             "success_rate": 0.5, "success_lo": 0.1, "success_hi": 0.9}
            for v in axis.values for i in range(8) for p in (1, 2, 3)]  # fmt: skip
    title = f"success rate (Wilson 95 %) vs {axis.key}"
    fig = sweep_figure(pd.DataFrame(rows), axis, [1, 2, 3], ("success_rate", "success_lo",
                       "success_hi"), "success_rate", title)  # fmt: skip
    assert fig.get_suptitle().replace("\n", " ") == title
    assert titles(fig) == ["priority 1", "priority 2", "priority 3"]
    assert legend_texts(fig) == [f"variant-{i}" for i in range(8)]
    assert not any(ax.get_legend() for ax in fig.axes)  # outside the data
    assert all(not ax.collections or all(c.get_alpha() in (None, 1) for c in ax.collections)
               for ax in fig.axes)  # bars, no shaded bands  # fmt: skip
    assert inside(fig) and apart(fig)


def test_sweep_figures_keep_panels_legend_and_title_apart_and_inside():
    """Fixed margins around a sweep's panels: a title of two lines, a categorical axis (its
    tick labels turned), one panel alone, a full grid, a legend of 30 variants."""
    levels = Axis("strategies.alpha.inverse", ("pseudoinverse", "transpose"))
    scale = Axis("random.limits.velocity_scale", (0.25, 0.5, 1.0, 2.0))
    figures = []
    shapes = ((levels, [0], 3), (scale, [1, 2], 30), (levels, [1, 2, 3, 4], 2))
    for axis, priorities, count in shapes:
        rows = [{"axis": axis.key, "value": v, "variant": f"variant-{i}", "priority": p,
                 "mid": 2.0 + i, "lo": 1.0, "hi": 40.0}
                for v in axis.values for i in range(count) for p in priorities]  # fmt: skip
        title = f"median step time of a run [us] (median, 25-75 %) vs {axis.key} (alpha only)"
        figures.append(sweep_figure(pd.DataFrame(rows), axis, priorities, ("mid", "lo", "hi"),
                                    "step_time", title))  # fmt: skip
    assert "\n" in figures[0].get_suptitle()  # wrapped: one panel is narrow
    assert [len(legend_texts(f)) for f in figures] == [3, 30, 2]
    for fig in figures:
        assert apart(fig) and inside(fig), fig.get_suptitle()


def test_numbers_of_very_uneven_gaps_are_placed_evenly_in_order():
    """``0, 1, 5, 20, 1e6`` (an activation buffer's values): a linear axis would stack four of
    them at one point and a zero allows no log axis, so they go at even steps, in increasing
    order, each tick labelled and no two labels overlapping; even gaps stay a linear axis."""
    axis = Axis("strategies.sns.activation_buffer", (0.0, 1.0, 5.0, 20.0, 1e6))
    rows = [{"axis": axis.key, "value": v, "variant": "sns", "priority": 1, "mid": 0.5,
             "lo": 0.2, "hi": 0.9} for v in (1e6, 0.0, 20.0, 5.0, 1.0)]  # fmt: skip
    fig = sweep_figure(pd.DataFrame(rows), axis, [1], ("mid", "lo", "hi"), "success_rate",
                       f"success rate vs {axis.key}")  # fmt: skip
    ax = fig.axes[0]
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    assert list(ax.get_xticks()) == [0, 1, 2, 3, 4]
    labels = [t for t in ax.get_xticklabels() if t.get_text()]
    assert [t.get_text() for t in labels] == ["0", "1", "5", "20", "1e+06"]
    boxes = [t.get_window_extent(canvas.get_renderer()) for t in labels]
    assert not any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1 :])
    even = Axis("random.limits.velocity_scale", (0.5, 1.0, 1.5))
    rows = [{**row, "axis": even.key, "value": v}
            for row, v in zip(rows[:3], even.values, strict=True)]
    fig = sweep_figure(pd.DataFrame(rows), even, [1], ("mid", "lo", "hi"), "success_rate", "s")
    assert list(fig.axes[0].get_xticks()) == [0.5, 1.0, 1.5]


def test_robot_figure_merges_equal_ends_on_equal_axes(tmp_path):
    start = np.array([[0.0, 0, 0], [0, 0, 0.5], [0.3, 0, 0.8]])
    end = np.array([[0.0, 0, 0], [0, 0, 0.5], [0.0, 0.3, 0.8]])
    path = plot_stick_figures(start, {"hqp": end, "sns": end + 1e-5, "clip": start},
                              [-1, 0, 1], np.zeros((0, 3)), tmp_path / "robot.png", "robot")
    assert path.stat().st_size > 5000


def test_a_format_2_folder_loads_reports_and_diffs(tmp_path, capsys):
    """tests/data/format2-paper: the paper run as committed in results format 2 (index-named
    trace columns; traces thinned to every 25th step, figures and report left out)."""
    old = tmp_path / "paper"
    shutil.copytree(ROOT / "tests" / "data" / "format2-paper", old)
    assert "error_1" in pd.read_parquet(old / "traces.parquet")
    res = hc.load(old)
    wide = res.traces(strategy="alpha")
    assert {"q[joint1]", "qdot[joint6]", "error[a: EE position]", "scale[level 3]"} <= set(wide)
    assert titles(res.plot_errors(by_task=True))[0] == "priority 1: a: EE position"
    assert main(["report", str(old)]) == 0
    assert (old / "figures" / "errors_by_task.png").stat().st_size > 5000
    assert main(["diff", str(ROOT / "results" / "paper"), str(old)]) == 0
    capsys.readouterr()


def test_profiles_legend_sits_outside_the_panels_in_the_given_order():
    from hqp_compare.reporting.suite_report import profiles_figure

    ratios = pd.DataFrame({"priority": [1, 1, 2, 2], "case": ["c0", "c0", "c0", "c0"],
                           "strategy": ["b", "a", "b", "a"], "ratio": [1.0, 1.5, 1.0, 2.0]})
    fig = profiles_figure(ratios, ["b", "a"], [1, 2])
    assert all(ax.get_legend() is None for ax in fig.axes)  # nothing drawn on the data
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == ["b", "a"]
    assert legend.get_title().get_text() == "strategy"
    assert [ax.get_title() for ax in fig.axes if ax.get_visible()] == [
        "priority 1 (1 cases)", "priority 2 (1 cases)"]
