"""Rotor equations 7–20: kinematics, virtual work, gyroscopics from angular momentum, external force."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amb_validate.model import rotor as rt
from amb_validate.model.params import load_params

SPANS = [0.06, 0.1, 0.115, 0.135]


@pytest.mark.parametrize("half_span", SPANS)
def test_d_and_its_inverse(half_span):
    np.testing.assert_allclose(rt.centre_from_planes(half_span) @ rt.planes_from_centre(half_span), np.eye(4), atol=1e-14)
    np.testing.assert_allclose(rt.planes_from_centre(half_span) @ rt.centre_from_planes(half_span), np.eye(4), atol=1e-14)


@pytest.mark.parametrize("half_span", SPANS)
def test_force_matrix_is_transpose_of_plane_kinematics(half_span):
    # virtual work: plane forces F do the power F·(T q̇) = (Tᵀ F)·q̇, so the generalised force is Tᵀ F
    np.testing.assert_array_equal(rt.force_matrix(half_span), rt.planes_from_centre(half_span).T)
    rng = np.random.default_rng(1)
    f, qdot = rng.normal(size=4), rng.normal(size=4)
    assert f @ (rt.planes_from_centre(half_span) @ qdot) == pytest.approx((rt.force_matrix(half_span) @ f) @ qdot)


def test_force_matrix_moments_are_r_cross_f():
    # a force (F_x, F_y) at (0, 0, z) has the moment r × F about the centre of mass
    L = 0.1
    rng = np.random.default_rng(2)
    f = rng.normal(size=4)
    generalised = rt.force_matrix(L) @ f
    moment = np.cross([0, 0, -L], [f[0], f[1], 0]) + np.cross([0, 0, L], [f[2], f[3], 0])
    np.testing.assert_allclose(generalised, [f[0] + f[2], f[1] + f[3], moment[0], moment[1]], atol=1e-15)


def test_paper_matrices_as_printed():
    L = 0.1
    np.testing.assert_array_equal(rt.force_matrix(L), [[1, 0, 1, 0], [0, 1, 0, 1], [0, L, 0, -L], [-L, 0, L, 0]])  # eq. 11
    d = np.array([[L, 0, L, 0], [0, L, 0, L], [0, 1, 0, -1], [-1, 0, 1, 0]]) / (2 * L)  # eq. 17
    np.testing.assert_allclose(rt.centre_from_planes(L), d, rtol=1e-15)


def test_rigid_body_kinematics():
    rng = np.random.default_rng(3)
    q = rng.normal(size=4) * [1e-5, 1e-5, 1e-4, 1e-4]
    for L in SPANS:
        x1, y1 = q[0] - L * q[3], q[1] + L * q[2]  # x(z) = x_o + z θy, y(z) = y_o − z θx at z = −L
        x2, y2 = q[0] + L * q[3], q[1] - L * q[2]
        np.testing.assert_allclose(rt.planes_from_centre(L) @ q, [x1, y1, x2, y2], rtol=1e-14)
        x, y = rt.axis_displacement(q, np.array([-L, L]))
        np.testing.assert_allclose([x[0], y[0], x[1], y[1]], [x1, y1, x2, y2], rtol=1e-14)
    # eq. 18: X_s = D2⁻¹ D1 X_c maps the sensor planes to the block planes along the same straight axis
    xc = rt.planes_from_centre(0.115) @ q
    xs = np.linalg.inv(rt.centre_from_planes(0.135)) @ rt.centre_from_planes(0.115) @ xc
    np.testing.assert_allclose(xs, rt.planes_from_centre(0.135) @ q, rtol=1e-12)


def test_gyroscopic_matrix_from_angular_momentum():
    # H = J_z ω a + J (θ̇x, θ̇y, 0), a = unit axis direction; dH/dt = applied moment.  The axis direction
    # follows from the kinematics (x(z), y(z)): a ≈ (θy, −θx, 1).  Check J θ̈ + G q̇ against dH/dt.
    rotor = load_params().rotor
    omega = 1256.6
    t = np.linspace(0, 0.01, 20001)
    theta_x = 1e-4 * np.sin(300 * t) + 2e-5 * t
    theta_y = -3e-5 * np.cos(170 * t)
    q_at = lambda k: np.array([0.0, 0.0, theta_x[k], theta_y[k]])  # noqa: E731
    axis = np.array([rt.axis_displacement(q_at(k), 1.0) for k in range(t.size)])  # (x(1), y(1)) − centre
    hx = rotor.polar_moment * omega * axis[:, 0] + rotor.transverse_moment * np.gradient(theta_x, t)
    hy = rotor.polar_moment * omega * axis[:, 1] + rotor.transverse_moment * np.gradient(theta_y, t)
    k = slice(100, -100)
    qdot = np.array([np.zeros(t.size), np.zeros(t.size), np.gradient(theta_x, t), np.gradient(theta_y, t)])
    qddot = np.gradient(qdot, t, axis=1)
    lhs = rt.mass_matrix(rotor) @ qddot + rt.gyroscopic_matrix(rotor, omega) @ qdot
    # the moment about x is M_x and about y is M_y: rows 3, 4 of the generalised force
    np.testing.assert_allclose(lhs[2, k], np.gradient(hx, t)[k], rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose(lhs[3, k], np.gradient(hy, t)[k], rtol=1e-5, atol=1e-12)


def test_mass_and_gyroscopic_matrices():
    rotor = load_params().rotor
    np.testing.assert_array_equal(rt.mass_matrix(rotor), np.diag([2.14, 2.14, 1.612e-2, 1.612e-2]))
    g = rt.gyroscopic_matrix(rotor, 100.0)
    np.testing.assert_allclose(g, -g.T)  # gyroscopic forces do no work
    assert g[2, 3] == pytest.approx(100.0 * 3.8e-4)


def test_external_force_directions():
    rotor = load_params().rotor
    omega = 1256.6
    unb = rotor.mass * rotor.unbalance_eccentricity * omega**2
    g = rt.gravity_force(rotor)
    # gravity: magnitude m·sqrt(2)·6.93 ≈ m·9.80, down-and-left at 45° (towards −x and −y)
    assert np.hypot(g[0], g[1]) == pytest.approx(2.14 * 6.93 * math.sqrt(2))
    assert g[0] < 0 and g[1] < 0 and g[0] == g[1]
    # the unbalance points along the shaft angle φ = ωt: +x at t = 0, +y a quarter turn later
    t = np.array([0.0, 0.25, 0.5]) * 2 * math.pi / omega
    f = rt.external_force(rotor, omega, t) - g[:, None]
    np.testing.assert_allclose(f[:2].T, [[unb, 0], [0, unb], [-unb, 0]], atol=1e-9 * unb)
    np.testing.assert_array_equal(f[2:], 0.0)
    assert rt.external_force(rotor, omega, 0.0).shape == (4,)


def test_initial_coordinates_from_sensor_displacements():
    p = load_params()
    init = (10e-6, -5e-6, 2e-6, 1e-6)
    rotor = p.replace(rotor__initial_displacement=init).rotor
    q0 = rt.initial_coordinates(rotor)
    np.testing.assert_allclose(rt.planes_from_centre(rotor.sensor_half_span) @ q0, init, rtol=1e-12)


def test_sensing_plane_option():
    p = load_params()
    assert rt.sensing_half_span(p) == p.rotor.sensor_half_span
    assert rt.sensing_half_span(p.replace(options__amb_sensing="bearing")) == p.rotor.bearing_half_span
