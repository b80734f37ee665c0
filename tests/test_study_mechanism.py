"""study.mechanism: added mass (closed form against the simulator), free/forced split, energy books,
and the ideal-impact-damper bound on what 20 g of blocks can do."""

from __future__ import annotations

import numpy as np
import pytest

from amb_validate.model.params import load_params
from amb_validate.sim.simulate import simulate
from amb_validate.study import mechanism as M
from amb_validate.study.readings import apply_reading, random_block_placement

PARAMS = load_params()
T = np.arange(5001) / 50_000.0


def test_linear_time_response_is_the_simulator_without_blocks_closed_form():
    for rd in ("physical", "paper_literal"):
        p = apply_reading(PARAMS, rd)
        x = simulate(p, blocks=False, rtol=1e-9, atol=1e-13).displacement.reshape(-1, 4)
        np.testing.assert_allclose(M.linear_time_response(p, T), x, atol=2e-3 * np.abs(x).max())


@pytest.mark.parametrize("rd", ["physical", "eq5-rot-g-print", "eq6-rot-g-phys", "eq6-rot-g-print"])
def test_pinned_blocks_change_the_response_as_the_added_mass_closed_form_says(rd):
    """Pinned co-rotating blocks = ±8 m_s at the block planes: the p-p reduction over 0–0.1 s of the
    simulator equals the closed form's within 0.3 points (the rest is the 70 kHz contact compliance)."""
    p = apply_reading(PARAMS, rd)
    closed = 1 - np.ptp(M.linear_time_response(M.pinned_equivalent(p), T)[:, 0]) / np.ptp(
        M.linear_time_response(p, T)[:, 0])
    sim = 1 - np.ptp(simulate(p, blocks=True).displacement[:, 0, 0]) / np.ptp(
        simulate(p, blocks=False).displacement[:, 0, 0])
    assert abs(sim - closed) < 3e-3
    assert np.sign(closed) == np.sign(sim) or abs(closed) < 1e-3


def test_as_printed_reaction_is_negative_added_mass():
    p = apply_reading(PARAMS, "eq6-rot-g-print")
    eq = M.pinned_equivalent(p)
    dm = p.blocks.n_blocks * p.blocks.mass
    assert eq.rotor.mass == pytest.approx(p.rotor.mass - dm)
    assert eq.rotor.mass * eq.rotor.unbalance_eccentricity == pytest.approx(p.rotor.mass * p.rotor.unbalance_eccentricity)
    assert M.block_mass_ratio(p) == pytest.approx(0.02 / 2.14)


def test_energy_books_close_when_the_contact_has_no_damping():
    """eq. 6, fixed holes, rattling blocks, c_s = 0: nothing dissipates, so W_d stays at the books'
    numerical error (< 0.1 % of the free-vibration energy); with the printed 0.12 s/m it is positive."""
    base = apply_reading(PARAMS, "eq6-fix-g-phys").replace(rotor__unbalance_eccentricity=2e-6)
    e_free = M.free_vibration_energy(base)
    out = {}
    for cs in (0.0, 0.12):
        p = base.replace(blocks__contact_damping=cs)
        r = simulate(p, blocks=True, t_end=0.03, sample_rate=200_000.0, y0=random_block_placement(p, p.speed, 3),
                     rtol=1e-8, atol=1e-12)
        out[cs] = M.energy_balance(r)["dissipated"][-1]
    assert abs(out[0.0]) < 1e-3 * e_free
    assert out[0.12] > 0


def test_free_forced_split_without_blocks_is_undamped_for_eq6():
    """eq. 6 has no damping: the free part of a no-block run keeps its envelope (ζ ≈ 0); eq. 5 damps
    it, so late in the run the simulated trace is the closed-form forced part alone (the
    forced part from the steady-state solution, the trace from the simulator: two computations)."""
    p = apply_reading(PARAMS, "paper_literal")
    r = simulate(p, blocks=False)
    split = M.free_forced_split(p, r.time, r.displacement)
    assert abs(split["zeta_eq"]) < 1e-3
    assert split["envelope"][-5:].mean() == pytest.approx(split["envelope"][:5].mean(), rel=0.03)
    phys = apply_reading(PARAMS, "physical")
    r5 = simulate(phys, blocks=False, rtol=1e-9, atol=1e-13)
    s5 = M.free_forced_split(phys, r5.time, r5.displacement)
    late = r5.time > 0.05
    assert np.abs(s5["free"][late]).max() < 1e-3 * s5["ptp_forced"]
    assert s5["ptp_forced"] == pytest.approx(np.ptp(r5.displacement[late, 0, 0]), rel=1e-3)
    assert s5["zeta_eq"] > 0.05  # decays (eq. 6: < 1e-3)


