"""The numerical hypothesis (issue 7, part 3): can integration error make the paper's 35 %?

The paper integrated with "a variable time-step fourth order Runge-Kutta".  This module runs the study's
with/without-blocks pairs under the solver settings such a code could have had, from loose to converged,
and measures what the "reduction" 1 − pp_with/pp_without then is:

* **ode45**: DOPRI5 (Dormand–Prince 4(5), what MATLAB's ode45 is) with one rtol and one atol for every
  state component in SI units and MATLAB's max-norm error test (``tolerance_scaling="ode45"``); ode45's
  defaults are rtol = 1e-3, atol = 1e-6.  With and without contact-event location (a plain code has
  none: it steps over the contact kinks).
* **scaled**: the project's own per-component tolerances (:func:`amb_validate.sim.tolerance_vectors`),
  including rtol = 1e-3, atol = 1e-6 of the earlier runs quoted in issue 7 and the converged 1e-7/1e-11.
* **rk4**: the classic fixed-step 4th-order Runge–Kutta from above its stability limit (the pinned
  contact is a ~70 kHz oscillator: h·ω_c < 2√2, ≈ 6.5 µs) down to convergence.
* **rkf45**: Runge–Kutta–Fehlberg 4(5) advancing the 4th-order solution (the textbook "variable-step
  fourth-order Runge–Kutta"), with ode45's tolerance convention; no event location.

Each (reading, start state, setting) is an ensemble: the parameter file's own start (blocks pinned),
seeded random block placements (:func:`amb_validate.study.readings.random_block_placement`) and a few
Latin-hypercube draws of the unprinted assumptions within the ranges of ``data/params/paper.toml``.
Both runs of a pair use the same solver setting, as the paper's authors would have done.

Peak-to-peak: left journal, x, at the sensor plane, ``max − min`` of the samples (50 kHz, dense output)
over a window: 0–0.1 s (the paper's "from 0 to 0.1 second after AMB works") and 0.05–0.1 s (steady).

Mechanism helpers: :func:`impact_restitution` (the effective coefficient of restitution of one impact
under a solver setting, against the closed-form-checked one-DOF integration
:func:`amb_validate.model.contact.single_impact`), :func:`rk4_amplification` and
:func:`dopri5_amplification` (the methods' stability functions on the imaginary axis: |R(iz)| > 1
means the method pumps energy into an undamped oscillation at h·ω = z; :func:`stability_summary` gives
the exact intervals).
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass

import numpy as np

from amb_validate.errors import ParameterError
from amb_validate.model.contact import initial_state, pinned_offset, single_impact, state_layout
from amb_validate.model.params import Params
from amb_validate.sim import kernels as K
from amb_validate.sim.simulate import option_codes, pack_params, simulate_batch, solver_settings, tolerance_vectors
from amb_validate.study.readings import apply_reading, apply_start, random_block_placement, reading

#: the paper's simulated reduction (Section 4) and measured one (Section 5)
PAPER_SIMULATED = 0.35
PAPER_MEASURED = 0.30
#: p-p windows [s]
WINDOWS = {"0-0.1 s": (0.0, 0.1), "0.05-0.1 s": (0.05, 0.1)}
#: the readings this part of the study runs (issue 7 part 3)
NUMERICS_READINGS = ("physical", "paper_literal", "eq6-fix-g-print", "eq6-fix-g-phys", "eq5-fix-g-phys",
                     "eq6-rot-g-phys", "eq6-rot-nog-print")
SAMPLE_RATE = 50_000.0  # [Hz]


# ---------------------------------------------------------------------------------------------------
# Solver settings
# ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Setting:
    """One solver setting of the study.

    family : "ode45" (uniform SI tolerances, max norm, event location), "ode45, no events",
        "scaled" (the project's tolerance vectors, event location), "rk4" or "rkf45" (Fehlberg,
        4th order advanced, tolerances as ode45)
    rtol [-], atol [SI unit of each component; m for "scaled"]: DOPRI5 tolerances;  step [s]: RK4 step
    """

    family: str
    rtol: float = float("nan")
    atol: float = float("nan")
    step: float = float("nan")

    @property
    def label(self) -> str:
        if self.family == "rk4":
            return f"rk4 h={self.step * 1e6:g}us"
        return f"{self.family} rtol={self.rtol:.0e} atol={self.atol:.0e}"

    @property
    def x(self) -> float:
        """The abscissa of the convergence plots: rtol, or the RK4 step [s]."""
        return self.step if self.family == "rk4" else self.rtol

    def kwargs(self) -> dict:
        """Keyword arguments of :func:`amb_validate.sim.simulate` / ``simulate_batch``."""
        if self.family == "rk4":
            return {"solver": "rk4", "step": self.step}
        if self.family == "rkf45":
            return {"solver": "rkf45", "rtol": self.rtol, "atol": self.atol, "tolerance_scaling": "ode45"}
        scaling = "scaled" if self.family == "scaled" else "ode45"
        return {"rtol": self.rtol, "atol": self.atol, "tolerance_scaling": scaling,
                "events": self.family != "ode45, no events"}


FAMILIES = ("ode45", "ode45, no events", "rkf45", "scaled", "rk4")


def ode45_settings(rtols=(1e-2, 3e-3, 1e-3, 1e-4, 1e-5), *, events: bool = True) -> list[Setting]:
    """ode45-like DOPRI5 settings, atol = 1e-3·rtol (ode45's default pair is rtol 1e-3, atol 1e-6)."""
    family = "ode45" if events else "ode45, no events"
    return [Setting(family, rtol=float(r), atol=float(r) * 1e-3) for r in rtols]


#: the project's tolerance pairs: the earlier loose runs (1e-3/1e-6), then down to the default
#: (1e-6/1e-10) and 10× tighter (1e-7/1e-11, the study's converged reference)
SCALED_PAIRS = ((1e-3, 1e-6), (1e-4, 1e-7), (1e-6, 1e-10), (1e-7, 1e-11))
#: RK4 steps [s]: above, at and below the pinned-contact stability limit (≈ 6.5 µs), down to convergence
RK4_STEPS = (8e-6, 6.5e-6, 6e-6, 5.5e-6, 5e-6, 4e-6, 2e-6, 1e-6)


def rkf45_settings(rtols=(1e-2, 1e-3, 1e-4)) -> list[Setting]:
    """Fehlberg 4(5) settings with ode45's convention (uniform SI tolerances, max norm, atol = 1e-3·rtol)."""
    return [Setting("rkf45", rtol=float(r), atol=float(r) * 1e-3) for r in rtols]


def scaled_settings(pairs=SCALED_PAIRS) -> list[Setting]:
    return [Setting("scaled", rtol=float(r), atol=float(a)) for r, a in pairs]


def rk4_settings(steps=RK4_STEPS) -> list[Setting]:
    return [Setting("rk4", step=float(h)) for h in steps]


def default_settings() -> list[Setting]:
    """The study's grid (23 settings, chosen to keep the full study near 20 min of CPU): ode45 with and
    without events, RKF45, the project's scaled tolerances down to the converged pair, RK4 steps."""
    return (ode45_settings() + ode45_settings((1e-2, 1e-3, 1e-4), events=False) + rkf45_settings()
            + scaled_settings() + rk4_settings())


CONVERGED = Setting("scaled", rtol=1e-7, atol=1e-11)


# ---------------------------------------------------------------------------------------------------
# Ensembles
# ---------------------------------------------------------------------------------------------------

#: unprinted assumptions drawn by the Latin hypercube: [assumed] key -> (dimension, how it is applied)
LHS_KEYS = ("bearing_half_span", "sensor_half_span", "block_half_span", "hole_pitch_radius",
            "hole_angles_left", "hole_angles_right", "unbalance_phase", "backup_clearance")


def assumption_ranges(params: Params) -> dict[str, tuple[float, float]]:
    """The ``range`` of each Latin-hypercube key in the parameter file's [assumed] table, SI [m, rad]
    (:func:`amb_validate.study.ensemble.assumption_ranges`, the study's one reader of the ranges)."""
    from amb_validate.study.ensemble import assumption_ranges as _ranges

    ranges = _ranges(params)
    missing = [k for k in LHS_KEYS if k not in ranges]
    if missing:
        raise ParameterError(f"{params.source_file}: [assumed.{missing[0]}] is missing (its range is needed for the draws)")
    return {k: (ranges[k].low, ranges[k].high) for k in LHS_KEYS}


def latin_hypercube(n: int, d: int, seed: int) -> np.ndarray:
    """n points of a d-dimensional Latin hypercube on [0, 1)^d (one point per stratum and dimension)."""
    rng = np.random.default_rng(seed)
    u = np.empty((n, d))
    for j in range(d):
        u[:, j] = (rng.permutation(n) + rng.uniform(size=n)) / n
    return u


def assumption_draws(params: Params, n: int, seed: int) -> list[Params]:
    """``n`` Latin-hypercube draws of the unprinted assumptions within their documented ranges.

    Half spans L_a, L_c, L_s, pitch radius, unbalance angle β and touchdown clearance uniformly in their
    ranges; the holes stay evenly spaced (Fig. 4) and each end is turned by its own angle in [0, 2π/4)
    (the range of hole angles allows any, but four holes at 90° pitch repeat after a quarter turn).
    The paper's printed values are never drawn.
    """
    if n <= 0:
        return []
    ranges = assumption_ranges(params)
    u = latin_hypercube(n, len(LHS_KEYS), seed)
    nper = params.blocks.blocks_per_end
    pitch = 2.0 * math.pi / nper
    out = []
    for row in u:
        v = {k: ranges[k][0] + x * (ranges[k][1] - ranges[k][0]) for k, x in zip(LHS_KEYS, row)}
        left = tuple(float(v["hole_angles_left"] % pitch + i * pitch) for i in range(nper))
        right = tuple(float(v["hole_angles_right"] % pitch + i * pitch) for i in range(nper))
        out.append(params.replace(
            rotor__bearing_half_span=v["bearing_half_span"], rotor__sensor_half_span=v["sensor_half_span"],
            rotor__block_half_span=v["block_half_span"], rotor__unbalance_phase=v["unbalance_phase"],
            rotor__backup_clearance=v["backup_clearance"], blocks__pitch_radius=v["hole_pitch_radius"],
            blocks__hole_angles_left=left, blocks__hole_angles_right=right))
    return out


@dataclass(frozen=True)
class Ensemble:
    """The members of one (reading, start) ensemble: with-block runs and the no-block run each pairs with.

    names : member labels ("file start", "placement i", "draw j");  params : Params of each with-run;
    y0 : (n, n_state) initial states;  without : index into ``without_params`` for each member
    """

    names: tuple
    params: tuple
    y0: np.ndarray
    without: np.ndarray
    without_params: tuple


def ensemble(params: Params, which: str, start: str, *, placements: int = 12, draws: int = 4,
             seed: int = 0) -> Ensemble:
    """Members for a reading and start state: the file's start (blocks ``initial_blocks``), ``placements``
    random block placements (seeds ``seed``, ``seed + 1``, ...) and ``draws`` Latin-hypercube draws of the
    assumptions (seed ``seed``; their blocks start as in the file).  Start state applied last.
    """
    base = apply_start(apply_reading(params, which), start)
    omega = base.speed
    names, plist, y0 = ["file start"], [base], [initial_state(base, omega=omega, blocks=True)]
    wo_index = [0]
    for i in range(placements):
        names.append(f"placement {i}")
        plist.append(base)
        y0.append(random_block_placement(base, omega, seed + i))
        wo_index.append(0)
    wo_params = [base]
    for j, drawn in enumerate(assumption_draws(params, draws, seed)):
        pj = apply_start(apply_reading(drawn, which), start)
        names.append(f"draw {j}")
        plist.append(pj)
        y0.append(initial_state(pj, omega=omega, blocks=True))
        wo_params.append(pj)
        wo_index.append(len(wo_params) - 1)
    return Ensemble(tuple(names), tuple(plist), np.stack(y0), np.array(wo_index), tuple(wo_params))


# ---------------------------------------------------------------------------------------------------
# Running pairs
# ---------------------------------------------------------------------------------------------------


def window_ptp(time: np.ndarray, x: np.ndarray) -> dict[str, np.ndarray]:
    """p-p (max − min) of x[..., time] over each window of :data:`WINDOWS` [m]; NaN where x has NaN or
    the run does not reach the window."""
    out = {}
    for name, (a, b) in WINDOWS.items():
        m = (time >= a - 1e-12) & (time <= b + 1e-12)
        if m.sum() < 2 or time[-1] < b - 1e-12:
            out[name] = np.full(x.shape[:-1], np.nan)
            continue
        seg = x[..., m]
        out[name] = np.max(seg, axis=-1) - np.min(seg, axis=-1)
    return out


def run_pairs(ens: Ensemble, setting: Setting, *, t_end: float = 0.1, sample_rate: float = SAMPLE_RATE) -> dict:
    """All with/without pairs of an ensemble under one setting (two ``simulate_batch`` calls, prange).

    Returns a dict of arrays over members: pp_with, pp_without ({window: (n,)} [m]), impacts, steps_with,
    steps_without, failed (bool: either run of the pair stopped: diverged, non-finite), wall [s].
    """
    # the paper's model has no touchdown bearing: the question here is what an integrator makes of the
    # paper's equations, so runs are not stopped at the clearance (the main study reports those members
    # as touchdowns; a lifted start with eq. 6 swings past the clearance within 4 ms)
    kw = dict(setting.kwargs(), touchdown=False)
    start = _time.perf_counter()
    wo = simulate_batch(list(ens.without_params), blocks=False, t_end=t_end, sample_rate=sample_rate,
                        errors="keep", **kw)
    wi = simulate_batch(list(ens.params), y0=ens.y0, t_end=t_end, sample_rate=sample_rate, errors="keep", **kw)
    wall = _time.perf_counter() - start
    x_wo = wo.displacement[:, :, 0, 0]
    x_wi = wi.displacement[:, :, 0, 0]
    pp_wo = window_ptp(wo.time, x_wo)
    pp_wi = window_ptp(wi.time, x_wi)
    failed_wo = np.array([f is not None for f in wo.failures])
    failed = np.array([f is not None for f in wi.failures]) | failed_wo[ens.without]
    return {
        "pp_with": pp_wi,
        "pp_without": {k: v[ens.without] for k, v in pp_wo.items()},
        "impacts": np.array([s["impacts"] for s in wi.stats], dtype=float),
        "steps_with": np.array([s["steps"] for s in wi.stats], dtype=float),
        "steps_without": np.array([wo.stats[i]["steps"] for i in ens.without], dtype=float),
        "failed": failed,
        "wall": wall,
    }


def run_study(params: Params, *, readings=NUMERICS_READINGS, starts=("centred", "lifted"), settings=None,
              placements: int = 12, draws: int = 4, seed: int = 0, t_end: float = 0.1,
              sample_rate: float = SAMPLE_RATE, progress: bool | None = None):
    """The study: every reading × start × setting, over an ensemble each; an ``xarray.Dataset``.

    Dimensions (reading, start, setting, member, window).  Variables: ``pp_with``, ``pp_without`` [m],
    ``reduction`` = 1 − pp_with/pp_without [-] (NaN where a run failed), ``impacts`` (logged contact
    onsets of the with-run), ``steps_with``, ``steps_without``, ``failed``; per (reading, start,
    setting) ``wall_time`` [s].  Coordinates of ``setting``: ``family``, ``rtol``, ``atol``, ``step``.
    """
    import xarray as xr
    from tqdm import tqdm

    settings = default_settings() if settings is None else list(settings)
    if not settings:
        raise ParameterError("run_study needs at least one solver setting")
    for s in settings:  # refuse bad settings before hours of runs
        solver_settings(**{k: v for k, v in s.kwargs().items() if k not in ("rtol", "atol")})
    readings = [reading(r).name if r not in ("physical", "paper_literal") else r for r in readings]
    nw = len(WINDOWS)
    members = None
    shape = None
    arrays = {}
    bar = tqdm(total=len(readings) * len(starts) * len(settings), desc="numerics", unit="setting",
               disable=(None if progress is None else not progress), leave=False)
    try:
        for ir, rname in enumerate(readings):
            for i_s, start in enumerate(starts):
                ens = ensemble(params, rname, start, placements=placements, draws=draws, seed=seed)
                if members is None:
                    members = ens.names
                    shape = (len(readings), len(starts), len(settings), len(members))
                    for name in ("impacts", "steps_with", "steps_without"):
                        arrays[name] = np.full(shape, np.nan)
                    arrays["failed"] = np.zeros(shape, dtype=bool)
                    arrays["pp_with"] = np.full(shape + (nw,), np.nan)
                    arrays["pp_without"] = np.full(shape + (nw,), np.nan)
                    arrays["wall_time"] = np.full(shape[:3], np.nan)
                for k, setting in enumerate(settings):
                    bar.set_postfix_str(f"{rname} {start} {setting.label}", refresh=False)
                    res = run_pairs(ens, setting, t_end=t_end, sample_rate=sample_rate)
                    idx = (ir, i_s, k)
                    for name in ("impacts", "steps_with", "steps_without", "failed"):
                        arrays[name][idx] = res[name]
                    for w, wname in enumerate(WINDOWS):
                        arrays["pp_with"][idx + (slice(None), w)] = res["pp_with"][wname]
                        arrays["pp_without"][idx + (slice(None), w)] = res["pp_without"][wname]
                    arrays["wall_time"][idx] = res["wall"]
                    bar.update(1)
    finally:
        bar.close()
    dims = ("reading", "start", "setting", "member")
    pp_with = np.where(arrays["failed"][..., None], np.nan, arrays["pp_with"])
    pp_without = np.where(arrays["failed"][..., None], np.nan, arrays["pp_without"])
    ds = xr.Dataset(
        {
            "pp_with": (dims + ("window",), pp_with, {"units": "m", "long_name": "p-p left x with blocks"}),
            "pp_without": (dims + ("window",), pp_without, {"units": "m", "long_name": "p-p left x without blocks"}),
            "reduction": (dims + ("window",), 1.0 - pp_with / pp_without,
                          {"units": "1", "long_name": "reduction 1 - pp_with/pp_without"}),
            "impacts": (dims, arrays["impacts"], {"long_name": "contact onsets logged (with blocks)"}),
            "steps_with": (dims, arrays["steps_with"], {"long_name": "accepted solver steps, with blocks"}),
            "steps_without": (dims, arrays["steps_without"], {"long_name": "accepted solver steps, without blocks"}),
            "failed": (dims, arrays["failed"], {"long_name": "a run of the pair failed (diverged)"}),
            "wall_time": (dims[:3], arrays["wall_time"], {"units": "s"}),
        },
        coords={
            "reading": list(readings), "start": list(starts), "setting": [s.label for s in settings],
            "member": list(members), "window": list(WINDOWS),
            "family": ("setting", [s.family for s in settings]),
            "rtol": ("setting", [s.rtol for s in settings]),
            "atol": ("setting", [s.atol for s in settings]),
            "step": ("setting", [s.step for s in settings], {"units": "s"}),
        },
    )
    ds.attrs.update({"paper_simulated_reduction": PAPER_SIMULATED, "paper_measured_reduction": PAPER_MEASURED,
                     "speed_rpm": float(params.speed * 60.0 / (2.0 * math.pi)), "t_end": float(t_end),
                     "sample_rate": float(sample_rate), "placements": int(placements), "draws": int(draws),
                     "seed": int(seed), "params_file": params.source_file, "params_sha256": params.source_sha256,
                     "signal": "left journal x at the sensor plane, p-p = max - min over the window"})
    return ds


def summarize(ds):
    """Median, 5 % and 95 % quantiles of the reduction over members (failed pairs left out), the number
    of pairs that ran, the median impacts and the median with-run steps; dims (reading, start, setting, window)."""
    import xarray as xr

    red = ds["reduction"]
    ok = np.isfinite(red)
    return xr.Dataset({
        "median": red.median("member", skipna=True),
        "q05": red.quantile(0.05, dim="member", skipna=True).drop_vars("quantile"),
        "q95": red.quantile(0.95, dim="member", skipna=True).drop_vars("quantile"),
        "n_ok": ok.sum("member"),
        "n": xr.full_like(ok.sum("member"), red.sizes["member"]),
        "impacts": ds["impacts"].median("member"),
        "steps_with": ds["steps_with"].median("member"),
        "pp_without": ds["pp_without"].median("member"),
    })


def summary_table(ds, *, window: str = "0-0.1 s", start: str | None = None) -> str:
    """A markdown table: reading × setting, median [5 %, 95 %] of the reduction in %, failed pairs."""
    s = summarize(ds).sel(window=window)
    starts = list(ds["start"].values) if start is None else [start]
    lines = []
    for st in starts:
        lines.append(f"\n**start {st}, window {window}** — reduction [%]: median [5 %, 95 %] (pairs that ran / all)\n")
        readings = list(ds["reading"].values)
        lines.append("| setting | " + " | ".join(readings) + " |")
        lines.append("|---|" + "---|" * len(readings))
        for setting in ds["setting"].values:
            cells = []
            for r in readings:
                c = s.sel(reading=r, start=st, setting=setting)
                if int(c["n_ok"]) == 0:
                    cells.append(f"diverged (0/{int(c['n'])})")
                    continue
                cell = f"{100 * float(c['median']):+.1f} [{100 * float(c['q05']):+.0f}, {100 * float(c['q95']):+.0f}]"
                if int(c["n_ok"]) < int(c["n"]):
                    cell += f" ({int(c['n_ok'])}/{int(c['n'])})"
                cells.append(cell)
            lines.append(f"| {setting} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------------
# Mechanisms
# ---------------------------------------------------------------------------------------------------


def rk4_amplification(z):
    """|R(iz)| of the classic RK4 method, R(w) = 1 + w + w²/2 + w³/6 + w⁴/24: the factor by which one
    step of size h multiplies an undamped oscillation of angular frequency ω, z = h·ω (> 1 for z > 2√2)."""
    w = 1j * np.asarray(z, dtype=float)
    return np.abs(1 + w + w**2 / 2 + w**3 / 6 + w**4 / 24)


def dopri5_amplification(z):
    """|R(iz)| of DOPRI5's propagated 5th-order solution, R(w) = Σ_{k≤5} w^k/k! + w⁶/600: below 1 for
    0 < z < 0.997 and above 1 for every z > 0.997 (:func:`imaginary_axis_growth`), i.e. DOPRI5 steps
    longer than about 1/ω pump energy into an undamped oscillation."""
    w = 1j * np.asarray(z, dtype=float)
    return np.abs(sum(w**k / math.factorial(k) for k in range(6)) + w**6 / 600.0)


def rkf45_amplification(z):
    """|R(iz)| of Fehlberg's 4th-order solution (the one RKF45 advances), R(w) = Σ_{k≤4} w^k/k! + w⁵/104:
    above 1 for 0 < z < 2.374 and for z > 3.202 (:func:`imaginary_axis_growth`)."""
    w = 1j * np.asarray(z, dtype=float)
    return np.abs(1 + w + w**2 / 2 + w**3 / 6 + w**4 / 24 + w**5 / 104.0)


#: Butcher tableaux of the pairs (A, weights of the propagated and of the embedded solution): the same
#: coefficients as the kernels (``amb_validate.sim.kernels``), for the stability functions below
def _dopri5_tableau():
    a = np.zeros((7, 7))
    a[1, 0] = 1 / 5
    a[2, :2] = [3 / 40, 9 / 40]
    a[3, :3] = [44 / 45, -56 / 15, 32 / 9]
    a[4, :4] = [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729]
    a[5, :5] = [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]
    a[6, :6] = [35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84]
    b5 = a[6].copy()
    b4 = np.array([5179 / 57600, 0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40])
    return a, b5, b4


def stability_polynomial(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Coefficients c_k of the stability function R(w) = Σ c_k w^k = 1 + w·bᵀ(I − wA)⁻¹·1 of an explicit
    Runge–Kutta method (A strictly lower triangular: c_k = bᵀA^{k−1}·1)."""
    coef, v = [1.0], np.ones(a.shape[0])
    for _ in range(a.shape[0]):
        coef.append(float(b @ v))
        v = a @ v
    return np.array(coef)


def imaginary_axis_growth(coef) -> list[tuple[float, float]]:
    """The intervals of z > 0 where |R(iz)| > 1 for R(w) = Σ coef_k w^k (exact: the real roots of the
    polynomial |R(iz)|² − 1); the last interval is open (inf) when |R| grows without bound."""
    from numpy.polynomial import polynomial as P

    coef = np.asarray(coef, dtype=float)
    re, im = np.zeros(coef.size), np.zeros(coef.size)
    for k, c in enumerate(coef):
        unit = (1, 1j, -1, -1j)[k % 4]
        if unit.real:
            re[k] = c * unit.real
        else:
            im[k] = c * unit.imag
    gap = P.polysub(P.polyadd(P.polymul(re, re), P.polymul(im, im)), [1.0])
    gap[np.abs(gap) < 1e-13 * np.abs(gap).max()] = 0.0  # the exact cancellations of orders ≤ p
    roots = P.polyroots(np.trim_zeros(gap, "b"))
    roots = sorted(float(r.real) for r in roots if abs(r.imag) < 1e-9 and r.real > 1e-6)
    edges = [0.0] + roots + [math.inf]
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        mid = 2.0 * lo + 1.0 if math.isinf(hi) else 0.5 * (lo + hi)
        if abs(np.polynomial.polynomial.polyval(1j * mid, coef)) > 1.0:
            out.append((lo, hi))
    return out


def stability_summary() -> dict:
    """Where each method's solution grows on the imaginary axis: {method: intervals of z = h·ω}."""
    a, b5, b4 = _dopri5_tableau()
    rk4 = [1.0, 1.0, 1 / 2, 1 / 6, 1 / 24]
    return {"DOPRI5, 5th-order solution (propagated)": imaginary_axis_growth(stability_polynomial(a, b5)),
            "DOPRI5, 4th-order embedded solution": imaginary_axis_growth(stability_polynomial(a, b4)),
            "RKF45, 4th-order solution (propagated)": imaginary_axis_growth(rk4 + [1 / 104]),
            "RK4 (classic)": imaginary_axis_growth(rk4)}


def pinned_contact_frequency(params: Params, omega: float | None = None) -> float:
    """Linearised angular frequency of a block pressed on its wall by the centrifugal load [rad/s]:
    ω_c = sqrt((10/9)·K_s·δ₀^(1/9)/m_s) with the static penetration δ₀ (holes rotating)."""
    omega = params.speed if omega is None else float(omega)
    bl = params.blocks
    d0 = pinned_offset(bl, omega)
    return math.sqrt(K.HERTZ_EXPONENT * bl.contact_stiffness * d0 ** (1.0 / 9.0) / bl.mass)


def rk4_stability_limit(params: Params, omega: float | None = None) -> float:
    """The largest RK4 step for which the pinned contact's linear oscillation does not grow: 2√2/ω_c [s]."""
    return 2.0 * math.sqrt(2.0) / pinned_contact_frequency(params, omega)


def _drop_params(params: Params) -> Params:
    """Holes fixed, no block gravity, blocks centred at rest: the set-up of a single impact on a wall."""
    return params.replace(options=params.options.replace(holes_rotate=False, block_gravity=False,
                                                         initial_blocks="centred"))


def impact_restitution(params: Params, settings, *, speeds=(0.1, 1.0, 5.0), n_phase: int = 16):
    """Effective coefficient of restitution of one impact under each solver setting.

    Block 1 is thrown radially at its hole wall at v_in with the rotor held fixed (a rigid wall), no
    gravity, holes fixed; the onset time t_hit = 0.5·clearance/v_in + (i/n_phase)·τ is shifted over one
    RK4 step τ = h (for DOPRI5 over 10 µs) so that the impact falls at every phase of the step grid.
    e = v_out/v_in from the block's velocity after separation (exact in free flight).  The reference
    is :func:`amb_validate.model.contact.single_impact` (DOP853 at rtol 1e-10, checked against the Hertz
    closed form in the tests).  Runs that diverge or are still in contact at the end give NaN.

    Returns an ``xarray.Dataset`` with ``restitution(setting, speed, phase)``, ``reference(speed)``,
    ``contact_time(speed)`` [s] and the setting coordinates as in :func:`run_study`.
    """
    import xarray as xr

    p = _drop_params(params)
    omega = p.speed
    layout = state_layout(p)
    packed1 = pack_params(p, omega=omega)
    cl = p.blocks.clearance
    block = 1
    alpha = np.array(p.blocks.hole_angles_left + p.blocks.hole_angles_right)[block]
    u = np.array([math.cos(alpha), math.sin(alpha)])
    centre = p.blocks.pitch_radius * u  # rotor centred and fixed
    refs, tcs = [], []
    out = np.full((len(settings), len(speeds), n_phase), np.nan)
    for iv, v in enumerate(speeds):
        ref = single_impact(p.blocks.mass, p.blocks.contact_stiffness, p.blocks.contact_damping, float(v))
        refs.append(ref.restitution)
        tcs.append(ref.duration)
        t_end = 0.5 * cl / v + 10e-6 + 4.0 * ref.duration + 0.25 * cl / v
        for k, setting in enumerate(settings):
            tau = setting.step if setting.family == "rk4" else 10e-6
            y0 = np.tile(initial_state(p, omega=omega), (n_phase, 1))
            for i in range(n_phase):
                t_hit = 0.5 * cl / v + i / n_phase * tau
                pos = y0[i, layout.block_pos].reshape(-1, 2)
                vel = y0[i, layout.block_vel].reshape(-1, 2)
                pos[block] = centre + (cl - v * t_hit) * u
                vel[block] = v * u
                y0[i, layout.block_pos] = pos.ravel()
                y0[i, layout.block_vel] = vel.ravel()
            packed = np.tile(packed1, (n_phase, 1))
            t_out = np.array([0.0, t_end])
            idx = np.arange(layout.n_state, dtype=np.int64)
            st = solver_settings(**{kk: vv for kk, vv in setting.kwargs().items() if kk not in ("rtol", "atol")})
            opts = option_codes(p.options, n_blocks=layout.n_blocks, rotor_fixed=True, events=st.events,
                                error_norm=st.error_norm)
            if st.method == "rk4":
                status, ys, *_ = K.integrate_rk4_batch(y0, packed, opts, 0.0, st.step, t_out, idx, 64)
            else:
                rv, av = tolerance_vectors(p, omega=omega, blocks=True, rtol=setting.rtol, atol=setting.atol,
                                           scaling=st.tolerance_scaling)
                batch = K.integrate_rkf45_batch if st.method == "rkf45" else K.integrate_batch
                status, ys, *_ = batch(y0, packed, opts, 0.0, 0.0, t_out, rv, av, 0.0, t_end, 10_000_000, idx, 64)
            for i in range(n_phase):
                if status[i] != K.OK:
                    continue
                pos = ys[i, -1, layout.block_pos].reshape(-1, 2)[block]
                vel = ys[i, -1, layout.block_vel].reshape(-1, 2)[block]
                if np.hypot(*(pos - centre)) < cl and vel @ u < 0:  # separated, flying back
                    out[k, iv, i] = -(vel @ u) / v
    return xr.Dataset(
        {"restitution": (("setting", "speed", "phase"), out, {"long_name": "v_out / v_in"}),
         "reference": ("speed", np.array(refs), {"long_name": "single_impact (one-DOF, DOP853 1e-10)"}),
         "contact_time": ("speed", np.array(tcs), {"units": "s"})},
        coords={"setting": [s.label for s in settings], "speed": ("speed", np.asarray(speeds, float), {"units": "m/s"}),
                "phase": np.arange(n_phase) / n_phase,
                "family": ("setting", [s.family for s in settings]), "rtol": ("setting", [s.rtol for s in settings]),
                "step": ("setting", [s.step for s in settings], {"units": "s"})})


__all__ = ["Setting", "FAMILIES", "ode45_settings", "scaled_settings", "rk4_settings", "default_settings",
           "CONVERGED", "SCALED_PAIRS", "RK4_STEPS", "NUMERICS_READINGS", "WINDOWS", "PAPER_SIMULATED",
           "PAPER_MEASURED", "assumption_ranges", "assumption_draws", "latin_hypercube", "Ensemble", "ensemble",
           "window_ptp", "run_pairs", "run_study", "summarize", "summary_table", "rk4_amplification",
           "dopri5_amplification", "rkf45_amplification", "stability_polynomial", "imaginary_axis_growth",
           "stability_summary", "rkf45_settings", "pinned_contact_frequency", "rk4_stability_limit", "impact_restitution"]
