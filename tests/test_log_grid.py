"""The log axes' minor grid drawn in two artists (:mod:`hqp_compare.reporting.log_grid`)
against matplotlib's own minor ticks: the same positions in the final layout, the same
pixels, and matplotlib's labelled minor ticks kept where it labels them."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import LogLocator

from hqp_compare.reporting.figures import errors_figure
from hqp_compare.reporting.log_grid import MinorLogGrid, fast_minor_log_grid


def _panel(decades: float, height: float, fast: bool) -> tuple[Figure, object]:
    """A panel of ``height`` inches with a decaying curve over ``decades`` decades, its grid
    on both tick kinds, its minor ticks either matplotlib's or the collections."""
    fig = Figure(figsize=(4.0, height), dpi=110)  # as saved
    ax = fig.subplots()
    t = np.linspace(0.0, 1.0, 200)
    ax.plot(t, 10.0 ** (-decades * t))
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    if fast:
        fast_minor_log_grid(ax, 0.3)
    fig.subplots_adjust(left=0.2125, right=0.95, bottom=0.15, top=0.9)  # after; half pixels
    return fig, ax


def _pixels(fig: Figure) -> np.ndarray:
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].astype(int)


@pytest.mark.parametrize("decades", [1.5, 2.0, 5.0, 8.0, 9.5, 12.0])
@pytest.mark.parametrize("height", [1.6, 3.0, 6.0])
def test_the_minor_grid_is_matplotlibs_in_the_final_layout(decades, height):
    stock_fig, stock = _panel(decades, height, fast=False)
    fast_fig, fast = _panel(decades, height, fast=True)
    stock_px, fast_px = _pixels(stock_fig), _pixels(fast_fig)  # drawn: limits and sizes final
    grids = [a for a in fast.get_children() if isinstance(a, MinorLogGrid)]
    assert len(grids) == 1 and not fast.yaxis.get_minorticklocs().size
    lo, hi = stock.get_ylim()
    assert fast.get_ylim() == pytest.approx((lo, hi), rel=1e-12)
    expected = stock.yaxis.get_minorticklocs()
    expected = expected[(expected >= lo) & (expected <= hi)]
    np.testing.assert_allclose(grids[0].positions(), expected, rtol=1e-12)
    if decades <= 2 or decades >= 10:  # between, it depends on the panel's height
        assert (expected.size > 0) == (decades <= 2)  # none over ten decades
    # the same pixels, to one level where two translucent grid lines cross (blended in
    # another order)
    assert np.abs(stock_px - fast_px).max() <= 1

def test_an_axis_of_one_decade_or_less_keeps_its_labelled_minor_ticks():
    fig, ax = _panel(0.6, 3.0, fast=True)
    _pixels(fig)
    assert not [a for a in ax.get_children() if isinstance(a, MinorLogGrid)]
    assert isinstance(ax.yaxis.get_minor_locator(), LogLocator)
    assert any(t.get_text() for t in ax.yaxis.get_minorticklabels())


def test_the_error_panels_draw_their_minor_grid_so():
    t = np.linspace(0.0, 1.0, 50)
    traces = pd.concat([pd.DataFrame({"strategy": s, "t": t, "error[a]": 10.0 ** (-6 * t),
                                      "tol[a]": 1e-3}) for s in ("one", "two")])  # fmt: skip
    fig = errors_figure(traces, ["a"], [1])
    _pixels(fig)
    for ax in fig.axes:
        grid = [a for a in ax.get_children() if isinstance(a, MinorLogGrid)]
        assert len(grid) == 1  # from a hundredth of the tolerance to the initial error
        np.testing.assert_allclose(grid[0].positions(), np.outer(10.0 ** np.arange(-5, 0),
                                                                 np.arange(2, 10)).ravel())
