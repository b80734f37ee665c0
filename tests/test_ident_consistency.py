"""NIS band and whiteness test against seeded Monte Carlo and closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from amb_validate.ident.consistency import DIVERGENCE_RATIO, nis_band, nis_statistics, whiteness


def test_nis_band_holds_95_percent_of_means_of_chi2_samples():
    rng = np.random.default_rng(1)
    dim, n, reps = 4, 200, 4000
    lo, hi = nis_band(dim, n)
    means = rng.chisquare(dim, size=(reps, n)).mean(axis=1)
    inside = np.mean((means >= lo) & (means <= hi))
    assert abs(inside - 0.95) < 0.01
    # closed form: the band of the mean is chi2(n dim) quantiles over n, centred on dim
    assert lo < dim < hi and hi - lo == stats.chi2.ppf(0.975, n * dim) / n - stats.chi2.ppf(0.025, n * dim) / n


def test_nis_statistics_of_a_consistent_and_of_a_diverged_filter():
    rng = np.random.default_rng(2)
    good = nis_statistics(rng.chisquare(4, 2000), 4)
    assert good["inside"] and not good["diverged"] and abs(good["fraction_outside"] - 0.05) < 0.02
    bad = nis_statistics(5.0 * rng.chisquare(4, 2000), 4)  # innovations sqrt(5) x larger than believed
    assert bad["diverged"] and bad["ratio"] > DIVERGENCE_RATIO


def test_whiteness_accepts_white_noise_and_rejects_correlated_innovations():
    rng = np.random.default_rng(3)
    white = whiteness(rng.normal(size=(4000, 4)))
    assert white["white"] and white["fraction_outside"] < 0.15  # 80 lags x channels: 4 ± 2 expected outside
    e = rng.normal(size=(4000, 4))
    ar = e.copy()
    for k in range(1, e.shape[0]):
        ar[k] = 0.5 * ar[k - 1] + e[k]
    red = whiteness(ar)
    assert not red["white"] and red["p_value"] < 1e-6
    assert abs(red["autocorrelation"][0].mean() - 0.5) < 0.05  # lag-1 autocorrelation of AR(1) is its coefficient


def test_whiteness_rejects_5_percent_of_white_records_not_10():
    """The Ljung–Box test at level 0.95 must reject white innovations 5 % of the time: over 2 000 seeded
    white records the rejection rate is 0.05 ± 0.0049 (binomial SE), so |rate − 0.05| < 0.02 (4 SE)
    separates it from a test that rejects 10 % (or 2 %)."""
    rng = np.random.default_rng(11)
    reps = 2000
    rejected = sum(not whiteness(rng.normal(size=(400, 4)))["white"] for _ in range(reps))
    assert abs(rejected / reps - 0.05) < 0.02, rejected / reps


def test_nis_text_shows_why_a_mean_is_outside():
    from amb_validate.ident.consistency import format_nis

    stat = {"mean": 3.9104, "band": [3.9130, 4.0880]}
    assert format_nis(stat) == ("3.91", "3.913–4.088")  # at 3 digits the band would read 3.91–4.09
    assert format_nis({"mean": 4.0, "band": [3.9130, 4.0880]}) == ("4", "3.91–4.09")


def test_the_nis_band_with_the_noise_read_from_the_record_holds_95_percent():
    """Issue 26 (new user): ``identify`` warned that NIS 3.906 lies outside 3.913–4.088 on the bundled
    recording.  The statistic was right — the realised noise over the floor's estimate gives 3.9095 — but
    the band was χ²'s, which assumes the noise variance known, while it was read from the record's own
    high-frequency floor (±2.6 % in σ²).  Reference: a seeded Monte Carlo of what the mean NIS is when the
    innovations are the noise: Σ over 4 channels of (mean square of the last 4 000 samples) / (the floor of
    the whole 8 001): 95 % of 1 200 such means lie in the band; the χ² band alone holds 90 % (false alarms
    twice as often as it says)."""
    from amb_validate.ident._data import noise_floor, noise_floor_moments
    from amb_validate.ident.consistency import nis_band_estimated_noise

    n, fs, tail, dim = 8001, 20000.0, 4000, 4
    rng = np.random.default_rng(5)
    means = []
    for _ in range(30):
        z = rng.normal(0.0, 1.0, (n, 4 * dim * 10))
        ratio = (z[-tail:] ** 2).mean(axis=0) / noise_floor(z, fs, shaft_hz=200.0) ** 2
        means.append(ratio.reshape(-1, dim).sum(axis=1))
    means = np.concatenate(means)
    lo, hi = nis_band_estimated_noise(dim, tail, noise_floor_moments(n, fs, shaft_hz=200.0, tail=tail))
    assert abs(np.mean((means >= lo) & (means <= hi)) - 0.95) < 0.02
    klo, khi = nis_band(dim, tail)
    assert np.mean((means >= klo) & (means <= khi)) < 0.93  # the old band: too narrow (measured 0.905)
    # known noise: the same mean and width as χ²(n m)/n (normal limit)
    k = nis_band_estimated_noise(dim, tail, {"var_rel": 0.0, "cov_rel": 0.0})
    assert k == (pytest.approx(klo, abs=2e-3), pytest.approx(khi, abs=2e-3))


def test_nis_statistics_take_the_floor_band_only_for_estimated_noise():
    """``noise_floor`` given: the band widens by the floor's scatter, the χ² band is kept beside it."""
    rng = np.random.default_rng(6)
    nis = rng.chisquare(4, 8000)
    known = nis_statistics(nis, 4)
    est = nis_statistics(nis, 4, noise_floor=lambda n: {"var_rel": 6.6e-4, "cov_rel": 2.5e-4, "dof": 3040.0})
    assert known["band"] == known["band_known_noise"] and known["noise_floor_dof"] is None
    assert est["band_known_noise"] == known["band"] and est["noise_floor_dof"] == 3040.0
    assert est["band"][0] < known["band"][0] and est["band"][1] > known["band"][1]
