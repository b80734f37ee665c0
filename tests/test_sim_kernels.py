"""Kernel-level checks of the simulator: the numba right-hand side against the model engineer's numpy
reference (two implementations of docs/model_equations.md agreeing), option effects on dy/dt, and the
same code with NUMBA_DISABLE_JIT=1 reproducing the JIT result."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from amb_validate.model.contact import initial_state, state_layout
from amb_validate.model.params import load_params
from amb_validate.model.reference import reference_rhs
from amb_validate.sim import kernels as K
from amb_validate.sim import option_codes, pack_params, simulate

PARAMS = load_params()
OMEGA = PARAMS.speed


def _random_state(params, rng, *, blocks=True, in_contact=True):
    """A state near the initial one with random rotor motion, blocks pushed into or away from the wall."""
    y = initial_state(params, omega=OMEGA, blocks=blocks)
    lay = state_layout(params, blocks=blocks)
    y[0:2] += rng.normal(0, 1e-5, 2)
    y[2:4] += rng.normal(0, 1e-4, 2)
    y[4:6] += rng.normal(0, 1e-2, 2)
    y[6:8] += rng.normal(0, 1e-1, 2)
    if blocks:
        n = lay.n_blocks
        pos = y[lay.block_pos].reshape(n, 2)
        # push every other block 0.5 µm radially outwards (contact) or 50 µm inwards (free)
        for k in range(n):
            radial = pos[k] / np.hypot(*pos[k])
            pos[k] += radial * (5e-7 if (in_contact and k % 2 == 0) else -5e-5)
        y[lay.block_pos] = pos.ravel()
        y[lay.block_vel] += rng.normal(0, 0.05, 2 * n)
    if lay.has_pid:
        y[lay.pid_int] = rng.normal(0, 1e-8, 4)
        y[lay.pid_filt] = rng.normal(0, 1e-5, 4)
    return y


@pytest.mark.parametrize("law", ["stiffness_damping", "dynamic_stiffness", "pid", "pid_nonlinear"])
@pytest.mark.parametrize("option", [{}, {"holes_rotate": False}, {"block_gravity": False},
                                    {"reaction_sign": "as_printed"}, {"amb_sensing": "bearing"},
                                    {"air_gap": "text"}])
def test_rhs_equals_numpy_reference(law, option):
    """Two implementations: kernels.rhs (scalar numba) == model.reference.reference_rhs (matrix numpy)."""
    params = load_params(options={"amb_force_law": law, **option})
    rng = np.random.default_rng(1)
    p = pack_params(params, omega=OMEGA, blocks=True)
    o = option_codes(params.options, n_blocks=params.blocks.n_blocks)
    for trial in range(3):
        y = _random_state(params, rng)
        t = rng.uniform(0, 0.1)
        ref = reference_rhs(t, y, params, omega=OMEGA, blocks=True)
        got = K.rhs_once(t, y, p, o)
        scale = np.maximum(np.abs(ref), 1e-300)
        assert np.all(np.abs(got - ref) <= 1e-10 * scale + 1e-12 * np.max(np.abs(ref))), (trial, np.argmax(np.abs(got - ref) / scale))


def test_rhs_without_blocks_equals_reference():
    """Blocks off: the shorter state vector and parameter vector, same equations."""
    params = load_params(options={"amb_force_law": "pid"})
    rng = np.random.default_rng(2)
    y = _random_state(params, rng, blocks=False)
    p = pack_params(params, omega=OMEGA, blocks=False)
    o = option_codes(params.options, n_blocks=0)
    np.testing.assert_allclose(K.rhs_once(0.013, y, p, o), reference_rhs(0.013, y, params, omega=OMEGA, blocks=False),
                               rtol=1e-11, atol=1e-12)


def _rhs(params, y, t=0.01, blocks=True):
    n = params.blocks.n_blocks if blocks else 0
    return K.rhs_once(t, y, pack_params(params, omega=OMEGA, blocks=blocks), option_codes(params.options, n_blocks=n))


def test_reaction_sign_flips_only_the_rotor_contact_reaction():
    """as_printed vs physical: block accelerations identical; the rotor's contact part changes sign."""
    phys = load_params()
    printed = load_params(options={"reaction_sign": "as_printed"})
    y = _random_state(phys, np.random.default_rng(3))
    a_phys, a_print = _rhs(phys, y), _rhs(printed, y)
    # rotor acceleration without any contact force: the same rotor state with the blocks off
    base = _rhs(phys, y[:8], blocks=False)[4:8]
    np.testing.assert_array_equal(a_phys[8:], a_print[8:])
    contact_phys = a_phys[4:8] - base
    contact_print = a_print[4:8] - base
    assert np.max(np.abs(contact_phys)) > 1.0  # the reaction of ~80 N per pressed block is not small
    np.testing.assert_allclose(contact_print, -contact_phys, rtol=1e-9, atol=1e-9 * np.max(np.abs(contact_phys)))


