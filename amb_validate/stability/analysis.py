"""``stability()``: what the linear model says an AMB engineer checks at commissioning (issue 18).

Sensitivity S = (I + L)⁻¹ of each loop with its peak and ISO 14839-3 zone, the largest singular value
of the MIMO sensitivity, per-loop open- and closed-loop transfer functions with gain and phase margins,
eigenvalues against speed (Campbell diagram, damping, log-dec), 1X/2X crossings and API separation
margins, and the rigid-body mode shapes.  Computation only; figures are in :mod:`amb_validate.plot.stability`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np
import xarray as xr
from scipy.optimize import minimize_scalar

from amb_validate._json import strict_json
from amb_validate.errors import ParameterError
from amb_validate.model.controller import pade_sections
from amb_validate.model.params import Params
from amb_validate.stability.loop import LOOP_KEYS, LOOPS, RPM_PER_RAD_S, LinearLoop, linear_loop
from amb_validate.stability.modes import campbell, mode_shapes, order_crossings
from amb_validate.stability.zones import separation_margin, sensitivity_limits, to_db

#: default frequency grid of the sensitivity [Hz]: 1 Hz to 20 kHz, log-spaced
DEFAULT_FREQUENCIES = np.logspace(0.0, math.log10(2.0e4), 1500)
#: laws without a controller: a bearing stiffness (and damping) evaluated at the running speed, whose
#: "sensitivity" is no controller's; ISO 14839-3 judges a controller, so it does not apply to them
NO_CONTROLLER = {"stiffness_damping": "eq. 5", "dynamic_stiffness": "eq. 6"}


def iso14839_3_applies(law: str) -> tuple[bool, str]:
    """(whether ISO 14839-3's sensitivity zones judge this force law, the reason when not)."""
    if law in NO_CONTROLLER:
        return False, f"ISO 14839-3 does not apply ({NO_CONTROLLER[law]} has no controller)"
    return True, ""


def loop_responses(loop: LinearLoop, frequency) -> xr.Dataset:
    """Frequency responses of the four loops at ``frequency`` [Hz].

    Returns
    -------
    xarray.Dataset on (frequency, loop) with complex ``sensitivity`` S_ii, ``loop_gain`` L_i = 1/S_ii − 1
    (loop i broken at its summing point, the others closed), ``closed_loop`` T_i = 1 − S_ii (injection →
    sensed displacement, sign as e = s + d), and on (frequency,) ``sigma_max`` the largest singular value of
    the 4×4 S(jω) [-].
    """
    f = np.asarray(frequency, dtype=float)
    s_full = loop.sensitivity(2j * np.pi * f)
    diag = np.diagonal(s_full, axis1=-2, axis2=-1)
    sigma = np.linalg.svd(s_full, compute_uv=False)[:, 0]
    coords = {"frequency": ("frequency", f, {"units": "Hz"}), "loop": list(LOOP_KEYS)}
    return xr.Dataset({
        "sensitivity": (("frequency", "loop"), diag, {"long_name": "S_ii = [(I + L)^-1]_ii", "units": "1"}),
        "loop_gain": (("frequency", "loop"), 1.0 / diag - 1.0, {"long_name": "L_i = 1/S_ii - 1", "units": "1"}),
        "closed_loop": (("frequency", "loop"), 1.0 - diag, {"long_name": "T_i = 1 - S_ii", "units": "1"}),
        "sigma_max": (("frequency",), sigma, {"long_name": "largest singular value of S", "units": "1"}),
    }, coords=coords)


def _refine_peak(func, f_grid: np.ndarray, i: int) -> tuple[float, float]:
    """(frequency [Hz], value) of the maximum of ``func(f)`` near grid index ``i`` (bounded, in log f)."""
    if i == 0 or i == f_grid.size - 1:
        return float(f_grid[i]), float(func(f_grid[i]))
    lo, hi = math.log(f_grid[i - 1]), math.log(f_grid[i + 1])
    res = minimize_scalar(lambda u: -func(math.exp(u)), bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-9})
    best = max((float(func(f_grid[i])), float(f_grid[i])), (-float(res.fun), math.exp(res.x)))
    return best[1], best[0]


