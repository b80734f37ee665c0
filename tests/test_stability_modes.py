"""stability/modes.py against textbook identities and independent implementations: the closed-loop
eigenvalues of model.frequency_response (a separate state matrix), the free decay of a mode (log-dec from
the ratio of successive peaks), the half-power bandwidth of a one-DOF mobility with the mode's
eigenvalue pair (AF = 1/(2ζ), exact for the mobility at any ζ), the definition of a crossing
(damped frequency = order × shaft speed) and the rotor axis' kinematics (model.rotor.axis_displacement)
with the ellipse's major radius found by brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from amb_validate.model.frequency_response import eigenvalues
from amb_validate.model.params import load_params
from amb_validate.model.rotor import axis_displacement
from amb_validate.stability import modes
from amb_validate.stability.modes import OSCILLATION_FLOOR, campbell, mode_shapes, order_crossings

RPM = np.array([3000.0, 9000.0, 15000.0])


def _pid(**amb):
    p = load_params(options={"amb_force_law": "pid"})
    return p.replace(**{f"amb__{k}": v for k, v in amb.items()}) if amb else p


def _oscillating_eigenvalues(p, rpm):
    lam = eigenvalues(p, rpm * 2 * math.pi / 60)
    lam = lam[lam.imag > OSCILLATION_FLOOR * np.abs(lam)]
    return lam[np.argsort(lam.imag, kind="stable")]


@pytest.mark.parametrize("kd", [0.0014, 0.0003])  # the paper's PID (ζ ≈ 0.6-0.8) and a lightly damped one (ζ ≈ 0.13)
def test_log_decrement_is_the_ratio_of_successive_peaks_of_the_free_decay(kd):
    """A mode's free motion is Re(e^{λt}); over one damped period T_d = 2π/Im λ it shrinks by e^{Re λ T_d},
    so δ = ln(x(t)/x(t + T_d)) = −2π Re λ / Im λ (= 2πζ/√(1 − ζ²)), λ from the separate state matrix.  The
    ratio is also measured on the sampled decay (successive maxima).  Fails with π for 2π and without the
    square root."""
    p = _pid(kd=kd)
    tab = campbell(p, RPM)
    for i, r in enumerate(RPM):
        lam = _oscillating_eigenvalues(p, r)
        expected = -2 * math.pi * lam.real / lam.imag
        np.testing.assert_allclose(tab["log_decrement"][i][:lam.size], expected, rtol=1e-9)
    # the first mode's decay, sampled: successive maxima of Re(e^{λt})
    lam = _oscillating_eigenvalues(p, RPM[0])[0]
    t = np.linspace(0.0, 3 * 2 * math.pi / lam.imag, 300001)
    x = np.exp(lam.real * t) * np.cos(lam.imag * t)
    peaks = np.flatnonzero((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:])) + 1
    measured = math.log(x[peaks[0]] / x[peaks[1]])
    assert tab["log_decrement"][0][0] == pytest.approx(measured, rel=1e-6)


def test_undamped_frequency_is_the_eigenvalue_modulus():
    """ω_n = |λ| (the undamped natural frequency of the pair λ = −ζω_n ± jω_d), from the separate state matrix."""
    p = _pid(kd=0.0003)
    tab = campbell(p, RPM)
    for i, r in enumerate(RPM):
        lam = _oscillating_eigenvalues(p, r)
        np.testing.assert_allclose(tab["undamped_hz"][i][:lam.size], np.abs(lam) / (2 * math.pi), rtol=1e-9)
        assert np.all(tab["undamped_hz"][i][:lam.size] > tab["damped_hz"][i][:lam.size] * (1 + 1e-3))


def _mobility_half_power_af(lam: complex) -> float:
    """Q = ω_n/(ω₂ − ω₁) of the one-DOF mobility jω/(ω_n² − ω² + 2jζω_nω) whose poles are λ, λ̄; its peak
    is at ω_n and its half-power points are found by root finding (no closed form used)."""
    wn, zeta = abs(lam), -lam.real / abs(lam)

    def excess(w):  # |Y(ω)|² − |Y(ω_n)|²/2
        y2 = w**2 / ((wn**2 - w**2) ** 2 + (2 * zeta * wn * w) ** 2)
        return y2 - 0.5 / (2 * zeta * wn) ** 2

    w1 = brentq(excess, 1e-9 * wn, wn, xtol=1e-13 * wn)
    w2 = brentq(excess, wn, 1e3 * wn, xtol=1e-13 * wn)
    return wn / (w2 - w1)


@pytest.mark.parametrize("kd", [0.0014, 0.0003])
def test_amplification_factor_is_the_half_power_bandwidth_of_the_mode(kd):
    """API 684's AF = N_c/(N₂ − N₁) from the half-power bandwidth: for the one-DOF mobility with the mode's
    eigenvalue pair at the crossing speed (separate state matrix) it is 1/(2ζ) at any ζ.  Fails with AF = 1/ζ."""
    p = _pid(kd=kd)
    crossings = order_crossings(p, campbell(p, np.linspace(500, 15000, 60)), orders=(1,))
    assert crossings
    for c in crossings:
        lam = _oscillating_eigenvalues(p, c["rpm"])[c["mode"]]
        assert c["amplification_factor"] == pytest.approx(_mobility_half_power_af(lam), rel=1e-6)


def test_a_crossing_is_where_the_damped_frequency_equals_the_order():
    """By definition a crossing of order n at N r/min has Im λ/2π = n N/60 (the damped frequency, read from
    the separate state matrix at that speed); its damping ratio is that eigenvalue's."""
    p = _pid(kd=0.0003)
    crossings = order_crossings(p, campbell(p, np.linspace(500, 15000, 60)), orders=(1, 2))
    assert {c["order"] for c in crossings} == {1, 2}
    for c in crossings:
        assert c["frequency_hz"] == pytest.approx(c["order"] * c["rpm"] / 60, rel=1e-7)
        lam = _oscillating_eigenvalues(p, c["rpm"])
        k = int(np.argmin(np.abs(lam.imag / (2 * math.pi) - c["frequency_hz"])))
        assert c["damping_ratio"] == pytest.approx(-lam[k].real / abs(lam[k]), rel=1e-6)


