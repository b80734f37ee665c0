"""The numpy reference RHS: agreement with the closed-form linear model, conservation laws, equilibria."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amb_validate.errors import SolverError
from amb_validate.model import amb as amb_eq
from amb_validate.model import frequency_response as fr
from amb_validate.model.contact import hole_centres, initial_state, penetration, pinned_offset, single_impact, state_layout
from amb_validate.model.params import load_params
from amb_validate.model.reference import reference_outputs, reference_rhs, reference_solve
from amb_validate.model.rotor import external_force, mass_matrix, planes_from_centre

OMEGA = 12000 * 2 * math.pi / 60
REVOLUTION = 2 * math.pi / OMEGA


def _params(law="stiffness_damping", **changes):
    return load_params(options={"amb_force_law": law}).replace(**changes)


@pytest.mark.parametrize("law", ["stiffness_damping", "dynamic_stiffness", "pid"])
@pytest.mark.parametrize("sensing", ["sensor", "bearing"])
def test_rhs_is_the_linear_state_matrix_without_blocks(law, sensing):
    # two implementations: the RHS (functions of amb/rotor) and the assembled first-order matrix
    p = _params(law, options__amb_sensing=sensing, rotor__bearing_half_span=0.09, rotor__sensor_half_span=0.12)
    n = state_layout(p, blocks=False).n_state
    rng = np.random.default_rng(7)
    a_ss = fr.state_matrix(p, OMEGA)
    for t in (0.0, 3.1e-4):
        y = rng.normal(size=n) * 1e-5
        forcing = np.zeros(n)
        forcing[4:8] = np.linalg.solve(mass_matrix(p.rotor), external_force(p.rotor, OMEGA, t))
        np.testing.assert_allclose(reference_rhs(t, y, p, omega=OMEGA, blocks=False), a_ss @ y + forcing,
                                   rtol=1e-10, atol=1e-12 * np.abs(a_ss @ y).max())


def test_blocks_off_steady_state_matches_unbalance_response_plus_sag():
    # transients decay with the slowest rate 688 1/s: after 30 ms they are below 1e-9 of the response
    p = _params()
    t_eval = np.linspace(0.03, 0.04, 200)
    sol = reference_solve(p, omega=OMEGA, t_end=0.04, t_eval=t_eval, blocks=False)
    predicted = (fr.unbalance_response(p, OMEGA)[:, None] * np.exp(1j * OMEGA * t_eval)).real + fr.static_sag(p, OMEGA)[:, None]
    x = sol.sensor_displacement(p)
    assert np.abs(x - predicted).max() < 1e-6 * np.abs(predicted).max()  # far inside the 0.1 % asked for


@pytest.mark.parametrize("law", ["pid", "dynamic_stiffness"])
def test_periodic_solution_from_its_own_initial_state(law):
    # the laws whose transients do not die out within a short run (PID: integral mode at −7 1/s; dynamic
    # stiffness: no damping at all) are started on the closed-form steady state (gravity equilibrium +
    # synchronous response, controller states included) and must stay on it: integration vs closed form
    p = _params(law, rotor__bearing_half_span=0.09)
    y_static, y_hat = fr.linear_steady_state(p, OMEGA)
    t_eval = np.linspace(0, 4 * REVOLUTION, 97)
    sol = reference_solve(p, omega=OMEGA, t_end=t_eval[-1], t_eval=t_eval, blocks=False, y0=y_static + y_hat.real)
    predicted = (fr.unbalance_response(p, OMEGA)[:, None] * np.exp(1j * OMEGA * t_eval)).real \
        + fr.static_sag(p, OMEGA)[:, None]
    assert np.abs(sol.sensor_displacement(p) - predicted).max() < 1e-7 * np.abs(predicted).max()


def test_pid_nonlinear_linearises_to_pid():
    lin, nonlin = _params("pid"), _params("pid_nonlinear")
    rng = np.random.default_rng(8)
    y = rng.normal(size=16)
    errors = []
    for scale in (1e-7, 1e-8):
        y_s = y * scale
        d_lin = reference_rhs(0.0, y_s, lin, omega=OMEGA, blocks=False)
        d_non = reference_rhs(0.0, y_s, nonlin, omega=OMEGA, blocks=False)
        f_lin = d_lin[4:8] - reference_rhs(0.0, np.zeros(16), lin, omega=OMEGA, blocks=False)[4:8]
        errors.append(np.abs(d_non[4:8] - d_lin[4:8]).max() / np.abs(f_lin).max())
    assert errors[1] < 0.2 * errors[0]  # the difference is of second order in the state
    assert errors[0] < 1e-2


def test_pid_nonlinear_clips_the_current_and_refuses_touching():
    p = _params("pid_nonlinear")
    layout = state_layout(p, blocks=False)
    y = np.zeros(layout.n_state)
    y[layout.q] = [0.1e-3, 0, 0, 0]  # 0.1 mm: the unclipped PID would ask for 8000·2.3·1e-4 = 1.8 A
    y[layout.pid_int] = 5e-3  # a large integral drives the current into its limit
    d = reference_rhs(0.0, y, p, omega=OMEGA, blocks=False)
    out = reference_outputs(0.0, y, p, omega=OMEGA, blocks=False)
    b = planes_from_centre(p.rotor.bearing_half_span) @ y[layout.q]
    np.testing.assert_allclose(out["amb_force"], amb_eq.magnet_force(p.amb, b, -p.amb.current_limit), rtol=1e-12)
    assert np.all(np.isfinite(d))
    y[layout.q] = [0.3e-3, 0, 0, 0]  # beyond the 0.25 mm air gap
    with pytest.raises(SolverError, match="touches the magnet"):
        reference_rhs(0.01, y, p, omega=OMEGA, blocks=False)


def _free_params(reaction_sign):
    """No bearing force (``_amb_off``), no gravity, no unbalance: only contact forces act."""
    return _params(rotor__unbalance_eccentricity=0.0, rotor__gravity=(0.0, 0.0), options__block_gravity=False,
                   options__reaction_sign=reaction_sign)


def _total_momentum(p, sol):
    blocks = sol.y[sol.layout.block_vel].reshape(p.blocks.n_blocks, 2, -1).sum(axis=0)
    return p.rotor.mass * sol.y[4:6] + p.blocks.mass * blocks


def test_momentum_is_conserved_only_with_the_physical_reaction():
    t_eval = np.linspace(0, 1.5e-4, 16)  # about ten contact periods of the pinned blocks
    drift = {}
    for sign in ("physical", "as_printed"):
        p = _free_params(sign)
        y0 = initial_state(p, omega=OMEGA)
        y0[4:8] = [0.05, -0.03, 0.2, 0.1]  # the rotor moves and tilts into the pinned blocks
        sol = reference_solve(p, omega=OMEGA, t_end=t_eval[-1], t_eval=t_eval, y0=y0, _amb_off=True)
        momentum = _total_momentum(p, sol)
        drift[sign] = np.abs(momentum - momentum[:, :1]).max() / np.abs(momentum[:, 0]).max()
    assert drift["physical"] < 1e-12
    assert drift["as_printed"] > 1e-3  # eq. 24 + eq. 7 as printed push rotor and block the same way


def _pinned_penetration(p, sol):
    lay = sol.layout
    n = p.blocks.n_blocks
    return np.array([penetration(p, sol.y[lay.q, k], sol.y[lay.qdot, k], sol.y[lay.block_pos, k].reshape(n, 2),
                                 sol.y[lay.block_vel, k].reshape(n, 2), sol.t[k], OMEGA).delta
                     for k in range(sol.t.size)])


@pytest.mark.parametrize("block_gravity, tolerance", [(False, 5e-5), (True, 1e-3)])
def test_pinned_blocks_are_an_equilibrium_of_the_rotating_holes(block_gravity, tolerance):
    # rotor held at the centre; blocks must ride their holes' outer walls through a quarter turn.  The
    # tolerance: δ₀ leaves out δ₀ itself in the centrifugal radius (1e-5 relative); block gravity
    # m_s g ≈ 0.025 N against the 83 N centrifugal load moves δ by about 3e-4 δ₀.
    p = _params(options__block_gravity=block_gravity)
    t_eval = np.linspace(0, REVOLUTION / 4, 26)
    sol = reference_solve(p, omega=OMEGA, t_end=t_eval[-1], t_eval=t_eval, rtol=1e-8, _hold_rotor=True)
    delta = _pinned_penetration(p, sol)
    d0 = pinned_offset(p.blocks, OMEGA)
    assert np.abs(delta / d0 - 1).max() < tolerance
    # and they have turned with the holes: block 0 is now at +y
    pos = sol.y[sol.layout.block_pos, -1].reshape(-1, 2)
    assert pos[0, 1] == pytest.approx(p.blocks.pitch_radius + p.blocks.clearance + d0, rel=1e-6)


@pytest.mark.slow
def test_pinned_blocks_stay_pinned_for_a_whole_revolution():
    # a whole turn: gravity on the blocks takes every direction relative to the holes
    p = _params()
    t_eval = np.linspace(0, REVOLUTION, 81)
    sol = reference_solve(p, omega=OMEGA, t_end=t_eval[-1], t_eval=t_eval, rtol=1e-8, _hold_rotor=True)
    delta = _pinned_penetration(p, sol)
    assert np.abs(delta / pinned_offset(p.blocks, OMEGA) - 1).max() < 1e-3


def test_outputs_with_blocks():
    p = _params()
    y0 = initial_state(p, omega=OMEGA)
    out = reference_outputs(0.0, y0, p, omega=OMEGA)
    assert out["displacement"].shape == (4,) and out["amb_force"].shape == (4,)
    assert out["block_position"].shape == (8, 2)
    np.testing.assert_allclose(out["penetration"], pinned_offset(p.blocks, OMEGA), rtol=1e-6)
    np.testing.assert_allclose(out["contact_force"], p.blocks.mass * OMEGA**2 * 0.021, rtol=1e-6)


def test_head_on_impact_on_a_held_rotor_matches_the_one_dof_reference():
    # one block thrown at its hole wall (holes not turning, rotor held, no gravity on the blocks) is the
    # one-DOF Hertz impact: onset time, duration, peak force and rebound must agree with single_impact
    p = _params(options__holes_rotate=False, options__block_gravity=False, options__initial_blocks="centred")
    layout = state_layout(p)
    y0 = initial_state(p, omega=OMEGA)
    centres, _ = hole_centres(p, np.zeros(4), np.zeros(4), 0.0, OMEGA)
    u = np.array([-1.0, -1.0]) / math.sqrt(2)
    v, gap = 0.14, 1e-7
    pos, vel = y0[layout.block_pos].reshape(8, 2), y0[layout.block_vel].reshape(8, 2)
    pos[0] = centres[0] + (p.blocks.clearance - gap) * u
    vel[0] = v * u
    y0[layout.block_pos], y0[layout.block_vel] = pos.ravel(), vel.ravel()
    one_dof = single_impact(p.blocks.mass, p.blocks.contact_stiffness, p.blocks.contact_damping, v)
    sol = reference_solve(p, omega=OMEGA, t_end=2 * gap / v + 1.2 * one_dof.duration, y0=y0, impacts=True,
                          _hold_rotor=True)
    imp = sol.impacts
    assert imp.block.tolist() == [0]
    assert imp.time[0] == pytest.approx(gap / v, rel=1e-8)
    assert imp.end_time[0] - imp.time[0] == pytest.approx(one_dof.duration, rel=1e-6)
    assert imp.peak_force[0] == pytest.approx(one_dof.peak_force, rel=1e-6)
    rebound = -(sol.y[layout.block_vel, -1].reshape(8, 2)[0] @ u) / v
    assert rebound == pytest.approx(one_dof.restitution, rel=1e-7)
