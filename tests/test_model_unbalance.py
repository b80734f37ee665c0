"""Static and couple unbalance in the model (issue 25, item 1): the two-plane conversions, the closed forms and
the simulator against an independent closed form of the conical mode with gyroscopics.

The independent reference, derived here by hand (not from ``frequency_response``, the kernels or the filter's
matrices).  With eq. 5 (bearing force F = K s + C ṡ per axis at the bearing planes z = ±L_a, s the displacement
at the sensor planes z = ±L_c) the symmetric rigid rotor splits into two complex one-degree-of-freedom
equations.  With r = x_o + j y_o and the tilt β = θy − j θx (so that x(z) + j y(z) = r + z β):

    cylindrical   m r̈ − 2C ṙ − 2K r = ω² S e^{jωt} + m (g_x + j g_y)
    conical       J β̈ − j ω J_z β̇ − 2 L_a L_c (C β̇ + K β) = ω² C_u e^{jωt}

(the gyroscopic term from J θ̈x + ω J_z θ̇y = M_x, J θ̈y − ω J_z θ̇x = M_y, and M_y − j M_x = Σ z (F_x + j F_y) =
2 L_a L_c (K β + C β̇) + ω² C_u e^{jωt} for the bearing forces and the couple unbalance C_u).  Steady state:

    r = A e^{jωt},  A = ω² S / (−m ω² − 2K − 2jCω)
    β = B e^{jωt},  B = ω² C_u / ((J_z − J) ω² − 2 L_a L_c K − 2j L_a L_c C ω)

and a probe at (z, axis x) reads Re((A + zB) e^{jωt}), at (z, axis y) Re(−j (A + zB) e^{jωt}).
"""

from __future__ import annotations

import cmath
import math

import numpy as np
import pytest

from amb_validate.errors import ParameterError
from amb_validate.model import amb as amb_eq
from amb_validate.model import frequency_response as fr
from amb_validate.model.params import load_params
from amb_validate.model.reference import reference_rhs
from amb_validate.model.rotor import mass_matrix
from amb_validate.model.speed_profile import SpeedProfile
from amb_validate.model.unbalance import Unbalance, mass_at_radius, mass_unbalance
from amb_validate.sim import kernels as K
from amb_validate.sim import option_codes, pack_params, simulate

RPM = 9000.0
OMEGA = RPM * math.pi / 30.0
EQ5 = load_params(options={"amb_force_law": "stiffness_damping"})
#: 18.19 g mm at 120 deg static, 2500 g mm^2 at 40 deg couple (a pair of 12.5 g mm at +-100 mm)
STATIC = mass_unbalance(1.0, 18.19e-6, math.radians(120.0))
COUPLE = 2.5e-6 * cmath.exp(1j * math.radians(40.0))


def with_unbalance(params, static=STATIC, couple=COUPLE):
    return Unbalance(static, couple).applied_to(params, allow_outside_ranges=True)


def hand_closed_form(params, omega, static, couple):
    """(A, B) of the module docstring (eq. 5 law, sensing at the sensors)."""
    amb, rotor = params.amb, params.rotor
    k, c = float(amb_eq.stiffness(amb, omega)), float(amb_eq.damping(amb, omega))
    la, lc = rotor.bearing_half_span, rotor.sensor_half_span
    a = omega**2 * static / (-rotor.mass * omega**2 - 2 * k - 2j * c * omega)
    b = omega**2 * couple / ((rotor.polar_moment - rotor.transverse_moment) * omega**2 - 2 * la * lc * k
                             - 2j * la * lc * c * omega)
    return a, b


def hand_probe_phasors(params, omega, static, couple):
    """[left x, left y, right x, right y] 1X phasors [m] of the closed form."""
    a, b = hand_closed_form(params, omega, static, couple)
    lc = params.rotor.sensor_half_span
    out = []
    for z in (-lc, lc):
        out += [a + z * b, -1j * (a + z * b)]
    return np.array(out)


# --- conversions -------------------------------------------------------------------------------------------

