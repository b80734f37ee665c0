"""u_D (amb_validate/vv/measurement.py): each Monte-Carlo term against the closed form of its cause.

References: least squares with white noise σ over n samples (the mean's standard deviation σ/√n; an order
amplitude's σ√(2/n); its phase's σ√(2/n)/A), a probe scale uniform in ±a (a relative std of a/√3), a
timing error of random std s and systematic bound b (a phase std √(s² + b²/3)), the p-p of a noisy sine
(biased upwards by its noise: measured directly with numpy on seeded draws), and a parabola's peak.
Tolerances are those of the Monte Carlo (a standard deviation estimated from 32 draws is within ±25 % at
2σ, from 128 within ±12 %).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from amb_validate.model.uncertainty import UncertainInput
from amb_validate.vv.measurement import _excess, _line_resolution, combine, compare_terms, runup_terms, sensitivity_terms
from amb_validate.vv.quantities import CompareSide, RunupSide, SensitivitySide, runup_plan

from test_vv_quantities import sdof_side, steady

NAMES = ("mean_position", "ellipse_ratio", "amplitude_1x", "phase_1x", "ptp")
SIGMA = 0.3e-6


def noisy_side(seed=0, drift=0.0):
    ds = steady(revs=40, amp=5e-6, lag=0.3)
    rng = np.random.default_rng(seed)
    d = ds["displacement"].values + SIGMA * rng.standard_normal(ds["displacement"].shape)
    if drift:  # a slow real change of the mean over the window (not noise)
        d = d + drift * np.sin(2 * np.pi * np.arange(d.shape[0]) / d.shape[0])[:, None, None]
    ds["displacement"] = (ds["displacement"].dims, d)
    return CompareSide(ds.isel(time=slice(0, ds.sizes["time"] - 1)), ds)


def test_the_noise_term_of_steady_quantities_is_the_least_squares_one():
    side = noisy_side()
    n = side.exact.sizes["time"]
    terms = compare_terms(side, NAMES, step=None, timing_parts=None, probe_input=None, draws=32, seed=1,
                          window_names=NAMES[:4])
    noise = terms["noise"]
    assert noise[("mean_position", "left.x")] == pytest.approx(SIGMA / math.sqrt(n), rel=0.25)
    assert noise[("amplitude_1x", "left.y")] == pytest.approx(SIGMA * math.sqrt(2 / n), rel=0.25)
    assert noise[("phase_1x", "right.x")] == pytest.approx(SIGMA * math.sqrt(2 / n) / 5e-6, rel=0.25)


def test_the_noise_term_of_a_p_p_carries_the_bias_noise_gives_it():
    side = noisy_side(seed=2)
    x = side.exact["displacement"].values[:, 0, 0]
    clean = steady(revs=40, amp=5e-6, lag=0.3)["displacement"].values[: x.size, 0, 0]
    bias = np.ptp(x) - np.ptp(clean)  # what the noise did to this record's p-p
    assert bias > 0
    terms = compare_terms(side, NAMES, step=None, timing_parts=None, probe_input=None, draws=32, seed=3)
    assert terms["noise"][("ptp", "left.x")] >= 0.6 * bias


def test_the_converter_step_adds_to_the_noise():
    """Noise of σ = q/3 dithers the quantiser: its error is then nearly uniform, of variance q²/12 per sample
    (Widrow's quantisation theorem; residual correlation e^{−2π²σ²/q²} = 0.1)."""
    side = noisy_side()
    q = 3 * SIGMA
    fine = compare_terms(side, ("mean_position",), step=None, timing_parts=None, probe_input=None, draws=64, seed=4)
    coarse = compare_terms(side, ("mean_position",), step=q, timing_parts=None, probe_input=None, draws=64, seed=4)
    n = side.exact.sizes["time"]
    expected = math.sqrt((SIGMA ** 2 + q ** 2 / 12) / n)
    key = ("mean_position", "left.x")
    assert 0.8 * expected < coarse["noise"][key] < 1.4 * expected  # the 0.1 correlation left: slightly more
    assert coarse["noise"][key] > 1.1 * fine["noise"][key]


def test_the_probe_term_scales_absolute_quantities_only():
    side = noisy_side()
    probe = UncertainInput("measurement.probe_sensitivity", "uniform", 0.05, relative=True)
    terms = compare_terms(side, NAMES, step=None, timing_parts=None, probe_input=probe, draws=32, seed=5)["probe"]
    assert terms[("amplitude_1x", "left.x")] == pytest.approx(5e-6 * 0.05 / math.sqrt(3), rel=0.25)
    assert terms[("mean_position", "left.x")] == pytest.approx(1e-6 * 0.05 / math.sqrt(3), rel=0.25)
    assert terms[("phase_1x", "left.x")] == pytest.approx(0.0, abs=1e-12)


def test_the_keyphasor_term_moves_phases_by_its_timing():
    side = noisy_side()
    rand, bound = 0.01, 0.02
    terms = compare_terms(side, ("phase_1x", "amplitude_1x"), step=None, timing_parts=(rand, bound), probe_input=None,
                          draws=128, seed=6)["keyphasor"]  # 128 draws: the RMS within ±12 % at 2σ
    assert terms[("phase_1x", "left.x")] == pytest.approx(math.sqrt(rand ** 2 + bound ** 2 / 3), rel=0.15)
    # an amplitude does not care for the angle; the shifted revolution bounds reselect a few noisy samples only
    n = side.exact.sizes["time"]
    assert terms[("amplitude_1x", "left.x")] < 0.3 * SIGMA * math.sqrt(2 / n)


def test_the_window_term_is_the_spread_beyond_noise():
    still = compare_terms(noisy_side(seed=7), ("mean_position",), step=None, timing_parts=None, probe_input=None,
                          draws=32, seed=8, window_names=("mean_position",))
    drifting = compare_terms(noisy_side(seed=7, drift=2e-7), ("mean_position",), step=None, timing_parts=None,
                             probe_input=None, draws=32, seed=8, window_names=("mean_position",))
    key = ("mean_position", "left.x")
    n = noisy_side().exact.sizes["time"]
    assert still["window"][key] < 1.5 * SIGMA / math.sqrt(n)  # only noise: little or nothing beyond it
    assert drifting["window"][key] > 5 * SIGMA / math.sqrt(n)  # a real slow change over the window


def test_run_up_terms_follow_their_causes():
    side = sdof_side()
    plan = runup_plan(side)
    n = side.speed.size
    names = ("critical_speed_peak", "amplitude_ratio_top", "phase_change_top", "mean_position")
    probe = UncertainInput("measurement.probe_sensitivity", "uniform", 0.02, relative=True)
    from types import SimpleNamespace

    timing = SimpleNamespace(n_events=100, on_ramp_fraction=0.0, ramp_std=0.0, step_std=2e-6, event_std=2e-6,
                             systematic_bound=0.0)
    terms = runup_terms(side, plan, names, point_noise={k: np.full(n, 1e-8) for k in side.vectors},
                        mean_noise={k: 3e-9 for k in side.vectors}, omega=side.speed * math.pi / 30, timing=timing,
                        probe_input=probe, draws=32, seed=0)
    key = ("mean_position", "left.x")
    assert terms["noise"][key] == pytest.approx(3e-9, rel=0.3)
    assert terms["probe"][key] == pytest.approx(3e-6 * 0.02 / math.sqrt(3), rel=0.3)
    assert terms["probe"][("amplitude_ratio_top", "left.x")] == pytest.approx(0.0, abs=1e-12)  # a ratio of one probe
    # a peak read at a tracked point: jittered by half the spacing either way, Δ/√12
    spacing = (side.speed[-1] - side.speed[0]) / (n - 1) * math.pi / 30
    assert terms["speed_resolution"][("critical_speed_peak", "left.x")] == pytest.approx(spacing / math.sqrt(12), rel=0.35)
    assert terms["keyphasor"][("phase_change_top", "left.x")] > 0


def test_a_peak_on_lines_and_the_parabola_through_them():
    f = np.arange(0.0, 100.0, 10.0)
    mag = 2.0 - 1e-3 * (f - 43.0) ** 2  # true peak 2.0 at 43 Hz; the best line 40 Hz reads 1.991
    side = SensitivitySide(f, {"a": mag + 0j}, {"a": np.ones(f.size, bool)})
    res = _line_resolution(side)
    assert res[("sensitivity_peak_frequency", "a")] == pytest.approx(10.0 / math.sqrt(12))
    assert res[("sensitivity_peak", "a")] * math.sqrt(3) == pytest.approx(2.0 - (2.0 - 1e-3 * 9.0))


def test_terms_combine_as_a_root_sum_of_squares():
    out = combine({"noise": {"k": 3.0}, "probe": {"k": 4.0}, "window": {"k": 12.0}, "kp": {}})
    u, parts = out["k"]
    assert u == 13.0 and parts["kp"] is None


def test_the_excess_is_what_the_explained_terms_leave():
    assert _excess(5.0, 3.0) == pytest.approx(4.0)
    assert _excess(5.0, 3.0, 4.0) == 0.0
    assert _excess(3.0, 5.0) == 0.0  # explained more than seen: nothing beyond


def test_the_probe_term_of_a_sensitivity_peak():
    """e = s + d read with s (1 + δ) too large: S' = 1 + (1 + δ)(S − 1), so ∂|S'|/∂δ = Re(S̄ (S − 1))/|S|; a
    uniform δ in ±a gives |∂|S|/∂δ| a/√3."""
    f = np.arange(10.0, 500.0, 10.0)
    s = 1.0 + 0.5 * np.exp(1j * 0.8) * np.exp(-((f - 200.0) / 60.0) ** 2)
    side = SensitivitySide(f, {"left_x": s}, {"left_x": np.ones(f.size, bool)})
    probe = UncertainInput("measurement.probe_sensitivity", "uniform", 0.05, relative=True)
    terms = sensitivity_terms(side, ("sensitivity_peak",), random_error={"left_x": np.zeros(f.size)}, probe_input=probe,
                              draws=128, seed=2)
    i = int(np.argmax(np.abs(s)))
    slope = abs((np.conj(s[i]) * (s[i] - 1.0)).real / abs(s[i]))
    assert terms["probe"][("sensitivity_peak", "left_x")] == pytest.approx(slope * 0.05 / math.sqrt(3), rel=0.15)
    assert terms["noise"][("sensitivity_peak", "left_x")] == 0.0  # no random error given


def test_the_noise_term_of_a_sensitivity_peak_is_the_h1_estimate_s_scatter():
    """The H1 estimate of a transfer S = 0.8 e^{-jωΔ} (white d, e = S d + white noise, 16 averages) scatters over
    200 seeded records with std(|Ĥ1|)/|Ĥ1| = ε = √(1 − γ²)/(|γ|√(2 n_d)) (Bendat & Piersol, Random Data, Table
    9.6; the Monte Carlo is the reference): the budget's noise term of a peak read on that line, given ε, is
    ε |S|, within the Monte Carlo's 5 % standard error."""
    from amb_validate.stability.measured import frf, random_error

    rng = np.random.default_rng(11)
    fs, nper, n_seg, line = 1000.0, 200, 16, 30
    h, eps = [], []
    for _ in range(200):
        d = rng.standard_normal(nper * n_seg)
        e = 0.8 * np.roll(d, 1) + 0.5 * rng.standard_normal(d.size)
        out = frf(d, e, fs, nperseg=nper, window="boxcar", noverlap=0)
        h.append(out["h1"][line])
        eps.append(random_error(out["coherence"][line], out["n_avg"]))
    h = np.asarray(h)
    scatter = float(np.std(np.abs(h)))
    assert scatter / float(np.mean(np.abs(h))) == pytest.approx(float(np.mean(eps)), rel=0.15)
    f = np.array([145.0, 150.0, 155.0])
    s = np.array([0.5, 0.8, 0.5]) * np.exp(-1j * 2 * np.pi * f / fs)
    valid = np.array([False, True, False])
    side = SensitivitySide(f, {"left_x": s}, {"left_x": valid})
    terms = sensitivity_terms(side, ("sensitivity_peak",), random_error={"left_x": np.full(3, float(np.mean(eps)))},
                              probe_input=None, draws=400, seed=4)
    assert terms["noise"][("sensitivity_peak", "left_x")] == pytest.approx(scatter, rel=0.15)
