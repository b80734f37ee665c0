"""Balancing (issue 25): the influence-coefficient arithmetic, the 1X vectors, ISO 21940-11, the split onto
positions, and both routes on the closed-form pair.

References: hand arithmetic of the influence-coefficient method on a linear system built here with known
coefficients (the correction is −U₀ exactly); a seeded Monte Carlo for the propagated intervals; ISO 21940-11's
U_per = G m / ω and its lever rule, worked by hand; the closed-form recordings of tests/closed_form_records.py
(made outside the project: the hand-written eq. 5 steady state) for the done-when figures.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import xarray as xr

from amb_validate.balance import (Weight, WeakTrialWarning, balance, fit_influence, one_x, parse_grade,
                                  permissible_unbalance, quality, split_onto_positions)
from amb_validate.balance import iso21940
from amb_validate.balance.influence import trial_design
from amb_validate.balance.result import correction_rows
from amb_validate.balance.vectors import NoKeyphasorError
from amb_validate.balance.weights import with_weights
from amb_validate.errors import InputError
from amb_validate.model.params import load_params
from amb_validate.model.unbalance import Unbalance

import closed_form_records as cf


# --- the influence-coefficient arithmetic on a linear system with known coefficients -------------------------

def _linear_runs(rng, n=4, planes=(-0.1, 0.1), noise=0.0):
    """r = A U for a random complex A (n probes x planes), an initial U0 per plane, one trial per plane."""
    a = rng.normal(size=(n, len(planes))) + 1j * rng.normal(size=(n, len(planes)))
    a *= 0.3  # [m per kg m]: ~5 µm for 18 g mm
    u0 = (rng.normal(size=len(planes)) + 1j * rng.normal(size=len(planes))) * 1e-5
    weights = [Weight(0.5e-3, 0.03, math.radians(40.0 + 90.0 * k), z) for k, z in enumerate(planes)]
    r0 = a @ u0
    runs = []
    for k, w in enumerate(weights):
        u = u0.copy()
        u[k] += w.unbalance
        runs.append(a @ u)
    cov = np.broadcast_to(np.eye(2) * noise**2 + np.eye(2) * 1e-30, (n, 2, 2)).copy()
    return a, u0, weights, r0, np.array(runs), cov


def test_the_correction_is_minus_the_initial_unbalance_per_plane():
    """Hand reference: for r = A U the least-squares correction is W = −U₀ exactly (sign), A is recovered, and
    the predicted residual vanishes."""
    rng = np.random.default_rng(250)
    a, u0, weights, r0, runs, cov = _linear_runs(rng)
    fit = fit_influence(r0, cov, runs, np.array([cov, cov]), weights)
    np.testing.assert_allclose(fit.correction, -u0, rtol=1e-9)
    np.testing.assert_allclose(fit.influence, a, rtol=1e-9)
    assert np.max(np.abs(fit.residual)) < 1e-12 * np.max(np.abs(r0))
    np.testing.assert_allclose(fit.planes, [-0.1, 0.1])


def test_correction_rows_units_and_angle_convention():
    """Hand: −U₀ = 18.19 g mm at 120° + 180° = 300° is 0.6063 g at 30 mm, 300° (radius in metres, angles in
    degrees from the keyphasor mark in the direction of rotation, in [0, 360))."""
    u = -Unbalance.from_mass(1.0, 18.19e-6, math.radians(120.0)).static
    rows = correction_rows([0.0], [u], np.diag([1e-18, 1e-18]), 0.03, "influence")
    r = rows[0]
    assert r["mass_kg"] == pytest.approx(0.60633e-3, rel=1e-4)
    assert r["angle_deg"] == pytest.approx(300.0, abs=1e-9)
    assert r["radius_m"] == 0.03 and r["plane"] == 0.0
    lo, hi = r["mass_interval_kg"]
    assert lo < r["mass_kg"] < hi and hi - lo == pytest.approx(2 * 1.959964 * 1e-9 / 0.03, rel=1e-6)


def test_the_angle_interval_adds_the_keyphasors_random_part_in_quadrature_and_its_bound_linearly():
    """The model route's angle interval (as metrics.phase.phase_interval): half width z·sqrt(σ_a² + σ_kp²) + b_kp.
    By hand for U = 18 g mm at 300° with isotropic covariance σ² I: σ_a = σ/|U| [rad]; with σ_kp = 2σ_a and
    b_kp = 0.1° the half width is z·√5·σ_a + 0.1°."""
    u = 18e-6 * np.exp(1j * math.radians(300.0))
    sigma = 0.2e-6  # [kg m]
    a_std = sigma / abs(u)
    rows = correction_rows([0.0], [u], np.diag([sigma**2, sigma**2]), 0.03, "model", kp_std=2 * a_std,
                           kp_bound=math.radians(0.1))
    lo, hi = rows[0]["angle_interval_deg"]
    assert (hi - lo) / 2 == pytest.approx(math.degrees(1.959964 * math.sqrt(5.0) * a_std) + 0.1, rel=1e-6)


def test_a_trial_weight_angle_is_in_the_direction_of_rotation():
    """0.5 g at 30 mm and 90° is j·15 g mm: the unbalance angle of the model (force along φ + β, φ growing with
    the rotation); added to the paper's 17.12 g mm at 0° it gives the vector sum."""
    w = Weight.parse("0.5:30:90")
    assert w.unbalance == pytest.approx(15e-6j, abs=1e-15)
    p = with_weights(load_params(), [w])
    assert Unbalance.of(p.rotor).static == pytest.approx(2.14 * 8e-6 + 15e-6j, rel=1e-12)
    q = with_weights(load_params(), [Weight.parse("1:30:90:-100"), Weight.parse("1:30:270:100")])
    assert abs(Unbalance.of(q.rotor).couple - 6e-6 * np.exp(1j * math.radians(270.0))) < 1e-15
    assert Unbalance.of(q.rotor).static == pytest.approx(2.14 * 8e-6, rel=1e-9)


