"""Order tracking of a run-up or coast-down: the nX vectors per revolution block (:func:`track_orders`,
:func:`order_track`) and slow-roll compensation.

The estimator of a block's vectors (one implementation: ``runup``'s tracking and ``calibrate``'s 1X Bode
both use it), on the closed-form run-ups of tests/closed_form_runup.py:

1. **The shaft angle.**  The record's angle (:func:`amb_validate.speed.rotor_angle_from_events`) passes
   through every keyphasor event, and so through each event's timing error (a step edge's rounding: ±½
   sample).  Between two events the angle's error then ramps by Δ, and a per-revolution fit turns a phase
   ramp into a conjugate leak conj(X)·Δ/4π: 0.5 % amplitude scatter at 20 000 r/min with 10 kHz.  The
   tracking takes the angle from a smoothing spline through the events weighted by their scatter
   (:attr:`amb_validate.speed.EdgeTiming.event_std`) instead, when the events scatter by more than
   :data:`SMOOTH_SCATTER` of a sample.
2. **A vector that changes within its block.**  The least-squares fit of ``mean + Σ_k Re(X_k e^{jkφ})``
   over a block gives, for coefficients that change linearly in time, c + G⁻¹ (Σ τ b bᵀ) D: G the block's
   Gram matrix, b the basis at each sample, τ the sample's time from the block's middle over the block's
   duration, D the coefficients' change over the block.  A run-up's 1X grows as Ω² at low speed:
   j·conj(D)/(4π) of it leaks into quadrature (0.45 % at 2 000 r/min on a 2 000 r/min/s ramp), and a
   drifting centreline leaks j·d/π into the 1X.  D is taken from the neighbouring blocks (the slope of a
   local quadratic over :data:`CHANGE_BLOCKS` of them, which keeps their noise out of the correction) and
   the leak removed: each vector is the one at its block's middle, exact for a linear change.
"""

from __future__ import annotations

import json
import math

import numpy as np
import xarray as xr

from amb_validate.errors import InputError
from amb_validate.metrics._common import TWO_PI, per_revolution_sums, prepare, revolution_bounds
from amb_validate.metrics._orders import _basis, amplitude_phase, check_orders
# the relative speed change below which a record is "constant speed" rather than a run-up: one threshold,
# the critical-speed reading's (a constant-speed record reads no critical speed)
from amb_validate.metrics.critical import CONSTANT_SPEED

#: the events' scatter about a smooth angle [samples] above which the tracking smooths the shaft angle
#: (below it the events follow a smooth angle already: a whole number of samples per revolution)
SMOOTH_SCATTER = 0.01
#: numbers per chunk of the block sums' temporaries (a basis product per sample and coefficient pair)
TRACK_CHUNK = 1 << 22


#: blocks of the local quadratic whose slope is a block's change D (Savitzky-Golay; centred differences
#: carried each neighbour's noise into the correction: +3 % of the vectors' variance with the mean's and the
#: other orders' leaks corrected too, against 0.1 % for nine blocks)
CHANGE_BLOCKS = 9


def block_change(coef: np.ndarray) -> np.ndarray:
    """The change of each coefficient over one block, along the blocks (axis 0): the slope of a local
    quadratic over :data:`CHANGE_BLOCKS` blocks (scipy's Savitzky-Golay filter; exact for a quadratic
    trend, its ends fitted on the first and last window), centred differences for fewer blocks."""
    if coef.shape[0] < CHANGE_BLOCKS:
        return np.gradient(coef, axis=0)
    from scipy.signal import savgol_filter

    return savgol_filter(coef, CHANGE_BLOCKS, 2, deriv=1, axis=0, mode="interp")


def tracking_angle(ds):
    """(``ds`` with the shaft angle the tracking uses, the record's :class:`amb_validate.speed.EdgeTiming` or
    None): the smoothed angle through the keyphasor events (module docstring, item 1) when the record has
    its events (``keyphasor_event_time``) and they scatter, else ``ds`` unchanged."""
    from amb_validate.metrics.phase import record_timing
    from amb_validate.speed import rotor_angle_from_events

    if not isinstance(ds, xr.Dataset) or "keyphasor_event_time" not in ds.variables or "rotor_angle" not in ds.variables:
        return ds, None
    timing = record_timing(ds)
    ev = np.asarray(ds["keyphasor_event_time"].values, dtype=float)
    ev = ev[np.isfinite(ev)]
    if timing is None or ev.size < 2 or not timing.event_std > SMOOTH_SCATTER * timing.sample_interval:
        return ds, timing
    t = np.asarray(ds["time"].values, dtype=float)
    old = np.asarray(ds["rotor_angle"].values, dtype=float)
    first = round(float(np.interp(ev[0], t, old)) / TWO_PI)  # the record's own count at its first mark
    angle = rotor_angle_from_events(ev, t, event_std=timing.event_std) + TWO_PI * first
    return ds.assign(rotor_angle=(ds["rotor_angle"].dims, angle, ds["rotor_angle"].attrs)), timing


