"""The run-up tracking's estimator (amb_validate.runup.tracking.track_orders: runup's and calibrate's one
implementation) against closed forms.

References: the closed-form run-up of tests/closed_form_runup.py (the quasi-steady 1X of a linear PID loop,
written by hand, made into raw volts and a step keyphasor and read back through a rig file: the tracked 1X of
each revolution is the closed form at its time); signals built by hand on an exact shaft angle whose 1X and
mean are known at every instant.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import xarray as xr

from closed_form_runup import Loop, raw_record, rig_text, speed_ramp

from amb_validate.calibration import load_rig, to_displacement
from amb_validate.model.params import load_params
from amb_validate.runup import order_track

RPM0, RPM1, DURATION, FS = 2000.0, 20000.0, 9.0, 10000.0
E_R, BETA = 9e-6, 1.0


@pytest.fixture(scope="module")
def closed_form_run_up(tmp_path_factory):
    """The retuned rotor's noise-free run-up 2000 -> 20 000 r/min in 9 s at 10 kHz (the calibrate fixture's,
    without probe noise: only the estimator's own errors remain), and its loop."""
    loop = Loop.from_params(load_params(), kp=2.0, kd=1.0e-3)
    raw = raw_record(loop, rpm0=RPM0, rpm1=RPM1, duration=DURATION, sample_rate=FS, e_r=E_R, beta=BETA, seed=11,
                     noise=0.0)
    rig = tmp_path_factory.mktemp("rig") / "rig.toml"
    rig.write_text(rig_text(), encoding="utf-8")
    return to_displacement(raw, load_rig(rig), warn=False), loop


def test_the_tracked_1x_of_a_closed_form_run_up_is_the_closed_form_along_the_speed(closed_form_run_up):
    """Issue 26 (keyphasor timing, finding 3).  The record's angle passes through every step-rounded event, so
    it ramps by up to a sample of shaft angle across a revolution, which the per-revolution fit turns into
    conj(X)·Δ/4π; and a 1X that grows through the revolution leaks j·conj(D)/4π into quadrature.  Before: the
    amplitude scattered by 0.50 % rms at 14 000-18 000 r/min (0.65 % above), the phase by 1.9-2.2° rms, the
    speeds of single revolutions by up to 558 r/min.  The tracking's estimator (the angle smoothed through the
    events, the change's leak removed) is the closed form's 1X to 0.01 % and 0.1° at every speed, its speed to
    0.1 r/min."""
    ds, loop = closed_form_run_up
    tr = order_track(ds, orders=(1,))
    assert tr.attrs["shaft_angle"] == "smoothed through the keyphasor events"
    omega, _phi = speed_ramp(tr["time"].values, RPM0, RPM1, DURATION)
    truth = E_R * loop.response(omega) * np.exp(1j * BETA)  # x + j y = e X e^{j(φ+β)}: the x probe's phasor
    for plane in ("left", "right"):
        x = (tr["vector_real"] + 1j * tr["vector_imag"]).sel(order=1, plane=plane, axis="x").values
        y = (tr["vector_real"] + 1j * tr["vector_imag"]).sel(order=1, plane=plane, axis="y").values
        for vec, ref in ((x, truth), (y, -1j * truth)):
            rel = vec / ref
            assert np.max(np.abs(np.abs(rel) - 1.0)) < 1e-4
            assert np.max(np.abs(np.degrees(np.angle(rel)))) < 0.1
    assert np.max(np.abs(tr["speed_rpm"].values - omega * 30 / math.pi)) < 0.1


def _exact_record(x, phi, t):
    disp = np.repeat(x[:, None, None], 2, axis=1).repeat(2, axis=2)
    return xr.Dataset({"displacement": (("time", "plane", "axis"), disp, {"units": "m"}), "rotor_angle": ("time", phi)},
                      coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                      attrs={"sample_rate": 1.0 / (t[1] - t[0]), "source_file": "synthetic"})


def test_a_drifting_centreline_does_not_leak_into_the_1x():
    """A constant 1X on a mean that drifts by d per revolution: over a revolution the drift projects onto
    sin φ by −d/π (∫(φ/2π − ½) sin φ dφ = −1 over a turn, by hand), a 1X of j·d/π that is not there (10 % of
    the 1X here).  Reference: the signal's own 1X X0 and mean at every revolution's middle."""
    per_turn, turns = 64, 60
    phi = np.arange(per_turn * turns) * 2 * math.pi / per_turn
    t = phi / (2 * math.pi * 100.0)
    x0, drift = 1e-6 * np.exp(-0.4j), 0.3e-6  # drift [m per revolution]: 0.3/π = 9.5 % of |X0|
    x = np.real(x0 * np.exp(1j * phi)) + drift * phi / (2 * math.pi)
    tr = order_track(_exact_record(x, phi, t), orders=(1, 2))
    vec = (tr["vector_real"] + 1j * tr["vector_imag"]).sel(order=1, plane="left", axis="x").values
    np.testing.assert_allclose(vec, x0, rtol=1e-6)
    mid = drift * tr["time"].values * 100.0  # the mean at the middle of each revolution
    np.testing.assert_allclose(tr["mean_position"].sel(plane="left", axis="x").values, mid, rtol=0, atol=1e-12)