def test_propagated_intervals_match_a_monte_carlo():
    """Independent reference: 600 seeded noisy realisations of all runs; the sample covariance of W against the
    first-order propagation of the 1X covariances (within 20 %: the Monte Carlo's own scatter is ~6 %)."""
    rng = np.random.default_rng(251)
    noise = 0.05e-6
    a, u0, weights, r0, runs, cov = _linear_runs(rng, noise=noise)
    fit = fit_influence(r0, cov, runs, np.array([cov, cov]), weights)
    draws = []
    for _ in range(600):
        e = lambda z: z + noise * (rng.normal(size=z.shape) + 1j * rng.normal(size=z.shape))  # noqa: E731
        f = fit_influence(e(r0), cov, np.array([e(r) for r in runs]), np.array([cov, cov]), weights)
        w = f.correction
        draws.append([w[0].real, w[0].imag, w[1].real, w[1].imag])
    mc = np.cov(np.array(draws).T)
    np.testing.assert_allclose(np.sqrt(np.diag(fit.correction_cov)), np.sqrt(np.diag(mc)), rtol=0.2)


def test_a_trial_weight_below_its_noise_is_warned_about():
    """Hand: a 1 mg trial weight on A of ~0.3 m/(kg m) changes the 1X by ~1e-8 m against a 1 µm noise: below 3x."""
    rng = np.random.default_rng(252)
    a, u0, weights, r0, runs, cov = _linear_runs(rng, noise=1e-6)
    weights = [Weight(1e-6, 0.03, w.angle, w.plane) for w in weights]  # a milligram: a change far below the noise
    runs = np.array([r0 + a[:, k] * w.unbalance for k, w in enumerate(weights)])
    fit = fit_influence(r0, cov, runs, np.array([cov, cov]), weights)
    assert np.all(fit.trial_effect < 3.0)


def test_trials_in_the_same_plane_and_angle_are_refused():
    """The issue's bad input: two trial runs in one plane at one angle measure one direction (singular)."""
    rng = np.random.default_rng(253)
    a, u0, weights, r0, runs, cov = _linear_runs(rng)
    same = [Weight(0.5e-3, 0.03, 0.0), Weight(0.3e-3, 0.03, 0.0)]
    with pytest.raises(InputError, match="same plane .* at the same angle.*singular"):
        fit_influence(r0, cov, runs, np.array([cov, cov]), same)


