"""Alignment of the records before any metric: layout checks, a common sample rate, the steady-state window cut to whole revolutions (the 1X phase reference), speed and channel warnings.
"""

from __future__ import annotations

import json
import math
import warnings
from fractions import Fraction

import numpy as np
import xarray as xr

from amb_validate.errors import DataQualityWarning, InputError
from amb_validate.metrics.ptp import revolutions
from amb_validate.roles import channel_key


#: Default start of the steady-state window [s] (see the module docstring).
DEFAULT_SETTLE = 0.02


#: Relative speed difference above which compare() warns that the records are not at the same speed.
SPEED_MISMATCH = 0.01


#: Largest relative difference, revolution by revolution, between a measured record's speed and its
#: simulation's speed at the same instants before compare() warns (a run-up compared with a
#: constant-speed run).  1 %, as between mean speeds: in the paper model (eq. 5) 1 % of speed moves the
#: 1X amplitude by 0.87 % and its phase by 0.89° at 12 000 r/min; at the peak of a lightly damped critical
#: speed (kd/10: ζ = 0.057, half-power band 11.7 % of the speed) 1 % is a twelfth of the band: −1.4 % in
#: amplitude, 9.7° in phase (closed form, docs/compare.md).
SPEED_PROFILE_MISMATCH = 0.01


def _name(ds, role) -> str:
    return str((getattr(ds, "attrs", {}) or {}).get("source_file") or f"<{role} dataset>")


def _check_layout(ds, role) -> None:
    if not isinstance(ds, xr.Dataset):
        raise InputError(f"<{role}>: expected an xarray Dataset in the common data model, got {type(ds).__name__}")
    if "displacement" not in ds.variables:
        raise InputError(f"{_name(ds, role)}: the {role} record has no 'displacement' variable "
                         "(convert raw volts with calibration.to_displacement first)")
    if set(ds["displacement"].dims) != {"time", "plane", "axis"}:
        raise InputError(f"{_name(ds, role)}: displacement must have dims (time, plane, axis), "
                         f"has {ds['displacement'].dims}")
    units = ds["displacement"].attrs.get("units")
    if units is not None and str(units) != "m":  # the common data model is in metres (DESIGN.md)
        raise InputError(f"{_name(ds, role)}: displacement is in {units!r}; the common data model is in "
                         "metres (units = 'm')")
    t = np.asarray(ds["time"].values, dtype=float) if "time" in ds.coords else None
    if t is not None and not (t.size >= 2 and np.all(np.isfinite(t)) and np.all(np.diff(t) > 0)):
        raise InputError(f"{_name(ds, role)}: time must be finite and strictly increasing with at least 2 "
                         "samples")
    if t is not None and _not_uniform(t):
        from amb_validate.metrics._common import non_uniform_message

        raise InputError(non_uniform_message(_name(ds, role), np.diff(t)))
    if "sample_rate" in ds.attrs and _attr_rate(ds) is None and not _is_nan(ds.attrs["sample_rate"]):
        raise InputError(f"{_name(ds, role)}: attribute sample_rate = {ds.attrs['sample_rate']!r} is not a positive "
                         "number of Hz (NaN: none known)")
    rate = _attr_rate(ds)
    if t is not None and rate is not None and not math.isclose(rate * (t[-1] - t[0]) / (t.size - 1), 1.0, rel_tol=1e-6):
        raise InputError(f"{_name(ds, role)}: attribute sample_rate = {rate:g} Hz disagrees with the time "
                         f"coordinate ({(t.size - 1) / (t[-1] - t[0]):.9g} Hz)")
    axes = [str(a) for a in ds["axis"].values]
    if "x" not in axes or "y" not in axes:
        raise InputError(f"{_name(ds, role)}: axis labels must include 'x' and 'y', got {axes}")
    if "rotor_angle" not in ds.variables and ds.attrs.get("speed_rpm") is None:
        raise InputError(f"{_name(ds, role)}: the {role} record has neither 'rotor_angle' nor a "
                         "'speed_rpm' attribute; revolutions cannot be found (give the speed: --rpm on the command line)")


def _not_uniform(t: np.ndarray) -> bool:
    """Sample times whose steps differ from the median step by more than 1e-6 of it (as the metrics)."""
    steps = np.diff(t)
    dt = float(np.median(steps))
    return bool(np.max(np.abs(steps - dt)) > 1e-6 * dt)


def _labels(ds):
    return [str(p) for p in ds["plane"].values], [str(a) for a in ds["axis"].values]


