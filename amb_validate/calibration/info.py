"""What ``amb-validate info`` reports about a file (:func:`file_info`; JSON keys in docs/info_json.md).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import xarray as xr

from amb_validate import speed as _speed
from amb_validate.calibration.channels import _attr_rate, _channel_rig, _check_channels, _named, _numeric_channels
from amb_validate.calibration.flags import _add_air_gap_flags, _channel_volts, _flags_of, _warn_flags
from amb_validate.calibration.keyphasor import check_keyphasor_speed, speed_from_metadata, warn_speed_contradiction
from amb_validate.calibration.probes import _rotate, _sample_rate
from amb_validate.calibration.rig_file import Rig
from amb_validate.errors import ChannelError, DataQualityWarning


INFO_SCHEMA = "amb-validate-info/1"


def _finite_or_none(value) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def _time_base(raw: xr.Dataset, dim: str, first_channel: str) -> dict:
    n = int(raw.sizes[dim])
    rate = None
    if dim in raw.coords:
        rate = _finite_or_none(_sample_rate(raw, first_channel, np.asarray(raw[dim].values, dtype=float)))
    else:
        rate = _attr_rate(raw[first_channel])
    duration = n / rate if rate else None
    if rate is None and dim in raw.coords and n >= 2:  # non-uniform measured times: their span
        t = np.asarray(raw[dim].values, dtype=float)
        duration = _finite_or_none(t[-1] - t[0])
    return {"dim": dim, "samples": n, "sample_rate": rate, "duration": duration}


def _roles(rig: Rig | None) -> dict[str, str]:
    if rig is None:
        return {}
    roles = {p.channel: f"{p.plane}/{p.axis}" for p in rig.probes}
    if rig.keyphasor:
        roles[rig.keyphasor.channel] = "keyphasor"
    return roles


def file_info(raw: xr.Dataset, rig: Rig | None = None) -> dict:
    """Summary of a raw recording (what ``amb-validate info`` prints); JSON-ready (no NaN, only
    str/int/float/bool/None/lists/dicts).  Keys are documented in ``docs/info_json.md``.

    Parameters
    ----------
    raw : xarray.Dataset
        From :func:`amb_validate.io.read`.
    rig : Rig, optional
        Channels must exist (ChannelError otherwise); gives channel roles, the DAQ range, the probes'
        linear ranges for the flags, and the speed from the keyphasor.

    Returns
    -------
    dict
        See ``docs/info_json.md``.
    """
    source = str(raw.attrs.get("source_file", "<dataset>"))
    channel_rig = None
    variables = list(raw.data_vars)
    raw = _named(raw, rig)
    variable_of = dict(zip(raw.data_vars, variables))  # a rename keeps the order of the variables
    if rig is not None:
        _check_channels(raw, rig, source)
        channel_rig = _channel_rig(raw, rig, source)
    names = _numeric_channels(raw)
    roles = _roles(rig)
    channels, flags, bases = [], {}, {}
    keyphasor_volts = None
    probe_volts = {}
    for name in names:
        var = raw[name]
        loaded = _channel_volts(raw, name, source)  # loads a lazy channel once for min/max and flags
        volts = loaded[0]
        finite = volts[np.isfinite(volts)] if not np.isfinite(volts).all() else volts
        dim = var.dims[0]
        if dim not in bases:
            bases[dim] = _time_base(raw, dim, name)
        rate = _attr_rate(var) or bases[dim]["sample_rate"]
        channels.append({
            "name": name,
            "variable": variable_of.get(name, name),
            "units": str(var.attrs.get("units", "")),
            "role": roles.get(name),
            "time_dim": dim,
            "samples": int(var.size),
            "sample_rate": rate,
            "min": float(finite.min()) if finite.size else None,
            "max": float(finite.max()) if finite.size else None,
        })
        flags[name] = _flags_of(raw, name, loaded, channel_rig)
        if rig is not None and rig.keyphasor and name == rig.keyphasor.channel:
            keyphasor_volts = (volts, dim)
        if rig is not None and name in {p.channel for p in rig.probes}:
            probe_volts[name] = (volts, dim)
    if rig is not None and len({(v.size, dim) for v, dim in probe_volts.values()}) == 1:
        # the shaft position itself: beyond the air gap it cannot be (a unit typo in the rig)
        n = next(iter(probe_volts.values()))[0].size
        _add_air_gap_flags(flags, _rotate(channel_rig, {k: v for k, (v, _) in probe_volts.items()}, n), rig)
        _warn_flags(source, {name: {"samples": entry["samples"], "beyond_air_gap": entry["beyond_air_gap"]}
                             for name, entry in flags.items() if "beyond_air_gap" in entry}, stacklevel=2)

    main = bases.get("time") or (max(bases.values(), key=lambda b: b["samples"]) if bases else
                                 {"samples": 0, "sample_rate": None, "duration": None})
    speed_rpm, speed_source, revolutions, speed_range = None, None, None, None
    if keyphasor_volts is not None:
        kp = rig.keyphasor
        volts, dim = keyphasor_volts
        if dim in raw.coords:
            time = np.asarray(raw[dim].values, dtype=float)
        elif main["sample_rate"]:
            time = np.arange(volts.size) / main["sample_rate"]
        else:
            time = None
        events = (np.zeros(0) if time is None else
                  _speed.keyphasor_events(volts, time, kp.threshold, kp.edge,
                                          hysteresis=kp.hysteresis, min_interval=kp.min_interval))
        irregular = None
        if events.size >= 2:
            try:
                _speed.check_revolution_periods(events)
                check_keyphasor_speed(source, kp.channel, _speed.mean_speed_rpm(events),
                                      _speed.speed_from_events(events))
            except ChannelError as exc:
                irregular = str(exc).removeprefix(f"{source}: ")
        if time is None:
            warnings.warn(f"{source}: keyphasor channel {kp.channel!r}: the file gives no time base "
                          "(no wf_increment), so no speed", DataQualityWarning, stacklevel=2)
        elif irregular:
            warnings.warn(f"{source}: {irregular}; no speed from the keyphasor", DataQualityWarning, stacklevel=2)
        elif events.size >= 2:
            speed_rpm, speed_source, revolutions = _speed.mean_speed_rpm(events), "keyphasor", int(events.size - 1)
            speed_range = _speed_range(_speed.speed_from_events(events))
            warn_speed_contradiction(raw, speed_rpm, revolution_rpm=_speed.speed_from_events(events))
        else:
            warnings.warn(f"{source}: keyphasor channel {kp.channel!r}: {events.size} event(s) found, no speed "
                          "(check threshold/edge in the rig file)", DataQualityWarning, stacklevel=2)
    if speed_rpm is None:
        speed_rpm = speed_from_metadata(raw)
        speed_source = "metadata" if speed_rpm is not None else None

    synthetic = raw.attrs.get("synthetic")
    return {
        "schema": INFO_SCHEMA,
        "file": source,
        "format": str(raw.attrs.get("format", "")) or None,
        "file_status": str(raw.attrs.get("file_status", "")) or None,
        "start_time": str(raw.attrs["start_time"]) if raw.attrs.get("start_time") else None,
        "synthetic": None if synthetic is None else str(synthetic),
        "samples": main["samples"],
        "sample_rate": main["sample_rate"],
        "duration": main["duration"],
        "units": sorted({c["units"] for c in channels}),
        "time_bases": list(bases.values()),
        "channels": channels,
        "quality_flags": flags,
        "speed_rpm": speed_rpm,
        "speed_source": speed_source,
        "revolutions": revolutions,
        **(speed_range or {"speed_first_rpm": None, "speed_last_rpm": None, "speed_min_rpm": None,
                           "speed_max_rpm": None, "speed_kind": None}),
        "rig": None if rig is None else {"file": rig.path or None, "sha256": rig.sha256 or None, "name": rig.name,
                                         "source": rig.source or None},
    }


#: relative change of the per-revolution speed over a record below which it is "constant speed"
#: (the run-up analysis' amb_validate.runup.CONSTANT_SPEED)
CONSTANT_SPEED = 0.01


def _speed_range(per_rev) -> dict | None:
    """First, last, lowest and highest per-revolution speed [r/min] and what the record is: ``"constant
    speed"``, ``"run-up"`` or ``"coast-down"`` (first and last revolution apart by more than
    :data:`CONSTANT_SPEED` of the mean; ``"varying speed"`` when they agree but the speed wanders)."""
    v = np.asarray(per_rev, dtype=float)
    if v.size == 0:
        return None
    mean = float(np.mean(v))
    change = (v[-1] - v[0]) / mean
    spread = (v.max() - v.min()) / mean
    kind = ("run-up" if change > CONSTANT_SPEED else "coast-down" if change < -CONSTANT_SPEED
            else "varying speed" if spread > 4 * CONSTANT_SPEED else "constant speed")
    return {"speed_first_rpm": float(v[0]), "speed_last_rpm": float(v[-1]), "speed_min_rpm": float(v.min()),
            "speed_max_rpm": float(v.max()), "speed_kind": kind}
