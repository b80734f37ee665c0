"""The hybrid block model (issue 13) against its references: the full Hertz model (block_model="hertz",
which must itself be bit-identical to main's, a labelled golden file), the pinned added-mass closed form,
the momentum book, the one-DOF impact, and ensemble statistics of rattling blocks.

Each test names its reference and the bug it guards (docs/model_equations.md, "Hybrid block model").
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from amb_validate.errors import ParameterError
from amb_validate.model.contact import initial_state, state_layout
from amb_validate.model.params import ModelOptions, load_params
from amb_validate.sim import kernels as K
from amb_validate.sim import simulate
from amb_validate.sim.simulate import BlockModelFallbackWarning, advance_states, pack_params

PARAMS = load_params()
HERTZ = {"block_model": "hertz"}
GOLDEN = Path(__file__).parent / "data" / "hertz_golden.npz"


# ---- the option ------------------------------------------------------------------------------------


def test_hybrid_is_the_default_and_unknown_values_are_one_clear_error():
    assert ModelOptions().block_model == "hybrid" == PARAMS.options.block_model  # paper.toml [options]
    with pytest.raises(ParameterError, match="block_model = 'stiff' is not one of 'hybrid', 'hertz'"):
        PARAMS.options.replace(block_model="stiff")
    with pytest.raises(ParameterError, match="block_model"):
        load_params(options={"block_model": "Hybrid"})


def test_hertz_option_is_bit_identical_to_main():
    """Reference: tests/data/hertz_golden.npz, made on main (e22e403) before the hybrid model existed
    (tests/data/make_hertz_golden.py).  block_model="hertz" must give the same numbers bit for bit: pinned
    and rattling blocks, a centred start with impacts, the PID law, a speed ramp, RKF45, RK4, the batch
    kernel and the Kalman filter's advance kernel.  Fails on any change of the Hertz path (e.g. the
    pinned branch leaking into it, or the error test's relative tolerances changed for free blocks)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_hertz_golden", GOLDEN.with_name("make_hertz_golden.py"))
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    golden = np.load(GOLDEN)
    now = gen.run_cases()
    assert set(now) == set(golden.files)
    for name in golden.files:
        np.testing.assert_array_equal(now[name], golden[name], err_msg=name)


# ---- physical scenario: 12 000 r/min, 0.1 s, blocks pinned ------------------------------------------


@pytest.fixture(scope="module")
def physical_runs():
    return {"none": simulate(PARAMS, blocks=False, progress=False),
            "hertz": simulate(PARAMS, options=HERTZ, progress=False, outputs=("contact_force",)),
            "hybrid": simulate(PARAMS, progress=False, outputs=("contact_force",))}


def test_physical_scenario_matches_the_hertz_model(physical_runs):
    """Reference: the Hertz model (eqs. 21-23 at all times).  Left-x trace within 0.5 % of the no-block
    p-p at every sample (measured: 2.4e-6 of it) and the p-p reduction within 0.05 points (measured 2e-5
    points).  Dropping the added-mass term does not show here (the four blocks of a plane cancel to first
    order at 12 000 r/min): the momentum book and the as-printed closed form below guard it."""
    x0 = physical_runs["none"].displacement[:, 0, 0]
    xh = physical_runs["hertz"].displacement[:, 0, 0]
    xy = physical_runs["hybrid"].displacement[:, 0, 0]
    assert np.max(np.abs(xy - xh)) <= 0.005 * np.ptp(x0)
    red_h = 1 - np.ptp(xh) / np.ptp(x0)
    red_y = 1 - np.ptp(xy) / np.ptp(x0)
    assert abs(red_y - red_h) <= 0.0005
    st = physical_runs["hybrid"].stats
    assert st["releases"] == 0 and st["captures"] == 0 and st["impacts"] == 0  # pinned from the start
    assert physical_runs["hybrid"].to_dataset().attrs["block_model"] == "hybrid"


