"""The fine map of the integration artefact (issue 15): where a loose variable-step integrator makes
the paper's 35 % out of the eq. 6 model, and how fragile that is.

The coarse grid of :mod:`amb_validate.study.numerics` (rtol 1e-2, 1e-3, 1e-4) stepped over the region
where most members land in 25–40 %.  This map fills it in:

* **integrators** — ``rkf45``: Runge–Kutta–Fehlberg 4(5) advancing the 4th-order solution (the
  textbook "variable time-step fourth order Runge–Kutta"), max-norm error test; ``dopri5-max``:
  Dormand–Prince 5(4) with MATLAB ode45's test |err_i| <= max(atol, rtol·|y_i|) (the max norm);
  ``dopri5-rms``: the same pair with Hairer's and scipy RK45's RMS norm.  All with one rtol and one
  atol for every state component in its SI unit, atol = 1e-3·rtol (ode45's default ratio), no
  contact-event location (a plain code has none), no chunking of the steps.
* **output** — what the p-p is taken over.  ``dense``: the 50 kHz grid of the interpolant (an ode45
  call with a fine ``tspan``); for ``dopri5-max`` also ``refine4`` (the step ends plus 3 interpolated
  points per step: ode45 with ``tspan = [0 0.1]`` and its default Refine = 4) and ``refine1`` (the step
  ends only: Refine = 1).  The three outputs come from one integration: :func:`dopri5_step_outputs`
  re-takes every accepted step of the kernel with output at the step's own points (its interpolant is
  Hairer's, not MATLAB's ntrp45; both are 4th-order and agree far below the p-p figures).
* **MaxStep** — none (the span), 1e-4, 2e-4 and 5e-4 s.
* **rtol** — :data:`RTOLS`, 2e-3 to 1.5e-2 in 12 geometric steps, and the 1e-3 of ode45's and
  scipy's defaults.

Members: the ensembles of :func:`amb_validate.study.numerics.ensemble` (the file's start, 12 random
block placements, 4 Latin-hypercube draws: 17 pairs), both start states, the paper's equations without
the touchdown bearing (the lifted eq. 6 runs leave its clearance).  The blocks are the paper's model:
Hertz contacts, as in the kernels this map calls (the no-block runs do not depend on the block model).

Each cell (reading, start, integrator, MaxStep, rtol) is one small netCDF file of the store
(:func:`run_map`): an interrupted map resumes, and a regeneration only computes what is missing.
"""

from __future__ import annotations

import math
import time as _time
from pathlib import Path

import numpy as np

from amb_validate.model.contact import state_layout
from amb_validate.model.params import Params
from amb_validate.model.rotor import planes_from_centre
from amb_validate.sim import kernels as K
from amb_validate.sim.simulate import check_stability_packed, option_codes, pack_params, sample_times, tolerance_vectors
from amb_validate.study.numerics import SAMPLE_RATE, WINDOWS, ensemble
from amb_validate.study.readings import PAPER_BLOCK_MODEL, apply_block_model

#: rtol of the map: 2e-3 .. 1.5e-2 in 12 geometric steps, and ode45's / scipy RK45's default 1e-3
RTOLS = tuple(float(r) for r in np.geomspace(2e-3, 1.5e-2, 13))
DEFAULT_RTOL = 1e-3
#: atol = ATOL_RATIO · rtol in every SI unit (ode45's defaults 1e-3 / 1e-6)
ATOL_RATIO = 1e-3
#: MaxStep [s]; inf = none (the kernel's largest step is then the span)
MAX_STEPS = (math.inf, 5e-4, 2e-4, 1e-4)
INTEGRATORS = ("rkf45", "dopri5-max", "dopri5-rms")
#: the outputs each integrator gives (see the module docstring)
OUTPUTS = {"rkf45": ("dense",), "dopri5-max": ("dense", "refine4", "refine1"), "dopri5-rms": ("dense",)}
#: the variants the map plots: integrator/output
VARIANTS = ("rkf45/dense", "dopri5-max/dense", "dopri5-max/refine4", "dopri5-max/refine1", "dopri5-rms/dense")
VARIANT_LABELS = {"rkf45/dense": "RKF45 (4th order advanced), max norm",
                  "dopri5-max/dense": "DOPRI5, max norm (ode45), 50 kHz output",
                  "dopri5-max/refine4": "ode45, Refine 4 (step ends + 3 per step)",
                  "dopri5-max/refine1": "ode45, Refine 1 (step ends only)",
                  "dopri5-rms/dense": "DOPRI5, RMS norm (scipy RK45)"}
