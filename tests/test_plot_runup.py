"""plot/runup.py: what the run-up figures say (issue 14 D). Reference: the texts a reader sees, taken
from the drawn matplotlib artists, against the record's file name and kind."""

from __future__ import annotations

from pathlib import Path

import pytest

from helpers import cut_off, drawn

REPO = Path(__file__).resolve().parents[1]
RUNUP = REPO / "data" / "recordings" / "runup_2k_20k_noblocks.tdms"


@pytest.fixture(scope="module")
def report():
    from amb_validate.runup import runup_files

    return runup_files(RUNUP, simulate=True, run_in=0.1, window=(0.0, 0.4), waterfall_lines=8)


def _texts(fig) -> list:
    out = [fig._suptitle.get_text()] if fig._suptitle else []
    for ax in fig.axes:
        out += [ax.get_title(), *(t.get_text() for t in ax.texts)]
        legend = ax.get_legend()
        if legend:
            out += [t.get_text() for t in legend.get_texts()]
    return out


def test_the_simulated_waterfall_says_simulated_and_names_the_recording_cleanly(report):
    title = report.figures()["waterfall_sim"]._suptitle.get_text()
    assert "simulated, following runup_2k_20k_noblocks.tdms" in title
    assert ">" not in title and "<" not in title                     # was "runup_2k_20k_noblocks.tdms>"
    assert "synthetic measured: runup_2k_20k_noblocks.tdms" in report.figures()["waterfall"]._suptitle.get_text()


def test_centreline_legend_names_the_clearances_and_the_ends_are_labelled_apart(report):
    fig = report.figures()["centreline"]
    texts = _texts(fig)
    assert "AMB air gap, radius 250 µm" in texts and "touchdown clearance, radius 125 µm" in texts
    assert not [t for t in texts if "x0" in t]
    renderer = drawn(fig)
    for ax in fig.axes[:4]:
        labels = [t for t in ax.texts if t.get_text().startswith(("start ", "end "))]
        if not labels:
            continue
        assert len(labels) == 2
        a, b = (t.get_window_extent(renderer) for t in labels)
        assert not a.overlaps(b), ax.get_title()                       # were drawn on top of each other


def test_bode_says_what_the_phase_reading_is_90_degrees_past(report):
    texts = " ".join(_texts(report.figures()["bode"]))
    if any(c["method"] == "phase only" and c["speed_phase_rpm"] == c["speed_phase_rpm"]
           for c in report.measured.critical_speeds):
        assert "90° past" in texts


def test_every_figure_text_fits_inside_the_figure(report):
    """No title, label or legend cut off at the figure's edge (issue 14 D)."""
    for name, fig in report.figures().items():
        assert not cut_off(fig), name


@pytest.fixture(scope="module")
def whole_run_up():
    """The bundled run-up as the README's command analyses it (60 waterfall lines, no simulation)."""
    from amb_validate.runup import runup_files

    return runup_files(RUNUP, unbalance_angle_deg=0.0)


TRACE = "#1f3b73"


def test_waterfalls_and_cascades_keep_the_top_line_whole_and_label_the_orders_off_the_lines(whole_run_up):
    """Issue 26 (new user): the cascade's y label was clipped and its top trace cut; the waterfall's order
    labels were drawn over the spectra.  Reference: the drawn extents — every stacked spectrum lies below
    the axes' top by more than half a line spacing, no order label covers a point of any spectrum, no two
    texts overlap, nothing leaves the figure."""
    from helpers import overlapping_texts, texts_over_lines

    figs = whole_run_up.figures()
    for name in ("waterfall", "waterfall_right_y", "full_cascade_left", "full_cascade_right"):
        fig = figs[name]
        assert cut_off(fig) == [] and overlapping_texts(fig) == [], name
        ax = fig.axes[0]
        traces = [ln for ln in ax.lines if ln.get_color() == TRACE]
        assert len(traces) == 60, name
        bases = sorted(float(min(ln.get_ydata())) for ln in traces)
        step = (bases[-1] - bases[0]) / (len(bases) - 1)
        assert max(float(max(ln.get_ydata())) for ln in traces) < ax.get_ylim()[1] - 0.5 * step, name
        labels = [t for t in ax.texts if t.get_text().endswith("X")]
        assert len(labels) >= 3, name
        assert texts_over_lines(fig, labels, traces) == [], name
        assert "synthetic measured" in fig._suptitle.get_text(), name


def test_a_waterfall_whose_top_line_is_its_largest_keeps_it_whole(report):
    """The noise-free simulation's 1X grows with speed: its top line is the largest, which the old limits
    put exactly on the axes' edge (cut).  Reference: the drawn line against the axes' top."""
    from helpers import texts_over_lines

    fig = report.figures()["waterfall_sim"]
    ax = fig.axes[0]
    traces = [ln for ln in ax.lines if ln.get_color() == TRACE]
    bases = sorted(float(min(ln.get_ydata())) for ln in traces)
    step = (bases[-1] - bases[0]) / (len(bases) - 1)
    assert max(float(max(ln.get_ydata())) for ln in traces) < ax.get_ylim()[1] - 0.5 * step
    labels = [t for t in ax.texts if t.get_text().endswith("X")]
    assert labels and texts_over_lines(fig, labels, traces) == []