def sensitivity_peaks(loop: LinearLoop, frequency=DEFAULT_FREQUENCIES) -> dict:
    """Peak |S_ii| of each loop and of σ_max(S), refined between grid points, with the ISO 14839-3 zone.

    Returns
    -------
    dict: per loop key (``left_x`` ...) and ``mimo``: ``peak`` [-], ``peak_db`` [dB], ``frequency_hz``,
    ``zone``; unstable closed loops give peak inf and zone D; a law without a controller (eq. 5, eq. 6:
    :func:`iso14839_3_applies`) has zone None.
    """
    f = np.asarray(frequency, dtype=float)
    resp = loop_responses(loop, f)
    limits = sensitivity_limits()
    applies, _ = iso14839_3_applies(loop.law)
    stable = bool(np.all(loop.poles().real < 0))
    out = {}
    columns = [(key, j) for j, key in enumerate(LOOP_KEYS)] + [("mimo", None)]
    for key, j in columns:
        if j is None:
            values = resp["sigma_max"].values

            def func(x):
                return float(np.linalg.svd(loop.sensitivity(2j * np.pi * x), compute_uv=False)[0])
        else:
            values = np.abs(resp["sensitivity"].values[:, j])

            def func(x, j=j):
                return float(abs(loop.sensitivity(2j * np.pi * x)[j, j]))
        f_peak, peak = _refine_peak(func, f, int(np.argmax(values)))
        if not stable:
            peak = math.inf
        out[key] = {"peak": peak, "peak_db": float(to_db(peak)) if np.isfinite(peak) else math.inf,
                    "frequency_hz": f_peak, "zone": limits.zone(peak) if applies else None}
    return out


def _crossings(x: np.ndarray, level: float) -> np.ndarray:
    """Indices i with x[i] − level and x[i+1] − level of opposite sign (or the first zero)."""
    d = x - level
    return np.flatnonzero((d[:-1] == 0) | (d[:-1] * d[1:] < 0))


def loop_margins(freq: np.ndarray, gain: np.ndarray) -> dict:
    """Gain and phase margins of one loop from its loop gain L(jω) on a frequency grid.

    Gain crossovers (|L| = 1) give phase margins PM = 180° + ∠L (wrapped to (−180°, 180°]); phase
    crossovers (L real and negative) give gain margins GM = −20 log10 |L| [dB].  A crossover with |L| > 1
    (GM < 0) is a *gain-reduction* margin: the loop goes unstable if the gain drops by |GM|, which is what
    an open-loop-unstable plant (the magnet's negative stiffness) has below its crossover; one with |L| < 1
    is a gain-increase margin.  Crossings are linearly interpolated in log frequency.

    Returns
    -------
    dict with ``phase_margins`` and ``gain_margins`` (lists of {frequency_hz, margin}),
    ``phase_margin_deg`` / ``gain_margin_db``: the smallest |margin| of each (NaN if none), and
    ``gain_reduction_margin_db`` / ``gain_increase_margin_db``: the smallest drop / rise of the gain that
    makes the loop unstable [dB, positive] (NaN if there is none)
    """
    freq = np.asarray(freq, dtype=float)
    gain = np.asarray(gain, dtype=complex)
    logf = np.log(freq)
    mag = np.abs(gain)
    pms, gms = [], []
    for i in _crossings(np.log(mag), 0.0):
        t = 0.0 if mag[i] == 1 else (0.0 - math.log(mag[i])) / (math.log(mag[i + 1]) - math.log(mag[i]))
        g = gain[i] + t * (gain[i + 1] - gain[i])
        pm = math.degrees(math.atan2(-g.imag, -g.real))  # ∠L + 180°, wrapped: the angle of L seen from −1
        pms.append({"frequency_hz": float(math.exp(logf[i] + t * (logf[i + 1] - logf[i]))), "margin_deg": pm})
    for i in _crossings(gain.imag, 0.0):
        t = 0.0 if gain.imag[i] == 0 else -gain.imag[i] / (gain.imag[i + 1] - gain.imag[i])
        re = gain.real[i] + t * (gain.real[i + 1] - gain.real[i])
        if re < 0:
            gms.append({"frequency_hz": float(math.exp(logf[i] + t * (logf[i + 1] - logf[i]))),
                        "margin_db": float(-20 * math.log10(-re))})

    def smallest(items, key):
        return min((it[key] for it in items), key=abs) if items else math.nan

    reductions = [-g["margin_db"] for g in gms if g["margin_db"] < 0]
    increases = [g["margin_db"] for g in gms if g["margin_db"] >= 0]
    return {"phase_margins": pms, "gain_margins": gms, "phase_margin_deg": smallest(pms, "margin_deg"),
            "gain_margin_db": smallest(gms, "margin_db"),
            "gain_reduction_margin_db": min(reductions) if reductions else math.nan,
            "gain_increase_margin_db": min(increases) if increases else math.nan}


