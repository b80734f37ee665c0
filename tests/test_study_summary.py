"""study.summary: the regression band of a scenario (what the reproduction check guards).

Reference: the exact distribution of the median of k members drawn without replacement from n
distinct values (order statistics, closed form with binomial coefficients), computed here
independently of the bootstrap the band uses.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from amb_validate.study.summary import regression_band


def _exact_median_quantile(values, k, q):
    """The q-quantile of the median of k of the values drawn without replacement (k odd): the median
    is the j-th smallest value with probability C(j−1, m)·C(n−j, m)/C(n, k), m = (k − 1)/2."""
    v = np.sort(np.asarray(values, dtype=float))
    n, m = v.size, (k - 1) // 2
    cdf = np.cumsum([math.comb(j - 1, m) * math.comb(n - j, m) / math.comb(n, k) for j in range(1, n + 1)])
    return float(v[np.searchsorted(cdf, q)])


def test_band_is_the_0_1_to_99_9_percent_range_of_the_k_member_median_plus_the_margin():
    """15 distinct values, k = 5: the median's 0.1 % quantile is the 3rd smallest value (P = 2.2 %),
    its 5 % quantile the 4th — so a band from the 5–95 % range would be one value narrower each side."""
    rng = np.random.default_rng(7)
    values = rng.permutation(15) * 0.01  # the prefix r[:5] is a random draw, not the extremes
    lo_exact = _exact_median_quantile(values, 5, 0.001)
    hi_exact = _exact_median_quantile(values, 5, 0.999)
    assert (lo_exact, hi_exact) == pytest.approx((0.02, 0.12))
    assert _exact_median_quantile(values, 5, 0.05) == pytest.approx(0.03)  # what the 5 % range would give
    lo, hi = regression_band(values, 5, seed=1, margin=0.0)
    assert (lo, hi) == pytest.approx((lo_exact, hi_exact), abs=1e-12)
    lo_m, hi_m = regression_band(values, 5, seed=1, margin=0.005)
    assert (lo_m, hi_m) == pytest.approx((lo_exact - 0.005, hi_exact + 0.005), abs=1e-12)


def test_band_always_holds_the_check_members_own_median():
    """The check runs the prefix r[:k]: its median lies in the band even if it is a rare draw."""
    values = np.array([0.5, 0.6, 0.7] + [0.0] * 30)  # the prefix's median 0.6 is far in the tail
    lo, hi = regression_band(values, 3, seed=0, margin=0.0)
    assert lo <= 0.6 <= hi and hi == pytest.approx(0.6)


def _row(tol, reading, design, members, values, steady=None):
    from amb_validate.study.campaign import summarise

    v = np.asarray(values, dtype=float)
    s = np.asarray(values if steady is None else steady, dtype=float)
    return {"tolerance": tol, "reading": reading, "start": "centred", "design": design, "members": members,
            "touchdown_flags": [bool(x) for x in np.isnan(v)], "paper": summarise(v), "steady": summarise(s),
            "paper_values": v.tolist()}


def test_bookkeeping_counts_members_with_statistics_and_the_extremes_by_hand():
    from amb_validate.study.summary import bookkeeping, convergence

    rows = [_row("default", "a", "placements", 4, [0.01, 0.02, np.nan, 0.30]),   # 3 with statistics, one in band
            _row("default", "b", "nominal", 1, [0.05]),                          # one pair: its own maximum
            _row("default", "c", "geometry", 3, [0.03, 0.04, 0.035]),
            _row("tight", "a", "placements", 4, [0.01, 0.02, np.nan, 0.31]),     # median shift 0.02 - 0.02 = 0
            _row("tight", "c", "geometry", 3, [0.03, 0.05, 0.045])]              # median 0.035 -> 0.045: 1 point
    b = bookkeeping(rows, convergence(rows))
    assert b["members_with_statistics"] == 3 + 1 + 3 and b["members_in_25_40"] == 1
    p = b["paper"]
    assert p["largest_multi_member_median"] == pytest.approx(0.035) and p["largest_multi_member_median_at"][0] == "c"
    assert p["largest_one_pair_median"] == pytest.approx(0.05) and p["largest_member"] == pytest.approx(0.30)
    assert p["shift_max"] == pytest.approx(0.01) and p["shift_max_at"][0] == "c"
    assert p["ensembles_with_shift"] == 2 and p["share_shift_above_0_5_points"] == pytest.approx(0.5)
