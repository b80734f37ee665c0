"""calibration/keyphasor.py: the keyphasor's speed against the file's own speed property. Reference:
hand-made cases on each side of the rule (the property contradicts the keyphasor when it lies more than
1 % outside the speeds the revolutions span)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import xarray as xr

from amb_validate.calibration.keyphasor import warn_speed_contradiction
from amb_validate.errors import DataQualityWarning


def _raw(speed_rpm):
    return xr.Dataset(attrs={"speed_rpm": float(speed_rpm), "source_file": "/x/rec.tdms"})


def _warned(raw, mean_rpm, revolutions=None) -> bool:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        warn_speed_contradiction(raw, mean_rpm, revolution_rpm=revolutions)
    return any(issubclass(w.category, DataQualityWarning) for w in caught)


def test_a_ramp_whose_nominal_speed_lies_inside_its_revolutions_does_not_warn():
    # synth --ramp 6000:9000 over 0.05 s: property 7500 (the mid speed), whole revolutions' mean 7736
    assert not _warned(_raw(7500), 7736.0, np.linspace(6100, 8900, 6))


def test_a_property_outside_the_revolutions_warns():
    assert _warned(_raw(12000), 7736.0, np.linspace(6100, 8900, 6))  # a ramp, and the property is not in it
    assert _warned(_raw(12000), 6000.0, np.full(40, 6000.0))        # min_interval skipping every other pulse
    assert _warned(_raw(12000), 6000.0)                              # no per-revolution speeds: the mean


@pytest.mark.parametrize("said, warns", [(12000 * 1.0099, False), (12000 * 1.0101, True),
                                         (12000 * 0.9901, False), (12000 * 0.9899, True)])
def test_the_one_per_cent_boundary_of_a_constant_speed(said, warns):
    assert _warned(_raw(said), 12000.0, np.full(20, 12000.0)) is warns