def test_trials_at_one_angle_across_the_keyphasor_mark_are_refused():
    """359.9° and 0.1° are one direction (an angle is periodic in 360°): the pair is refused like two trials at
    one angle; 0° and 180° are two directions and pass the check."""
    rng = np.random.default_rng(254)
    a, u0, weights, r0, runs, cov = _linear_runs(rng)
    across = [Weight(0.5e-3, 0.03, math.radians(359.9)), Weight(0.3e-3, 0.03, math.radians(0.1))]
    with pytest.raises(InputError, match="same plane .* at the same angle"):
        fit_influence(r0, cov, runs, np.array([cov, cov]), across)
    from amb_validate.balance.influence import check_design

    check_design([Weight(0.5e-3, 0.03, 0.0), Weight(0.5e-3, 0.03, math.pi)])


def test_planes_the_probes_cannot_tell_apart_are_refused():
    """Two planes whose measured influence coefficients are parallel (a singular influence matrix)."""
    rng = np.random.default_rng(254)
    a, u0, weights, r0, runs, cov = _linear_runs(rng)
    a[:, 1] = 2.0 * a[:, 0]
    r0 = a @ u0
    runs = np.array([a @ (u0 + np.eye(2)[k] * w.unbalance) for k, w in enumerate(weights)])
    with pytest.raises(InputError, match="parallel.*singular"):
        fit_influence(r0, cov, runs, np.array([cov, cov]), weights)


def test_trial_design_groups_planes():
    """Hand: three weights in two planes give a 2x3 design with each weight in its plane's row."""
    planes, t = trial_design([Weight(1e-3, 0.03, 0.0, 0.1), Weight(1e-3, 0.03, 1.0, -0.1), Weight(1e-3, 0.03, 2.0, 0.1)])
    np.testing.assert_allclose(planes, [-0.1, 0.1])
    assert t.shape == (2, 3) and t[0, 1] != 0 and t[1, 0] != 0 and t[1, 2] != 0 and t[0, 0] == 0


@pytest.mark.parametrize("text, match", [("0:30:0", "zero"), ("-0.5:30:0", "negative"), ("0.5:0:0", "radius"),
                                         ("0.5:30", "G:MM:DEG"), ("a:30:0", "numbers"), ("0.5:30:nan", "finite")])
def test_weight_parsing_refuses_nonsense(text, match):
    """Bad input: zero, negative, no radius, missing fields, non-numbers, NaN: one clear InputError each."""
    with pytest.raises(InputError, match=match):
        Weight.parse(text)


def test_split_onto_positions_is_an_exact_vector_split():
    """Property (seeded): the two masses on neighbouring positions add up to the correction as vectors."""
    rng = np.random.default_rng(255)
    for _ in range(50):
        mass, angle, n = rng.uniform(1e-4, 1e-2), rng.uniform(0, 2 * math.pi), int(rng.integers(3, 37))
        first = rng.uniform(0, 2 * math.pi)
        parts = split_onto_positions(mass, angle, n, first)
        total = sum(m * np.exp(1j * a) for a, m in parts)
        assert total == pytest.approx(mass * np.exp(1j * angle), abs=1e-12 * mass)
        assert all(m >= 0 for _, m in parts)
        for a, _ in parts:  # on the grid of positions
            k = ((a - first) % (2 * math.pi)) / (2 * math.pi / n)
            assert abs(k - round(k)) < 1e-9
    assert split_onto_positions(1e-3, math.radians(60.0), 12) == [(pytest.approx(math.radians(60.0)), 1e-3)]


# --- ISO 21940-11 ---------------------------------------------------------------------------------------------

def test_permissible_unbalance_is_g_m_over_omega():
    """ISO 21940-11: U_per [g mm] = 1000 G m / ω; G2.5, 2.14 kg, 9000 r/min: 5.677 g mm (by hand)."""
    omega = 9000 * math.pi / 30
    assert permissible_unbalance(2.5, 2.14, omega) == pytest.approx(2.5 * 2.14 / omega * 1e-3, rel=1e-12)
    assert 1e6 * permissible_unbalance(2.5, 2.14, omega) == pytest.approx(5.6766, rel=1e-4)