def test_a_pair_of_opposite_unbalances_is_a_pure_couple():
    """Hand arithmetic: +U at z = +d/2 and −U at z = −d/2 give S = 0 and C = U d, at the angle of the +z one."""
    u = mass_unbalance(0.002, 0.03, math.radians(75.0))  # 2 g at 30 mm
    unb = Unbalance.from_planes([(0.05, u), (-0.05, -u)])
    assert unb.static == 0
    assert abs(unb.couple) == pytest.approx(0.1 * 60e-6, rel=1e-12)
    assert math.degrees(cmath.phase(unb.couple)) == pytest.approx(75.0, abs=1e-9)


def test_two_planes_hold_any_static_and_couple_exactly():
    """Property (seeded): in_planes(z1, z2) inverts from_planes for random unbalances and planes."""
    rng = np.random.default_rng(25)
    for _ in range(20):
        z1, z2 = rng.uniform(-0.15, 0.0), rng.uniform(0.01, 0.15)
        unb = Unbalance(complex(*rng.normal(0, 1e-5, 2)), complex(*rng.normal(0, 1e-6, 2)))
        u1, u2 = unb.in_planes(z1, z2)
        back = Unbalance.from_planes([(z1, u1), (z2, u2)])
        assert back.static == pytest.approx(unb.static, abs=1e-18)
        assert back.couple == pytest.approx(unb.couple, abs=1e-19)


def test_mass_and_radius_units():
    """0.6063 g at 30 mm is 18.19 g mm; angles from the keyphasor mark in [0, 360)."""
    u = mass_unbalance(0.6063e-3, 30e-3, math.radians(-60.0))
    assert abs(u) == pytest.approx(18.189e-6, rel=1e-4)
    mass, angle = mass_at_radius(u, 30e-3)
    assert mass == pytest.approx(0.6063e-3, rel=1e-12) and math.degrees(angle) == pytest.approx(300.0, abs=1e-9)


def test_params_round_trip_and_default_is_no_couple():
    """The parameter file has no couple (eq. 15): the packed vector's couple slots are exact zeros; a couple
    given through Params reaches them as (Re C, Im C)."""
    assert EQ5.rotor.unbalance_couple == 0.0
    p = pack_params(EQ5, omega=OMEGA, blocks=False)
    assert p[K.P_UCX] == 0.0 and p[K.P_UCY] == 0.0
    q = with_unbalance(EQ5)
    assert Unbalance.of(q.rotor).static == pytest.approx(STATIC, rel=1e-12)
    assert Unbalance.of(q.rotor).couple == pytest.approx(COUPLE, rel=1e-12)
    packed = pack_params(q, omega=OMEGA, blocks=False)
    assert complex(packed[K.P_UCX], packed[K.P_UCY]) == pytest.approx(COUPLE, rel=1e-12)


# --- closed forms ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("rpm", [3000.0, 9000.0, 15000.0])
def test_frequency_response_is_the_hand_closed_form_with_gyroscopics(rpm):
    """frequency_response.unbalance_response (the 4x4 impedance) == the hand closed form above, the
    conical part with its gyroscopic term (J_z − J) ω²."""
    omega = rpm * math.pi / 30.0
    got = fr.unbalance_response(with_unbalance(EQ5), omega)
    want = hand_probe_phasors(EQ5, omega, STATIC, COUPLE)
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=0)
    # and the couple alone leaves the centre still: the left and right probes read opposite vectors
    only = fr.unbalance_response(with_unbalance(EQ5, static=0j), omega)
    np.testing.assert_allclose(only[0:2], -only[2:4], rtol=1e-12)


def test_gyroscopics_matter_here():
    """The reference is not blind to the gyroscopic term: with J_z set to zero the conical response moves by
    0.9 % at 9000 r/min (J_z/J = 2.4 %, the bearings' stiffness dominates), more than 5x the 0.1 % of the
    simulator check below, which therefore resolves it."""
    a, b = hand_closed_form(EQ5, OMEGA, STATIC, COUPLE)
    no_gyro = EQ5.replace(rotor__polar_moment=1e-12, allow_outside_ranges=True)
    _, b0 = hand_closed_form(no_gyro, OMEGA, STATIC, COUPLE)
    assert abs(b0 - b) / abs(b) > 5e-3