READINGS = ("eq6-fix-g-phys", "eq6-rot-nog-print")
#: the other eq. 6 readings, mapped without a MaxStep and with the 50 kHz output only (cost)
EXTRA_READINGS = ("eq6-fix-nog-print", "eq6-fix-g-print", "eq6-rot-g-phys")
STARTS = ("centred", "lifted")
#: the paper's band of issue 7 step 5 and the share of members the region needs
BAND = (0.25, 0.40)
REGION_FRACTION = 0.80
#: the defaults the region is compared with: (integrator, rtol, atol, MaxStep)
DEFAULTS = {"MATLAB ode45 defaults (1e-3 / 1e-6, max norm)": ("dopri5-max", 1e-3, 1e-6, math.inf),
            "scipy RK45 defaults (1e-3 / 1e-6, RMS norm)": ("dopri5-rms", 1e-3, 1e-6, math.inf)}


def _left_x(ys: np.ndarray, lc: float) -> np.ndarray:
    """Left sensor-plane x from stored rotor coordinates ys[..., 0:4] [m]."""
    return ys[..., 0:4] @ planes_from_centre(lc)[0]


def _window_ptp(t: np.ndarray, x: np.ndarray) -> dict:
    """max − min of x over each window of :data:`WINDOWS` (NaN if x has NaN there or t does not reach it)."""
    out = {}
    for name, (a, b) in WINDOWS.items():
        m = (t >= a - 1e-12) & (t <= b + 1e-12)
        out[name] = float(np.max(x[m]) - np.min(x[m])) if m.sum() >= 2 and t[-1] >= b - 1e-12 else math.nan
    return out


def _kernel_inputs(runs, *, blocks: bool, rtol: float, atol: float, norm: str):
    base = runs[0]
    omega = base.speed
    layout = state_layout(base, blocks=blocks)
    packed = np.stack([pack_params(r, omega=omega, blocks=blocks) for r in runs])
    packed[:, K.P_BACKUP] = 0.0  # the paper's equations: no touchdown bearing
    check_stability_packed(packed, base)
    opts = option_codes(base.options, n_blocks=layout.n_blocks, events=False, error_norm=norm)
    rv, av = tolerance_vectors(base, omega=omega, blocks=blocks, rtol=rtol, atol=atol, scaling="uniform")
    return packed, opts, rv, av


