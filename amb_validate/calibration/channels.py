"""The recording's channels against the rig: names (the file's or netCDF-safe), presence, units and the rig a channel's unit implies, their sample rate attribute.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import xarray as xr

from amb_validate.calibration.rig_file import _dimension, Probe, Rig
from amb_validate.errors import ChannelError


def _named(raw: xr.Dataset, rig: Rig | None, extra=()) -> xr.Dataset:
    """``raw`` under the names the rig file gives its channels, the other channels under their names in
    the file (``"Displacement/left_x"``, not the netCDF-safe ``"Displacement.left_x"``): a view, no copy.
    A rig may name a channel either way (:func:`amb_validate.io.find_channel`)."""
    from amb_validate.io.names import with_original_names

    return with_original_names(raw, tuple(rig.channels if rig else ()) + tuple(extra))


def _numeric_channels(raw: xr.Dataset) -> list[str]:
    return [n for n in raw.data_vars if np.issubdtype(raw[n].dtype, np.number) and raw[n].ndim == 1]


def _check_channels(raw: xr.Dataset, rig: Rig, source: str) -> None:
    missing = [c for c in rig.channels if c not in raw.data_vars]
    status = str(raw.attrs.get("file_status", ""))
    if missing and status.startswith("truncated"):
        # the reader names the channels a truncated file lost: say so instead of "absent"
        lost = [m for m in missing if repr(m) in status]
        if lost:
            raise ChannelError(f"{source}: the file is truncated and channel(s) {', '.join(map(repr, lost))} "
                               f"of rig {rig.label} lost all their samples; nothing to calibrate")
    if missing:
        present = ", ".join(repr(n) for n in raw.data_vars) or "none"
        raise ChannelError(
            f"{source}: rig {rig.label} names channel(s) absent from the file: "
            f"{', '.join(repr(m) for m in missing)}; the file has: {present}"
        )


def _channel_unit(raw: xr.Dataset, probe: Probe, rig: Rig, source: str) -> tuple[str, str, float]:
    """(unit, dimension, factor) of a probe's channel: ``"voltage"`` with V per channel unit, or
    ``"length"`` (a displacement channel, e.g. a DAQmx custom scale in µm) with m per channel unit.

    The unit is the file's (``units`` attr), else the rig's ``unit`` for the probe, else volts for a
    probe with a sensitivity.  A file and a rig that disagree, a unit that is neither, a volts channel
    without a sensitivity and a length channel with one are refused (a silently wrong displacement
    otherwise).
    """
    from amb_validate.units import normalise_unit, to_si

    name = probe.channel
    file_unit = str(raw[name].attrs.get("units", ""))
    if file_unit == "counts":
        file_unit = str(raw[name].attrs.get("scaled_units", ""))
    if file_unit and probe.unit and normalise_unit(file_unit) != normalise_unit(probe.unit):
        raise ChannelError(f"{source}: channel {name!r} is in {file_unit!r}, but rig {rig.label} says {probe.unit!r}")
    unit = file_unit or probe.unit
    if not unit:
        if probe.is_displacement:
            raise ChannelError(f"{source}: channel {name!r} has no unit and rig {rig.label} gives no sensitivity "
                               "for it (a displacement channel): say its unit in the rig, e.g. unit = \"um\"")
        return "V", "voltage", 1.0  # no unit: the volts the probe's sensitivity converts
    dimension = _dimension(unit)
    if dimension == "voltage" and probe.is_displacement:
        raise ChannelError(f"{source}: channel {name!r} is in {unit!r}, but rig {rig.label} gives no sensitivity "
                           "for it (a displacement channel): add the probe's sensitivity and zero_gap_voltage")
    if dimension == "length" and not probe.is_displacement:
        raise ChannelError(f"{source}: channel {name!r} is already in {unit!r} (a displacement channel), but rig "
                           f"{rig.label} converts it as probe volts: remove sensitivity and zero_gap_voltage from "
                           "its probe (a displacement channel needs channel, plane, axis, angle and sign only)")
    if dimension not in ("voltage", "length"):
        raise ChannelError(f"{source}: channel {name!r} is in {unit!r}, neither volts nor a length: not a "
                           f"displacement probe (rig {rig.label})")
    return normalise_unit(unit), dimension, to_si(1.0, unit, dimension)


def _channel_rig(raw: xr.Dataset, rig: Rig, source: str) -> Rig:
    """The rig with every probe expressed in its channel's own unit (:func:`_channel_unit`):
    ``sensitivity`` in channel units per metre, ``zero_gap_voltage`` and ``linear_range`` in channel
    units, ``unit`` the channel's unit, so that the volts arithmetic (:func:`_rotate`, the flags) serves
    mV and µm channels unchanged.  The keyphasor's threshold is in V: its channel must be in volts when
    a threshold or hysteresis is given."""
    probes = []
    for p in rig.probes:
        unit, dimension, factor = _channel_unit(raw, p, rig, source)
        if dimension == "voltage":
            sensitivity, zero = p.sensitivity * factor, p.zero_gap_voltage / factor
        else:
            sensitivity, zero = 1.0 / factor, p.zero_offset / factor
        scale = 1.0 / factor
        linear = (p.linear_range[0] * scale, p.linear_range[1] * scale) if p.linear_range else None
        probes.append(dataclasses.replace(p, sensitivity=sensitivity, zero_gap_voltage=zero, linear_range=linear,
                                          zero_offset=0.0, unit=unit))
    kp = rig.keyphasor
    if kp is not None and (kp.threshold is not None or kp.hysteresis is not None):
        units = str(raw[kp.channel].attrs.get("units", ""))
        if units not in ("V", "", "counts"):
            raise ChannelError(f"{source}: keyphasor channel {kp.channel!r} is in {units!r}, but rig {rig.label} "
                               "gives its threshold in V; record it in V or drop threshold/hysteresis (automatic)")
    return dataclasses.replace(rig, probes=tuple(probes))


def _attr_rate(var) -> float | None:
    """The variable's ``sample_rate`` attr [Hz] if it is a positive finite number."""
    try:
        rate = float(var.attrs.get("sample_rate"))
    except (TypeError, ValueError):
        return None
    return rate if math.isfinite(rate) and rate > 0 else None
