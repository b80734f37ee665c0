"""Contact equations 21–24, the state layout and initial state, and the one-DOF impact reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amb_validate.model import contact as ct
from amb_validate.model.params import load_params
from amb_validate.model.rotor import planes_from_centre

OMEGA = 12000 * 2 * math.pi / 60


@pytest.fixture(scope="module")
def params():
    return load_params()


def _moving_rotor(t):
    """A rotor translating and tilting linearly in time: q(t), q̇(t)."""
    q0 = np.array([3e-6, -2e-6, 1e-5, -4e-5])
    qd = np.array([1e-3, 2e-3, -5e-3, 3e-3])
    return q0 + qd * t, qd


def test_hole_centres_without_rotor_motion(params):
    rp = params.blocks.pitch_radius
    c, v = ct.hole_centres(params, np.zeros(4), np.zeros(4), 0.0, OMEGA)
    alpha = np.deg2rad([0, 90, 180, 270, 0, 90, 180, 270])
    np.testing.assert_allclose(c, rp * np.column_stack([np.cos(alpha), np.sin(alpha)]), atol=1e-18)
    # rotating holes: speed ω r_p, direction +90° from the radius (rotation turns +x towards +y)
    np.testing.assert_allclose(v, OMEGA * rp * np.column_stack([-np.sin(alpha), np.cos(alpha)]), atol=1e-12)
    quarter = 0.25 * 2 * math.pi / OMEGA
    c_q, _ = ct.hole_centres(params, np.zeros(4), np.zeros(4), quarter, OMEGA)
    # a quarter turn later every hole has moved on by 90°: it sits where the next hole was
    np.testing.assert_allclose(c_q, rp * np.column_stack([np.cos(alpha + math.pi / 2), np.sin(alpha + math.pi / 2)]),
                               atol=1e-15)
    np.testing.assert_allclose(c_q[[0, 1, 2, 4, 5, 6]], c[[1, 2, 3, 5, 6, 7]], atol=1e-15)
    fixed = params.replace(options__holes_rotate=False)
    c_f, v_f = ct.hole_centres(fixed, np.zeros(4), np.zeros(4), quarter, OMEGA)
    np.testing.assert_allclose(c_f, c, atol=1e-18)
    np.testing.assert_array_equal(v_f, 0.0)


def test_hole_centres_follow_the_rotor_axis_at_the_block_planes(params):
    q, qd = _moving_rotor(0.0)
    c, _ = ct.hole_centres(params, q, qd, 0.0, OMEGA)
    c0, _ = ct.hole_centres(params, np.zeros(4), np.zeros(4), 0.0, OMEGA)
    shift = planes_from_centre(params.rotor.block_half_span) @ q  # [left x, left y, right x, right y]
    np.testing.assert_allclose(c[:4] - c0[:4], np.tile(shift[:2], (4, 1)), atol=1e-18)
    np.testing.assert_allclose(c[4:] - c0[4:], np.tile(shift[2:], (4, 1)), atol=1e-18)


def test_hole_velocity_is_the_time_derivative_of_the_centre(params):
    t, h = 1.3e-3, 1e-8
    q, qd = _moving_rotor(t)
    _, v = ct.hole_centres(params, q, qd, t, OMEGA)
    cp, _ = ct.hole_centres(params, *_moving_rotor(t + h), t + h, OMEGA)
    cm, _ = ct.hole_centres(params, *_moving_rotor(t - h), t - h, OMEGA)
    np.testing.assert_allclose(v, (cp - cm) / (2 * h), rtol=1e-6, atol=1e-9)


def test_penetration_rate_is_the_time_derivative_of_penetration(params):
    rng = np.random.default_rng(4)
    c0, _ = ct.hole_centres(params, np.zeros(4), np.zeros(4), 0.0, OMEGA)
    p0 = c0 + rng.normal(scale=0.7e-3, size=(8, 2))
    vb = rng.normal(scale=0.5, size=(8, 2))

    def state(t):
        q, qd = _moving_rotor(t)
        return q, qd, p0 + vb * t, vb

    t, h = 2e-4, 1e-9
    pen = ct.penetration(params, *state(t), t, OMEGA)
    dp = ct.penetration(params, *state(t + h), t + h, OMEGA).delta
    dm = ct.penetration(params, *state(t - h), t - h, OMEGA).delta
    np.testing.assert_allclose(pen.delta_dot, (dp - dm) / (2 * h), rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(np.hypot(pen.normal[:, 0], pen.normal[:, 1]), 1.0, rtol=1e-12)


def test_hertz_force_closed_form_and_never_pulling(params):
    b = params.blocks
    delta = np.array([-1e-6, 0.0, 1e-7, 1e-6, 1e-6])
    rate = np.array([0.0, 1.0, 0.0, 2.0, -20.0])  # the last one: 1 + 0.12·(−20) < 0 would pull
    f = ct.hertz_force(b, delta, rate)
    expected = [0.0, 0.0, 2.4e9 * 1e-7 ** (10 / 9), 2.4e9 * 1e-6 ** (10 / 9) * (1 + 0.12 * 2.0), 0.0]
    np.testing.assert_allclose(f, expected, rtol=1e-12)
    assert np.all(f >= 0)


def test_block_forces_reaction_sign(params):
    rng = np.random.default_rng(5)
    c0, cv = ct.hole_centres(params, np.zeros(4), np.zeros(4), 0.0, OMEGA)
    directions = rng.normal(size=(8, 2))
    directions /= np.hypot(directions[:, 0], directions[:, 1])[:, None]
    depth = rng.uniform(-2e-7, 5e-7, size=8)
    pos = c0 + (params.blocks.clearance + depth)[:, None] * directions
    physical = ct.block_forces(params, np.zeros(4), np.zeros(4), pos, cv, 0.0, OMEGA)
    assert np.count_nonzero(physical.normal_force) == np.count_nonzero(depth > 0) > 0
    np.testing.assert_allclose(physical.normal_force, ct.hertz_force(params.blocks, depth, 0.0), rtol=1e-6)
    # eq. 22: the block is pushed back towards its hole centre
    np.testing.assert_allclose(physical.on_blocks, -physical.normal_force[:, None] * directions, rtol=1e-9, atol=1e-12)
    # Newton's third law: what the rotor feels in each plane cancels what the blocks of that plane feel
    np.testing.assert_allclose(physical.on_rotor_planes[:2], -physical.on_blocks[:4].sum(axis=0), rtol=1e-12)
    np.testing.assert_allclose(physical.on_rotor_planes[2:], -physical.on_blocks[4:].sum(axis=0), rtol=1e-12)
    printed = ct.block_forces(params.replace(options__reaction_sign="as_printed"), np.zeros(4), np.zeros(4), pos, cv, 0.0, OMEGA)
    np.testing.assert_allclose(printed.on_rotor_planes, -physical.on_rotor_planes, rtol=1e-12)
    np.testing.assert_allclose(printed.on_blocks, physical.on_blocks, rtol=1e-12)


def test_pinned_offset_balances_the_centrifugal_load(params):
    b = params.blocks
    d0 = ct.pinned_offset(b, OMEGA)
    assert b.contact_stiffness * d0 ** (10 / 9) == pytest.approx(b.mass * OMEGA**2 * (b.pitch_radius + b.clearance), rel=1e-12)
    assert 1e-7 < d0 < 3e-7  # by hand: (2.5e-3·1579137·0.021/2.4e9)^0.9 ≈ 1.9e-7 m
    assert ct.pinned_offset(b, 0.0) == 0.0


@pytest.mark.parametrize("law, blocks, n_state", [("stiffness_damping", True, 40), ("stiffness_damping", False, 8),
                                                   ("pid", True, 48), ("pid_nonlinear", False, 16)])
def test_state_layout_sizes(params, law, blocks, n_state):
    layout = ct.state_layout(params.replace(options__amb_force_law=law), blocks=blocks)
    assert layout.n_state == n_state
    parts = [layout.q, layout.qdot, layout.block_pos, layout.block_vel, layout.pid_int, layout.pid_filt]
    covered = np.concatenate([np.arange(layout.n_state)[s] for s in parts])
    np.testing.assert_array_equal(covered, np.arange(n_state))  # contiguous, in the documented order


def test_initial_state_pinned_blocks_touch_with_static_penetration(params):
    y0 = ct.initial_state(params, omega=OMEGA)
    layout = ct.state_layout(params)
    pos, vel = y0[layout.block_pos].reshape(8, 2), y0[layout.block_vel].reshape(8, 2)
    pen = ct.penetration(params, y0[layout.q], y0[layout.qdot], pos, vel, 0.0, OMEGA)
    np.testing.assert_allclose(pen.delta, ct.pinned_offset(params.blocks, OMEGA), rtol=1e-6)
    np.testing.assert_allclose(pen.delta_dot, 0.0, atol=1e-12)
    # co-rotating: speed ω times the distance from the rotor axis (rotor at rest at the centre)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    np.testing.assert_allclose(speed, OMEGA * np.hypot(pos[:, 0], pos[:, 1]), rtol=1e-12)
    # the contact force supplies exactly the documented centripetal load
    f = ct.hertz_force(params.blocks, pen.delta, pen.delta_dot)
    b = params.blocks
    np.testing.assert_allclose(f, b.mass * OMEGA**2 * (b.pitch_radius + b.clearance), rtol=1e-6)


def test_initial_state_other_options(params):
    centred = params.replace(options__initial_blocks="centred")
    y0 = ct.initial_state(centred, omega=OMEGA)
    layout = ct.state_layout(centred)
    c0, _ = ct.hole_centres(centred, np.zeros(4), np.zeros(4), 0.0, OMEGA)
    np.testing.assert_allclose(y0[layout.block_pos].reshape(8, 2), c0)
    np.testing.assert_array_equal(y0[layout.block_vel], 0.0)
    fixed = params.replace(options__holes_rotate=False)
    y0 = ct.initial_state(fixed, omega=OMEGA)
    pen = ct.penetration(fixed, y0[:4], y0[4:8], y0[layout.block_pos].reshape(8, 2), y0[layout.block_vel].reshape(8, 2), 0.0, OMEGA)
    np.testing.assert_allclose(pen.delta, 0.0, atol=1e-15)  # on the wall, no centrifugal load
    np.testing.assert_array_equal(y0[layout.block_vel], 0.0)


def test_initial_state_rotor_offset_and_pid_filter(params):
    init = (20e-6, -10e-6, 5e-6, 0.0)
    p = params.replace(rotor__initial_displacement=init, options__amb_force_law="pid")
    for sensing, span in (("sensor", p.rotor.sensor_half_span), ("bearing", p.rotor.bearing_half_span)):
        ps = p.replace(options__amb_sensing=sensing)
        y0 = ct.initial_state(ps, omega=OMEGA, blocks=False)
        layout = ct.state_layout(ps, blocks=False)
        np.testing.assert_allclose(planes_from_centre(p.rotor.sensor_half_span) @ y0[layout.q], init, rtol=1e-12)
        np.testing.assert_array_equal(y0[layout.qdot], 0.0)
        np.testing.assert_array_equal(y0[layout.pid_int], 0.0)
        np.testing.assert_allclose(y0[layout.pid_filt], planes_from_centre(span) @ y0[layout.q], rtol=1e-12)


# ---------------------------------------------------------------------------------------------
# one-DOF impact
# ---------------------------------------------------------------------------------------------

MASS, KS = 2.5e-3, 2.4e9


@pytest.mark.parametrize("v_in", [0.01, 0.3])
def test_undamped_impact_against_hertz_closed_form(v_in):
    result = ct.single_impact(MASS, KS, 0.0, v_in)
    d_max, t_c = ct.hertz_undamped_impact(MASS, KS, v_in)
    assert result.restitution == pytest.approx(1.0, abs=1e-9)  # no damping: elastic
    assert result.duration == pytest.approx(t_c, rel=1e-9)
    assert result.max_penetration == pytest.approx(d_max, rel=1e-9)
    assert result.peak_force == pytest.approx(KS * d_max ** (10 / 9), rel=1e-9)
    # the Beta-function form of the energy integral against plain quadrature of the same integral
    assert ct.hertz_contact_time_quadrature(MASS, KS, v_in) == pytest.approx(t_c, rel=1e-10)


def test_contact_time_closed_form_for_a_linear_spring():
    # n = 1 is a linear spring: half a period, π sqrt(m/k), whatever the speed
    _, t_c = ct.hertz_undamped_impact(MASS, 1e6, 0.7, exponent=1.0)
    assert t_c == pytest.approx(math.pi * math.sqrt(MASS / 1e6), rel=1e-12)


@pytest.mark.parametrize("v_in", [0.01, 0.1])
def test_small_damping_restitution(v_in):
    # first order in c·v: the energy lost along the undamped path is ∮ K c δ^n δ̇² dt = (2/3) c m v³ for any
    # exponent n, so 1 − e ≈ (2/3) c v; the relative error of that is itself of order c·v.
    c = 0.12
    result = ct.single_impact(MASS, KS, c, v_in)
    predicted = 2.0 / 3.0 * c * v_in
    assert (1 - result.restitution) == pytest.approx(predicted, rel=c * v_in)
    assert result.restitution < 1.0


def test_single_impact_rejects_no_approach():
    with pytest.raises(ValueError):
        ct.single_impact(MASS, KS, 0.12, 0.0)