def _check_same_channels(records) -> None:
    ref = _labels(records["measured"])
    for role, ds in records.items():
        if _labels(ds) != ref:
            raise InputError(f"{_name(ds, role)}: planes/axes {_labels(ds)} differ from the measured "
                             f"record's {ref}")


def _check_channels(channels, ds) -> list:
    planes, axes = _labels(ds)
    every = [f"{p}.{a}" for p in planes for a in axes]
    if channels is None:
        return every
    given = [str(c) for c in ([channels] if isinstance(channels, str) else channels)]
    chans = [channel_key(c) for c in given]  # left_x, Left X and left.x name one probe
    bad = [g for g, c in zip(given, chans) if c not in every]
    if bad or not chans:
        raise InputError(f"unknown channel(s) {bad or given}; use plane.axis or plane_axis among {', '.join(every)}")
    return chans


def _is_nan(value) -> bool:
    try:
        return math.isnan(float(value))
    except (TypeError, ValueError):
        return False


def _attr_rate(ds) -> float | None:
    """``attrs["sample_rate"]`` [Hz] when it is a positive finite number (else None: the time says it)."""
    try:
        fs = float(ds.attrs.get("sample_rate"))
    except (TypeError, ValueError):
        return None
    return fs if math.isfinite(fs) and fs > 0 else None


def _sample_rate(ds) -> float:
    fs = _attr_rate(ds)
    if fs is not None:
        return fs
    t = np.asarray(ds["time"].values, dtype=float)
    if t.size < 2:
        raise InputError(f"{_name(ds, 'input')}: fewer than 2 samples")
    return float((t.size - 1) / (t[-1] - t[0]))


def _core(ds) -> xr.Dataset:
    """Only what the comparison uses: displacement, rotor_angle and the scalar attrs."""
    keep = ["displacement"] + (["rotor_angle"] if "rotor_angle" in ds.variables else [])
    out = ds[keep].transpose("time", "plane", "axis")
    attrs = {k: v for k, v in ds.attrs.items() if isinstance(v, (str, int, float))}
    out.attrs = attrs
    return out


def resample(ds: xr.Dataset, sample_rate: float) -> xr.Dataset:
    """``displacement`` (and ``rotor_angle``) at ``sample_rate`` [Hz], anti-aliased (module docstring).

    The new time base starts at the record's first sample and never runs past its last.
    """
    fs = _sample_rate(ds)
    t = np.asarray(ds["time"].values, dtype=float)
    x = np.asarray(ds["displacement"].transpose("time", "plane", "axis").values, dtype=float)
    ratio = sample_rate / fs
    frac = Fraction(ratio).limit_denominator(1000)
    if abs(float(frac) - ratio) <= 1e-9 * ratio:
        import scipy.signal

        y = scipy.signal.resample_poly(x, frac.numerator, frac.denominator, axis=0, padtype="line")
        t_new = t[0] + np.arange(y.shape[0]) / sample_rate
        method = f"resample_poly up={frac.numerator} down={frac.denominator}"
    else:
        import scipy.signal

        sos = scipy.signal.butter(8, 0.4 * sample_rate, fs=fs, output="sos")
        xf = scipy.signal.sosfiltfilt(sos, x, axis=0)
        n_new = int(math.floor((t[-1] - t[0]) * sample_rate + 1e-9)) + 1
        t_new = t[0] + np.arange(n_new) / sample_rate
        flat = xf.reshape(x.shape[0], -1)
        y = np.stack([np.interp(t_new, t, flat[:, c]) for c in range(flat.shape[1])], axis=1).reshape(
            (n_new,) + x.shape[1:])
        method = "butterworth-8 low-pass at 0.4 fs_new + linear interpolation"
    keep = t_new <= t[-1] + 1e-12 * max(1.0, abs(t[-1]))
    t_new, y = t_new[keep], y[keep]
    out = xr.Dataset(
        {"displacement": (("time", "plane", "axis"), y, dict(ds["displacement"].attrs))},
        coords={"time": t_new, "plane": ds["plane"].values, "axis": ds["axis"].values},
        attrs=dict(ds.attrs) | {"sample_rate": float(sample_rate), "resampled_from_hz": fs,
                                "resampling": method},
    )
    if "rotor_angle" in ds.variables:
        out["rotor_angle"] = ("time", np.interp(t_new, t, np.asarray(ds["rotor_angle"].values, float)),
                              dict(ds["rotor_angle"].attrs))
    return out