def test_pinned_contact_force_is_hertz_mean_force_and_slaves_the_penetration(physical_runs):
    """Reference: the Hertz model's contact force, averaged over whole revolutions (its 70 kHz ringing,
    std 0.24 N, averages out): the hybrid model's constraint force agrees per block to 1e-3 (measured
    3e-4: the Hertz force read at the samples is biased low by its dense output, δ ≈ 0.2 µm taken from
    block positions of 21 mm interpolated to their 1 nm tolerance — from its velocity samples at 2 MHz,
    m_s a·n, the Hertz dynamics give the hybrid value to 1e-6).  The penetration is δ_s(F_n) =
    (F_n/K_s)^(9/10) at every sample to 1 % of δ_s: fails without the projection onto the constraint (the
    radial drift is then not removed) or with the penetration not slaved to the force."""
    hyb = physical_runs["hybrid"]
    t = hyb.time
    whole = t <= t[-1] - (t[-1] % (2 * math.pi / hyb.omega))  # whole revolutions
    fy = hyb.to_dataset()["contact_force"].values[whole].mean(axis=0)
    fh = physical_runs["hertz"].to_dataset()["contact_force"].values[whole].mean(axis=0)
    np.testing.assert_allclose(fy, fh, rtol=1e-3)
    delta, fn, _fa = hyb._forces()
    ds = (fn / PARAMS.blocks.contact_stiffness) ** 0.9
    np.testing.assert_allclose(delta, ds, rtol=1e-2)


def _momentum_book(r):
    """(largest |book error| [N s], impulse scale [N s]) of a run with blocks: the change of the linear momentum
    m_r v_o + m_s Σ v_k against the impulse of the external forces Σ F_amb + unbalance + gravity (the contact
    forces are internal with the physical reaction), integrated over the samples (trapezoid)."""
    p = r.params
    lay = state_layout(p)
    y = r.states
    rot, bl = p.rotor, p.blocks
    mom = rot.mass * y[:, 4:6] + bl.mass * y[:, lay.block_vel].reshape(len(r.time), -1, 2).sum(axis=1)
    fa = r.to_dataset()["amb_force"].values  # (t, plane, axis)
    phi = r.omega * r.time + rot.unbalance_phase
    weight = rot.mass + (bl.n_blocks * bl.mass if p.options.block_gravity else 0.0)
    force = fa.sum(axis=1) + rot.mass * rot.unbalance_eccentricity * r.omega**2 * np.column_stack(
        [np.cos(phi), np.sin(phi)]) + weight * np.asarray(rot.gravity)
    impulse = np.concatenate([np.zeros((1, 2)), np.cumsum(0.5 * (force[1:] + force[:-1]) * np.diff(r.time)[:, None],
                                                         axis=0)])
    return float(np.max(np.abs(mom - mom[0] - impulse))), float(np.max(np.abs(impulse)))


def test_pinned_blocks_book_linear_momentum():
    """Reference: Newton's second law for rotor + blocks, whose contact forces are internal (physical
    reaction): d/dt [m_r v_o + m_s Σ v_k] = Σ F_amb + unbalance + (m_r + n m_s) g, integrated over the
    samples (trapezoid, 200 kHz).  Fails when the rotor's added-mass term is dropped (the rotor and the
    blocks then see different constraint forces; mutant checked) or the projection's velocity change is
    given to the block alone."""
    r = simulate(PARAMS, t_end=0.01, sample_rate=200_000.0, outputs=("amb_force",), progress=False)
    error, scale = _momentum_book(r)
    assert error < 2e-4 * scale


