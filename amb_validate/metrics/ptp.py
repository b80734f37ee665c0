"""Peak-to-peak shaft displacement: over a window, per revolution, and the ISO 7919 / ISO 20816 measures.

Definitions followed (ISO 7919-1:1996, shaft vibration of non-reciprocating machines measured with
non-contacting transducers; ISO 20816-1:2016, which superseded it, keeps these quantities):

* ``S_(p-p)`` -- peak-to-peak displacement measured in the direction of one transducer over the
  observation window: ``max(x) - min(x)``.  :func:`peak_to_peak` gives it per probe.
* ``S_max`` -- the maximum displacement of the shaft centre from its time-averaged mean position in the
  plane of two orthogonal transducers, computed directly from the orbit (ISO 7919-1 Annex B,
  "method C"): ``S_max = max_t sqrt((x(t) - <x>)^2 + (y(t) - <y>)^2)``.  The approximation we make is
  that the sampled orbit stands for the continuous one: with ``N`` samples per revolution a pure 1X
  orbit is underestimated by at most ``1 - cos(pi / N)`` (5e-6 relative at 1000 samples per
  revolution).  The probes are taken as orthogonal and co-located (the rig's x/y pair per plane).
  :func:`smax` gives it per plane.  (Methods A and B of that annex estimate ``S_max`` from the two
  probes' ``S_(p-p)`` values without the orbit; we do not use them.)
* ``S_(p-p)max`` -- reported in the convention ``S_(p-p)max = 2 * S_max`` that goes with method C, as
  ``s_pp_max``.  It is exact for an elliptical orbit centred on its mean position and an upper bound of
  the largest peak-to-peak in any direction otherwise; that direction-maximised value (the diameter of
  the orbit point set) is returned alongside as ``s_pp_max_diameter``.

The robust variants (``*_robust``) replace max / min by the ``1 - q/2`` and ``q/2`` quantiles
(``q = outlier_fraction``), so a fraction ``q`` of isolated spikes (electrical glitches, probe-track
runout marks) cannot move the result; they are never silently substituted for the plain ones.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from amb_validate.errors import InputError
from amb_validate.metrics._common import prepare, revolution_bounds, revolution_reduce, uniform_length
from amb_validate.metrics._orders import xy_index

__all__ = [
    "revolutions",
    "peak_to_peak",
    "peak_to_peak_robust",
    "peak_to_peak_per_revolution",
    "peak_to_peak_per_revolution_robust",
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
    out = rec.probes_like(np.ptp(rec.cols, axis=1))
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
    lo, hi = np.quantile(rec.cols, [q / 2.0, 1.0 - q / 2.0], axis=1)
    out = rec.probes_like(hi - lo)
    out.attrs.update(units="m", long_name="robust peak-to-peak displacement", outlier_fraction=q)
    return out


def revolutions(ds, window=None, **kw) -> xr.Dataset:
    """The whole revolutions every per-revolution metric uses (one place that defines them).

    Revolutions run from one keyphasor mark (``rotor_angle`` = 0 mod 2 pi, with 1e-9 turn of slack
    so a sample meant to sit on the mark opens its revolution) to the next; a window starting on a
    mark, or ending on the last sample before one, keeps that end revolution.  Without
    ``rotor_angle``: blocks of ``round(k fs / f)`` samples from the window start.

    Returns
    -------
    xarray.Dataset (revolution)
        ``start_index``, ``stop_index`` (exclusive) -- sample indices into the whole record (not the
        window); ``start_time`` [s], ``duration`` [s].  Attr ``revolution_reference``.
    """
    rec = prepare(ds, window, **kw)
    b = revolution_bounds(rec)
    dt = 1.0 / rec.sample_rate
    out = xr.Dataset(
        {
            "start_index": ("revolution", b[:-1] + rec.start_index),
            "stop_index": ("revolution", b[1:] + rec.start_index),
            "start_time": ("revolution", rec.time[b[:-1]], {"units": "s"}),
            "duration": ("revolution", np.diff(b) * dt, {"units": "s"}),
        },
        coords={"revolution": np.arange(b.shape[0] - 1)},
        attrs={"revolution_reference": rec.phase_reference},
    )
    return out


def peak_to_peak_per_revolution(ds, window=None, **kw) -> xr.Dataset:
    """Peak-to-peak displacement of every whole revolution, and its statistics over revolutions.

    Revolutions run from one keyphasor mark (``rotor_angle`` = 0 mod 2 pi) to the next when the Dataset
    has ``rotor_angle``; otherwise they are consecutive blocks of ``sample_rate / f`` samples from the
    window start (``f`` from ``speed_rpm``).  Partial revolutions at the window ends are dropped;
    :func:`revolutions` lists the revolutions used.

    Returns
    -------
    xarray.Dataset
        ``ptp(revolution, plane, axis)`` [m]; ``revolution_start(revolution)`` [s];
        ``mean``, ``max``, ``min``, ``std`` (population, ddof=0) over revolutions (plane, axis) [m];
        ``spread = max - min`` over revolutions [m].  Attr ``n_revolutions``.
    """
    rec = prepare(ds, window, **kw)
    b = revolution_bounds(rec)
    per_rev = rec.as_probes(revolution_reduce(np.maximum, rec.cols, b) - revolution_reduce(np.minimum, rec.cols, b))
    return _per_revolution_dataset(rec, b, per_rev)


def _per_revolution_dataset(rec, b, per_rev, extra_attrs=None) -> xr.Dataset:
    n_rev = per_rev.shape[0]
    rev = ("revolution", np.arange(n_rev))
    out = xr.Dataset(
        {
            "ptp": rec.dims_like(per_rev, leading=(rev,)),
            "revolution_start": ("revolution", rec.time[b[:-1]]),
            "mean": rec.dims_like(per_rev.mean(axis=0)),
            "max": rec.dims_like(per_rev.max(axis=0)),
            "min": rec.dims_like(per_rev.min(axis=0)),
            "std": rec.dims_like(per_rev.std(axis=0)),
            "spread": rec.dims_like(np.ptp(per_rev, axis=0)),
        },
        attrs={"n_revolutions": int(n_rev), "revolution_reference": rec.phase_reference, **(extra_attrs or {})},
    )
    for name in ("ptp", "mean", "max", "min", "std", "spread"):
        out[name].attrs["units"] = "m"
    out["revolution_start"].attrs["units"] = "s"
    return out


def peak_to_peak_per_revolution_robust(ds, window=None, outlier_fraction=0.01, **kw) -> xr.Dataset:
    """:func:`peak_to_peak_per_revolution` with each revolution's p-p taken between its ``q/2`` and
    ``1 - q/2`` quantiles (``q = outlier_fraction``, linear interpolation between order statistics as
    ``numpy.quantile``), so a spike in a revolution does not make that revolution's value.

    With ~1000 samples per revolution, q = 0.01 drops 5 samples at each end of every revolution.
    Costs a sort per revolution (a few seconds for 1e7 samples x 4 channels).
    """
    rec = prepare(ds, window, **kw)
    q = _check_fraction(outlier_fraction, rec.source)
    b = revolution_bounds(rec)
    lo = _per_revolution_quantile(rec.cols, b, q / 2.0)
    hi = _per_revolution_quantile(rec.cols, b, 1.0 - q / 2.0)
    return _per_revolution_dataset(rec, b, rec.as_probes(hi - lo), {"outlier_fraction": q})


def _per_revolution_quantile(cols: np.ndarray, b: np.ndarray, p: float) -> np.ndarray:
    """Quantile ``p`` of every revolution of every row -> (n_rev, n_row) (numpy's "linear" rule).

    Unequal revolutions are padded with +inf to the longest one, sorted row-wise, and each one's
    order statistics are read below its own length (the padding sorts last, so it is never read).
    """
    seg = cols[:, b[0] : b[-1]]
    m = uniform_length(b)
    if m is not None:
        return np.quantile(seg.reshape(seg.shape[0], b.shape[0] - 1, m), p, axis=2).T
    lengths = np.diff(b)
    n_rev = lengths.shape[0]
    h = (lengths - 1) * p
    below = np.floor(h).astype(np.int64)
    frac = h - below
    above = np.minimum(below + 1, lengths - 1)
    rev_id = np.repeat(np.arange(n_rev), lengths)
    pos = np.arange(seg.shape[1]) - np.repeat(b[:-1] - b[0], lengths)
    rows = np.arange(n_rev)
    out = np.empty((n_rev, seg.shape[0]))
    padded = np.empty((n_rev, int(lengths.max())))
    for c, row in enumerate(seg):
        padded.fill(np.inf)
        padded[rev_id, pos] = row
        padded.sort(axis=1)
        v0, v1 = padded[rows, below], padded[rows, above]
        out[:, c] = v0 + frac * (v1 - v0)
    return out


def _orbit_radius(rec) -> np.ndarray:
    """Distance of every sample from the window's mean position, per plane -> (n_plane, n)."""
    ix, iy = xy_index(rec, "S_max")
    out = np.empty((len(rec.planes), rec.n))
    for p in range(len(rec.planes)):
        x, y = rec.row(p, ix), rec.row(p, iy)
        out[p] = np.hypot(x - x.mean(), y - y.mean())
    return out


def _diameter(x: np.ndarray, y: np.ndarray, radius: np.ndarray) -> float:
    """Largest distance between two orbit points = largest peak-to-peak over all directions.

    max over directions u of (max p.u - min p.u) = max_ij |p_i - p_j|, attained between convex-hull
    vertices.  Only points far enough from the mean position c can be an end of that pair: if
    ``|p - q| = D`` then ``|p - c| >= D - R`` with ``R = max |q - c|``; a lower bound of ``D`` (the
    peak-to-peak along x, y and the direction of the farthest point) therefore discards almost every
    sample before the hull is built.
    """
    from scipy.spatial import ConvexHull, QhullError

    r_max = float(radius.max())
    i_far = int(radius.argmax())
    ux, uy = x[i_far] - x.mean(), y[i_far] - y.mean()
    norm = float(np.hypot(ux, uy)) or 1.0
    d_low = max(float(np.ptp(x)), float(np.ptp(y)), float(np.ptp((x * ux + y * uy) / norm)))
    keep = radius >= (d_low - r_max) * (1.0 - 1e-12)
    pts = np.column_stack([x[keep], y[keep]])
    try:
        hull = pts[ConvexHull(pts).vertices]  # counter-clockwise in 2-D
    except (QhullError, ValueError):  # fewer than 3 or collinear points: the extremes span it
        ends = pts[np.unique(np.r_[np.argmin(pts, 0), np.argmax(pts, 0)])]
        d = ends[:, None, :] - ends[None, :, :]
        return float(np.sqrt((d**2).sum(-1)).max())
    return _calipers_diameter(hull)


def _calipers_diameter(hull: np.ndarray) -> float:
    """Diameter of a convex polygon (vertices counter-clockwise) by rotating calipers, O(n)."""
    n = hull.shape[0]
    px, py = hull[:, 0].tolist(), hull[:, 1].tolist()

    def area2(i, j, k):  # twice the signed area of triangle (i, j, k)
        return (px[j] - px[i]) * (py[k] - py[i]) - (py[j] - py[i]) * (px[k] - px[i])

    best, j = 0.0, 1
    for i in range(n):
        i1 = (i + 1) % n
        while area2(i, i1, (j + 1) % n) > area2(i, i1, j):
            j = (j + 1) % n
        for a in (i, i1):
            best = max(best, (px[a] - px[j]) ** 2 + (py[a] - py[j]) ** 2)
    return float(np.sqrt(best))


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
    radius = _orbit_radius(rec)
    s = radius.max(axis=1)
    out = xr.Dataset(
        {"smax": ("plane", s), "s_pp_max": ("plane", 2.0 * s)}, coords={"plane": list(rec.planes)}
    )
    if diameter:
        ix, iy = xy_index(rec, "S_max")
        d = [_diameter(rec.row(p, ix), rec.row(p, iy), radius[p]) for p in range(len(rec.planes))]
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
    s = np.quantile(_orbit_radius(rec), 1.0 - q, axis=1)
    out = xr.DataArray(s, dims=("plane",), coords={"plane": list(rec.planes)})
    out.attrs.update(units="m", long_name="robust S_max", outlier_fraction=q)
    return out
