"""stability/analysis.py against identities and independent computations: the block-matrix inverse
(the per-loop gain of loop i with the others closed is the Schur complement of the 4×4 loop gain), the
singular-value bounds σ_max(S) ≥ max|S_ii| and σ_max(S) = 1/σ_min(I + L), a brute-force search for the
sensitivity peak on a fine grid, API 617's separation margin worked by hand, the critical speeds of
model.critical_speeds, the eigenvalues of model.frequency_response's separate state matrix, and the
margins of a textbook loop on a coarse grid."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amb_validate.model.critical_speeds import mode_crossings
from amb_validate.model.frequency_response import eigenvalues
from amb_validate.model.params import load_params
from amb_validate.stability import linear_loop, loop_margins, loop_responses, sensitivity_peaks, stability
from amb_validate.stability.loop import LOOP_KEYS

W12K = 12000 * 2 * math.pi / 60
FREQ = np.geomspace(1.0, 2e4, 400)


def _pid(**amb):
    p = load_params(options={"amb_force_law": "pid"})
    return p.replace(**{f"amb__{k}": v for k, v in amb.items()}) if amb else p


def _schur_loop_gain(lg: np.ndarray, i: int) -> np.ndarray:
    """Loop i broken at its summing point with the other three closed: L_i = L_ii − L_io (I + L_oo)⁻¹ L_oi
    (block elimination of the other loops' e = d − L e), for (..., 4, 4) L."""
    o = [k for k in range(4) if k != i]
    l_oo = lg[..., o, :][..., :, o]
    l_io = lg[..., i, o][..., None, :]
    l_oi = lg[..., o, i][..., :, None]
    return lg[..., i, i] - (l_io @ np.linalg.solve(np.eye(3) + l_oo, l_oi))[..., 0, 0]


@pytest.mark.parametrize("law", ["pid", "pid_nonlinear", "stiffness_damping"])
def test_per_loop_gain_and_closed_loop_are_the_schur_complement(law):
    """L_i and T_i = L_i/(1 + L_i) of each loop (the others closed) from the 4×4 L(jω) by block elimination,
    not from S; fails with L = 1 − 1/S or T = S − 1."""
    loop = linear_loop(load_params(options={"amb_force_law": law}), W12K)
    resp = loop_responses(loop, FREQ)
    lg = loop.loop_gain(2j * np.pi * FREQ)
    for i, key in enumerate(LOOP_KEYS):
        li = _schur_loop_gain(lg, i)
        np.testing.assert_allclose(resp["loop_gain"].sel(loop=key).values, li, rtol=1e-8)
        np.testing.assert_allclose(resp["closed_loop"].sel(loop=key).values, li / (1 + li), rtol=1e-8)


def test_margins_are_those_of_the_schur_loop_gain():
    """stability()'s margins are loop_margins of L_i from block elimination (the GM and PM a user would read
    off a Nyquist plot of loop i with the others closed); fails with L = 1 − 1/S, whose curve is −L_i."""
    p = _pid()
    r = stability(p, rpm_range=(1000, 15000, 10), frequency=FREQ)
    lg = r.loop.loop_gain(2j * np.pi * FREQ)
    for i, key in enumerate(LOOP_KEYS):
        ref = loop_margins(FREQ, _schur_loop_gain(lg, i))
        assert ref["phase_margins"] and ref["gain_margins"]
        assert r.margins[key]["phase_margin_deg"] == pytest.approx(ref["phase_margin_deg"], rel=1e-6)
        assert r.margins[key]["gain_margin_db"] == pytest.approx(ref["gain_margin_db"], rel=1e-6)


@pytest.mark.parametrize("law", ["pid", "stiffness_damping"])
def test_sigma_max_bounds_every_diagonal_entry_and_inverts_the_smallest_of_i_plus_l(law):
    """σ_max(S) ≥ |S_ii| for every i (the largest singular value bounds every entry), and
    σ_max(S) = 1/σ_min(I + L) (S = (I + L)⁻¹), with I + L from the transfer matrices.  Fails when the
    smallest singular value is taken."""
    loop = linear_loop(load_params(options={"amb_force_law": law}), W12K)
    resp = loop_responses(loop, FREQ)
    sigma = resp["sigma_max"].values
    diag = np.abs(resp["sensitivity"].values)
    assert np.all(sigma >= diag.max(axis=1) * (1 - 1e-12))
    i_plus_l = np.eye(4) + loop.loop_gain(2j * np.pi * FREQ)
    np.testing.assert_allclose(sigma, 1.0 / np.linalg.svd(i_plus_l, compute_uv=False)[:, -1], rtol=1e-9)


def _brute_force_peak(func, f_lo, f_hi, n=20001, rounds=3):
    """Maximum of func on a log grid, zoomed three times around the best point (no optimiser)."""
    lo, hi = math.log(f_lo), math.log(f_hi)
    for _ in range(rounds):
        f = np.exp(np.linspace(lo, hi, n))
        v = np.array([func(x) for x in f])
        k = int(np.argmax(v))
        lo, hi = math.log(f[max(k - 1, 0)]), math.log(f[min(k + 1, n - 1)])
    return float(f[k]), float(v[k])


def test_peaks_are_refined_to_the_true_maximum_off_a_coarse_grid():
    """On a 25-point grid the largest grid value misses the peak by several per cent; the refined peak is
    the maximum a brute-force search finds (from the same S(jω), by sampling).  Fails when the refinement
    keeps the smaller of the grid value and the optimiser's."""
    loop = linear_loop(_pid(kd=0.0003), W12K)
    coarse = np.geomspace(1.0, 2e4, 25)
    peaks = sensitivity_peaks(loop, coarse)
    for j, key in enumerate(LOOP_KEYS):
        grid = np.abs(loop.sensitivity(2j * np.pi * coarse)[:, j, j])
        k = int(np.argmax(grid))
        f_ref, v_ref = _brute_force_peak(lambda x: abs(loop.sensitivity(2j * np.pi * x)[j, j]), coarse[k - 1], coarse[k + 1],
                                         n=201)
        assert v_ref > 1.01 * grid.max()  # the grid is coarse enough for the refinement to matter
        assert peaks[key]["peak"] == pytest.approx(v_ref, rel=1e-7)
        assert peaks[key]["frequency_hz"] == pytest.approx(f_ref, rel=1e-3)
    sig = np.linalg.svd(loop.sensitivity(2j * np.pi * coarse), compute_uv=False)[:, 0]
    k = int(np.argmax(sig))
    _, v_ref = _brute_force_peak(lambda x: np.linalg.svd(loop.sensitivity(2j * np.pi * x), compute_uv=False)[0],
                                 coarse[k - 1], coarse[k + 1], n=201)
    assert peaks["mimo"]["peak"] == pytest.approx(v_ref, rel=1e-7)


def test_unstable_loop_has_no_finite_peak():
    """kp = 0.5 with K_xx = K_ix G_A G_S (paper values): the proportional action does not overcome the
    magnet's negative stiffness; the separate state matrix has an eigenvalue with Re λ > 0.  An unstable
    loop has no sensitivity (S is not the response of anything): peak inf, zone D.  Fails when the finite
    value of the grid is reported."""
    p = _pid(kp=0.5)
    assert eigenvalues(p, W12K).real.max() > 0
    peaks = sensitivity_peaks(linear_loop(p, W12K), FREQ)
    for key in (*LOOP_KEYS, "mimo"):
        assert peaks[key]["peak"] == math.inf and peaks[key]["zone"] == "D"


def _api_required(af: float, above: bool) -> float:
    """API 617 / 684: no margin below AF 2.5; otherwise 17 (1 − 1/(AF − 1.5)) % below the running speed
    (at most 16 %) and 10 % more above it (at most 26 %)."""
    if af < 2.5:
        return 0.0
    base = 17 * (1 - 1 / (af - 1.5))
    return min(26.0, 10 + base) if above else min(16.0, base)


def test_separation_margins_worked_by_hand():
    """A lightly damped PID (kd 0.3 ms: ζ ≈ 0.13-0.15, AF ≈ 3.3-3.9) running at 12 000 r/min between its
    1X criticals: each margin is |N_c − N|/N, above/below by comparison, the requirement from API 617 with
    AF = 1/(2ζ) of the crossing's ζ.  Fails when the running and the critical speed are swapped."""
    r = stability(_pid(kd=0.0003), rpm=12000.0, rpm_range=(500, 15000, 60), frequency=FREQ)
    ones = [c for c in r.crossings if c["order"] == 1]
    assert len(r.separation) == len(ones) >= 2
    assert {s["position"] for s in r.separation} == {"below", "above"}
    for c, s in zip(ones, r.separation):
        above = c["rpm"] > 12000.0
        af = 1 / (2 * c["damping_ratio"])
        need = _api_required(af, above)
        assert s["critical_rpm"] == c["rpm"]
        assert s["margin_percent"] == pytest.approx(abs(c["rpm"] - 12000.0) / 12000.0 * 100, rel=1e-12)
        assert s["position"] == ("above" if above else "below")
        assert s["required_percent"] == pytest.approx(need, rel=1e-9) and need > 0
        assert s["ok"] is (abs(c["rpm"] - 12000.0) / 120.0 >= need)


def test_default_campbell_range_finds_criticals_above_the_running_speed():
    """Without a range the Campbell diagram runs to 1.5 × the running speed (docstring): at 10 000 r/min the
    1X criticals of model.critical_speeds between 10 000 and 15 000 r/min are among the crossings.  Fails when
    the default range stops at the running speed."""
    p = _pid(kd=0.0003)
    r = stability(p, rpm=10000.0, frequency=FREQ)
    ref = [c.speed_rpm for c in mode_crossings(p, 10000.0, 15000.0, reading="damped")]
    assert ref
    got = [c["rpm"] for c in r.crossings if c["order"] == 1]
    for n_c in ref:
        assert min(abs(g - n_c) for g in got) < 1e-4 * n_c
    assert r.campbell["rpm"][-1] == pytest.approx(15000.0)


def _interpolation_bound(func, level, u0, h):
    """Bound on |δL| when L(u) is interpolated linearly over a grid interval of width h around u0 at the
    zero of level(L) found by linear interpolation too: h²/8 (max|L''| + max|L'| max|g''| / min|g'|),
    g = level(L(u)) (the interpolant's own error plus that of the located crossing), derivatives by
    finite differences of the closed form over [u0 − h, u0 + h]."""
    u = np.linspace(u0 - h, u0 + h, 2001)
    du = u[1] - u[0]
    lu = func(u)
    d1, d2 = np.gradient(lu, du), np.gradient(np.gradient(lu, du), du)
    g = level(lu)
    g1, g2 = np.gradient(g, du), np.gradient(np.gradient(g, du), du)
    return h * h / 8 * (np.abs(d2).max() + np.abs(d1).max() * np.abs(g2).max() / np.abs(g1).min())


def test_margins_of_a_textbook_loop_on_a_coarse_grid():
    """L = 4/(s+1)³ sampled at 60 points over 4 decades: GM 20 log10 2 at ω = √3, PM = 180° − 3 atan(ω_c)
    at ω_c = √(4^(2/3) − 1).  The interpolated margins are within the linear-interpolation bound of
    :func:`_interpolation_bound` (1.6° and 1.9 dB here); the grid point before the gain crossover is 11°
    off.  Fails without the interpolation."""
    w = np.logspace(-2, 2, 60)
    h = math.log(w[1] / w[0])

    def func(u):
        return 4.0 / (1 + 1j * np.exp(u)) ** 3

    m = loop_margins(w / (2 * np.pi), func(np.log(w)))
    wc = math.sqrt(4 ** (2 / 3) - 1)
    pm_bound = math.degrees(_interpolation_bound(func, lambda v: np.log(np.abs(v)), math.log(wc), h))
    gm_bound = 20 / math.log(10) * _interpolation_bound(func, np.imag, math.log(math.sqrt(3)), h) / 0.5
    assert pm_bound < 2.0  # tight enough to tell interpolation from none
    pm = 180 - 3 * math.degrees(math.atan(wc))
    assert m["phase_margin_deg"] == pytest.approx(pm, abs=pm_bound)
    i = int(np.flatnonzero(np.abs(4.0 / (1j * w + 1) ** 3) < 1)[0]) - 1  # the grid point before the crossover
    assert abs(math.degrees(math.atan2(-func(np.log(w[i])).imag, -func(np.log(w[i])).real)) - pm) > 5 * pm_bound
    assert m["gain_margin_db"] == pytest.approx(20 * math.log10(2), abs=gm_bound)


def test_headline_margins_are_the_smallest_in_size():
    """A loop gain drawn by hand: the phase falls from −90° to −630° while |L| falls from 4 to 0.5 (log-linear),
    crossing the negative real axis at |L| = 4 (GM −12.04 dB: the loop goes unstable if its gain drops 4×)
    and at |L| = 0.5 (GM +6.02 dB).  The headline gain margin is the one closest to instability in size,
    +6.02 dB, not the most negative.  Fails when the signed minimum is taken."""
    t = np.linspace(0.0, 1.0, 5401)
    theta = np.radians(-90.0 - 540.0 * t)
    log_r = math.log(4) + (t - 1 / 6) * (math.log(0.5) - math.log(4)) / (4 / 6)
    gain = np.exp(log_r) * np.exp(1j * theta)
    m = loop_margins(np.geomspace(1.0, 1000.0, t.size), gain)
    assert sorted(g["margin_db"] for g in m["gain_margins"]) == pytest.approx([-20 * math.log10(4), 20 * math.log10(2)],
                                                                              abs=1e-3)
    assert m["gain_margin_db"] == pytest.approx(20 * math.log10(2), abs=1e-3)


def test_undamped_law_is_marginally_stable_not_stable():
    """eq. 6 (dynamic_stiffness) is a spring without damping: the separate state matrix's eigenvalues have
    |Re λ| at round-off of |λ| (model.frequency_response.is_stable says no).  The result says "marginally
    stable", and its JSON "stable" is false.  Fails when round-off real parts count as stable."""
    from amb_validate.model.frequency_response import is_stable

    p = load_params(options={"amb_force_law": "dynamic_stiffness"})
    lam = eigenvalues(p, W12K)
    assert np.max(np.abs(lam.real)) < 1e-9 * np.max(np.abs(lam)) and not is_stable(p, W12K)
    r = stability(p, rpm_range=(1000, 15000, 10), frequency=FREQ)
    assert r.stability_status == "marginally stable (undamped modes)"
    assert r.to_dict()["stable"] is False
