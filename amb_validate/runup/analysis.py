""":func:`runup`: one record's run-up analysis (order tracking, critical speeds, waterfall, ISO 14839-2 over the run) and its result object :class:`RunupResult`.
"""

from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr

from amb_validate._atomic import write_netcdf_atomic
from amb_validate.errors import InputError
from amb_validate.metrics._orders import amplitude_phase
from amb_validate.runup.cascade import full_spectrum_cascade, waterfall
from amb_validate.runup.critical import HALF_POWER, MIN_PROMINENCE, low_speed_lag, read_critical_speeds
from amb_validate.runup.tracking import _direction, order_track, slow_roll_compensate, _vectors
from amb_validate.compare import _json_safe  # the one NaN -> null JSON helper
from amb_validate.synthetic import synthetic_line


SCHEMA = "amb_validate.runup/1"


def runup(ds, *, orders=(1, 2), window=None, slow_roll_rpm: float | None = None, slow_roll_revolutions: int = 3,
          revolutions_per_point: int = 1, waterfall_lines: int = 60, nperseg: int | None = None,
          max_order: float = 5.0, unbalance_angle_deg: float | None = None, in_phase_lags: dict | None = None,
          clearance: float | None = None, backup_clearance: float | None = None,
          backup_clearance_source: str = "") -> "RunupResult":
    """Analyse a run-up or coast-down record (module docstring): the one entry point.

    Parameters
    ----------
    ds : xarray.Dataset  common data model with ``rotor_angle`` (measured, via the keyphasor, or simulated)
    orders : tracked orders (1 must be among them for the critical speeds)
    window : (t0, t1) [s], optional
    slow_roll_rpm : float, optional  slow-roll speed [r/min] whose vectors are subtracted (runout)
    slow_roll_revolutions : points averaged for the slow-roll vector
    revolutions_per_point : whole revolutions per tracked point
    waterfall_lines, nperseg, max_order : the waterfall (``waterfall_lines = 0``: none)
    unbalance_angle_deg : float, optional  unbalance angle β from the keyphasor mark in the direction of
        rotation [deg], if known: the phase-only reading then uses the exact in-phase lags (−β for x,
        90° − β for y) instead of the lag at the lowest speed
    in_phase_lags : dict, optional  without ``unbalance_angle_deg``: the in-phase lag [deg] per probe
        (``{"left.x": deg, ...}``, e.g. another result's :attr:`RunupResult.in_phase_lags`) the phase-only
        reading assumes, so that two records are read against one reference; default this record's
        :func:`low_speed_lag`
    clearance, backup_clearance : air gap x0 and touchdown clearance [m] drawn on the centreline plot;
        the touchdown clearance is also ISO 14839-2's C_min (``info["iso14839_2"]``, over the whole
        window: :func:`amb_validate.stability.zones.clearance_evaluation`), named by ``backup_clearance_source``

    Returns
    -------
    RunupResult
    """
    track = order_track(ds, orders=orders, window=window, revolutions_per_point=revolutions_per_point)
    if slow_roll_rpm is not None:
        track = slow_roll_compensate(track, slow_roll_rpm, revolutions=slow_roll_revolutions)
    wf = waterfall(ds, n_lines=waterfall_lines, nperseg=nperseg, max_order=max_order, window=window) \
        if waterfall_lines else None
    full = full_spectrum_cascade(ds, n_lines=waterfall_lines, nperseg=nperseg, max_order=max_order, window=window) \
        if waterfall_lines and isinstance(ds, xr.Dataset) else None
    critical, references = [], {}
    if 1.0 in track["order"].values:
        prefix = "compensated_" if slow_roll_rpm is not None else ""
        vec = _vectors(track, prefix).sel(order=1.0)
        for p in track["plane"].values:
            for a in track["axis"].values:
                probe = f"{p}.{a}"
                curve = vec.sel(plane=p, axis=a).values
                ref = assumed = None
                if unbalance_angle_deg is not None:
                    ref = -float(unbalance_angle_deg) + (90.0 if str(a) == "y" else 0.0)
                    references[probe] = {"lag_deg": ref, "speed_rpm": None, "source": "unbalance angle"}
                elif in_phase_lags is not None and probe in in_phase_lags:
                    assumed = float(in_phase_lags[probe])
                    references[probe] = {"lag_deg": assumed, "speed_rpm": None, "source": "given"}
                else:
                    at, lag0 = low_speed_lag(track["speed_rpm"].values, curve)
                    references[probe] = {"lag_deg": lag0, "speed_rpm": at, "source": "lowest usable speed"}
                for rec in read_critical_speeds(track["speed_rpm"].values, curve, phase_reference_deg=ref,
                                                assumed_in_phase_lag_deg=assumed):
                    critical.append({"plane": str(p), "axis": str(a), **rec})
    attrs = getattr(ds, "attrs", {}) or {}
    speed = track["speed_rpm"].values
    options = {
        "orders": [float(o) for o in track["order"].values],
        "window_s": None if window is None else [float(v) for v in window],
        "revolutions_per_point": int(revolutions_per_point),
        "slow_roll_rpm": None if slow_roll_rpm is None else float(slow_roll_rpm),
        "slow_roll_revolutions": int(slow_roll_revolutions),
        "unbalance_angle_deg": None if unbalance_angle_deg is None else float(unbalance_angle_deg),
        "waterfall_lines": int(waterfall_lines),
        "nperseg": None if wf is None else int(wf.attrs["nperseg"]),
        "max_order": float(max_order),
        "half_power": HALF_POWER,
        "min_prominence": MIN_PROMINENCE,
    }
    info = {
        "source_file": str(attrs.get("source_file", "")),
        "kind": str(attrs.get("kind", "")),
        "synthetic": str(attrs.get("synthetic", "")),
        "direction": _direction(speed),
        "speed_start_rpm": float(speed[0]),
        "speed_end_rpm": float(speed[-1]),
        "speed_min_rpm": float(speed.min()),
        "speed_max_rpm": float(speed.max()),
        "n_points": int(speed.size),
        "duration_s": float(track["start_time"].values[-1] + track["duration"].values[-1] - track["start_time"].values[0]),
        "clearance_m": clearance,
        "backup_clearance_m": backup_clearance,
        "in_phase_lags": references,
    }
    if backup_clearance is not None and isinstance(ds, xr.Dataset):
        from amb_validate.stability.zones import clearance_evaluation

        sub = ds if window is None else ds.sel(time=slice(*window))
        info["iso14839_2"] = clearance_evaluation(sub, backup_clearance, source=backup_clearance_source)
    return RunupResult(track=track, waterfall=wf, critical_speeds=critical, options=options, info=info,
                       full_cascade=full)