def test_grade_series_and_parsing():
    """ISO 21940-11 Table 1: the grade series (ratio 2.5), and the smallest grade holding an e·ω."""
    assert iso21940.GRADES == (0.4, 1.0, 2.5, 6.3, 16.0, 40.0, 100.0, 250.0, 630.0, 1600.0, 4000.0)
    assert parse_grade("G2.5") == 2.5 and parse_grade("g 6.3") == 6.3 and parse_grade("16") == 16.0
    for bad in ("G3", "G2.5x", "", "Gnan"):
        with pytest.raises(InputError, match="not a balance quality grade"):
            parse_grade(bad)
    assert iso21940.smallest_grade(8.011) == 16.0 and iso21940.smallest_grade(6.3) == 6.3
    assert iso21940.smallest_grade(0.1) == 0.4 and iso21940.smallest_grade(5000.0) is None


def test_lever_rule_with_its_30_70_limits():
    """ISO 21940-11's lever rule U_per,A = U_per L_B/L, by hand, with the 30-70 % limits."""
    assert iso21940.plane_shares(-0.1, 0.1) == pytest.approx((0.5, 0.5))
    assert iso21940.plane_shares(-0.08, 0.12) == pytest.approx((0.6, 0.4))
    assert iso21940.plane_shares(-0.05, 0.15) == pytest.approx((0.7, 0.3))  # 0.75 kept within 70 %


def test_quality_of_a_static_and_of_a_couple_unbalance():
    """Hand: 18.19 g mm static on the 2.14 kg rotor at 9000 r/min is e·ω = 8.011 mm/s, half in each bearing plane,
    grade G16 met; a pure couple of 2000 g mm² (±10 g mm in planes ±100 mm) has no static part but 10 g mm in each."""
    omega = 9000 * math.pi / 30
    q = quality(Unbalance(18.19e-6 + 0j), mass=2.14, omega=omega, planes=(-0.1, 0.1), grade=2.5)
    assert q["e_omega_mm_s"] == pytest.approx(8.0110, rel=1e-4) and q["static_e_omega_mm_s"] == pytest.approx(8.0110, rel=1e-4)
    assert q["grade_met"] == "G16" and q["grade_ok"] is False
    assert [p["unbalance_kg_m"] for p in q["planes"]] == pytest.approx([9.095e-6, 9.095e-6])
    assert q["planes"][0]["permissible_kg_m"] == pytest.approx(0.5 * 5.6766e-6, rel=1e-4)
    c = quality(Unbalance(0j, 2e-6 + 0j), mass=2.14, omega=omega, planes=(-0.1, 0.1))
    assert c["static_e_omega_mm_s"] == 0.0
    assert [p["unbalance_kg_m"] for p in c["planes"]] == pytest.approx([10e-6, 10e-6])
    assert c["e_omega_mm_s"] == pytest.approx(1e3 * omega * 20e-6 / 2.14)


def test_the_after_correction_bound_is_the_95_percent_circle_of_the_correction():
    """Hand: a correction known to std σ per component (isotropic) leaves at most sqrt(χ²₂(0.95)) σ = 2.448 σ of
    unbalance in its plane with 95 % probability; one plane at the centre of mass is a static residual."""
    sigma = 1e-7
    bound = iso21940.residual_bound(np.diag([sigma**2, sigma**2]), [0.0])
    assert abs(bound.static) == pytest.approx(2.4477 * sigma, rel=1e-4) and bound.couple == 0
    two = iso21940.residual_bound(np.diag([sigma**2, sigma**2, 4 * sigma**2, 4 * sigma**2]), [-0.1, 0.1])
    u1, u2 = two.in_planes(-0.1, 0.1)
    assert abs(u1) == pytest.approx(2.4477 * sigma, rel=1e-4) and abs(u2) == pytest.approx(2 * 2.4477 * sigma, rel=1e-4)


# --- 1X vectors -----------------------------------------------------------------------------------------------

