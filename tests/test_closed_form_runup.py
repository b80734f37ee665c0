"""The closed-form recordings of tests/closed_form_runup.py, checked against references of their own.

- K_xx, K_ix and G_PID written by hand there agree with :mod:`amb_validate.model.amb` (two independent
  implementations of eqs. 2 and 4).
- Its 1X response for the paper's gains equals the eq. 5 one-degree-of-freedom closed form of
  tests/closed_form_records.py (written independently: K(ω), C(ω) of eq. 5 there, the PID loop here).
- A pure delay T rotates the loop's control term by −ωT (its definition), checked on the response.
- The TDMS written with its rig beside it reads back through the project's own record loading with the
  recorded displacement (1X amplitude of the cylindrical mode) and the keyphasor's speed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from closed_form_runup import Loop, peak_rpm, raw_record, write_record

from amb_validate.model import amb as amb_eq
from amb_validate.model.params import load_params


def test_hand_written_loop_matches_the_model_equations():
    p = load_params()
    loop = Loop.from_params(p)
    assert loop.kxx == pytest.approx(amb_eq.displacement_stiffness(p.amb), rel=1e-12)
    assert loop.kix == pytest.approx(amb_eq.current_stiffness(p.amb), rel=1e-12)
    s = 1j * np.array([10.0, 1e3, 1e4])
    np.testing.assert_allclose(loop.pid(s), amb_eq.pid_transfer(p.amb, s), rtol=1e-12)


def test_response_equals_the_eq5_closed_form():
    p = load_params()
    loop = Loop.from_params(p)
    w = np.array([500.0, 1257.0, 2000.0, 2700.0])
    k, c = amb_eq.stiffness(p.amb, w), amb_eq.damping(p.amb, w)
    eq5 = p.rotor.mass * w**2 / (-p.rotor.mass * w**2 - 2 * k - 1j * 2 * c * w)
    np.testing.assert_allclose(loop.response(w), eq5, rtol=1e-10)


def test_delay_rotates_the_control_term_by_minus_omega_t():
    p = load_params()
    T, w = 5e-5, 2000.0
    plain, late = Loop.from_params(p), Loop.from_params(p, delay=T)
    m = p.rotor.mass
    ctrl_plain = m * w**2 / plain.response(w) + m * w**2 + 2 * plain.kxx
    ctrl_late = m * w**2 / late.response(w) + m * w**2 + 2 * late.kxx
    assert np.angle(ctrl_late / ctrl_plain) == pytest.approx(-w * T, rel=1e-9)
    assert abs(ctrl_late) == pytest.approx(abs(ctrl_plain), rel=1e-12)


def test_amplifier_is_a_first_order_lag_of_the_control_term():
    """At its bandwidth the amplifier scales the control term by 1/(1 + j) (−3 dB, −45°)."""
    p = load_params()
    fa = 1500.0
    w = 2 * math.pi * fa
    plain, lagged = Loop.from_params(p), Loop.from_params(p, amplifier_bandwidth=fa)
    m = p.rotor.mass
    ctrl_plain = m * w**2 / plain.response(w) + m * w**2 + 2 * plain.kxx
    ctrl_lag = m * w**2 / lagged.response(w) + m * w**2 + 2 * lagged.kxx
    assert complex(ctrl_lag / ctrl_plain) == pytest.approx(1 / (1 + 1j), rel=1e-9)


def test_retuned_gains_move_the_peak_to_about_14300_rpm():
    """The issue's rotor (kp 2.0, kd 1.0e-3) peaks near 14 100 r/min in its run-up; the paper's gains
    have no peak below 26 000 r/min (issue 23)."""
    p = load_params()
    assert 13900 < peak_rpm(Loop.from_params(p, kp=2.0, kd=1.0e-3)) < 14500
    assert peak_rpm(Loop.from_params(p)) > 26000


def test_written_recording_reads_back_through_its_rig(tmp_path):
    from amb_validate.records import load_record

    p = load_params()
    loop = Loop.from_params(p, kp=2.0, kd=1.0e-3)
    ds = raw_record(loop, rpm0=9000, duration=0.2, sample_rate=20000, e_r=8e-6, beta=1.0, seed=3, noise=0.0)
    path = write_record(tmp_path, "steady9k", ds)
    rec = load_record(path)
    d = rec["displacement"].sel(plane="left", axis="x").values
    w = 9000 * math.pi / 30
    amp = 8e-6 * abs(loop.response(w))
    assert 0.5 * (d.max() - d.min()) == pytest.approx(amp, rel=2e-3)
    assert float(rec.attrs["speed_rpm"]) == pytest.approx(9000, rel=1e-3)