def test_block_gravity_only_affects_blocks():
    """block_gravity adds m_s g to the blocks' accelerations and nothing else."""
    on, off = load_params(), load_params(options={"block_gravity": False})
    y = _random_state(on, np.random.default_rng(4))
    lay = state_layout(on)
    a_on, a_off = _rhs(on, y), _rhs(off, y)
    np.testing.assert_array_equal(a_on[:8], a_off[:8])
    diff = (a_on[lay.block_vel] - a_off[lay.block_vel]).reshape(-1, 2)
    np.testing.assert_allclose(diff, np.tile(on.rotor.gravity, (on.blocks.n_blocks, 1)), rtol=1e-9)
    np.testing.assert_array_equal(a_on[lay.block_pos], a_off[lay.block_pos])


def test_holes_rotate_changes_blocks_only_with_blocks_on():
    """holes_rotate: same rotor derivatives without blocks; different block forces with blocks."""
    rot, fixed = load_params(), load_params(options={"holes_rotate": False})
    y0 = _random_state(rot, np.random.default_rng(5), blocks=False)
    np.testing.assert_array_equal(_rhs(rot, y0, blocks=False), _rhs(fixed, y0, blocks=False))
    y = _random_state(rot, np.random.default_rng(5))
    assert not np.allclose(_rhs(rot, y, t=0.0123)[8:], _rhs(fixed, y, t=0.0123)[8:])


def test_air_gap_changes_the_bearing_coefficients():
    """air_gap = text (x0 = 0.125 mm) changes K_xx, K_ix and hence K(ω); nothing else in the packed vector."""
    a = pack_params(load_params(), omega=OMEGA)
    b = pack_params(load_params(options={"air_gap": "text"}), omega=OMEGA)
    changed = set(np.flatnonzero(a != b))
    assert changed == {K.P_K, K.P_C, K.P_KDYN, K.P_KXX, K.P_KIX, K.P_X0}
    assert abs(b[K.P_KXX] / a[K.P_KXX] - 8.0) < 1e-12  # K_xx ∝ 1/x0³


def test_sensing_plane_changes_only_the_bearing_force():
    """amb_sensing = bearing: F_a uses L_a instead of L_c; with the rotor tilted the forces differ."""
    s, b = load_params(), load_params(options={"amb_sensing": "bearing"})
    y = _random_state(s, np.random.default_rng(6), blocks=False)
    a_s, a_b = _rhs(s, y, blocks=False), _rhs(b, y, blocks=False)
    np.testing.assert_array_equal(a_s[:4], a_b[:4])
    assert not np.allclose(a_s[4:8], a_b[4:8])


NOJIT_SCRIPT = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    from amb_validate.model.params import load_params
    from amb_validate.sim import simulate
    p = load_params(options={"holes_rotate": False})
    r = simulate(p, t_end=0.0005, sample_rate=20000.0)
    np.save(sys.argv[1], r.states)
    print(json.dumps(r.stats | {"impacts_t": r.impact_time.tolist()}))
    """
)


def test_pure_python_mode_reproduces_jit(tmp_path):
    """NUMBA_DISABLE_JIT=1 runs the same kernels as plain Python; results equal the JIT run to ~1e-12."""
    out = tmp_path / "nojit.npy"
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    proc = subprocess.run([sys.executable, "-c", NOJIT_SCRIPT, str(out)], env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    stats = json.loads(proc.stdout.strip().splitlines()[-1])
    r = simulate(load_params(options={"holes_rotate": False}), t_end=0.0005, sample_rate=20000.0)
    nojit = np.load(out)
    assert stats["steps"] == r.stats["steps"] and stats["rhs_evaluations"] == r.stats["rhs_evaluations"]
    scale = np.max(np.abs(r.states), axis=0) + 1e-30
    assert np.max(np.abs(nojit - r.states) / scale) < 1e-12
    np.testing.assert_allclose(stats["impacts_t"], r.impact_time, rtol=0, atol=1e-15)
    assert r.stats["impacts"] > 0  # the window contains impacts: the event code ran in both modes


# ---- variable speed (speed profile at the end of the packed vector) ------------------------------------

from amb_validate.model import amb as amb_eq  # noqa: E402
from amb_validate.model.rotor import mass_matrix  # noqa: E402
from amb_validate.model.speed_profile import RPM, SpeedProfile  # noqa: E402

PROFILE = SpeedProfile.from_samples([0.0, 0.004, 0.011, 0.02], [9000.0, 12500.0, 11000.0, 14000.0])


@pytest.mark.parametrize("rpm", [500.0, 3000.0, 12000.0, 45000.0])
def test_bearing_coefficients_in_the_kernel_equal_model_amb(rpm):
    """Closed form of Re/Im G_PID(jω) in the kernel == model/amb.py's complex evaluation (eqs. 5-6)."""
    p = pack_params(PARAMS, omega=OMEGA)
    w = rpm * RPM
    k, c, kd = K.bearing_coefficients(w, p)
    assert k == pytest.approx(amb_eq.stiffness(PARAMS.amb, w), rel=1e-13)
    assert c == pytest.approx(amb_eq.damping(PARAMS.amb, w), rel=1e-13)
    assert kd == pytest.approx(amb_eq.dynamic_stiffness(PARAMS.amb, w), rel=1e-13)