def _record(phasors, rpm0, rpm1=None, duration=0.2, fs=20000.0, noise=0.0, seed=0, keyphasor=True):
    """A common-data-model record of z = Re(X e^{jφ}) with φ of a constant speed or a linear ramp."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(duration * fs)) / fs
    w0 = rpm0 * math.pi / 30
    w1 = (rpm1 if rpm1 is not None else rpm0) * math.pi / 30
    phi = w0 * t + 0.5 * (w1 - w0) / duration * t**2 + 0.3
    z = np.real(np.asarray(phasors)[None, :] * np.exp(1j * phi)[:, None]) + noise * rng.normal(size=(t.size, 4))
    ds = xr.Dataset({"displacement": (("time", "plane", "axis"), z.reshape(-1, 2, 2), {"units": "m"})},
                    coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                    attrs={"sample_rate": fs, "source_file": "<synthetic>"})
    if keyphasor:
        ds["rotor_angle"] = ("time", phi)
    return ds


def test_one_x_recovers_a_known_phasor_and_its_noise():
    """Closed form: z = Re(X e^{jφ}) exactly; with white noise σ the component std is σ sqrt(2/N) (least squares
    of a sinusoid over whole revolutions), read from the fit's residual."""
    x = np.array([3e-6 - 2e-6j, 2e-6 + 3e-6j, 1e-6, -1e-6j])
    v = one_x(_record(x, 9000.0))
    np.testing.assert_allclose(v.phasors[0], x, atol=1e-15)
    assert v.speeds_rpm[0] == pytest.approx(9000.0, rel=1e-9)
    sigma = 0.2e-6
    noisy = one_x(_record(x, 9000.0, noise=sigma, seed=3))
    n = noisy.revolutions[0] * 20000.0 * 60 / 9000.0
    assert noisy.flat_std == pytest.approx(np.full(4, sigma * math.sqrt(2.0 / n)), rel=0.1)


def test_one_x_refuses_a_run_without_keyphasor_and_a_varying_speed():
    """A run-up of known constant 1X: refused as one steady run, taken at two given speeds exactly; a speed it does not reach refused."""
    with pytest.raises(NoKeyphasorError, match="no keyphasor"):
        one_x(_record(np.ones(4) * 1e-6, 9000.0, keyphasor=False), role="--trial 1")
    ramp = _record(np.ones(4) * 1e-6, 6000.0, 12000.0, duration=4.0)  # 1500 r/min per s
    with pytest.raises(InputError, match="speed runs from.*--speeds"):
        one_x(ramp)
    v = one_x(ramp, speeds_rpm=[7000.0, 11000.0])
    np.testing.assert_allclose(v.speeds_rpm, [7000.0, 11000.0], rtol=SPEED_BAND_CHECK)
    np.testing.assert_allclose(v.phasors, np.ones((2, 4)) * 1e-6, atol=1e-12)
    with pytest.raises(InputError, match="does not reach 14000"):
        one_x(ramp, speeds_rpm=[14000.0])


SPEED_BAND_CHECK = 0.005


# --- both routes on the closed-form pair (done-when) ---------------------------------------------------------

@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pair")
    ref, _ = cf.record(2501, folder, **cf.PAIR)
    trial, _ = cf.record(2502, folder, trial_weights=[cf.PAIR_TRIAL], **cf.PAIR)
    return ref, trial


@pytest.mark.filterwarnings("ignore::amb_validate.ident.InconsistentFilterWarning")
def test_both_routes_give_the_closed_form_correction(pair):
    """Done-when figures of issue 25 (the closed-form pair, made outside the project): 0.6063 g (±2 %) at 30 mm and
    300° (±2°) by the measured influence coefficients and by the model from the reference alone; e·ω 8.011 mm/s
    (±1 %).  Measured: 0.6045 g at 300.03° and 0.6062 g at 300.31°, e·ω 7.987 mm/s."""
    ref, trial = pair
    r = balance(ref, [(trial, Weight.parse("0.5:30:0"))], model=True, params=cf.params(), blocks=False)
    for route in ("influence", "model"):
        (row,) = r.routes[route]
        assert 1e3 * row["mass_kg"] == pytest.approx(0.6063, rel=0.02), route
        assert row["angle_deg"] == pytest.approx(300.0, abs=2.0), route
        assert row["radius_m"] == 0.03
        lo, hi = row["mass_interval_kg"]
        a_lo, a_hi = row["angle_interval_deg"]
        assert lo <= 0.60633e-3 <= hi and a_lo <= 300.0 <= a_hi, route  # the truth inside the 95 % intervals
    assert r.iso21940["e_omega_mm_s"] == pytest.approx(8.011, rel=0.01)
    assert r.iso21940["grade_met"] == "G16"
    # the model-only route, from the reference alone (no trial run)
    m = balance(ref, model=True, params=cf.params(), blocks=False, correction_radius=0.03)
    (row,) = m.corrections
    assert 1e3 * row["mass_kg"] == pytest.approx(0.6063, rel=0.02) and row["angle_deg"] == pytest.approx(300.0, abs=2.0)
    # the model's influence coefficients against the measured ones: the linear model is the closed form's
    assert r.comparison["relative_difference"] < 0.02


