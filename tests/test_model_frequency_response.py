"""Closed-form linear solutions (blocks off) against a second implementation and hand formulas."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amb_validate.model import amb as amb_eq
from amb_validate.model import frequency_response as fr
from amb_validate.model.params import load_params
from amb_validate.model.rotor import mass_matrix, planes_from_centre

LINEAR_LAWS = ["stiffness_damping", "dynamic_stiffness", "pid"]


def _params(law="stiffness_damping", **changes):
    return load_params(options={"amb_force_law": law}).replace(**changes)


def _state_space_response(params):
    """Second implementation: steady state of the first-order system, (jωI − A_ss) x̂ = B̂."""
    omega = params.speed
    a_ss = fr.state_matrix(params)
    n = a_ss.shape[0]
    rotor = params.rotor
    b = np.zeros(n, dtype=complex)
    b[4:8] = np.linalg.solve(mass_matrix(rotor), rotor.mass * rotor.unbalance_eccentricity * omega**2 * np.array([1, -1j, 0, 0]))
    x_hat = np.linalg.solve(1j * omega * np.eye(n) - a_ss, b)
    return planes_from_centre(rotor.sensor_half_span) @ x_hat[:4]


@pytest.mark.parametrize("law", LINEAR_LAWS)
@pytest.mark.parametrize("sensing", ["sensor", "bearing"])
def test_unbalance_response_equals_state_space_steady_state(law, sensing):
    # asymmetric geometry so that every coupling matters
    p = _params(law, options__amb_sensing=sensing, rotor__bearing_half_span=0.09, rotor__sensor_half_span=0.12)
    np.testing.assert_allclose(fr.unbalance_response(p), _state_space_response(p), rtol=1e-9)


def test_symmetric_translation_closed_form():
    # Symmetric rotor: translation decouples from tilt (and from gyroscopics), m ẍ = 2K x + 2C ẋ + m e ω² cos ωt,
    # so X̂ = m e ω² / (2|K| − m ω² + 2jω|C|) in x and −j times that in y, equal at both sensors.
    p = _params()
    omega = p.speed
    k, c = amb_eq.stiffness(p.amb, omega), amb_eq.damping(p.amb, omega)
    m, e = p.rotor.mass, p.rotor.unbalance_eccentricity
    x_hat = m * e * omega**2 / (2 * abs(k) - m * omega**2 + 2j * omega * abs(c))
    np.testing.assert_allclose(fr.unbalance_response(p), [x_hat, -1j * x_hat, x_hat, -1j * x_hat], rtol=1e-12)
    # stated: about 7.28 µm at 12 000 r/min with the Table 1 gap
    assert abs(x_hat) == pytest.approx(7.2785e-6, rel=1e-4)


def test_amplitude_and_phase_convention():
    p = _params(rotor__bearing_half_span=0.09)
    amp, phase = fr.steady_state_amplitude_phase(p)
    x_hat = fr.unbalance_response(p)
    phi = np.linspace(0, 2 * math.pi, 13)
    np.testing.assert_allclose(amp[:, None] * np.cos(phi[None, :] - phase[:, None]),
                               (x_hat[:, None] * np.exp(1j * phi[None, :])).real, atol=1e-18)


def test_undamped_dynamic_stiffness_response_is_in_phase_or_opposite():
    # F = −K_d x has no damping: the response is real (in phase below resonance: 2K_d > m ω²)
    p = _params("dynamic_stiffness")
    omega = p.speed
    kd = amb_eq.dynamic_stiffness(p.amb, omega)
    x_hat = p.rotor.mass * p.rotor.unbalance_eccentricity * omega**2 / (2 * kd - p.rotor.mass * omega**2)
    np.testing.assert_allclose(fr.unbalance_response(p)[[0, 2]], x_hat, rtol=1e-12)


def test_pid_equals_stiffness_damping_when_sensing_at_the_bearings():
    # eq. 3 ⇔ eq. 5 at the excitation frequency: with collocated sensing the two laws give the same response
    pid = _params("pid", options__amb_sensing="bearing", rotor__bearing_half_span=0.09)
    sd = _params("stiffness_damping", options__amb_sensing="bearing", rotor__bearing_half_span=0.09)
    np.testing.assert_allclose(fr.unbalance_response(pid), fr.unbalance_response(sd), rtol=1e-12)


def test_static_sag_symmetric_closed_form():
    # symmetric rotor: each bearing carries half the weight, 2K x = −m g  →  x = m g / (2|K|) downwards
    p = _params()
    k = amb_eq.stiffness(p.amb, p.speed)
    g = np.array(p.rotor.gravity)
    expected = p.rotor.mass * g / (2 * abs(k))
    np.testing.assert_allclose(fr.static_sag(p), np.tile(expected, 2), rtol=1e-12)
    assert fr.static_sag(p)[0] == pytest.approx(-4.787e-6, rel=1e-3)  # stated: 4.79 µm towards −x (and −y)
    kd = amb_eq.dynamic_stiffness(p.amb, p.speed)
    np.testing.assert_allclose(fr.static_sag(_params("dynamic_stiffness")), np.tile(p.rotor.mass * g / (2 * kd), 2), rtol=1e-12)


def test_static_sag_asymmetric_is_a_force_and_moment_balance():
    p = _params(rotor__bearing_half_span=0.08, rotor__sensor_half_span=0.13)
    sag = fr.static_sag(p)
    q = np.linalg.solve(planes_from_centre(p.rotor.sensor_half_span), sag)
    forces = amb_eq.stiffness(p.amb, p.speed) * (planes_from_centre(p.rotor.sensor_half_span) @ q)
    total = forces[[0, 1]] + forces[[2, 3]]
    np.testing.assert_allclose(total, -p.rotor.mass * np.array(p.rotor.gravity), rtol=1e-12)
    np.testing.assert_allclose(forces[[0, 1]], forces[[2, 3]], rtol=1e-12)  # no moment: gravity acts at the centre


def test_pid_sag_is_removed_by_integral_action():
    # with the integral the steady state needs s_a = 0 at all four sensed axes, hence q = 0
    np.testing.assert_array_equal(fr.static_sag(_params("pid")), 0.0)
    # the linear closed loop has an equilibrium with q = 0 under gravity: A_ss y + b = 0 solvable with q = 0
    p = _params("pid")
    a_ss = fr.state_matrix(p)
    b = np.zeros(16)
    b[4:8] = np.linalg.solve(mass_matrix(p.rotor), p.rotor.mass * np.array([*p.rotor.gravity, 0, 0]))
    y_eq = np.linalg.solve(a_ss, -b)
    np.testing.assert_allclose(y_eq[:8], 0.0, atol=1e-15)


def test_eigenvalues_and_stability():
    p = _params()
    lam = fr.eigenvalues(p)
    assert lam.shape == (8,) and fr.is_stable(p)
    # symmetric translation: m λ² − 2C λ − 2K = 0 gives a conjugate pair present twice (x and y)
    k, c, m = amb_eq.stiffness(p.amb, p.speed), amb_eq.damping(p.amb, p.speed), p.rotor.mass
    for root in np.roots([m, -2 * c, -2 * k]):
        assert np.sum(np.isclose(lam, root, rtol=1e-9)) == 2
    dyn = _params("dynamic_stiffness")
    lam_d = fr.eigenvalues(dyn)
    np.testing.assert_allclose(lam_d.real, 0.0, atol=1e-9 * np.abs(lam_d).max())  # conservative
    assert not fr.is_stable(dyn)
    pid = _params("pid")
    assert fr.eigenvalues(pid).shape == (16,) and fr.is_stable(pid)


def test_tilt_modes_closed_form_and_gyroscopic_splitting():
    # symmetric rotor without spin inertia: J θ̈ = 2 L_a L_c (K θ + C θ̇) (force at the bearing, measured at the
    # sensor), i.e. J λ² − 2 L_a L_c C λ − 2 L_a L_c K = 0, each root twice (θx and θy)
    p = _params().replace(rotor__polar_moment=0.0)
    k, c = amb_eq.stiffness(p.amb, p.speed), amb_eq.damping(p.amb, p.speed)
    lever = 2 * p.rotor.bearing_half_span * p.rotor.sensor_half_span
    lam = fr.eigenvalues(p)
    for root in np.roots([p.rotor.transverse_moment, -lever * c, -lever * k]):
        assert np.sum(np.isclose(lam, root, rtol=1e-9)) == 2
    # with the polar moment the double roots split into forward and backward whirl
    spinning = fr.eigenvalues(_params())
    tilt = [z for z in spinning if not np.any(np.isclose(z, np.roots([p.rotor.mass, -2 * c, -2 * k]), rtol=1e-9))]
    assert len(tilt) == 4
    assert len({round(abs(z.imag), 3) for z in tilt}) == 2


def test_linear_steady_state_agrees_with_the_closed_forms():
    for law in LINEAR_LAWS:
        p = _params(law, rotor__bearing_half_span=0.09)
        y_static, y_hat = fr.linear_steady_state(p)
        t_c = planes_from_centre(p.rotor.sensor_half_span)
        np.testing.assert_allclose(t_c @ y_hat[:4], fr.unbalance_response(p), rtol=1e-9)
        np.testing.assert_allclose(t_c @ y_static[:4], fr.static_sag(p), rtol=1e-9, atol=1e-18)
        np.testing.assert_allclose(y_hat[4:8], 1j * p.speed * y_hat[:4], rtol=1e-9, atol=1e-12)  # q̇ = jω q


def test_unbalance_response_over_a_speed_range():
    p = _params()
    speeds = np.array([[400.0, 800.0], [1256.6, 2000.0]])
    run_up = fr.unbalance_response(p, speeds)
    assert run_up.shape == (2, 2, 4)
    np.testing.assert_allclose(run_up[1, 0], fr.unbalance_response(p, 1256.6), rtol=1e-14)