def dopri5_step_outputs(y0, p, opts, rv, av, *, t_end: float, h_max: float, t_dense, max_steps: int = 2_000_000):
    """Integrate one run with the DOPRI5 kernel and return its output at every accepted step.

    The kernel (:func:`amb_validate.sim.kernels.integrate_one`) is called for one step at a time (a step
    budget of 1: it returns ``TOO_MANY_STEPS`` at the step's end, with the step's end time and the next
    step size), then once more over exactly that step with output at its own points; the next call starts
    from there with the step size the controller chose.  The sequence of accepted steps is therefore the
    one of a single call (no chunk boundaries), and the output is exact at the step ends.

    Returns ``(t_ends, x_ends, t_refine, x_refine, x_dense, steps, status)``: step ends (t = 0 included)
    and the rotor coordinates (x, y, θx, θy) there; the step ends plus the interpolant at θ = 1/4, 1/2,
    3/4 of every step (ode45's Refine 4); the interpolant on ``t_dense``; the number of steps; the kernel
    status (``K.OK`` or the failure).
    """
    idx = np.arange(4, dtype=np.int64)
    y = np.ascontiguousarray(y0, dtype=float).copy()
    t_dense = np.asarray(t_dense, dtype=float)
    t, h_next, steps = 0.0, 0.0, 0
    ends_t, ends_x = [0.0], [y[:4].copy()]
    ref_t, ref_x = [0.0], [y[:4].copy()]
    dense = np.full((t_dense.size, 4), np.nan)
    dense[t_dense <= 0.0] = y[:4]
    end_arr = np.array([t_end])
    while t < t_end:
        status, _ys, stats, *_rest = K.integrate_one(y, p, opts, t, end_arr, rv, av, h_next, h_max, 1, idx, 1)
        if status == K.OK:
            t_new = t_end
        elif status == K.TOO_MANY_STEPS and stats[K.S_STEPS] == 1:
            t_new = float(stats[K.S_TFAIL])
        else:
            return (np.array(ends_t), np.array(ends_x), np.array(ref_t), np.array(ref_x), dense, steps, int(status))
        h = t_new - t
        inside = np.nonzero((t_dense > t) & (t_dense < t_new))[0]
        tq = np.concatenate([t + h * np.array([0.25, 0.5, 0.75]), t_dense[inside], [t_new]])
        order = np.argsort(tq, kind="stable")
        st2, ys2, stats2, *_r, y_end = K.integrate_one(y, p, opts, t, tq[order], rv, av, h, h_max, 1, idx, 1)
        if st2 != K.OK:
            return (np.array(ends_t), np.array(ends_x), np.array(ref_t), np.array(ref_x), dense, steps, int(st2))
        out = np.empty_like(ys2)
        out[order] = ys2
        ref_t += [t + 0.25 * h, t + 0.5 * h, t + 0.75 * h, t_new]
        ref_x += [out[0], out[1], out[2], out[-1]]
        dense[inside] = out[3:3 + inside.size]
        if t_dense.size and abs(t_dense[-1] - t_new) < 1e-15 and t_new >= t_end:
            dense[-1] = out[-1]
        ends_t.append(t_new)
        ends_x.append(out[-1].copy())
        y = y_end
        h_next = float(stats[K.S_H])
        t = t_new
        steps += 1
        if steps >= max_steps:
            return (np.array(ends_t), np.array(ends_x), np.array(ref_t), np.array(ref_x), dense, steps,
                    K.TOO_MANY_STEPS)
    dense[t_dense >= t_end - 1e-15] = ends_x[-1]
    return np.array(ends_t), np.array(ends_x), np.array(ref_t), np.array(ref_x), dense, steps, K.OK


def _runs_batch(runs, y0, *, blocks, integrator, rtol, atol, h_max, t_out, refine):
    """p-p per output and window for a list of runs under a batch kernel (rkf45, dopri5-rms, and dopri5-max
    without ``refine``), or the step driver (dopri5-max with ``refine``: dense, refine4, refine1).
    Returns ({output: {window: (n,)}}, steps (n,), failed (n,))."""
    norm = "rms" if integrator == "dopri5-rms" else "max"
    packed, opts, rv, av = _kernel_inputs(runs, blocks=blocks, rtol=rtol, atol=atol, norm=norm)
    y0 = np.ascontiguousarray(y0, dtype=float)
    t_end = float(t_out[-1])
    hmax = t_end if not math.isfinite(h_max) else float(h_max)
    n = len(runs)
    outputs = OUTPUTS[integrator] if refine else ("dense",)
    pp = {o: {w: np.full(n, np.nan) for w in WINDOWS} for o in outputs}
    steps = np.full(n, np.nan)
    failed = np.zeros(n, dtype=bool)
    if refine:
        for i in range(n):
            lc = float(packed[i, K.P_LC])
            te, xe, tr, xr, xd, nst, status = dopri5_step_outputs(y0[i], packed[i], opts, rv, av, t_end=t_end,
                                                                   h_max=hmax, t_dense=t_out)
            steps[i] = nst
            if status != K.OK:
                failed[i] = True
                continue
            for o, (tt, xx) in {"dense": (t_out, xd), "refine4": (tr, xr), "refine1": (te, xe)}.items():
                for w, v in _window_ptp(tt, _left_x(xx, lc)).items():
                    pp[o][w][i] = v
        return pp, steps, failed
    batch = K.integrate_rkf45_batch if integrator == "rkf45" else K.integrate_batch
    idx = np.arange(4, dtype=np.int64)
    status, ys, stats, *_ = batch(y0, packed, opts, 0.0, 0.0, t_out, rv, av, 0.0, hmax, 10_000_000, idx, 64)
    for i in range(n):
        steps[i] = stats[i, K.S_STEPS]
        if status[i] != K.OK:
            failed[i] = True
            continue
        for w, v in _window_ptp(t_out, _left_x(ys[i], float(packed[i, K.P_LC]))).items():
            pp["dense"][w][i] = v
    return pp, steps, failed