def test_capturing_swinging_blocks_book_linear_momentum():
    """Reference: Newton's second law, as above (the same bound, 2e-4 of the impulse), on the study member
    whose blocks fly out, are captured and swing along their walls (eq5-rot-g-phys, centred, design "both",
    member 4; rtol 1e-8, 0-30 ms, 1 MHz samples for the trapezoid).  The angular-momentum rescale of the
    projection moves the block's linear momentum by O(δ_s/cl) with no counterpart in the rotor: bounded,
    about 4e-6 N s from the captures (docs/model_equations.md) against the bound 5.8e-6.  Fails when the
    rescale runs without the penetration rate (the angular momentum kept, ṙ = 0: 3.3e-5 N s, the
    independent review's variant of 2026-12-18), where every projection moves it again."""
    from amb_validate.study.campaign import DESIGNS, SEED
    from amb_validate.study.ensemble import EnsembleDesign, member_simulations

    spec = DESIGNS["both"]
    design = EnsembleDesign("eq5-rot-g-phys", "centred", spec.geometry, spec.placement, spec.size, SEED)
    _without, r = member_simulations(PARAMS, design, 4, t_end=0.03, sample_rate=1_000_000.0, rtol=1e-8,
                                     atol=1e-12, outputs=("amb_force",))
    assert r.block_model == "hybrid" and r.stats["captures"] == PARAMS.blocks.n_blocks
    error, scale = _momentum_book(r)
    assert error < 2e-4 * scale, (error, scale)


def test_as_printed_pinned_blocks_are_the_negative_added_mass_closed_form():
    """Reference: study.mechanism.pinned_equivalent (±n m_s at the block planes) through its linear closed
    form: with eq. 24 as printed the hybrid model's p-p change equals the closed form's within 0.3 points,
    as the Hertz model does (tests/test_study_mechanism.py checks the physical readings with the default
    block model).  Fails with the sign `react` left out of the added-mass matrix or with the added mass
    dropped (mutants checked)."""
    from amb_validate.study import mechanism as M
    from amb_validate.study.readings import apply_reading

    p = apply_reading(PARAMS, "eq6-rot-g-print")
    t = np.arange(5001) / 50_000.0
    closed = 1 - np.ptp(M.linear_time_response(M.pinned_equivalent(p), t)[:, 0]) / np.ptp(
        M.linear_time_response(p, t)[:, 0])
    x0 = simulate(p, blocks=False, progress=False).displacement[:, 0, 0]
    xy = simulate(p, progress=False)
    assert xy.block_model == "hybrid"
    sim = 1 - np.ptp(xy.displacement[:, 0, 0]) / np.ptp(x0)
    assert abs(sim - closed) < 3e-3


# ---- releases, captures, rattling blocks --------------------------------------------------------------


def test_centred_start_blocks_are_captured_and_agree_with_hertz():
    """Reference: the Hertz model at 10x tighter tolerances.  Blocks thrown from their hole centres hit the
    wall, bounce and settle (the Zeno limit of a bouncing contact): every one is captured once its contact
    oscillation is below CAPTURE_KAPPA·δ_s, never released, and the rotor trace agrees with the Hertz
    model's to 0.5 % of the p-p after the impacts (t > 5 ms; measured 0.04 %).  Fails if the capture
    criterion lets a block be pinned mid-bounce (then it is released at once or the impulse is wrong)."""
    opts = {"initial_blocks": "centred"}
    hyb = simulate(PARAMS, t_end=0.02, options=opts, progress=False)
    ref = simulate(PARAMS, t_end=0.02, options={**opts, **HERTZ}, rtol=1e-7, atol=1e-11, progress=False)
    assert hyb.stats["captures"] == PARAMS.blocks.n_blocks and hyb.stats["releases"] == 0
    late = hyb.time > 0.005
    x_h, x_r = hyb.displacement[late, 0, 0], ref.displacement[late, 0, 0]
    assert np.max(np.abs(x_h - x_r)) < 0.005 * np.ptp(x_r)


