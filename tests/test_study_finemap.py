"""study.finemap: the fine map of the integration artefact.

References: the step-by-step driver against one uninterrupted kernel call (two ways to integrate the
same run: the same accepted steps, the same output); set inclusion of the outputs (the step ends are
among the Refine-4 points, so their p-p cannot exceed Refine 4's); the region and the in-band share on
a hand-made map whose answers are counted by hand.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import xarray as xr

from amb_validate.model.contact import initial_state
from amb_validate.model.params import load_params
from amb_validate.sim import kernels as K
from amb_validate.study import finemap as F
from amb_validate.study.numerics import ensemble

PARAMS = load_params()


@pytest.mark.parametrize("blocks", [False, True])
def test_step_driver_takes_the_steps_of_one_kernel_call(blocks):
    """ode45-like DOPRI5 (max norm, no events) on eq. 6 lifted, 10 ms: one call of the kernel over the
    whole span, and the driver that re-takes each step for its output, agree step for step."""
    ens = ensemble(PARAMS, "eq6-fix-g-phys", "lifted", placements=1, draws=0, seed=0)
    runs = [ens.params[1]] if blocks else [ens.without_params[0]]
    y0 = ens.y0[1] if blocks else initial_state(runs[0], omega=runs[0].speed, blocks=False)
    packed, opts, rv, av = F._kernel_inputs(runs, blocks=blocks, rtol=5e-3, atol=5e-6, norm="max")
    t_out = np.arange(501) / 50_000.0
    idx = np.arange(4, dtype=np.int64)
    status, ys, stats, *_ = K.integrate_one(y0, packed[0], opts, 0.0, t_out, rv, av, 0.0, 0.01, 10_000_000, idx, 64)
    assert status == K.OK
    te, xe, tr, xr_, xd, steps, st = F.dopri5_step_outputs(y0, packed[0], opts, rv, av, t_end=0.01, h_max=0.01,
                                                           t_dense=t_out)
    assert st == K.OK and steps == stats[K.S_STEPS]
    scale = np.abs(ys).max()
    # the re-taken step is h = t_new − t, equal to the accepted one to the last bit or so; without blocks
    # that stays at round-off, with impacting blocks (chaotic) it grows to ~1e-5 of the amplitude in 10 ms
    tol = 1e-3 if blocks else 1e-9
    np.testing.assert_allclose(xd / scale, ys / scale, atol=tol)
    np.testing.assert_allclose(xe[-1] / scale, ys[-1] / scale, atol=tol)
    assert te[0] == 0.0 and te[-1] == pytest.approx(0.01) and np.all(np.diff(te) > 0)
    # Refine 4: the step ends and three points inside every step
    assert tr.size == 4 * steps + 1 and np.all(np.diff(tr) > 0) and set(te) <= set(tr)


def test_step_ends_cannot_have_a_larger_ptp_than_refine_4():
    """The step ends are a subset of the Refine-4 points and those of the 50 kHz grid's interpolant
    differ: p-p(refine1) <= p-p(refine4), and the dense grid agrees with refine 4 to the sampling."""
    ds = F.run_cell(PARAMS, "eq6-fix-g-phys", "lifted", "dopri5-max", math.inf, 1e-2, placements=1, draws=0,
                    t_end=0.02)
    ppw = ds["pp_without"].sel(window="0-0.1 s")
    assert np.isnan(ppw).all()  # a 0.02 s run does not reach the paper's window: no figure, not a wrong one
    ds = F.run_cell(PARAMS, "eq6-fix-g-phys", "lifted", "dopri5-max", math.inf, 1e-2, placements=1, draws=0)
    for var in ("pp_with", "pp_without"):
        v = ds[var].sel(window="0-0.1 s")
        assert np.all(v.sel(output="refine1") <= v.sel(output="refine4") + 1e-18)
        np.testing.assert_allclose(v.sel(output="dense"), v.sel(output="refine4"), rtol=0.05)
    assert ds.attrs["block_model"] == "hertz" and ds.attrs["atol"] == pytest.approx(1e-5)


def _toy_map(reductions):
    """A map with one reading/start/variant/max_step and the given (rtol, member) reductions."""
    r = np.asarray(reductions, dtype=float)
    shape = (1, 1, 1, 1) + r.shape + (1,)
    dims = ("reading", "start", "variant", "max_step", "rtol", "member", "window")
    return xr.Dataset({"reduction": (dims, r.reshape(shape))},
                      coords={"reading": ["eq6-fix-g-phys"], "start": ["lifted"], "variant": ["rkf45/dense"],
                              "max_step": [math.inf], "rtol": [2e-3, 4e-3, 8e-3][: r.shape[0]],
                              "member": np.arange(r.shape[1]), "window": ["0-0.1 s"]})


def test_region_is_where_80_percent_of_members_fall_in_25_40():
    red = [[0.1, 0.2, 0.3, 0.3, 0.3],      # 3 of 5 in band: 60 %
           [0.25, 0.3, 0.35, 0.4, 0.41],   # 4 of 5 (0.25 and 0.40 count): 80 %
           [0.3, 0.3, 0.3, 0.3, np.nan]]   # 4 of the 4 that ran: 100 %
    np.testing.assert_allclose(F.in_band_fraction(np.array(red)), [0.6, 0.8, 1.0])
    (region,) = F.artefact_region(_toy_map(red))
    assert region["rtols"] == [4e-3, 8e-3] and region["rtol_min"] == 4e-3
    assert region["looser_than_defaults"] == pytest.approx(4.0)  # 4e-3 against ode45's / scipy's 1e-3
    assert region["median_at_rtol_min"] == pytest.approx(0.35)
    assert F.artefact_region(_toy_map(red[:1])) == []


def test_map_grid_is_the_issues():
    assert len(F.RTOLS) >= 13 and F.RTOLS[0] == pytest.approx(2e-3) and F.RTOLS[-1] == pytest.approx(1.5e-2)
    assert set(F.MAX_STEPS) == {math.inf, 1e-4, 2e-4, 5e-4}
    assert {"eq6-fix-g-phys", "eq6-rot-nog-print"} <= set(F.READINGS)
    assert len(ensemble(PARAMS, "eq6-fix-g-phys", "lifted").names) >= 16
    cells = F.map_cells()
    assert len(cells) == len(set(cells)) == 2 * 2 * 3 * (4 * 13 + 1)  # the defaults' rtol without MaxStep only


def test_left_x_is_the_sensor_plane_kinematics():
    """x at the left sensor plane z = −L_c of the rigid rotor: x(z) = x_o + z θy (eq. 7's kinematics, worked
    by hand), so [x, y, θx, θy] = [1, 2, 3, 4] µm/µrad gives 1 − 4 L_c; y and θx do not enter."""
    lc = PARAMS.rotor.sensor_half_span
    ys = np.array([[1.0, 2.0, 3.0, 4.0, 9.0], [0.0, 1.0, 1.0, 0.0, 9.0]]) * 1e-6
    np.testing.assert_allclose(F._left_x(ys, lc), [(1.0 - 4.0 * lc) * 1e-6, 0.0], atol=1e-18)


def test_cell_pairs_each_member_with_its_own_rotor_against_a_second_integration():
    """A cell (RKF45, rtol 1e-6) against study.numerics.run_pairs, a second implementation of the pairs
    (simulate_batch, its own sensor-plane output and pairing): the no-block p-p of each member agrees to
    1e-3 (smooth runs: both converged), the Latin-hypercube draws with their own rotors (p-p 0.10 and
    0.26 mm against 0.25 mm); the reductions 1 − with/without to 0.05 (the block runs rattle: a chaotic
    system's p-p is reproduced only to a few 0.01 by two integrations; the ratio with/without would be
    ~1, not ~0).  Fails with the left y probe read for the left x, every member paired with the first
    no-block run, or the reduction stored as the ratio."""
    from amb_validate.study.numerics import Setting, run_pairs
    from amb_validate.study.readings import PAPER_BLOCK_MODEL, apply_block_model

    ds = F.run_cell(PARAMS, "eq6-fix-g-phys", "lifted", "rkf45", math.inf, 1e-6, placements=0, draws=2)
    ens = ensemble(apply_block_model(PARAMS, PAPER_BLOCK_MODEL), "eq6-fix-g-phys", "lifted", placements=0, draws=2)
    ref = run_pairs(ens, Setting("rkf45", rtol=1e-6, atol=1e-9))
    assert list(ds["member"].values) == list(ens.names) == ["file start", "draw 0", "draw 1"]
    for w in ds["window"].values:
        wo = ds["pp_without"].sel(output="dense", window=w).values
        wi = ds["pp_with"].sel(output="dense", window=w).values
        np.testing.assert_allclose(wo, ref["pp_without"][w], rtol=1e-3)
        np.testing.assert_allclose(ds["reduction"].sel(output="dense", window=w).values, 1 - wi / wo, rtol=1e-12)
        np.testing.assert_allclose(ds["reduction"].sel(output="dense", window=w).values,
                                   1 - ref["pp_with"][w] / ref["pp_without"][w], atol=0.05)
    wo = ds["pp_without"].sel(output="dense", window="0-0.1 s").values
    assert wo[1] < 0.5 * wo[0]  # draw 0's rotor moves differently: its own no-block run


def test_rms_norm_takes_fewer_steps_than_the_max_norm():
    """‖e‖_rms ≤ ‖e‖_max for every error vector: at the same rtol/atol the RMS-norm controller (scipy RK45)
    accepts larger steps, so its no-block run takes fewer steps than the max-norm one (ode45).  Fails
    when dopri5-rms is integrated with the max norm."""
    kw = dict(placements=0, draws=0, t_end=0.02, refine=False)
    rms = F.run_cell(PARAMS, "eq6-fix-g-phys", "lifted", "dopri5-rms", math.inf, 1e-3, **kw)
    mx = F.run_cell(PARAMS, "eq6-fix-g-phys", "lifted", "dopri5-max", math.inf, 1e-3, **kw)
    assert rms["steps_without"].values[0] < mx["steps_without"].values[0]