def unstable_speeds(table: dict) -> list[tuple[float, float]]:
    """The speed ranges [r/min] of a Campbell table where a mode has a negative damping ratio, as
    (first, last) speeds of each run of unstable grid points (empty when every point is stable)."""
    zeta = np.asarray(table["damping_ratio"], dtype=float)
    bad = np.any(np.where(np.isfinite(zeta), zeta < 0, False), axis=1)
    rpm = np.asarray(table["rpm"], dtype=float)
    runs, start = [], None
    for i, flag in enumerate(bad):
        if flag and start is None:
            start = i
        if start is not None and (not flag or i == bad.size - 1):
            end = i if flag else i - 1
            runs.append((float(rpm[start]), float(rpm[end])))
            start = None
    return runs


@dataclass
class StabilityResult:
    """What :func:`stability` computes.  ``to_dataset()``, ``to_dict()``/``to_json()``, ``plot()``, ``save()``.

    Attributes
    ----------
    loop : LinearLoop at the running speed;  running_rpm [r/min]
    responses : xarray.Dataset of :func:`loop_responses`;  peaks : :func:`sensitivity_peaks`
    margins : {loop key: :func:`loop_margins`};  poles : closed-loop poles at the running speed [1/s]
    campbell : :func:`amb_validate.stability.modes.campbell` table;  crossings : 1X/2X crossings
    separation : API separation margins of the running speed from each 1X crossing
    shapes : :func:`amb_validate.stability.modes.mode_shapes` at the running speed
    params : the parameter set analysed, as given (``loop.params`` holds pinned blocks as added mass)
    """

    loop: LinearLoop
    running_rpm: float
    responses: xr.Dataset
    peaks: dict
    margins: dict
    poles: np.ndarray
    campbell: dict
    crossings: list
    separation: list
    shapes: list
    notes: list = field(default_factory=list)
    #: where each model setting came from (:attr:`amb_validate.records.ModelSetup.sources`), for the provenance
    settings: dict = field(default_factory=dict)
    params: Params | None = None

    # --- views ----------------------------------------------------------------------------------------

    @property
    def stability_status(self) -> str:
        """"stable", "marginally stable (undamped modes)" (real parts at round-off, eq. 6) or "UNSTABLE"."""
        worst = float(np.max(self.poles.real))
        if worst < -1e-9 * float(np.max(np.abs(self.poles))):
            return "stable"
        if worst <= 1e-9 * float(np.max(np.abs(self.poles))):
            return "marginally stable (undamped modes)"
        return "UNSTABLE"

    @property
    def iso14839_3(self) -> tuple[bool, str]:
        """(ISO 14839-3 applies to this law, why not): eq. 5 and eq. 6 have no controller to judge."""
        return iso14839_3_applies(self.loop.law)

    @property
    def unstable_speeds(self) -> list[tuple[float, float]]:
        """Speed ranges [r/min] of the Campbell diagram with an unstable mode (:func:`unstable_speeds`)."""
        return unstable_speeds(self.campbell)

    @property
    def open_loop_unstable(self) -> bool:
        """The plant alone (no controller) has a pole in the right half plane: the magnet's negative
        stiffness (the PID laws); its gain margins are then gain-*reduction* margins."""
        return bool(np.any(self.loop.magnet_stiffness > 0))

    def to_dict(self) -> dict:
        limits = sensitivity_limits()
        tab = self.campbell
        applies, why = self.iso14839_3
        return {
            "law": self.loop.law, "blocks": self.loop.blocks, "running_rpm": self.running_rpm,
            "sensing": self.loop.params.options.amb_sensing,
            "operating_current_A": self.loop.operating_current.tolist(),
            "iso14839_3": {"applies": applies, "reason": why or None, "limits": limits.to_dict(), "loops": self.peaks},
            "open_loop_unstable": self.open_loop_unstable,
            "campbell_unstable_rpm": [list(r) for r in self.unstable_speeds],
            "margins": self.margins,
            "poles": [[float(p.real), float(p.imag)] for p in self.poles],
            "stable": self.stability_status == "stable", "stability": self.stability_status,
            "campbell": {"rpm": tab["rpm"].tolist(),
                         "damped_hz": _nan_list(tab["damped_hz"]), "undamped_hz": _nan_list(tab["undamped_hz"]),
                         "damping_ratio": _nan_list(tab["damping_ratio"]),
                         "log_decrement": _nan_list(tab["log_decrement"]),
                         "whirl": tab["whirl"].tolist(), "kind": tab["kind"].tolist()},
            "crossings": self.crossings, "separation_margins": self.separation,
            "modes": [{k: v for k, v in m.items() if k not in ("z", "amplitude")} for m in self.shapes],
            "notes": self.notes, "model_settings": self.settings,
        }

    def to_json(self) -> str:
        """Strict JSON: a value that is not a number (a margin that does not exist) is null."""
        return strict_json(self.to_dict(), indent=2)

    def to_dataset(self) -> xr.Dataset:
        """Sensitivities and transfer functions (complex split into real/imag for netCDF) and the Campbell table."""
        ds = xr.Dataset(coords=self.responses.coords)
        for name in ("sensitivity", "loop_gain", "closed_loop"):
            v = self.responses[name]
            ds[f"{name}_real"] = v.real.assign_attrs(v.attrs)
            ds[f"{name}_imag"] = v.imag.assign_attrs(v.attrs)
        ds["sigma_max"] = self.responses["sigma_max"]
        tab = self.campbell
        ds = ds.assign_coords(rpm=("rpm", tab["rpm"], {"units": "r/min"}), mode=np.arange(tab["damped_hz"].shape[1]))
        ds["damped_hz"] = (("rpm", "mode"), tab["damped_hz"], {"units": "Hz"})
        ds["undamped_hz"] = (("rpm", "mode"), tab["undamped_hz"], {"units": "Hz"})
        ds["damping_ratio"] = (("rpm", "mode"), tab["damping_ratio"], {"units": "1"})
        ds["log_decrement"] = (("rpm", "mode"), tab["log_decrement"], {"units": "1"})
        ds["whirl"] = (("rpm", "mode"), tab["whirl"].astype(str))
        ds.attrs.update(law=self.loop.law, blocks=self.loop.blocks, running_rpm=self.running_rpm,
                        summary=strict_json({k: v for k, v in self.to_dict().items() if k != "campbell"}))
        return ds

    def table(self) -> str:
        """The text table the CLI prints."""
        limits = sensitivity_limits()
        applies, why = self.iso14839_3
        lines = [f"Linear loop: law {self.loop.law}, blocks {self.loop.blocks}, sensing at the "
                 f"{self.loop.params.options.amb_sensing} planes, {self.running_rpm:.6g} r/min; closed loop "
                 f"{self.stability_status}"]
        if applies:
            lines.append(f"ISO 14839-3 peak sensitivity (zones A/B/C/D at "
                         f"{', '.join(f'{b:g}' for b in limits.boundaries)}; {limits.status})")
        else:
            lines.append(f"{why}: the peak of S = 1/(1+L) below is not graded (a time-domain PID law, pid or "
                         "pid_nonlinear, has the controller ISO 14839-3 judges)")
        grm = "GRM dB" if self.open_loop_unstable else "GM- dB"
        lines.append(f"  {'loop':<8} {'|S|max':>8} {'dB':>7} {'at Hz':>9} {'zone':>5} {grm:>8} {'GIM dB':>8} "
                     f"{'PM deg':>8}")
        for key, name in zip(LOOP_KEYS + ("mimo",), LOOPS + ("sigma_max",)):
            pk = self.peaks[key]
            mg = self.margins.get(key, {})
            zone = pk["zone"] if pk["zone"] is not None else "-"
            lines.append(f"  {name:<8} {pk['peak']:8.4g} {pk['peak_db']:7.3g} {pk['frequency_hz']:9.4g} {zone:>5} "
                         f"{mg.get('gain_reduction_margin_db', math.nan):8.3g} "
                         f"{mg.get('gain_increase_margin_db', math.nan):8.3g} {mg.get('phase_margin_deg', math.nan):8.3g}")
        if self.open_loop_unstable:
            lines.append("  GRM: gain-reduction margin, the drop of the loop gain that destabilises the loop (the plant "
                         "is open-loop unstable: the magnet's negative stiffness); GIM: gain-increase margin")
        else:
            lines.append("  GM-: the drop of the loop gain that destabilises the loop; GIM: gain-increase margin")
        if self.crossings:
            lines.append("Campbell crossings (damped natural frequency = order x speed):")
            for c in self.crossings:
                lines.append(f"  {c['order']}X at {c['rpm']:9.6g} r/min ({c['frequency_hz']:.4g} Hz), {c['whirl']} "
                             f"{c['kind']}, zeta {c['damping_ratio']:.3g}, AF {c['amplification_factor']:.3g}"
                             + ("  (UNSTABLE mode)" if c["damping_ratio"] < 0 else ""))
        for s in self.separation:
            lines.append(f"  API separation margin from {s['critical_rpm']:.6g} r/min: {s['margin_percent']:.3g} % "
                         f"(required {s['required_percent']:.3g} %, {'ok' if s['ok'] else 'NOT MET'})")
        if not self.crossings:
            lines.append("Campbell: no 1X/2X crossing in the speed range")
        runs = self.unstable_speeds
        if runs:
            tab = self.campbell
            zeta = np.where(np.isfinite(tab["damping_ratio"]), tab["damping_ratio"], np.inf)
            i, j = np.unravel_index(int(np.argmin(zeta)), zeta.shape)
            spans = ", ".join(f"{a:.6g} r/min" if a == b else f"{a:.6g}-{b:.6g} r/min" for a, b in runs)
            lines.append(f"Campbell: UNSTABLE at {spans} (a mode with negative damping; least damping ratio "
                         f"{zeta[i, j]:.3g} at {tab['rpm'][i]:.6g} r/min)")
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)

    def __repr__(self) -> str:
        worst = max(self.peaks[k]["peak"] for k in LOOP_KEYS)
        zone = f"zone {sensitivity_limits().zone(worst)}" if self.iso14839_3[0] else "no ISO 14839-3 zone"
        return (f"<StabilityResult {self.loop.law}, {self.running_rpm:.6g} r/min, {self.stability_status}: max |S| "
                f"{worst:.4g} ({zone}), {len(self.crossings)} crossings>")

    def _repr_html_(self) -> str:
        import html

        return f"<pre>{html.escape(self.table())}</pre>"

    def plot(self, kind: str = "sensitivity", **kwargs):
        """A figure: ``kind`` = "sensitivity", "bode", "campbell", "damping", "modes" or "nyquist"."""
        from amb_validate.plot import stability as plots

        return plots.plot_stability(self, kind, **kwargs)

    def save(self, out_dir, *, overwrite: bool = True):
        """Write stability.json, stability.txt, stability.nc, the PNG figures and report.html into
        ``out_dir`` (atomic folder: replaced as a whole; :func:`amb_validate.report.pages.save_stability`)."""
        from amb_validate.report.pages import save_stability

        return save_stability(self, out_dir)