def run_cell(params: Params, reading_name: str, start: str, integrator: str, max_step: float, rtol: float, *,
             placements: int = 12, draws: int = 4, seed: int = 0, t_end: float = 0.1,
             sample_rate: float = SAMPLE_RATE, refine: bool | None = None):
    """One cell of the map: every with/without pair of the (reading, start) ensemble under one setting.

    ``refine`` (dopri5-max only): also the Refine-4 and Refine-1 outputs, from the step driver (one
    thread, so slower).  Default: without a MaxStep and for :data:`READINGS` only — with a MaxStep the
    steps are at most 0.5 ms, a tenth of the shaft's period, and the output sampling matters less than
    the cost.

    Returns an ``xarray.Dataset`` with ``pp_with``, ``pp_without`` (output, member, window) [m],
    ``reduction`` = 1 − pp_with/pp_without, ``steps_with``, ``steps_without`` (member), ``failed``.
    """
    import xarray as xr

    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator {integrator!r}: choose from {', '.join(INTEGRATORS)}")
    params = apply_block_model(params, PAPER_BLOCK_MODEL)  # the map studies the paper's integration of its model
    ens = ensemble(params, reading_name, start, placements=placements, draws=draws, seed=seed)
    t_out = sample_times(t_end, sample_rate)
    atol = ATOL_RATIO * rtol
    if refine is None:
        refine = integrator == "dopri5-max" and not math.isfinite(max_step) and reading_name in READINGS
    refine = bool(refine) and integrator == "dopri5-max"
    kw = dict(integrator=integrator, rtol=rtol, atol=atol, h_max=max_step, t_out=t_out, refine=refine)
    wall = _time.perf_counter()
    wo_y0 = np.stack([_initial(p_) for p_ in ens.without_params])
    pp_wo, st_wo, f_wo = _runs_batch(list(ens.without_params), wo_y0, blocks=False, **kw)
    pp_wi, st_wi, f_wi = _runs_batch(list(ens.params), ens.y0, blocks=True, **kw)
    wall = _time.perf_counter() - wall
    outputs = OUTPUTS[integrator] if refine else ("dense",)
    failed = f_wi | f_wo[ens.without]
    shape = (len(outputs), len(ens.names), len(WINDOWS))
    a_wi, a_wo = np.full(shape, np.nan), np.full(shape, np.nan)
    for io, o in enumerate(outputs):
        for iw, w in enumerate(WINDOWS):
            a_wi[io, :, iw] = pp_wi[o][w]
            a_wo[io, :, iw] = pp_wo[o][w][ens.without]
    a_wi[:, failed] = np.nan
    a_wo[:, failed] = np.nan
    dims = ("output", "member", "window")
    ds = xr.Dataset(
        {"pp_with": (dims, a_wi, {"units": "m"}), "pp_without": (dims, a_wo, {"units": "m"}),
         "reduction": (dims, 1.0 - a_wi / a_wo, {"units": "1"}),
         "steps_with": ("member", st_wi), "steps_without": ("member", st_wo[ens.without]),
         "failed": ("member", failed.astype(np.int8))},
        coords={"output": list(outputs), "member": list(ens.names), "window": list(WINDOWS)})
    ds.attrs.update({"reading": reading_name, "start": start, "integrator": integrator,
                     "max_step": float(max_step) if math.isfinite(max_step) else -1.0, "rtol": float(rtol),
                     "atol": float(atol), "wall_time": float(wall), "placements": placements, "draws": draws,
                     "seed": seed, "params_sha256": params.source_sha256, "block_model": PAPER_BLOCK_MODEL})
    return ds


def _initial(p: Params) -> np.ndarray:
    from amb_validate.model.contact import initial_state

    return initial_state(p, omega=p.speed, blocks=False)


def cell_path(store, reading_name, start, integrator, max_step, rtol) -> Path:
    ms = "none" if not math.isfinite(max_step) else f"{max_step:.0e}"
    return Path(store) / f"{reading_name}__{start}__{integrator}__maxstep-{ms}__rtol-{rtol:.4e}.nc"


