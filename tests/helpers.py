"""Helpers shared by several test modules (plain functions; fixtures live in conftest.py)."""

from __future__ import annotations

import numpy as np
import xarray as xr
from click.testing import CliRunner

from amb_validate.cli import cli


def run_cli(*args):
    """``amb-validate ARGS`` in-process: (exit code, output, exception)."""
    result = CliRunner().invoke(cli, list(map(str, args)))
    return result.exit_code, result.output, result.exception


def assert_one_error_line(code, output, exception, *fragments):
    """Exit 2 with exactly one ``amb-validate: error:`` line holding every fragment, no traceback."""
    assert code == 2, output
    assert isinstance(exception, SystemExit), f"not a clean exit: {exception!r}"
    errors = [line for line in output.splitlines() if line.startswith("amb-validate: error:")]
    assert len(errors) == 1, output
    assert "Traceback" not in output
    for fragment in fragments:
        assert fragment in errors[0], errors[0]


def minimal_record(t, *, units="m"):
    """A minimal common-data-model record on the times ``t`` (1 mm/s drift, 200 Hz rotor angle)."""
    x = np.zeros((t.size, 2, 2)) + 1e-6 * t[:, None, None]
    return xr.Dataset({"displacement": (("time", "plane", "axis"), x, {"units": units}),
                       "rotor_angle": ("time", 2 * np.pi * 200.0 * t, {"units": "rad"})},
                      coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                      attrs={"sample_rate": 10000.0, "speed_rpm": 12000.0})


def drawn(fig):
    """The Agg renderer of ``fig`` after a full draw (label positions are set while drawing)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


def cut_off(fig) -> list:
    """What of a figure is drawn beyond its edges: every axes' tight box (its title, tick and axis labels,
    texts and legend as drawn), the figure's title and legends."""
    renderer = drawn(fig)
    width, height = fig.bbox.width, fig.bbox.height
    parts = [(ax.get_title() or type(ax).__name__, ax.get_tightbbox(renderer)) for ax in fig.axes]
    if fig._suptitle is not None:
        parts.append((fig._suptitle.get_text(), fig._suptitle.get_window_extent(renderer)))
    parts += [("figure legend", leg.get_window_extent(renderer)) for leg in fig.legends]
    return [name for name, b in parts if b.x0 < -1 or b.y0 < -1 or b.x1 > width + 1 or b.y1 > height + 1]


def text_boxes(fig) -> list:
    """(name, display bbox) of every text a reader reads on a drawn figure: the figure's title and legends,
    each axes' title, axis labels, texts and annotations, and legend (empty and invisible ones left out)."""
    renderer = drawn(fig)
    out = []

    from matplotlib.text import Annotation, Text

    def add(name, artist):
        if artist is not None and artist.get_visible() and (not hasattr(artist, "get_text") or artist.get_text()):
            # an annotation's own extent holds its leader line: the text is what must not be covered
            box = Text.get_window_extent(artist, renderer) if isinstance(artist, Annotation) else \
                artist.get_window_extent(renderer)
            out.append((name, box))

    add("suptitle", fig._suptitle)
    for i, leg in enumerate(fig.legends):
        add(f"figure legend {i}", leg)
    for k, ax in enumerate(fig.axes):
        tag = ax.get_title() or ax.get_ylabel() or f"axes {k}"
        for which in ("left", "center", "right"):
            add(f"{tag}: title", ax.title if which == "center" else getattr(ax, f"_{which}_title"))
        add(f"{tag}: x label", ax.xaxis.label)
        add(f"{tag}: y label", ax.yaxis.label)
        for t in ax.texts:
            add(f"{tag}: text {t.get_text()[:30]!r}", t)
        add(f"{tag}: legend", ax.get_legend())
    return out


def overlapping_texts(fig, *, pad: float = 0.5) -> list:
    """Pairs of texts of :func:`text_boxes` that are drawn over each other (boxes intersecting by more than
    ``pad`` pixels each way); [] for a figure whose labels are all readable."""
    boxes = text_boxes(fig)
    pairs = []
    for i, (a, ba) in enumerate(boxes):
        for b, bb in boxes[i + 1:]:
            if (min(ba.x1, bb.x1) - max(ba.x0, bb.x0) > pad) and (min(ba.y1, bb.y1) - max(ba.y0, bb.y0) > pad):
                pairs.append((a, b))
    return pairs


def texts_over_lines(fig, texts, lines) -> list:
    """The texts (of ``texts``) drawn over a vertex of any of ``lines`` (their data points in display
    coordinates inside the text's box): a label written over the data it labels, or over other data."""
    import numpy as np

    renderer = drawn(fig)
    points = []
    for line in lines:  # the drawn path: every segment sampled at 16 points (a label between vertices counts)
        xy = line.get_transform().transform(np.column_stack([np.asarray(line.get_xdata(), dtype=float),
                                                             np.asarray(line.get_ydata(), dtype=float)]))
        points.append(xy)  # the vertices (markers), also those beside a gap
        if len(xy) > 1:
            u = np.linspace(0.0, 1.0, 16, endpoint=False)[None, :, None]
            points.append((xy[:-1, None, :] * (1 - u) + xy[1:, None, :] * u).reshape(-1, 2))
    points = np.concatenate(points) if points else np.zeros((0, 2))
    points = points[np.all(np.isfinite(points), axis=1)]  # a NaN is a gap in the line, not a point
    out = []
    for t in texts:
        b = t.get_window_extent(renderer)
        inside = (points[:, 0] > b.x0) & (points[:, 0] < b.x1) & (points[:, 1] > b.y0) & (points[:, 1] < b.y1)
        if inside.any():
            out.append(t.get_text())
    return out