def test_free_vibration_envelope_is_the_amplitude_of_the_free_part():
    """A trace built as the closed-form forced part plus A·e^{−σt}·cos(3ωt) (three cycles per
    revolution, so its RMS over a revolution is exactly amplitude/√2): the envelope at each revolution's
    centre is A·e^{−σt} to the decay within the revolution, and ζ_eq = σ/ω_f."""
    p = apply_reading(PARAMS, "paper_literal")
    w = p.speed
    t = np.arange(5001) / 50_000.0
    amp, sigma = 20e-6, 5.0  # σ·period = 0.025: the decay within a revolution is below 1e-3
    free = amp * np.exp(-sigma * t) * np.cos(3 * w * t)
    x = M.forced_response(p, t).copy()
    x[:, 0] += free
    split = M.free_forced_split(p, t, x)
    np.testing.assert_allclose(split["free"], free, atol=1e-15)
    expected = amp * np.exp(-sigma * split["envelope_time"])
    np.testing.assert_allclose(split["envelope"], expected, rtol=2e-3)
    assert split["zeta_eq"] == pytest.approx(sigma / split["free_frequency"], rel=1e-3)


def test_ideal_damper_without_mass_or_with_elastic_impacts_removes_nothing():
    w = 1500.0
    none = M.ideal_damper_decay(0.0, w, [0.01, 0.05], restitutions=(0.0,))
    np.testing.assert_allclose(none["best"], 1.0, atol=1e-4)
    light = M.ideal_damper_decay(0.0093, w, [0.05], restitutions=(0.5,))
    heavy = M.ideal_damper_decay(0.1, w, [0.05], restitutions=(0.5,))
    assert heavy["best"][0] < light["best"][0] < 1.0


def test_paper_window_bound_is_far_below_35_percent():
    """The best ideal impact damper of 20 g on 2.14 kg cannot take 35 % off the p-p over 0–0.1 s of
    the eq. 6 reading (centred start), and the damping ratio that would is many times what it reaches."""
    p = apply_reading(PARAMS, "paper_literal")
    b = M.ptp_reduction_bound(p, (0.0, 0.1))
    assert b["bound"] < 0.15
    assert M.required_zeta(p, 0.35, (0.0, 0.1)) > 5 * b["zeta_ideal_at_end"]
    assert np.isnan(M.required_zeta(apply_reading(PARAMS, "physical"), 0.30, (0.0, 0.1)))


@pytest.mark.parametrize("rd,expected", [
    ("physical", [9104, 9526, 9792]),  # eq. 5
    ("paper_literal", [15875, 22262, 23199]),  # eq. 6
    ("pidnl-rot-g-phys", [8775, 9465, 9753]),  # the PID law linearised at the centre
])
def test_study_critical_speeds_are_the_damped_reading_of_the_model(rd, expected):
    """The speed map's critical speeds (docs/reproduction.md, values stored as found to 1 r/min) are the
    damped crossings Im λ(Ω) = Ω of model.critical_speeds, one per mode pair, with that mode's ζ."""
    from amb_validate.model.critical_speeds import mode_crossings

    p = apply_reading(PARAMS, rd)
    study = M.critical_speeds(p)
    model = mode_crossings(p, 1000, 32000, reading="damped")
    assert [c["rpm"] for c in study] == pytest.approx(expected, abs=1.0)
    assert [c["rpm"] for c in study] == pytest.approx([c.speed_rpm for c in model], abs=1e-3)
    assert [c["zeta"] for c in study] == pytest.approx([c.damping_ratio for c in model], abs=1e-6)


def test_tuned_absorber_caveat_numbers():
    """ζ = √μ/2 of an optimally tuned absorber, its p-p reduction (consistent with ``required_zeta``, the
    inverse map), and the blocks' pendulum ω·√(r_p/c) against the rotor's free mode: far apart."""
    p = apply_reading(PARAMS, "paper_literal")
    c = M.tuned_absorber_caveat(p, pitch_radii=(0.02,))
    mu = M.block_mass_ratio(p)
    assert c["zeta_tuned"] == pytest.approx(np.sqrt(mu) / 2)
    assert M.required_zeta(p, c["reduction_tuned"], (0.0, 0.1)) == pytest.approx(c["zeta_tuned"], rel=1e-3)
    assert c["pendulum_over_omega"] == [pytest.approx(np.sqrt(0.02 / p.blocks.clearance))]
    assert c["free_frequency_over_omega"] == pytest.approx(M.free_frequency(p) / p.speed)
    assert c["pendulum_over_omega"][0] > 3 * c["free_frequency_over_omega"]
    assert c["gravity_pendulum_over_omega"] == pytest.approx(np.sqrt(9.81 / p.blocks.clearance) / p.speed, rel=1e-3)