def map_cells(readings=READINGS, starts=STARTS, integrators=INTEGRATORS, max_steps=MAX_STEPS,
              rtols=RTOLS + (DEFAULT_RTOL,)):
    """Every cell of the map, no MaxStep first, then loose rtol first.  The defaults' rtol (1e-3) is
    mapped without a MaxStep only (the defaults have none)."""
    cells = [(rd, st, ig, ms, r) for ms in max_steps for r in sorted(rtols, reverse=True)
             for rd in readings for st in starts for ig in integrators
             if math.isinf(ms) or r != DEFAULT_RTOL]
    return cells


def extra_cells(readings=EXTRA_READINGS, starts=STARTS, integrators=INTEGRATORS, rtols=RTOLS + (DEFAULT_RTOL,)):
    """The other eq. 6 readings: every integrator and rtol, no MaxStep (50 kHz output only)."""
    return [(rd, st, ig, math.inf, r) for r in sorted(rtols, reverse=True) for rd in readings for st in starts
            for ig in integrators]


def run_map(params: Params, store, *, cells=None, progress: bool = True, budget_s: float | None = None) -> list[Path]:
    """Compute the cells not yet in ``store`` (a folder; one netCDF per cell, written atomically).

    ``budget_s``: stop starting new cells after that many seconds of wall time (the map resumes later).
    Returns the files present for the requested cells.
    """
    from tqdm import tqdm

    from amb_validate._atomic import write_netcdf_atomic

    store = Path(store)
    store.mkdir(parents=True, exist_ok=True)
    cells = map_cells() + extra_cells() if cells is None else list(cells)
    start = _time.perf_counter()
    done = []
    for cell in tqdm(cells, desc="fine map", unit="cell", disable=not progress):
        path = cell_path(store, *cell)
        if not path.exists():
            if budget_s is not None and _time.perf_counter() - start > budget_s:
                continue
            write_netcdf_atomic(run_cell(params, *cell), path)
        done.append(path)
    return done


def converged_reference(params: Params, store, readings=READINGS + EXTRA_READINGS, starts=STARTS, *,
                        placements: int = 12,
                        draws: int = 4, seed: int = 0) -> dict:
    """The converged reduction of each (reading, start) ensemble (the numerics study's reference, the
    project's scaled tolerances 1e-7 / 1e-11 with event location), cached in ``store``:
    {(reading, start): {"reduction" | "pp_with" | "pp_without": {window: (member,) values}}}."""
    import xarray as xr

    from amb_validate._atomic import write_netcdf_atomic
    from amb_validate.study.numerics import CONVERGED, run_pairs

    out = {}
    for rd in readings:
        for st in starts:
            path = Path(store) / f"converged__{rd}__{st}.nc"
            if not path.exists():
                ens = ensemble(apply_block_model(params), rd, st, placements=placements, draws=draws, seed=seed)
                res = run_pairs(ens, CONVERGED)
                data = {}
                for key in ("pp_with", "pp_without"):
                    v = np.stack([res[key][w] for w in WINDOWS], axis=-1)
                    v[res["failed"]] = np.nan
                    data[key] = (("member", "window"), v, {"units": "m"})
                data["reduction"] = (("member", "window"), 1.0 - data["pp_with"][1] / data["pp_without"][1])
                ds = xr.Dataset(data, coords={"window": list(WINDOWS)})
                ds.attrs.update({"reading": rd, "start": st, "setting": CONVERGED.label})
                Path(store).mkdir(parents=True, exist_ok=True)
                write_netcdf_atomic(ds, path)
            ds = xr.load_dataset(path)
            out[(rd, st)] = {k: {w: ds[k].sel(window=w).values for w in WINDOWS}
                             for k in ("reduction", "pp_with", "pp_without")}
    return out