def track_orders(ds, orders, *, window=None, revolutions_per_point: int = 1, bounds=None) -> dict:
    """The order vectors of every block of whole revolutions, by the estimator of the module docstring.

    Parameters
    ----------
    ds : xarray.Dataset  common data model with ``rotor_angle`` [rad] (and, for item 1,
        ``keyphasor_event_time``, ``keyphasor``)
    orders : orders to fit (the vectors of all are returned; more orders keep harmonics out of the others)
    window : (t0, t1) [s], optional;  revolutions_per_point : whole revolutions per block
    bounds : sample indices of the blocks (into the window), optional (default every
        ``revolutions_per_point`` revolution starts)

    Returns
    -------
    dict: ``record`` (the prepared window, with the tracking's angle), ``bounds`` (n + 1,), ``mean`` (n, ch)
    [m], ``phasors`` (n, n_order, ch) complex [m], ``sigma`` (n, n_order, ch) the std of the real and of
    the imaginary part of each vector [m] (the block's residual variance σ² over N − n_coefficients degrees
    of freedom, σ·sqrt(2/N)), ``time`` (n,) middle [s], ``start_time``, ``duration`` [s], ``omega`` (n,)
    mean speed [rad/s], ``samples`` (n,), ``timing`` (the record's EdgeTiming or None).
    """
    k = check_orders(orders, str(getattr(ds, "attrs", {}).get("source_file", "<dataset>")))
    n_per = int(revolutions_per_point)
    if n_per < 1:
        raise InputError(f"revolutions_per_point must be >= 1, got {revolutions_per_point!r}")
    ds, timing = tracking_angle(ds)
    rec = prepare(ds, window)
    b = revolution_bounds(rec)[::n_per] if bounds is None else np.asarray(bounds, dtype=np.int64)
    if b.size < 3:
        raise InputError(f"{rec.source}: fewer than 2 points of {n_per} whole revolution(s) to track")
    n_col = 1 + 2 * k.size
    i0, i1 = b[:-1], np.minimum(b[1:], rec.n - 1)
    t0, t1 = rec.time[i0], rec.time[i1]
    # a block ends where the next one starts: past the window's last sample, one sample after it
    t_end = np.where(b[1:] < rec.n, t1, rec.time[-1] + (rec.time[-1] - rec.time[-2] if rec.n > 1 else 0.0))
    mid, span = 0.5 * (t0 + t_end), np.maximum(t_end - t0, 1e-300)
    block = np.clip(np.searchsorted(b, np.arange(rec.n), side="right") - 1, 0, b.size - 2)
    tau = (rec.time - mid[block]) / span[block]  # each sample's time from its block's middle [blocks]
    phi, e1 = rec.shaft_angle(), rec.unit_phasor
    iu, ju = np.triu_indices(n_col)

    def terms(sl):
        basis = _basis(phi[sl], e1[sl], k)
        x = rec.cols[:, sl]
        pairs = basis[iu] * basis[ju]
        return [x * x, x[:, None, :] * basis[None, :, :], pairs, tau[sl] * pairs]

    # (n, ch), (n, ch, col), (n, pairs), (n, pairs); chunks small enough for the pairs' temporaries
    xx, xb, g_up, m_up = per_revolution_sums(b, terms, chunk=max(TRACK_CHUNK // (n_col * n_col), 1024))
    gram, moment = np.zeros((g_up.shape[0], n_col, n_col)), np.zeros((g_up.shape[0], n_col, n_col))
    gram[:, iu, ju], gram[:, ju, iu] = g_up, g_up
    moment[:, iu, ju], moment[:, ju, iu] = m_up, m_up
    try:  # the least-squares fit of each block: the DFT of that block in the angle domain
        coef = np.linalg.solve(gram, np.swapaxes(xb, 1, 2))  # (n, col, ch)
    except np.linalg.LinAlgError:
        raise InputError(f"{rec.source}: per-revolution order fit is singular (too few samples per revolution)") from None
    n = np.diff(b).astype(float)
    rss = xx - np.einsum("nck,nkc->nc", xb, coef)
    dof = np.maximum(n - n_col, 1.0)
    sigma = np.sqrt(np.maximum(rss, 0.0) / dof[:, None] * 2.0 / n[:, None])
    if coef.shape[0] >= 2:  # item 2: the leak of each coefficient's change over its block
        change = block_change(coef)  # D: (n, col, ch), per block
        coef = coef - np.linalg.solve(gram, np.einsum("nij,njc->nic", moment, change))
    mean = coef[:, 0]
    phasors = coef[:, 1::2] - 1j * coef[:, 2::2]
    sigma_orders = np.repeat(sigma[:, None, :], k.size, axis=1)
    if rec.angle is not None:  # the mean speed over the block (its angle span, past the last sample continued)
        a_end = np.where(b[1:] < rec.n, rec.angle[i1], 2.0 * rec.angle[-1] - rec.angle[-2] if rec.n > 1 else rec.angle[-1])
        omega = (a_end - rec.angle[i0]) / (t_end - t0)
    else:
        omega = np.full(n.size, math.nan)
    return {"record": rec, "bounds": b, "mean": mean, "phasors": phasors, "sigma": sigma_orders, "time": mid,
            "start_time": rec.time[b[:-1]], "duration": t_end - t0, "omega": omega, "samples": n, "timing": timing,
            "orders": k}


def order_track(ds, *, orders=(1, 2), window=None, revolutions_per_point: int = 1) -> xr.Dataset:
    """Per-revolution order vectors, speed and mean position of a record (:func:`track_orders`).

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
        ``vector_imag`` [m] with X_k = A e^{−jθ}; ``vector_std`` [m], the std of each of the real and
        imaginary parts (the block's residual).
    """
    if isinstance(ds, xr.Dataset) and "rotor_angle" not in ds.variables:
        raise InputError(f"{ds.attrs.get('source_file', '<dataset>')}: order tracking needs the shaft angle "
                         "(a keyphasor: rotor_angle); this record has none")
    tr = track_orders(ds, orders, window=window, revolutions_per_point=revolutions_per_point)
    rec, k, phasors = tr["record"], tr["orders"], tr["phasors"]
    speed = tr["omega"] / TWO_PI * 60.0
    amp, phase = amplitude_phase(phasors)
    point = np.arange(phasors.shape[0])
    coords = {"point": point, "order": k}
    probe = lambda a: rec.as_probes(a)  # noqa: E731  (n, ..., n_ch) -> (n, ..., plane, axis)
    out = xr.Dataset(
        {
            "time": ("point", tr["time"], {"units": "s", "long_name": "mid-time of the point"}),
            "start_time": ("point", tr["start_time"], {"units": "s"}),
            "duration": ("point", tr["duration"], {"units": "s"}),
            "speed_rpm": ("point", speed, {"units": "r/min", "long_name": "mean shaft speed of the point"}),
            "mean_position": (("point", "plane", "axis"), probe(tr["mean"]), {"units": "m", "long_name": "shaft centreline (mean position)"}),
            "amplitude": (("point", "order", "plane", "axis"), probe(amp), {"units": "m", "long_name": "order amplitude, zero-to-peak"}),
            "phase": (("point", "order", "plane", "axis"), probe(phase), {"units": "rad", "long_name": "order phase lag behind the keyphasor mark"}),
            "vector_real": (("point", "order", "plane", "axis"), probe(phasors.real), {"units": "m"}),
            "vector_imag": (("point", "order", "plane", "axis"), probe(phasors.imag), {"units": "m"}),
            "vector_std": (("point", "order", "plane", "axis"), probe(tr["sigma"]),
                           {"units": "m", "long_name": "std of the real and of the imaginary part of the vector"}),
        },
        coords={**coords, "plane": list(rec.planes), "axis": list(rec.axes)},
    )
    out["order"].attrs["long_name"] = "shaft order (1 = 1X)"
    smoothed = tr["timing"] is not None and "keyphasor_event_time" in getattr(ds, "variables", {}) and \
        tr["timing"].event_std > SMOOTH_SCATTER * tr["timing"].sample_interval
    out.attrs.update(source_file=rec.source, revolutions_per_point=int(revolutions_per_point),
                     shaft_angle="smoothed through the keyphasor events" if smoothed else "the record's",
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
