"""Probe volts (or channels already in µm/mm) to shaft displacement in the rotor frame: the common time base, the rotation of each plane's probe pair, the keyphasor's shaft angle (:func:`to_displacement`), and :func:`read_displacement`, which calibrates int16 DAQmx codes straight from the file when it can.
"""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import xarray as xr

from amb_validate import speed as _speed
from amb_validate.calibration.channels import _attr_rate, _channel_rig, _check_channels, _named
from amb_validate.calibration.codes import _codes_usable, _load_codes
from amb_validate.calibration.flags import _add_air_gap_flags, _channel_volts, _flags_of, _warn_flags
from amb_validate.calibration.keyphasor import (
    check_keyphasor_speed,
    speed_from_metadata,
    speed_outside_range,
    warn_speed_contradiction,
)
from amb_validate.calibration.rig_file import AXES, load_rig, Rig
from amb_validate.errors import ChannelError, DataQualityWarning, InputError, RigError


def _common_time(raw: xr.Dataset, names, rig: Rig, source: str) -> tuple[str, np.ndarray]:
    """The shared time dimension of ``names``; RigError if they sit on different time bases."""
    dims = {}
    for n in names:
        var = raw[n]
        if var.ndim != 1:
            raise ChannelError(f"{source}: channel {n!r} has dims {var.dims}, expected one time dimension")
        dims[n] = (var.dims[0], var.size)
    if len(set(dims.values())) > 1:
        listing = "; ".join(f"{n!r}: {d} ({size} samples)" for n, (d, size) in dims.items())
        raise RigError(f"{source}: rig {rig.label}: channels are on different time bases: {listing}")
    dim = next(iter(dims.values()))[0]
    if dim in raw.coords:
        time = np.asarray(raw[dim].values, dtype=float)
    else:  # no coordinate: fall back to sample_rate
        rate = _attr_rate(raw[names[0]])
        if rate is None:
            raise ChannelError(f"{source}: channel {names[0]!r} has neither a time coordinate nor a sample_rate")
        time = np.arange(raw[names[0]].size) / rate
    return dim, time


def _sample_rate(raw: xr.Dataset, name: str, time: np.ndarray) -> float:
    rate = raw[name].attrs.get("sample_rate")
    try:
        rate = float(rate)
    except (TypeError, ValueError):
        rate = math.nan
    if math.isfinite(rate) and rate > 0:
        return rate
    if time.size >= 2 and time[-1] > time[0]:
        mean_rate = (time.size - 1) / (time[-1] - time[0])
        steps = np.diff(time)
        # measured, non-uniform times (an irregular LVM X column) have no sample rate: NaN, not their mean
        if np.max(np.abs(steps * mean_rate - 1.0)) <= 1e-6:
            return mean_rate
    return math.nan


#: samples per block in _rotate: a block's temporaries (2 x 256 KiB) stay in the CPU cache
_ROTATE_BLOCK = 1 << 15


def _rotate_term(k: float, channel, zero_gap: float) -> tuple:
    """``(coefficient, samples, offset)`` with ``k * (V - zero_gap) = coefficient * (samples - offset)``.

    ``channel`` is the probe's volts, or ``(codes, (slope, intercept))`` for raw converter codes with
    ``V = slope * code + intercept``: then ``k * (V - V0) = k * slope * (code - (V0 - intercept) / slope)``,
    so each block converts its int codes to float in cache and no volts array is ever made.
    """
    if isinstance(channel, tuple):
        codes, (slope, intercept) = channel
        return k * slope, codes, (zero_gap - intercept) / slope
    return k, channel, zero_gap


def _rotate(rig: Rig, volts: dict, n: int) -> np.ndarray:
    """displacement[time, plane, axis] [m] from the probe voltages (vectorised, NaN stays NaN).

    ``volts[channel]`` is an array [V] or ``(int codes, (slope, intercept))`` (see :func:`_rotate_term`).

    Each output series is ``sum_j c_j * (V_j - V0_j)`` with ``c_j = M[axis, j] * sign_j / S_j`` (M from
    :meth:`Rig.inverse_projection`); a zero coefficient drops its term, so a NaN in the other probe does
    not leak across.  Work goes block by block over time (a Python loop over ~n/32768 blocks, numpy
    inside) so that the temporaries stay in cache: memory traffic is one read of every channel and one
    write of the output.  The array is filled plane-major (each series contiguous) and returned as a
    (time, plane, axis) view.
    """
    planes = rig.planes
    out = np.empty((len(planes), 2, n), dtype=float)
    series = []  # (row, [(coefficient, volts, zero-gap voltage), ...])
    for ip, plane in enumerate(planes):
        pair = (rig.probe(plane, "x"), rig.probe(plane, "y"))
        m = rig.inverse_projection(plane)
        for ia in range(2):
            terms = [_rotate_term(c * p.sign / p.sensitivity, volts[p.channel], p.zero_gap_voltage)
                     for c, p in zip(m[ia], pair) if c != 0.0]
            series.append((out[ip, ia], terms))
    scratch = np.empty(min(n, _ROTATE_BLOCK), dtype=float)
    for start in range(0, n, _ROTATE_BLOCK):
        stop = min(n, start + _ROTATE_BLOCK)
        tmp = scratch[: stop - start]
        for row, terms in series:
            part = row[start:stop]
            (k0, v0, z0), rest = terms[0], terms[1:]
            np.subtract(v0[start:stop], z0, out=part)
            part *= k0
            for k1, v1, z1 in rest:
                np.subtract(v1[start:stop], z1, out=tmp)
                tmp *= k1
                part += tmp
    return out.transpose(2, 0, 1)