def test_the_predicted_residual_is_small_after_the_correction(pair):
    """The closed-form pair: R_0 + A W below 2 % of the reference 1X (noise), the trial far above its noise."""
    ref, trial = pair
    r = balance(ref, [(trial, Weight.parse("0.5:30:0"))], params=cf.params(), blocks=False)
    assert np.all(r.residual_fraction() < 0.02)
    assert r.influence.trial_effect[0] > 50  # 15 g mm against 18 g mm: far above the noise


def test_iso_21940_counts_the_blocks_that_turn_with_the_rotor(pair):
    """With assault blocks the rotating mass is the rotor's plus every block's (pinned in their holes, they turn
    with it): e·ω = ω U / m falls by m_r / (m_r + n m_b) against the same correction without blocks (the masses
    of paper.toml, the arithmetic by hand)."""
    ref, trial = pair
    p = cf.params()
    bare = balance(ref, [(trial, Weight.parse("0.5:30:0"))], params=p, blocks=False).iso21940
    fitted = balance(ref, [(trial, Weight.parse("0.5:30:0"))], params=p, blocks=True).iso21940
    rotating = p.rotor.mass + p.blocks.n_blocks * p.blocks.mass
    assert fitted["rotor_mass_kg"] == pytest.approx(rotating, rel=1e-12) and fitted["with_blocks"]
    assert fitted["e_omega_mm_s"] == pytest.approx(bare["e_omega_mm_s"] * p.rotor.mass / rotating, rel=1e-9)


def test_a_weak_trial_weight_is_warned(tmp_path):
    """A 2 mg trial weight (0.06 g mm) on the closed-form rotor changes the 1X by less than its noise."""
    ref, _ = cf.record(2511, tmp_path, **cf.PAIR)
    trial, _ = cf.record(2512, tmp_path, trial_weights=[(2e-6, 0.03, 0.0, 0.0)], **cf.PAIR)
    with pytest.warns(WeakTrialWarning, match="changed the 1X response by only"):
        r = balance(ref, [(trial, Weight.parse("0.002:30:0"))], params=cf.params(), blocks=False)
    assert r.warnings


def test_runs_at_different_speeds_are_refused(tmp_path):
    """The issue's bad input: a trial run at 9300 r/min against a reference at 9000 r/min, without --speeds."""
    ref, _ = cf.record(2521, tmp_path, **cf.PAIR)
    other = dict(cf.PAIR, rpm=9300.0)
    trial, _ = cf.record(2522, tmp_path, trial_weights=[cf.PAIR_TRIAL], **other)
    with pytest.raises(InputError, match="at one speed.*--speeds"):
        balance(ref, [(trial, Weight.parse("0.5:30:0"))], params=cf.params(), blocks=False)


def test_result_object_views(pair, tmp_path):
    """to_dataset, to_json (the interface keys), repr, HTML repr, save (the folder's files)."""
    import json

    ref, trial = pair
    r = balance(ref, [(trial, Weight.parse("0.5:30:0"))], params=cf.params(), blocks=False, grade=2.5, holes=(12, 0.0))
    doc = json.loads(r.to_json())
    assert {"plane", "mass_kg", "radius_m", "angle_deg", "mass_interval_kg", "angle_interval_deg"} <= set(doc["corrections"][0])
    assert "e_omega_mm_s" in doc["iso21940"] and doc["iso21940"]["requested_grade"] == "G2.5"
    split = doc["corrections"][0]["split"]  # 300.02°: just past the hole at 300°, nearly all of it there
    assert [s["position"] for s in split] == [10, 11] and split[0]["mass_kg"] > 100 * split[1]["mass_kg"]
    ds = r.to_dataset()
    assert "reference_real" in ds and "influence_influence_real" in ds
    assert "<BalanceResult influence route" in repr(r) and "<table>" in r._repr_html_()
    written = r.save(tmp_path / "report")
    assert {p.name for p in written.values()} == {"balance.json", "balance.nc", "balance_polar.png", "balance.txt",
                                                  "report.html"}
    html = written["html"].read_text()
    assert "data:image/png;base64," in html and "http" not in html.split("<h2>Provenance")[0]


