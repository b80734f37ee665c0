"""The estimators of amb_validate.stability.measured against textbook references, on records built here from
known systems (no simulator):

* H1 = G_de/G_dd is unbiased by output noise, H2 = G_ee/G_ed is biased by 1/γ² (Bendat & Piersol,
  *Random Data*, §9.2): a resonant digital filter (scipy.signal.freqz is its truth) with white output noise;
* the normalised random error of |H1|, √(1 − γ²)/(|γ|√(2 n_d)) (Bendat & Piersol eq. 9.90), written out
  here, against the scatter of |H1| over seeded records and as the width of the bounds (z = 1.96, ≈ 95 %
  coverage of the truth);
* the number of Welch averages with 50 % overlap, K = 1 + ⌊(N − M)/(M/2)⌋;
* a stepped sine through a pure gain and delay, H = g e^{−j2πfτ} (phase in radians), and the least-squares
  amplitude's standard deviation σ√(2/N) against seeded noise;
* the shaft-order bins left out (the rule of the module docstring: within half a bin of an order).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import xarray as xr
from scipy import signal

from amb_validate.errors import DataQualityWarning
from amb_validate.model.injection import Injection
from amb_validate.stability.measured import estimate_sensitivity, frf, random_error

FS = 1000.0


def _record(d: np.ndarray, e: np.ndarray, fs: float = FS, *, loop: int = 0, attrs=None, description=None):
    """A Dataset with the injection d and the controller input e = s + d on one loop (the others not excited)."""
    n = d.size
    t = np.arange(n) / fs
    inj = np.zeros((n, 4))
    disp = np.zeros((n, 4))
    inj[:, loop] = d
    disp[:, loop] = e - d
    dims, coords = ("time", "plane", "axis"), {"time": t, "plane": ["left", "right"], "axis": ["x", "y"]}
    ds = xr.Dataset({"displacement": (dims, disp.reshape(n, 2, 2), {"units": "m"}),
                     "injection": (dims, inj.reshape(n, 2, 2), {"units": "m", **({"description": description}
                                                                                  if description else {})})},
                    coords=coords, attrs={"source_file": "<test>", **(attrs or {})})
    return ds


def _resonance():
    """A resonance at 100 Hz with a peak gain of 2 (the shape of a sensitivity peak)."""
    b, a = signal.iirpeak(100.0, 2.0, fs=FS)
    return b * 2.0, np.asarray(a)


def _bendat_error(coherence, n_d):
    """Bendat & Piersol eq. 9.90, written out: ε[|H1|] = √(1 − γ²) / (|γ| √(2 n_d))."""
    g2 = np.asarray(coherence, dtype=float)
    return np.sqrt(1 - g2) / (np.sqrt(g2) * np.sqrt(2 * n_d))


def test_random_error_closed_form():
    """ε(γ² = 0.8, n_d = 10) = √0.2/(√0.8 √20) = 0.1118; ε(γ² = 1) = 0; ε(γ² = 0.5, 32) = 1/8."""
    assert random_error(0.8, 10) == pytest.approx(math.sqrt(0.2) / (math.sqrt(0.8) * math.sqrt(20)), rel=1e-12)
    assert random_error(1.0, 10) == 0.0
    assert random_error(0.5, 32) == pytest.approx(0.125, rel=1e-12)


def test_welch_average_count_with_half_overlap():
    """K = 1 + ⌊(N − M)/(M/2)⌋ Hann segments of M samples at 50 % overlap (and ⌊N/M⌋ without overlap)."""
    rng = np.random.default_rng(5)
    d = rng.normal(size=10_000)
    assert frf(d, d, FS, nperseg=256)["n_avg"] == 1 + (10_000 - 256) // 128 == 77
    assert frf(d, d, FS, nperseg=250, window="boxcar", noverlap=0)["n_avg"] == 40
    est = estimate_sensitivity(_record(d, 0.5 * d), nperseg=256)
    n_used = 10_000 - 256  # the onset segment is skipped
    assert est.settings["n_avg"] == 1 + (n_used - 256) // 128


def test_h1_is_unbiased_by_output_noise_and_h2_is_not():
    """e = H d + n with white output noise: at the resonance γ² ≈ 0.8, so |H2| = |H1|/γ² reads 25 % high.
    The H1 peak is the truth (freqz at the peak's frequency) within 4 random errors (Bendat & Piersol, with
    the estimate's coherence) plus the grid; the H2 peak is above it by the bias.  Fails when the estimators
    are swapped for the peak."""
    rng = np.random.default_rng(21)
    n = 2**16
    b, a = _resonance()
    d = rng.normal(size=n)
    e = signal.lfilter(b, a, d) + 1.0 * rng.normal(size=n)
    kw = dict(nperseg=512, min_coherence=0.6)
    with pytest.warns(DataQualityWarning, match="coherence below 0.6"):  # away from the resonance: noise
        h1 = estimate_sensitivity(_record(d, e), estimator="H1", **kw)
    with pytest.warns(DataQualityWarning, match="coherence below 0.6"):
        h2 = estimate_sensitivity(_record(d, e), estimator="H2", **kw)
    p1, p2 = h1.peaks["left_x"], h2.peaks["left_x"]
    _, truth = signal.freqz(b, a, worN=[p1["frequency_hz"]], fs=FS)
    eps = _bendat_error(p1["coherence"], h1.settings["n_avg"])
    assert abs(p1["peak"] / abs(truth[0]) - 1) < 4 * eps + 0.01, (p1, abs(truth[0]), eps)
    _, truth2 = signal.freqz(b, a, worN=[p2["frequency_hz"]], fs=FS)
    assert p2["peak"] > 1.15 * abs(truth2[0])
    assert p2["peak"] == pytest.approx(abs(truth2[0]) / p2["coherence"], rel=4 * eps + 0.02)


def test_scatter_of_h1_is_the_bendat_piersol_random_error():
    """Pure gain 1 with white output noise of variance σ² (γ² = 1/(1 + σ²) at every frequency), 200 seeded
    records of n_d = 31 Hann averages: the scatter of |H1| over records and bins is ε of eq. 9.90 within
    10 % (the estimate of a standard deviation from 200 × 60 values is good to ~1 %; the formula is a
    first-order one).  Fails with √n_d for √(2 n_d) (41 % off)."""
    rng = np.random.default_rng(8)
    sigma2, m, n = 0.5, 256, 256 * 16
    mags = []
    for _ in range(200):
        d = rng.normal(size=n)
        e = d + math.sqrt(sigma2) * rng.normal(size=n)
        r = frf(d, e, FS, nperseg=m)
        mags.append(np.abs(r["h1"][20:80]))
    assert r["n_avg"] == 31
    scatter = np.std(np.asarray(mags))
    expected = _bendat_error(1 / (1 + sigma2), 31)
    assert scatter == pytest.approx(expected, rel=0.10)
    assert random_error(1 / (1 + sigma2), 31) == pytest.approx(expected, rel=1e-12)


def test_bounds_are_z_times_the_random_error_and_cover_the_truth():
    """The bounds of |H1| are |H1| (1 ± 1.96 ε) with ε of eq. 9.90 from the estimate's coherence and n_d;
    over the bins they hold the truth (freqz) in about 95 % of them: at least 85 % of these 77 bins (4 binomial
    SE below 95 %; 91 % when this was written; z = 1 would give ~68 %).  Fails when the upper bound is built
    without z."""
    rng = np.random.default_rng(4)
    n = 2**15
    b, a = signal.butter(2, 200.0, fs=FS)
    d = rng.normal(size=n)
    e = signal.lfilter(b, a, d) + 0.3 * rng.normal(size=n)
    with pytest.warns(DataQualityWarning, match="coherence below 0.3"):  # above 330 Hz the filter's output is noise
        est = estimate_sensitivity(_record(d, e), nperseg=256, min_coherence=0.3)
    data = est.data.sel(loop="left_x")
    ok = data["valid"].values & (data["frequency"].values < 300)
    mag = np.abs(data["h1"].values[ok])
    eps = _bendat_error(data["coherence"].values[ok], est.settings["n_avg"])
    np.testing.assert_allclose(data["magnitude_upper"].values[ok], mag * (1 + 1.96 * eps), rtol=1e-9)
    np.testing.assert_allclose(data["magnitude_lower"].values[ok], mag * np.clip(1 - 1.96 * eps, 0, None), rtol=1e-9)
    _, truth = signal.freqz(b, a, worN=data["frequency"].values[ok], fs=FS)
    inside = (np.abs(truth) >= data["magnitude_lower"].values[ok]) & (np.abs(truth) <= data["magnitude_upper"].values[ok])
    assert ok.sum() > 50 and inside.mean() >= 0.85, inside.mean()


def _stepped(g=0.7, tau=4e-4, noise=0.0, seed=0, fs=5000.0):
    inj = Injection.swept_sine(1e-6, 20.0, 500.0, 8, 0.2, axes="left_x")
    t = np.arange(int(round(8 * 0.2 * fs))) / fs
    d = inj.signal(t)[:, 0]
    e = g * inj.signal(t - tau)[:, 0] + noise * np.random.default_rng(seed).normal(size=t.size)
    return _record(d, e, fs, description=inj.to_json()), inj


def test_stepped_sine_of_a_gain_and_delay_has_its_phase_in_radians():
    """e(t) = g d(t − τ): H(f) = g e^{−j2πfτ} at every tone, |H| = g and ∠H = −2πfτ [rad] (wrapped); the
    tones are the designed log-spaced ones.  Fails with the tone fitted at f rad/s instead of 2πf, or the
    response's phasor conjugated."""
    g, tau = 0.7, 4e-4
    ds, inj = _stepped(g, tau)
    est = estimate_sensitivity(ds)
    f = est.data["frequency"].values
    np.testing.assert_allclose(f, np.geomspace(20.0, 500.0, 8), rtol=1e-12)
    h = est.data["h1"].sel(loop="left_x").values
    np.testing.assert_allclose(np.abs(h), g, rtol=1e-6)
    np.testing.assert_allclose(np.angle(h), np.angle(np.exp(-2j * np.pi * f * tau)), atol=1e-6)
    assert est.settings["window"] == "tone fit"


def test_stepped_sine_random_error_is_the_least_squares_amplitude_scatter():
    """A least-squares sine fitted over N samples with white residual σ has quadrature estimates of
    variance 2σ²/N: |Ê| scatters by σ√(2/N), so the normalised error of |H| is σ√(2/N)/|Ê|.  Against the
    scatter of |H| over 150 seeded records, per tone within 20 % (150 draws).  Fails without the 2."""
    g = 1.0
    mags, errs = [], []
    for seed in range(150):
        ds, _ = _stepped(g, 0.0, noise=0.3e-6, seed=seed)
        est = estimate_sensitivity(ds, min_coherence=0.5)
        h = est.data["h1"].sel(loop="left_x").values
        mags.append(np.abs(h))
    mags = np.asarray(mags)
    n = int(round(0.5 * 0.2 * 5000.0))  # the settled half of each dwell
    expected = 0.3e-6 * math.sqrt(2.0 / n) / (g * 1e-6)
    np.testing.assert_allclose(np.std(mags, axis=0), expected, rtol=0.2)
    # and the bounds use that error: upper = |H| (1 + 1.96 ε)
    data = est.data.sel(loop="left_x")
    ratio = data["magnitude_upper"].values / np.abs(data["h1"].values) - 1
    np.testing.assert_allclose(ratio, 1.96 * expected, rtol=0.2)


def test_shaft_order_bins_are_left_out():
    """With speed_rpm given, a bin within half a bin of a shaft order is not an estimate (the synchronous
    response is not caused by the injection): 1X 0.2 bin above a bin, so that 1X, 2X, 3X lie 0.2, 0.4, 0.4 bin
    from their nearest bins.  Fails when only bins closer than a twentieth of a bin are left out."""
    rng = np.random.default_rng(2)
    n, m = 2**14, 500  # 2 Hz bins
    d = rng.normal(size=n)
    res = FS / m
    f1 = 60 * res + 0.2 * res  # 120.4 Hz
    est = estimate_sensitivity(_record(d, 0.5 * d, attrs={"speed_rpm": 60 * f1}), nperseg=m, exclude_orders=3)
    f = est.data["frequency"].values
    valid = est.data["valid"].sel(loop="left_x").values
    for k in (1, 2, 3):
        near = np.abs(f - k * f1) < 0.5 * res
        assert near.sum() == 1 and not valid[near].any()
    far = np.min(np.abs(f[:, None] - f1 * np.arange(1, 4)[None, :]), axis=1) >= 0.5 * res
    assert valid[far & (f > 0)].all()


def test_description_round_trip_is_json():
    """The stepped sine's description reaches the estimator as JSON (the file's attribute)."""
    ds, inj = _stepped()
    assert json.loads(ds["injection"].attrs["description"])["kind"] == "swept-sine" == inj.kind


def test_only_the_design_band_of_a_chirp_is_estimated():
    """A periodic chirp 50 → 300 Hz (12 sweeps of 0.256 s) through a gain of 0.5: its spectrum leaks outside
    the band (the sweep restarts each period: scipy.signal.welch over one period finds bins below 50 and
    above 300 Hz with more than 1 % of the peak power, the power floor), but only the designed band is
    an estimate of S.  Fails when every excited bin is kept."""
    fs = 2000.0
    inj = Injection.chirp(1e-6, 50.0, 300.0, 0.256, repeats=12, axes="left_x")
    t = np.arange(int(round(12 * 0.256 * fs))) / fs
    d = inj.signal(t)[:, 0]
    est = estimate_sensitivity(_record(d, 0.5 * d, fs, description=inj.to_json()))
    f = est.data["frequency"].values
    valid = est.data["valid"].sel(loop="left_x").values
    assert est.settings["window"] == "boxcar" and est.settings["nperseg"] == 512
    fw, g = signal.welch(d, fs=fs, nperseg=512, window="boxcar", noverlap=0)
    skirts = ((fw < 50) | (fw > 300)) & (g >= 1e-2 * g.max())
    assert skirts.sum() > 5  # the leakage the rule has to keep out
    assert valid.sum() > 50 and f[valid].min() >= 50 and f[valid].max() <= 300
    np.testing.assert_allclose(np.abs(est.data["h1"].sel(loop="left_x").values[valid]), 0.5, rtol=1e-9)
