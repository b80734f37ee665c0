"""plot layer (see DESIGN.md): matplotlib figures, matplotlib imported inside functions only.

Figures are built on :class:`matplotlib.figure.Figure` directly, not through ``pyplot``: they need no
GUI backend (saving uses Agg, so headless machines and CI work) and are not kept alive by pyplot's
figure manager.  A pyplot-free figure has no canvas manager, and IPython's inline backend registers its
PNG formatter only once pyplot is imported (``%matplotlib inline``): a plain ``Figure`` then shows in
Jupyter as the text ``<Figure size ... with 2 Axes>``.  So every figure of the package is a
:func:`figure` — a ``Figure`` subclass with ``_repr_png_`` — and shows as a picture in Jupyter
(``display(fig)``, or a cell ending in ``result.plot()``) whatever the backend, and as ``<img>`` in
``jupyter nbconvert --to html``.  Several figures at once (``Comparison.plot()``, ``RunupReport.figures()``)
are a :class:`Figures` mapping, which displays each of its figures.
"""

from __future__ import annotations

import functools

#: resolution of the PNG a figure shows as in Jupyter and in the reports [dots per inch]
PNG_DPI = 100


@functools.cache
def _figure_class():
    """The ``Figure`` subclass of the package (built on first use: matplotlib is imported only here)."""
    from matplotlib.figure import Figure

    class ReportFigure(Figure):
        """A matplotlib Figure that IPython displays as a PNG (``_repr_png_``) without pyplot."""

        def _repr_png_(self):
            return figure_png(self)

    ReportFigure.__module__ = __name__
    return ReportFigure


def figure(*, figsize=(9.0, 6.0), **kwargs):
    """A pyplot-free matplotlib Figure that shows as a PNG in Jupyter (module docstring)."""
    return _figure_class()(figsize=figsize, **kwargs)


def new_figure(nrows=1, ncols=1, *, figsize=(9.0, 6.0), **subplot_kw):
    """A pyplot-free Figure with a grid of axes: returns ``(fig, axes)``, ``axes`` a 2-D array."""
    # Fixed margins instead of a layout engine: constrained layout measures every tick label twice
    # per draw, which made a 2x2 log-axis figure take seconds to save.
    fig = figure(figsize=figsize)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.09, top=0.9, wspace=0.25, hspace=0.3)
    axes = fig.subplots(nrows, ncols, squeeze=False, **subplot_kw)
    return fig, axes


def figure_png(fig, dpi=PNG_DPI) -> bytes:
    """The figure as PNG bytes (Agg)."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


class Figures(dict):
    """``{name: Figure}`` of a result that has several figures; in Jupyter it displays each of them
    (as a PNG, with its name above it), elsewhere it is a plain dict."""

    def _ipython_display_(self):
        from IPython.display import Markdown, display

        for name, fig in self.items():
            display(Markdown(f"**{name}**"))
            display(fig)

    def __repr__(self) -> str:
        return f"<Figures: {', '.join(self)}>"


__all__ = ["figure", "new_figure", "figure_png", "Figures", "PNG_DPI"]
