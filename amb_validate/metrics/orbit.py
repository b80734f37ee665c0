"""Shaft-centre orbits: mean position (gravity sag), raw bounds, the 1X-filtered orbit as an ellipse,
and all of these per revolution.

Frame and sense of rotation follow DESIGN.md: x, y as in the paper (gravity towards -x and -y), the
shaft turns from +x towards +y, and ``rotor_angle`` increases with the rotation.  "Forward" whirl is an
orbit traversed in the same sense (+x -> +y).

The 1X orbit is referenced to the keyphasor when the Dataset has ``rotor_angle``; otherwise the shaft
angle is taken as ``2 pi f (t - t_start)`` from ``speed_rpm`` (the ellipse shape, size and whirl are
then still right, the phases are relative to the window start).  Phase convention: see
:mod:`amb_validate.metrics._orders` (``x = A cos(phi - theta)``, positive theta = lag).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from amb_validate.metrics._common import prepare, revolution_chunks, revolution_reduce
from amb_validate.metrics._orders import (
    ELLIPSE_ATTRS,
    amplitude_phase,
    ellipse,
    fit_1x_per_revolution,
    fit_orders,
    synthesize,
    xy_index,
)

__all__ = [
    "mean_position",
    "orbit_bounds",
    "ellipse_1x",
    "orbit_1x",
    "orbit_per_revolution",
]


def mean_position(ds, window=None, **kw) -> xr.DataArray:
    """Time-averaged shaft position per probe over the window (the static sag under gravity plus any
    probe offset) [m].

    Returns
    -------
    xarray.DataArray (plane, axis)
        Arithmetic mean of the samples [m].  Use a window of whole revolutions (or
        :func:`orbit_per_revolution`) if the 1X motion must not bias it: over a partial revolution the
        mean is off by up to ``A / (pi * n_rev)`` for a 1X amplitude ``A``.
    """
    rec = prepare(ds, window, **kw)
    out = rec.probes_like(rec.cols.mean(axis=1))
    out.attrs.update(units="m", long_name="mean shaft position")
    return out


def orbit_bounds(ds, window=None, **kw) -> xr.Dataset:
    """Raw orbit bounds per probe: ``min``, ``max`` and ``mean`` of the displacement [m] (plane, axis)."""
    rec = prepare(ds, window, **kw)
    out = xr.Dataset(
        {
            "min": rec.probes_like(rec.cols.min(axis=1)),
            "max": rec.probes_like(rec.cols.max(axis=1)),
            "mean": rec.probes_like(rec.cols.mean(axis=1)),
        }
    )
    for v in out.data_vars:
        out[v].attrs["units"] = "m"
    return out


def _ellipse_dataset(rec, mean, phasor, leading=()) -> xr.Dataset:
    """Per-channel mean / phasor arrays (..., n_channel) -> Dataset with amplitude, phase and ellipse."""
    mean = rec.as_probes(mean)
    phasor = rec.as_probes(phasor)
    ix, iy = xy_index(rec, "the 1X orbit")
    amp, theta = amplitude_phase(phasor)
    dims = tuple(d for d, _ in leading) + ("plane",)
    coords = {d: c for d, c in leading}
    coords["plane"] = list(rec.planes)
    out = xr.Dataset(
        {
            "mean_position": rec.dims_like(mean, leading),
            "amplitude_1x": rec.dims_like(amp, leading),
            "phase_1x": rec.dims_like(theta, leading),
        },
        coords=coords,
    )
    for name, values in ellipse(phasor[..., ix], phasor[..., iy]).items():
        out[name] = (dims, values)
        out[name].attrs.update(ELLIPSE_ATTRS[name])
    out["mean_position"].attrs["units"] = "m"
    out["amplitude_1x"].attrs.update(units="m", long_name="1X amplitude, zero-to-peak")
    out["phase_1x"].attrs.update(units="rad", long_name="1X phase lag: x = A cos(phi - phase)")
    out.attrs["phase_reference"] = rec.phase_reference
    return out


def ellipse_1x(ds, window=None, **kw) -> xr.Dataset:
    """1X-filtered orbit per plane, as an ellipse, from a least-squares fit over whole revolutions.

    Returns
    -------
    xarray.Dataset
        ``mean_position``, ``amplitude_1x`` [m] (zero-to-peak), ``phase_1x`` [rad] (plane, axis);
        per plane: ``semi_major``, ``semi_minor`` [m], ``tilt`` [rad] (major axis from +x towards +y,
        in (-pi/2, pi/2]), ``whirl`` ("forward" | "backward" | "line"), ``forward_radius``,
        ``backward_radius`` [m] (the +1X / -1X full-spectrum lines), ``mark_x``, ``mark_y`` [m] (the
        orbit point at the keyphasor mark, about the mean).  Attrs ``speed_hz``, ``n_revolutions``,
        ``phase_reference``.
    """
    rec = prepare(ds, window, **kw)
    mean, phasors, b = fit_orders(rec, [1.0])
    out = _ellipse_dataset(rec, mean, phasors[0])
    out.attrs.update(speed_hz=rec.speed_hz, n_revolutions=int(b.shape[0] - 1))
    return out


def orbit_1x(ds, window=None, **kw) -> xr.DataArray:
    """The 1X-filtered displacement ``mean + A cos(phi - theta)`` on the samples of the window
    (time, plane, axis) [m], e.g. to plot the filtered orbit over the raw one."""
    rec = prepare(ds, window, **kw)
    mean, phasors, _ = fit_orders(rec, [1.0])
    filt = synthesize(rec, [1.0], mean, phasors)  # (n_channel, n)
    out = rec.probes_like(filt.T, leading=(("time", rec.time),))
    out.attrs.update(units="m", long_name="1X-filtered displacement", phase_reference=rec.phase_reference)
    return out


def _smax_per_revolution(rec, b, mean_rev) -> np.ndarray:
    """Max distance from the revolution's own mean position, per revolution and plane (n_rev, n_plane)."""
    ix, iy = xy_index(rec, "S_max")
    mean_rev = rec.as_probes(mean_rev)  # (n_rev, n_plane, n_axis)
    out = np.empty((b.shape[0] - 1, len(rec.planes)))
    for r0, r1 in revolution_chunks(b):
        lengths = np.diff(b[r0 : r1 + 1])
        sl = slice(int(b[r0]), int(b[r1]))
        for p in range(len(rec.planes)):
            dx = rec.row(p, ix)[sl] - np.repeat(mean_rev[r0:r1, p, ix], lengths)
            dy = rec.row(p, iy)[sl] - np.repeat(mean_rev[r0:r1, p, iy], lengths)
            out[r0:r1, p] = np.maximum.reduceat(np.hypot(dx, dy), b[r0:r1] - b[r0])
    return out


