"""sim/_block_modes.py's projection impulse against the mechanics of a perfectly plastic micro-impact at
the block plane: after the projection the block's radial velocity relative to its hole is the constraint's
rate ṙ (the kinematics of the rotor at z: v_hole = v_o + ω_rotor × z, block gap as in _gap_geometry), and
the impulse conserves the linear momentum m_r v_o + m_s Σ v_k and the tilt momenta J θ̇x − Σ z_k m_s v_ky,
J θ̇y + Σ z_k m_s v_kx of rotor + blocks (the reaction the paper's physics has; Newton's third law).

The kernel function is called directly on hand-made states: it compiles alone (a few seconds), no run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amb_validate.model.contact import initial_state
from amb_validate.model.params import load_params
from amb_validate.sim import kernels as K
from amb_validate.sim.simulate import option_codes, pack_params

P = load_params()  # physical reaction, 8 blocks, holes turning
NB = P.blocks.n_blocks


def _setup(seed):
    omega = P.speed
    packed = pack_params(P, omega=omega, blocks=True)
    opts = option_codes(P.options, n_blocks=NB)
    work = K.prepare_work(packed, opts)
    rng = np.random.default_rng(seed)
    y = initial_state(P, omega=omega, blocks=True).copy()
    y[4:8] += rng.normal(scale=[1e-3, 1e-3, 1e-2, 1e-2])  # rotor velocities [m/s, rad/s]
    iv = 8 + 2 * NB
    y[iv:iv + 2 * NB] += rng.normal(scale=0.05, size=2 * NB)  # block velocities [m/s]
    return packed, opts, work, y


def _momenta(y, packed):
    """(P_x, P_y, H_x, H_y) of rotor + blocks [N s, N m s]: block k at z_k = ∓L_s (left blocks first)."""
    mr, j, ms, ls = packed[K.P_MR], packed[K.P_J], packed[K.P_MS], packed[K.P_LS]
    iv = 8 + 2 * NB
    vb = y[iv:iv + 2 * NB].reshape(NB, 2)
    z = np.where(np.arange(NB) < NB // 2, -ls, ls)
    return np.array([mr * y[4] + ms * vb[:, 0].sum(), mr * y[5] + ms * vb[:, 1].sum(),
                     j * y[6] - ms * np.sum(z * vb[:, 1]), j * y[7] + ms * np.sum(z * vb[:, 0])])


def _radial_state(t, y, packed, opts, work, k):
    rate = packed[K.P_OMEGA]
    _dx, _dy, r, rdot = K._gap_geometry(y, packed, opts, work, k, rate, math.cos(rate * t), math.sin(rate * t))
    return r, rdot


@pytest.mark.parametrize("k", [0, 5])  # a left and a right block (z = −L_s, +L_s)
def test_projection_sets_the_relative_radial_velocity_and_conserves_momentum(k):
    """A block at its present radius is given the target rate ṙ = 3 mm/s: afterwards its radial velocity
    relative to the hole is exactly ṙ (the impulse J = (u_r − ṙ)/(1/m_s + 1/m_r + z²/J_t) leaves nothing
    of the off-rate: Δu_r = −J (1/m_s + 1/m_r + z²/J_t)), and the linear and tilt momenta of rotor + blocks
    are those before (to round-off).  Fails with z²/J dropped from the impulse or a moment's sign flipped."""
    packed, opts, work, y = _setup(seed=k)
    t = 1.234e-3
    r0, rdot0 = _radial_state(t, y, packed, opts, work, k)
    before = _momenta(y, packed)
    target = 3e-3
    K._project_block(t, y, packed, opts, work, k, r0, target, 0.0)
    r1, rdot1 = _radial_state(t, y, packed, opts, work, k)
    assert abs(rdot0 - target) > 1e-2  # there was something to remove
    assert r1 == pytest.approx(r0, rel=1e-12)
    assert rdot1 == pytest.approx(target, abs=1e-9 * abs(rdot0 - target))
    after = _momenta(y, packed)
    scale = np.abs(before).max() + packed[K.P_MS] * abs(rdot0)
    np.testing.assert_allclose(after, before, rtol=0, atol=1e-12 * scale)
