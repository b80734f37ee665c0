"""Orbit metrics against closed forms: ellipses of known axes, tilt and whirl; 1X phase convention;
mean position (sag); per-revolution orbits with a stepped amplitude."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import amb_validate.metrics as m

try:
    from test_metrics_common import channels, make_dataset
except ImportError:  # tests/ made a package
    from tests.test_metrics_common import channels, make_dataset

FS = 10_000.0


def ellipse_orbit(phi, a, b, tilt, centre=0.0, forward=True, psi0=0.0):
    """z = centre + e^{j tilt} (a cos(phi - psi0) +- j b sin(phi - psi0)); "+" turns +x -> +y (forward)."""
    psi = phi - psi0
    return centre + np.exp(1j * tilt) * (a * np.cos(psi) + (1j if forward else -1j) * b * np.sin(psi))


def _orbit_dataset(z_left, z_right, phi, **kw):
    disp = channels(phi.size, left_x=z_left.real, left_y=z_left.imag, right_x=z_right.real, right_y=z_right.imag)
    return make_dataset(disp, FS, rotor_angle=phi, **kw)


@pytest.mark.parametrize(
    "tilt, forward",
    [(0.3, True), (-1.2, True), (1.5, False), (-0.01, False), (np.pi / 2, True), (2.5, True)],
)
def test_ellipse_axes_tilt_and_whirl(tilt, forward):
    """Ellipse a = 40 um, b = 15 um, given tilt and sense, 123.4 samples per revolution (non-integer,
    so this checks a least-squares fit, not plain demodulation, which would leak ~1e-3).  The fit of a
    pure 1X signal is exact: rtol 1e-9 on axes, 1e-9 rad on tilt (folded into (-pi/2, pi/2])."""
    per_rev = 123.4
    phi = 2 * np.pi * np.arange(int(25 * per_rev)) / per_rev + 0.7
    z = ellipse_orbit(phi, 4e-5, 1.5e-5, tilt, centre=-3e-5 - 2e-5j, forward=forward, psi0=0.4)
    out = m.ellipse_1x(_orbit_dataset(z, 0.5 * z.conj(), phi))  # right plane: mirror image, opposite whirl
    left, right = out.sel(plane="left"), out.sel(plane="right")
    np.testing.assert_allclose(float(left["semi_major"]), 4e-5, rtol=1e-9)
    np.testing.assert_allclose(float(left["semi_minor"]), 1.5e-5, rtol=1e-9)
    expected_tilt = (tilt + np.pi / 2) % np.pi - np.pi / 2
    expected_tilt = expected_tilt + np.pi if expected_tilt <= -np.pi / 2 + 1e-12 else expected_tilt
    assert float(left["tilt"]) == pytest.approx(expected_tilt, abs=1e-9)
    assert str(left["whirl"].values) == ("forward" if forward else "backward")
    assert str(right["whirl"].values) == ("backward" if forward else "forward")
    np.testing.assert_allclose(float(right["semi_major"]), 2e-5, rtol=1e-9)
    # forward/backward radii are the full-spectrum lines: a = |F| + |B|, b = ||F| - |B||
    big, small = (left["forward_radius"], left["backward_radius"]) if forward else (left["backward_radius"], left["forward_radius"])
    np.testing.assert_allclose([float(big), float(small)], [2.75e-5, 1.25e-5], rtol=1e-9)
    np.testing.assert_allclose(left["mean_position"].values, [-3e-5, -2e-5], rtol=1e-9)
    assert out.attrs["phase_reference"] == "keyphasor"


def test_straight_line_orbit_is_neither_forward_nor_backward():
    """x = y = A cos(phi): a line at 45 deg, semi-minor 0, whirl "line"."""
    phi = 2 * np.pi * np.arange(4000) / 200.0
    z = 1e-5 * np.cos(phi) * (1 + 1j)
    out = m.ellipse_1x(_orbit_dataset(z, z, phi)).sel(plane="left")
    assert str(out["whirl"].values) == "line"
    assert float(out["semi_minor"]) < 1e-9 * float(out["semi_major"])
    assert float(out["tilt"]) == pytest.approx(np.pi / 4, abs=1e-9)
    assert float(out["semi_major"]) == pytest.approx(np.sqrt(2) * 1e-5, rel=1e-9)


@pytest.mark.parametrize("theta", [0.0, 0.8, -2.0, np.pi])
def test_1x_phase_convention_is_lag_after_keyphasor(theta):
    """x = A cos(phi - theta): amplitude A and phase theta (a lag: the peak comes theta after the mark),
    whatever the angle at the record start (rotor_angle offset 5.3 rad).  Exact fit: 1e-9."""
    per_rev = 200.0
    phi = 2 * np.pi * np.arange(4000) / per_rev + 5.3
    x = 2e-5 * np.cos(phi - theta)
    z = x + 1j * 1e-5 * np.sin(phi)
    out = m.ellipse_1x(_orbit_dataset(z, z, phi))
    assert float(out["amplitude_1x"].sel(plane="left", axis="x")) == pytest.approx(2e-5, rel=1e-9)
    expected = theta % (2 * np.pi)  # the package's convention: lags in [0, 2π) (metrics/phase.py)
    got = float(out["phase_1x"].sel(plane="left", axis="x"))
    assert np.angle(np.exp(1j * (got - expected))) == pytest.approx(0.0, abs=1e-9)
    assert 0.0 <= got < 2 * np.pi
    # y = B sin(phi) = B cos(phi - pi/2): phase +pi/2
    assert float(out["phase_1x"].sel(plane="left", axis="y")) == pytest.approx(np.pi / 2, abs=1e-9)


def test_speed_only_phase_is_relative_to_window_start():
    """Without rotor_angle, phi = 2 pi f (t - t_start): x = A cos(2 pi f t - theta) read over a window
    starting at t0 gives phase theta - 2 pi f t0 (mod 2 pi), with the same ellipse shape."""
    f, theta, n = 50.0, 0.9, 6000
    t = np.arange(n) / FS
    z = 1e-5 * np.cos(2 * np.pi * f * t - theta) + 0.5j * 1e-5 * np.sin(2 * np.pi * f * t - theta)
    disp = channels(n, left_x=z.real, left_y=z.imag)
    ds = make_dataset(disp, FS, speed_hz=f)
    t0 = 0.1234
    out = m.ellipse_1x(ds, window=(t0, 0.5))
    i0 = np.searchsorted(t, t0)
    expected = theta - 2 * np.pi * f * t[i0]
    got = float(out["phase_1x"].sel(plane="left", axis="x"))
    assert np.angle(np.exp(1j * (got - expected))) == pytest.approx(0.0, abs=1e-9)
    assert float(out["semi_minor"].sel(plane="left")) == pytest.approx(0.5e-5, rel=1e-9)
    assert out.attrs["phase_reference"].startswith("window start")


def test_mean_position_is_sag_over_whole_revolutions():
    """Sag (-40, -25) um plus 1X and 2X: over whole revolutions with 200 samples each the harmonics sum
    to zero exactly, so the mean is the sag (atol 1e-18 m = rounding of 1e-5 m terms)."""
    phi = 2 * np.pi * np.arange(8000) / 200.0
    x = -4e-5 + 1e-5 * np.cos(phi - 0.3) + 3e-6 * np.cos(2 * phi)
    y = -2.5e-5 + 1e-5 * np.sin(phi)
    ds = make_dataset(channels(phi.size, right_x=x, right_y=y), FS, rotor_angle=phi)
    np.testing.assert_allclose(m.mean_position(ds).sel(plane="right").values, [-4e-5, -2.5e-5], rtol=0, atol=1e-18)
    b = m.orbit_bounds(ds).sel(plane="right", axis="y")
    np.testing.assert_allclose([float(b["min"]), float(b["max"])], [-3.5e-5, -1.5e-5], rtol=1e-12)


def test_orbit_1x_removes_other_orders_exactly():
    """1X + 3X + offset: the 1X-filtered orbit is offset + 1X part exactly (3X is orthogonal to the 1X
    basis over whole revolutions sampled uniformly in angle): atol 1e-17 m."""
    phi = 2 * np.pi * np.arange(4000) / 200.0
    one = 1e-5 * np.cos(phi - 0.2)
    x = 2e-6 + one + 4e-6 * np.cos(3 * phi + 1.0)
    ds = make_dataset(channels(phi.size, left_x=x), FS, rotor_angle=phi)
    filt = m.orbit_1x(ds).sel(plane="left", axis="x").values
    np.testing.assert_allclose(filt, 2e-6 + one, rtol=0, atol=1e-17)


def test_orbit_per_revolution_stepped_amplitude_and_whirl_reversal():
    """Circle of radius r_k per revolution k (keyphasor-aligned, 200 samples per revolution), turning
    forward for revolutions < 6 and backward after: each revolution's own fit gives r_k exactly
    (semi-major = semi-minor = amplitude_1x = r_k, S_max = r_k, p-p = 2 r_k) and the whirl flips at 6."""
    per_rev, n_rev = 200, 12
    k = np.arange(n_rev * per_rev)
    turn = k // per_rev
    phi = 2 * np.pi * k / per_rev
    r = 1e-5 * (1 + 0.1 * turn)
    z = r * np.exp(1j * np.where(turn < 6, phi, -phi)) + (-1e-5 + 2e-6j)
    ds = _orbit_dataset(z, z, phi)
    out = m.orbit_per_revolution(ds)
    assert out.attrs["n_revolutions"] == n_rev  # mark at sample 0 opens revolution 0, last one ends at n
    expected = 1e-5 * (1 + 0.1 * np.arange(n_rev))
    left = out.sel(plane="left")
    for name in ("semi_major", "semi_minor", "smax"):
        np.testing.assert_allclose(left[name].values, expected, rtol=1e-9)
    np.testing.assert_allclose(left["amplitude_1x"].sel(axis="x").values, expected, rtol=1e-9)
    np.testing.assert_allclose(left["ptp"].sel(axis="x").values, 2 * expected, rtol=1e-12)
    np.testing.assert_allclose(left["mean_position"].values, np.tile([-1e-5, 2e-6], (n_rev, 1)), rtol=0, atol=1e-18)
    assert list(left["whirl"].values) == ["forward"] * 6 + ["backward"] * 6
    assert out["semi_major"].dims == ("revolution", "plane")


def test_orbit_per_revolution_matches_whole_record_fit_for_steady_orbit():
    """Two implementations agreeing: for a steady ellipse plus white noise, the mean over revolutions of
    the per-revolution 3-parameter fits equals the whole-record fit to within the noise: each estimate's
    error is ~ sigma sqrt(2/N) (N = 20 000 samples in all), and |.| of a noisy per-revolution phasor is
    biased up by ~ var / (2 |F|) with var = sigma^2 / 200 per revolution: < 1e-9 m here."""
    rng = np.random.default_rng(5)
    per_rev, n_rev, sigma = 200, 100, 1e-6
    phi = 2 * np.pi * np.arange(per_rev * n_rev) / per_rev + 0.1
    z = ellipse_orbit(phi, 3e-5, 1e-5, 0.6) + sigma * (rng.normal(size=phi.size) + 1j * rng.normal(size=phi.size))
    ds = _orbit_dataset(z, z, phi)
    whole = m.ellipse_1x(ds)["semi_major"].sel(plane="left")
    per = m.orbit_per_revolution(ds)["semi_major"].sel(plane="left").mean()
    tol = 5 * sigma * np.sqrt(2.0 / phi.size)
    assert abs(float(whole) - 3e-5) < tol
    bias = sigma**2 / per_rev / (2 * 1e-5)  # smallest circular component |B| = (a - b) / 2 = 1e-5
    assert abs(float(per) - float(whole)) < 2 * tol + bias


@settings(max_examples=40, deadline=None)
@given(
    a=st.floats(1e-6, 1e-4),
    ratio=st.floats(0.0, 0.95),
    tilt=st.floats(-np.pi / 2 + 1e-3, np.pi / 2),
    forward=st.booleans(),
    per_rev=st.floats(16.0, 300.0),
    psi0=st.floats(-np.pi, np.pi),
)
def test_ellipse_recovered_for_any_shape_property(a, ratio, tilt, forward, per_rev, psi0):
    """Property: any pure-1X ellipse (any axes ratio < 0.95, tilt, sense, start phase, 16-300 samples
    per revolution, 8 revolutions) is recovered exactly by the least-squares fit (rtol 1e-7 on the axes;
    tilt to 1e-6 rad, or modulo pi where it is near +-pi/2), and the forward/backward radii rebuild it."""
    b = ratio * a
    phi = 2 * np.pi * np.arange(int(8 * per_rev) + 1) / per_rev
    z = ellipse_orbit(phi, a, b, tilt, forward=forward, psi0=psi0)
    out = m.ellipse_1x(_orbit_dataset(z, z, phi)).sel(plane="left")
    assert float(out["semi_major"]) == pytest.approx(a, rel=1e-7)
    assert float(out["semi_minor"]) == pytest.approx(b, rel=1e-7, abs=1e-7 * a)
    assert abs(np.sin(float(out["tilt"]) - tilt)) < 1e-6 / max(1.0 - ratio, 1e-3)
    if b > 1e-6 * a:
        assert str(out["whirl"].values) == ("forward" if forward else "backward")
    rf, rb = float(out["forward_radius"]), float(out["backward_radius"])
    assert rf + rb == pytest.approx(a, rel=1e-7)
