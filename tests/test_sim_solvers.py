"""Solver variants of the simulator (sim/kernels.py, sim/simulate.py): classic fixed-step RK4, the
"ode45-like" DOPRI5 modes (uniform tolerances, max-norm error test, no contact-event location).

References: the matrix exponential of the linear closed loop (closed form), the converged default
DOPRI5 (a second implementation), an independent re-computation of one DOPRI5 error estimate in numpy
(what a uniform tolerance and the two norms mean), and bit-identity of single and batch runs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from amb_validate.errors import ParameterError, SolverError
from amb_validate.model import frequency_response as fr
from amb_validate.model.contact import initial_state, state_layout
from amb_validate.model.params import load_params
from amb_validate.sim import kernels as K
from amb_validate.sim import option_codes, pack_params, simulate, simulate_batch, solver_settings, tolerance_vectors
from amb_validate.study.readings import apply_reading

PARAMS = load_params()
OMEGA = PARAMS.speed


def _linear_free_vibration():
    """Blocks, unbalance and gravity off, rotor displaced, tilted and moving: y(t) = expm(A t) y0."""
    p = PARAMS.replace(rotor__unbalance_eccentricity=0.0, rotor__gravity=(0.0, 0.0),
                       rotor__initial_displacement=(2e-5, -1e-5, -1.5e-5, 5e-6))
    y0 = initial_state(p, omega=OMEGA, blocks=False)
    y0[4:8] = [1e-3, -2e-3, 0.05, -0.03]
    return p, y0


def _expm_solution(p, y0, t):
    from scipy.linalg import expm

    a = fr.state_matrix(p, OMEGA)
    return np.array([expm(a * ti) @ y0 for ti in t])


@pytest.mark.parametrize("on_grid", [True, False])
def test_rk4_is_fourth_order_against_the_matrix_exponential(on_grid):
    """Halving h divides the error by 16 (between 14 and 18.5 for h = 40 … 5 µs, where the error is far
    above rounding).  on_grid=False puts the samples between step ends: the cubic Hermite output then
    carries the same order (measured ratios 16.2–17.0)."""
    p, y0 = _linear_free_vibration()
    t = np.linspace(0.0, 0.004, 11)
    if not on_grid:
        t[1:] += 0.37e-6 * np.arange(1, 11)
    exact = _expm_solution(p, y0, t)
    scale = np.abs(exact[:, :4]).max(axis=0)
    errors = []
    for h in (40e-6, 20e-6, 10e-6, 5e-6):
        r = simulate(p, t_out=t, blocks=False, y0=y0, solver="rk4", step=h)
        assert r.stats["steps"] == math.ceil(t[-1] / h - 1e-9)
        assert r.stats["rhs_evaluations"] == 4 * r.stats["steps"] + 1
        errors.append(np.max(np.abs(r.states[:, :4] - exact[:, :4]) / scale))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 14.0) & (ratios < 18.5)), (errors, ratios)
    assert errors[-1] < 1e-10


def test_rk4_stability_limit_is_the_closed_form_of_the_method():
    """|R(iz)| of classic RK4 (R(w) = 1 + w + w²/2 + w³/6 + w⁴/24) is 1 at z = 2√2 and > 1 above: the
    bound h·ω_c < 2√2 quoted in the kernels' docstring.  Then a run with the blocks pinned (≈ 70 kHz
    contact) at 0.8× that step stays bounded and at 2× it diverges (a SolverError, not a silent number)."""
    def amp(z):
        w = 1j * z
        return abs(1 + w + w**2 / 2 + w**3 / 6 + w**4 / 24)

    assert amp(2 * math.sqrt(2)) == pytest.approx(1.0, abs=1e-12)
    assert amp(2.8) < 1.0 < amp(2.86)
    from amb_validate.model.contact import pinned_offset

    bl = PARAMS.blocks
    w_c = math.sqrt(K.HERTZ_EXPONENT * bl.contact_stiffness * pinned_offset(bl, OMEGA) ** (1 / 9) / bl.mass)
    h_limit = 2 * math.sqrt(2) / w_c
    assert 5e-6 < h_limit < 8e-6
    ok = simulate(PARAMS, t_end=0.01, solver="rk4", step=0.8 * h_limit)
    assert ok.stats["impacts"] == 0  # the blocks stay pinned, as in the converged run
    with pytest.raises(SolverError, match="non-finite"):
        simulate(PARAMS, t_end=0.01, solver="rk4", step=2.0 * h_limit)


@pytest.mark.parametrize("reading, t_end, bound", [("physical", 0.01, 1e-9), ("paper_literal", 0.02, 1e-6)])
def test_rk4_and_dopri5_agree_with_blocks(reading, t_end, bound):
    """Small RK4 step vs the tight default DOPRI5 (rtol 1e-10): the same left/right displacements within
    `bound` of the p-p (measured: 4e-10 at h = 1 µs pinned; 1.1e-7 at h = 0.125 µs with the impacts of
    fixed holes, where the reference's own error sets the floor) and the same number of impacts ± a few
    grazing micro-contacts.  RK4 integrates the Hertz block model, so the reference is DOPRI5's Hertz model."""
    p = apply_reading(PARAMS, reading)
    p = p.replace(options=p.options.replace(block_model="hertz"))
    ref = simulate(p, t_end=t_end, rtol=1e-10, atol=1e-14)
    h = 1e-6 if reading == "physical" else 0.125e-6
    r = simulate(p, t_end=t_end, solver="rk4", step=h)
    pp = np.ptp(ref.displacement[:, 0, 0])
    assert np.max(np.abs(r.displacement - ref.displacement)) < bound * pp
    assert abs(r.stats["impacts"] - ref.stats["impacts"]) <= 0.1 * ref.stats["impacts"] + 1


def test_events_off_converges_to_events_on():
    """Without contact-event location DOPRI5 steps over the contact kinks, so it converges more slowly,
    but to the same answer: at rtol 1e-9 within 1e-6 of the p-p of the event-located run, and 20× closer
    than at rtol 1e-5 (measured 8.5e-6 → 9.6e-8 on the paper-literal reading, 76–82 impacts)."""
    p = apply_reading(PARAMS, "paper_literal")
    ref = simulate(p, t_end=0.02, rtol=1e-10, atol=1e-14)
    pp = np.ptp(ref.displacement[:, 0, 0])
    errs = []
    for tol in (1e-5, 1e-9):
        r = simulate(p, t_end=0.02, rtol=tol, atol=tol * 1e-3, tolerance_scaling="ode45", events=False)
        assert r.solver.events is False and r.stats["event_cuts"] == 0
        assert r.stats["impacts"] > 50  # impacts are still logged, from sign changes of δ
        errs.append(np.max(np.abs(r.displacement - ref.displacement)) / pp)
    assert errs[1] < 1e-6 and errs[1] < errs[0] / 20, errs


def test_default_option_codes_keep_todays_stepper():
    """Zero in the new slots is the default stepper, so opts built as zeros elsewhere keep it."""
    o = option_codes(PARAMS.options, n_blocks=8)
    assert len(o) == K.N_OPTS
    assert o[K.O_EVENTS] == K.EVENTS_ON == 0 and o[K.O_ERROR_NORM] == K.NORM_RMS == 0
    o = option_codes(PARAMS.options, n_blocks=8, events=False, error_norm="max")
    assert o[K.O_EVENTS] == K.EVENTS_OFF and o[K.O_ERROR_NORM] == K.NORM_MAX


def test_uniform_tolerance_vectors_are_plain_numbers_per_component():
    """'uniform'/'ode45': every state component gets the same rtol and the same atol in its own SI unit
    (as MATLAB's AbsTol), unlike 'scaled' (velocities atol·ω, blocks without a relative part, ...)."""
    for scaling in ("uniform", "ode45"):
        r, a = tolerance_vectors(PARAMS, omega=OMEGA, blocks=True, rtol=1e-3, atol=1e-6, scaling=scaling)
        assert r.shape == a.shape == (state_layout(PARAMS).n_state,)
        assert np.all(r == 1e-3) and np.all(a == 1e-6)
    r, a = tolerance_vectors(PARAMS, omega=OMEGA, blocks=True, rtol=1e-3, atol=1e-6)
    assert a[4] == pytest.approx(1e-6 * OMEGA) and np.all(r[8:] == 0.0)
    with pytest.raises(ParameterError, match="tolerance scaling"):
        tolerance_vectors(PARAMS, omega=OMEGA, blocks=True, rtol=1e-3, atol=1e-6, scaling="per-unit")


def _dopri5_error_components(p, opts, y, h):
    """The embedded error estimate h·Σ E_i k_i of one DOPRI5 step, recomputed in numpy from rhs_once."""
    a = [[], [K.A21], [K.A31, K.A32], [K.A41, K.A42, K.A43], [K.A51, K.A52, K.A53, K.A54],
         [K.A61, K.A62, K.A63, K.A64, K.A65]]
    c = [0.0, K.C2, K.C3, K.C4, K.C5, 1.0]
    ks = []
    for i in range(6):
        yi = y + h * sum(aij * kj for aij, kj in zip(a[i], ks))
        ks.append(K.rhs_once(c[i] * h, yi, p, opts))
    y_new = y + h * (K.A71 * ks[0] + K.A73 * ks[2] + K.A74 * ks[3] + K.A75 * ks[4] + K.A76 * ks[5])
    k7 = K.rhs_once(h, y_new, p, opts)
    e = h * (K.E1 * ks[0] + K.E3 * ks[2] + K.E4 * ks[3] + K.E5 * ks[4] + K.E6 * ks[5] + K.E7 * k7)
    return e, y_new


def test_error_norms_mean_what_their_codes_say():
    """One trial step with rtol = 0: the RMS test accepts iff sqrt(mean (e_i/atol)²) <= 1, the ode45
    (max-norm) test iff max |e_i|/atol <= 1.  With atol between the two norms of the recomputed error,
    the RMS kernel takes the step at once and the max-norm kernel rejects it first."""
    p, y0 = _linear_free_vibration()
    packed = pack_params(p, omega=OMEGA, blocks=False)
    h = 2e-4
    e, _ = _dopri5_error_components(packed, option_codes(p.options, n_blocks=0), y0, h)
    rms, mx = np.sqrt(np.mean(e**2)), np.max(np.abs(e))
    assert mx > 2.0 * rms  # the error is uneven across components, so the norms differ
    atol = math.sqrt(rms * mx)
    rejected = {}
    for norm in ("rms", "max"):
        opts = option_codes(p.options, n_blocks=0, error_norm=norm)
        n = len(y0)
        status, _ys, stats, *_ = K.integrate_one(y0, packed, opts, 0.0, np.array([0.0, h]), np.zeros(n),
                                                 np.full(n, atol), h, h, 1000, np.arange(n, dtype=np.int64), 1)
        assert status == K.OK
        rejected[norm] = int(stats[K.S_REJECTED])
    assert rejected["rms"] == 0 and rejected["max"] >= 1


@pytest.mark.parametrize("kw", [dict(solver="rk4", step=2e-6),
                                dict(rtol=1e-4, atol=1e-7, tolerance_scaling="ode45", events=False)])
def test_batch_equals_single_runs_for_the_new_solvers(kw):
    """simulate_batch (prange) reproduces simulate bit for bit (RK4 in chunks of whole steps)."""
    p = apply_reading(PARAMS, "paper_literal")
    runs = [p, p.replace(blocks__pitch_radius=0.025)]
    b = simulate_batch(runs, t_end=0.012, **kw)
    for i, pr in enumerate(runs):
        r = simulate(pr, t_end=0.012, **kw)
        np.testing.assert_array_equal(b.displacement[i], r.displacement)
        assert b.stats[i]["impacts"] == r.stats["impacts"]
    assert np.all(b.status == 0)


def test_batch_keeps_diverged_members_when_asked():
    """errors='keep': a member diverging (RK4 far above its stability limit) is returned with its
    message and NaN after the failure; the others are untouched.  errors='raise' (default) raises."""
    p = PARAMS
    b = simulate_batch([p, p], t_end=0.004, solver="rk4", step=2e-5, errors="keep")
    assert np.all(b.status == K.NONFINITE) and "non-finite" in b.failures[0]
    assert np.isnan(b.displacement[0, -1]).all() and np.isfinite(b.displacement[0, 0]).all()
    with pytest.raises(SolverError):
        simulate_batch([p], t_end=0.004, solver="rk4", step=2e-5)
    good = simulate_batch([p], t_end=0.004, blocks=False, solver="rk4", step=2e-5, errors="keep")
    assert good.failures == [None] and np.isfinite(good.displacement).all()


def test_dataset_records_the_solver():
    r = simulate(PARAMS, t_end=0.002, blocks=False, solver="rk4", step=1e-5)
    ds = r.to_dataset()
    assert ds.attrs["solver_method"] == "rk4" and ds.attrs["solver_step"] == 1e-5
    assert "Runge-Kutta 4" in ds.attrs["solver"]
    d = simulate(PARAMS, t_end=0.002, blocks=False, tolerance_scaling="ode45", events=False).to_dataset()
    assert d.attrs["solver_events"] == 0 and d.attrs["solver_tolerance_scaling"] == "ode45"


@pytest.mark.parametrize("kw, match", [
    (dict(step=1e-6), "fixed step of solver='rk4'"),
    (dict(solver="rk4"), "needs step"),
    (dict(solver="rk4", step=1e-6, tolerance_scaling="uniform"), "no tolerances"),
    (dict(solver="rk4", step=1e-6, events=True), "no contact-event location"),
    (dict(solver="rk4", step=0.0), "positive time"),
    (dict(solver="rk4", step=float("nan")), "positive time"),
    (dict(solver="rk4", step="1us"), "must be a time"),
    (dict(solver="rk4", step=1.0), "longer than the simulated time"),
    (dict(solver="rk4", step=1e-9, max_steps=1000), "max_steps"),
    (dict(solver="euler"), "unknown solver"),
    (dict(tolerance_scaling="matlab"), "unknown tolerance_scaling"),
])
def test_bad_solver_arguments_are_parameter_errors(kw, match):
    with pytest.raises(ParameterError, match=match):
        simulate(PARAMS, t_end=0.01, blocks=False, **kw)


def test_solver_settings_defaults():
    s = solver_settings()
    assert (s.method, s.step, s.tolerance_scaling, s.events, s.error_norm) == ("dopri5", None, "scaled", True, "rms")
    assert solver_settings(tolerance_scaling="ode45").error_norm == "max"
    assert solver_settings("rk4", step=1e-6, events=False).events is False


def _fixed_step(method, p, y0, h, n_steps):
    """Run a method at the constant step h (DOPRI5/RKF45 with a huge atol: every step accepted, h = h_max)."""
    packed = pack_params(p, omega=OMEGA, blocks=False)
    packed[K.P_BACKUP] = 0.0  # a method test: no touchdown stop when a pumped mode grows past the clearance
    opts = option_codes(p.options, n_blocks=0)
    n = len(y0)
    t_end = n_steps * h
    t_out = np.arange(n_steps + 1) * h
    t_out[-1] = t_end
    idx = np.arange(n, dtype=np.int64)
    stats, ys, y_end = np.zeros(K.N_STATS), np.zeros((len(t_out), n)), np.zeros(n)
    log = (np.zeros(1), np.zeros(1, np.int64), np.zeros(1), -np.ones(0, np.int64))
    if method == "rk4":
        status = K.integrate_rk4(y0, packed, opts, 0.0, t_end, h, 0, n_steps, t_out, idx, ys, *log, stats, y_end)
    else:
        core = K.integrate_core if method == "dopri5" else K.integrate_rkf45
        status = core(y0, packed, opts, 0.0, t_end, 0.0, t_out, np.zeros(n), np.full(n, 1e30), h, h, 10**6, idx,
                      ys, *log, stats, y_end)
    assert status == K.OK and stats[K.S_STEPS] == n_steps
    return t_out, ys, packed


def _stability_function(method, z):
    w = 1j * z
    r = 1 + w + w**2 / 2 + w**3 / 6 + w**4 / 24
    if method == "dopri5":
        r += w**5 / 120 + w**6 / 600
    elif method == "rkf45":
        r += w**5 / 104
    return abs(r)


@pytest.mark.parametrize("method", ["rk4", "dopri5", "rkf45"])
@pytest.mark.parametrize("z", [0.5, 1.0, 1.5, 2.0])
def test_undamped_energy_changes_by_the_stability_function_per_step(method, z):
    """Eq. 6 spring (no damping), no forcing, pure translation: one mode ω = sqrt(2 K_d/m_r).  A step
    of a Runge–Kutta method multiplies the mode by R(h·A), so the exact system's energy changes by
    |R(iz)|² per step, z = h·ω: RK4 drains it, DOPRI5 (z ≳ 0.9) and Fehlberg's 4th-order solution pump
    it (the mechanism by which loose steps inflate an undamped free vibration).  Closed form, 400 steps."""
    p = load_params(options={"amb_force_law": "dynamic_stiffness"}).replace(
        rotor__unbalance_eccentricity=0.0, rotor__gravity=(0.0, 0.0), rotor__initial_displacement=(1e-5, 0, 1e-5, 0))
    y0 = initial_state(p, omega=OMEGA, blocks=False)
    k2 = 2.0 * pack_params(p, omega=OMEGA, blocks=False)[K.P_KDYN]
    w = math.sqrt(k2 / p.rotor.mass)
    _t, ys, _p = _fixed_step(method, p, y0, z / w, 400)
    energy = 0.5 * p.rotor.mass * ys[:, 4] ** 2 + 0.5 * k2 * ys[:, 0] ** 2
    measured = math.log(energy[-1] / energy[0]) / (2 * 400)
    assert measured == pytest.approx(math.log(_stability_function(method, z)), rel=1e-3)


def test_rkf45_is_fourth_order_at_fixed_steps():
    """Fehlberg's pair advancing the 4th-order solution: halving h divides the error by ≈ 16."""
    p, y0 = _linear_free_vibration()
    errors = []
    for h in (40e-6, 20e-6, 10e-6):
        t, ys, _ = _fixed_step("rkf45", p, y0, h, int(round(0.004 / h)))
        exact = _expm_solution(p, y0, t[::int(round(4e-4 / h))])
        got = ys[::int(round(4e-4 / h))]
        errors.append(np.max(np.abs(got[:, :4] - exact[:, :4]) / np.abs(exact[:, :4]).max(axis=0)))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 14.0) & (ratios < 18.5)), (errors, ratios)


def test_rkf45_converges_to_dopri5_and_batch_equals_single():
    p = apply_reading(PARAMS, "paper_literal")
    ref = simulate(p, t_end=0.02, rtol=1e-10, atol=1e-14)
    r = simulate(p, t_end=0.02, solver="rkf45", rtol=1e-9, atol=1e-12, tolerance_scaling="ode45")
    assert r.solver.method == "rkf45" and "Fehlberg" in r.to_dataset().attrs["solver"]
    pp = np.ptp(ref.displacement[:, 0, 0])
    assert np.max(np.abs(r.displacement - ref.displacement)) < 1e-6 * pp
    b = simulate_batch([p, p], t_end=0.02, solver="rkf45", rtol=1e-4, atol=1e-7, tolerance_scaling="ode45")
    s = simulate(p, t_end=0.02, solver="rkf45", rtol=1e-4, atol=1e-7, tolerance_scaling="ode45")
    np.testing.assert_array_equal(b.displacement[0], s.displacement)
    with pytest.raises(ParameterError, match="no contact-event location"):
        simulate(p, t_end=0.01, solver="rkf45", events=True)
    with pytest.raises(ParameterError, match="fixed step"):
        simulate(p, t_end=0.01, solver="rkf45", step=1e-6)