def orbit_per_revolution(ds, window=None, **kw) -> xr.Dataset:
    """Orbit metrics of every whole revolution (along a ``revolution`` dim).

    Revolutions as in :func:`amb_validate.metrics.ptp.peak_to_peak_per_revolution` (keyphasor to
    keyphasor with ``rotor_angle``, else blocks of ``fs / f`` samples).  Each revolution gets its own
    3-parameter least-squares 1X fit.

    Returns
    -------
    xarray.Dataset
        Everything :func:`ellipse_1x` returns, with a leading ``revolution`` dim, plus
        ``min``, ``max``, ``ptp`` (revolution, plane, axis) [m], ``smax`` (revolution, plane) [m]
        (distance from that revolution's mean position) and ``revolution_start`` (revolution) [s].
    """
    rec = prepare(ds, window, **kw)
    mean, phasor, b = fit_1x_per_revolution(rec)
    n_rev = b.shape[0] - 1
    lead = (("revolution", np.arange(n_rev)),)
    out = _ellipse_dataset(rec, mean, phasor, lead)
    lo = rec.as_probes(revolution_reduce(np.minimum, rec.cols, b))
    hi = rec.as_probes(revolution_reduce(np.maximum, rec.cols, b))
    out["min"] = rec.dims_like(lo, lead)
    out["max"] = rec.dims_like(hi, lead)
    out["ptp"] = rec.dims_like(hi - lo, lead)
    out["smax"] = (("revolution", "plane"), _smax_per_revolution(rec, b, mean))
    out["revolution_start"] = ("revolution", rec.time[b[:-1]])
    for v in ("min", "max", "ptp", "smax"):
        out[v].attrs["units"] = "m"
    out["revolution_start"].attrs["units"] = "s"
    out.attrs.update(speed_hz=rec.speed_hz, n_revolutions=int(n_rev))
    return out