def test_swinging_pinned_blocks_follow_hertz_through_their_penetration_rate():
    """Reference: the Hertz model at rtol 1e-7 (converged: its reduction moves by 0.01 points from 1e-6 to
    1e-8).  A study member whose blocks start free in turning holes (eq5-rot-g-phys, centred, design
    "both", member 4): they fly out, bounce, are captured and then swing along their walls by up to ~60°
    for 0.1 s (~100 pendulum periods), so the normal force and with it δ_s change by tens of per cent at
    twice the pendulum frequency.  The hybrid model at rtol 1e-8 must follow the Hertz left-x trace to
    3e-3 of its p-p over the whole run and its steady reduction (0.05-0.1 s) to 0.05 points (measured:
    7.6e-4 and 0.005 points).  Fails (2.8e-2 and 0.48 points, the hybrid converging to a different value)
    when the pinned constraint has ṙ = 0 and its projection keeps v_t instead of the angular momentum
    about the hole centre: that drops the Coriolis term 2ṙψ̇ of the moving penetration, an O(δ_s/cl)
    error of the swing that accumulates in its phase (docs/model_equations.md, the Finding)."""
    from amb_validate.study.campaign import DESIGNS, SEED
    from amb_validate.study.ensemble import EnsembleDesign, member_simulations

    spec = DESIGNS["both"]
    design = EnsembleDesign("eq5-rot-g-phys", "centred", spec.geometry, spec.placement, spec.size, SEED)
    runs = {}
    for model, rtol in (("hybrid", 1e-8), ("hertz", 1e-7)):
        p = PARAMS.replace(options=PARAMS.options.replace(block_model=model))
        runs[model] = member_simulations(p, design, 4, rtol=rtol, atol=rtol * 1e-4, outputs=("displacement",))
    hyb = runs["hybrid"][1]
    assert hyb.block_model == "hybrid" and hyb.stats["captures"] == PARAMS.blocks.n_blocks
    assert hyb.stats["releases"] == 0
    steady = hyb.time >= 0.05
    x_h, x_r = hyb.displacement[:, 0, 0], runs["hertz"][1].displacement[:, 0, 0]
    assert np.max(np.abs(x_h - x_r)) < 3e-3 * np.ptp(x_r[steady])
    red = {m: 1 - np.ptp(r[1].displacement[steady, 0, 0]) / np.ptp(r[0].displacement[steady, 0, 0])
           for m, r in runs.items()}
    assert abs(red["hybrid"] - red["hertz"]) <= 5e-4, red


def test_rattling_blocks_are_released_and_captured_without_a_stall():
    """Reference: the Hertz model's cost.  Fixed holes with gravity: blocks resting on their walls are
    pinned by their weight (capture criterion at the start), released when the rotor's vibration unloads
    them and captured again once settled; the switching must not stall the run (Zeno): steps within a
    factor 2 of the Hertz model's.  (The release location itself: the loop-the-loop test below.)"""
    opts = {"holes_rotate": False}
    hyb = simulate(PARAMS, t_end=0.02, options=opts, progress=False)
    ref = simulate(PARAMS, t_end=0.02, options={**opts, **HERTZ}, progress=False)
    assert hyb.stats["releases"] > 0 and hyb.stats["captures"] > 0
    assert hyb.stats["steps"] < 2 * ref.stats["steps"]


def _ensemble_ptp_reduction(options, *, seeds, t_end, **kw):
    """p-p reductions (left x, 0..t_end) of members whose hole pattern is turned by a seeded random angle
    (numpy.random.default_rng(seed), uniform in [0, 90°)), blocks on their outer walls at rest; and the
    members' captures + releases."""
    out, switches = [], 0
    for s in seeds:
        off = np.random.default_rng(s).uniform(0.0, math.pi / 2)
        bl = PARAMS.blocks
        p = PARAMS.replace(options=PARAMS.options.replace(**options),
                           blocks__hole_angles_left=tuple(a + off for a in bl.hole_angles_left),
                           blocks__hole_angles_right=tuple(a + off for a in bl.hole_angles_right))
        x0 = np.ptp(simulate(p, blocks=False, t_end=t_end, progress=False).displacement[:, 0, 0])
        r = simulate(p, t_end=t_end, progress=False, **kw)
        out.append(1 - np.ptp(r.displacement[:, 0, 0]) / x0)
        switches += r.stats["captures"] + r.stats["releases"]
    return np.array(out), switches