def _revolution_starts(ds, t0, t1, role) -> np.ndarray:
    """Global sample indices of the boundaries of the whole revolutions inside [t0, t1], i.e.
    ``n + 1`` boundaries for ``n`` revolutions -- the revolutions the metrics themselves use
    (:func:`amb_validate.metrics.revolutions`: keyphasor to keyphasor, or blocks of fs/f samples)."""
    t = np.asarray(ds["time"].values, dtype=float)
    inside = np.flatnonzero((t >= t0) & (t <= t1))
    if inside.size < 2:
        raise InputError(f"{_name(ds, role)}: window ({t0:g}, {t1:g}) s holds fewer than 2 samples "
                         f"(record spans {t[0]:g} to {t[-1]:g} s)")
    revs = revolutions(ds, window=(t0, t1))
    if revs.sizes["revolution"] == 0:
        return np.zeros(0, dtype=np.int64)
    return np.append(revs["start_index"].values, revs["stop_index"].values[-1]).astype(np.int64)


def _align(records, fs, window, settle):
    """Resample to ``fs``, cut the window and the same number of whole revolutions from each record.

    Returns ``{role: (exact, padded)}`` and the options dict; ``exact`` holds the whole revolutions
    only, ``padded`` one more sample at each end (for the per-revolution metrics, which detect a
    revolution boundary as a change of turn between two samples).
    """
    resampled = {}
    for role, ds in records.items():
        core = _core(ds)
        if abs(_sample_rate(core) / fs - 1.0) > 1e-9:
            core = resample(core, fs)
        resampled[role] = core
    if window is None:
        if not (math.isfinite(float(settle)) and settle >= 0):
            raise InputError(f"settle must be a time >= 0 [s], got {settle!r}")
        t0, t1 = float(settle), math.inf
    else:
        try:
            t0, t1 = (float(v) for v in window)
        except (TypeError, ValueError):
            raise InputError(f"window must be a pair (t0, t1) [s], got {window!r}") from None
        if not t1 > t0:
            raise InputError(f"window ({t0:g}, {t1:g}) s is empty (t1 must exceed t0)")
    starts = {role: _revolution_starts(ds, t0, t1, role) for role, ds in resampled.items()}
    n_rev = min(s.size - 1 for s in starts.values())
    if n_rev < 1:
        short = min(starts, key=lambda r: starts[r].size)
        raise InputError(f"{_name(records[short], short)}: the window ({t0:g}, {t1:g}) s holds no whole "
                         "revolution; use a longer record or window")
    aligned, windows = {}, {}
    for role, ds in resampled.items():
        i0, i1 = int(starts[role][0]), int(starts[role][n_rev])
        exact = ds.isel(time=slice(i0, i1))
        pad_lo = 1 if ("rotor_angle" in ds.variables and i0 > 0) else 0
        pad_hi = 1 if ("rotor_angle" in ds.variables and i1 < ds.sizes["time"]) else 0
        padded = ds.isel(time=slice(i0 - pad_lo, i1 + pad_hi))
        aligned[role] = (exact, padded)
        t = exact["time"].values
        windows[role] = [float(t[0]), float(t[-1])]
    options = {
        "window_requested_s": None if window is None else [t0, t1],
        "settle_s": float(settle) if window is None else None,
        "window_s": windows,
        "n_revolutions": int(n_rev),
        "sample_rate_hz": float(fs),
        "resampled": {role: ds.attrs.get("resampling") for role, ds in resampled.items()
                      if "resampling" in ds.attrs},
        "kind": {role: str(records[role].attrs.get("kind", "")) for role in resampled},
        # what a synthetic recording says about how it was made (its ``synthetic`` property): the
        # report's header names it, so that nobody takes it for a measurement
        "synthetic": {role: str(records[role].attrs["synthetic"]) for role in resampled
                      if str(records[role].attrs.get("synthetic", "")).startswith("yes")},
        "quality_flags": {role: _flag_counts(records[role]) for role in resampled},
        "phase_reference": {role: ("rotor_angle" if "rotor_angle" in ds.variables else "window start")
                            for role, ds in resampled.items()},
        "speed_rpm": {role: _speed_rpm(ex) for role, (ex, _) in aligned.items()},
    }
    return aligned, options


def _flag_counts(ds) -> dict:
    """Non-zero quality-flag counts of a measured record, ``{channel: {flag: count}}`` (from the
    ``quality_flags`` JSON attr that calibration.to_displacement writes; {} when absent)."""
    try:
        flags = json.loads(ds.attrs.get("quality_flags") or "{}")
    except (TypeError, ValueError):
        return {}
    out = {}
    for channel, entry in flags.items() if isinstance(flags, dict) else ():
        counts = {flag: item["count"] for flag, item in (entry.items() if isinstance(entry, dict) else ())
                  if isinstance(item, dict) and item.get("count")}
        if counts:
            out[channel] = counts
    return out


