""":class:`Identification`: what :func:`amb_validate.ident.identify` returns."""

from __future__ import annotations

import html
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from amb_validate._json import json_safe
from amb_validate.synthetic import LINE_PREFIX

#: two-sided 95 % normal quantile
Z95 = 1.959963984540054
SCHEMA = "amb_validate.identification/1"


@dataclass
class Estimate:
    """One identified quantity.

    Attributes
    ----------
    name : str;  unit : SI unit string
    value : the estimate (None when not identifiable or undefined)
    std : its standard deviation (for the contact stiffness: of ln K_s) [unit, or - for ln K]
    interval : 95 % interval (low, high) [unit] (None when value is None)
    identifiable : the data carry enough information (see ``Identification`` docs)
    prior_std, posterior_std : of the filter's parameter behind it (u components [kg m], ln K_s [-])
    note : why there is no value, or a caveat
    """

    name: str
    unit: str
    value: float | None
    std: float | None
    interval: tuple | None
    identifiable: bool
    prior_std: float
    posterior_std: float
    note: str = ""
    #: the phase's interval parts [rad] (:func:`amb_validate.metrics.phase.phase_interval`): statistical
    #: half width, keyphasor timing std and systematic bound
    parts: dict | None = None

    def to_dict(self) -> dict:
        return {"name": self.name, "unit": self.unit, "value": self.value, "std": self.std,
                "interval_95": list(self.interval) if self.interval else None, "identifiable": self.identifiable,
                "prior_std": self.prior_std, "posterior_std": self.posterior_std, "note": self.note,
                "interval_parts": self.parts}