def to_displacement(raw: xr.Dataset, rig: Rig, *, speed_rpm: float | None = None, warn: bool = True) -> xr.Dataset:
    """Convert a raw recording to the common data model (DESIGN.md).

    Parameters
    ----------
    raw : xarray.Dataset
        Raw channels [V] from :func:`amb_validate.io.read`.
    rig : Rig
        From :func:`load_rig`.
    speed_rpm : float, optional
        Shaft speed [r/min] given by the user; overrides the keyphasor and the file's metadata for the
        ``speed_rpm`` attr (the keyphasor still gives ``rotor_angle``).
    warn : bool
        Emit :class:`DataQualityWarning` for non-zero quality flags.

    Returns
    -------
    xarray.Dataset
        ``displacement(time, plane, axis)`` [m] in the rotor frame; ``keyphasor(time)`` [V],
        ``rotor_angle(time)`` [rad] and ``speed_per_revolution`` [r/min] when the rig names a keyphasor;
        attrs ``kind="measured"``, ``sample_rate`` [Hz], ``speed_rpm`` (if known), ``speed_source``,
        ``source_file``, ``file_status``, ``channels`` (JSON), ``calibration`` (JSON, :meth:`Rig.to_json`),
        ``quality_flags`` (JSON, :func:`quality_flags`).

    Raises
    ------
    ChannelError
        The rig names channels absent from the file (lists the missing and the present ones), a rig
        channel is declared in units other than V, or the keyphasor gives fewer than 2 events.
    RigError
        The rig's channels are on different time bases / have different lengths.
    """
    return _to_displacement(raw, rig, speed_rpm, warn, from_codes=False, stacklevel=3)