def _nan_list(a: np.ndarray) -> list:
    return [[None if not np.isfinite(v) else float(v) for v in row] for row in np.asarray(a, dtype=float)]


def stability(params: Params, *, rpm: float | None = None, rpm_range=None, blocks: str = "none",
              frequency=DEFAULT_FREQUENCIES, orders=(1, 2)) -> StabilityResult:
    """The linear model's stability and sensitivity (module docstring).

    Parameters
    ----------
    params : Params  parameters and options (the force law; ``amb_sensing``)
    rpm : float, optional  running speed [r/min] for the sensitivity, margins and mode shapes; default
        ``params.speed``
    rpm_range : (start, stop, n), optional  speeds of the Campbell diagram [r/min]; default 500 r/min to
        1.5 × the running speed, 120 speeds
    blocks : "none" or "pinned" (added mass)
    frequency : frequencies of the sensitivity [Hz]
    orders : shaft orders whose crossings are reported

    Raises
    ------
    ParameterError  a law without a linearisation (the message names those with one), bad speeds
    """
    from amb_validate.limits import check_size
    from amb_validate.model.params import check_rpm

    # every speed checked like the parameter file's (text.speed range): 1e12 r/min gave |S| inf, zone D,
    # and 1e-300 r/min a LinAlgError
    running = params.speed * RPM_PER_RAD_S if rpm is None else check_rpm(params, rpm, "running speed")
    if rpm_range is None:
        rpm_range = (500.0, 1.5 * running, 120)
    else:
        if len(rpm_range) != 3:
            raise ParameterError(f"speed range must be (start, stop, n), got {rpm_range!r}")
        check_rpm(params, rpm_range[0], "speed range start")
        check_rpm(params, rpm_range[1], "speed range stop")
        check_size("campbell_speeds", rpm_range[2], f"speed range of {rpm_range[2]!r} speeds")  # no hang at 1e8
    lo, hi, n = float(rpm_range[0]), float(rpm_range[1]), int(rpm_range[2])
    if not (0 < lo < hi and n >= 2 and math.isfinite(hi)):
        raise ParameterError(f"speed range must be 0 < start < stop with n >= 2, got {rpm_range!r}")
    loop = linear_loop(params, running / RPM_PER_RAD_S, blocks=blocks)
    frequency, controller_notes = _controller_frequencies(loop, np.asarray(frequency, dtype=float))
    responses = loop_responses(loop, frequency)
    peaks = sensitivity_peaks(loop, frequency)
    margins = {key: loop_margins(frequency, responses["loop_gain"].values[:, j]) for j, key in enumerate(LOOP_KEYS)}
    table = campbell(params, np.linspace(lo, hi, n), blocks=blocks)
    crossings = order_crossings(params, table, orders, blocks=blocks)
    separation = [separation_margin(running, c["rpm"], c["amplification_factor"]) for c in crossings if c["order"] == 1]
    notes = ["rigid rotor, linearised bearings (docs/stability.md); blocks "
             + ("pinned: added mass" if blocks == "pinned" else "not modelled")]
    notes += controller_notes
    if loop.law in ("stiffness_damping", "dynamic_stiffness"):
        notes.append(f"{loop.law}: K, C evaluated at the running speed and lumped at the sensing plane "
                     "(the magnet's negative stiffness is inside K); a time-domain PID law describes the loop's "
                     "frequency dependence (pid, pid_nonlinear)")
    return StabilityResult(loop=loop, running_rpm=running, responses=responses, peaks=peaks, margins=margins,
                           poles=loop.poles(), campbell=table, crossings=crossings, separation=separation,
                           shapes=mode_shapes(params, running, blocks=blocks), notes=notes)


