"""model.critical_speeds (the one implementation of the rigid-body critical speeds) against closed forms
of the rigid rotor on its bearings and of the steady unbalance response."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from amb_validate.model import amb as amb_eq
from amb_validate.model import frequency_response as fr
from amb_validate.model.critical_speeds import critical_speeds, mode_crossings, natural_frequencies
from amb_validate.model.params import load_params
from amb_validate.runup import read_critical_speeds

RPM = 60.0 / (2.0 * math.pi)
PAPER = load_params()
LIGHT = PAPER.replace(amb__kd=PAPER.amb.kd * 0.1)  # lightly damped variant (see test_sim_verification)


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
    assert cs["undamped_rpm"] == pytest.approx(expected, abs=0.01)  # Brent-refined crossings
    assert cs["damped_rpm"] == pytest.approx(expected, abs=0.01)  # no damping: the two readings agree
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


def test_paper_translational_critical_is_heavily_damped():
    """Eq. 5 at the paper's gains: the translational mode meets the shaft speed at 11 434 r/min with
    ζ = 0.575, so AF ≈ 1/(2ζ) = 0.87 < 2.5: critically damped in the API 684 sense; the steady 1X
    response has no resonance peak there, only the 90° phase lag (closed forms, stored here as found)."""
    first = mode_crossings(PAPER, 2000, 30000)[0]
    assert first.speed_rpm == pytest.approx(11434, abs=5) and first.whirl == "both"
    assert first.damping_ratio == pytest.approx(0.575, abs=0.002)
    assert first.amplification_estimate < 2.5
    # the crossing is where the steady unbalance response lags the unbalance by 90° (1 % of the speed)
    rpm = np.linspace(4000, 20000, 1601)
    x = fr.unbalance_response(PAPER, rpm / RPM)[:, 0]
    lag = np.degrees(np.unwrap(-np.angle(x)))
    assert np.interp(90.0, lag, rpm) == pytest.approx(first.speed_rpm, rel=0.01)
    assert np.all(np.diff(np.abs(x)) > 0)  # no peak: the amplitude only rises towards the mass line


def test_half_power_af_of_the_steady_response_is_one_over_two_zeta():
    """Two closed forms agree for light damping: API 684's half-power AF read from the steady unbalance
    response (unbalance_response over speed) and 1/(2ζ) from the eigenvalue at the crossing (within 3 %;
    the ω² of the unbalance force shifts the peak by O(ζ²))."""
    first = mode_crossings(LIGHT, 2600, 30000)[0]
    rpm = np.linspace(8000, 14000, 6001)
    x = fr.unbalance_response(LIGHT, rpm / RPM)[:, 0]
    (peak,) = read_critical_speeds(rpm, x)
    assert first.damping_ratio == pytest.approx(0.0573, abs=5e-4)
    assert peak["amplification_factor"] == pytest.approx(first.amplification_estimate, rel=0.03)
    assert peak["speed_peak_rpm"] == pytest.approx(first.speed_rpm, rel=0.005)
    assert peak["speed_phase_rpm"] == pytest.approx(first.speed_rpm, rel=0.005)
    assert peak["phase_change_deg"] == pytest.approx(90.0, abs=3.0)


@pytest.mark.parametrize("law", ["stiffness_damping", "pid"])
def test_damped_reading_is_where_im_lambda_equals_the_speed_whatever_the_grid(law):
    """The damped reading: Im λ_k(Ω) = Ω at each crossing (eigenvalues recomputed there), the same
    crossings from a coarse and a fine bracketing grid (Brent's method, not the grid, sets them), and
    the degenerate translational pair reported once, as whirl "both"."""
    p = PAPER.replace(options__amb_force_law=law)
    coarse = mode_crossings(p, 2000, 30000, reading="damped", n_grid=60)
    fine = mode_crossings(p, 2000, 30000, reading="damped", n_grid=2801)
    assert [c.speed_rpm for c in coarse] == pytest.approx([c.speed_rpm for c in fine], abs=1e-3)
    assert [c.whirl for c in coarse] == ["both", "backward", "forward"]
    for c in coarse:
        lam = fr.eigenvalues(p, c.speed_rpm / RPM)
        assert np.min(np.abs(lam.imag - c.speed_rpm / RPM)) < 1e-7 * c.speed_rpm / RPM
        assert c.damped_rpm == pytest.approx(c.speed_rpm, rel=1e-9)
        assert 0.3 < c.damping_ratio < 1.0


def test_a_slow_mode_below_the_range_does_not_make_a_crossing():
    """The PID law has a slow, nearly real pole pair split by the gyroscopic terms (Im λ ≈ 0.0064 Ω, never
    equal to Ω).  Counting it or not must not shift the modes: from 1 000 r/min, where it is slowest, the
    damped crossings are the same three as from 2 000 r/min (a scan that dropped it below 1 rad/s once
    reported a crossing at 1 498 r/min and lost the one at 9 753 r/min)."""
    p = PAPER.replace(options__amb_force_law="pid_nonlinear")  # linearised at the centre
    low = mode_crossings(p, 1000, 32000, reading="damped")
    high = mode_crossings(p, 2000, 30000, reading="damped")
    assert len(low) == 3
    assert [c.speed_rpm for c in low] == pytest.approx([c.speed_rpm for c in high], abs=1e-3)


def test_unknown_reading_is_refused():
    with pytest.raises(ValueError, match="reading must be one of"):
        mode_crossings(PAPER, 2000, 30000, reading="peak")
