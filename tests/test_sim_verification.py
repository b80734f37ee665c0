"""Verification of the simulator against independent solutions.

Each test names its reference: closed forms (frequency response, static sag, free flight), an
independent integration (the model engineer's one-DOF impact and scipy's DOP853 on the numpy
right-hand side), a conservation law (linear momentum), and the convergence order of the method.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from amb_validate.model import frequency_response as fr
from amb_validate.model.contact import hertz_undamped_impact, initial_state, single_impact, state_layout
from amb_validate.model.params import load_params
from amb_validate.model.reference import reference_solve
from amb_validate.sim import kernels as K
from amb_validate.sim import option_codes, pack_params, simulate, tolerance_vectors

PARAMS = load_params()
OMEGA = PARAMS.speed


def _synchronous_fit(t, x, omega):
    """Least-squares x ≈ a0 + Re(X̂ e^{jωt}); returns (a0, X̂) per column."""
    basis = np.column_stack([np.ones_like(t), np.cos(omega * t), -np.sin(omega * t)])
    coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
    return coef[0], coef[1] + 1j * coef[2]


@pytest.mark.parametrize("rpm", [7000.0, 12000.0, 18000.0])
def test_unbalance_response_and_sag_match_closed_form(rpm):
    """Blocks off, stiffness_damping: steady 1X response (amplitude and phase) and the gravity sag at the
    sensors equal the 4-DOF frequency-response solution (gyroscopic matrix included) within 0.5 %.
    The rotor starts tilted so that the conical modes are excited too; with the unbalance at the centre
    of mass of this symmetric rotor the steady response itself is a pure translation, so gyroscopics
    are checked by test_linear_transient_equals_matrix_exponential."""
    omega = rpm * 2 * math.pi / 60
    p = PARAMS.replace(rotor__initial_displacement=(1e-5, -5e-6, -1e-5, 5e-6))
    decay = -np.max(fr.eigenvalues(p, omega).real)
    assert decay > 0  # the closed loop is stable at this speed
    t_settle = 16.0 / decay
    t_end = t_settle + 4 * 2 * math.pi / omega  # fit over 4 revolutions after the transient
    r = simulate(p, rpm=rpm, t_end=t_end, blocks=False, rtol=1e-9, atol=1e-13, sample_rate=20000.0)
    steady = r.time >= t_settle
    x = r.displacement[steady].reshape(-1, 4)
    a0, x_hat = _synchronous_fit(r.time[steady], x, omega)
    ref = fr.unbalance_response(p, omega)
    assert np.all(np.abs(x_hat - ref) <= 5e-3 * np.abs(ref))
    sag = fr.static_sag(p, omega)
    assert np.all(np.abs(a0 - sag) <= 5e-3 * np.abs(sag))
    # the sag in closed form: symmetric rotor, pure translation, two bearings of stiffness K(ω) (< 0)
    k = pack_params(p, omega=omega)[K.P_K]
    np.testing.assert_allclose(a0, p.rotor.mass * np.array(p.rotor.gravity * 2) / (-2 * k), rtol=5e-3)


@pytest.mark.parametrize("beta_deg", [40.0, -120.0])
def test_unbalance_phase_rotates_the_response_closed_form(beta_deg):
    """An unbalance at angle β from the keyphasor mark: the steady 1X response is the β = 0 closed form
    turned by e^{jβ} (linear model), and the kernel gives the same within 0.5 %."""
    beta = math.radians(beta_deg)
    p = PARAMS.replace(rotor__unbalance_phase=beta)
    ref0 = fr.unbalance_response(PARAMS, OMEGA)
    ref = fr.unbalance_response(p, OMEGA)
    np.testing.assert_allclose(ref, ref0 * np.exp(1j * beta), rtol=1e-12)
    decay = -np.max(fr.eigenvalues(p, OMEGA).real)
    t_settle = 16.0 / decay
    r = simulate(p, t_end=t_settle + 4 * 2 * math.pi / OMEGA, blocks=False, rtol=1e-9, atol=1e-13,
                 sample_rate=20000.0)
    steady = r.time >= t_settle
    _a0, x_hat = _synchronous_fit(r.time[steady], r.displacement[steady].reshape(-1, 4), OMEGA)
    assert np.all(np.abs(x_hat - ref) <= 5e-3 * np.abs(ref))


def test_gravity_sag_is_static_without_unbalance():
    """No unbalance: the rotor settles at m·g / (2|K|) and stays there (no 1X content)."""
    p = PARAMS.replace(rotor__unbalance_eccentricity=0.0)
    r = simulate(p, t_end=0.03, blocks=False, rtol=1e-9, atol=1e-13, sample_rate=5000.0)
    k = pack_params(p, omega=OMEGA)[K.P_K]
    expected = p.rotor.mass * p.rotor.gravity[0] / (-2 * k)
    tail = r.displacement[r.time >= 0.025].reshape(-1, 4)
    np.testing.assert_allclose(tail, expected, rtol=5e-3)


@pytest.mark.parametrize("blocks", [False, True, "hybrid"])
def test_convergence_order(blocks):
    """Error against a very tight run vs the mean step: slope ≈ 5 (DOPRI5 with local extrapolation; the
    4th-order dense output has local error O(h⁵), so sampled values converge at order 5 too).
    With blocks the holes rotate and the blocks stay pressed: the contact is smooth over the window.
    The order is the method's on the Hertz model (block_model="hertz"); the hybrid model ("hybrid": its
    pinned blocks are projected onto their constraint and error-tested along their wall only, so the step
    sequence is not a pure order-5 one) must converge too: measured 3.7e-12 -> 2.3e-14 m over the four
    tolerances."""
    t_end = 0.004 if blocks else 0.01
    p = PARAMS.replace(options=PARAMS.options.replace(block_model="hertz" if blocks is True else "hybrid"))
    ref = simulate(p, t_end=t_end, blocks=bool(blocks), rtol=1e-13, atol=1e-17, sample_rate=10000.0)
    steps, errors = [], []
    for tol in (1e-6, 1e-7, 1e-8, 1e-9):
        r = simulate(p, t_end=t_end, blocks=bool(blocks), rtol=tol, atol=tol * 1e-4, sample_rate=10000.0)
        steps.append(t_end / r.stats["steps"])
        errors.append(np.max(np.abs(r.displacement - ref.displacement)))
    slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    if blocks != "hybrid":
        assert 4.0 < slope < 6.5, (slope, steps, errors)
    else:
        assert all(b < a for a, b in zip(errors, errors[1:])), errors
    assert errors[-1] < errors[0] / 20


def _drop_setup(v_in, *, damping=None, block=1):
    """One block moving radially outwards from its hole centre at v_in; rotor held fixed (rotor_fixed),
    holes not rotating, no gravity: a block thrown at a fixed wall.  Other blocks rest at their centres."""
    p = PARAMS.replace(options=PARAMS.options.replace(holes_rotate=False, block_gravity=False,
                                                      initial_blocks="centred"))
    if damping is not None:
        p = p.replace(blocks__contact_damping=damping)
    y0 = initial_state(p, omega=OMEGA)
    lay = state_layout(p)
    alpha = np.array(p.blocks.hole_angles_left + p.blocks.hole_angles_right)[block]
    vel = y0[lay.block_vel].reshape(-1, 2)
    vel[block] = v_in * np.array([math.cos(alpha), math.sin(alpha)])
    y0[lay.block_vel] = vel.ravel()
    return p, y0, lay, alpha


def _run_fixed_rotor(p, y0, t_out, rtol=1e-10, atol=1e-14):
    packed = pack_params(p, omega=OMEGA)
    opts = option_codes(p.options, n_blocks=p.blocks.n_blocks, rotor_fixed=True)
    rv, av = tolerance_vectors(p, omega=OMEGA, blocks=True, rtol=rtol, atol=atol)
    idx = np.arange(len(y0), dtype=np.int64)
    status, ys, stats, it, ib, ip, yend = K.integrate_one(y0, packed, opts, 0.0, t_out, rv, av, 0.0,
                                                         float(t_out[-1]), 100000, idx, 16)
    assert status == K.OK
    n = int(stats[K.S_NIMPACTS])
    return ys, stats, it[:n], ib[:n], ip[:n]


@pytest.mark.parametrize("v_in", [0.05, 0.5])
def test_block_on_fixed_wall_matches_one_dof_impact(v_in):
    """Restitution, contact duration and peak force of one impact equal the independent one-DOF
    Hertz–damping integration (model.contact.single_impact); onset time equals free flight cl/v_in.
    Free flight is exact for RK steps, so steps grow to ms: the event logic must still find the µs impact."""
    p, y0, lay, alpha = _drop_setup(v_in)
    cl = p.blocks.clearance
    t_hit = cl / v_in
    ref = single_impact(p.blocks.mass, p.blocks.contact_stiffness, p.blocks.contact_damping, v_in)
    t_end = t_hit + ref.duration + 0.4 * cl / v_in  # back inside the hole, before the opposite wall
    ys, stats, it, ib, ip = _run_fixed_rotor(p, y0, np.array([0.0, t_end]))
    assert len(it) == 1 and ib[0] == 1
    assert abs(it[0] - t_hit) < 1e-9 * t_hit
    u = np.array([math.cos(alpha), math.sin(alpha)])
    pos = ys[-1, lay.block_pos].reshape(-1, 2)[1]
    vel = ys[-1, lay.block_vel].reshape(-1, 2)[1]
    centre = p.blocks.pitch_radius * u
    v_out = -vel @ u
    restitution = v_out / v_in
    # free flight back from the wall: |p − c| = cl − v_out (t_end − t_sep)
    t_sep = t_end - (cl - np.hypot(*(pos - centre))) / v_out
    assert restitution == pytest.approx(ref.restitution, rel=1e-6)
    assert t_sep - it[0] == pytest.approx(ref.duration, rel=1e-5)
    assert ip[0] == pytest.approx(ref.peak_force, rel=2e-3)  # peak over step ends and 3 sub-points per step
    assert stats[K.S_STEPS] < 400  # not a globally tiny step: the impact lasts ~1e-6 of the window


def _hunt_crossley_impact(m, k, c, v):
    """Independent one-DOF reference (scipy DOP853, not the kernels nor model.contact): a mass m hits a
    fixed wall at v, m δ'' = -max(0, K δ^(10/9) (1 + c δ')), until it leaves (δ = 0).  Returns the peak
    force [N] (on a 2e5-point dense grid), the restitution and the contact duration [s]."""
    from scipy.integrate import solve_ivp

    p = 10.0 / 9.0

    def rhs(t, y):
        d, dd = y
        force = k * d ** p * (1.0 + c * dd) if d > 0 else 0.0
        return [dd, -max(force, 0.0) / m]

    def leaves(t, y):
        return y[0] if t > 0 else 1.0

    leaves.terminal, leaves.direction = True, -1
    sol = solve_ivp(rhs, (0.0, 1e-3), [1e-30, v], method="DOP853", rtol=1e-12, atol=[1e-20, 1e-12],
                    dense_output=True, events=leaves)
    t = np.linspace(0.0, sol.t[-1], 200001)
    d, dd = sol.sol(t)
    d = np.maximum(d, 0.0)
    force = np.maximum(k * d ** p * (1.0 + c * dd), 0.0)
    return force.max(), -sol.y[1][-1] / v, sol.t[-1], (k * d ** p).max()


def test_damped_impact_peak_where_the_damping_term_matters():
    """At 8 m/s (c_s v ~ 1) the (1 + c_s δ') factor raises the peak force 23 % above K δ^(10/9) at the
    deepest penetration (at 0.05 and 0.5 m/s by 2e-5 and 2e-3: dropping the factor in the kernel's peak
    computation passed every test).  At the default tolerances (what users run; the peak is taken over the
    step ends and three dense sub-points per step) the kernel's peak is within 1e-3 of an independent
    solve_ivp of the one-DOF Hunt-Crossley impact (measured 2e-4; without the factor in the sub-point
    forces 5e-3), and the restitution agrees."""
    v_in = 8.0
    p, y0, lay, alpha = _drop_setup(v_in)
    bl = p.blocks
    peak, restitution, duration, peak_without_factor = _hunt_crossley_impact(bl.mass, bl.contact_stiffness,
                                                                           bl.contact_damping, v_in)
    assert peak / peak_without_factor - 1 > 0.2  # the damping term matters here, far beyond the tolerance
    t_end = bl.clearance / v_in + duration + 0.4 * bl.clearance / v_in
    ys, stats, it, ib, ip = _run_fixed_rotor(p, y0, np.array([0.0, t_end]), rtol=1e-6, atol=1e-10)
    assert len(it) == 1 and ib[0] == 1
    assert ip[0] == pytest.approx(peak, rel=1e-3)
    u = np.array([math.cos(alpha), math.sin(alpha)])
    v_out = -ys[-1, lay.block_vel].reshape(-1, 2)[1] @ u
    assert v_out / v_in == pytest.approx(restitution, rel=1e-4)


def test_undamped_impact_duration_closed_form():
    """c_s = 0: contact time equals the closed-form Hertz duration 2δmax/(v p)·B(1/p, 1/2); e = 1."""
    v_in = 0.2
    p, y0, lay, alpha = _drop_setup(v_in, damping=0.0)
    d_max, t_c = hertz_undamped_impact(p.blocks.mass, p.blocks.contact_stiffness, v_in)
    cl = p.blocks.clearance
    t_end = cl / v_in + t_c + 0.3 * cl / v_in
    ys, stats, it, ib, ip = _run_fixed_rotor(p, y0, np.array([0.0, t_end]))
    u = np.array([math.cos(alpha), math.sin(alpha)])
    pos = ys[-1, lay.block_pos].reshape(-1, 2)[1] - p.blocks.pitch_radius * u
    v_out = -ys[-1, lay.block_vel].reshape(-1, 2)[1] @ u
    t_sep = t_end - (cl - np.hypot(*pos)) / v_out
    assert v_out / v_in == pytest.approx(1.0, abs=1e-6)
    assert t_sep - it[0] == pytest.approx(t_c, rel=1e-5)
    assert ip[0] == pytest.approx(p.blocks.contact_stiffness * d_max ** (10 / 9), rel=2e-3)


def _momentum(p, r):
    lay = state_layout(p)
    vel = r.states[:, lay.block_vel].reshape(len(r.time), -1, 2)
    return p.rotor.mass * r.states[:, 4:6] + p.blocks.mass * vel.sum(axis=1)


@pytest.mark.parametrize("holes_rotate", [True, False])
def test_linear_momentum_changes_only_by_external_force(holes_rotate):
    """AMB and gravity off: d/dt(m_r v_o + Σ m_s v_k) = unbalance force, whose integral is
    m_r e_r ω (sin ωt, 1 − cos ωt).  Contacts are internal forces (Newton's third law)."""
    p = PARAMS.replace(rotor__gravity=(0.0, 0.0),
                       options=PARAMS.options.replace(holes_rotate=holes_rotate))
    packed = pack_params(p, omega=OMEGA)
    packed[[K.P_K, K.P_C]] = 0.0  # bearings off
    y0 = initial_state(p, omega=OMEGA)
    t_out = np.linspace(0.0, 0.01, 201)
    rv, av = tolerance_vectors(p, omega=OMEGA, blocks=True, rtol=1e-10, atol=1e-14)
    opts = option_codes(p.options, n_blocks=8)
    status, ys, stats, it, ib, ip, _ = K.integrate_one(y0, packed, opts, 0.0, t_out, rv, av, 0.0, 0.01, 10**7,
                                                       np.arange(len(y0), dtype=np.int64), 1000)
    assert status == K.OK
    lay = state_layout(p)
    momentum = p.rotor.mass * ys[:, 4:6] + p.blocks.mass * ys[:, lay.block_vel].reshape(len(t_out), -1, 2).sum(axis=1)
    m_e_w = p.rotor.mass * p.rotor.unbalance_eccentricity * OMEGA
    expected = momentum[0] + m_e_w * np.column_stack([np.sin(OMEGA * t_out), 1.0 - np.cos(OMEGA * t_out)])
    assert np.max(np.abs(momentum - expected)) < 1e-7 * m_e_w
    if not holes_rotate:
        assert stats[K.S_NIMPACTS] > 0  # the free rotor whirls ±e_r: its walls hit the blocks
        # the as-printed reaction sign breaks Newton's third law: the same check fails clearly
        opts_bad = opts.copy()
        opts_bad[K.O_REACTION] = 1
        status, ys2, *_ = K.integrate_one(y0, packed, opts_bad, 0.0, t_out, rv, av, 0.0, 0.01, 10**7,
                                          np.arange(len(y0), dtype=np.int64), 1000)
        bad = p.rotor.mass * ys2[:, 4:6] + p.blocks.mass * ys2[:, lay.block_vel].reshape(len(t_out), -1, 2).sum(axis=1)
        assert np.max(np.abs(bad - expected)) > 1e-3 * m_e_w


@pytest.mark.parametrize("holes_rotate", [True, False])
def test_agrees_with_scipy_dop853_on_numpy_reference(holes_rotate):
    """Full model (8 blocks): the numba DOPRI5 run equals scipy solve_ivp(DOP853, rtol=1e-10) on the
    model engineer's reference_rhs over a short window (sensor displacement and block positions).
    Holes rotating: the blocks stay pressed on the walls.  Holes fixed: the blocks start at their hole
    centres flying at 1 m/s in random directions and all hit their walls near t = 1 ms."""
    if holes_rotate:
        p = PARAMS
        y0 = initial_state(p, omega=OMEGA)
        t_end = 4e-4
    else:
        p = PARAMS.replace(options=PARAMS.options.replace(holes_rotate=False, initial_blocks="centred"))
        y0 = initial_state(p, omega=OMEGA)
        angles = np.random.default_rng(7).uniform(0.0, 2 * np.pi, p.blocks.n_blocks)
        y0[state_layout(p).block_vel] = np.column_stack([np.cos(angles), np.sin(angles)]).ravel()
        t_end = 1.05e-3
    # the numpy reference is the Hertz model (eqs. 21-23 at all times): compare it with block_model="hertz"
    # (the hybrid model is checked against the Hertz model in tests/test_sim_hybrid.py)
    p = p.replace(options=p.options.replace(block_model="hertz"))
    t_eval = np.linspace(0.0, t_end, 22)
    ref = reference_solve(p, t_end=t_end, t_eval=t_eval, rtol=1e-10, y0=y0)
    r = simulate(p, t_out=t_eval, rtol=1e-10, atol=1e-15, y0=y0)
    if not holes_rotate:
        assert r.stats["impacts"] == p.blocks.n_blocks
    lay = state_layout(p)
    x_ref = ref.sensor_displacement(p).T
    assert np.max(np.abs(r.displacement.reshape(-1, 4) - x_ref)) < 1e-6 * np.max(np.abs(x_ref))
    # block positions to 1e-10 m: the penetrations are ~2e-7 m (pressed) and ~1e-6 m (1 m/s impacts)
    assert np.max(np.abs(r.states[:, lay.block_pos] - ref.y[lay.block_pos].T)) < 1e-10


@pytest.mark.parametrize("option,value", [("holes_rotate", False), ("block_gravity", False),
                                          ("reaction_sign", "as_printed"), ("initial_blocks", "centred")])
def test_block_options_do_nothing_without_blocks_and_something_with(option, value):
    """Block options: bit-identical rotor response with blocks off; different block trajectories with blocks."""
    changed = {option: value}
    a = simulate(PARAMS, t_end=0.004, blocks=False)
    b = simulate(PARAMS, t_end=0.004, blocks=False, options=changed)
    np.testing.assert_array_equal(a.states, b.states)
    lay = state_layout(PARAMS)
    base = {"holes_rotate": False} if option != "holes_rotate" else {}
    c = simulate(PARAMS, t_end=0.004, options=base)
    d = simulate(PARAMS, t_end=0.004, options={**base, **changed})
    # both the blocks and (through the contact forces) the rotor move differently; atol is 1e-10 m
    assert np.max(np.abs(c.states[:, lay.block_pos] - d.states[:, lay.block_pos])) > 1e-8  # [m]
    assert np.max(np.abs(c.displacement - d.displacement)) > 1e-9  # [m]


@pytest.mark.parametrize("option,value", [("air_gap", "text"), ("amb_sensing", "bearing"),
                                          ("amb_force_law", "pid"), ("amb_force_law", "dynamic_stiffness")])
def test_bearing_options_change_the_rotor_response(option, value):
    """Bearing options change the rotor response (blocks off) by more than the tolerance.  The rotor
    starts tilted (x_c1 = −x_c2) so that the sensing plane matters."""
    tilted = (2e-5, 0.0, -2e-5, 0.0)
    a = simulate(PARAMS.replace(rotor__initial_displacement=tilted), t_end=0.01, blocks=False)
    other = load_params(options={option: value}).replace(rotor__initial_displacement=tilted)
    b = simulate(other, t_end=0.01, blocks=False)
    assert np.max(np.abs(a.displacement - b.displacement)) > 1e-7


@pytest.mark.parametrize("rtol", [1e-3, 1e-8])
def test_onset_time_with_rotating_holes_closed_form(rtol):
    """Rotor held fixed, holes turning at ω, blocks at rest at their hole centres (no gravity): the
    wall reaches each block when |c(t) − c(0)| = 2 r_p sin(ωt/2) = R_h − R_s, i.e. at
    t* = 2 asin(cl / 2r_p) / ω, the same for all 8 blocks.  Located on the dense interpolant to ~1e-12 s,
    even with the loose tolerance (large free-flight steps)."""
    p = PARAMS.replace(options=PARAMS.options.replace(initial_blocks="centred", block_gravity=False))
    y0 = initial_state(p, omega=OMEGA)
    t_star = 2.0 * math.asin(p.blocks.clearance / (2 * p.blocks.pitch_radius)) / OMEGA
    ys, stats, it, ib, ip = _run_fixed_rotor(p, y0, np.array([0.0, 1.2 * t_star]), rtol=rtol, atol=rtol * 1e-4)
    first = {int(b): t for t, b in reversed(list(zip(it, ib)))}
    assert sorted(first) == list(range(8))
    np.testing.assert_allclose(list(first.values()), t_star, rtol=0, atol=1e-12)


@pytest.mark.parametrize("law", ["stiffness_damping", "pid"])
def test_linear_transient_equals_matrix_exponential(law):
    """Blocks, unbalance and gravity off: y(t) = expm(A t)·y0 with the model's closed-loop state matrix
    (frequency_response.state_matrix; PID states included).  The rotor starts displaced and tilted, so
    the conical modes and their gyroscopic coupling take part: with J_z = 0 the closed form differs by
    far more than the tolerance, so a missing or mis-signed gyroscopic term would fail this test."""
    from scipy.linalg import expm

    p = load_params(options={"amb_force_law": law}).replace(
        rotor__unbalance_eccentricity=0.0, rotor__gravity=(0.0, 0.0),
        rotor__initial_displacement=(2e-5, -1e-5, -1.5e-5, 5e-6))
    y0 = initial_state(p, omega=OMEGA, blocks=False)
    y0[4:8] = [1e-3, -2e-3, 0.05, -0.03]  # and moving
    t = np.linspace(0.0, 0.004, 41)
    r = simulate(p, t_out=t, blocks=False, y0=y0, rtol=1e-10, atol=1e-15)
    a_ss = fr.state_matrix(p, OMEGA)
    exact = np.array([expm(a_ss * ti) @ y0 for ti in t])
    scale = np.max(np.abs(exact[:, :4]), axis=0)
    err = np.max(np.abs(r.states[:, :4] - exact[:, :4]) / scale)
    assert err < 1e-7
    no_gyro = np.array([expm(fr.state_matrix(p.replace(rotor__polar_moment=0.0), OMEGA) * ti) @ y0 for ti in t])
    assert np.max(np.abs(no_gyro[:, :4] - exact[:, :4]) / scale) > 1e3 * err


def test_pid_periodic_steady_state():
    """Time-domain PID, blocks off: started on the closed-form periodic steady state
    y_static + Re(ŷ) (frequency_response.linear_steady_state), the run stays on y_static + Re(ŷ e^{jωt})
    — controller states (integral holding the weight, filter) included."""
    p = load_params(options={"amb_force_law": "pid"})
    y_static, y_hat = fr.linear_steady_state(p, OMEGA)
    t = np.linspace(0.0, 0.005, 51)
    r = simulate(p, t_out=t, blocks=False, y0=y_static + y_hat.real, rtol=1e-10, atol=1e-15)
    exact = y_static + (y_hat[None, :] * np.exp(1j * OMEGA * t)[:, None]).real
    # per group of 4 (q, q̇, I, w): the tilts are zero in the symmetric steady state
    scale = np.repeat(np.abs(exact).reshape(len(t), 4, 4).max(axis=(0, 2)), 4)
    assert np.max(np.abs(r.states - exact) / scale) < 1e-6


# ---- variable speed: run-ups against the closed form and an independent solve_ivp ----------------------

from amb_validate.model.runup_reference import linear_runup  # noqa: E402
from amb_validate.model.speed_profile import RPM, SpeedProfile  # noqa: E402
from amb_validate.runup import order_track  # noqa: E402

# A lightly damped variant (kd / 10: ζ = 0.057 at the translational critical speed, 10 919 r/min, steady
# 1X peak 70 µm at 10 950 r/min; closed form).  The paper's gains give ζ = 0.58, no resonance peak to
# shift; light damping is where the response is most sensitive to the ramp rate.  Eq. 5 with kd / 10 is
# unstable below 2 550 r/min (C(ω) changes sign where kd ω² = ki), so the ramps stay above 7 000 r/min.
LIGHT = load_params().replace(amb__kd=load_params().amb.kd * 0.1)


def _track_1x(ds):
    tr = order_track(ds)
    vec = (tr["vector_real"] + 1j * tr["vector_imag"]).sel(order=1.0).values.reshape(tr.sizes["point"], 4)
    return tr["speed_rpm"].values, vec


def _ramp_run(params, rpm0, rpm1, duration, fs=10_000.0):
    prof = SpeedProfile.ramp(rpm0, rpm1, 0.0, duration)
    t = np.arange(int(round(duration * fs)) + 1) / fs
    y_static, y_hat = fr.linear_steady_state(params, float(prof.speed(0.0)))
    return prof, t, simulate(params, speed_profile=prof, t_out=t, y0=y_static + y_hat.real, blocks=False)


@pytest.mark.parametrize("law", ["stiffness_damping", "pid"])
def test_slow_ramp_tends_to_the_steady_closed_form_response(law):
    """Per-revolution 1X vectors of a ramp through the critical speed against the steady unbalance response
    at each revolution's speed (closed form): the largest error, relative to the steady peak, falls in
    proportion to the ramp rate (measured: 7.2 % for 8 000 → 14 000 r/min in 2 s, 1.8 % in 8 s)."""
    params = LIGHT.replace(options=LIGHT.options.replace(amb_force_law=law))
    errors = []
    for duration in (2.0, 8.0):
        _prof, _t, run = _ramp_run(params, 8000, 14000, duration)
        speed, vec = _track_1x(run.to_dataset())
        steady = fr.unbalance_response(params, speed * RPM)
        errors.append(np.max(np.abs(vec - steady)) / np.max(np.abs(steady)))
    assert errors[1] < 0.025
    assert 3.0 < errors[0] / errors[1] < 5.0  # ∝ ramp rate: four times slower, four times closer


def test_fast_ramp_through_the_critical_speed_matches_solve_ivp_and_shifts_the_peak():
    """Two implementations of a fast ramp (8 000 r/min in 0.25 s through 10 950 r/min): the kernels and
    scipy's DOP853 on the plain-numpy linear time-varying model (model.runup_reference) agree; both show the
    known passage-through-resonance effect: on a run-up the 1X peak comes later (at a higher speed) and lower
    than the steady one, on a coast-down earlier and lower still."""
    rpm_steady = np.linspace(7000, 15000, 8001)
    steady = np.abs(fr.unbalance_response(LIGHT, rpm_steady * RPM)[:, 0])
    peak_rpm, peak_amp = rpm_steady[np.argmax(steady)], steady.max()
    found = {}
    for rpm0, rpm1 in ((7000, 15000), (15000, 7000)):
        prof, t, run = _ramp_run(LIGHT, rpm0, rpm1, 0.25, fs=20_000.0)
        ref = linear_runup(LIGHT, prof, t, y0=run.states[0])
        scale = np.abs(ref.displacement).max()
        assert np.abs(run.displacement - ref.displacement).max() < 1e-4 * scale
        for name, ds in (("kernels", run.to_dataset()), ("solve_ivp", ref.to_dataset())):
            speed, vec = _track_1x(ds)
            amp = np.abs(vec[:, 0])
            found[(rpm0 < rpm1, name)] = (speed[np.argmax(amp)], amp.max())
    for up in (True, False):
        (s_k, a_k), (s_r, a_r) = found[(up, "kernels")], found[(up, "solve_ivp")]
        assert s_k == pytest.approx(s_r, rel=1e-3) and a_k == pytest.approx(a_r, rel=1e-3)
        assert a_k < 0.97 * peak_amp
    assert found[(True, "kernels")][0] > peak_rpm + 300      # run-up: later peak (measured +685 r/min, 67.3 µm vs 70.0)
    assert found[(False, "kernels")][0] < peak_rpm - 300     # coast-down: earlier peak (measured −565 r/min, 61.3 µm)


def test_phase_and_sign_conventions_end_to_end_against_the_closed_form(tmp_path):
    """Closed form vs the whole chain: blocks off, stiffness_damping, started on the periodic steady
    state (frequency_response.linear_steady_state), simulated, passed through the rig emulator (probes at
    ±45°, 0.2 µm noise, keyphasor at φ ≡ 0, 16-bit board), calibrated back with the emulator's rig file
    and reduced by metrics.ellipse_1x.  The 1X amplitude and phase lag per probe must equal
    frequency_response.steady_state_amplitude_phase and the mean the static sag, within 5 standard
    errors of the least-squares fit under the emulated noise (1000 samples: σ_A = σ·sqrt(2/N) =
    9 nm, σ_phase = σ_A / A = 1.2 mrad, σ_mean = σ/sqrt(N) = 6 nm).  Unlike the acceptance test (the
    simulator on both sides), the reference here is independent of the simulator and of the metrics, so
    a flipped unbalance direction, keyphasor, probe sign or phase convention anywhere would fail it
    (by π in phase or ~2A in amplitude); the orbit must whirl forward (+x → +y, with the shaft)."""
    from amb_validate import metrics, emulator
    from amb_validate.calibration import load_rig, to_displacement
    from amb_validate.model import frequency_response as fr

    p = PARAMS.replace(options=PARAMS.options.replace(amb_force_law="stiffness_damping"))
    y_static, y_hat = fr.linear_steady_state(p)
    fs, sigma = 20000.0, 0.2e-6
    sim = simulate(p, t_end=0.05, sample_rate=fs, blocks=False, y0=y_static + y_hat.real, progress=False)
    chain = emulator.SensorChain(probe_noise=sigma)
    raw = emulator.emulate_from_displacement(sim.to_dataset(), chain=chain, seed=20261214)
    rig_path = tmp_path / "rig.toml"
    rig_path.write_text(emulator.rig_file_text(chain))
    measured = to_displacement(raw, load_rig(rig_path))
    e = metrics.ellipse_1x(measured)

    amp, lag = fr.steady_state_amplitude_phase(p)
    n = measured.sizes["time"]
    sigma_a = sigma * np.sqrt(2.0 / n)
    got_amp = e["amplitude_1x"].values.reshape(4)
    got_lag = e["phase_1x"].values.reshape(4)
    np.testing.assert_allclose(got_amp, amp, rtol=0, atol=5 * sigma_a)
    lag_error = np.angle(np.exp(1j * (got_lag - lag)))
    assert np.all(np.abs(lag_error) < 5 * sigma_a / amp)
    np.testing.assert_allclose(e["mean_position"].values.reshape(4), fr.static_sag(p), rtol=0,
                               atol=5 * sigma / np.sqrt(n))
    assert list(e["whirl"].values) == ["forward", "forward"]
