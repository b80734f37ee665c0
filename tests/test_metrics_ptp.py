"""Peak-to-peak metrics against closed forms (pure sinusoids, stepped amplitudes, ellipses, spikes)."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

import amb_validate.metrics as m
from amb_validate.errors import InputError
from amb_validate.metrics import peak_to_peak

try:
    from test_metrics_common import channels, make_dataset
except ImportError:  # tests/ made a package
    from tests.test_metrics_common import channels, make_dataset

FS = 20_000.0
F = 100.0  # 200 samples per revolution


def test_ptp_of_sinusoid_sampled_on_its_peaks_is_2A():
    """x = A cos(2 pi f t) with an integer number of samples per cycle hits +A and -A exactly, so
    S(p-p) = 2A to rounding (rtol 1e-12)."""
    n = 10_000
    t = np.arange(n) / FS
    ds = make_dataset(channels(n, left_x=3e-5 * np.cos(2 * np.pi * F * t) - 7e-5), FS)
    ptp = m.peak_to_peak(ds)
    np.testing.assert_allclose(ptp.sel(plane="left", axis="x"), 6e-5, rtol=1e-12)
    assert float(ptp.sel(plane="right", axis="y")) == 0.0
    assert ptp.attrs["units"] == "m" and ptp.dims == ("plane", "axis")


def test_ptp_window_selects_the_time_span():
    """Amplitude A1 before t = 0.25 s, A2 after: the window (0.3, 0.45) s reads 2 A2 exactly."""
    n = 10_000
    t = np.arange(n) / FS
    amp = np.where(t < 0.25, 1e-5, 4e-5)
    ds = make_dataset(channels(n, right_y=amp * np.cos(2 * np.pi * F * t)), FS)
    np.testing.assert_allclose(m.peak_to_peak(ds, window=(0.3, 0.45)).sel(plane="right", axis="y"), 8e-5, rtol=1e-12)
    np.testing.assert_allclose(m.peak_to_peak(ds).sel(plane="right", axis="y"), 8e-5, rtol=1e-12)
    np.testing.assert_allclose(m.peak_to_peak(ds, window=(0.0, 0.2)).sel(plane="right", axis="y"), 2e-5, rtol=1e-12)


def _stepped_amplitude(turn):
    """Amplitude of revolution ``turn`` (blocks make it unequal cycle to cycle)."""
    return 2e-5 * (1.0 + 0.5 * np.sin(2 * np.pi * turn / 7.0)) + 1e-6 * (turn % 3)


def test_per_revolution_ptp_stepped_amplitude_keyphasor_aligned():
    """Amplitude constant within each keyphasor revolution, a_r closed form: x = a_r cos(phi).

    200 samples per revolution put samples on phi = 0 and pi of every revolution, so each revolution's
    p-p is exactly 2 a_r, and mean/max/min/std/spread over revolutions are those of 2 a_r (rtol 1e-12).
    The keyphasor sits 37 samples after the record start: revolutions must start there (a
    misalignment would mix neighbouring amplitudes and fail the test)."""
    n_rev, per_rev = 40, 200
    phi0 = 2 * np.pi * 37 / per_rev
    n = (n_rev + 1) * per_rev
    k = np.arange(n)
    phi = 2 * np.pi * k / per_rev - phi0 + 2 * np.pi  # crosses 2 pi (the mark) at sample 37
    turn = (k - 37) // per_rev + 1  # integer arithmetic: the mark sample opens its revolution
    a = _stepped_amplitude(turn)
    ds = make_dataset(channels(n, left_x=a * np.cos(phi), right_y=0.5 * a * np.sin(phi + 0.3)), FS, rotor_angle=phi)
    out = m.peak_to_peak_per_revolution(ds)
    expected = 2 * _stepped_amplitude(np.arange(1, n_rev + 1))  # whole turns 1..n_rev
    assert out.attrs["n_revolutions"] == n_rev
    got = out["ptp"].sel(plane="left", axis="x").values
    np.testing.assert_allclose(got, expected, rtol=1e-12)
    for stat, value in [
        ("mean", expected.mean()), ("max", expected.max()), ("min", expected.min()),
        ("std", expected.std()), ("spread", np.ptp(expected)),
    ]:
        np.testing.assert_allclose(float(out[stat].sel(plane="left", axis="x")), value, rtol=1e-10)
    # revolutions start at the keyphasor mark: rotor_angle there is within one sample of 0 mod 2 pi
    starts = np.searchsorted(ds["time"].values, out["revolution_start"].values)
    from_mark = phi[starts] - 2 * np.pi * np.round(phi[starts] / (2 * np.pi))
    assert np.all((from_mark > -1e-9) & (from_mark < 2 * np.pi / per_rev))


def test_per_revolution_ptp_non_integer_samples_per_revolution():
    """Same stepped amplitude with 173.3 samples per revolution (reduceat path, unequal revolutions).

    The samples miss the peaks by at most half a sample, so each p-p lies in
    [2 a_r cos(pi / 173.3), 2 a_r] (cos(pi/N) is the worst-case sampled maximum of a cosine)."""
    per_rev = 173.3
    n = int(30 * per_rev)
    phi = 2 * np.pi * np.arange(n) / per_rev + 0.2
    a = _stepped_amplitude(np.floor(phi / (2 * np.pi)))
    ds = make_dataset(channels(n, left_y=a * np.cos(phi)), FS, rotor_angle=phi)
    out = m.peak_to_peak_per_revolution(ds)
    expected = 2 * _stepped_amplitude(np.arange(1, out.attrs["n_revolutions"] + 1))
    got = out["ptp"].sel(plane="left", axis="y").values
    assert out.attrs["n_revolutions"] == 29
    assert np.all(got <= expected * (1 + 1e-12))
    assert np.all(got >= expected * np.cos(np.pi / per_rev) * (1 - 1e-12))


def test_per_revolution_from_speed_only_counts_blocks_from_window_start():
    """Without rotor_angle: revolutions of fs/f samples from the window start; n_rev = floor(n f / fs)."""
    n = 5_050
    t = np.arange(n) / FS
    ds = make_dataset(channels(n, left_x=1e-5 * np.cos(2 * np.pi * F * t)), FS, speed_hz=F)
    out = m.peak_to_peak_per_revolution(ds)
    assert out.attrs["n_revolutions"] == 25
    np.testing.assert_allclose(out["ptp"].sel(plane="left", axis="x"), 2e-5, rtol=1e-12)


def test_robust_ptp_ignores_injected_spikes():
    """Sinusoid A cos(phi) (uniform phase over whole cycles) plus 20 spikes of +-10 A in 200 000 samples.

    Plain p-p reads 20 A.  With q = 1e-3 each tail drops 100 samples >= 20 spikes, so the robust p-p is
    the sinusoid's own quantile range: 2 A cos(pi p) for a tail probability p between
    (100 - 20) / n and 100 / n, i.e. within [2 A cos(pi q / 2), 2 A] (arcsine-law quantiles)."""
    rng = np.random.default_rng(7)
    n, amp, q = 200_000, 1e-5, 1e-3
    x = amp * np.cos(2 * np.pi * np.arange(n) / 200.0)
    idx = rng.choice(n, 40, replace=False)
    x[idx[:20]] = 10 * amp
    x[idx[20:]] = -10 * amp
    ds = make_dataset(channels(n, left_x=x), FS)
    assert float(m.peak_to_peak(ds).sel(plane="left", axis="x")) == pytest.approx(20 * amp, rel=1e-12)
    robust = float(m.peak_to_peak_robust(ds, outlier_fraction=q).sel(plane="left", axis="x"))
    assert 2 * amp * np.cos(np.pi * q / 2) * (1 - 1e-12) <= robust <= 2 * amp * (1 + 1e-12)
    # q = 0 is the plain peak-to-peak
    assert float(m.peak_to_peak_robust(ds, outlier_fraction=0).sel(plane="left", axis="x")) == pytest.approx(20 * amp)


@pytest.mark.parametrize("q", [-0.1, 0.5, 2.0])
def test_robust_fraction_out_of_range_rejected(q):
    with pytest.raises(InputError, match="outlier_fraction"):
        m.peak_to_peak_robust(make_dataset(np.zeros((100, 2, 2)), FS), outlier_fraction=q)


def _ellipse(n, per_rev, a, b, tilt, centre, forward=True):
    """Orbit z = centre + e^{j tilt} (a cos psi +- j b sin psi), psi = 2 pi k / per_rev (hits psi = 0)."""
    psi = 2 * np.pi * np.arange(n) / per_rev
    z = centre + np.exp(1j * tilt) * (a * np.cos(psi) + (1 if forward else -1) * 1j * b * np.sin(psi))
    return z


def test_smax_of_ellipse_is_semi_major_axis():
    """Ellipse about its centre, whole revolutions, a sample on the major-axis vertex: the mean position
    is the centre, S_max = a, S(p-p)max = 2a, and the orbit diameter (largest p-p over all directions) is
    also 2a (rtol 1e-12)."""
    n, per_rev = 20 * 200, 200
    z_left = _ellipse(n, per_rev, 3e-5, 1e-5, 0.4, -2e-5 - 1e-5j)
    z_right = _ellipse(n, per_rev, 2e-5, 2e-5, 0.0, 0.0)  # circle
    disp = channels(n, left_x=z_left.real, left_y=z_left.imag, right_x=z_right.real, right_y=z_right.imag)
    out = m.smax(make_dataset(disp, FS))
    np.testing.assert_allclose(out["smax"].values, [3e-5, 2e-5], rtol=1e-12)
    np.testing.assert_allclose(out["s_pp_max"].values, [6e-5, 4e-5], rtol=1e-12)
    np.testing.assert_allclose(out["s_pp_max_diameter"].values, [6e-5, 4e-5], rtol=1e-12)


def test_smax_measured_from_mean_position_not_origin():
    """An offset orbit (sag) must not change S_max: the orbit about (-50, 30) um equals the one at 0."""
    n = 4000
    z = _ellipse(n, 200, 3e-5, 1e-5, -1.0, 0.0)
    base = channels(n, left_x=z.real, left_y=z.imag)
    moved = channels(n, left_x=z.real - 5e-5, left_y=z.imag + 3e-5)
    a = m.smax(make_dataset(base, FS))["smax"].sel(plane="left")
    b = m.smax(make_dataset(moved, FS))["smax"].sel(plane="left")
    np.testing.assert_allclose(b, a, rtol=1e-9)
    np.testing.assert_allclose(a, 3e-5, rtol=1e-12)


def test_orbit_diameter_bounds_and_brute_force():
    """Two implementations agreeing: the hull-based diameter equals the brute-force max pairwise distance
    of a random point cloud; and diameter <= 2 S_max always (triangle inequality through the mean)."""
    rng = np.random.default_rng(11)
    n = 600
    pts = rng.normal(size=(n, 2)) * [3e-5, 1e-5]
    disp = channels(n, left_x=pts[:, 0], left_y=pts[:, 1])
    out = m.smax(make_dataset(disp, FS))
    d = pts[:, None, :] - pts[None, :, :]
    brute = np.sqrt((d**2).sum(-1)).max()
    np.testing.assert_allclose(float(out["s_pp_max_diameter"].sel(plane="left")), brute, rtol=1e-12)
    assert float(out["s_pp_max_diameter"].sel(plane="left")) <= float(out["s_pp_max"].sel(plane="left"))


def test_smax_robust_on_circle_with_spikes():
    """Circle of radius r plus 30 radial spikes of 5 r in 100 000 samples: every non-spike sample is at
    distance r from the centre, so the (1 - q) quantile with q = 1e-3 (100 samples > 30 spikes) is r up to
    the shift of the mean by the spikes (< 30 * 5 r / n = 1.5e-3 r)."""
    rng = np.random.default_rng(3)
    n, r = 100_000, 2e-5
    z = _ellipse(n, 200, r, r, 0.0, 0.0)
    idx = rng.choice(n, 30, replace=False)
    z[idx] *= 5.0
    disp = channels(n, right_x=z.real, right_y=z.imag)
    ds = make_dataset(disp, FS)
    assert float(m.smax(ds, diameter=False)["smax"].sel(plane="right")) > 4 * r
    robust = float(m.smax_robust(ds, outlier_fraction=1e-3).sel(plane="right"))
    assert robust == pytest.approx(r, rel=1.5e-3)


def test_orbit_diameter_with_many_hull_vertices():
    """Two implementations agreeing on a hull of hundreds of vertices (rotating calipers vs brute force):
    points on a tilted ellipse with tiny radial noise, plus the pre-filter of far points.  Both are
    exact, so rtol 1e-12."""
    rng = np.random.default_rng(17)
    n = 2000
    psi = rng.uniform(0, 2 * np.pi, n)
    rad = 1 + 1e-4 * rng.standard_normal(n)
    z = np.exp(0.7j) * rad * (3e-5 * np.cos(psi) + 1j * 2.5e-5 * np.sin(psi))
    disp = channels(n, right_x=z.real, right_y=z.imag)
    got = float(m.smax(make_dataset(disp, FS))["s_pp_max_diameter"].sel(plane="right"))
    pts = np.column_stack([z.real, z.imag])
    d = pts[:, None, :] - pts[None, :, :]
    assert got == pytest.approx(np.sqrt((d**2).sum(-1)).max(), rel=1e-12)


@pytest.mark.parametrize("per_rev", [200.0, 173.3])
def test_per_revolution_robust_ptp_with_spikes(per_rev):
    """Stepped amplitude a_r per revolution plus one spike of 20 a_r in every third revolution.

    Two implementations agreeing: each revolution's value equals numpy.quantile over that revolution's
    samples (located independently from rotor_angle), both for equal revolutions (reshape path, 200
    samples) and unequal ones (padded-sort path, 173.3), to rtol 1e-12.  Closed form: with q = 0.02 the
    spike is dropped, so the value lies within [2 a_r cos(pi q) - 2 a_r (1 - cos(pi / N)), 2 a_r]: the
    arcsine-law quantile range of the cosine (cos(pi q) rather than cos(pi q / 2): the spike shifts
    the upper quantile by one sample, < q / 2 in probability), less its sampling error."""
    n = int(31 * per_rev)
    phi = 2 * np.pi * np.arange(n) / per_rev + 0.3
    turn = np.floor(phi / (2 * np.pi) + 1e-9).astype(int)
    a = _stepped_amplitude(turn)
    x = a * np.cos(phi)
    first = np.searchsorted(turn, np.arange(turn.max() + 1))
    spikes = first[::3] + 5
    x[spikes] += 20 * a[spikes]
    ds = make_dataset(channels(n, left_x=x), FS, rotor_angle=phi)
    q = 0.02
    out = m.peak_to_peak_per_revolution_robust(ds, outlier_fraction=q)
    got = out["ptp"].sel(plane="left", axis="x").values
    rev = m.revolutions(ds)
    ref = [np.quantile(x[i0:i1], 1 - q / 2) - np.quantile(x[i0:i1], q / 2)
           for i0, i1 in zip(rev["start_index"].values, rev["stop_index"].values)]
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    amp = 2 * _stepped_amplitude(np.arange(1, got.size + 1))
    assert np.all(got <= amp * (1 + 1e-12))
    assert np.all(got >= amp * (np.cos(np.pi * q) - (1 - np.cos(np.pi / per_rev))))
    plain = m.peak_to_peak_per_revolution(ds)["ptp"].sel(plane="left", axis="x").values
    assert plain.max() > 5 * amp.max()  # the spikes do dominate the plain per-revolution p-p


def test_nan_message_says_where_and_what_to_do():
    t = np.arange(1000) / 1e4
    d = np.zeros((t.size, 2, 2))
    d[500:503, 0, 0] = np.nan
    ds = xr.Dataset({"displacement": (("time", "plane", "axis"), d, {"units": "m"})},
                    coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                    attrs={"sample_rate": 1e4})
    with pytest.raises(InputError, match=r"between t = 0\.05 s and 0\.0502 s.*--window"):
        peak_to_peak(ds)
