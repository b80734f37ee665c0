"""model.critical_speeds against closed forms of the rigid rotor on its bearings."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from amb_validate.model import amb as amb_eq
from amb_validate.model.critical_speeds import critical_speeds, natural_frequencies
from amb_validate.model.params import load_params

RPM = 60.0 / (2.0 * math.pi)


def test_undamped_law_matches_the_closed_form_modes():
    """eq. 6 (F = -K_d(ω) x, no damping), symmetric bearings and sensors: the cylindrical mode has
    m ω² = 2 K_d(ω); the conical modes, synchronous forward/backward, (J ∓ J_z) ω² = 2 K_d(ω) L_a L_c.
    Each is solved here by brentq on its own scalar equation."""
    p = load_params().replace(options__amb_force_law="dynamic_stiffness")
    r = p.rotor
    kd = lambda w: amb_eq.dynamic_stiffness(p.amb, w)  # noqa: E731
    lo, hi = 2000 / RPM, 30000 / RPM
    cylindrical = brentq(lambda w: r.mass * w**2 - 2 * kd(w), lo, hi) * RPM
    k_theta = lambda w: 2 * kd(w) * r.bearing_half_span * r.sensor_half_span  # noqa: E731
    forward = brentq(lambda w: (r.transverse_moment - r.polar_moment) * w**2 - k_theta(w), lo, hi) * RPM
    backward = brentq(lambda w: (r.transverse_moment + r.polar_moment) * w**2 - k_theta(w), lo, hi) * RPM
    cs = critical_speeds(p, 2000.0, 30000.0)
    expected = sorted([cylindrical, forward, backward])
    assert cs["undamped_rpm"] == pytest.approx(expected, abs=0.5)  # linear interpolation on 300 speeds
    assert cs["damped_rpm"] == pytest.approx(expected, abs=0.5)  # no damping: the two readings agree
    assert cs["response_peak_rpm"] == pytest.approx(cylindrical, abs=30000 / 300)  # resonance peak on the grid


@pytest.mark.parametrize("law", ["stiffness_damping", "pid"])
def test_each_critical_speed_is_where_a_natural_frequency_equals_the_speed(law):
    p = load_params().replace(options__amb_force_law=law)
    cs = critical_speeds(p, 2000.0, 30000.0)
    assert len(cs["damped_rpm"]) == len(cs["undamped_rpm"]) == 3  # cylindrical + forward/backward conical
    for key, kind in (("damped_rpm", "damped"), ("undamped_rpm", "undamped")):
        for rpm in cs[key]:
            f = natural_frequencies(p, [rpm])[kind][0]
            assert np.min(np.abs(f - rpm / 60.0)) < 1e-3 * rpm / 60.0
    # damped frequencies Im λ = ω_n sqrt(1 - ζ²) lie below ω_n, so the damped crossings come first
    assert max(cs["damped_rpm"]) < min(cs["undamped_rpm"])
    assert all(0.3 < z < 1.0 for z in cs["damping_ratio"])


def test_bad_range():
    with pytest.raises(ValueError, match="rpm_min < rpm_max"):
        critical_speeds(load_params(), 3000.0, 2000.0)
