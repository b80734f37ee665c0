"""Order tracking of a run-up or coast-down: the nX vectors per revolution block (:func:`order_track`) and slow-roll compensation.
"""

from __future__ import annotations

import json
import math

import numpy as np
import xarray as xr

from amb_validate.errors import InputError
from amb_validate.metrics._common import TWO_PI, prepare, revolution_bounds
from amb_validate.metrics._orders import amplitude_phase, check_orders, fit_orders_per_revolution
# the relative speed change below which a record is "constant speed" rather than a run-up: one threshold,
# the critical-speed reading's (a constant-speed record reads no critical speed)
from amb_validate.metrics.critical import CONSTANT_SPEED


def order_track(ds, *, orders=(1, 2), window=None, revolutions_per_point: int = 1) -> xr.Dataset:
    """Per-revolution order vectors, speed and mean position of a record (module docstring).

    Parameters
    ----------
    ds : xarray.Dataset  common data model with ``rotor_angle`` (the keyphasor) [rad]
    orders : orders to track (default 1X and 2X)
    window : (t0, t1) [s], optional
    revolutions_per_point : whole revolutions per point (more: less noise, coarser in speed)

    Returns
    -------
    xarray.Dataset (point[, order], plane, axis)
        ``time`` (mid-time [s]), ``start_time``, ``duration`` [s], ``speed_rpm`` [r/min] per point;
        ``mean_position`` [m]; ``amplitude`` (zero-to-peak [m]), ``phase`` (lag [rad]), ``vector_real``,
        ``vector_imag`` [m] with X_k = A e^{−jθ}.
    """
    if isinstance(ds, xr.Dataset) and "rotor_angle" not in ds.variables:
        raise InputError(f"{ds.attrs.get('source_file', '<dataset>')}: order tracking needs the shaft angle "
                         "(a keyphasor: rotor_angle); this record has none")
    k = check_orders(orders, str(getattr(ds, "attrs", {}).get("source_file", "<dataset>")))
    n_per = int(revolutions_per_point)
    if n_per < 1:
        raise InputError(f"revolutions_per_point must be >= 1, got {revolutions_per_point!r}")
    rec = prepare(ds, window)
    b = revolution_bounds(rec)[::n_per]
    if b.size < 3:
        raise InputError(f"{rec.source}: fewer than 2 points of {n_per} whole revolution(s) to track")
    mean, phasors, b = fit_orders_per_revolution(rec, k, b)  # (n_point, n_ch), (n_point, n_order, n_ch)
    i0, i1 = b[:-1], np.minimum(b[1:], rec.n - 1)
    t0, t1 = rec.time[i0], rec.time[i1]
    speed = (rec.angle[i1] - rec.angle[i0]) / (t1 - t0) / TWO_PI * 60.0
    amp, phase = amplitude_phase(phasors)
    point = np.arange(b.size - 1)
    coords = {"point": point, "order": k}
    probe = lambda a: rec.as_probes(a)  # noqa: E731  (n, ..., n_ch) -> (n, ..., plane, axis)
    out = xr.Dataset(
        {
            "time": ("point", 0.5 * (t0 + t1), {"units": "s", "long_name": "mid-time of the point"}),
            "start_time": ("point", rec.time[b[:-1]], {"units": "s"}),
            "duration": ("point", t1 - t0, {"units": "s"}),
            "speed_rpm": ("point", speed, {"units": "r/min", "long_name": "mean shaft speed of the point"}),
            "mean_position": (("point", "plane", "axis"), probe(mean), {"units": "m", "long_name": "shaft centreline (mean position)"}),
            "amplitude": (("point", "order", "plane", "axis"), probe(amp), {"units": "m", "long_name": "order amplitude, zero-to-peak"}),
            "phase": (("point", "order", "plane", "axis"), probe(phase), {"units": "rad", "long_name": "order phase lag behind the keyphasor mark"}),
            "vector_real": (("point", "order", "plane", "axis"), probe(phasors.real), {"units": "m"}),
            "vector_imag": (("point", "order", "plane", "axis"), probe(phasors.imag), {"units": "m"}),
        },
        coords={**coords, "plane": list(rec.planes), "axis": list(rec.axes)},
    )
    out["order"].attrs["long_name"] = "shaft order (1 = 1X)"
    out.attrs.update(source_file=rec.source, revolutions_per_point=n_per,
                     phase_convention="x = A cos(k*phi - phase), phase = lag [rad] behind the keyphasor mark")
    return out


def _vectors(track: xr.Dataset, prefix: str = "") -> xr.DataArray:
    return track[prefix + "vector_real"] + 1j * track[prefix + "vector_imag"]


def slow_roll_compensate(track: xr.Dataset, slow_roll_rpm: float, *, revolutions: int = 3) -> xr.Dataset:
    """The track with ``compensated_*`` variables: every order vector minus the slow-roll vector (mean of the
    ``revolutions`` points nearest ``slow_roll_rpm`` [r/min]); attrs record the points used."""
    speed = track["speed_rpm"].values
    try:
        target = float(slow_roll_rpm)
    except (TypeError, ValueError):
        target = math.nan
    lo, hi = float(speed.min()), float(speed.max())
    if not (math.isfinite(target) and target > 0):
        raise InputError(f"slow-roll speed must be a positive number of r/min, got {slow_roll_rpm!r}")
    if not (0.8 * lo <= target <= 1.25 * hi):  # the nearest points are used: allow a little outside
        raise InputError(f"slow-roll speed {target:g} r/min is outside the tracked speeds "
                         f"{lo:.6g}..{hi:.6g} r/min")
    n = max(1, min(int(revolutions), speed.size))
    nearest = np.argsort(np.abs(speed - target), kind="stable")[:n]
    vec = _vectors(track)
    runout = vec.isel(point=nearest).mean("point")
    comp = vec - runout
    out = track.copy()
    amp, phase = amplitude_phase(comp.values)
    dims = track["amplitude"].dims
    out["compensated_amplitude"] = (dims, amp, {"units": "m", "long_name": "order amplitude, slow-roll compensated"})
    out["compensated_phase"] = (dims, phase, {"units": "rad", "long_name": "order phase lag, slow-roll compensated"})
    out["compensated_vector_real"] = (dims, comp.real.values, {"units": "m"})
    out["compensated_vector_imag"] = (dims, comp.imag.values, {"units": "m"})
    out["slow_roll_vector_real"] = (runout.dims, runout.real.values, {"units": "m"})
    out["slow_roll_vector_imag"] = (runout.dims, runout.imag.values, {"units": "m"})
    out.attrs.update(slow_roll_rpm=target, slow_roll_points=json.dumps(sorted(int(i) for i in nearest)),
                     slow_roll_speed_used_rpm=float(speed[nearest].mean()))
    return out


def _direction(speed: np.ndarray) -> str:
    change = (speed[-1] - speed[0]) / max(float(np.mean(speed)), 1e-12)
    if abs(change) < CONSTANT_SPEED:
        return "constant speed"
    return "run-up" if change > 0 else "coast-down"
