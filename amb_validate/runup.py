"""Run-up and coast-down analysis (measured and simulated records alike): order tracking from the
keyphasor, slow-roll compensation, critical speeds with the API 684 amplification factor, the
waterfall and the shaft centreline.

Order tracking
--------------
Every point of the track is one whole revolution (or ``revolutions_per_point`` consecutive ones),
from one keyphasor mark (``rotor_angle`` = 0 mod 2π) to the next, as :func:`amb_validate.metrics.revolutions`
defines them.  Its order vectors come from a least-squares fit of ``mean + Σ_k Re(X_k e^{jkφ})`` over
its samples with the shaft angle φ itself as the variable (:func:`amb_validate.metrics._orders.fit_orders_per_revolution`):
over a whole revolution the basis is orthogonal, so this is the DFT of that revolution in the angle
domain (synchronous sampling), and it stays exact while the speed changes within the revolution.
Phase convention of the package: ``x = A cos(kφ − θ)``, θ the lag [rad] behind the keyphasor mark.
The speed of a point is its angle span over its time span (exact for a keyphasor angle, linear
between marks).  The ``mean`` term of each point is the shaft centreline position.

Slow-roll compensation
----------------------
At a slow roll the dynamic response is negligible and the 1X (2X) vector is runout: mechanical and
electrical probe-track errors that turn with the shaft.  With ``slow_roll_rpm`` the vector of the
``slow_roll_revolutions`` points nearest that speed (their mean) is subtracted from every point,
order by order and probe by probe (``compensated_*`` variables).

Critical speeds (API 684)
-------------------------
Read per probe from the 1X curve sorted by speed (the compensated one when a slow roll is given):

* a resonance is a local maximum of the 1X amplitude, prominent by at least 10 % of the curve's
  largest amplitude (so that noise on a flat top does not make extra peaks); its speed is N_c;
* N_1 < N_c < N_2 are the speeds where the amplitude crosses 0.707 × peak on either side (linear
  interpolation between points); the amplification factor is **AF = N_c / (N_2 − N_1)** (API 684,
  half-power method).  When a half-power point lies outside the tracked range, AF is not reported;
* the phase gives a second reading of the critical speed: the speed where the 1X lag reaches the
  midpoint of its values at N_1 and N_2 (close to 90° past the in-phase lag in a one-mode response,
  where those are about 45° and 135°; within 1 % of ω_n for ζ ≤ 0.1), or, when the in-phase lag is
  known (see below), where the lag is exactly 90° past it; and the phase change across the band;
* without any 1X peak (a critically damped mode: the amplitude only rises towards the mass line) the
  phase is the only reading: the speed where the lag has grown by 90° past its "in phase with the
  unbalance" value.  That value is the lag at the lowest tracked speed by default (biased when the
  response there already lags, as with heavy damping), or, when the unbalance angle β from the
  keyphasor mark is known (``unbalance_angle_deg``; the simulator's ``unbalance_phase``, 0 by
  default), the exact one: −β for the x probes and 90° − β for the y probes (the unbalance force is
  ∝ (cos(φ+β), sin(φ+β))).  API 684 treats a mode with AF < 2.5 as critically damped.

The closed-form counterpart (eigenvalues: ζ, AF ≈ 1/(2ζ)) is
:func:`amb_validate.model.critical_speeds.mode_crossings`.

Waterfall
---------
Amplitude spectra (Hann, peak scaling of :func:`amb_validate.metrics.amplitude_spectrum`) of
``waterfall_lines`` segments of ``nperseg`` samples evenly spread over the record, each labelled with
its mean speed, up to ``max_order`` (default 5) × the top speed.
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
from amb_validate.compare import _json_safe  # the one NaN -> null JSON helper
from amb_validate.errors import InputError
from amb_validate.metrics._common import TWO_PI, prepare, revolution_bounds
from amb_validate.metrics._orders import amplitude_phase, check_orders, fit_orders_per_revolution
from amb_validate.metrics.phase import unwrap_along
from amb_validate.metrics.spectra import amplitude_spectrum
from amb_validate.report.runup import OUTPUT_FILES, REPORT_FILES  # noqa: F401  (re-exported: the report folder's files)

__all__ = [
    "runup",
    "simulate_runup",
    "write_outputs",
    "runup_files",
    "closed_form_crossings",
    "RunupReport",
    "order_track",
    "slow_roll_compensate",
    "read_critical_speeds",
    "low_speed_lag",
    "waterfall",
    "RunupResult",
    "HALF_POWER",
    "MIN_PROMINENCE",
    "SCHEMA",
    "REPORT_SCHEMA",
    "REPORT_FILES",
]

SCHEMA = "amb_validate.runup/1"
#: the half-power level of API 684 (1/√2 of the peak amplitude)
HALF_POWER = 1.0 / math.sqrt(2.0)
#: least prominence of a 1X peak, as a fraction of the curve's largest amplitude
MIN_PROMINENCE = 0.10
#: least 1X amplitude, as a fraction of the largest, of the points whose phase the phase-only reading uses
PHASE_MIN_FRACTION = 0.02
#: relative speed change over a record below which it is called "constant" rather than a run-up
CONSTANT_SPEED = 0.01


# ------------------------------------------------------------------------------------------------
# Order tracking
# ------------------------------------------------------------------------------------------------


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


# ------------------------------------------------------------------------------------------------
# Critical speeds
# ------------------------------------------------------------------------------------------------


def _crossing(x, y, level, i, j):
    """x where y crosses ``level`` between points i and j (linear)."""
    if y[j] == y[i]:
        return float(x[i])
    return float(x[i] + (level - y[i]) / (y[j] - y[i]) * (x[j] - x[i]))


def _speed_at_lag(speed, lag, target, lo, hi):
    """First speed in [lo, hi] where the (unwrapped) lag crosses ``target`` (NaN if it does not)."""
    inside = np.flatnonzero((speed >= lo) & (speed <= hi))
    if inside.size < 2:
        inside = np.arange(speed.size)
    s, g = speed[inside], lag[inside] - target
    cross = np.flatnonzero(np.sign(g[:-1]) != np.sign(g[1:]))
    if cross.size == 0:
        return math.nan
    i = int(cross[0])
    return _crossing(s, g, 0.0, i, i + 1)


def read_critical_speeds(speed_rpm, vector, *, min_prominence: float = MIN_PROMINENCE,
                         phase_reference_deg: float | None = None,
                         assumed_in_phase_lag_deg: float | None = None) -> list[dict]:
    """Critical speeds of one 1X curve (module docstring): API 684 half-power AF and the phase reading.

    Parameters
    ----------
    speed_rpm : (n,) speeds [r/min];  vector : (n,) complex 1X vectors X = A e^{−jθ} [m]
    min_prominence : least prominence of a peak as a fraction of the largest amplitude
    phase_reference_deg : lag [deg] meaning "in phase with the unbalance", known (from the unbalance
        angle): the phase reading is then where the lag is 90° past it; default unknown: the half-power
        midpoint for a peak, and for the phase-only reading ``assumed_in_phase_lag_deg``
    assumed_in_phase_lag_deg : the in-phase lag [deg] the phase-only reading assumes when the unbalance
        angle is unknown (e.g. another record's, so that a recording and its simulation share one
        reference); default the lag of this curve at its lowest speed with a usable 1X
        (:func:`low_speed_lag`)

    Returns
    -------
    list of dict  ``speed_peak_rpm``, ``amplitude_peak_m``, ``n1_rpm``, ``n2_rpm``, ``amplification_factor``
        (None when a half-power point is outside the range), ``speed_phase_rpm``, ``phase_change_deg``,
        ``lag_at_peak_deg``, ``method`` ("1X peak" or "phase only"), ``phase_reference`` (what the phase
        reading is 90° past, in words) and ``note``.
    """
    from scipy.signal import find_peaks

    speed = np.asarray(speed_rpm, dtype=float)
    vec = np.asarray(vector, dtype=complex)
    order = np.argsort(speed, kind="stable")
    speed, vec = speed[order], vec[order]
    amp = np.abs(vec)
    lag = unwrap_along(-np.angle(vec))  # the first point in [0, 2π), continuous along speed (metrics/phase.py)
    if speed.size < 3 or not np.any(amp > 0):
        return []
    peaks, _props = find_peaks(amp, prominence=min_prominence * float(amp.max()))
    out = []
    for i in peaks:
        level = HALF_POWER * amp[i]
        below = np.flatnonzero(amp[:i] < level)
        above = np.flatnonzero(amp[i:] < level)
        n1 = _crossing(speed, amp, level, below[-1], below[-1] + 1) if below.size else math.nan
        n2 = _crossing(speed, amp, level, i + above[0] - 1, i + above[0]) if above.size else math.nan
        af = speed[i] / (n2 - n1) if math.isfinite(n1) and math.isfinite(n2) and n2 > n1 else math.nan
        rec = {
            "method": "1X peak",
            "speed_peak_rpm": float(speed[i]),
            "amplitude_peak_m": float(amp[i]),
            "n1_rpm": n1,
            "n2_rpm": n2,
            "amplification_factor": af,
            "lag_at_peak_deg": float(np.degrees(lag[i])),
            "speed_phase_rpm": math.nan,
            "phase_change_deg": math.nan,
            "phase_reference": "",
            "note": "",
        }
        if math.isfinite(af):
            lag1, lag2 = np.interp([n1, n2], speed, lag)
            rec["phase_change_deg"] = float(np.degrees(lag2 - lag1))
            if phase_reference_deg is None:
                target = 0.5 * (lag1 + lag2)
                rec["phase_reference"] = "the lag midway between N1 and N2"
            else:  # the in-phase lag is known: the critical is where the lag is 90° past it (mod 360°)
                ref = math.radians(float(phase_reference_deg)) + 0.5 * math.pi
                target = ref + 2 * math.pi * round((0.5 * (lag1 + lag2) - ref) / (2 * math.pi))
                rec["phase_reference"] = f"90 deg past the in-phase lag {float(phase_reference_deg):g} deg"
            rec["speed_phase_rpm"] = _speed_at_lag(speed, lag, target, n1, n2)
            if af < 2.5:
                rec["note"] = "AF < 2.5: critically damped (API 684)"
        else:
            rec["note"] = "a half-power point lies outside the tracked speeds: AF not measurable"
        out.append(rec)
    if not out:
        out.append(_phase_only(speed, vec, amp, PHASE_MIN_FRACTION, phase_reference_deg, assumed_in_phase_lag_deg))
    return out


def low_speed_lag(speed_rpm, vector, *, min_fraction: float = PHASE_MIN_FRACTION) -> tuple[float, float]:
    """(speed [r/min], lag [deg] in (−180°, 180°]) of a 1X curve at its lowest speed whose amplitude is at
    least ``min_fraction`` of the largest: the in-phase lag a reading assumes when the unbalance angle is
    unknown (late by the lag the response already has there)."""
    speed = np.asarray(speed_rpm, dtype=float)
    vec = np.asarray(vector, dtype=complex)
    order = np.argsort(speed, kind="stable")
    speed, vec = speed[order], vec[order]
    amp = np.abs(vec)
    if not np.any(amp > 0):
        return math.nan, math.nan
    i0 = int(np.flatnonzero(amp >= min_fraction * float(amp.max()))[0])
    return float(speed[i0]), float(np.degrees(-np.angle(vec[i0])))


def _phase_only(speed, vec, amp, min_fraction, phase_reference_deg, assumed_deg=None) -> dict:
    """The phase reading of a curve without a 1X peak: where the lag is 90° past the in-phase lag.

    Only points with at least ``min_fraction`` of the largest amplitude are used (the phase of a vector
    lost in noise, e.g. after slow-roll compensation at low speed, means nothing); the in-phase lag is
    ``phase_reference_deg`` (known), else ``assumed_deg``, else the lag of the first such point.
    """
    i0 = int(np.flatnonzero(amp >= min_fraction * float(amp.max()))[0])
    lag = unwrap_along(-np.angle(vec[i0:]))
    given = phase_reference_deg if phase_reference_deg is not None else assumed_deg
    if given is None:
        ref, ref_text = lag[0], f"the lag at {speed[i0]:.0f} r/min (lowest usable speed; assumed in phase)"
    else:
        ref = math.radians(float(given))
        lag = lag + 2 * math.pi * round((ref - lag[0]) / (2 * math.pi))  # the branch nearest the in-phase lag
        ref_text = (f"{float(given):.1f} deg (from the unbalance angle)" if phase_reference_deg is not None
                    else f"{float(given):.1f} deg (given; assumed in phase)")
    return {
        "method": "phase only",
        "speed_peak_rpm": math.nan, "amplitude_peak_m": math.nan, "n1_rpm": math.nan, "n2_rpm": math.nan,
        "amplification_factor": math.nan, "lag_at_peak_deg": math.nan,
        "speed_phase_rpm": _speed_at_lag(speed[i0:], lag, ref + 0.5 * math.pi, speed[i0], speed[-1]),
        "phase_change_deg": float(np.degrees(lag[-1] - lag[0])),
        "phase_reference": f"90 deg past {ref_text}",
        "note": (f"no 1X amplitude peak in {speed[0]:.0f}..{speed[-1]:.0f} r/min (no resonance amplification: "
                 "critically damped); speed_phase_rpm is where the lag is 90 deg past the in-phase lag"),
    }


# ------------------------------------------------------------------------------------------------
# Waterfall
# ------------------------------------------------------------------------------------------------


def _default_nperseg(fs: float, rpm: float, n: int) -> int:
    """A power of two near 8 revolutions at ``rpm``, at least 256 samples, at most a quarter of the record."""
    target = 8.0 * fs * 60.0 / max(rpm, 1e-9)
    m = 2 ** int(round(math.log2(max(target, 256.0))))
    while m > max(n // 4, 64):
        m //= 2
    return int(m)


def waterfall(ds, *, n_lines: int = 60, nperseg: int | None = None, max_order: float = 5.0,
              window=None) -> xr.DataArray:
    """Amplitude spectra of segments spread over the record (module docstring).

    Returns
    -------
    xarray.DataArray (line, frequency, plane, axis)
        Peak amplitude [m]; coords ``speed_rpm(line)`` (mean speed of the segment), ``time(line)``
        (segment mid-time [s]), ``frequency`` [Hz].
    """
    rec = prepare(ds, window)
    if rec.angle is None:
        raise InputError(f"{rec.source}: the waterfall needs the shaft angle (rotor_angle) to label its lines")
    speeds = np.diff(rec.angle) * rec.sample_rate / TWO_PI * 60.0
    top = float(np.max(speeds))
    m = _default_nperseg(rec.sample_rate, float(np.median(speeds)), rec.n) if nperseg is None else int(nperseg)
    if not 16 <= m <= rec.n:
        raise InputError(f"{rec.source}: nperseg {m} must be between 16 and the record's {rec.n} samples")
    n_lines = max(1, min(int(n_lines), rec.n - m + 1))
    starts = np.unique(np.linspace(0, rec.n - m, n_lines).round().astype(int))
    sub = ds.isel(time=slice(rec.start_index, rec.start_index + rec.n)) if isinstance(ds, xr.Dataset) else ds
    f_max = min(max_order * top / 60.0, 0.5 * rec.sample_rate)
    lines, speed_line, time_line = [], [], []
    for i0 in starts:
        seg = sub.isel(time=slice(int(i0), int(i0) + m))
        spec = amplitude_spectrum(seg)
        lines.append(spec.sel(frequency=slice(0.0, f_max)))
        a = rec.angle[i0 : i0 + m]
        t = rec.time[i0 : i0 + m]
        speed_line.append((a[-1] - a[0]) / (t[-1] - t[0]) / TWO_PI * 60.0)
        time_line.append(0.5 * (t[0] + t[-1]))
    out = xr.concat(lines, dim="line").assign_coords(
        line=np.arange(len(lines)), speed_rpm=("line", np.asarray(speed_line), {"units": "r/min"}),
        time=("line", np.asarray(time_line), {"units": "s"}))
    out.attrs.update(units="m", long_name="peak amplitude spectrum", nperseg=m, max_order=float(max_order),
                     taper="hann")
    return out


def full_spectrum_cascade(ds, *, n_lines: int = 60, nperseg: int | None = None, max_order: float = 5.0,
                          window=None) -> xr.DataArray:
    """Full spectra (x + jy, :func:`amb_validate.metrics.spectra.full_spectrum`, Hann) of the segments of
    :func:`waterfall`: the full-spectrum cascade.

    Returns
    -------
    xarray.DataArray (line, frequency, plane)  [m], frequency from −f_max to +f_max [Hz] (positive:
    forward whirl); coords ``speed_rpm(line)``, ``time(line)`` as the waterfall's
    """
    from amb_validate.metrics.spectra import full_spectrum

    rec = prepare(ds, window)
    if rec.angle is None:
        raise InputError(f"{rec.source}: the full-spectrum cascade needs the shaft angle (rotor_angle)")
    speeds = np.diff(rec.angle) * rec.sample_rate / TWO_PI * 60.0
    m = _default_nperseg(rec.sample_rate, float(np.median(speeds)), rec.n) if nperseg is None else int(nperseg)
    n_lines = max(1, min(int(n_lines), rec.n - m + 1))
    starts = np.unique(np.linspace(0, rec.n - m, n_lines).round().astype(int))
    sub = ds.isel(time=slice(rec.start_index, rec.start_index + rec.n))
    f_max = min(max_order * float(np.max(speeds)) / 60.0, 0.5 * rec.sample_rate)
    lines, speed_line, time_line = [], [], []
    for i0 in starts:
        spec = full_spectrum(sub.isel(time=slice(int(i0), int(i0) + m)))
        lines.append(spec.sel(frequency=slice(-f_max, f_max)))
        a, t = rec.angle[i0: i0 + m], rec.time[i0: i0 + m]
        speed_line.append((a[-1] - a[0]) / (t[-1] - t[0]) / TWO_PI * 60.0)
        time_line.append(0.5 * (t[0] + t[-1]))
    out = xr.concat(lines, dim="line").assign_coords(
        line=np.arange(len(lines)), speed_rpm=("line", np.asarray(speed_line), {"units": "r/min"}),
        time=("line", np.asarray(time_line), {"units": "s"}))
    out.attrs.update(units="m", long_name="full spectrum of x + jy (positive = forward)", nperseg=m, taper="hann")
    return out


# ------------------------------------------------------------------------------------------------
# The analysis and its result
# ------------------------------------------------------------------------------------------------


def _direction(speed: np.ndarray) -> str:
    change = (speed[-1] - speed[0]) / max(float(np.mean(speed)), 1e-12)
    if abs(change) < CONSTANT_SPEED:
        return "constant speed"
    return "run-up" if change > 0 else "coast-down"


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
        head = f"{'probe':<8} {'method':<10} {'Nc peak':>8} {'1X pk um':>8} {'N1':>7} {'N2':>7} {'AF':>6} {'Nc phase':>8} {'dphase':>7}"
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
            lines.append(f"ISO 14839-2 over the run (C_min {iso['c_min_m'] * 1e6:.4g} um, {iso['c_min_source']}; zones at "
                         f"{', '.join(f'{b:g}' for b in iso['limits']['boundaries'])} C_min, {iso['limits']['status']}):")
            for plane, v in iso["planes"].items():
                lines.append(f"  {plane}: D_max {v['d_max_m'] * 1e6:.2f} um = {v['d_max_fraction']:.3f} C_min, zone "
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


# ------------------------------------------------------------------------------------------------
# The model through a record's speed profile, and the files of a run-up analysis
# ------------------------------------------------------------------------------------------------


def simulate_runup(record, params, *, blocks: bool = True, run_in: float = 0.0, **kwargs) -> xr.Dataset:
    """The model through a record's measured speed, at its sample times: a simulated twin of a run-up.

    The speed profile is the record's per-revolution speed
    (:func:`amb_validate.sim.simulate.measured_speed_profile`); ``run_in`` [s] of simulated time at the
    first revolution's speed come first and are discarded (a rig runs before it records; the PID laws'
    integral settles with ~0.14 s).  ``run_in = 0`` is ``simulate_matched(record, params,
    follow_speed=True)``.  Other keywords go to :func:`amb_validate.sim.simulate.simulate`.

    Returns
    -------
    xarray.Dataset  the simulation in the common data model on the record's ``time``; attrs ``run_in_s``
        and ``speed_profile`` (in record time)
    """
    from amb_validate.sim.simulate import check_sample_count, measured_speed_profile, simulate

    profile = measured_speed_profile(record)
    t = np.asarray(record["time"].values, dtype=float)
    try:
        run_in = float(run_in)
    except (TypeError, ValueError):
        run_in = math.nan
    if not (math.isfinite(run_in) and run_in >= 0):
        raise InputError(f"run_in must be a time >= 0 [s], got {run_in!r}")
    fs = (t.size - 1) / (t[-1] - t[0])
    n_run = int(round(run_in * fs))
    check_sample_count(n_run + t.size, f"run-in {run_in:g} s + the record at {fs:g} Hz")
    t_out = np.concatenate([np.arange(n_run) / fs, n_run / fs + (t - t[0])])
    shifted = profile.shifted(n_run / fs - t[0])
    ds = simulate(params, speed_profile=shifted, t_out=t_out, blocks=blocks, **kwargs).to_dataset()
    ds = ds.isel(time=slice(n_run, None)).assign_coords(time=("time", t, {"units": "s"}))
    ds.attrs.update(run_in_s=n_run / fs, speed_profile=profile.to_json(),
                    source_file=f"<simulation following {record.attrs.get('source_file', 'the record')}>")
    return ds


#: schema of the run-up report document (:meth:`RunupReport.to_dict`, ``runup.json``, ``--json``)
REPORT_SCHEMA = "amb_validate.runup_report/1"


def write_outputs(directory, measured: "RunupResult", simulated: "RunupResult | None" = None, *,
                  document: dict | None = None, protected=(), markers=()) -> dict:
    """Write a run-up analysis into the folder ``directory`` as a whole
    (:func:`amb_validate.report.runup.save_runup`): ``runup.json`` (``document``, default the measured
    result's dict), ``runup.txt`` (the tables), ``runup.nc`` (and ``runup_sim.nc``), the PNGs ``bode.png``,
    ``polar.png``, ``centreline.png`` (simulation overlaid, dashed), ``waterfall.png`` (and
    ``waterfall_sim.png``) and the self-contained ``report.html`` holding all of it.

    The files are written into a temporary folder beside ``directory``, which then replaces it
    (:func:`amb_validate._atomic.atomic_folder`): an interrupted run leaves the previous folder complete,
    never a mix.  ``directory`` must not hold any of the ``protected`` input paths, nor files other than
    a previous run-up report's (:data:`REPORT_FILES`).  Returns ``{name: path}`` (the final paths).
    """
    from amb_validate.report.runup import save_runup

    doc = _json_safe(document if document is not None else measured.to_dict())
    return save_runup(directory, measured, simulated, document=doc, protected=protected,
                      figures=_all_figures(measured, simulated, markers))


def _all_figures(measured: "RunupResult", simulated: "RunupResult | None", markers=()) -> dict:
    """Every figure of a run-up report: the recording's with the simulation overlaid, and the simulation's
    own waterfall."""
    figs = measured.figures(overlay=simulated, markers=markers)
    if simulated is not None and simulated.waterfall is not None:
        figs["waterfall_sim"] = simulated.plot("waterfall")
    return figs


# ------------------------------------------------------------------------------------------------
# What `amb-validate runup` does: files in, a report out
# ------------------------------------------------------------------------------------------------


def closed_form_crossings(params, speed_min_rpm: float, speed_max_rpm: float) -> dict:
    """The model's closed-form critical speeds over a run-up's tracked speeds (−20 % / +20 %): the
    undamped crossings |λ(Ω)| = Ω of its linear law (``pid_nonlinear`` linearised as ``pid``), with ζ,
    AF ≈ 1/(2ζ) and whirl (:func:`amb_validate.model.critical_speeds.mode_crossings`).

    Returns
    -------
    dict  ``law`` (the law used, in words), ``range_rpm`` [r/min], ``crossings`` (list of
        :meth:`ModeCrossing.to_dict`)
    """
    from amb_validate.model.critical_speeds import mode_crossings

    law = params.options.amb_force_law
    linear = params if law != "pid_nonlinear" else params.replace(options=params.options.replace(amb_force_law="pid"))
    lo, hi = max(0.8 * speed_min_rpm, 1.0), 1.2 * speed_max_rpm
    return {"law": linear.options.amb_force_law + (" (linearised pid_nonlinear)" if law == "pid_nonlinear" else ""),
            "range_rpm": [lo, hi],
            "crossings": [c.to_dict() for c in mode_crossings(linear, lo, hi)]}


def _closed_form_lines(closed: dict) -> list:
    lines = [f"closed form ({closed['law']}, eigenvalues, {closed['range_rpm'][0]:.0f}-{closed['range_rpm'][1]:.0f} r/min):"]
    if not closed["crossings"]:
        lines.append("  no mode meets the shaft speed in this range")
    for c in closed["crossings"]:
        lines.append(f"  {c['speed_rpm']:8.0f} r/min  {c['whirl']:<8} zeta {c['damping_ratio']:.3f}  "
                     f"AF ~ 1/(2 zeta) = {c['amplification_estimate']:.2f}"
                     + ("  (< 2.5: critically damped, API 684)" if c["amplification_estimate"] < 2.5 else ""))
    return lines


def _check_settings(simulate, model_options, blocks, run_in, waterfall_lines, unbalance_angle_deg=None) -> float:
    """Refuse, before any work, settings that do not go together; returns the run-in [s]."""
    from amb_validate.sim.simulate import DEFAULT_RUN_IN

    if (model_options or blocks is not None) and not simulate:
        raise InputError("--model-option and --blocks/--no-blocks need --sim (they change the model that is run)")
    run_in = DEFAULT_RUN_IN if run_in is None else run_in
    try:
        run_in = float(run_in)
    except (TypeError, ValueError):
        run_in = math.nan
    if not (run_in >= 0 and math.isfinite(run_in)):
        raise InputError(f"--run-in {run_in:g}: must be a finite time >= 0 [s]")
    from amb_validate.limits import check_size

    if not int(waterfall_lines) >= 0:
        raise InputError(f"--waterfall-lines {waterfall_lines}: must be >= 0 (0: no waterfall)")
    check_size("waterfall_lines", waterfall_lines, f"--waterfall-lines {waterfall_lines}")
    if unbalance_angle_deg is not None and not math.isfinite(float(unbalance_angle_deg)):
        raise InputError(f"--unbalance-angle {unbalance_angle_deg}: must be a finite angle [deg]")
    return run_in


def runup_files(
    measured,
    *,
    rig=None,
    simulate: bool = False,
    params=None,
    model_options=None,
    blocks: bool | None = None,
    run_in: float | None = None,
    orders=(1, 2),
    window=None,
    slow_roll_rpm: float | None = None,
    unbalance_angle_deg: float | None = None,
    revolutions_per_point: int = 1,
    waterfall_lines: int = 60,
    csv=None,
    out=None,
    progress: bool | None = None,
    argv=None,
) -> "RunupReport":
    """Run-up / coast-down analysis of a recording file, and of the model through its speed: what
    ``amb-validate runup`` does, so that Python gets the command's numbers.

    Parameters
    ----------
    measured : path or xarray.Dataset
        The recording (any file :func:`amb_validate.records.load_record` reads, or a record); it needs
        its keyphasor (``rotor_angle``).
    rig : Rig or path, optional
        For raw recordings; default: beside the file, in its properties, or its channel names.
    simulate : bool
        Also run the model through the record's speed profile (:func:`simulate_runup`) and analyse it.
    params : Params or path, optional
        Model parameters (default: the bundled ``paper.toml``); they also give the clearances of the
        centreline plot and the closed-form critical speeds.
    model_options : dict, optional
        Overrides of the model options for ``simulate``.  Defaults: those the recording says it was made
        with (``amb-validate synth`` records them), then the parameter file's.
    blocks : bool, optional
        Simulate with assault blocks (None: what the recording says it had, else True).
    run_in : float, optional
        Simulated time [s] at the first speed before the record, discarded (default
        :data:`amb_validate.sim.simulate.DEFAULT_RUN_IN`, 1 s).
    orders, window, slow_roll_rpm, unbalance_angle_deg, revolutions_per_point, waterfall_lines
        As in :func:`runup`.  Without ``unbalance_angle_deg`` the simulation is read with the model's
        own unbalance angle (``RotorParams.unbalance_phase``).
    out : path, optional
        Write the report folder here (:meth:`RunupReport.save`); checked against every input before
        anything is computed.
    csv, progress, argv
        As in :func:`amb_validate.compare.compare_files` (header-less CSV settings, the tqdm bar of the
        steps on stderr, the command line recorded in the provenance).

    Returns
    -------
    RunupReport
    """
    from amb_validate._progress import step_bar
    from amb_validate.compare.files import _input_files, _note_keyphasor_timing, _path_of, _record, touchdown_clearance
    from amb_validate.records import matched_model
    from amb_validate.report.provenance import collect

    run_in = _check_settings(simulate, model_options, blocks, run_in, waterfall_lines, unbalance_angle_deg)
    check_orders(orders, "--orders")
    steps = 2 + bool(simulate) * 2 + (out is not None)
    notes: list = []
    with step_bar(steps, "runup", progress) as bar:
        bar.start("reading")
        record = _record(measured, rig, None, csv, "measured", notes)
        _note_keyphasor_timing(record, "measured", notes)
        bar.done()
        # one model for the simulation, the closed form and the clearances, with or without --sim: the
        # recording's own settings (how it was made) under the caller's
        model_notes: list = []
        model, use_blocks, used_options = matched_model(record, params, model_options, blocks, model_notes)
        if simulate:
            notes += model_notes
        elif used_options:
            notes.append("closed form and clearances: the model with " + ", ".join(f"{k}={v}" for k, v in used_options.items())
                         + " from MEASURED's properties (how it was made)")
        if out is not None:
            from amb_validate.report.html import check_report_folder

            check_report_folder(out, _input_files(record, model), replaceable=REPORT_FILES)  # before the work
        c_min, c_min_source = touchdown_clearance(record, model)  # the rig file's, else the model's
        analysis = dict(orders=orders, window=window, slow_roll_rpm=slow_roll_rpm,
                        revolutions_per_point=revolutions_per_point, waterfall_lines=waterfall_lines,
                        unbalance_angle_deg=unbalance_angle_deg, clearance=model.amb.air_gap,
                        backup_clearance=c_min, backup_clearance_source=c_min_source)
        bar.start("analysing")
        result = runup(record, **analysis)
        bar.done()
        sim_result = None
        if simulate:
            bar.start("simulating")
            sim_ds = simulate_runup(record, model, blocks=use_blocks, run_in=run_in)
            bar.done()
            bar.start("analysing the simulation")
            if unbalance_angle_deg is None:  # one reference for both: the recording's (C1 of issue 14)
                analysis["in_phase_lags"] = result.in_phase_lags
            sim_result = runup(sim_ds, **analysis)
            bar.done()
        notes.append(_phase_reference_note(result, unbalance_angle_deg, simulate, model))
        closed = closed_form_crossings(model, result.info["speed_min_rpm"], result.info["speed_max_rpm"])
        options = {"sim": bool(simulate), "run_in_s": run_in if simulate else None, "model_options": used_options,
                   "orders": list(orders), "window": window, "slow_roll_rpm": slow_roll_rpm,
                   "unbalance_angle_deg": unbalance_angle_deg, "revolutions_per_point": revolutions_per_point,
                   "waterfall_lines": waterfall_lines}
        result.provenance = collect({"measured": _path_of(measured)}, params=model,
                                    rig=record.attrs.get("rig_file"), options=options, argv=argv)
        report = RunupReport(measured=result, simulated=sim_result, closed_form=closed, notes=notes,
                             provenance=result.provenance)
        if out is not None:
            bar.start("writing")
            report.save(out)
            bar.done()
    return report


def _phase_reference_note(result, unbalance_angle_deg, simulate: bool, model) -> str:
    """What the phase readings of a report take as "in phase with the unbalance", in words."""
    both = " for the recording and the simulation alike" if simulate else ""
    if unbalance_angle_deg is not None:
        return (f"critical from the phase: 90 deg past the in-phase lag of the unbalance angle "
                f"{float(unbalance_angle_deg):g} deg from the keyphasor mark (-beta for x, 90 deg - beta for y){both}")
    speeds = [v["speed_rpm"] for v in result.info.get("in_phase_lags", {}).values() if v.get("speed_rpm")]
    at = (f"{min(speeds):.0f} r/min" if speeds and round(min(speeds)) == round(max(speeds))
          else f"{min(speeds):.0f}-{max(speeds):.0f} r/min" if speeds else "the lowest speed")
    return (f"critical from the phase: the unbalance angle is unknown, so each probe's lag at {at} (the "
            f"recording's lowest speed with a usable 1X) is assumed in phase with the unbalance{both}; the "
            "reading is late by whatever lag the response already has there. Give --unbalance-angle DEG "
            f"(unbalance_angle_deg; the model's is {math.degrees(model.rotor.unbalance_phase):g} deg) for the exact reading")


@dataclass
class RunupReport:
    """Result of :func:`runup_files`: the run-up analysis of a recording, of the model through its speed,
    and the model's closed-form critical speeds.

    Attributes
    ----------
    measured : RunupResult  the recording's analysis;  simulated : RunupResult or None  the model's
    closed_form : dict  :func:`closed_form_crossings` over the tracked speeds
    notes : list of str  where the settings came from (the rig, the recording's own model options)
    provenance : dict  files, versions, options, command line
    files : dict  ``{name: path}`` written by :meth:`save` (empty before)
    """

    measured: RunupResult
    simulated: RunupResult | None
    closed_form: dict
    notes: list
    provenance: dict
    files: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The report document (``--json``, ``runup.json``): ``schema``, ``measured``, ``simulated``,
        ``closed_form``, ``notes``, ``provenance``."""
        return {"schema": REPORT_SCHEMA, "measured": self.measured.to_dict(),
                "simulated": None if self.simulated is None else self.simulated.to_dict(),
                "closed_form": copy.deepcopy(self.closed_form), "notes": list(self.notes),
                "provenance": copy.deepcopy(self.provenance)}

    def to_json(self, indent=1) -> str:
        """Strict JSON of :meth:`to_dict` (NaN as null)."""
        return json.dumps(_json_safe(self.to_dict()), indent=indent, allow_nan=False)

    def markers(self) -> list:
        """(rpm, label) of the closed-form critical speeds for the Bode plot (backward modes left out: an
        unbalance does not excite them)."""
        return [(c["speed_rpm"], f"closed form {c['speed_rpm']:.0f} ({c['whirl']})")
                for c in self.closed_form["crossings"] if c["whirl"] != "backward"]

    def text(self) -> str:
        """The tables the command prints: measured, simulated, the closed form."""
        parts = ["measured: " + self.measured.table()]
        if self.simulated is not None:
            parts.append("\nsimulated (same speed profile): " + self.simulated.table())
        parts.append("\n" + "\n".join(_closed_form_lines(self.closed_form)))
        return "\n".join(parts)

    def plot(self, kind: str = "bode", **kwargs):
        """A figure of the measured analysis with the simulation overlaid (:meth:`RunupResult.plot`); the
        Bode plot marks the closed-form critical speeds."""
        if kind == "bode":
            kwargs.setdefault("markers", self.markers())
        if kind == "waterfall":
            return self.measured.plot(kind, **kwargs)
        return self.measured.plot(kind, overlay=self.simulated, **kwargs)

    def figures(self) -> dict:
        """Every figure of the report (:class:`amb_validate.plot.Figures`, shown one by one in Jupyter):
        Bode (closed-form critical speeds marked), polar and centreline with the simulation overlaid,
        the waterfalls of the recording and of the simulation."""
        return _all_figures(self.measured, self.simulated, self.markers())

    def save(self, directory) -> dict:
        """Write the report folder (:func:`write_outputs`) as a whole, never one holding an input; returns
        ``{name: path}`` (also kept in :attr:`files`)."""
        from amb_validate.report.provenance import input_paths

        self.files = write_outputs(directory, self.measured, self.simulated, document=self.to_dict(),
                                   protected=input_paths(self.provenance), markers=self.markers())
        return self.files

    def __repr__(self) -> str:
        crit = ", ".join(f"{c['speed_rpm']:.0f}" for c in self.closed_form["crossings"]) or "none"
        sim = "" if self.simulated is None else f"; simulated {repr(self.simulated)[1:-1].split(' ', 1)[1]}"
        return (f"<RunupReport measured {repr(self.measured)[1:-1].split(' ', 1)[1]}{sim}; closed form "
                f"({self.closed_form['law']}) {crit} r/min>")

    def _repr_html_(self) -> str:
        import html

        rows = "".join(
            f"<tr><td>{c['speed_rpm']:.0f}</td><td>{html.escape(c['whirl'])}</td><td>{c['damping_ratio']:.3f}</td>"
            f"<td>{_fmt(c['amplification_estimate'], '.2f')}</td></tr>" for c in self.closed_form["crossings"])
        notes = "".join(f"<li>{html.escape(n)}</li>" for n in self.notes)
        sim = "" if self.simulated is None else "<p>simulated (same speed profile)</p>" + self.simulated._repr_html_()
        return (f"<div><b>{html.escape(repr(self))}</b><p>measured</p>{self.measured._repr_html_()}{sim}"
                f"<p>closed form ({html.escape(self.closed_form['law'])})</p><table><tr><th>N<sub>c</sub> "
                f"[r/min]</th><th>whirl</th><th>ζ</th><th>AF ≈ 1/(2ζ)</th></tr>{rows}</table>"
                + (f"<ul>{notes}</ul>" if notes else "") + "</div>")
