"""The numerical hypothesis of the reproduction study (amb_validate/study/numerics.py).

What is checked: the ensemble construction (Latin hypercube, ranges, seeds, pairing), the definition
of the reduction against single runs (two implementations), the closed forms of the methods' stability
functions and of the pinned-contact RK4 limit, the effective restitution of one impact against the
one-DOF reference, and — on a small prefix of the study's ensemble — guards of the study's finding
(bands from the full study, docs/reproduction/numerics_tables.md; margins explained at each assertion).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from amb_validate.model.contact import pinned_offset
from amb_validate.model.params import load_params
from amb_validate.sim import simulate
from amb_validate.study import numerics as N
from amb_validate.study.readings import apply_reading, apply_start

PARAMS = load_params()


def test_latin_hypercube_is_stratified_and_seeded():
    u = N.latin_hypercube(10, 3, seed=4)
    assert u.shape == (10, 3) and np.all((u >= 0) & (u < 1))
    for j in range(3):  # one point per tenth in every dimension
        assert sorted(np.floor(u[:, j] * 10).astype(int)) == list(range(10))
    np.testing.assert_array_equal(u, N.latin_hypercube(10, 3, seed=4))
    assert not np.array_equal(u, N.latin_hypercube(10, 3, seed=5))


def test_assumption_draws_stay_in_their_ranges_and_leave_printed_values_alone():
    ranges = N.assumption_ranges(PARAMS)
    assert ranges["hole_pitch_radius"] == pytest.approx((14.2e-3, 40e-3))
    draws = N.assumption_draws(PARAMS, 6, seed=1)
    assert len(draws) == 6
    for d in draws:
        for value, key in ((d.rotor.bearing_half_span, "bearing_half_span"),
                           (d.rotor.sensor_half_span, "sensor_half_span"),
                           (d.rotor.block_half_span, "block_half_span"), (d.blocks.pitch_radius, "hole_pitch_radius"),
                           (d.rotor.unbalance_phase, "unbalance_phase"), (d.rotor.backup_clearance, "backup_clearance")):
            lo, hi = ranges[key]
            assert lo <= value <= hi, key
        steps = np.diff(d.blocks.hole_angles_left)
        np.testing.assert_allclose(steps, math.pi / 2)  # evenly spaced, as Fig. 4
        assert d.blocks.mass == PARAMS.blocks.mass and d.rotor.mass == PARAMS.rotor.mass
        assert d.blocks.contact_stiffness == PARAMS.blocks.contact_stiffness
        assert d.amb == PARAMS.amb
    assert len({d.rotor.bearing_half_span for d in draws}) == 6


def test_ensemble_pairs_each_member_with_its_own_no_block_run():
    ens = N.ensemble(PARAMS, "paper_literal", "lifted", placements=3, draws=2, seed=0)
    assert ens.names == ("file start", "placement 0", "placement 1", "placement 2", "draw 0", "draw 1")
    assert ens.y0.shape == (6, 40)
    np.testing.assert_array_equal(ens.without, [0, 0, 0, 0, 1, 2])
    assert len(ens.without_params) == 3
    # the placements of a smaller ensemble are a prefix of a larger one's (same seeds)
    small = N.ensemble(PARAMS, "paper_literal", "lifted", placements=2, draws=0, seed=0)
    np.testing.assert_array_equal(small.y0, ens.y0[:3])
    lifted = apply_start(apply_reading(PARAMS, "paper_literal"), "lifted")
    assert ens.params[1] == lifted


def test_run_pairs_reduction_is_one_minus_the_ratio_of_single_run_ptps():
    """Batch pairs against separate simulate() calls (left x at the sensor, max − min over the window)."""
    ens = N.ensemble(PARAMS, "eq6-fix-g-phys", "centred", placements=1, draws=1, seed=0)
    setting = N.ode45_settings((1e-4,))[0]
    res = N.run_pairs(ens, setting, t_end=0.1)
    for i in (1, 2):
        w = simulate(ens.params[i], y0=ens.y0[i], t_out=np.arange(5001) / 50_000.0, **setting.kwargs())
        wo = simulate(ens.without_params[ens.without[i]], blocks=False, **setting.kwargs())
        for name, (a, b) in N.WINDOWS.items():
            sel = (w.time >= a - 1e-12) & (w.time <= b + 1e-12)
            assert res["pp_with"][name][i] == pytest.approx(np.ptp(w.displacement[sel, 0, 0]), rel=1e-12)
            assert res["pp_without"][name][i] == pytest.approx(np.ptp(wo.displacement[sel, 0, 0]), rel=1e-12)
    assert not res["failed"].any()


def test_stability_closed_forms():
    """|R(iz)| = 1 at z = 2√2 for RK4; DOPRI5 below 1 at z = 0.5 and above at 1.5; Fehlberg's 4th-order
    solution above 1 for small z.  The pinned-contact frequency from the static penetration δ₀."""
    assert N.rk4_amplification(2 * math.sqrt(2)) == pytest.approx(1.0, abs=1e-12)
    assert N.dopri5_amplification(0.5) < 1.0 < N.dopri5_amplification(1.5)
    assert N.rkf45_amplification(0.5) > 1.0 > N.rk4_amplification(0.5)
    bl = PARAMS.blocks
    w = N.pinned_contact_frequency(PARAMS)
    d0 = pinned_offset(bl, PARAMS.speed)
    assert bl.contact_stiffness * d0 ** (10 / 9) == pytest.approx(bl.mass * PARAMS.speed**2 * (bl.pitch_radius + bl.clearance))
    assert w / (2 * math.pi) == pytest.approx(69.6e3, rel=2e-3)
    assert N.rk4_stability_limit(PARAMS) == pytest.approx(2 * math.sqrt(2) / w)


def test_stability_functions_from_the_butcher_tableaux():
    """R(w) = 1 + w·bᵀ(I − wA)⁻¹·1 from the kernels' DOPRI5 tableau (two independent forms: the
    tableau and the closed polynomials of ``dopri5_amplification``), and where |R(iz)| > 1 (exact roots
    of |R(iz)|² − 1): DOPRI5's propagated 5th-order solution for every z > 0.99719, its embedded
    4th-order one for every z > 0; RKF45's 4th-order solution on (0, 2.3737) and beyond 3.2023;
    classic RK4 beyond 2√2."""
    from amb_validate.sim import kernels as K

    a, b5, b4 = N._dopri5_tableau()
    assert a[1, 0] == K.A21 and a[6, 0] == K.A71 and a[5, 4] == K.A65  # the kernels' coefficients
    c5 = N.stability_polynomial(a, b5)
    np.testing.assert_allclose(c5[:7], [1, 1, 1 / 2, 1 / 6, 1 / 24, 1 / 120, 1 / 600], rtol=1e-12)
    z = np.linspace(0.1, 4.0, 40)
    direct = [abs(1 + 1j * x * b5 @ np.linalg.solve(np.eye(7) - 1j * x * a, np.ones(7))) for x in z]
    np.testing.assert_allclose(N.dopri5_amplification(z), direct, rtol=1e-12)
    growth = N.stability_summary()
    ((lo, hi),) = growth["DOPRI5, 5th-order solution (propagated)"]
    assert lo == pytest.approx(0.99719, abs=1e-5) and hi == math.inf
    assert growth["DOPRI5, 4th-order embedded solution"] == [(0.0, math.inf)]
    (a1, b1), (a2, b2) = growth["RKF45, 4th-order solution (propagated)"]
    assert (a1, b1, a2, b2) == pytest.approx((0.0, 2.37368, 3.20227, math.inf), abs=1e-5)
    ((r4, _),) = growth["RK4 (classic)"]
    assert r4 == pytest.approx(2 * math.sqrt(2), abs=1e-9)
    assert N.dopri5_amplification(0.99) < 1.0 < N.dopri5_amplification(1.01)
    assert N.dopri5_amplification(3.5) > 1.0  # not only below 3.3, as docs/reproduction.md once said


def test_impact_restitution_converges_to_the_one_dof_reference_and_rk4_near_tc_injects_energy():
    """h = 0.1 µs (≈ 1/70 of the 6.7 µs contact at 1 m/s): every onset phase gives the reference within
    1e-4 (measured 3e-6).  h = 5 µs (≈ 0.75 of the contact time): the restitution depends on where the
    onset falls in the step — measured 0.57 … 1.31 at 1 m/s — so some impacts come out with MORE energy
    than they went in with (e > 1) and others lose 40 %: step-size-dependent restitution."""
    rest = N.impact_restitution(PARAMS, N.rk4_settings((0.1e-6, 5e-6)), speeds=(1.0,), n_phase=8)
    ref = float(rest["reference"][0])
    assert ref == pytest.approx(0.9259, abs=1e-3)
    fine = rest["restitution"].isel(setting=0, speed=0).values
    assert np.all(np.abs(fine - ref) < 1e-4)
    coarse = rest["restitution"].isel(setting=1, speed=0).values
    assert np.nanmax(coarse) > 1.0 and np.nanmax(coarse) - np.nanmin(coarse) > 0.3


# ---- guards of the finding, on a prefix of the study's ensemble (file start + placements 0..2) ------
GUARD_SETTINGS = {"converged": N.CONVERGED, "ode45": N.ode45_settings((1e-3,))[0],
                  "scaled": N.scaled_settings(((1e-3, 1e-6),))[0], "rkf45": N.rkf45_settings((1e-3,))[0]}
WINDOW = "0-0.1 s"


@pytest.fixture(scope="module")
def eq6_prefix():
    """eq. 6 spring, fixed holes, block gravity, Newton's reaction: the reading where loose settings
    move the reduction most (docs/reproduction/numerics_tables.md)."""
    out = {}
    for start in ("centred", "lifted"):
        ens = N.ensemble(PARAMS, "eq6-fix-g-phys", start, placements=3, draws=0, seed=0)
        out[start] = {name: N.run_pairs(ens, s) for name, s in GUARD_SETTINGS.items()}
    return out


def _reduction(res, window=WINDOW):
    return 1.0 - res["pp_with"][window] / res["pp_without"][window]


@pytest.mark.parametrize("start", ["centred", "lifted"])
def test_ode45_defaults_give_the_converged_reduction(eq6_prefix, start):
    """MATLAB ode45's defaults (rtol 1e-3, atol 1e-6 on every SI component, max norm) reproduce the
    converged reduction: medians within 3 points, members within 8 (measured on this prefix: 0.2 and
    0.8 points centred, 0.4 and 3.0 lifted; full study, 13 members: +0.4 vs +0.7 centred, −0.3 vs +0.3
    lifted).  The converged median itself stays within ±5 % (prefix +0.8 % and −0.9 %): nowhere near 35 %."""
    conv = _reduction(eq6_prefix[start]["converged"])
    ode = _reduction(eq6_prefix[start]["ode45"])
    assert abs(np.median(ode) - np.median(conv)) < 0.03
    assert np.all(np.abs(ode - conv) < 0.08)
    assert abs(np.median(conv)) < 0.05


@pytest.mark.parametrize("start, floor", [("centred", 0.30), ("lifted", 0.15)])
def test_loose_scaled_tolerances_make_a_systematic_reduction_from_the_no_block_run(eq6_prefix, start, floor):
    """The project's per-component tolerances at rtol 1e-3, atol 1e-6 (the 'earlier runs' of issue 7)
    let the no-block run of the undamped eq. 6 spring take steps with h·ω ≈ 1.6, where DOPRI5's
    |R(iz)| > 1 pumps energy into the free vibration: its p-p grows ×3.1 (centred) / ×1.47 (lifted);
    with blocks the contacts force µs steps and the run stays near the converged one.  Every member then
    shows a large 'reduction' (this prefix: 36–54 % centred, 23–32 % lifted; full study, 13 members:
    median +49 % [5 %: +33, 95 %: +63] centred, +28 % [+19, +38] lifted): a systematic artefact, not
    scatter.  Floors 30 % / 15 % sit 3–4 points below the full study's 5 % quantiles."""
    red = _reduction(eq6_prefix[start]["scaled"])
    assert np.all(red > floor), red
    inflation = eq6_prefix[start]["scaled"]["pp_without"][WINDOW][0] / eq6_prefix[start]["converged"]["pp_without"][WINDOW][0]
    assert inflation > (2.5 if start == "centred" else 1.3)