def test_rattling_blocks_ensemble_median_within_the_hertz_tolerance_shift():
    """Reference: statistics of the Hertz model (the rattle is chaotic: members are not comparable).  Fixed
    holes with gravity, 8 members (hole patterns turned by seeded random angles), 0.05 s: the blocks are
    pinned by their weight, released when the rotor unloads them, rattle and are captured again (31
    captures and 31 releases in all).  The median p-p reduction of the hybrid model lies within the shift
    that the Hertz model's own median shows when its tolerances are made 10x tighter (measured: hybrid
    -0.016 %, Hertz +0.013 %, Hertz 10x tighter -0.025 %: |hybrid - Hertz| = 0.029 points <= 0.037)."""
    seeds = range(8)
    opts = {"holes_rotate": False}
    hertz, _ = _ensemble_ptp_reduction({**opts, **HERTZ}, seeds=seeds, t_end=0.05)
    tight, _ = _ensemble_ptp_reduction({**opts, **HERTZ}, seeds=seeds, t_end=0.05, rtol=1e-7, atol=1e-11)
    hybrid, switches = _ensemble_ptp_reduction(opts, seeds=seeds, t_end=0.05)
    assert switches > 0  # the hybrid model's switching is exercised, not only its free (Hertz) blocks
    shift = abs(np.median(hertz) - np.median(tight))
    assert abs(np.median(hybrid) - np.median(hertz)) <= shift, (np.median(hybrid), np.median(hertz), np.median(tight))


def test_single_impact_is_hertz_and_not_captured():
    """Reference: tests/test_sim_verification.py::test_block_on_fixed_wall_matches_one_dof_impact (the
    one-DOF Hertz impact, unchanged with the hybrid default).  Here: a radial impact on a fixed wall with
    no gravity has no constraint force (v_t = 0, nothing presses the block), so it is never captured and
    the run is the Hertz model's exactly."""
    p = PARAMS.replace(options=PARAMS.options.replace(holes_rotate=False, block_gravity=False,
                                                      initial_blocks="centred"))
    y0 = initial_state(p, omega=p.speed)
    lay = state_layout(p)
    alpha = p.blocks.hole_angles_left[1]
    vel = y0[lay.block_vel].reshape(-1, 2)
    vel[1] = 0.5 * np.array([math.cos(alpha), math.sin(alpha)])
    y0[lay.block_vel] = vel.ravel()
    a = simulate(p, t_end=0.005, y0=y0, progress=False)
    b = simulate(p, t_end=0.005, y0=y0, options=HERTZ, progress=False)
    assert a.stats["impacts"] == b.stats["impacts"] >= 1 and a.stats["captures"] == 0
    np.testing.assert_array_equal(a.states, b.states)


# ---- stateless start (Kalman sigma points), fallbacks -----------------------------------------------------


def test_advance_from_sigma_point_states_derives_the_modes():
    """Reference: simulate from the same state (the modes of a state come from the capture criterion, so
    advance_batch is stateless in them).  Perturbed pinned states advance like simulate runs from them,
    and agree with the Hertz model to 1e-3 of the no-block p-p."""
    y0 = initial_state(PARAMS, omega=PARAMS.speed)
    rng = np.random.default_rng(5)
    ys = np.stack([y0, y0 + np.r_[rng.normal(0, 1e-6, 2), np.zeros(len(y0) - 2)]])
    packed = pack_params(PARAMS, omega=PARAMS.speed)
    out = advance_states(ys, packed, PARAMS, 0.0, 0.004)
    p_h = PARAMS.replace(options=PARAMS.options.replace(block_model="hertz"))
    out_h = advance_states(ys, packed, p_h, 0.0, 0.004)
    for i in range(2):
        r = simulate(PARAMS, t_out=np.array([0.0, 0.004]), y0=ys[i], progress=False)
        np.testing.assert_array_equal(out[i], r.states[-1])
    assert np.max(np.abs(out[:, :4] - out_h[:, :4])) < 1e-3 * 1.5e-5


