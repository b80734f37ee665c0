"""The balancing figure: nothing drawn beyond the figure's edges (helpers.cut_off: the drawn boxes of every axes,
title and legend), one polar per probe plus the corrections', and the markers where the numbers say.

References: the result's own correction rows for the marker positions (the figure must show those numbers, angle
from the keyphasor mark counter-clockwise = the direction of rotation); the reference run's 1X vectors for the
arrows (radius µm, angle = phase lag, clockwise)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import closed_form_records as cf
from amb_validate.balance import Weight, balance
from helpers import cut_off


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    folder = tmp_path_factory.mktemp("plot_balance")
    ref, _ = cf.record(2601, folder, **cf.PAIR)
    trial, _ = cf.record(2602, folder, trial_weights=[cf.PAIR_TRIAL], **cf.PAIR)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        full = balance(ref, [(trial, Weight.parse("0.5:30:0"))], params=cf.params(), blocks=False, holes=(12, 0.0))
        left = balance(ref.sel(plane=["left"]), [(trial.sel(plane=["left"]), Weight.parse("0.5:30:0"))],
                       params=cf.params(), blocks=False)
    return full, left


def test_four_probes_and_the_corrections_fit_the_figure(result):
    """Four probe polars and the corrections' polar, nothing cut off; the correction's marker at the row's angle and mass."""
    full, _ = result
    fig = full.plot()
    assert len(fig.axes) == 5 and all(ax.name == "polar" for ax in fig.axes)
    assert cut_off(fig) == []
    corr = fig.axes[-1]
    row = full.corrections[0]
    diamonds = [ln for ln in corr.get_lines() if ln.get_marker() == "D"]
    assert len(diamonds) == 1
    theta, radius = diamonds[0].get_xdata()[0], diamonds[0].get_ydata()[0]
    assert theta == pytest.approx(math.radians(row["angle_deg"])) and radius == pytest.approx(1e3 * row["mass_kg"])
    assert corr.get_theta_direction() == 1 and fig.axes[0].get_theta_direction() == -1


def test_the_reference_arrow_is_the_1x_vector(result):
    """The reference arrow's tip at the 1X vector's lag and amplitude in µm."""
    full, _ = result
    fig = full.plot()
    x = full.reference.flat[0]
    dots = [ln for ln in fig.axes[0].get_lines() if ln.get_label() == "reference"]
    assert dots[0].get_xdata()[0] == pytest.approx(np.mod(-np.angle(x), 2 * math.pi))
    assert dots[0].get_ydata()[0] == pytest.approx(1e6 * abs(x))


def test_one_plane_of_probes_fits_too(result):
    """Two probes (one plane): two polars and the corrections', nothing cut off."""
    _, left = result
    fig = left.plot()
    assert len(fig.axes) == 3 and cut_off(fig) == []


def test_the_title_names_the_recording_by_its_file_name(tmp_path):
    """The title names the reference recording as a user knows it, its file name, not the absolute (often temporary)
    folder path (issue 26's identification.png finding, the same for balancing).  Reference: the file written."""
    from amb_validate.balance import balance_files

    ref, trial = cf.write_pair(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = balance_files(ref, trials=[(trial, "0.5:30:0")], params=cf.params(), blocks=False)
    title = res.plot()._suptitle.get_text()
    assert ref.name in title and str(tmp_path) not in title