def test_mode_kinds_are_those_of_the_rigid_rotor():
    """The symmetric rigid rotor's modes at 12 000 r/min split into two translational (cylindrical) and
    two tilting (conical) pairs: the eigenvectors of the separate state matrix have x, y only or θx, θy
    only.  Fails when the tilt [rad] is compared with the translation [m] without the lever arm."""
    from amb_validate.model.frequency_response import state_matrix

    p = _pid()
    lam, vec = np.linalg.eig(state_matrix(p, 12000 * 2 * math.pi / 60))
    keep = lam.imag > OSCILLATION_FLOOR * np.abs(lam)
    expected = sorted("cylindrical" if np.abs(v[:2]).max() > np.abs(v[2:4]).max() else "conical"
                      for v in vec[:, keep].T)
    assert expected == ["conical", "conical", "cylindrical", "cylindrical"]
    got = sorted(campbell(p, [12000.0])["kind"][0])
    assert got == expected


def _hand_made_mode(monkeypatch, q):
    """mode_shapes on one hand-made mode of shape q = [x, y, θx, θy] (complex) at 100 Hz, ζ = 0.1."""
    lam = complex(-0.1 * 2 * math.pi * 100, 2 * math.pi * 100 * math.sqrt(1 - 0.01))
    q = np.asarray(q, dtype=complex)
    vec = np.concatenate([q, lam * q])[:, None]
    monkeypatch.setattr(modes, "_oscillating_modes", lambda loop: (np.array([lam]), vec))
    return mode_shapes(_pid(), 12000.0, n_points=41)


def _major_radius_brute_force(x, y, n=20000):
    """Largest distance from the axis of the ellipse (Re(x e^{jt}), Re(y e^{jt})), t sampled over a turn."""
    t = np.linspace(0, 2 * math.pi, n, endpoint=False)
    e = np.exp(1j * t)[:, None]
    return np.max(np.hypot((x[None, :] * e).real, (y[None, :] * e).real), axis=0)


@pytest.mark.parametrize("q", [
    [1.0, -1.0j, 40.0j, 40.0],          # translation and tilt together (the case a symmetric rotor never shows)
    [1.0, -0.3j, 0.0, 0.0],             # elliptic translation: forward and backward parts
    [0.2, 0.5 + 0.1j, -10.0, 25.0j],    # all four, elliptic
])
def test_mode_shape_is_the_whirl_radius_of_the_axis(monkeypatch, q):
    """The amplitude at z is the major radius of the ellipse the shaft axis traces there: x(z) = x + z θy,
    y(z) = y − z θx (model.rotor.axis_displacement, eq. 7's kinematics) and the radius found by sampling the
    ellipse over a turn, normalised to the largest.  On hand-made modes (the paper's symmetric rotor has no
    mode mixing translation and tilt, where the tilt's sign would show).  Fails with the tilt's sign
    flipped or with the forward circular part taken for the major radius."""
    (shape,) = _hand_made_mode(monkeypatch, q)
    z = shape["z"]
    xy = axis_displacement(np.asarray(q, dtype=complex), z)
    radius = _major_radius_brute_force(xy[0], xy[1])
    np.testing.assert_allclose(shape["amplitude"], radius / radius.max(), rtol=1e-6, atol=1e-7)
    assert shape["frequency_hz"] == pytest.approx(100 * math.sqrt(1 - 0.01))
    assert shape["damping_ratio"] == pytest.approx(0.1)


@pytest.mark.parametrize("tilt, kind", [(2.0, "cylindrical"), (40.0, "conical")])
def test_mode_kind_compares_how_far_each_part_moves_the_bearing_planes(tilt, kind):
    """A hand-made mode [1, −j, tilt·j, tilt] (µm, µrad per µm): its translation moves each bearing plane by
    |x| + |y| = 2, its tilt by L_a (|θx| + |θy|) (planes_from_centre(L_a) applied to the tilt alone); with
    L_a = 0.1 m the tilt of 2 rad/m moves them 0.4 (cylindrical), 40 rad/m moves them 8 (conical).  Fails
    when the tilt [rad] is compared with the translation [m] without the lever arm."""
    from amb_validate.model.rotor import planes_from_centre
    from amb_validate.stability.modes import mode_kind

    p = _pid()
    la = p.rotor.bearing_half_span
    q = np.array([1.0, -1.0j, tilt * 1j, tilt])
    t_a = planes_from_centre(la)
    moved_translation = np.abs(t_a @ np.array([q[0], q[1], 0, 0]))[:2].sum()
    moved_tilt = np.abs(t_a @ np.array([0, 0, q[2], q[3]]))[:2].sum()
    assert (moved_translation >= moved_tilt) == (kind == "cylindrical")
    assert mode_kind(p, q) == kind
