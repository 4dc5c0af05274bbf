"""matplotlib figures for the studies' and the app's plots, without pyplot and without choosing a backend.

Every plot draws on a ``matplotlib.figure.Figure`` with its own Agg canvas (the object-oriented
API): nothing global is touched, so a caller's backend and pyplot state stay as they were, and
the library works headless. Only the command line may pick a backend (it needs none).
"""

from __future__ import annotations


def new_figure(width: float, height: float, **kwargs):
    """A Figure of ``width`` x ``height`` inches on its own Agg canvas (matplotlib imported here)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(width, height), **kwargs)
    FigureCanvasAgg(fig)
    return fig


def subplots(nrows: int = 1, ncols: int = 1, *, figsize=(6.4, 4.8), dpi=None, **kwargs):
    """(figure, axes) like ``pyplot.subplots``, on a new_figure canvas."""
    fig = new_figure(*figsize, **({} if dpi is None else {"dpi": dpi}))
    axes = fig.subplots(nrows, ncols, **kwargs)
    return fig, axes
