"""Spectral metrics against closed forms: sinusoid amplitudes (on and off the bin grid), window
constants, white-noise PSD levels with statistical tolerances, order phases, full-spectrum whirl
lines, band RMS with the order lines removed."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

import amb_validate.metrics as m
from amb_validate.errors import InputError

try:
    from test_metrics_common import channels, make_dataset
except ImportError:  # tests/ made a package
    from tests.test_metrics_common import channels, make_dataset

FS = 8192.0


def _dtft_gain(taper, n, delta):
    """|sum_n w[n] e^{-j 2 pi delta n / N}| / sum(w): the taper's response delta bins off a line,
    computed by direct summation (independent of the FFT scaling under test)."""
    w = scipy.signal.get_window(taper, n)
    k = np.arange(n)
    return abs(np.sum(w * np.exp(-2j * np.pi * delta * k / n))) / w.sum()


@pytest.mark.parametrize("taper", ["hann", "boxcar", "flattop", "blackmanharris"])
def test_sinusoid_at_bin_centre_reads_its_amplitude(taper):
    """A cos(2 pi f t + p) with f on bin 200 of N = 8192 reads A at f with any taper (coherent-gain
    correction), to 1e-6 relative (leakage of the negative-frequency image, 400 bins away, is below)."""
    n = 8192
    t = np.arange(n) / FS
    f = 200 * FS / n
    x = 3e-5 * np.cos(2 * np.pi * f * t + 0.7) + 5e-5  # offset removed by detrend
    spec = m.amplitude_spectrum(make_dataset(channels(n, right_x=x), FS), taper=taper)
    line = spec.sel(plane="right", axis="x")
    assert float(line.sel(frequency=f)) == pytest.approx(3e-5, rel=1e-6)
    assert float(line.isel(frequency=0)) < 1e-6 * 3e-5  # mean subtracted
    assert spec.attrs["taper"] == taper and spec.dims == ("frequency", "plane", "axis")


def test_dc_bin_not_doubled():
    """Without detrending, a constant c reads c in the 0 Hz bin (boxcar: exact; rtol 1e-12)."""
    n = 1024
    spec = m.amplitude_spectrum(make_dataset(np.full((n, 2, 2), -4e-5), FS), taper="boxcar", detrend=False)
    assert float(spec.isel(frequency=0).sel(plane="left", axis="y")) == pytest.approx(4e-5, rel=1e-12)


@pytest.mark.parametrize("taper, worst_gain", [("hann", 0.8488), ("flattop", 0.9988)])
@pytest.mark.parametrize("delta", [0.13, 0.37, 0.5])
def test_leakage_off_bin_matches_taper_response(taper, delta, worst_gain):
    """Non-integer number of cycles (line delta bins off the grid): the nearest bin reads
    A |W(delta)| / W(0) (taper response by direct summation) to 1e-5 relative (the image at -f is 2 x 300
    bins away, its leakage < 1e-6), and never less than the taper's worst-case scalloping gain
    (Hann: 2/pi / (3/4) = 0.8488 at delta = 1/2; scipy flat-top: 0.99887)."""
    n = 4096
    t = np.arange(n) / FS
    f = (300 + delta) * FS / n
    x = 2e-5 * np.cos(2 * np.pi * f * t - 1.1)
    spec = m.amplitude_spectrum(make_dataset(channels(n, left_x=x), FS), taper=taper).sel(plane="left", axis="x")
    nearest = float(spec.isel(frequency=300 + int(round(delta + 1e-9))))
    other = float(spec.isel(frequency=300 + (0 if round(delta + 1e-9) else 1)))
    expected = 2e-5 * _dtft_gain(taper, n, min(delta, 1 - delta) if delta != 0.5 else 0.5)
    assert max(nearest, other) == pytest.approx(expected, rel=1e-5)
    assert max(nearest, other) >= worst_gain * 2e-5


def test_taper_constants_closed_form():
    """Periodic Hann: sum w = N/2, sum w^2 = 3N/8, so coherent gain 1/2 and ENBW 1.5 bins; boxcar 1, 1."""
    hann = m.taper_properties("hann", 1000, 1000.0)
    assert hann["coherent_gain"] == pytest.approx(0.5, rel=1e-12)
    assert hann["enbw_bins"] == pytest.approx(1.5, rel=1e-12)
    assert hann["enbw_hz"] == pytest.approx(1.5, rel=1e-12)  # 1 Hz bins
    box = m.taper_properties("boxcar", 64, 128.0)
    assert (box["coherent_gain"], box["enbw_bins"], box["enbw_hz"]) == pytest.approx((1.0, 1.0, 2.0))


def test_unknown_taper_is_an_input_error():
    with pytest.raises(InputError, match="taper"):
        m.amplitude_spectrum(make_dataset(np.zeros((64, 2, 2)), FS), taper="no-such-window")


def test_white_noise_psd_level_and_scatter():
    """Gaussian white noise of std sigma: one-sided PSD = 2 sigma^2 / fs.

    Level: the mean over bins is a weighted sample variance; with Hann segments at 50 % overlap the
    weights (sin^4 + cos^4 profile) leave n_eff = 0.947 n samples, so its relative std is
    sqrt(2 / n_eff) = 0.145 % for n = 2^20; we allow 5 of those.
    Scatter: each bin averages K = 1023 segments, relative std sqrt((1 + 2 rho^2) / K) with
    rho = 0.167 the Hann 50 %-overlap correlation (Welch 1967; Harris 1978): 3.2 %.  Its estimate
    from ~2000 correlated bins is good to a few %, so we allow 12 %."""
    rng = np.random.default_rng(20261214)
    n, sigma = 1 << 20, 3e-6
    disp = sigma * rng.standard_normal((n, 2, 2))
    p = m.psd(make_dataset(disp, FS), nperseg=2048)
    assert p.attrs["units"] == "m^2/Hz" and p.attrs["n_segments"] == 1023
    inner = p.isel(frequency=slice(1, -1)).values  # DC (detrended) and Nyquist bins are not doubled
    level = 2 * sigma**2 / FS
    np.testing.assert_allclose(inner.mean(axis=0), level, rtol=5 * np.sqrt(2 / (0.947 * n)))
    rel_scatter = inner.std(axis=0) / inner.mean(axis=0)
    np.testing.assert_allclose(rel_scatter, np.sqrt((1 + 2 * 0.167**2) / 1023), rtol=0.12)


def test_psd_of_sinusoid_integrates_to_its_variance():
    """Parseval: a sinusoid with an integer number (>= 3) of cycles per segment integrates to A^2/2
    exactly (the Hann^2-weighted cos(2 w t) term sums to zero); rtol 1e-10."""
    n, nps = 16 * 1024, 1024
    t = np.arange(n) / FS
    x = 2e-5 * np.cos(2 * np.pi * (37 * FS / nps) * t + 0.4)
    p = m.psd(make_dataset(channels(n, left_y=x), FS), nperseg=nps).sel(plane="left", axis="y")
    df = p.attrs["resolution_hz"]
    assert float(p.sum()) * df == pytest.approx(0.5 * 2e-5**2, rel=1e-10)


def test_order_amplitudes_and_phases_with_speed_fluctuation():
    """x = m + sum_k A_k cos(k phi - theta_k) for orders 0.5, 1, 2, 3 with a fluctuating shaft speed
    (phi = 2 pi 40 t + 0.3 sin(2 pi 1.3 t)) and keyphasor at phi = 0: the least-squares fit against
    rotor_angle is exact for this signal (rtol 1e-8 on amplitudes, 1e-8 rad on phases)."""
    n = 40_000
    t = np.arange(n) / FS
    phi = 2 * np.pi * 40.0 * t + 0.3 * np.sin(2 * np.pi * 1.3 * t) + 2.0
    orders = [0.5, 1.0, 2.0, 3.0]
    amps = [3e-6, 2e-5, 5e-6, 1e-6]
    thetas = [0.2, -1.0, 2.5, np.pi]
    x = -1e-5 + sum(a * np.cos(k * phi - th) for k, a, th in zip(orders, amps, thetas))
    ds = make_dataset(channels(n, right_y=x), FS, rotor_angle=phi)
    out = m.order_amplitudes(ds, orders=orders).sel(plane="right", axis="y")
    np.testing.assert_allclose(out["amplitude"].values, amps, rtol=1e-8)
    dphase = np.angle(np.exp(1j * (out["phase"].values - np.asarray(thetas))))
    np.testing.assert_allclose(dphase, 0.0, atol=1e-8)
    assert float(out["mean"]) == pytest.approx(-1e-5, rel=1e-8)
    # mean speed from rotor_angle: 40 Hz + 0.3 (sin(2 pi 1.3 T) - 0) / (2 pi T), |.| < 0.01 Hz here
    np.testing.assert_allclose(out["frequency"].values, np.asarray(orders) * 40.0, rtol=0.01 / 40)
    assert out.attrs["phase_reference"] == "keyphasor"


def test_bad_orders_rejected():
    ds = make_dataset(np.zeros((1000, 2, 2)), FS, speed_hz=40.0)
    for orders in ([], [0.0], [1, 1], [-2]):
        with pytest.raises(InputError, match="orders"):
            m.order_amplitudes(ds, orders=orders)


def _whirl_dataset(n, f, a, b, forward):
    t = np.arange(n) / FS
    psi = 2 * np.pi * f * t
    z = a * np.cos(psi) + (1j if forward else -1j) * b * np.sin(psi)
    return make_dataset(channels(n, left_x=z.real, left_y=z.imag, right_x=z.real), FS)


@pytest.mark.parametrize("forward", [True, False])
def test_full_spectrum_forward_and_backward_lines(forward):
    """Ellipse a, b at a bin centre: z = (a+b)/2 e^{+j w t} + (a-b)/2 e^{-j w t} when turning +x -> +y.
    The full spectrum reads (a+b)/2 at +f and (a-b)/2 at -f (swapped for backward whirl); a straight
    line x = a cos (right plane) reads a/2 at both.  Hann, bin-centred: rtol 1e-9."""
    n = 8192
    f = 64 * FS / n
    fs_ = m.full_spectrum(_whirl_dataset(n, f, 3e-5, 1e-5, forward))
    big, small = 2e-5, 1e-5
    plus, minus = (big, small) if forward else (small, big)
    left = fs_.sel(plane="left")
    assert float(left.sel(frequency=f)) == pytest.approx(plus, rel=1e-9)
    assert float(left.sel(frequency=-f)) == pytest.approx(minus, rel=1e-9)
    right = fs_.sel(plane="right")
    assert float(right.sel(frequency=f)) == pytest.approx(1.5e-5, rel=1e-9)
    assert float(right.sel(frequency=-f)) == pytest.approx(1.5e-5, rel=1e-9)
    assert np.all(np.diff(fs_["frequency"].values) > 0)


def test_full_spectrum_agrees_with_ellipse_fit():
    """Two implementations agreeing: the +-1X full-spectrum lines equal ellipse_1x's forward/backward
    radii (at a bin centre, Hann; rtol 1e-9)."""
    n = 8192
    f = 64 * FS / n
    t = np.arange(n) / FS
    phi = 2 * np.pi * f * t
    x = 2e-5 * np.cos(phi - 0.4)
    y = 1.2e-5 * np.cos(phi - 2.9)
    ds = make_dataset(channels(n, left_x=x, left_y=y), FS, rotor_angle=phi)
    e = m.ellipse_1x(ds).sel(plane="left")
    spec = m.full_spectrum(ds).sel(plane="left")
    assert float(spec.sel(frequency=f)) == pytest.approx(float(e["forward_radius"]), rel=1e-9)
    assert float(spec.sel(frequency=-f)) == pytest.approx(float(e["backward_radius"]), rel=1e-9)


def test_subsynchronous_rms_of_a_subsynchronous_line():
    """1X (50 um) + a 0.43X line of B = 2 um: the sub-synchronous RMS is B / sqrt(2).  The band
    [df, f1 - 4 df) holds the 0.43X line's Hann main lobe; its side lobes beyond the band carry < 1e-5
    of its power and the fitted-and-subtracted 1X leaves nothing: rtol 1e-3.  Without the 0.43X line
    the band reads < 1e-4 B although the 1X is 25 x larger (the subtraction removes its leakage)."""
    n, f1 = 1 << 17, 50.3  # 1X off the PSD bin grid (2 Hz bins), so its Hann leakage is not zero
    t = np.arange(n) / FS
    phi = 2 * np.pi * f1 * t
    one = 5e-5 * np.cos(phi - 0.3) + 1e-5 * np.cos(2 * phi)
    sub = 2e-6 * np.cos(2 * np.pi * 0.43 * f1 * t + 1.0)
    ds = make_dataset(channels(n, left_x=one + sub, left_y=one), FS, rotor_angle=phi)
    rms = m.subsynchronous_rms(ds)
    assert float(rms.sel(plane="left", axis="x")) == pytest.approx(2e-6 / np.sqrt(2), rel=1e-3)
    assert float(rms.sel(plane="left", axis="y")) < 1e-4 * 2e-6
    assert rms.attrs["band_high_hz"] < f1


def test_broadband_rms_of_white_noise_with_order_lines_removed():
    """White noise sigma plus 1X..3X lines 300 x larger: the broadband RMS is sigma sqrt(kept), kept =
    the fraction of the one-sided band left after removing +-4 bins at each order line and the DC bin
    (Nyquist counts half).  Statistical tolerance as for the PSD level: 5 sqrt(2 / (0.947 n kept)) on
    the variance, half of it on the RMS.  Without subtracting the fitted lines first, their side lobes
    beyond +-4 bins would add ~ (1e-3 * 30 um)^2 and fail this."""
    rng = np.random.default_rng(99)
    n, f1, sigma = 1 << 19, 97.3, 1e-7  # lines off the bin grid: their Hann leakage is not zero
    t = np.arange(n) / FS
    phi = 2 * np.pi * f1 * t + 0.5
    lines = 3e-5 * np.cos(phi) + 1e-5 * np.cos(2 * phi - 1) + 3e-6 * np.cos(3 * phi + 2)
    disp = sigma * rng.standard_normal((n, 2, 2)) + lines[:, None, None]
    ds = make_dataset(disp, FS, rotor_angle=phi)
    nps = 4096
    out = m.broadband_rms(ds, nperseg=nps)
    freq = np.arange(nps // 2 + 1) * FS / nps
    df = FS / nps
    weight = np.where(np.arange(freq.size) == freq.size - 1, 0.5, 1.0)
    keep = freq >= df
    for k in range(1, int(FS / 2 / f1) + 1):
        keep &= np.abs(freq - k * f1) > 4 * df
    kept = float((weight * keep).sum()) / (freq.size - 1)
    tol = 0.5 * 5 * np.sqrt(2 / (0.947 * n * kept))
    np.testing.assert_allclose(out.values, sigma * np.sqrt(kept), rtol=tol)
    assert out.attrs["excluded_orders"] == int(FS / 2 / f1)


def test_band_energy_of_two_lines_in_two_bands():
    """Lines of 3 um at 120 Hz and 1 um at 700 Hz, no speed: bands (50, 300) and (500, 1000) Hz read
    3/sqrt(2) and 1/sqrt(2) um (Hann lobes well inside the bands; rtol 1e-3)."""
    n = 1 << 16
    t = np.arange(n) / FS
    x = 3e-6 * np.cos(2 * np.pi * 120.0 * t) + 1e-6 * np.cos(2 * np.pi * 700.0 * t + 0.3)
    ds = make_dataset(channels(n, right_x=x), FS)
    out = m.band_energy(ds, [(50.0, 300.0), (500.0, 1000.0)], exclude_orders=False)
    np.testing.assert_allclose(out.sel(plane="right", axis="x").values, np.array([3e-6, 1e-6]) / np.sqrt(2), rtol=1e-3)
    np.testing.assert_allclose(out["band_low"].values, [50.0, 500.0])
    with pytest.raises(InputError, match="speed"):
        m.band_energy(ds, [(50.0, 300.0)])  # excluding order lines needs the speed
    with pytest.raises(InputError, match="band"):
        m.band_energy(ds, [(300.0, 50.0)], exclude_orders=False)
