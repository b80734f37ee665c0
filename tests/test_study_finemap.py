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