def test_a_1x_that_grows_through_its_blocks_is_read_at_their_middle():
    """A 1X growing by 5 % of X0 per revolution, tracked over blocks of 1 and of 3 revolutions: the fit over a
    block of M revolutions puts j·conj(D)/(4πM) into the vector (by hand: ∫ τ e^{−2jφ} over the block); the
    estimator removes it and gives the 1X at each block's middle.  Reference: the signal's 1X there."""
    per_turn, turns = 64, 60
    phi = np.arange(per_turn * turns) * 2 * math.pi / per_turn
    t = phi / (2 * math.pi * 100.0)
    x0 = 2e-6 * np.exp(-0.7j)
    x = np.real(x0 * (1 + 0.05 * phi / (2 * math.pi)) * np.exp(1j * phi))
    for per_point in (1, 3):
        tr = order_track(_exact_record(x, phi, t), orders=(1,), revolutions_per_point=per_point)
        vec = (tr["vector_real"] + 1j * tr["vector_imag"]).sel(order=1, plane="left", axis="x").values
        np.testing.assert_allclose(vec, x0 * (1 + 0.05 * tr["time"].values * 100.0), rtol=1e-6)


def test_a_ramp_keyphasor_run_up_keeps_the_records_angle_and_its_low_speed_phase(tmp_path):
    """Issue 26 (keyphasor timing, finding 2).  A keyphasor edge 20° of shaft angle wide is interpolated on its
    ramp (events exact to 0.1 µs), so the tracking keeps the record's own angle; the chord between events lay
    above the accelerating shaft's angle by αT²/12 (0.68° at 2 300 r/min on 2 000 r/min/s), and the 1X phase at
    low speed followed it (−0.67°; calibrate's ki came out 8.73 [8.09, 9.36] against 10).  Reference: the
    closed-form run-up's 1X at each revolution's time: the angle through the events gives it to 0.05° (0.01° but
    for the last revolution, past the last event)."""
    loop = Loop.from_params(load_params(), kp=2.0, kd=1.0e-3)
    raw = raw_record(loop, rpm0=2000.0, rpm1=4000.0, duration=1.0, sample_rate=FS, e_r=E_R, beta=BETA, seed=3,
                     noise=0.0, kp_rise_deg=20.0)
    rig = tmp_path / "rig.toml"
    rig.write_text(rig_text(), encoding="utf-8")
    tr = order_track(to_displacement(raw, load_rig(rig), warn=False), orders=(1,))
    assert tr.attrs["shaft_angle"] == "the record's"
    omega, _phi = speed_ramp(tr["time"].values, 2000.0, 4000.0, 1.0)
    x = (tr["vector_real"] + 1j * tr["vector_imag"]).sel(order=1, plane="left", axis="x").values
    error = np.degrees(np.angle(x / (E_R * loop.response(omega) * np.exp(1j * BETA))))
    assert np.max(np.abs(error)) < 0.05


def test_the_vectors_std_is_the_least_squares_one_with_its_degrees_of_freedom():
    """White noise σ on a constant 1X, 20 samples per revolution, orders 1-3 fitted (7 coefficients): each
    vector's real and imaginary part scatter by σ·sqrt(2/N) (least squares on a basis orthogonal over the
    turn, by hand), and the stated std (the residual's variance over N − 7 degrees of freedom) is that on
    average (over N it would read sqrt(13/20) = 0.81 of it).  Reference: the known σ and the vectors' own
    scatter over 600 revolutions."""
    per_turn, turns, sigma = 20, 600, 1e-7
    phi = np.arange(per_turn * turns) * 2 * math.pi / per_turn
    t = phi / (2 * math.pi * 100.0)
    x = np.real(1e-6 * np.exp(1j * phi)) + np.random.default_rng(9).normal(0.0, sigma, phi.size)
    tr = order_track(_exact_record(x, phi, t), orders=(1, 2, 3))
    vec = (tr["vector_real"] + 1j * tr["vector_imag"]).sel(order=1, plane="left", axis="x").values
    expected = sigma * math.sqrt(2 / per_turn)
    assert np.std(vec.real) == pytest.approx(expected, rel=0.1)
    stated = tr["vector_std"].sel(order=1, plane="left", axis="x").values
    assert math.sqrt(np.mean(stated**2)) == pytest.approx(expected, rel=0.05)
