"""The minor ticks and grid lines of a log axis drawn as two artists.

matplotlib draws every tick as five artists of its own (two marks, a grid line, two labels),
made the first time the figure is drawn: about 0.5 ms a tick. A log axis over six decades has
48 minor ticks, so a panel of task errors spends most of its drawing time making them (the
paper report's nine error panels: 0.7 of its figures' 1.8 s). :func:`fast_minor_log_grid`
draws the same marks and lines, at the positions matplotlib's own minor locator gives at draw
time (they depend on the panel's size in the final layout), as two artists: the lines one
collection, the marks one line of tick markers (as matplotlib draws each tick's mark);
``docs/pitfalls.md#log-axis-minor-ticks``.
"""

from __future__ import annotations

import matplotlib as mpl
import numpy as np
from matplotlib.artist import Artist
from matplotlib.collections import LineCollection
from matplotlib.lines import Line2D
from matplotlib.markers import TICKLEFT, MarkerStyle
from matplotlib.ticker import NullLocator

#: Decades [log10 units] a log axis must span: over one, matplotlib labels no minor tick, so
#: only marks and grid lines are left to draw (under it, some minor ticks carry labels).
LABELLED_SPAN = 1.0


class MinorLogGrid(Artist):
    """The minor ticks (marks outside the left spine) and grid lines of a panel's log y axis,
    styled as matplotlib's (``rcParams`` ``ytick.minor.*``, ``grid.*``, the grid's ``alpha``);
    drawn with the axis (``zorder`` 1.5, ``axes.axisbelow = 'line'``)."""

    def __init__(self, ax, alpha: float) -> None:
        super().__init__()
        self._ax = ax
        self._locator = ax.yaxis.get_minor_locator()  # still bound to the axis
        self._alpha = alpha
        self.set_zorder(1.5)
        ax.yaxis.set_minor_locator(NullLocator())

    def positions(self) -> np.ndarray:
        """The minor tick values in the view now, those on a major tick left out (as
        matplotlib removes overlapping locations)."""
        lo, hi = sorted(self._ax.get_ylim())
        values = np.asarray(self._locator(), dtype=float)
        values = values[(values >= lo) & (values <= hi)]
        majors = np.log10(np.asarray(self._ax.yaxis.get_major_locator()(), dtype=float))
        overlap = np.isclose(np.log10(values)[:, None], majors[None, :]).any(axis=1)
        return values[~overlap]

    def draw(self, renderer) -> None:
        if not self.get_visible():
            return
        ax, ys = self._ax, self.positions()
        along = ax.get_yaxis_transform()  # x in axes units, y in data
        rc = mpl.rcParams
        lines = LineCollection([[(0.0, y), (1.0, y)] for y in ys], transform=along,
                               colors=rc["grid.color"], linewidths=rc["grid.linewidth"],
                               linestyles=rc["grid.linestyle"], alpha=self._alpha)  # fmt: skip
        lines.set_clip_path(ax.patch)
        marks = Line2D(np.zeros(ys.size), ys, transform=along, linestyle="none",
                       marker=MarkerStyle(TICKLEFT), markersize=rc["ytick.minor.size"],
                       markeredgewidth=rc["ytick.minor.width"],
                       markeredgecolor=rc["ytick.color"])  # fmt: skip
        for artist in (lines, marks):  # drawn here: neither is one of the panel's lines
            artist.set_figure(ax.figure)
            artist.draw(renderer)
        self.stale = False


def fast_minor_log_grid(ax, alpha: float) -> None:
    """Replace the minor ticks of ``ax``'s log y axis by a :class:`MinorLogGrid` (grid lines of
    ``alpha``), its y limits fixed at their autoscaled values; left as it is when the axis
    spans at most :data:`LABELLED_SPAN` decades."""
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi)
    if abs(np.log10(hi) - np.log10(lo)) > LABELLED_SPAN:
        ax.add_artist(MinorLogGrid(ax, alpha))