def _to_displacement(raw: xr.Dataset, rig: Rig, speed_rpm, warn: bool, *, from_codes: bool,
                     stacklevel: int) -> xr.Dataset:
    """:func:`to_displacement`; ``from_codes``: every rig channel holds raw codes with a linear NI scale
    chain (:func:`_plain_code_scale`) and the probes are calibrated from the codes.  ``stacklevel`` of
    the warnings is that of the public caller (which calls this directly)."""
    source = str(raw.attrs.get("source_file", "<dataset>"))
    raw = _named(raw, rig)
    _check_channels(raw, rig, source)
    probe_names = [p.channel for p in rig.probes]
    dim, time = _common_time(raw, list(rig.channels), rig, source)
    n = time.size

    channel_rig = _channel_rig(raw, rig, source)
    if from_codes:
        volts, flags = _load_codes(raw, channel_rig)
    else:
        loaded = {name: _channel_volts(raw, name, source) for name in rig.channels}  # each read once (lazy files)
        volts = {name: item[0] for name, item in loaded.items()}
        flags = {name: _flags_of(raw, name, item, channel_rig) for name, item in loaded.items()}

    displacement = _rotate(channel_rig, volts, n)
    _add_air_gap_flags(flags, displacement, rig)
    if warn:
        _warn_flags(source, flags, stacklevel=stacklevel + 1)
    data_vars = {
        "displacement": (("time", "plane", "axis"), displacement, {"units": "m", "long_name": "shaft displacement, rotor frame"}),
    }
    attrs = {
        "kind": "measured",
        "source_file": source,
        "format": str(raw.attrs.get("format", "")),
        "file_status": str(raw.attrs.get("file_status", "")),
        "sample_rate": _sample_rate(raw, probe_names[0], time),
        "channels": json.dumps({f"{p.plane}/{p.axis}": p.channel for p in rig.probes}
                               | ({"keyphasor": rig.keyphasor.channel} if rig.keyphasor else {})),
        "calibration": rig.to_json(),
        "quality_flags": json.dumps(flags),
    }
    if "start_time" in raw.attrs:
        attrs["start_time"] = str(raw.attrs["start_time"])
    if "synthetic" in raw.attrs:  # netCDF has no booleans: keep the truth value as 0/1
        synthetic = raw.attrs["synthetic"]
        attrs["synthetic"] = int(synthetic) if isinstance(synthetic, (bool, np.bool_)) else synthetic

    speed_source, rpm = None, None
    if rig.keyphasor:
        kp = rig.keyphasor
        signal = volts[kp.channel]
        try:  # speed.py works on signals: the file and the channel are named here
            events = _speed.keyphasor_events(signal, time, kp.threshold, kp.edge,
                                             hysteresis=kp.hysteresis, min_interval=kp.min_interval)
            if events.size < 2:
                raise ChannelError(f"keyphasor: {events.size} event(s) found, at least 2 are needed (check threshold/edge)")
            angle = _speed.rotor_angle_from_events(events, time)
        except ChannelError as exc:
            problem = str(exc).removeprefix("keyphasor: ")
            raise ChannelError(f"{source}: keyphasor channel {kp.channel!r}: {problem} (rig {rig.path or '<rig>'})") from None
        data_vars["keyphasor"] = ("time", signal, {"units": "V", "channel": kp.channel})
        data_vars["rotor_angle"] = ("time", angle,
                                    {"units": "rad", "long_name": "unwrapped shaft angle, 0 mod 2π at the keyphasor event"})
        data_vars["keyphasor_event_time"] = ("keyphasor_event", events, {"units": "s"})
        data_vars["speed_per_revolution"] = ("revolution", _speed.speed_from_events(events), {"units": "r/min"})
        rpm, speed_source = _speed.mean_speed_rpm(events), "keyphasor"
        check_keyphasor_speed(source, kp.channel, rpm, data_vars["speed_per_revolution"][1])
        if warn:
            warn_speed_contradiction(raw, rpm, revolution_rpm=data_vars["speed_per_revolution"][1],
                                     stacklevel=stacklevel)
    if speed_rpm is not None:
        try:
            given = float(speed_rpm)
        except (TypeError, ValueError):
            given = math.nan
        if not (math.isfinite(given) and given > 0):
            raise InputError(f"{source}: speed_rpm must be a positive number of r/min, got {speed_rpm!r}")
        problem = speed_outside_range(given, "the given speed")
        if problem is not None:
            raise InputError(f"{source}: {problem}")
        if rpm is not None and abs(given - rpm) > 0.01 * rpm:
            warnings.warn(f"{source}: the given speed {given:g} r/min differs from the keyphasor's {rpm:.6g} r/min by more than 1 %",
                          DataQualityWarning, stacklevel=stacklevel)
        rpm, speed_source = given, "argument"
    if rpm is None:
        rpm = speed_from_metadata(raw)
        speed_source = "metadata" if rpm is not None else None
    if rpm is not None:
        attrs["speed_rpm"] = float(rpm)
        attrs["speed_source"] = speed_source

    # reuse the raw file's time index when there is one: building a new pandas index copies 6e6 floats
    time_coord = raw.indexes[dim].rename("time") if dim in raw.indexes else ("time", time)
    coords = {"time": time_coord, "plane": list(rig.planes), "axis": list(AXES)}
    ds = xr.Dataset(data_vars, coords=coords, attrs=attrs)
    ds["time"].attrs["units"] = "s"
    return ds


def read_displacement(path, rig, *, speed_rpm: float | None = None, warn: bool = True, **read_kwargs) -> xr.Dataset:
    """Read a recording and convert it to the common data model: :func:`amb_validate.io.read` +
    :func:`to_displacement`, with the same result, faster for int16 TDMS files.

    A TDMS file is read as raw codes (``raw=True``); when every rig channel holds integer codes with an
    NI scaling to V made of linear steps only, the probes are calibrated straight from the codes (no float volts
    array: less memory and about half the time); otherwise the file is read again, scaled, and goes
    the usual way.  Other formats are read scaled.

    Parameters
    ----------
    path : str or os.PathLike
        The recording.
    rig : Rig or str or os.PathLike
        A :class:`Rig`, or a rig file for :func:`load_rig`.
    speed_rpm : float, optional
        As in :func:`to_displacement` [r/min].
    warn : bool
        As in :func:`to_displacement`.
    **read_kwargs
        Passed to :func:`amb_validate.io.read` (not ``raw``: chosen here).

    Returns
    -------
    xarray.Dataset
        As :func:`to_displacement`.

    Raises
    ------
    InputError
        What :func:`amb_validate.io.read`, :func:`load_rig` and :func:`to_displacement` raise, and
        ``raw`` given in ``read_kwargs``.
    """
    from amb_validate.io import detect_format, read

    if "raw" in read_kwargs:
        raise InputError(f"{path}: read_displacement chooses raw itself; read the file with "
                         "amb_validate.io.read(path, raw=...) and call to_displacement instead")
    if not isinstance(rig, Rig):
        rig = load_rig(rig)
    if detect_format(path) == "tdms":
        with warnings.catch_warnings(record=True) as caught:  # re-emitted below only if this read is kept
            warnings.simplefilter("always")
            raw = read(path, raw=True, **read_kwargs)
        if _codes_usable(raw, rig):
            for w in caught:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)
            try:
                return _to_displacement(raw, rig, speed_rpm, warn, from_codes=True, stacklevel=3)
            finally:
                raw.close()
        raw.close()
    raw = read(path, **read_kwargs)
    try:
        return _to_displacement(raw, rig, speed_rpm, warn, from_codes=False, stacklevel=3)
    finally:
        raw.close()
