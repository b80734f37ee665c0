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