@pytest.mark.parametrize("couple", [COUPLE, 2.5e-6 + 0j], ids=["40deg", "0deg"])
@pytest.mark.parametrize("profile", [False, True])
def test_kernel_rhs_with_a_couple_is_the_numpy_reference(profile, couple):
    """Two implementations: kernels.rhs == model.reference.reference_rhs (rotor.unbalance_force) with a couple (also
    one along the mark, whose second packed component is an exact zero), with blocks; with a speed profile plus the
    hand-derived ω̇ terms of the plane unbalances (M_x += ω̇ Re(C e^{jφ}), M_y += ω̇ Im(C e^{jφ}), and the static part's
    and the spin momentum's as in test_sim_kernels)."""
    from tests.test_sim_kernels import _random_state

    params = with_unbalance(load_params(), couple=couple)
    rng = np.random.default_rng(11)
    o = option_codes(params.options, n_blocks=params.blocks.n_blocks)
    prof = SpeedProfile.ramp(6000, 12000, 0.0, 0.05)
    for t in (0.003, 0.0171):
        y = _random_state(params, rng)
        if not profile:
            ref = reference_rhs(t, y, params, omega=OMEGA, blocks=True)
            got = K.rhs_once(t, y, pack_params(params, omega=OMEGA, blocks=True), o)
        else:
            w, a, phi = float(prof.speed(t)), float(prof.acceleration(t)), float(prof.angle(t))
            ref = reference_rhs(phi / w, y, params, omega=w, blocks=True)
            r = params.rotor
            me = r.mass * r.unbalance_eccentricity
            cphi = couple * cmath.exp(1j * phi)
            extra = np.array([me * a * math.sin(phi + r.unbalance_phase), -me * a * math.cos(phi + r.unbalance_phase),
                              a * cphi.real - r.polar_moment * a * y[3], a * cphi.imag + r.polar_moment * a * y[2]])
            ref[4:8] += np.linalg.solve(mass_matrix(r), extra)
            got = K.rhs_once(t, y, pack_params(params, omega=float(prof.speed(0.0)), speed_profile=prof), o)
        scale = np.maximum(np.abs(ref), 1e-300)
        assert np.all(np.abs(got - ref) <= 1e-9 * scale + 1e-12 * np.max(np.abs(ref)))
        if not profile:  # the couple's part alone, by hand: (θ̈x, θ̈y) += ω² (−Im, Re)(C e^{jωt}) / J
            plain = K.rhs_once(t, y, pack_params(with_unbalance(load_params(), couple=0j), omega=OMEGA, blocks=True), o)
            moment = OMEGA**2 * couple * cmath.exp(1j * OMEGA * t) / params.rotor.transverse_moment
            np.testing.assert_allclose(got[6:8] - plain[6:8], [-moment.imag, moment.real], rtol=1e-6)


def _fit_1x(t, z, omega):
    basis = np.column_stack([np.ones_like(t), np.cos(omega * t), np.sin(omega * t)])
    coef = np.linalg.lstsq(basis, z, rcond=None)[0]
    return coef[1] - 1j * coef[2]


def _hand_start_state(params, omega, static, couple):
    """[q, q̇] at t = 0 on the hand closed form (steady state plus the eq. 5 sag)."""
    a, b = hand_closed_form(params, omega, static, couple)
    r = params.rotor
    k = float(amb_eq.stiffness(params.amb, omega))
    sag = r.mass * np.array(r.gravity) / (-2 * k)
    q = np.array([a.real + sag[0], a.imag + sag[1], -b.imag, b.real])
    qd = np.array([(1j * omega * a).real, (1j * omega * a).imag, -(1j * omega * b).imag, (1j * omega * b).real])
    return np.concatenate([q, qd])


