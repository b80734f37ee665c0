"""sim/block_model.py's fallback thresholds against their closed forms, worked by hand: the centrifugal
load m_s ω² (r_p + cl) of a block in a turning hole exceeds its weight above ω_c = √(g/(r_p + cl))
(206.3 r/min for the paper's holes: r_p 20 mm, cl 1 mm, |g| = 9.80 m/s²), and the as-printed reading's
added-mass bound n m_s (1/m_r + L_s²/J) reaches 0.5 at a block mass of 0.5/(n (1/m_r + L_s²/J)).  No
kernel runs (effective_block_model decides before any integration)."""

from __future__ import annotations

import math
import warnings

import pytest

from amb_validate.model.params import load_params
from amb_validate.sim.simulate import SolverSettings, effective_block_model

P = load_params()


def _decide(params, rpm):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # effective_block_model itself never warns (the caller does)
        return effective_block_model(params, blocks=True, solver=SolverSettings(), omega_min=rpm * 2 * math.pi / 60)


def test_blocks_can_be_pinned_above_the_speed_where_the_centrifugal_load_exceeds_gravity():
    """1 % below ω_c the blocks cannot be pinned (Hertz, with the reason), 1 % above they can.  Fails with
    ω for ω² (the threshold at 4 457 r/min) or the clearance left out of the radius (2.5 % higher)."""
    b = P.blocks
    g = math.hypot(*P.rotor.gravity)
    rpm_c = math.sqrt(g / (b.pitch_radius + b.clearance)) * 60 / (2 * math.pi)
    assert rpm_c == pytest.approx(206.3, abs=0.1)
    model, note = _decide(P, 0.99 * rpm_c)
    assert model == "hertz" and "cannot be pinned" in note
    assert _decide(P, 1.01 * rpm_c) == ("hybrid", "")
    # without block gravity nothing holds the blocks off their walls but the shaft's own motion: pinned
    no_g = P.replace(options=P.options.replace(block_gravity=False))
    assert _decide(no_g, 0.5 * rpm_c) == ("hybrid", "")


def test_as_printed_added_mass_bound():
    """reaction_sign = as_printed subtracts n m_s at the block planes: the bound n m_s (1/m_r + L_s²/J) < 0.5
    keeps the mass matrix positive definite.  2 % below the block mass where it reaches 0.5: hybrid; 2 %
    above: Hertz, the reason naming the singular mass matrix.  Fails with L_s for L_s²."""
    r, b = P.rotor, P.blocks
    m_star = 0.5 / (b.n_blocks * (1 / r.mass + r.block_half_span**2 / r.transverse_moment))
    printed = P.replace(allow_outside_ranges=True).replace(options=P.options.replace(reaction_sign="as_printed"))
    assert _decide(printed.replace(blocks__mass=0.98 * m_star), 12000.0) == ("hybrid", "")
    model, note = _decide(printed.replace(blocks__mass=1.02 * m_star), 12000.0)
    assert model == "hertz" and "singular" in note


def test_hybrid_needs_dopri5_with_event_location():
    """The hybrid model releases and captures blocks at located events (DESIGN.md, "Block model"): DOPRI5
    without event location, RKF45 and RK4 integrate the Hertz model and say why (no warning: the solver
    was chosen)."""
    for solver, words in ((SolverSettings(events=False), "events=False"), (SolverSettings(method="rkf45", events=False), "rkf45"),
                          (SolverSettings(method="rk4", step=1e-6, events=False), "rk4")):
        model, note = _decide_with(P, 12000.0, solver)
        assert model == "hertz" and words in note and "Hertz" in note


def _decide_with(params, rpm, solver):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return effective_block_model(params, blocks=True, solver=solver, omega_min=rpm * 2 * math.pi / 60)
