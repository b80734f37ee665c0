"""plot/compare.py: the comparison's figures fit their texts. Reference: the drawn artists' extents
against the figure's (tests/helpers.cut_off). The orbit figure with its ISO 14839-2 circles had a
one-row legend of eight entries that ran off both edges of the figure."""

from __future__ import annotations

from pathlib import Path

import pytest

from helpers import cut_off

DATA = Path(__file__).resolve().parents[1] / "data" / "recordings"


@pytest.fixture(scope="module")
def comparison():
    import amb_validate as av

    return av.compare_files(DATA / "rig12k_blocks.tdms", baseline=DATA / "rig12k_noblocks.tdms", simulate=True,
                            window=(0.02, 0.1))


def test_every_comparison_figure_keeps_its_texts_inside(comparison):
    figs = comparison.plot()
    assert "orbits" in figs and comparison.iso14839_2  # the orbits carry the clearance and zone circles
    assert {name: cut_off(fig) for name, fig in figs.items() if cut_off(fig)} == {}


def test_the_orbit_figure_names_the_clearance_with_its_unit_and_zooms_on_the_orbit(comparison):
    fig = comparison.plot()["orbits"]
    labels = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    assert any(lab.startswith("C_min (touchdown) 125 µm") for lab in labels), labels
    insets = [c for ax in fig.axes for c in ax.child_axes]
    assert sum(c.get_title() == "zoom [µm]" for c in insets) == 2  # one inset per plane


def test_orders_below_the_measured_noise_floor_are_not_drawn_as_orbits(comparison):
    """Issue 26 (new user): the 2X filtered orbits were drawn at 0.002–0.009 µm, below the record's
    order-amplitude floor (0.016 µm: the converter step; compare/noise.py), as if they were orbits.
    Reference: the comparison's own floor and the measured order amplitudes (metrics.order_amplitudes):
    a measured order below it has no line (the panel says so and draws the floor), one above it has."""
    import numpy as np

    from amb_validate.metrics.spectra import order_amplitudes
    from amb_validate.plot.views import ROLE_COLOURS
    from helpers import overlapping_texts

    fig = comparison.plot()["filtered_orbits"]
    assert cut_off(fig) == [] and overlapping_texts(fig) == []
    floor = comparison.options["noise_floor"]["amplitude_floor_m"]
    oa = order_amplitudes(comparison.aligned["measured"], orders=(1, 2))
    axes = np.asarray(fig.axes).reshape(2, 2)
    for r, k in enumerate((1, 2)):
        for c, plane in enumerate(("left", "right")):
            ax = axes[r, c]
            below = max(float(oa["amplitude"].sel(order=k, plane=plane, axis=a)) for a in ("x", "y")) \
                < max(floor[plane].values())
            measured = [ln for ln in ax.lines if ln.get_color() == ROLE_COLOURS["measured"] and np.size(ln.get_xdata()) > 2]
            said = [t.get_text() for t in ax.texts if "below the noise floor" in t.get_text()]
            assert (not measured and said) if below else (measured and not said), (k, plane)
            if below:  # the floor circle is drawn, inside the view
                circle = [ln for ln in ax.lines if ln.get_label().startswith("measured noise floor")]
                r_um = float(np.max(np.hypot(circle[0].get_xdata(), circle[0].get_ydata())))
                assert r_um == pytest.approx(max(floor[plane].values()) * 1e6) and r_um < ax.get_xlim()[1]
    assert any("below the noise floor" in t.get_text() for a in axes[1] for t in a.texts)  # the bundled 2X is noise
