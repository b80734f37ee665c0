"""Spectra stacked by speed: the waterfall of every probe and the full-spectrum (forward/reverse whirl) cascade of every plane.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from amb_validate.errors import InputError
from amb_validate.metrics._common import TWO_PI, prepare
from amb_validate.metrics.spectra import amplitude_spectrum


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
