"""plot/stability.py: what the stability and sensitivity figures show, checked on the drawn figure (issue
26, new user: ASCII "Im(lambda)/2pi", "zeta", "delta"; the loop phase wrapping at 13 Hz on bode.png;
crammed zone labels and a legend over the data).

References: the symbols of the texts (ζ, δ, λ, π as API 684 and ISO 14839 write them); the responses'
own complex values, whose angle the drawn phase must equal modulo 360° while staying continuous; the
drawn extents of every text, legend and curve (tests/helpers.py)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from helpers import cut_off, drawn, overlapping_texts, texts_over_lines
from amb_validate.model.params import load_params

DATA = Path(__file__).resolve().parents[1] / "data" / "recordings"


@pytest.fixture(scope="module")
def results():
    from amb_validate.stability import stability

    return {law: stability(load_params(options={"amb_force_law": law}), rpm=12000.0, rpm_range=(500.0, 18000.0, 30))
            for law in ("stiffness_damping", "pid_nonlinear")}


def _texts(fig) -> list[str]:
    out = [fig._suptitle.get_text()] if fig._suptitle else []
    for ax in fig.axes:
        out += [ax.get_title(), ax.get_xlabel(), ax.get_ylabel(), *(t.get_text() for t in ax.texts)]
        if ax.get_legend():
            out += [t.get_text() for t in ax.get_legend().get_texts()]
    return out


def test_campbell_damping_and_mode_figures_write_greek_symbols(results):
    from amb_validate.plot.stability import plot_campbell, plot_damping, plot_modes

    res = results["stiffness_damping"]
    for make in (plot_campbell, plot_damping, plot_modes):
        texts = " ".join(_texts(make(res)))
        assert not re.search(r"lambda|zeta|delta|2pi", texts), (make.__name__, texts)
    assert "Im(λ)/2π" in plot_campbell(res).axes[0].get_ylabel()
    assert "ζ" in " ".join(t.get_text() for t in plot_campbell(res).axes[0].texts)
    labels = [a.get_ylabel() for a in plot_damping(res).axes]
    assert "ζ" in labels[0] and "δ" in labels[1]


def test_the_bode_phase_is_continuous_and_is_the_response_s_angle(results):
    """pid_nonlinear's loop gain passes −180° at 13 Hz: drawn through it, not as a jump to +180°; every
    point equals ∠L (or ∠T) modulo 360°."""
    from amb_validate.plot.stability import plot_bode

    res = results["pid_nonlinear"]
    fig = plot_bode(res)
    ax = fig.axes[1]
    resp = res.responses
    curves = [ln for ln in ax.lines if np.size(ln.get_xdata()) == resp["frequency"].size]
    assert len(curves) == 8  # L and T of four loops
    truth = [np.degrees(np.angle(resp[name].sel(loop=k).values)) for k in ("left_x", "left_y", "right_x", "right_y")
             for name in ("loop_gain", "closed_loop")]
    for line, ref in zip(curves, truth):
        y = np.asarray(line.get_ydata(), dtype=float)
        assert np.max(np.abs(np.diff(y))) < 45.0  # continuous on the 1 Hz – 20 kHz grid
        assert np.allclose(np.mod(y - ref + 180.0, 360.0) - 180.0, 0.0, atol=1e-9)
        assert -180.0 < np.median(y) <= 180.0
    loop_gain = np.asarray(curves[0].get_ydata())
    assert loop_gain.min() < -180.0 < loop_gain.max()  # it crosses −180°, continuously
    assert cut_off(fig) == [] and overlapping_texts(fig) == []


def _data_lines(fig):
    return [ln for ax in fig.axes for ln in ax.lines if np.size(ln.get_xdata()) > 2]


def _label_inside_its_axes(fig) -> list:
    """Axes whose y label runs beyond the axes' own height (into the next panel)."""
    renderer = drawn(fig)
    out = []
    for ax in fig.axes:
        lab, box = ax.yaxis.label.get_window_extent(renderer), ax.get_window_extent(renderer)
        if ax.get_ylabel() and (lab.y0 < box.y0 - 5 or lab.y1 > box.y1 + 5):
            out.append(ax.get_ylabel())
    return out


def test_sensitivity_figures_keep_zone_labels_apart_and_the_legend_off_the_data(results):
    """The model's sensitivity (eq. 5: |S| from −93 dB, not graded; pid_nonlinear) and the measured one
    with the model overlaid (a 36 dB axis 2.4 in high: the B/C/D bands 2 dB = 12 px apart) and one at
    −40 dB (8 px apart: labels of 11 px on top of each other unless spread): zone labels do not overlap, the legend covers no point of any curve, nothing is cut, every y
    label stays within its panel."""
    from amb_validate.plot.stability import plot_measured_sensitivity, plot_sensitivity
    from amb_validate.stability.measured import sensitivity_files

    import copy

    est = sensitivity_files(DATA / "inject_multisine_12k_noblocks.tdms")
    low = copy.deepcopy(est)  # |S| at −40 dB: a 60 dB axis (2 dB bands of 8 px), data where a legend would sit
    for name in ("h1", "h2", "magnitude_lower", "magnitude_upper"):
        low.data[name] = low.data[name] * 0.01
    figs = {"model eq. 5": plot_sensitivity(results["stiffness_damping"]),
            "model pid": plot_sensitivity(results["pid_nonlinear"]),
            "measured": plot_measured_sensitivity(est, model=results["pid_nonlinear"]),
            "measured, low |S|": plot_measured_sensitivity(low)}
    graded = {"model eq. 5": results["stiffness_damping"].iso14839_3[0]}  # eq. 5: no ISO zones (issue 22)
    for name, fig in figs.items():
        assert cut_off(fig) == [], name
        assert overlapping_texts(fig) == [], name
        zones = [t for t in fig.axes[0].texts if t.get_text().startswith("zone ")]
        assert [t.get_text() for t in zones] == (["zone A", "zone B", "zone C", "zone D"]
                                                 if graded.get(name, True) else []), name
        legends = fig.legends + [a.get_legend() for a in fig.axes if a.get_legend()]
        assert legends and texts_over_lines(fig, legends, _data_lines(fig)) == [], name
        assert _label_inside_its_axes(fig) == [], name
        lo, hi = fig.axes[0].get_ylim()  # every |S| point in view (−40 dB was drawn off the axes)
        ys = np.concatenate([np.asarray(ln.get_ydata(), dtype=float) for ln in fig.axes[0].lines
                             if np.size(ln.get_xdata()) > 2])
        ys = ys[np.isfinite(ys)]
        assert lo <= ys.min() and ys.max() <= hi, name


def test_spread_keeps_labels_apart_and_as_near_their_bands_as_it_can():
    """Reference: hand-worked positions (gap 2): free labels stay; stacked ones are pushed up by the gap,
    then down from the top when they would leave it."""
    from amb_validate.plot.stability import spread

    assert np.allclose(spread([0.0, 5.0, 10.0], 2.0, -10, 20), [0.0, 5.0, 10.0])
    assert np.allclose(spread([0.0, 0.5, 1.0], 2.0, -10, 20), [0.0, 2.0, 4.0])
    assert np.allclose(spread([0.0, 9.5, 9.8], 2.0, -10, 10), [0.0, 8.0, 10.0])