def test_rk4_and_rkf45_use_hertz_and_say_so():
    for kw in ({"solver": "rk4", "step": 1e-6}, {"solver": "rkf45"}, {"events": False}):
        r = simulate(PARAMS, t_end=0.0005, progress=False, **kw)
        ds = r.to_dataset()
        assert ds.attrs["block_model"] == "hertz" and "integrates the Hertz block model" in ds.attrs["block_model_note"]
    assert simulate(PARAMS, t_end=0.0005, progress=False).to_dataset().attrs["block_model_note"] == ""


def test_configurations_that_cannot_be_pinned_fall_back_with_a_warning():
    """Centrifugal load below gravity (100 r/min, PID law: stable there), and an as-printed reaction whose
    negative added mass could make the mass matrix singular (blocks of 0.1 kg): Hertz, a warning, attrs."""
    with pytest.warns(BlockModelFallbackWarning, match="cannot be pinned"):
        r = simulate(PARAMS, rpm=100.0, t_end=0.002, options={"amb_force_law": "pid"}, progress=False)
    assert r.to_dataset().attrs["block_model"] == "hertz" and "centrifugal" in r.block_model_note
    heavy = PARAMS.replace(blocks__mass=0.1, options=PARAMS.options.replace(reaction_sign="as_printed"))
    from amb_validate.sim.simulate import SolverSettings, effective_block_model

    model, note = effective_block_model(heavy, blocks=True, solver=SolverSettings(), omega_min=heavy.speed)
    assert model == "hertz" and "singular" in note
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert effective_block_model(PARAMS, blocks=True, solver=SolverSettings(), omega_min=PARAMS.speed) == ("hybrid", "")


def test_kernel_constants_are_exported():
    """ident/ and study/ use these names of amb_validate.sim.kernels directly."""
    for name in ("advance_batch", "integrate_batch", "integrate_core", "integrate_one", "rhs", "O_BLOCK_MODEL",
                 "BLOCK_HYBRID", "BLOCK_HERTZ", "S_CAPTURES", "S_RELEASES", "N_OPTS", "N_STATS", "CAPTURE_KAPPA"):
        assert hasattr(K, name), name


def test_study_pinned_ensemble_medians_are_the_hertz_models():
    """Reference: the Hertz model through the study's own ensemble runner (study.ensemble.run_ensemble:
    physical reading, blocks pinned by the initial_blocks option, Latin-hypercube geometry, members 0-2 of
    the design): the median p-p reduction of every window agrees to 0.05 points (issue 13's bound for the
    pinned ensembles; the coordinator regenerates the whole study)."""
    from amb_validate.study.ensemble import EnsembleDesign, run_ensemble

    design = EnsembleDesign("physical", "centred", geometry="lhs", placement="option", size=16, seed=3)
    res = {}
    for model in ("hybrid", "hertz"):
        p = PARAMS.replace(options=PARAMS.options.replace(block_model=model))
        res[model] = run_ensemble(p, design, members=[0, 1, 2])
    for name in res["hertz"].ptp_with:
        red = {m: np.median(1 - r.ptp_with[name] / r.ptp_without[name]) for m, r in res.items()}
        assert abs(red["hybrid"] - red["hertz"]) <= 5e-4, (name, red)
    assert np.all(res["hybrid"].steps_with < res["hertz"].steps_with / 5)