def load_map(store, cells=None):
    """The stored cells as one Dataset: reduction, pp_with, pp_without (reading, start, variant, max_step,
    rtol, member, window); missing cells are NaN."""
    import xarray as xr

    store = Path(store)
    files = (sorted(f for f in store.glob("*.nc") if not f.name.startswith("converged__")) if cells is None
             else [cell_path(store, *c) for c in cells])
    files = [f for f in files if f.exists()]
    if not files:
        raise FileNotFoundError(f"{store}: no cells of the fine map")
    parts = [xr.load_dataset(f) for f in files]
    readings = sorted({p.attrs["reading"] for p in parts}, key=lambda r: (r not in READINGS, r))
    starts = [s for s in STARTS if any(p.attrs["start"] == s for p in parts)]
    msteps = sorted({p.attrs["max_step"] for p in parts}, key=lambda v: (v > 0, -v))
    rtols = sorted({p.attrs["rtol"] for p in parts})
    members = list(parts[0]["member"].values)
    shape = (len(readings), len(starts), len(VARIANTS), len(msteps), len(rtols), len(members), len(WINDOWS))
    arrays = {k: np.full(shape, np.nan) for k in ("reduction", "pp_with", "pp_without")}
    steps = {k: np.full(shape[:-1], np.nan) for k in ("steps_with", "steps_without")}
    for p in parts:
        ir, i_s = readings.index(p.attrs["reading"]), starts.index(p.attrs["start"])
        im, it = msteps.index(p.attrs["max_step"]), rtols.index(p.attrs["rtol"])
        for o in p["output"].values:
            iv = VARIANTS.index(f"{p.attrs['integrator']}/{o}")
            for k in arrays:
                arrays[k][ir, i_s, iv, im, it] = p[k].sel(output=o).values
            for k in steps:
                steps[k][ir, i_s, iv, im, it] = p[k].values
    dims = ("reading", "start", "variant", "max_step", "rtol", "member", "window")
    ds = xr.Dataset({k: (dims, v) for k, v in arrays.items()} | {k: (dims[:-1], v) for k, v in steps.items()},
                    coords={"reading": readings, "start": starts, "variant": list(VARIANTS),
                            "max_step": ("max_step", [math.inf if m < 0 else m for m in msteps], {"units": "s"}),
                            "rtol": rtols, "member": members, "window": list(WINDOWS)})
    ds.attrs["atol_ratio"] = ATOL_RATIO
    ds.attrs["cells"] = len(parts)
    ds.attrs["cells_wall_time_s"] = float(sum(p.attrs.get("wall_time", 0.0) for p in parts))
    return ds


def in_band_fraction(reduction) -> np.ndarray:
    """Share of the finite members in :data:`BAND` (25–40 %) along the last axis (the members; NaN
    where no member ran)."""
    r = np.asarray(reduction, dtype=float)
    ok = np.isfinite(r)
    n = ok.sum(axis=-1)
    hit = ((r >= BAND[0]) & (r <= BAND[1]) & ok).sum(axis=-1)
    return np.where(n > 0, hit / np.maximum(n, 1), np.nan)


def artefact_region(ds, *, window: str = "0-0.1 s", fraction: float = REGION_FRACTION) -> list[dict]:
    """The settings where at least ``fraction`` of the members fall in 25–40 %: one dict per
    (reading, start, variant, max_step) with any such rtol, giving the rtols, their range and the
    distance (factor in rtol) from the nearest default of :data:`DEFAULTS`."""
    out = []
    red = ds["reduction"].sel(window=window)
    red = red.transpose("reading", "start", "variant", "max_step", "rtol", "member")
    frac = in_band_fraction(red.values)
    for ir, rd in enumerate(ds["reading"].values):
        for i_s, st in enumerate(ds["start"].values):
            for iv, var in enumerate(ds["variant"].values):
                for im, ms in enumerate(ds["max_step"].values):
                    f = frac[ir, i_s, iv, im]
                    hits = [float(r) for r, v in zip(ds["rtol"].values, f) if np.isfinite(v) and v >= fraction]
                    if not hits:
                        continue
                    out.append({"reading": str(rd), "start": str(st), "variant": str(var),
                                "max_step": float(ms), "rtols": hits, "rtol_min": min(hits), "rtol_max": max(hits),
                                "looser_than_defaults": min(hits) / DEFAULT_RTOL,
                                "median_at_rtol_min": float(np.nanmedian(
                                    red.sel(reading=rd, start=st, variant=var, max_step=ms, rtol=min(hits)).values))})
    return out


__all__ = ["RTOLS", "DEFAULT_RTOL", "ATOL_RATIO", "MAX_STEPS", "INTEGRATORS", "OUTPUTS", "VARIANTS", "VARIANT_LABELS",
           "READINGS", "EXTRA_READINGS", "extra_cells", "STARTS", "BAND", "REGION_FRACTION", "DEFAULTS", "dopri5_step_outputs", "run_cell",
           "cell_path", "map_cells", "run_map", "converged_reference", "load_map", "in_band_fraction", "artefact_region"]