def _speed_rpm(ds) -> float:
    if "rotor_angle" in ds.variables:
        a = np.asarray(ds["rotor_angle"].values, float)
        t = np.asarray(ds["time"].values, float)
        # whole revolutions: angle(t_last + dt) - angle(t0) = 2 pi n; use the slope over the samples
        return float(np.polyfit(t - t[0], a, 1)[0] * 60.0 / (2 * math.pi))
    return float(ds.attrs["speed_rpm"])


def _warn_speed_mismatch(aligned) -> None:
    speeds = {role: _speed_rpm(ex) for role, (ex, _) in aligned.items()}
    ref = speeds["measured"]
    for role, s in speeds.items():
        if abs(s / ref - 1.0) > SPEED_MISMATCH:
            warnings.warn(f"{_name(aligned[role][0], role)}: {role} speed {s:.6g} r/min differs from the "
                          f"measured {ref:.6g} r/min by more than {SPEED_MISMATCH:.0%}",
                          DataQualityWarning, stacklevel=3)


def _revolution_speeds(ds):
    """(mid-times [s], speeds [r/min]) of the whole revolutions of a record with ``rotor_angle``, else None."""
    if "rotor_angle" not in ds.variables:
        return None
    revs = revolutions(ds)
    t = np.asarray(ds["time"].values, float)
    a = np.asarray(ds["rotor_angle"].values, float)
    i0 = revs["start_index"].values - int(np.searchsorted(t, t[0]))
    i1 = np.minimum(revs["stop_index"].values - int(np.searchsorted(t, t[0])), t.size - 1)
    ok = i1 > i0
    i0, i1 = i0[ok], i1[ok]
    return 0.5 * (t[i0] + t[i1]), (a[i1] - a[i0]) / (t[i1] - t[i0]) * 60.0 / (2 * math.pi)


def _warn_speed_profile(aligned) -> None:
    """Warn when a measured record's speed varies and its simulation does not follow it (a run-up compared
    with a constant-speed run): their speeds at the same instants differ by more than SPEED_PROFILE_MISMATCH."""
    for meas_role, sim_role in (("measured", "simulated"), ("baseline_measured", "baseline_simulated")):
        if meas_role not in aligned or sim_role not in aligned:
            continue
        meas, sim = aligned[meas_role][1], aligned[sim_role][1]  # padded: every whole revolution has its ends
        measured = _revolution_speeds(meas)
        if measured is None or measured[1].size < 2:
            continue
        t_m, n_m = measured
        simulated = _revolution_speeds(sim)
        if simulated is None or simulated[1].size < 2:
            n_s = np.full(n_m.shape, _speed_rpm(sim))
        else:
            n_s = np.interp(t_m, *simulated)
        deviation = float(np.max(np.abs(n_s / n_m - 1.0)))
        if deviation <= SPEED_PROFILE_MISMATCH:
            continue
        spread = (n_m.max() - n_m.min()) / n_m.mean()
        how = ("ran through another speed profile" if sim.attrs.get("speed_profile")
               else f"ran at a constant {float(np.mean(n_s)):.6g} r/min (no speed profile)")
        warnings.warn(f"{_name(meas, meas_role)}: the {meas_role} speed varies from {n_m.min():.6g} to {n_m.max():.6g} "
                      f"r/min ({spread:.1%}) over the compared revolutions but the {sim_role} record {how}: up to "
                      f"{deviation:.1%} apart, more than {SPEED_PROFILE_MISMATCH:.0%}; simulate through the "
                      "measured speed (simulate_matched follows it by default)", DataQualityWarning, stacklevel=3)


def _warn_constant_channels(aligned) -> None:
    """A channel holding one value over the window (a dead or railed probe, a zeroed record) has no
    vibration: its relative differences are infinite or undefined -- say so rather than let them pass."""
    for role, (ex, _) in aligned.items():
        x = np.asarray(ex["displacement"].values, dtype=float)
        flat = np.ptp(x, axis=0) == 0
        if flat.any():
            names = [f"{p}.{a}" for (i, p) in enumerate(ex["plane"].values) for (j, a) in enumerate(ex["axis"].values)
                     if flat[i, j]]
            warnings.warn(f"{_name(ex, role)}: {role} channel(s) {', '.join(names)} hold one constant value over the "
                          "window (dead probe?): their relative differences are infinite or undefined",
                          DataQualityWarning, stacklevel=3)