def _controller_frequencies(loop: LinearLoop, frequency: np.ndarray) -> tuple[np.ndarray, list]:
    """The frequency grid and notes for the loop's controller chain (model/controller.py): a sampled
    controller's loop is discrete, its responses periodic in f_s, so the grid stops below Nyquist."""
    if loop.chain.is_ideal:
        return frequency, []
    notes = [f"controller: {loop.chain.describe()}"]
    if loop.sampled:
        keep = frequency < 0.5 * loop.chain.sample_rate
        if not np.any(keep):
            raise ParameterError(f"no frequency of the grid lies below the sampled controller's Nyquist frequency "
                                 f"{0.5 * loop.chain.sample_rate:g} Hz")
        if not np.all(keep):
            notes.append(f"sampled controller: the discrete loop at its summing point, frequencies up to the "
                         f"Nyquist frequency {0.5 * loop.chain.sample_rate:g} Hz")
        frequency = frequency[keep]
    elif loop.chain.delay > 0 and loop.law in ("pid", "pid_nonlinear"):
        notes.append("the delay is exact in the frequency responses (e^-jwT); the poles and the Campbell "
                     f"diagram take it as {pade_sections(loop.chain.delay)} (2,2) Pade sections")
    return frequency, notes


def stability_files(params=None, *, model_options: dict | None = None, rig=None, blocks=None, rpm=None,
                    allow_outside_ranges: bool = False, default_options: dict | None = None,
                    **kwargs) -> StabilityResult:
    """:func:`stability` of a parameter file with model options on top: what ``amb-validate stability`` does.

    The model comes from :func:`amb_validate.records.model_setup` (flags > the rig file's ``[model]`` >
    the package): ``params`` (default the rig file's ``[model] params``, else the bundled ``paper.toml``),
    ``blocks`` (True/"pinned": pinned added mass; False/"none"; None: the rig file's, else none), ``rpm``
    the running speed [r/min] (default the rig file's, else the parameter file's); its notes go into
    ``StabilityResult.notes``."""
    from amb_validate.records import model_setup

    if isinstance(blocks, str):
        blocks = {"pinned": True, "none": False}.get(blocks, blocks)
        if isinstance(blocks, str):
            raise ParameterError(f"blocks must be one of none, pinned, got {blocks!r}")
    setup = model_setup(None, rig=rig, params=params, model_options=model_options, blocks=blocks, rpm=rpm,
                        allow_outside_ranges=allow_outside_ranges, default_blocks=False,
                        default_options=default_options, with_speed=True, purpose="stability")
    result = stability(setup.params, rpm=setup.rpm, blocks="pinned" if setup.blocks else "none", **kwargs)
    result.notes = list(setup.notes) + result.notes
    result.settings = setup.sources
    return result


__all__ = ["stability", "stability_files", "StabilityResult", "loop_responses", "sensitivity_peaks", "loop_margins",
           "unstable_speeds", "iso14839_3_applies", "DEFAULT_FREQUENCIES"]
