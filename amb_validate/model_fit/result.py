""":class:`Calibration`: what :func:`amb_validate.model_fit.calibrate` returns — the estimates with their 95 %
intervals, the correlation matrix, the identifiability verdict, the residuals before and after, the model's
curves against the measurement, and the calibrated parameter file.  ``to_dict()``/``to_json()``,
``table()``, ``to_dataset()``, ``plot()``, ``save()``, a short ``__repr__`` and an HTML repr."""

from __future__ import annotations

import html
import json
import math
from dataclasses import dataclass, field

import numpy as np

from amb_validate.model_fit.fit import Z95
from amb_validate.model_fit.parameters import FITTABLE, IDENTIFIABLE_RATIO, UNBALANCE

SCHEMA = "amb_validate.calibration/1"
#: display units of the table (SI in the JSON)
_DISPLAY = {"s": (1e6, "µs"), "kg*m^2": (1e6, "kg mm²"), "m": (1e6, "µm"), "rad": (180 / math.pi, "deg")}


@dataclass
class Calibration:
    """The result of a calibration (module docstring).

    Attributes
    ----------
    observations : the recordings as fitted (:class:`~amb_validate.model_fit.data.Observation`)
    names : what was asked for (``--fit``);  blocks : pinned blocks as added mass (True) or no blocks
    params_before, params_after : the input parameters and the calibrated ones
    outcome : :class:`~amb_validate.model_fit.fit.FitOutcome`
    before, after : per recording, the model's values at its points (the unbalance fitted in both)
    unbalance_before : the unbalance [kg m] the starting model fits best (the "before" curves use it)
    params_source : the input parameter file;  notes : remarks and warnings
    """

    observations: list
    names: list
    blocks: bool
    params_before: object
    params_after: object
    outcome: object
    before: list
    after: list
    unbalance_before: complex
    params_source: str = ""
    notes: list = field(default_factory=list)
    settings: dict = field(default_factory=dict)

    # ---- the numbers -----------------------------------------------------------------------------

    @property
    def estimates(self) -> dict:
        """{name: {value, interval_95, unit, std, start, identifiable, note}} of every name asked for, in
        SI (bandwidths in Hz); value and interval None when the data do not determine it."""
        out = {}
        o = self.outcome
        for name in self.names:
            if name == UNBALANCE:
                out.update(self._unbalance(fitted=True))
                continue
            f = FITTABLE[name]
            # the file's value as the file writes it (a bandwidth option of 0 is the ideal element)
            start = f.reported(o.start[name]) if not (f.time_constant and o.start[name] == 0) else 0.0
            if not o.identifiable[name]:
                out[name] = {"value": None, "interval_95": None, "unit": f.unit, "std": None,
                             "start": _finite(start), "identifiable": False, "note": o.notes.get(name, "")}
                continue
            x, s = o.value[name], o.std[name]
            lo, hi = max(x - Z95 * s, f.lower), x + Z95 * s
            if f.time_constant:  # τ → bandwidth 1/(2π τ): monotone, so the interval maps end to end
                value = f.reported(x)
                std = s / (2 * math.pi * x * x) if x > 0 else math.inf
                interval = [f.reported(hi), f.reported(lo) if lo > 0 else math.inf]
            else:
                value, std, interval = x, s, [lo, hi]
            out[name] = {"value": _finite(value), "interval_95": [_finite(v) for v in interval], "unit": f.unit,
                         "std": _finite(std), "start": _finite(start), "identifiable": True, "note": ""}
        return out

    def _unbalance(self, fitted: bool) -> dict:
        o = self.outcome
        if o.unbalance is None:
            return {}
        u, cov = np.asarray(o.unbalance, float), np.asarray(o.unbalance_cov, float)
        mass = self.params_after.rotor.mass
        mag = float(math.hypot(*u))
        g = u / max(mag, 1e-300)
        mag_std = float(math.sqrt(max(g @ cov @ g, 0.0))) if np.all(np.isfinite(cov)) else math.inf
        gp = np.array([-u[1], u[0]]) / max(mag**2, 1e-300)
        ph_std = float(math.sqrt(max(gp @ cov @ gp, 0.0))) if np.all(np.isfinite(cov)) else math.inf
        ok = mag_std <= IDENTIFIABLE_RATIO * mag
        beta = math.atan2(u[1], u[0]) % (2 * math.pi)
        note = "" if ok else (f"std {mag_std / max(mag, 1e-300):.3g} of its magnitude (identifiable needs <= "
                              f"{IDENTIFIABLE_RATIO:g})")
        what = "fitted" if fitted else "nuisance: fitted with every 1X recording, not written to the file"
        return {
            "unbalance_eccentricity": {"value": mag / mass if ok else None, "unit": "m", "std": mag_std / mass if ok else None,
                                       "interval_95": [max(mag - Z95 * mag_std, 0.0) / mass, (mag + Z95 * mag_std) / mass]
                                       if ok else None, "start": self.params_before.rotor.unbalance_eccentricity,
                                       "identifiable": ok, "note": note or what},
            "unbalance_phase": {"value": beta if ok else None, "unit": "rad", "std": ph_std if ok else None,
                                "interval_95": [beta - Z95 * ph_std, beta + Z95 * ph_std] if ok else None,
                                "start": self.params_before.rotor.unbalance_phase, "identifiable": ok,
                                "note": note or what},
        }

    @property
    def nuisance(self) -> dict:
        """The unbalance when it was not asked for (fitted as a nuisance of the 1X data), else {}."""
        return {} if UNBALANCE in self.names else self._unbalance(fitted=False)

    @property
    def correlation(self) -> dict:
        o = self.outcome
        corr = np.asarray(o.correlation, dtype=float)
        return {"names": list(o.correlation_names),
                "matrix": [[_finite(v) for v in row] for row in corr.tolist()]}

    def residuals(self) -> list:
        """Per recording: RMS of the weighted residuals (model − measured)/σ before and after, and the
        median relative misfit |model − measured|/|measured| before and after."""
        rows = []
        for obs, b, a in zip(self.observations, self.before, self.after):
            v = obs.valid
            wb = obs.whiten(b - obs.value)
            wa = obs.whiten(a - obs.value)
            with np.errstate(divide="ignore", invalid="ignore"):
                rb = np.abs(b - obs.value)[v] / np.abs(obs.value)[v]
                ra = np.abs(a - obs.value)[v] / np.abs(obs.value)[v]
            rows.append({"recording": obs.source, "kind": obs.kind, "points": int(v.sum()),
                         "rms_weighted_before": _finite(np.sqrt(np.mean(wb**2))),
                         "rms_weighted_after": _finite(np.sqrt(np.mean(wa**2))),
                         "median_relative_before": _finite(np.nanmedian(rb)),
                         "median_relative_after": _finite(np.nanmedian(ra))})
        return rows

    def unbalance_uncertainty(self, rpm: float) -> dict:
        """What the calibration's own uncertainty does to an unbalance identified with the calibrated model
        at shaft speed ``rpm`` [r/min] (blocks as calibrated): the relative std of e_r and the std of β [rad].

        An identified unbalance is the measured 1X over the model's response per unit unbalance
        (identify's least-squares baseline: ``ident.baseline``), so e_r ∝ 1/|X_model| and β shifts with
        arg X_model: their uncertainties are those of ln|X_model| and arg X_model under the covariance of
        the fitted parameters (delta method, central differences), on the channel with the largest 1X.
        identify's own interval is conditional on the model: add these in quadrature (issue 24 propagates
        such inputs through ensembles)."""
        from amb_validate.model_fit.forward import unbalance_response
        from amb_validate.model_fit.fit import _Problem

        o = self.outcome
        names = list(o.fitted)
        if not names:
            return {"eccentricity_relative_std": 0.0, "phase_std": 0.0}
        problem = _Problem(self.observations, self.params_before, names, self.blocks)
        x = np.array([o.value[n] for n in names])
        cov = np.array([[o.std[a] * o.std[b] * _corr(o, a, b) for b in names] for a in names])
        w = np.array([rpm * math.pi / 30.0])

        def model(xv):
            return unbalance_response(problem.params_at(xv), w, 1.0, blocks=self.blocks)[0]

        ref = model(x)
        j = int(np.argmax(np.abs(ref)))
        grad = np.empty((2, len(names)))
        for i, n in enumerate(names):
            h = 1e-6 * problem.scales[i]
            xp, xm = x.copy(), x.copy()
            xp[i] += h
            xm[i] = max(xm[i] - h, 0.0) if FITTABLE[n].lower == 0 else xm[i] - h
            lp, lm = np.log(model(xp)[j]), np.log(model(xm)[j])
            d = (lp - lm) / (xp[i] - xm[i])
            grad[:, i] = [d.real, d.imag]
        var = grad @ cov @ grad.T
        return {"eccentricity_relative_std": float(math.sqrt(max(var[0, 0], 0.0))),
                "phase_std": float(math.sqrt(max(var[1, 1], 0.0)))}

    def _propagation(self) -> list:
        """:meth:`unbalance_uncertainty` at the lowest, middle and highest speed of the 1X data."""
        speeds = [o.omega * 30 / math.pi for o in self.observations if o.kind != "sensitivity"]
        if not speeds or not self.outcome.fitted:
            return []
        allv = np.concatenate(speeds)
        out = []
        for rpm in (float(np.min(allv)), float(np.median(allv)), float(np.max(allv))):
            try:
                u = self.unbalance_uncertainty(rpm)
            except Exception:  # noqa: BLE001  (a model that cannot run there: no figure, not a failure)
                continue
            out.append({"rpm": rpm, **{k: _finite(v) for k, v in u.items()}})
        return out

    def parameter_changes(self) -> dict:
        """{name: value [SI; bandwidths in Hz]} of the determined estimates: what the calibrated file holds."""
        out = {}
        for name, e in self.estimates.items():
            if e["value"] is None:
                continue
            if name in FITTABLE or name in ("unbalance_eccentricity", "unbalance_phase"):
                out[name] = float(e["value"])
        return out

    # ---- views -----------------------------------------------------------------------------------

    def to_dict(self) -> dict:
        o = self.outcome
        return {
            "schema": SCHEMA,
            "recordings": [{"path": obs.source, "sha256": obs.sha256, "kind": obs.kind, "points": obs.n_points,
                            "speed_rpm": list(obs.speed_range_rpm), "description": obs.describe(),
                            "settings": obs.settings} for obs in self.observations],
            "fit": list(self.names), "blocks": self.blocks, "law": self.params_before.options.amb_force_law,
            "params": self.params_source,
            "estimates": self.estimates, "nuisance": self.nuisance, "correlation": self.correlation,
            "residual": {"chi2_before": o.chi2_before, "chi2_after": o.chi2_after, "n_residuals": o.n_residuals,
                         "reduced_chi2": o.chi2_reduced, "per_recording": self.residuals()},
            "unbalance_uncertainty": self._propagation(),
            "identifiable_ratio": IDENTIFIABLE_RATIO,
            "information_ratio": {k: _finite(v) for k, v in o.extra.get("information_ratio", {}).items()},
            "solver": {"method": "scipy.optimize.least_squares (trf)", "evaluations": o.nfev, "message": o.message},
            "notes": list(self.notes), "settings": self.settings,
        }

    def to_json(self, indent=1) -> str:
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False, default=_json_default)

    def table(self) -> str:
        """The text the CLI prints."""
        o = self.outcome
        lines = [f"Calibration of {self.params_source or 'the parameters'} ({self.params_before.options.amb_force_law}, "
                 f"{'blocks pinned (added mass)' if self.blocks else 'no blocks'}) to:"]
        lines += [f"  {obs.describe()}" for obs in self.observations]
        lines.append(f"  {'parameter':<22} {'file':>12} {'fitted':>12} {'95 % interval':>27}  unit")
        for name, e in {**self.estimates, **self.nuisance}.items():
            scale, unit = _DISPLAY.get(e["unit"], (1.0, e["unit"]))
            start = _fmt(e["start"], scale)
            if e["value"] is None:
                lines.append(f"  {name:<22} {start:>12} {'--':>12} {'not determined':>27}  {unit}")
                continue
            lo, hi = e["interval_95"]
            lines.append(f"  {name:<22} {start:>12} {_fmt(e['value'], scale):>12} "
                         f"{'[' + _fmt(lo, scale) + ', ' + _fmt(hi, scale) + ']':>27}  {unit}")
        lines.append(f"Residual: chi2 {o.chi2_before:.4g} before, {o.chi2_after:.4g} after ({o.n_residuals} residuals, "
                     f"reduced chi2 {o.chi2_reduced:.3g}{'; intervals scaled by it' if o.chi2_reduced > 1 else ''})")
        for r in self.residuals():
            lines.append(f"  {r['kind']:<11} median |model - measured|/|measured|: "
                         f"{_fmt(r['median_relative_before'], 100)} % before, {_fmt(r['median_relative_after'], 100)} % after")
        corr = self.correlation
        if len(corr["names"]) > 1:
            lines.append("Correlation: " + "; ".join(
                f"{a}/{b} {corr['matrix'][i][j]:+.2f}" for i, a in enumerate(corr["names"])
                for j, b in enumerate(corr["names"]) if j > i and corr["matrix"][i][j] is not None))
        for name, e in self.estimates.items():
            if not e["identifiable"] and e["note"]:
                lines.append(f"Not determined: {name}: {e['note']}")
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)

    def __repr__(self) -> str:
        parts = []
        for name, e in self.estimates.items():
            parts.append(f"{name} {'--' if e['value'] is None else format(e['value'], '.4g')}")
        return f"<Calibration {', '.join(parts)} ({len(self.observations)} recording(s))>"

    def _repr_html_(self) -> str:
        return f"<pre>{html.escape(self.table())}</pre>"

    def to_dataset(self):
        """The measured points, their uncertainty and the model before and after, one variable set per
        recording (``r0_...``, ``r1_...``) on its own point dimension; the summary as JSON in attrs."""
        import xarray as xr

        from amb_validate.model_fit.data import LOOPS

        ds = xr.Dataset(attrs={"schema": SCHEMA, "summary": self.to_json(indent=None)})
        for i, (obs, b, a) in enumerate(zip(self.observations, self.before, self.after)):
            dim = f"r{i}_point"
            ch = f"r{i}_channel"
            coords = {dim: np.arange(obs.value.shape[0]), ch: list(LOOPS)}
            unit = "1" if obs.kind == "sensitivity" else "m"
            part = xr.Dataset({
                f"r{i}_frequency": ((dim,), obs.frequency, {"units": "Hz"}),
                f"r{i}_speed_rpm": ((dim,), obs.omega * 30 / math.pi, {"units": "r/min"}),
                f"r{i}_measured_real": ((dim, ch), obs.value.real, {"units": unit}),
                f"r{i}_measured_imag": ((dim, ch), obs.value.imag, {"units": unit}),
                f"r{i}_sigma": ((dim, ch), np.where(np.isfinite(obs.sigma), obs.sigma, np.nan), {"units": unit}),
                f"r{i}_valid": ((dim, ch), obs.valid),
                f"r{i}_before_real": ((dim, ch), b.real, {"units": unit}),
                f"r{i}_before_imag": ((dim, ch), b.imag, {"units": unit}),
                f"r{i}_after_real": ((dim, ch), a.real, {"units": unit}),
                f"r{i}_after_imag": ((dim, ch), a.imag, {"units": unit}),
            }, coords=coords, attrs={})
            part[f"r{i}_measured_real"].attrs.update(recording=obs.source, kind=obs.kind)
            ds = ds.merge(part)
        return ds

    def plot(self, **kwargs):
        """The model before and after against the measurement (Bode of each 1X recording, |S| of each
        sensitivity): :func:`amb_validate.plot.model_fit.plot_calibration`."""
        from amb_validate.plot.model_fit import plot_calibration

        return plot_calibration(self, **kwargs)

    def params_toml(self) -> str:
        """The calibrated parameter file's text (:mod:`amb_validate.model_fit.params_file`)."""
        from amb_validate.model_fit.params_file import calibrated_text
        from amb_validate.model.params import DEFAULT_PARAMS_FILE

        source = self.params_source or str(DEFAULT_PARAMS_FILE)
        with open(source, encoding="utf-8") as f:
            text = f.read()
        return calibrated_text(text, self.parameter_changes(), self.header(), source=source)

    def header(self) -> list[str]:
        """The calibrated file's header lines: the recordings with their sha256, the fit, every change."""
        from amb_validate import __version__ as version

        o = self.outcome
        lines = [f"Calibrated by amb-validate calibrate (amb_validate {version}): the parameter file",
                 f"  {self.params_source} (sha256 {self.params_before.source_sha256})",
                 "with the fitted values replaced; everything else as it was.  Recordings:"]
        lines += [f"  {obs.source} (sha256 {obs.sha256}): {obs.describe()}" for obs in self.observations]
        lines.append(f"Fit: {', '.join(self.names)}; law {self.params_before.options.amb_force_law}, "
                     f"{'blocks pinned as added mass' if self.blocks else 'no blocks'}; weighted least squares "
                     f"(scipy least_squares), chi2 {o.chi2_before:.4g} -> {o.chi2_after:.4g}, reduced {o.chi2_reduced:.3g}")
        for name, e in self.estimates.items():
            if e["value"] is None:
                lines.append(f"  {name}: not determined by these recordings, kept at {e['start']!r}")
            else:
                lines.append(f"  {name}: {e['start']!r} -> {e['value']!r} [{e['interval_95'][0]!r}, "
                             f"{e['interval_95'][1]!r}] {e['unit']} (95 %)")
        for row in self._propagation():
            lines.append(f"  an unbalance identified with this file at {row['rpm']:.0f} r/min carries +-"
                         f"{100 * Z95 * (row['eccentricity_relative_std'] or 0):.2g} % (95 %) in e_r from this fit "
                         "(add it to identify's interval)")
        lines.append("The comments below are the input's own: where they call a value the paper's, the lines above")
        lines.append("say which values are now calibrated.  Validate the file on a recording not used here")
        lines.append("(docs/calibration.md): a fit reproduces the data it was fitted to by construction.")
        return lines

    def save(self, out_dir, *, protected=()):
        """Write calibration.json, calibration.txt, calibration.nc, calibration.png, report.html and
        params.toml into ``out_dir`` (an atomic folder: replaced as a whole).  Returns {name: path}."""
        from amb_validate.report.model_fit import save_calibration

        return save_calibration(out_dir, self, protected=protected)


def _corr(outcome, a: str, b: str) -> float:
    names = list(outcome.correlation_names)
    v = float(np.asarray(outcome.correlation)[names.index(a), names.index(b)])
    return v if math.isfinite(v) else (1.0 if a == b else 0.0)


def _finite(v):
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def _fmt(v, scale) -> str:
    if v is None:
        return "--"
    return f"{v * scale:.6g}"


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON: {type(o).__name__}")


__all__ = ["Calibration", "SCHEMA"]
