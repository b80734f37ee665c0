"""AMB equations 1–6: closed-form numbers from Table 1 computed by hand, identities, derivatives."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amb_validate.model import amb as amb_eq
from amb_validate.model.params import load_params

# Table 1 and Section 2 of the paper, typed in here (not read from the parameter file)
MU0, AREA, TURNS, I0 = 4e-7 * math.pi, 1.96e-4, 130.0, 2.0
KP, KI, KD, TAU = 2.3, 10.0, 1.4e-3, 7e-5
GA, GS = 0.4, 20000.0
OMEGA = 12000 * 2 * math.pi / 60  # 12 000 r/min [rad/s]


@pytest.fixture(params=["table1", "text"])
def reading(request):
    gap = 0.25e-3 if request.param == "table1" else 1.25e-4
    return load_params(options={"air_gap": request.param}).amb, gap


def test_magnet_stiffnesses_closed_form(reading):
    amb, x0 = reading
    assert amb_eq.displacement_stiffness(amb) == pytest.approx(MU0 * AREA * TURNS**2 * I0**2 / x0**3, rel=1e-12)
    assert amb_eq.current_stiffness(amb) == pytest.approx(MU0 * AREA * TURNS**2 * I0 / x0**2, rel=1e-12)


def test_table1_values_stated():
    amb = load_params().amb
    # by hand: 4πe-7·1.96e-4·130²·2²/(0.25e-3)³ = 1.0656e6 N/m;  …·2/(0.25e-3)² = 133.2 N/A
    assert amb_eq.displacement_stiffness(amb) == pytest.approx(1.0656e6, rel=1e-4)
    assert amb_eq.current_stiffness(amb) == pytest.approx(133.20, rel=1e-4)
    assert amb_eq.control_gain(amb) == pytest.approx(8000.0)


def test_eq1_reduces_to_minus_8000_x_only_for_the_table1_gap():
    x1 = np.linspace(-50e-6, 50e-6, 11)
    table1 = load_params(options={"air_gap": "table1"}).amb
    text = load_params(options={"air_gap": "text"}).amb
    np.testing.assert_allclose(amb_eq.eq1_current_factor(table1, x1), -8000.0 * x1, atol=1e-12)
    # the text's x0 = 1.25e-4 m leaves an offset of (2.5 − 1.25 V)·0.4 A/V = 0.5 A
    np.testing.assert_allclose(amb_eq.eq1_current_factor(text, x1) + 8000.0 * x1, 0.5, rtol=1e-12)


def _re_im_pid(omega):
    """Real and imaginary parts of G_PID(jω), derived by hand from eq. 4."""
    re = KP + KD * TAU * omega**2 / (1 + (TAU * omega) ** 2)
    im = -KI / omega + KD * omega / (1 + (TAU * omega) ** 2)
    return re, im


def test_pid_transfer_matches_hand_real_and_imaginary_parts():
    amb = load_params().amb
    omega = np.array([10.0, 300.0, OMEGA, 1e4])
    g = amb_eq.pid_transfer(amb, 1j * omega)
    re, im = _re_im_pid(omega)
    np.testing.assert_allclose(g.real, re, rtol=1e-13)
    np.testing.assert_allclose(g.imag, im, rtol=1e-13)


def test_stiffness_and_damping_at_12000_rpm(reading):
    amb, x0 = reading
    kxx = MU0 * AREA * TURNS**2 * I0**2 / x0**3
    kix = MU0 * AREA * TURNS**2 * I0 / x0**2
    re, im = _re_im_pid(OMEGA)
    k_hand = kxx - GA * GS * kix * re
    c_hand = -GA * GS * kix * im / OMEGA
    assert amb_eq.stiffness(amb, OMEGA) == pytest.approx(k_hand, rel=1e-12)
    assert amb_eq.damping(amb, OMEGA) == pytest.approx(c_hand, rel=1e-12)
    # both negative: F = K x + C ẋ restores and damps (MODEL_NOTES item 2)
    assert amb_eq.stiffness(amb, OMEGA) < 0 and amb_eq.damping(amb, OMEGA) < 0


def test_stated_numbers_table1_reading():
    amb = load_params().amb
    # K = 1.0656e6 − 8000·133.2·2.4536 ≈ −1.5489e6 N/m;  C = −8000·133.2·1.7379/1256.6 ≈ −1473.6 N·s/m
    assert amb_eq.stiffness(amb, OMEGA) == pytest.approx(-1.5489e6, rel=1e-4)
    assert amb_eq.damping(amb, OMEGA) == pytest.approx(-1473.6, rel=1e-4)
    assert amb_eq.dynamic_stiffness(amb, OMEGA) == pytest.approx(2.4142e6, rel=1e-4)


def test_dynamic_stiffness_is_the_hypotenuse_vectorised():
    amb = load_params().amb
    omega = np.geomspace(50.0, 5e4, 37).reshape(37, 1)
    k, c = amb_eq.stiffness(amb, omega), amb_eq.damping(amb, omega)
    kd = amb_eq.dynamic_stiffness(amb, omega)
    assert kd.shape == (37, 1)
    np.testing.assert_allclose(kd**2, k**2 + (c * omega) ** 2, rtol=1e-12)


def test_eq3_complex_force_equals_k_plus_j_omega_c():
    # eq. 3: F(jω)/x(jω) = K_xx − 8000 K_ix G_PID(jω) must equal K + jωC of eq. 5
    amb = load_params().amb
    omega = np.array([100.0, OMEGA, 5000.0])
    h = amb_eq.displacement_stiffness(amb) - amb_eq.control_gain(amb) * amb_eq.current_stiffness(amb) \
        * amb_eq.pid_transfer(amb, 1j * omega)
    np.testing.assert_allclose(h, amb_eq.stiffness(amb, omega) + 1j * omega * amb_eq.damping(amb, omega), rtol=1e-12)


def test_magnet_force_linearisation_by_finite_differences(reading):
    amb, x0 = reading
    hx, hi = 1e-4 * x0, 1e-4 * I0
    dfdx = (amb_eq.magnet_force(amb, hx, 0.0) - amb_eq.magnet_force(amb, -hx, 0.0)) / (2 * hx)
    dfdi = (amb_eq.magnet_force(amb, 0.0, hi) - amb_eq.magnet_force(amb, 0.0, -hi)) / (2 * hi)
    assert dfdx == pytest.approx(amb_eq.displacement_stiffness(amb), rel=1e-7)
    assert dfdi == pytest.approx(amb_eq.current_stiffness(amb), rel=1e-7)
    assert amb_eq.magnet_force(amb, 0.0, 0.0) == 0.0
    # small (x, i): the linearised force of eq. 2 to second order
    x, i = 1e-3 * x0, -2e-3 * I0
    assert amb_eq.magnet_force(amb, x, i) == pytest.approx(amb_eq.linearised_force(amb, x, i), rel=1e-2)


def test_magnet_force_is_odd_and_grows_towards_the_pole():
    amb = load_params().amb
    x = np.array([0.1, 0.5, 0.9]) * amb.air_gap
    i = np.array([0.2, -0.5, 1.0])
    np.testing.assert_allclose(amb_eq.magnet_force(amb, -x, -i), -amb_eq.magnet_force(amb, x, i), rtol=1e-12)
    # with no control current the magnet pulls the rotor further off centre, and more so near the pole
    f = amb_eq.magnet_force(amb, x, 0.0)
    assert np.all(f > 0) and np.all(np.diff(f) > 0)


def test_time_domain_pid_states_reproduce_the_transfer_function():
    # steady sinusoid s = Re(ŝ e^{jωt}): I = Re(ŝ/(jω) e^{jωt}), w = Re(ŝ/(1 + jωτd) e^{jωt}) solve the state
    # equations İ = s, ẇ = (s − w)/τd; the current must then be Re(−G_A G_S G_PID(jω) ŝ e^{jωt}).
    amb = load_params().amb
    s_hat = 3e-6 * np.exp(0.7j)
    t = np.linspace(0.0, 2 * math.pi / OMEGA, 9)
    e = np.exp(1j * OMEGA * t)
    s = (s_hat * e).real
    integral = (s_hat / (1j * OMEGA) * e).real
    filtered = (s_hat / (1 + 1j * OMEGA * TAU) * e).real
    d_int, d_filt = amb_eq.pid_state_derivatives(amb, s, filtered)
    np.testing.assert_allclose(d_int, (1j * OMEGA * s_hat / (1j * OMEGA) * e).real, atol=1e-18)
    np.testing.assert_allclose(d_filt, (1j * OMEGA * s_hat / (1 + 1j * OMEGA * TAU) * e).real, rtol=1e-9, atol=1e-12)
    i = amb_eq.pid_current(amb, s, integral, filtered)
    expected = (-8000.0 * amb_eq.pid_transfer(amb, 1j * OMEGA) * s_hat * e).real
    np.testing.assert_allclose(i, expected, rtol=1e-9, atol=1e-15)
