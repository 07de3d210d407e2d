"""Figures without pyplot: how every plot of the package gets its axes and is saved.

A plot function draws on the axes a caller passes (``ax=``) or on a new
:class:`matplotlib.figure.Figure` of its own, writes it to ``path`` when one is
given, and returns the Figure. It never selects a backend and never touches
pyplot's state, so plotting from a notebook or a GUI leaves the user's backend
and open figures alone (a Figure made this way saves to PNG with no backend:
``savefig`` picks the Agg canvas for the file's format).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def figure_and_axes(ax=None, *, figsize: tuple[float, float], nrows: int = 1, ncols: int = 1, **subplots_kw):
    """``(figure, axes)``: the caller's ``ax`` and its figure, or a new Figure with ``nrows`` x ``ncols`` axes.

    ``ax`` is one Axes for a one-panel plot, or a sequence of ``nrows * ncols`` Axes (returned in the shape a
    new figure's would have). ``subplots_kw`` goes to :meth:`Figure.subplots` (for example ``gridspec_kw``).
    """
    from matplotlib.figure import Figure

    panels = nrows * ncols
    if ax is None:
        fig = Figure(figsize=figsize)
        return fig, fig.subplots(nrows, ncols, squeeze=True, **subplots_kw)
    given = np.atleast_1d(np.asarray(ax, dtype=object)).ravel()
    if len(given) != panels:
        raise ValueError(f"ax: this plot draws {panels} panel(s); got {len(given)} Axes")
    axes = given[0] if panels == 1 else given.reshape((nrows, ncols) if nrows > 1 and ncols > 1 else (panels,))
    return given[0].figure, axes


def finish(fig, path: str | Path | None, *, dpi: int = 120, own: bool = True):
    """Lay out (a figure this package made), save to ``path`` when given, and return ``fig``."""
    if own:
        fig.tight_layout()
    if path is not None:
        fig.savefig(Path(path), dpi=dpi)
    return fig
