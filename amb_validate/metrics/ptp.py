"""Peak-to-peak shaft displacement: over a window, per revolution, and the ISO 7919 / ISO 20816 measures.

Definitions followed (ISO 7919-1:1996 clause 3 / Annex A, carried over unchanged into ISO 20816-1:2016
Annex A, "relative shaft vibration measured with non-contacting transducers"):

* ``S_(p-p)`` -- peak-to-peak displacement measured in the direction of one transducer over the
  observation window: ``max(x) - min(x)``.  :func:`peak_to_peak` gives it per probe.
* ``S_max`` -- the maximum displacement of the shaft centre from its time-averaged mean position over
  the window, in the plane of two orthogonal transducers:
  ``S_max = max_t sqrt((x(t) - <x>)^2 + (y(t) - <y>)^2)``.  We evaluate it on the samples (the
  standard's own approximation of the continuous orbit by the measured one: with ``N`` samples per
  revolution a pure 1X orbit is underestimated by at most ``1 - cos(pi / N)``, i.e. 5e-6 relative at
  1000 samples per revolution).  :func:`smax` gives it per plane.
* ``S_(p-p)max`` -- ISO defines it as the largest peak-to-peak displacement in any direction.  We
  report it in the convention ``S_(p-p)max = 2 * S_max`` (exact for an elliptical orbit centred on the
  mean position, an upper bound otherwise) as ``s_pp_max``; the exact direction-maximised value (the
  diameter of the orbit point set) is returned alongside as ``s_pp_max_diameter``.

The robust variants (``*_robust``) replace max / min by the ``1 - q/2`` and ``q/2`` quantiles
(``q = outlier_fraction``), so a fraction ``q`` of isolated spikes (electrical glitches, probe-track
runout marks) cannot move the result; they are never silently substituted for the plain ones.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from amb_validate.errors import InputError
from amb_validate.metrics._common import prepare, revolution_bounds, revolution_reduce

__all__ = [
    "peak_to_peak",
    "peak_to_peak_robust",
    "peak_to_peak_per_revolution",
    "smax",
    "smax_robust",
]


def _check_fraction(outlier_fraction, source: str) -> float:
    q = float(outlier_fraction)
    if not 0.0 <= q < 0.5:
        raise InputError(f"{source}: outlier_fraction must be in [0, 0.5), got {outlier_fraction!r}")
    return q


def peak_to_peak(ds, window=None, **kw) -> xr.DataArray:
    """Peak-to-peak displacement ``S_(p-p)`` per probe over a time window.

    Parameters
    ----------
    ds : xarray.Dataset or xarray.DataArray
        Common data model (``displacement(time, plane, axis)`` [m]) or the displacement itself.
    window : (float, float), optional
        Time window ``(t0, t1)`` [s]; default the whole record.
    **kw
        ``rotor_angle`` / ``speed_rpm`` overrides (see :func:`amb_validate.metrics._common.prepare`).

    Returns
    -------
    xarray.DataArray (plane, axis)
        ``max(x) - min(x)`` [m].
    """
    rec = prepare(ds, window, **kw)
    out = rec.dims_like(np.ptp(rec.x, axis=0))
    out.attrs.update(units="m", long_name="peak-to-peak displacement S(p-p)")
    return out


def peak_to_peak_robust(ds, window=None, outlier_fraction=0.001, **kw) -> xr.DataArray:
    """Peak-to-peak displacement ignoring a fraction of outlying samples.

    ``quantile(x, 1 - q/2) - quantile(x, q/2)`` with ``q = outlier_fraction`` (linear interpolation
    between order statistics), i.e. ``q/2`` of the samples may lie above and ``q/2`` below the range.

    Parameters
    ----------
    outlier_fraction : float
        Fraction ``q`` of samples ignored, in [0, 0.5) (0 gives :func:`peak_to_peak`).

    Returns
    -------
    xarray.DataArray (plane, axis)
        Robust peak-to-peak [m].
    """
    rec = prepare(ds, window, **kw)
    q = _check_fraction(outlier_fraction, rec.source)
    lo, hi = np.quantile(rec.channels, [q / 2.0, 1.0 - q / 2.0], axis=0)
    out = rec.dims_like((hi - lo).reshape(rec.x.shape[1:]))
    out.attrs.update(units="m", long_name="robust peak-to-peak displacement", outlier_fraction=q)
    return out


def peak_to_peak_per_revolution(ds, window=None, **kw) -> xr.Dataset:
    """Peak-to-peak displacement of every whole revolution, and its statistics over revolutions.

    Revolutions run from one keyphasor mark (``rotor_angle`` = 0 mod 2 pi) to the next when the Dataset
    has ``rotor_angle``; otherwise they are consecutive blocks of ``sample_rate / f`` samples from the
    window start (``f`` from ``speed_rpm``).  Partial revolutions at the window ends are dropped.

    Returns
    -------
    xarray.Dataset
        ``ptp(revolution, plane, axis)`` [m]; ``revolution_start(revolution)`` [s];
        ``mean``, ``max``, ``min``, ``std`` (population, ddof=0) over revolutions (plane, axis) [m];
        ``spread = max - min`` over revolutions [m].  Attr ``n_revolutions``.
    """
    rec = prepare(ds, window, **kw)
    b = revolution_bounds(rec)
    ch = rec.channels
    per_rev = revolution_reduce(np.maximum, ch, b) - revolution_reduce(np.minimum, ch, b)
    per_rev = per_rev.reshape((-1,) + rec.x.shape[1:])
    n_rev = per_rev.shape[0]
    rev = ("revolution", np.arange(n_rev))
    da = rec.dims_like(per_rev, leading=(rev,))
    out = xr.Dataset(
        {
            "ptp": da,
            "revolution_start": ("revolution", rec.time[b[:-1]]),
            "mean": rec.dims_like(per_rev.mean(axis=0)),
            "max": rec.dims_like(per_rev.max(axis=0)),
            "min": rec.dims_like(per_rev.min(axis=0)),
            "std": rec.dims_like(per_rev.std(axis=0)),
            "spread": rec.dims_like(np.ptp(per_rev, axis=0)),
        },
        attrs={"n_revolutions": int(n_rev), "revolution_reference": rec.phase_reference},
    )
    for name in ("ptp", "mean", "max", "min", "std", "spread"):
        out[name].attrs["units"] = "m"
    out["revolution_start"].attrs["units"] = "s"
    return out


def _orbit_radius(rec, axes_xy=("x", "y")) -> tuple[np.ndarray, np.ndarray]:
    """Distance of every sample from the mean position, per plane -> (n, n_plane), and the mean (n_plane, 2)."""
    try:
        ix, iy = (rec.axes.index(a) for a in axes_xy)
    except ValueError:
        raise InputError(f"{rec.source}: S_max needs axis labels 'x' and 'y', got {rec.axes}") from None
    mean = rec.x.mean(axis=0)
    dx = rec.x[:, :, ix] - mean[:, ix]
    dy = rec.x[:, :, iy] - mean[:, iy]
    return np.hypot(dx, dy), mean[:, [ix, iy]]


def _diameter(points: np.ndarray) -> float:
    """Largest distance between two points of a 2-D set = largest peak-to-peak over all directions.

    max over directions u of (max p.u - min p.u) = max_ij |p_i - p_j|, attained on the convex hull,
    which for an orbit has few vertices, so the pairwise search is cheap.
    """
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = points[ConvexHull(points).vertices]
    except (QhullError, ValueError):  # degenerate (collinear / constant) orbit: brute force on extremes
        hull = points[np.unique(np.r_[np.argmin(points, 0), np.argmax(points, 0)])]
        d = hull[:, None, :] - hull[None, :, :]
        return float(np.sqrt((d**2).sum(-1)).max())
    d = hull[:, None, :] - hull[None, :, :]
    return float(np.sqrt((d**2).sum(-1)).max())


def smax(ds, window=None, *, diameter=True, **kw) -> xr.Dataset:
    """ISO 7919-1 / ISO 20816-1 ``S_max`` per plane and the ``S_(p-p)max`` conventions.

    Parameters
    ----------
    ds, window, **kw
        As :func:`peak_to_peak`; the Dataset needs axis labels ``x`` and ``y``.
    diameter : bool
        Also compute the exact direction-maximised peak-to-peak (convex hull of the orbit); costs about
        a second per plane for 1e7 samples.

    Returns
    -------
    xarray.Dataset (plane)
        ``smax`` = ``max_t |r(t) - <r>|`` [m] (distance from the time-averaged mean position);
        ``s_pp_max = 2 * smax`` [m] (the convention stated in the module docstring);
        ``s_pp_max_diameter`` [m] (largest peak-to-peak over all directions, <= ``s_pp_max``), when
        ``diameter``.
    """
    rec = prepare(ds, window, **kw)
    radius, _ = _orbit_radius(rec)
    s = radius.max(axis=0)
    out = xr.Dataset(
        {"smax": ("plane", s), "s_pp_max": ("plane", 2.0 * s)}, coords={"plane": list(rec.planes)}
    )
    if diameter:
        ix, iy = rec.axes.index("x"), rec.axes.index("y")
        d = [_diameter(rec.x[:, p][:, [ix, iy]]) for p in range(rec.x.shape[1])]
        out["s_pp_max_diameter"] = ("plane", np.asarray(d))
    for v in out.data_vars:
        out[v].attrs["units"] = "m"
    out["smax"].attrs["long_name"] = "ISO 7919-1 S_max: max distance from the mean position"
    return out


def smax_robust(ds, window=None, outlier_fraction=0.001, **kw) -> xr.DataArray:
    """``S_max`` ignoring a fraction of outlying samples: the ``1 - q`` quantile of the distance from
    the mean position (``q = outlier_fraction``) [m], per plane."""
    rec = prepare(ds, window, **kw)
    q = _check_fraction(outlier_fraction, rec.source)
    radius, _ = _orbit_radius(rec)
    s = np.quantile(radius, 1.0 - q, axis=0)
    out = xr.DataArray(s, dims=("plane",), coords={"plane": list(rec.planes)})
    out.attrs.update(units="m", long_name="robust S_max", outlier_fraction=q)
    return out
