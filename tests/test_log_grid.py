"""The log axes' minor grid drawn in two artists (:mod:`hqp_compare.reporting.log_grid`)
against matplotlib's own minor ticks: the same positions in the final layout, the same pixels,
and matplotlib's own ticks back wherever the artists cannot stand in for them (one decade or
less, where minor ticks carry labels; a panel changed after it was made)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from hqp_compare.reporting.figures import errors_figure
from hqp_compare.reporting.log_grid import MinorLogGrid, fast_minor_log_grid


def _panel(decades: float, height: float, fast: bool, bottom: float | None = None):
    """A panel of ``height`` inches with a decaying curve over ``decades`` decades (its lower
    limit ``bottom`` if given), its grid on both tick kinds, its minor ticks either
    matplotlib's or the artists."""
    fig = Figure(figsize=(4.0, height), dpi=110)  # as saved
    ax = fig.subplots()
    t = np.linspace(0.0, 1.0, 200)
    ax.plot(t, 10.0 ** (-decades * t))
    ax.set_yscale("log")
    if bottom is not None:
        ax.set_ylim(bottom, None)
    ax.grid(alpha=0.3, which="both")
    if fast:
        fast_minor_log_grid(ax)
    fig.subplots_adjust(left=0.2125, right=0.95, bottom=0.15, top=0.9)  # after; half pixels
    return fig, ax


def _pixels(fig: Figure) -> np.ndarray:
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].astype(int)


def _grid_of(ax) -> MinorLogGrid:
    (grid,) = [a for a in ax.get_children() if isinstance(a, MinorLogGrid)]
    return grid


def _drawn_minor(ax) -> np.ndarray:
    """The minor tick values matplotlib drew at its last draw (within the view)."""
    lo, hi = ax.get_ylim()
    locs = ax.yaxis.get_minorticklocs()
    tol = 1e-10 * abs(np.log10(hi) - np.log10(lo))
    return locs[(np.log10(locs) >= np.log10(lo) - tol) & (np.log10(locs) <= np.log10(hi) + tol)]


# the same pixels, to one level where two translucent grid lines cross (blended in another
# order)
SAME = 1


@pytest.mark.parametrize("decades", [1.5, 2.0, 5.0, 8.0, 9.5, 12.0])
@pytest.mark.parametrize("height", [1.6, 3.0, 6.0])
def test_the_minor_grid_is_matplotlibs_in_the_final_layout(decades, height):
    stock_fig, stock = _panel(decades, height, fast=False)
    fast_fig, fast = _panel(decades, height, fast=True)
    stock_px, fast_px = _pixels(stock_fig), _pixels(fast_fig)  # drawn: limits and sizes final
    grid = _grid_of(fast)
    assert grid.applies() and not fast.yaxis.get_minorticklocs().size
    assert fast.get_ylim() == stock.get_ylim()
    expected = _drawn_minor(stock)
    np.testing.assert_allclose(grid.positions(), expected, rtol=1e-12)
    if decades <= 2 or decades >= 10:  # between, it depends on the panel's height
        assert (expected.size > 0) == (decades <= 2)  # none over ten decades
    assert np.abs(stock_px - fast_px).max() <= SAME


@pytest.mark.parametrize("mantissa", range(2, 10))
@pytest.mark.parametrize("exponent", [-6, -3, -1])
@pytest.mark.parametrize("steps", [0, 40])
def test_a_lower_limit_on_a_minor_tick_keeps_it(mantissa, exponent, steps):
    """The error panels' lower limit is a hundredth of a tolerance, which can land a few
    rounding steps off the minor tick the locator computes (``steps`` relative rounding steps
    above a tolerance as a scenario file gives it): matplotlib draws that tick, with a slack
    of ``1e-10`` of the view on its log scale, and so does the artist."""
    bottom = float(f"{mantissa}e{exponent}") / 100 * (1.0 + steps * np.finfo(float).eps)
    stock_fig, stock = _panel(3.0, 3.0, fast=False, bottom=bottom)
    fast_fig, fast = _panel(3.0, 3.0, fast=True, bottom=bottom)
    stock_px, fast_px = _pixels(stock_fig), _pixels(fast_fig)
    np.testing.assert_allclose(_grid_of(fast).positions(), _drawn_minor(stock), rtol=1e-12)
    assert np.abs(stock_px - fast_px).max() <= SAME


def test_an_axis_of_one_decade_or_less_gets_matplotlibs_labelled_minor_ticks():
    stock_fig, stock = _panel(0.6, 3.0, fast=False)
    fast_fig, fast = _panel(0.6, 3.0, fast=True)
    stock_px, fast_px = _pixels(stock_fig), _pixels(fast_fig)
    assert not _grid_of(fast).applies()
    assert _labels(fast) and _labels(fast) == _labels(stock)
    assert np.abs(stock_px - fast_px).max() == 0


CHANGES = {
    "zoomed into one decade": lambda ax: ax.set_ylim(2e-3, 8e-3),
    "zoomed out": lambda ax: ax.set_ylim(1e-9, 10.0),
    "minor grid off": lambda ax: ax.grid(False, which="minor"),
    "minor ticks on": lambda ax: ax.minorticks_on(),
    "minor ticks off": lambda ax: ax.minorticks_off(),
    "longer minor ticks": lambda ax: ax.tick_params(which="minor", length=6),
    "ticks inside": lambda ax: ax.tick_params(which="both", direction="in"),
    "ticks on the right": lambda ax: ax.yaxis.tick_right(),
    "linear scale": lambda ax: ax.set_yscale("linear"),
    "y axis hidden": lambda ax: ax.yaxis.set_visible(False),
    "axes off": lambda ax: ax.axis("off"),
}


@pytest.mark.parametrize("change", list(CHANGES))
def test_a_panel_changed_after_it_was_made_draws_as_matplotlib_would(change):
    """A figure returned by the API may be changed by its user, before or after a first
    draw: every change draws what matplotlib draws for the same change."""
    figures = []
    for fast in (False, True):
        fig, ax = _panel(5.0, 3.0, fast=fast)
        _pixels(fig)  # a first draw, as a notebook shows the figure
        CHANGES[change](ax)
        figures.append((fig, ax))
    (stock_fig, stock), (fast_fig, fast) = figures
    stock_px, fast_px = _pixels(stock_fig), _pixels(fast_fig)
    assert np.abs(stock_px - fast_px).max() <= SAME
    assert _labels(fast) == _labels(stock)


def _labels(ax) -> list[str]:
    """The minor tick labels that show something."""
    return [t.get_text() for t in ax.yaxis.get_minorticklabels() if t.get_text()]


def test_the_error_panels_draw_their_minor_grid_so():
    t = np.linspace(0.0, 1.0, 50)
    traces = pd.concat([pd.DataFrame({"strategy": s, "t": t, "error[a]": 10.0 ** (-6 * t),
                                      "tol[a]": 1e-3}) for s in ("one", "two")])  # fmt: skip
    fig = errors_figure(traces, ["a"], [1])
    _pixels(fig)
    for ax in fig.axes:
        grid = _grid_of(ax)  # from a hundredth of the tolerance to the initial error
        assert grid.applies()
        np.testing.assert_allclose(grid.positions(), np.outer(10.0 ** np.arange(-5, 0),
                                                              np.arange(2, 10)).ravel())