def test_shaft_motion_in_the_kernel_equals_the_profile():
    """The kernel's bisection + quadratic φ == SpeedProfile's numpy evaluation, at knots, between, outside."""
    p = pack_params(PARAMS, omega=float(PROFILE.speed(0.0)), speed_profile=PROFILE)
    nb = PARAMS.blocks.n_blocks
    assert p.shape[0] == K.n_params(nb, PROFILE.time.size) and p[K.profile_index(nb)] == PROFILE.time.size
    ts = np.concatenate([PROFILE.time, np.linspace(-0.01, 0.03, 97)])
    for t in ts:
        w, a, phi = K.shaft_motion(float(t), p, nb)
        assert w == pytest.approx(float(PROFILE.speed(t)), rel=1e-14)
        assert a == pytest.approx(float(PROFILE.acceleration(t)), rel=1e-12, abs=1e-9)
        assert phi == pytest.approx(float(PROFILE.angle(t)), rel=1e-13, abs=1e-12)
    # the constant-speed vector (no profile block, the length of before) and a count of 0 both mean ω t
    p0 = pack_params(PARAMS, omega=OMEGA)
    assert p0.shape[0] == K.n_params(nb)
    assert K.shaft_motion(0.3, p0, nb) == (OMEGA, 0.0, OMEGA * 0.3)
    assert K.shaft_motion(0.3, np.r_[p0, 0.0], nb) == (OMEGA, 0.0, OMEGA * 0.3)


@pytest.mark.parametrize("law", ["stiffness_damping", "dynamic_stiffness", "pid", "pid_nonlinear"])
@pytest.mark.parametrize("holes_rotate", [True, False])
def test_rhs_with_a_profile_is_the_reference_at_the_instantaneous_speed_plus_acceleration_terms(law, holes_rotate):
    """Two implementations: at time t the kernel with a profile equals reference_rhs at constant ω(t), taken
    at the time t' = φ(t)/ω(t) where ω t' is the profile's angle, plus the terms of ω̇: the tangential
    unbalance force −m e ω̇ (−sin φ, cos φ) and the tilt rate of the spin momentum J_z ω̇ (θy, −θx)."""
    params = load_params(options={"amb_force_law": law, "holes_rotate": holes_rotate})
    rng = np.random.default_rng(7)
    p = pack_params(params, omega=float(PROFILE.speed(0.0)), speed_profile=PROFILE)
    o = option_codes(params.options, n_blocks=params.blocks.n_blocks)
    rotor = params.rotor
    for t in (0.002, 0.0071, 0.015):
        y = _random_state(params, rng)
        w, a, phi = float(PROFILE.speed(t)), float(PROFILE.acceleration(t)), float(PROFILE.angle(t))
        ref = reference_rhs(phi / w, y, params, omega=w, blocks=True)
        extra = np.zeros(4)
        me = rotor.mass * rotor.unbalance_eccentricity
        extra[0] = me * a * math.sin(phi + rotor.unbalance_phase)
        extra[1] = -me * a * math.cos(phi + rotor.unbalance_phase)
        extra[2] = -rotor.polar_moment * a * y[3]
        extra[3] = rotor.polar_moment * a * y[2]
        ref[4:8] += np.linalg.solve(mass_matrix(rotor), extra)
        got = K.rhs_once(t, y, p, o)
        scale = np.maximum(np.abs(ref), 1e-300)
        assert np.all(np.abs(got - ref) <= 1e-9 * scale + 1e-12 * np.max(np.abs(ref))), (t, np.argmax(np.abs(got - ref) / scale))


def test_kernel_contact_time_factor_is_the_hertz_closed_form():
    """The kernel's first-step estimate uses t_c = F·δ_max/v; F must be the undamped Hertz closed form
    (2/p)·B(1/p, 1/2), p = 19/9, checked against the energy-integral quadrature of model.contact."""
    from amb_validate.model.contact import hertz_contact_time_quadrature, hertz_undamped_impact
    from amb_validate.sim.kernels import HERTZ_DURATION_FACTOR

    d_max, _ = hertz_undamped_impact(2.5e-3, 2.4e9, 0.1)
    t_quad = hertz_contact_time_quadrature(2.5e-3, 2.4e9, 0.1)
    assert HERTZ_DURATION_FACTOR * d_max / 0.1 == pytest.approx(t_quad, rel=1e-9)