@dataclass
class Identification:
    """Result of a Kalman identification of unbalance (and contact stiffness) from one record.

    Attributes
    ----------
    estimates : dict name -> :class:`Estimate`: ``unbalance`` (m_r e_r [kg m]), ``unbalance_eccentricity``
        (e_r [m]), ``unbalance_phase`` (β [rad], from the keyphasor mark in the direction of rotation),
        ``contact_stiffness`` (K_s [N/m^(10/9)], when asked for)
    parameter_names : names of the filter parameters (``unbalance_cos``, ``unbalance_sin``,
        ``log_contact_stiffness``);  parameter_mean (p,), parameter_cov (p, p) : final, physical units
    time : (r,) times of the history rows [s];  history_mean (r, p), history_cov (r, p, p) : the
        parameters after the update at those times (every step, or evenly thinned for long records)
    innovations : (n, m) [m] every step;  innovation_cov : (n, m) their variances [m²];  nis : (n,);
        channels : measured channels;  sample_time : (n,) [s]
    consistency : NIS statistics (:func:`~amb_validate.ident.consistency.nis_statistics`)
    whiteness : autocorrelation test (:func:`~amb_validate.ident.consistency.whiteness`)
    baseline : :class:`~amb_validate.ident.baseline.LeastSquaresUnbalance` or None
    info : filter, model, noise, timing and settings;  warnings : list of messages (also warned)

    Identifiability rule: a parameter is identified when its posterior standard deviation is at most
    half its prior one, i.e. the data carry at least three times the prior's information
    ((σ₀/σ)² − 1 ≥ 3).  Below that, at least a quarter of what the filter "knows" is the assumption it
    started from, and the number would restate the prior: the tool then reports no value.
    """

    estimates: dict
    parameter_names: list
    parameter_mean: np.ndarray
    parameter_cov: np.ndarray
    time: np.ndarray
    history_mean: np.ndarray
    history_cov: np.ndarray
    innovations: np.ndarray
    innovation_cov: np.ndarray
    nis: np.ndarray
    channels: tuple
    consistency: dict
    whiteness: dict
    baseline: object | None
    info: dict
    warnings: list = field(default_factory=list)
    #: (n,) time of every filter step [s] (``innovations`` and ``nis`` are per step; ``time`` holds the rows
    #: of the parameter histories, every step or evenly thinned, see ``identify(history=...)``)
    sample_time: np.ndarray | None = None

    def __post_init__(self):
        if self.sample_time is None:
            self.sample_time = self.time

    # ---- convenience --------------------------------------------------------------------------

    def value(self, name: str):
        """The estimate ``name`` (None if not identifiable)."""
        return self.estimates[name].value

    @property
    def identified(self) -> dict:
        """{name: True/False} for every estimate."""
        return {k: e.identifiable for k, e in self.estimates.items()}

    def parameter_changes(self) -> dict:
        """The identified values as ``Params.replace`` keyword arguments (identified ones only).

        Raises
        ------
        ParameterError  the unbalance phase is undefined (no keyphasor) or the unbalance not identified
        """
        from amb_validate.errors import ParameterError

        e = self.estimates
        if not e["unbalance_eccentricity"].identifiable:
            raise ParameterError(f"{self.info.get('source')}: the unbalance was not identified; nothing to simulate with")
        if e["unbalance_phase"].value is None:
            raise ParameterError(f"{self.info.get('source')}: the unbalance phase is undefined (no keyphasor): "
                                 "a simulation needs it")
        out = {"rotor__unbalance_eccentricity": float(e["unbalance_eccentricity"].value),
               "rotor__unbalance_phase": float(e["unbalance_phase"].value)}
        c = e.get("couple_unbalance")
        if c is not None and c.identifiable and e["couple_phase"].value is not None:
            out["rotor__unbalance_couple"] = float(c.value)
            out["rotor__unbalance_couple_phase"] = float(e["couple_phase"].value)
        k = e.get("contact_stiffness")
        if k is not None and k.identifiable:
            out["blocks__contact_stiffness"] = float(k.value)
        return out

    def unbalance(self):
        """(Unbalance, covariance (4, 4) of (Re S, Im S, Re C, Im C) [kg m, kg m², ...]) of the final estimate: the
        static part, and the couple where it was estimated (else C = 0 with zero variance).  Raises
        ParameterError when the unbalance was not identified or its phase is undefined (nothing to balance)."""
        from amb_validate.errors import ParameterError
        from amb_validate.model.unbalance import Unbalance

        e = self.estimates
        if not e["unbalance"].identifiable:
            raise ParameterError(f"{self.info.get('source')}: the unbalance was not identified")
        if e["unbalance_phase"].value is None:
            raise ParameterError(f"{self.info.get('source')}: the unbalance phase is undefined "
                                 f"({e['unbalance_phase'].note.removeprefix('undefined: ')})")
        cov = np.zeros((4, 4))
        names = list(self.parameter_names)
        idx = [names.index("unbalance_cos"), names.index("unbalance_sin")]
        has_couple = "couple_cos" in names
        if has_couple:
            idx += [names.index("couple_cos"), names.index("couple_sin")]
        v = np.zeros(4)
        v[:len(idx)] = self.parameter_mean[idx]
        cov[:len(idx), :len(idx)] = self.parameter_cov[np.ix_(idx, idx)]
        return Unbalance.from_vector(v), cov

    def couple_distance_to_baseline(self) -> dict | None:
        """Kalman against least squares for the couple: relative magnitude difference, phase difference [rad] and
        |C_KF − C_LS| / |C_KF| (None unless both estimated it)."""
        names = list(self.parameter_names)
        if self.baseline is None or getattr(self.baseline, "couple", None) is None or "couple_cos" not in names:
            return None
        i = names.index("couple_cos")
        c_kf, c_ls = self.parameter_mean[i:i + 2], np.asarray(self.baseline.couple)
        mag_kf, mag_ls = float(np.hypot(*c_kf)), float(np.hypot(*c_ls))
        dphi = math.atan2(c_kf[1], c_kf[0]) - math.atan2(c_ls[1], c_ls[0])
        dphi = (dphi + math.pi) % (2 * math.pi) - math.pi
        return {"magnitude_ratio_minus_1": mag_kf / mag_ls - 1.0 if mag_ls > 0 else float("nan"),
                "phase_difference_rad": dphi if self.info.get("phase_known", True) else float("nan"),
                "vector_distance_relative": float(np.hypot(*(c_kf - c_ls)) / mag_kf) if mag_kf > 0 else float("nan")}

    def distance_to_baseline(self) -> dict | None:
        """How far the Kalman and least-squares unbalances are apart: relative magnitude difference
        (Kalman/LS − 1), phase difference [rad], and |u_KF − u_LS| / |u_KF| (vector distance)."""
        if self.baseline is None:
            return None
        u_kf = self.parameter_mean[:2]
        u_ls = self.baseline.u
        mag_kf, mag_ls = float(np.hypot(*u_kf)), float(np.hypot(*u_ls))
        dphi = math.atan2(u_kf[1], u_kf[0]) - math.atan2(u_ls[1], u_ls[0])
        dphi = (dphi + math.pi) % (2 * math.pi) - math.pi
        return {"magnitude_ratio_minus_1": mag_kf / mag_ls - 1.0 if mag_ls > 0 else float("nan"),
                "phase_difference_rad": dphi if self.info.get("phase_known", True) else float("nan"),
                "vector_distance_relative": float(np.hypot(*(u_kf - u_ls)) / mag_kf) if mag_kf > 0 else float("nan")}

    # ---- text ---------------------------------------------------------------------------------

    def __repr__(self) -> str:
        e = self.estimates
        parts = []
        ecc = e["unbalance_eccentricity"]
        if ecc.value is not None:
            parts.append(f"e_r={ecc.value * 1e6:.4g}±{ecc.std * 1e6:.2g} µm")
        ph = e["unbalance_phase"]
        parts.append(f"β={math.degrees(ph.value):.4g}±{math.degrees(ph.std):.2g}°" if ph.value is not None else "β=undefined")
        if "couple_unbalance" in e:
            cu, cp = e["couple_unbalance"], e["couple_phase"]
            if cu.value is None:
                parts.append("C=not identifiable")
            else:
                parts.append(f"C={cu.value * 1e9:.4g}±{cu.std * 1e9:.2g} g mm²"
                             + (f" at {math.degrees(cp.value):.4g}°" if cp.value is not None else ""))
        if "contact_stiffness" in e:
            k = e["contact_stiffness"]
            parts.append(f"K_s={k.value:.3g}" if k.value is not None else "K_s=not identifiable")
        c = self.consistency
        parts.append(f"NIS={c['mean']:.3g}/{c['expected']:g}")
        return f"<Identification {self.info.get('filter_name', '')}: {', '.join(parts)}>"

    def summary(self, warnings: bool = True) -> str:
        """A few lines of text: estimates ± std and 95 % intervals, the least-squares answer beside the
        Kalman one, consistency and (``warnings``) the warnings and notes (µm, degrees at the display edge;
        the command prints the warnings once, on stderr, and leaves them out here)."""
        info = self.info
        lines = [f"Identification of {info.get('source')}"]
        if info.get("synthetic"):
            lines.append(f"  {LINE_PREFIX}: {info['synthetic']}")
        lines += [f"  window {self.sample_time[0]:.6g}–{self.sample_time[-1]:.6g} s, {self.sample_time.size} samples at "
                 f"{info.get('sample_rate'):g} Hz, {info.get('speed_rpm'):.6g} r/min, channels {', '.join(self.channels)}",
                 f"  model: {info.get('amb_force_law')}, blocks {_blocks_text(info)}; "
                 f"filter: {info.get('filter_name')}; noise {_fmt_um(info.get('noise_m'))} µm RMS ({info.get('noise_source')})"]
        for name in ("unbalance_eccentricity", "unbalance_phase", "couple_unbalance", "couple_phase", "contact_stiffness"):
            if name in self.estimates:
                lines.append("  " + _estimate_line(self.estimates[name]))
        e = self.estimates["unbalance"]
        if e.value is not None:
            lines.append(f"  {'m_r e_r':<20s}{e.value:.5g} kg m ± {e.std:.2g}")
        if self.baseline is not None:
            b = self.baseline
            d = self.distance_to_baseline()
            ph = "undefined"
            if b.phase_known:
                deg = math.degrees(b.phase)
                shift = 360.0 if round(deg, 2) >= 360.0 else 0.0
                ph = f"{deg - shift:.2f}° ± {math.degrees(b.phase_std):.2g}"
                if b.phase_parts:
                    q = b.phase_parts
                    ph += f" (95 %: {math.degrees(q['low']) - shift:.2f} – {math.degrees(q['high']) - shift:.2f}°)"
            lines.append(f"  least squares (1X, {b.method} influence coefficients): e_r {b.eccentricity * 1e6:.5g} µm "
                         f"± {b.magnitude_std / b.mass * 1e6:.2g}, β {ph}")
            dp = f", phase {math.degrees(d['phase_difference_rad']):+.3g}°" if b.phase_known else ""
            if info.get("fallback"):  # the estimates above are this least-squares answer
                lines.append("  the estimates above ARE the least-squares 1X answer: the Kalman filter diverged "
                             "(its reason in the notes)")
            else:
                lines.append(f"  Kalman vs least squares: magnitude {100 * d['magnitude_ratio_minus_1']:+.3g} %{dp}, "
                             f"vector distance {100 * d['vector_distance_relative']:.3g} % of |u|")
                lines += _couple_baseline_lines(self)
        c, w = self.consistency, self.whiteness
        from amb_validate.ident.consistency import format_nis

        nis_mean, nis_band = format_nis(c)
        floor = (f", the noise floor's own scatter included ({c['noise_floor_dof']:.0f} degrees of freedom)"
                 if c.get("noise_floor_dof") else "")
        lines.append(f"  consistency: mean NIS {nis_mean} over the second half (expected {c['expected']:g}, 95 % band "
                     f"{nis_band}{floor}: {'inside' if c['inside'] else 'OUTSIDE'}); "
                     f"whiteness: Ljung–Box p = {w['p_value']:.3g} ({'white' if w['white'] else 'NOT white'})")
        t = info.get("timing", {})
        if t:
            lines.append(f"  {t.get('steps')} filter steps, {t.get('propagations')} sigma-point propagations in "
                         f"{t.get('wall_time'):.3g} s")
        for msg in info.get("notes") or []:
            lines.append(f"  note: {msg}")
        if warnings:
            for msg in self.warnings:
                lines.append(f"  warning: {msg}")
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        rows = []
        for e in self.estimates.values():
            val, std, ci = _display(e)
            rows.append(f"<tr><td>{html.escape(e.name)}</td><td>{val}</td><td>{std}</td><td>{ci}</td>"
                        f"<td>{'yes' if e.identifiable else 'no'}</td><td>{html.escape(e.note)}</td></tr>")
        c = self.consistency
        warn = "".join(f"<li>{html.escape(w)}</li>" for w in self.warnings)
        return (f"<div><b>Identification</b> of {html.escape(str(self.info.get('source')))} "
                f"({html.escape(str(self.info.get('filter_name')))})"
                "<table><tr><th>quantity</th><th>estimate</th><th>std</th><th>95 % interval</th><th>identified</th>"
                f"<th>note</th></tr>{''.join(rows)}</table>"
                f"<p>mean NIS {c['mean']:.3g} (expected {c['expected']:g}, band {c['band'][0]:.3g}–{c['band'][1]:.3g}); "
                f"Ljung–Box p = {self.whiteness['p_value']:.3g}</p>"
                + (f"<ul>{warn}</ul>" if warn else "") + "</div>")

    def estimate_rows(self) -> list[dict]:
        """The estimates as the summary shows them: ``name``, ``value``, ``std``, ``interval`` (text with
        units: µm, degrees), ``identified``, ``note`` (the HTML report's table)."""
        rows = []
        for e in self.estimates.values():
            value, std, interval = _display(e)
            rows.append({"name": e.name, "value": value, "std": std, "interval": interval,
                         "identified": bool(e.identifiable), "note": e.note})
        return rows

    # ---- data ---------------------------------------------------------------------------------

    def parameter_history(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(mean, std) over time of a derived quantity: ``unbalance_eccentricity`` [m], ``unbalance_phase``
        [rad, unwrapped], ``unbalance`` [kg m], or a filter parameter name."""
        m, c = self.history_mean, self.history_cov
        mass = self.info["rotor_mass"]
        if name in self.parameter_names:
            i = self.parameter_names.index(name)
            return m[:, i], np.sqrt(np.maximum(c[:, i, i], 0.0))
        u, cu = m[:, :2], c[:, :2, :2]
        r = np.hypot(u[:, 0], u[:, 1])
        r_safe = np.maximum(r, 1e-150)
        if name in ("unbalance", "unbalance_eccentricity"):
            g = u / r_safe[:, None]
            std = np.sqrt(np.maximum(np.einsum("ni,nij,nj->n", g, cu, g), 0.0))
            return (r, std) if name == "unbalance" else (r / mass, std / mass)
        if name == "unbalance_phase":
            g = np.column_stack([-u[:, 1], u[:, 0]]) / (r_safe**2)[:, None]
            std = np.sqrt(np.maximum(np.einsum("ni,nij,nj->n", g, cu, g), 0.0))
            from amb_validate.metrics.phase import near_branch

            # unwrapped along time, on the branch of the final estimate (which is in [0, 2π))
            ph = np.unwrap(np.arctan2(u[:, 1], u[:, 0]))
            final = self.estimates["unbalance_phase"].value
            ref = final if final is not None else float(np.mod(ph[-1], 2 * math.pi))
            return ph + (near_branch(ph[-1], ref) - ph[-1]), std
        if name == "contact_stiffness":
            i = self.parameter_names.index("log_contact_stiffness")
            return np.exp(m[:, i]), np.sqrt(np.maximum(c[:, i, i], 0.0))
        raise KeyError(name)

    def to_dict(self) -> dict:
        """Everything but the time histories, JSON-ready (NaN as None)."""
        w = dict(self.whiteness)
        w.pop("autocorrelation", None)
        return json_safe({
            "schema": SCHEMA,
            "synthetic": self.info.get("synthetic"),
            "estimates": {k: e.to_dict() for k, e in self.estimates.items()},
            "parameters": {"names": list(self.parameter_names), "mean": self.parameter_mean.tolist(),
                           "covariance": self.parameter_cov.tolist()},
            "least_squares": self.baseline.to_dict() if self.baseline is not None else None,
            "kalman_vs_least_squares": self.distance_to_baseline(),
            **({"kalman_vs_least_squares_couple": self.couple_distance_to_baseline()}
               if "couple_cos" in self.parameter_names else {}),
            "consistency": self.consistency,
            "whiteness": w,
            "info": self.info,
            "warnings": list(self.warnings),
        })

    def to_json(self, indent=1) -> str:
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    def to_dataset(self):
        """Time histories (estimates ± std, innovations, NIS) as an xarray Dataset; the final estimates,
        consistency and settings as JSON attrs."""
        import xarray as xr

        data = {}
        names = ["unbalance_eccentricity", "unbalance_phase"] + list(self.parameter_names)
        units = {"unbalance_eccentricity": "m", "unbalance_phase": "rad", "unbalance_cos": "kg m",
                 "unbalance_sin": "kg m", "couple_cos": "kg m^2", "couple_sin": "kg m^2",
                 "log_contact_stiffness": "ln(N/m^(10/9))"}
        for name in names:
            mean, std = self.parameter_history(name)
            data[name] = ("time", mean, {"units": units[name], "long_name": f"{name} after each update"})
            data[f"{name}_std"] = ("time", std, {"units": units[name]})
        data["innovation"] = (("sample_time", "channel"), self.innovations, {"units": "m"})
        data["innovation_std"] = (("sample_time", "channel"), np.sqrt(np.maximum(self.innovation_cov, 0.0)),
                                  {"units": "m", "long_name": "sqrt of the innovation covariance diagonal"})
        data["nis"] = ("sample_time", self.nis, {"long_name": "normalised innovation squared",
                                                 "expected": len(self.channels)})
        if "autocorrelation" in self.whiteness:
            data["innovation_autocorrelation"] = (("lag", "channel"), self.whiteness["autocorrelation"])
        ds = xr.Dataset(data, coords={"time": ("time", self.time, {"units": "s"}),
                                      "sample_time": ("sample_time", self.sample_time, {"units": "s"}),
                                      "channel": list(self.channels),
                                      "lag": np.arange(1, self.whiteness.get("max_lag", 0) + 1)})
        doc = self.to_dict()
        ds.attrs.update({"kind": "identification", "schema": SCHEMA, "source_file": str(self.info.get("source")),
                         "estimates": json.dumps(doc["estimates"]), "least_squares": json.dumps(doc["least_squares"]),
                         "consistency": json.dumps(doc["consistency"]), "whiteness": json.dumps(doc["whiteness"]),
                         "info": json.dumps(doc["info"]), "warnings": json.dumps(doc["warnings"])})
        return ds

    def save(self, path) -> Path:
        """Write :meth:`to_dataset` as netCDF, atomically (temporary file in the target folder, then rename)."""
        from amb_validate._atomic import write_netcdf_atomic

        return write_netcdf_atomic(self.to_dataset(), path)

    def export(self, directory, *, protected=(), provenance: dict | None = None) -> dict:
        """Write ``identification.json``, ``identification.nc``, ``identification.png`` and the
        self-contained ``report.html`` (:func:`amb_validate.report.pages.identification_html`) into
        ``directory`` (created if missing), each atomically; returns {name: path}.  ``provenance``
        defaults to one collected here (the recording, the parameter file, the filter's settings)."""
        from amb_validate._atomic import atomic_output, write_netcdf_atomic
        from amb_validate.errors import InputError

        out = Path(directory)
        if out.exists() and not out.is_dir():
            raise InputError(f"{out}: exists and is not a directory")
        out.mkdir(parents=True, exist_ok=True)
        written = {}
        with atomic_output(out / "identification.json", protected=protected) as tmp:
            tmp.write_text(self.to_json() + "\n", encoding="utf-8")
        written["json"] = out / "identification.json"
        written["nc"] = write_netcdf_atomic(self.to_dataset(), out / "identification.nc", protected=protected)
        from amb_validate.plot import figure_png
        from amb_validate.report.pages import HTML_FILE, identification_html

        png = figure_png(self.plot(), dpi=110)
        with atomic_output(out / "identification.png", protected=protected) as tmp:
            tmp.write_bytes(png)
        written["png"] = out / "identification.png"
        if provenance is None:
            from amb_validate.report.provenance import collect

            source = str(self.info.get("source") or "")
            provenance = collect({"measured": None if source.startswith("<") else source},
                                 params=self.info.get("params_file"), options=self.info.get("settings"))
        with atomic_output(out / HTML_FILE, protected=protected) as tmp:
            tmp.write_text(identification_html(self, {"identification": png}, provenance), encoding="utf-8")
        written["html"] = out / HTML_FILE
        return written

    def plot(self, **kwargs):
        """Estimates ± 95 % interval over time (with the least-squares answer), innovations and NIS;
        see :func:`amb_validate.plot.ident.plot_identification`."""
        from amb_validate.plot.ident import plot_identification

        return plot_identification(self, **kwargs)


def _couple_baseline_lines(ident) -> list[str]:
    """The least-squares couple and its distance from the Kalman one (empty without a couple)."""
    b = ident.baseline
    d = ident.couple_distance_to_baseline()
    if b is None or getattr(b, "couple", None) is None or d is None:
        return []
    ph = f"{math.degrees(b.couple_phase):.2f}° ± {math.degrees(b.couple_phase_std):.2g}" if b.phase_known else "undefined"
    dp = f", phase {math.degrees(d['phase_difference_rad']):+.3g}°" if b.phase_known else ""
    return [f"  least squares couple: C {b.couple_magnitude * 1e9:.5g} g mm² ± {b.couple_magnitude_std * 1e9:.2g}, γ {ph}",
            f"  Kalman vs least squares (couple): magnitude {100 * d['magnitude_ratio_minus_1']:+.3g} %{dp}, "
            f"vector distance {100 * d['vector_distance_relative']:.3g} % of |C|"]


def _blocks_text(info) -> str:
    if info.get("blocks"):
        return "yes (their states in the filter)"
    if info.get("blocks_in_record"):
        return "yes, pinned: added mass"
    return "no"


def _fmt_um(values) -> str:
    if values is None:
        return "?"
    v = np.atleast_1d(np.asarray(values, dtype=float)) * 1e6
    return f"{v[0]:.3g}" if np.allclose(v, v[0], rtol=0.05) else "/".join(f"{x:.3g}" for x in v)


def _display(e: Estimate):
    if e.value is None:
        return "—", "—", "—"
    if e.name == "unbalance_eccentricity":
        return f"{e.value * 1e6:.5g} µm", f"{e.std * 1e6:.2g} µm", f"{e.interval[0] * 1e6:.5g} – {e.interval[1] * 1e6:.5g} µm"
    if e.name == "unbalance_phase":
        deg = math.degrees(e.value)
        shift = 360.0 if round(deg, 2) >= 360.0 else 0.0  # 359.998° reads 0.00°, not 360.00° (range [0, 360))
        return (f"{deg - shift:.2f}°", f"{math.degrees(e.std):.2g}°",
                f"{math.degrees(e.interval[0]) - shift:.2f} – {math.degrees(e.interval[1]) - shift:.2f}°")
    if e.name == "contact_stiffness":
        return f"{e.value:.3g} {e.unit}", f"{e.std:.2g} (ln)", f"{e.interval[0]:.3g} – {e.interval[1]:.3g}"
    if e.name == "couple_unbalance":  # g mm² at the display edge
        return (f"{e.value * 1e9:.5g} g mm²", f"{e.std * 1e9:.2g} g mm²",
                f"{e.interval[0] * 1e9:.5g} – {e.interval[1] * 1e9:.5g} g mm²")
    if e.name == "couple_phase":
        deg = math.degrees(e.value)
        shift = 360.0 if round(deg, 2) >= 360.0 else 0.0
        return (f"{deg - shift:.2f}°", f"{math.degrees(e.std):.2g}°",
                f"{math.degrees(e.interval[0]) - shift:.2f} – {math.degrees(e.interval[1]) - shift:.2f}°")
    return f"{e.value:.5g} {e.unit}", f"{e.std:.2g}", f"{e.interval[0]:.5g} – {e.interval[1]:.5g}"


def _estimate_line(e: Estimate) -> str:
    label = {"unbalance_eccentricity": "unbalance e_r", "unbalance_phase": "unbalance phase β",
             "couple_unbalance": "couple unbalance C", "couple_phase": "couple phase γ",
             "contact_stiffness": "contact stiffness"}.get(e.name, e.name)
    if e.value is None:
        return f"{label:<20s}{'not identifiable' if not e.identifiable else 'undefined'}: {e.note}"
    val, std, ci = _display(e)
    return f"{label:<20s}{val} ± {std}  (95 %: {ci})" + (f"  [{e.note}]" if e.note else "")

