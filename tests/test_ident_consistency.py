"""NIS band and whiteness test against seeded Monte Carlo and closed forms."""

from __future__ import annotations

import numpy as np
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
