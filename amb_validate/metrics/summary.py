"""One JSON-serialisable dict of the headline vibration numbers of a record (SI units throughout).

Keys (values are plain Python floats / ints / str / None; ``{plane: {axis: value}}`` nests by the
Dataset's ``plane`` then ``axis`` labels):

``schema``                         "amb_validate.metrics.summary/1"
``window_s``                       [t_first, t_last] of the samples used [s]
``n_samples``, ``sample_rate_hz``  samples in the window, sampling rate [Hz]
``speed_hz``                       mean shaft speed [Hz] (from rotor_angle, else speed_rpm), or None
``phase_reference``                "keyphasor" or "window start (no rotor_angle)"
``n_revolutions``                  whole revolutions in the window (None without speed)
``peak_to_peak_m``                 {plane: {axis: S(p-p)}} [m] over the window
``peak_to_peak_per_revolution_m``  {"mean"|"max"|"min"|"std"|"spread": {plane: {axis: v}}} [m]
``smax_m``                         {plane: S_max} [m], max distance from the mean position (ISO 7919-1)
``s_pp_max_m``                     {plane: 2 * S_max} [m]
``mean_position_m``                {plane: {axis: mean}} [m] (static sag + offsets)
``order_1x``                       {"amplitude_m": {plane: {axis}}, "phase_rad": {plane: {axis}}};
                                   x = A cos(phi - phase), phase > 0 a lag behind the keyphasor
``ellipse_1x``                     {plane: {"semi_major_m", "semi_minor_m", "tilt_rad", "whirl",
                                   "forward_radius_m", "backward_radius_m"}}
``subsynchronous_rms_m``           {plane: {axis: RMS below 1X}} [m] (Welch PSD band, see spectra)
``notes``                          list of str: why an entry is None

Entries that need the shaft speed are None when the Dataset has neither ``rotor_angle`` nor
``speed_rpm``.
"""

from __future__ import annotations

import numpy as np

from amb_validate.errors import InputError
from amb_validate.metrics._common import nested_dict, prepare
from amb_validate.metrics.orbit import ellipse_1x, mean_position
from amb_validate.metrics.ptp import peak_to_peak, peak_to_peak_per_revolution, smax
from amb_validate.metrics.spectra import _subsynchronous

__all__ = ["summary", "SUMMARY_SCHEMA"]

SUMMARY_SCHEMA = "amb_validate.metrics.summary/1"


def summary(ds, window=None, **kw) -> dict:
    """Headline numbers of a record, JSON-serialisable, SI units (keys: see the module docstring).

    Parameters
    ----------
    ds : xarray.Dataset
        Common data model.
    window : (float, float), optional
        Time window ``(t0, t1)`` [s]; default the whole record.
    **kw
        ``rotor_angle`` / ``speed_rpm`` overrides.
    """
    rec = prepare(ds, window, **kw)
    out = {
        "schema": SUMMARY_SCHEMA,
        "window_s": [float(rec.time[0]), float(rec.time[-1])],
        "n_samples": int(rec.n),
        "sample_rate_hz": float(rec.sample_rate),
        "speed_hz": rec.speed_hz,
        "phase_reference": rec.phase_reference,
        "n_revolutions": None,
        "peak_to_peak_m": nested_dict(peak_to_peak(rec)),
        "peak_to_peak_per_revolution_m": None,
        "smax_m": None,
        "s_pp_max_m": None,
        "mean_position_m": nested_dict(mean_position(rec)),
        "order_1x": None,
        "ellipse_1x": None,
        "subsynchronous_rms_m": None,
        "notes": [],
    }
    if "x" in rec.axes and "y" in rec.axes:
        s = smax(rec, diameter=False)
        out["smax_m"] = nested_dict(s["smax"])
        out["s_pp_max_m"] = nested_dict(s["s_pp_max"])
    else:
        out["notes"].append("smax/ellipse need axis labels 'x' and 'y'")
    if rec.speed_hz is None:
        out["notes"].append("no rotor_angle and no speed_rpm: per-revolution, 1X and sub-synchronous entries omitted")
        return out
    _speed_dependent(rec, out)
    return out


def _speed_dependent(rec, out: dict) -> None:
    try:
        per_rev = peak_to_peak_per_revolution(rec)
    except InputError as exc:  # e.g. a window shorter than one revolution
        out["notes"].append(str(exc))
        return
    out["n_revolutions"] = per_rev.attrs["n_revolutions"]
    out["peak_to_peak_per_revolution_m"] = {
        k: nested_dict(per_rev[k]) for k in ("mean", "max", "min", "std", "spread")
    }
    if "x" in rec.axes and "y" in rec.axes:
        e = ellipse_1x(rec)
        out["order_1x"] = {
            "amplitude_m": nested_dict(e["amplitude_1x"]),
            "phase_rad": nested_dict(e["phase_1x"]),
        }
        out["ellipse_1x"] = {
            str(p): {
                "semi_major_m": float(e["semi_major"].sel(plane=p)),
                "semi_minor_m": float(e["semi_minor"].sel(plane=p)),
                "tilt_rad": float(e["tilt"].sel(plane=p)),
                "whirl": str(np.asarray(e["whirl"].sel(plane=p).values).item()),
                "forward_radius_m": float(e["forward_radius"].sel(plane=p)),
                "backward_radius_m": float(e["backward_radius"].sel(plane=p)),
            }
            for p in rec.planes
        }
    try:
        out["subsynchronous_rms_m"] = nested_dict(_subsynchronous(rec, None, None, {}))
    except InputError as exc:
        out["notes"].append(str(exc))
