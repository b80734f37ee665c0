"""plot layer (see DESIGN.md): matplotlib figures, matplotlib imported inside functions only.

Figures are built on :class:`matplotlib.figure.Figure` directly, not through ``pyplot``: they need no
GUI backend (saving uses Agg, so headless machines and CI work) and are not kept alive by pyplot's
figure manager.  Jupyter still shows them (``display(fig)``).
"""

from __future__ import annotations


def new_figure(nrows=1, ncols=1, *, figsize=(9.0, 6.0), **subplot_kw):
    """A pyplot-free Figure with a grid of axes: returns ``(fig, axes)``, ``axes`` a 2-D array."""
    from matplotlib.figure import Figure

    # Fixed margins instead of a layout engine: constrained layout measures every tick label twice
    # per draw, which made a 2x2 log-axis figure take seconds to save.
    fig = Figure(figsize=figsize)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.09, top=0.9, wspace=0.25, hspace=0.3)
    axes = fig.subplots(nrows, ncols, squeeze=False, **subplot_kw)
    return fig, axes


def figure_png(fig, dpi=100) -> bytes:
    """The figure as PNG bytes (Agg)."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()
