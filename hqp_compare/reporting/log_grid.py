"""The minor ticks and grid lines of a log axis drawn as two artists.

matplotlib draws every tick as five artists of its own (two marks, a grid line, two labels),
made the first time the figure is drawn: about 0.5 ms a tick. A log axis over six decades has
48 minor ticks, so a panel of task errors spends most of its drawing time making them (the
paper report's nine error panels: 0.7 of its figures' 1.8 s). :func:`fast_minor_log_grid`
draws the same marks and lines, at the positions matplotlib's own minor locator gives at draw
time (they depend on the panel's size in the final layout), as two artists: the lines one
collection, the marks one line of tick markers (as matplotlib draws each tick's mark).
Whenever the panel is no longer one they can stand in for (see :meth:`MinorLogGrid.applies`),
matplotlib's own minor ticks come back; ``docs/pitfalls.md#log-axis-minor-ticks``.
"""

from __future__ import annotations

import matplotlib as mpl
import numpy as np
from matplotlib.artist import Artist
from matplotlib.collections import LineCollection
from matplotlib.lines import Line2D
from matplotlib.markers import TICKLEFT, MarkerStyle
from matplotlib.ticker import Locator

#: Decades [log10 units] a log axis must span: over one, matplotlib labels no minor tick, so
#: only marks and grid lines are left to draw (under it, some minor ticks carry labels).
LABELLED_SPAN = 1.0
#: The minor-tick settings of an axis (``Axis._minor_tick_kw``) the artist follows: its grid
#: switch and opacity, which sides have marks (the left only) and labels (none drawn: over
#: :data:`LABELLED_SPAN` they are empty); any other (a ``tick_params(which="minor", ...)``)
#: gives the panel back to matplotlib's ticks.
FOLLOWED = frozenset({"gridOn", "grid_alpha", "tick1On", "tick2On", "label1On", "label2On"})
#: Relative slack of a tick on the view's edge, as matplotlib's (of the view in axis units).
EDGE = 1e-10
#: Relative distance under which a minor tick sits on a major one, as matplotlib's.
OVERLAP = 1e-5


class DeferredMinorLocator(Locator):
    """The minor locator of a panel with a :class:`MinorLogGrid`: no location while the grid
    applies, the panel's own log locator's otherwise (matplotlib then draws the ticks)."""

    def __init__(self, grid: MinorLogGrid) -> None:
        self.grid = grid

    def __call__(self):
        return [] if self.grid.applies() else self.grid.locator()

    def tick_values(self, vmin, vmax):
        return [] if self.grid.applies() else self.grid.locator.tick_values(vmin, vmax)


class MinorLogGrid(Artist):
    """The minor ticks (marks outside the left spine) and grid lines of a panel's log y axis,
    styled as matplotlib's (``rcParams`` ``ytick.minor.*``, ``grid.*``, the axis's minor grid
    switch and opacity); drawn with the axis (``zorder`` 1.5, ``axes.axisbelow = 'line'``)."""

    def __init__(self, ax) -> None:
        super().__init__()
        self._ax = ax
        #: The axis's own minor locator (still bound to it), asked at draw time.
        self.locator = ax.yaxis.get_minor_locator()
        self._deferred = DeferredMinorLocator(self)
        self.set_zorder(1.5)
        ax.yaxis.set_minor_locator(self._deferred)

    def _minor_settings(self) -> dict | None:
        return getattr(self._ax.yaxis, "_minor_tick_kw", None)  # matplotlib's, not public

    def applies(self) -> bool:
        """Whether the panel is still one this artist draws like matplotlib: its y axis
        shown, on a log scale over more than :data:`LABELLED_SPAN` decades, with this
        artist's locator, no minor-tick setting but :data:`FOLLOWED`, marks on the left only
        and pointing out."""
        ax, rc = self._ax, mpl.rcParams
        settings = self._minor_settings()
        if (settings is None or not set(settings) <= FOLLOWED or not ax.axison
                or not ax.yaxis.get_visible() or ax.get_yscale() != "log"
                or ax.yaxis.get_minor_locator() is not self._deferred):  # fmt: skip
            return False
        left = settings.get("tick1On", rc["ytick.left"] and rc["ytick.minor.left"])
        right = settings.get("tick2On", rc["ytick.right"] and rc["ytick.minor.right"])
        if rc["ytick.direction"] != "out" or not left or right:
            return False
        lo, hi = ax.get_ylim()
        return lo > 0 and hi > 0 and abs(np.log10(hi) - np.log10(lo)) > LABELLED_SPAN

    def positions(self) -> np.ndarray:
        """The minor tick values matplotlib would draw now: the locator's, those within the
        view (to :data:`EDGE` of it) and not on a major tick (to :data:`OVERLAP`), compared
        on the axis's log scale as matplotlib compares them."""
        axis = self._ax.yaxis
        values = np.asarray(self.locator(), dtype=float)
        if not values.size:
            return values
        scale = axis.get_transform()
        lo, hi = sorted(scale.transform(np.asarray(self._ax.get_ylim(), dtype=float)))
        at = scale.transform(values)
        inside = (at >= lo - EDGE * (hi - lo)) & (at <= hi + EDGE * (hi - lo))
        majors = scale.transform(np.asarray(axis.get_major_locator()(), dtype=float))
        on_major = np.isclose(at[:, None], majors[None, :], atol=OVERLAP * (hi - lo),
                              rtol=0.0).any(axis=1)  # fmt: skip
        return values[inside & ~on_major]

    def draw(self, renderer) -> None:
        if not self.get_visible() or not self.applies():
            return
        ax, ys, rc = self._ax, self.positions(), mpl.rcParams
        settings = self._minor_settings() or {}
        along = ax.get_yaxis_transform()  # x in axes units, y in data
        artists: list = [Line2D(np.zeros(ys.size), ys, transform=along, linestyle="none",
                                marker=MarkerStyle(TICKLEFT),
                                markersize=rc["ytick.minor.size"],
                                markeredgewidth=rc["ytick.minor.width"],
                                markeredgecolor=rc["ytick.color"])]  # fmt: skip
        default_grid = rc["axes.grid"] and rc["axes.grid.which"] in ("minor", "both")
        if settings.get("gridOn", default_grid):
            lines = LineCollection([[(0.0, y), (1.0, y)] for y in ys], transform=along,
                                   colors=rc["grid.color"], linewidths=rc["grid.linewidth"],
                                   linestyles=rc["grid.linestyle"],
                                   alpha=settings.get("grid_alpha", rc["grid.alpha"]))  # fmt: skip
            lines.set_clip_path(ax.patch)
            artists.insert(0, lines)
        for artist in artists:  # drawn here: neither is one of the panel's lines
            artist.set_figure(ax.figure)
            artist.draw(renderer)
        self.stale = False


def fast_minor_log_grid(ax) -> None:
    """Draw the minor ticks and grid lines of ``ax``'s log y axis with a :class:`MinorLogGrid`
    whenever it applies (matplotlib's own otherwise, decided at each draw)."""
    ax.add_artist(MinorLogGrid(ax))