def test_release_and_flight_match_the_loop_the_loop_closed_form():
    """Reference: a particle sliding inside a vertical circle (the hole wall, radius r = cl, fixed rotor
    and holes, gravity g) leaves it where the normal force vanishes, cos θ_r = (2 g r − v0²)/(3 g r)
    (v0 at the bottom; v0² = 4 g r gives θ_r = 131.8°), at t_r = ∫ r dθ / v(θ); it then flies a parabola
    until it meets the wall again.  The hybrid model starts the block pinned at the bottom (capture
    criterion), slides it, releases it by the event and logs the impact 40 ms later: its time equals the
    closed form's to 1e-6 (measured 1.6e-7).  Fails when the release is taken at the step end instead of
    located (mutant checked: the impact comes 61 % early), or with wrong tangential dynamics."""
    from scipy.integrate import quad
    from scipy.optimize import brentq

    from amb_validate.sim.simulate import option_codes, tolerance_vectors

    p = PARAMS.replace(options=PARAMS.options.replace(holes_rotate=False, block_gravity=True,
                                                      initial_blocks="centred"))
    bl, k = p.blocks, 1
    y0 = initial_state(p, omega=p.speed)
    lay = state_layout(p)
    g = np.asarray(p.rotor.gravity)
    gn = float(np.hypot(*g))
    down = g / gn
    side = np.array([-down[1], down[0]])  # the direction of motion at the bottom
    z = -p.rotor.block_half_span
    alpha = (bl.hole_angles_left + bl.hole_angles_right)[k]
    centre = np.array([y0[0] + z * y0[3], y0[1] - z * y0[2]]) + bl.pitch_radius * np.array([math.cos(alpha),
                                                                                             math.sin(alpha)])
    r = bl.clearance
    v0 = math.sqrt(4.0 * gn * r)
    f0 = bl.mass * (v0**2 / r + gn)
    ds = (f0 / bl.contact_stiffness) ** 0.9
    pos = y0[lay.block_pos].reshape(-1, 2)
    vel = y0[lay.block_vel].reshape(-1, 2)
    pos[k] = centre + (r + ds) * down
    vel[k] = v0 * side
    for other in range(bl.n_blocks):  # the others rest at the bottom of their holes, pinned by their weight
        if other != k:
            a = (bl.hole_angles_left + bl.hole_angles_right)[other]
            zc = -p.rotor.block_half_span if other < bl.n_blocks // 2 else p.rotor.block_half_span
            c = np.array([y0[0] + zc * y0[3], y0[1] - zc * y0[2]]) + bl.pitch_radius * np.array([math.cos(a), math.sin(a)])
            pos[other] = c + (r + (bl.mass * gn / bl.contact_stiffness) ** 0.9) * down
            vel[other] = 0.0
    y0[lay.block_pos] = pos.ravel()
    y0[lay.block_vel] = vel.ravel()
    # closed form: release angle and time, then the parabola to the wall (local frame: x along `side`, y up)
    theta_r = math.acos((2 * gn * r - v0**2) / (3 * gn * r))
    speed = lambda th: math.sqrt(v0**2 - 2 * gn * r * (1 - math.cos(th)))  # noqa: E731
    t_r = quad(lambda th: r / speed(th), 0.0, theta_r, epsabs=1e-15, epsrel=1e-12)[0]
    p_r = np.array([r * math.sin(theta_r), -r * math.cos(theta_r)])
    v_r = speed(theta_r) * np.array([math.cos(theta_r), math.sin(theta_r)])
    gap = lambda tau: np.hypot(*(p_r + v_r * tau + 0.5 * np.array([0.0, -gn]) * tau**2)) - r  # noqa: E731
    taus = np.linspace(1e-6, 0.05, 50001)
    vals = np.array([gap(tau) for tau in taus])
    i = int(np.argmax((vals[:-1] < 0) & (vals[1:] >= 0)))
    t_hit = t_r + brentq(gap, taus[i], taus[i + 1], xtol=1e-15)
    # the hybrid kernel, rotor held (a fixed wall), tight tolerances
    packed = pack_params(p, omega=p.speed)
    opts = option_codes(p.options, n_blocks=bl.n_blocks, rotor_fixed=True)
    rv, av = tolerance_vectors(p, omega=p.speed, blocks=True, rtol=1e-10, atol=1e-14)
    t_out = np.array([0.0, t_hit + 2e-4])
    status, _ys, stats, it, ib, _ip, _ye = K.integrate_one(y0, packed, opts, 0.0, t_out, rv, av, 0.0, 1e-3, 10**6,
                                                           np.arange(len(y0), dtype=np.int64), 64)
    assert status == K.OK
    assert stats[K.S_RELEASES] >= 1
    hits = it[: int(stats[K.S_NIMPACTS])][ib[: int(stats[K.S_NIMPACTS])] == k]
    assert hits.size >= 1
    assert hits[0] == pytest.approx(t_hit, rel=1e-6)