def test_a_runs_keyphasor_phase_error_is_common_to_its_probes():
    """One keyphasor times every probe of a run: its phase error δ (variance kp_var per speed) turns all of the
    run's vectors at a speed together, X e^{−jδ}.  Reference: a 20 000-draw Monte Carlo of that rotation (plus
    each fit's own independent noise): its covariance of the stacked (Re, Im) parts is OneX.full_cov's, the
    probes' cross terms included (not the independent blocks a per-probe treatment would give)."""
    from amb_validate.balance.vectors import OneX

    rng = np.random.default_rng(12)
    phasors = np.array([[2e-6 * np.exp(0.3j), 1e-6 * np.exp(-1.2j), 3e-6 * np.exp(2.0j)],
                        [4e-6 * np.exp(1.0j), 2e-6 * np.exp(0.1j), 1e-6 * np.exp(-2.5j)]])
    noise = 2e-8
    cov = np.broadcast_to(noise**2 * np.eye(2), phasors.shape + (2, 2)).copy()
    kp_var = np.array([0.01**2, 0.03**2])  # [rad²] per speed
    onex = OneX(source="x", channels=("left.x", "left.y", "right.x"), channel_index=np.arange(3),
                speeds_rpm=np.array([3000.0, 6000.0]), requested_rpm=np.array([3000.0, 6000.0]), phasors=phasors,
                cov=cov, revolutions=np.array([10, 10]), windows=[(0.0, 1.0)] * 2, kp_bound=np.zeros(2),
                kp_var=kp_var)
    n = 20000
    delta = rng.normal(0.0, 1.0, (n, 2, 1)) * np.sqrt(kp_var)[None, :, None]
    draws = phasors[None] * np.exp(-1j * delta) + noise * (rng.standard_normal((n,) + phasors.shape)
                                                           + 1j * rng.standard_normal((n,) + phasors.shape))
    flat = np.stack([draws.real, draws.imag], axis=-1).reshape(n, -1)
    mc = np.cov(flat, rowvar=False)
    full = onex.full_cov()
    scale = np.max(np.abs(full))
    np.testing.assert_allclose(full, mc, rtol=0, atol=0.05 * scale)
    # the probes at one speed correlate; speeds do not
    assert np.max(np.abs(full[6:8, 8:10])) > 0.1 * scale and np.all(full[:6, 6:] == 0.0)


def _common_phase_cov(x, var, noise):
    """(2n, 2n) covariance of the (Re, Im) parts of a run's 1X ``x`` (n,) rotated by one phase error of variance
    ``var`` [rad²] for all its probes (first order: along j X) plus independent noise of std ``noise`` [m]."""
    tangent = np.column_stack([-x.imag, x.real]).reshape(-1)
    return noise**2 * np.eye(2 * x.size) + var * np.outer(tangent, tangent)


def test_the_correction_interval_carries_each_runs_common_keyphasor_phase_error():
    """A run's keyphasor turns all its probes' 1X together (one phase error per run, independent between runs).
    Reference: a 3000-draw seeded Monte Carlo of that process (every run's vectors rotated by its own
    δ ~ N(0, 0.02²) rad, plus a small independent noise), the correction recomputed for each draw: its sample
    covariance against the first-order propagation of the runs' full (2n, 2n) covariances, within 15 % (the
    Monte Carlo's own scatter ~3 %); the probes' cross terms dropped would move it by far more.  And the trial
    effect divides by the noise of R_k − R_0 of independent runs, E|n_0|² + E|n_k|² = tr cov_0 + tr cov_k (by hand)."""
    rng = np.random.default_rng(253)
    a, u0, weights, r0, runs, _cov = _linear_runs(rng)
    var, noise = 0.02**2, 1e-9
    cov0 = _common_phase_cov(r0, var, noise)
    covs = [_common_phase_cov(r, var, noise) for r in runs]
    fit = fit_influence(r0, cov0, runs, covs, weights)
    draws = []
    for _ in range(3000):
        e = lambda z: (z * np.exp(-1j * rng.normal(0.0, math.sqrt(var)))  # noqa: E731
                       + noise * (rng.normal(size=z.shape) + 1j * rng.normal(size=z.shape)))
        w = fit_influence(e(r0), cov0, np.array([e(r) for r in runs]), covs, weights).correction
        draws.append([w[0].real, w[0].imag, w[1].real, w[1].imag])
    mc = np.cov(np.array(draws).T)
    np.testing.assert_allclose(np.sqrt(np.diag(fit.correction_cov)), np.sqrt(np.diag(mc)), rtol=0.15)
    # the trial effect: a reference run ten times noisier than the trial runs
    noisy0 = np.eye(2 * r0.size) * (10 * noise) ** 2
    quiet = [np.eye(2 * r0.size) * noise**2 for _ in runs]
    effect = fit_influence(r0, noisy0, runs, quiet, weights).trial_effect
    by_hand = [np.linalg.norm(r - r0) / math.sqrt(2 * r0.size * (100 + 1) * noise**2) for r in runs]
    np.testing.assert_allclose(effect, by_hand, rtol=1e-12)