@pytest.mark.parametrize("start", ["centred", "lifted"])
def test_rkf45_at_ode45_defaults_pumps_a_few_percent_into_the_no_block_run(eq6_prefix, start):
    """Fehlberg's 4th-order solution has |R(iz)| > 1 at every small z: at ode45's defaults the no-block
    p-p of the eq. 6 spring grows by 3.8 % (centred) / 9.7 % (lifted) over 0.1 s — a systematic
    positive bias of a few points, far below 35 %.  Band [1 %, 20 %] around the measured values."""
    ratio = eq6_prefix[start]["rkf45"]["pp_without"][WINDOW][0] / eq6_prefix[start]["converged"]["pp_without"][WINDOW][0]
    assert 1.01 < ratio < 1.20


def test_ode45_defaults_on_the_physical_reading():
    """Default reading (eq. 5, rotating holes), file start and two random placements: ode45's defaults
    give each member's converged reduction within 2 points (measured 0.1, 0.4, 0.8)."""
    ens = N.ensemble(PARAMS, "physical", "centred", placements=2, draws=0, seed=0)
    conv = _reduction(N.run_pairs(ens, GUARD_SETTINGS["converged"]))
    ode = _reduction(N.run_pairs(ens, GUARD_SETTINGS["ode45"]))
    assert np.all(np.abs(ode - conv) < 0.02), (ode, conv)


def test_paper_literal_reading_stays_at_zero_at_converged_and_ode45_tolerances():
    """Every printed equation as printed, rotor centred: blocks resting on their walls, hardly any
    impacts; the converged reduction of the prefix is 0 within 2 % (full study, 13 members: +0.0 %
    [−0, +0]) and ode45's defaults give the same within 1 point (measured ≤ 0.3)."""
    ens = N.ensemble(PARAMS, "paper_literal", "centred", placements=3, draws=0, seed=0)
    conv = _reduction(N.run_pairs(ens, GUARD_SETTINGS["converged"]))
    ode = _reduction(N.run_pairs(ens, GUARD_SETTINGS["ode45"]))
    assert abs(np.median(conv)) < 0.02
    assert np.all(np.abs(ode - conv) < 0.01), (ode, conv)
