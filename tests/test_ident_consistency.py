"""NIS band and whiteness test against seeded Monte Carlo, closed forms and the Ljung–Box statistic
written out from its definition."""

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
    """The Ljung–Box test at level 0.95 must reject white innovations about 5 % of the time: over 2 000
    seeded white records the binomial SE is 0.0049, so |rate − 0.05| < 0.02 separates it from a test that
    rejects 10 % (a wrong level or degrees of freedom).  It cannot tell Ljung–Box from Box–Pierce: at
    N = 200, L = 20 the χ²(mL) approximation itself rejects 6.7 % with Ljung–Box and Box–Pierce 3.2 %
    (8 000 records each, measured when this was written); the statistic's formula is checked exactly by
    test_ljung_box_statistic_is_the_textbook_formula."""
    rng = np.random.default_rng(11)
    reps = 2000
    rejected = sum(not whiteness(rng.normal(size=(400, 4)))["white"] for _ in range(reps))
    assert abs(rejected / reps - 0.05) < 0.02, rejected / reps


def test_nis_text_shows_why_a_mean_is_outside():
    from amb_validate.ident.consistency import format_nis

    stat = {"mean": 3.9104, "band": [3.9130, 4.0880]}
    assert format_nis(stat) == ("3.91", "3.913–4.088")  # at 3 digits the band would read 3.91–4.09
    assert format_nis({"mean": 4.0, "band": [3.9130, 4.0880]}) == ("4", "3.91–4.09")


def _ljung_box_by_hand(x, lag):
    """Q = N (N + 2) Σ_{τ=1..L} ρ(τ)²/(N − τ), ρ(τ) = Σ_t (x_t − x̄)(x_{t+τ} − x̄) / Σ_t (x_t − x̄)² (Ljung & Box
    1978), written out with loops for one channel."""
    n = len(x)
    mean = sum(x) / n
    d = [v - mean for v in x]
    c0 = sum(v * v for v in d)
    q = 0.0
    for tau in range(1, lag + 1):
        rho = sum(d[t] * d[t + tau] for t in range(n - tau)) / c0
        q += rho * rho / (n - tau)
    return n * (n + 2) * q


def test_ljung_box_statistic_is_the_textbook_formula():
    """On a known series (an AR(1) of coefficient 0.3 and a sine with white noise, 2 channels, 120 samples
    of which the test reads the second half): Q summed over the channels equals the textbook Ljung–Box
    statistic written out here, the degrees of freedom m L, the p value χ²'s survival function, the bound
    1.96/√N.  Fails with Box–Pierce's N Σ ρ² (9 % lower here), one channel's dof, or a one-sided bound."""
    rng = np.random.default_rng(9)
    n = 120
    e = rng.normal(size=(n, 2))
    for k in range(1, n):
        e[k, 0] += 0.3 * e[k - 1, 0]
    e[:, 1] += np.sin(0.4 * np.arange(n))
    w = whiteness(e, max_lag=6)
    tail = e[n // 2:]
    q = sum(_ljung_box_by_hand(list(tail[:, j]), 6) for j in range(2))
    assert w["ljung_box"] == pytest.approx(q, rel=1e-12)
    assert w["dof"] == 12 and w["steps"] == 60
    assert w["p_value"] == pytest.approx(stats.chi2.sf(q, 12), rel=1e-12)
    assert w["bound"] == pytest.approx(1.959963984540054 / np.sqrt(60), rel=1e-12)
    box_pierce = 60 * np.sum(w["autocorrelation"] ** 2)
    assert box_pierce < 0.95 * q  # the two differ enough here for the check to tell them apart


def test_consistency_is_judged_on_the_second_half():
    """The first half of a record is the prior being forgotten: a strongly correlated (AR 0.9) or 10×
    too large first half must not make white, consistent second halves fail, and a correlated second half
    must fail whatever the first."""
    rng = np.random.default_rng(12)
    white = rng.normal(size=(1000, 4))
    red = white.copy()
    for k in range(1, 1000):
        red[k] = 0.9 * red[k - 1] + white[k]
    assert whiteness(np.vstack([red[:500], white[500:]]))["white"]
    assert not whiteness(np.vstack([white[:500], red[500:]]))["white"]
    nis = rng.chisquare(4, 2000)
    stat = nis_statistics(np.concatenate([10 * nis[:1000], nis[1000:]]), 4)
    assert stat["inside"] and stat["mean"] == pytest.approx(nis[1000:].mean()) and stat["steps"] == 1000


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