def test_turning_the_keyphasor_mark_by_a_quarter_turn_changes_nothing_but_the_vectors_angles():
    """Where the keyphasor mark sits on the shaft is arbitrary: moving it by 90° multiplies every 1X vector by j
    and turns each (Re, Im) covariance with it (the variances of Re and Im swap).  The correction W is then the
    same (A and R_0 both turn by j), and so are χ²/dof and the condition number (reference: this invariance, on
    anisotropic noise: Re 2× the std of Im on some probes, the reverse on others)."""
    rng = np.random.default_rng(2531)
    a, u0, weights, r0, runs, _ = _linear_runs(rng, n=4)
    sd = np.array([[2e-8, 1e-8], [1e-8, 2e-8], [3e-8, 1e-8], [1e-8, 1e-8]])  # (probe, Re/Im) std [m]
    cov = np.zeros((4, 2, 2))
    cov[:, 0, 0], cov[:, 1, 1] = sd[:, 0] ** 2, sd[:, 1] ** 2
    noisy = lambda z: z + sd[:, 0] * rng.standard_normal(4) + 1j * sd[:, 1] * rng.standard_normal(4)  # noqa: E731
    r0, runs = noisy(r0), np.array([noisy(r) for r in runs])
    turned_cov = cov[:, ::-1, ::-1].copy()  # R C Rᵀ for the quarter turn: the variances swap
    fit = fit_influence(r0, cov, runs, np.array([cov, cov]), weights)
    turned = fit_influence(1j * r0, turned_cov, 1j * runs, np.array([turned_cov, turned_cov]), weights)
    assert fit.chi2_dof > 0.01  # four probes, two planes: a residual to judge
    np.testing.assert_allclose(turned.correction, fit.correction, rtol=1e-9)
    np.testing.assert_allclose(turned.residual, 1j * fit.residual, rtol=1e-9, atol=1e-20)
    assert turned.chi2_dof == pytest.approx(fit.chi2_dof, rel=1e-9)
    assert turned.condition == pytest.approx(fit.condition, rel=1e-9)


def test_a_whole_number_of_samples_per_revolution_gives_the_uniform_rounding_as_the_runs_phase_variance(tmp_path):
    """At 120 samples per revolution (12 000 r/min, 24 kHz) every step edge sits at the same place in its sample
    interval, so the run's keyphasor phase error is one unknown offset within ±½ sample: a uniform error of
    variance (ω Δt/2)²/3 = ω² Δt²/12 (by hand; the events' random scatter, 2e-8 s, adds 1e-6 of it).  Reference:
    that closed form and the bound ω Δt/2 itself (the closed-form recording of tests/closed_form_records.py)."""
    ds, _truth = cf.record(7, tmp_path, rpm=12000.0, sample_rate=24000.0, duration=0.2)
    onex = one_x(ds)
    omega, dt = 12000.0 * math.pi / 30.0, 1.0 / 24000.0
    assert onex.kp_bound[0] == pytest.approx(omega * dt / 2, rel=1e-3)
    assert onex.kp_var[0] == pytest.approx((omega * dt) ** 2 / 12, rel=1e-2)