def test_simulator_agrees_with_the_conical_closed_form():
    """Done-when figure of issue 25: the simulator (DOPRI5 kernels at their default tolerances, no blocks, eq. 5,
    static + couple, started at rest from the parameter file's initial state) against the hand closed form of
    the module docstring: the 1X vector of every probe within 0.1 % over 20 whole revolutions after 0.5 s, when
    the start's transient has died out (measured: 6e-6; 5e-9 at rtol 1e-9 from the closed form's own state,
    :func:`_hand_start_state`)."""
    params = with_unbalance(EQ5)
    rate = 50_000.0
    period = 2 * math.pi / OMEGA
    t_fit = 0.5 + np.arange(int(round(20 * period * rate))) / rate
    res = simulate(params, rpm=RPM, blocks=False, t_out=np.concatenate([[0.0], t_fit]))
    disp = res.to_dataset()["displacement"].values[1:].reshape(-1, 4)
    got = _fit_1x(t_fit, disp, OMEGA)
    want = hand_probe_phasors(EQ5, OMEGA, STATIC, COUPLE)
    rel = np.abs(got - want) / np.abs(want)
    assert np.all(rel < 1e-3), rel
    # the couple shows: left and right differ by far more than the tolerance
    assert abs(want[0] - want[2]) > 0.1 * abs(want[0])
    # and from the closed form's own state at a tight tolerance the two are one curve
    t_short = np.arange(int(round(5 * period * rate))) / rate
    tight = simulate(params, rpm=RPM, blocks=False, t_out=t_short, y0=_hand_start_state(params, OMEGA, STATIC, COUPLE),
                     rtol=1e-9, atol=1e-13).to_dataset()["displacement"].values.reshape(-1, 4)
    sag = _hand_start_state(params, OMEGA, 0j, 0j)[0:2]  # the eq. 5 sag, both planes alike
    want_t = np.real(want[None, :] * np.exp(1j * OMEGA * t_short)[:, None]) + np.tile(sag, 2)[None, :]
    assert np.max(np.abs(tight - want_t)) < 1e-6 * np.max(np.abs(want))


def test_linear_runup_with_a_couple_is_the_kernel_run_up():
    """Two implementations of the varying-speed model (scipy DOP853 on model/ numpy, and the kernels), both with the
    couple's ω̇ terms: the same displacement over a 6000→12000 r/min ramp within 1e-4 of its amplitude."""
    from amb_validate.model.runup_reference import linear_runup

    params = with_unbalance(EQ5)
    prof = SpeedProfile.ramp(6000, 12000, 0.0, 0.05)
    t = np.linspace(0.0, 0.05, 2001)
    ref = linear_runup(params, prof, t).displacement
    y0 = linear_runup(params, prof, t[:2]).y[0]
    sim = simulate(params, speed_profile=prof, blocks=False, t_out=t, y0=y0, rtol=1e-10, atol=1e-14).to_dataset()
    got = sim["displacement"].values
    assert np.max(np.abs(got - ref)) < 1e-4 * np.max(np.abs(ref))
    # without the couple the run-up differs (the couple is exercised)
    plain = linear_runup(with_unbalance(EQ5, couple=0j), prof, t).displacement
    assert np.max(np.abs(plain - ref)) > 0.05 * np.max(np.abs(ref))


def test_a_couple_beyond_its_physical_limit_is_refused_and_one_within_it_runs():
    """paper.toml's [ranges.assumed] unbalance_couple: at most 5e7 kg mm² (50 kg m²: the largest static unbalance
    at ten metres of lever arm); 60 kg m² is refused naming it, 2.5e-6 kg m² (the balancing tests' couple) runs,
    whatever the static unbalance (the limits are per field: the file's numbers, compared by hand)."""
    p = load_params()
    with pytest.raises(ParameterError, match=r"assumed\.unbalance_couple = 6e\+07 kg\*mm\^2 is outside its physical"):
        p.replace(rotor__unbalance_couple=60.0)
    ok = p.replace(rotor__unbalance_couple=2.5e-6, rotor__unbalance_eccentricity=0.9e-3)
    assert ok.rotor.unbalance_couple == 2.5e-6