@dataclass
class RunupResult:
    """Result of :func:`runup`.

    Attributes
    ----------
    track : xarray.Dataset  the order track (:func:`order_track`, plus ``compensated_*`` with a slow roll)
    waterfall : xarray.DataArray or None  (line, frequency, plane, axis) [m]
    critical_speeds : list of dict  per probe (:func:`read_critical_speeds` plus ``plane``, ``axis``)
    options : dict  how it was computed;  info : dict  the record (source, kind, direction, speed range,
        clearances)
    provenance : dict  filled by the CLI (files, versions, command line)
    full_cascade : xarray.DataArray or None  (line, frequency, plane) full spectra of the waterfall's
        segments (:func:`full_spectrum_cascade`)
    """

    track: xr.Dataset
    waterfall: xr.DataArray | None
    critical_speeds: list
    options: dict
    info: dict
    provenance: dict = field(default_factory=dict)
    full_cascade: xr.DataArray | None = None

    # -- views -----------------------------------------------------------------------------------

    @property
    def in_phase_lags(self) -> dict:
        """The in-phase lag [deg] per probe (``{"left.x": deg}``) the phase reading took (``info["in_phase_lags"]``
        says from where): pass it to :func:`runup` to read another record against the same reference."""
        return {k: v["lag_deg"] for k, v in self.info.get("in_phase_lags", {}).items()}

    @property
    def compensated(self) -> bool:
        return "compensated_amplitude" in self.track

    def vectors(self, order: float = 1.0, *, compensated: bool | None = None) -> xr.DataArray:
        """Complex order vectors X = A e^{−jθ} (point, plane, axis) [m] (compensated when a slow roll was given)."""
        use = self.compensated if compensated is None else compensated
        return _vectors(self.track, "compensated_" if use else "").sel(order=float(order))

    def summary(self, plane: str | None = None, axis: str | None = None) -> list[dict]:
        """The critical speeds of one probe (or all)."""
        return [c for c in self.critical_speeds
                if (plane is None or c["plane"] == plane) and (axis is None or c["axis"] == axis)]

    # -- serialisation ----------------------------------------------------------------------------

    def to_dict(self) -> dict:
        """Everything but the arrays of the track and waterfall (JSON-ready); the tracked 1X curve per
        probe is included as ``curves`` (speed [r/min], amplitude [m], phase [rad])."""
        curves = {}
        vec = self.vectors(1.0) if 1.0 in self.track["order"].values else None
        if vec is not None:
            for p in self.track["plane"].values:
                curves[str(p)] = {}
                for a in self.track["axis"].values:
                    amp, ph = amplitude_phase(vec.sel(plane=p, axis=a).values)
                    curves[str(p)][str(a)] = {"amplitude_m": amp.tolist(), "phase_rad": ph.tolist()}
        return copy.deepcopy({
            "schema": SCHEMA,
            "info": self.info,
            "options": self.options,
            "critical_speeds": self.critical_speeds,
            "speed_rpm": self.track["speed_rpm"].values.tolist(),
            "time_s": self.track["time"].values.tolist(),
            "curves_1x": curves,
            "provenance": self.provenance,
        })

    def to_json(self, indent=1) -> str:
        """Strict JSON of :meth:`to_dict` (NaN as null)."""
        return json.dumps(_json_safe(self.to_dict()), indent=indent, allow_nan=False)

    def to_dataset(self) -> xr.Dataset:
        """Track and waterfall in one netCDF-safe Dataset (waterfall as ``waterfall(line, frequency,
        plane, axis)``); critical speeds, options, info and provenance as JSON attrs."""
        ds = self.track.copy()
        if self.waterfall is not None:
            wf = self.waterfall.rename(speed_rpm="line_speed_rpm", time="line_time")
            ds["waterfall"] = wf
        ds["order"].attrs["long_name"] = "shaft order"
        for key in ("critical_speeds", "options", "info", "provenance"):
            ds.attrs[key] = json.dumps(_json_safe(getattr(self, key)))
        ds.attrs["schema"] = SCHEMA
        return ds

    def save(self, path) -> Path:
        """Write :meth:`to_dataset` as netCDF atomically (temporary file, then rename)."""
        return write_netcdf_atomic(self.to_dataset(), path)

    # -- display ----------------------------------------------------------------------------------

    def table(self) -> str:
        """Text table of the critical speeds per probe (r/min, µm, deg)."""
        i = self.info
        lines = [f"{i['direction']}: {i['speed_start_rpm']:.0f} -> {i['speed_end_rpm']:.0f} r/min, "
                 f"{i['n_points']} points over {i['duration_s']:.3g} s"
                 + (f"; slow roll {self.options['slow_roll_rpm']:g} r/min subtracted (points at "
                    f"{self.track.attrs['slow_roll_speed_used_rpm']:.0f} r/min)" if self.compensated else "")]
        if synthetic_line(i):
            lines.append(synthetic_line(i))
        head = f"{'probe':<8} {'method':<10} {'Nc peak':>8} {'1X pk µm':>8} {'N1':>7} {'N2':>7} {'AF':>6} {'Nc phase':>8} {'dphase':>7}"
        lines += [head, "-" * len(head)]

        def f(v, fmt):
            return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)

        for c in self.critical_speeds:
            lines.append(f"{c['plane'] + ' ' + c['axis']:<8} {c['method']:<10} {f(c['speed_peak_rpm'], '8.0f'):>8} "
                         f"{f(c['amplitude_peak_m'] * 1e6 if math.isfinite(c['amplitude_peak_m']) else math.nan, '8.2f'):>8} "
                         f"{f(c['n1_rpm'], '7.0f'):>7} {f(c['n2_rpm'], '7.0f'):>7} {f(c['amplification_factor'], '6.2f'):>6} "
                         f"{f(c['speed_phase_rpm'], '8.0f'):>8} {f(c['phase_change_deg'], '7.1f'):>7}")
        notes = sorted({c["note"] for c in self.critical_speeds if c["note"]})
        lines += [f"note: {n}" for n in notes]
        lines += self._reference_lines()
        iso = self.info.get("iso14839_2")
        if iso:
            lines.append(f"ISO 14839-2 over the run (C_min {iso['c_min_m'] * 1e6:.4g} µm, {iso['c_min_source']}; zones at "
                         f"{', '.join(f'{b:g}' for b in iso['limits']['boundaries'])} C_min, {iso['limits']['status']}):")
            for plane, v in iso["planes"].items():
                lines.append(f"  {plane}: D_max {v['d_max_m'] * 1e6:.2f} µm = {v['d_max_fraction']:.3f} C_min, zone "
                             f"{v['zone']} (about the mean: {v['s_max_fraction']:.3f} C_min, zone {v['zone_about_mean']})")
        return "\n".join(lines)

    def _reference_lines(self) -> list:
        """One line: the in-phase lags the phase-only readings are 90° past, and where they come from."""
        used = {f"{c['plane']}.{c['axis']}" for c in self.critical_speeds
                if c["method"] == "phase only" and math.isfinite(c["speed_phase_rpm"])}
        refs = {k: v for k, v in self.info.get("in_phase_lags", {}).items() if k in used}
        if not refs:
            return []
        sources = {v["source"] for v in refs.values()}
        speeds = sorted({round(v["speed_rpm"]) for v in refs.values() if v.get("speed_rpm")})
        why = {"unbalance angle": f"from the unbalance angle {self.options.get('unbalance_angle_deg')} deg",
               "given": "given (the recording's), assumed in phase",
               "lowest usable speed": "the lags at " + "/".join(f"{v:.0f}" for v in speeds)
               + " r/min (lowest speed with a usable 1X), assumed in phase"}
        values = ", ".join(f"{k.replace('.', ' ')} {v['lag_deg']:.1f}" for k, v in refs.items())
        return [f"Nc phase: 90 deg past the in-phase lag [deg] {values}; " + "; ".join(why[s] for s in sorted(sources))]

    def plot(self, kind: str = "bode", *, overlay: "RunupResult | None" = None, **kwargs):
        """A figure: ``kind`` in ``"bode"``, ``"polar"``, ``"waterfall"``, ``"centreline"``
        (:mod:`amb_validate.plot.runup`); ``overlay`` draws a second result (e.g. the simulation) on top."""
        from amb_validate.plot import runup as plots

        makers = {"bode": plots.plot_bode, "polar": plots.plot_polar, "waterfall": plots.plot_waterfall,
                  "centreline": plots.plot_centreline}
        if kind not in makers:
            raise InputError(f"unknown run-up plot {kind!r}; choose from {', '.join(makers)}")
        if kind == "waterfall":
            return makers[kind](self, **kwargs)
        return makers[kind](self, overlay=overlay, **kwargs)

    def figures(self, *, overlay: "RunupResult | None" = None, markers=()) -> dict:
        """All four figures ``{name: Figure}`` (a :class:`amb_validate.plot.Figures`, which Jupyter shows
        one by one; waterfall only when computed); ``markers``: (rpm, label) lines on the Bode plot (e.g.
        the closed-form critical speeds)."""
        from amb_validate.plot import Figures

        out = Figures(bode=self.plot("bode", overlay=overlay, markers=markers))
        out.update({k: self.plot(k, overlay=overlay) for k in ("polar", "centreline")})
        if self.waterfall is not None:
            out["waterfall"] = self.plot("waterfall")
            for p in self.waterfall["plane"].values:  # a waterfall for every probe (left x is "waterfall")
                for a in self.waterfall["axis"].values:
                    if (str(p), str(a)) != ("left", "x"):
                        out[f"waterfall_{p}_{a}"] = self.plot("waterfall", plane=str(p), axis=str(a))
        from amb_validate.plot.views import plot_full_cascade, plot_trends

        if self.full_cascade is not None:
            for p in self.full_cascade["plane"].values:
                out[f"full_cascade_{p}"] = plot_full_cascade(self, plane=str(p))
        out["trends"] = plot_trends(self)
        return out

    def __repr__(self) -> str:
        i = self.info
        af = [c["amplification_factor"] for c in self.critical_speeds if math.isfinite(c["amplification_factor"])]
        nc = [c["speed_peak_rpm"] if math.isfinite(c["speed_peak_rpm"]) else c["speed_phase_rpm"]
              for c in self.critical_speeds]
        nc = [v for v in nc if math.isfinite(v)]
        crit = (f"critical ~{np.median(nc):.0f} r/min" if nc else "no critical speed read")
        crit += f", AF {np.median(af):.2f}" if af else ""
        return (f"<RunupResult {i['direction']} {i['speed_start_rpm']:.0f}->{i['speed_end_rpm']:.0f} r/min, "
                f"{i['n_points']} points, {crit}>")

    def _repr_html_(self) -> str:
        import html

        rows = "".join(
            "<tr>" + "".join(f"<td>{html.escape(str(v))}</td>" for v in (
                f"{c['plane']} {c['axis']}", c["method"], _fmt(c["speed_peak_rpm"], ".0f"),
                _fmt(c["amplitude_peak_m"] * 1e6, ".2f"), _fmt(c["amplification_factor"], ".2f"),
                _fmt(c["speed_phase_rpm"], ".0f"), c["note"])) + "</tr>"
            for c in self.critical_speeds)
        return (f"<div><b>{html.escape(repr(self))}</b><table><tr><th>probe</th><th>method</th><th>N<sub>c</sub> "
                "peak [r/min]</th><th>1X peak [µm]</th><th>AF</th><th>N<sub>c</sub> phase [r/min]</th><th>note</th>"
                f"</tr>{rows}</table></div>")


def _fmt(v, spec):
    return "-" if v is None or not math.isfinite(v) else format(v, spec)
