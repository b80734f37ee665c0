"""The synchronous (1X) vectors a balancing job works with: one complex number per probe and speed, with its
uncertainty, from a keyphasor-referenced record.

Fit.  Over whole revolutions (keyphasor event to event) the displacement of each probe is fitted by least squares
with a mean and the orders 1 to 3 on the measured shaft angle φ (``rotor_angle``, 0 at the keyphasor mark):
z = c + Re(X e^{jφ}) + Re(X₂ e^{2jφ}) + Re(X₃ e^{3jφ}).  X is the 1X vector (the package's phasor convention:
x(t) = Re(X e^{jφ}), phase lag −arg X; docs/phase.md).

Uncertainty.  What the fit leaves (noise, non-synchronous vibration, the change of a run-up's 1X across the
window) is taken as white with the residual's standard deviation σ, giving each component of X the variance
σ² [(BᵀB)⁻¹]_kk; the keyphasor's random timing (:func:`amb_validate.metrics.phase.record_timing`, averaged over
the window's events) and the bound b of its rounding's mean there (:meth:`amb_validate.speed.EdgeTiming.window`)
are one phase error common to every probe of a run at a speed (one keyphasor): variance σ_kp² + b²/3 (the bound
as a uniform error: each run's edges fall elsewhere on its sample grid, so it is independent between runs and
does not cancel in measured influence coefficients), along the tangents j X of all of them at once
(:meth:`OneX.full_cov`).

Speeds.  Without ``speeds`` a record is one steady run: its speed (per revolution, from the keyphasor) must stay
within :data:`STEADY_TOLERANCE`.  With ``speeds`` [r/min] the 1X is taken at each: from the revolutions whose
speed is within :data:`SPEED_BAND` of it (a run-up or coast-down passes through it; a steady run must be at it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from amb_validate.errors import InputError
from amb_validate.metrics._common import MODEL_CHANNELS

#: the relative speed spread (max − min over mean, per revolution) of a record taken as one steady run
STEADY_TOLERANCE = 0.01
#: the relative band around a requested speed from which the 1X is taken
SPEED_BAND = 0.005
#: fewest whole revolutions of a 1X fit
MIN_REVOLUTIONS = 3
#: the channels in the model's order
CHANNELS = MODEL_CHANNELS


class NoKeyphasorError(InputError):
    """A balancing run without a keyphasor: its 1X phase, and so any correction angle, is undefined."""


@dataclass
class OneX:
    """The 1X vectors of one run.

    Attributes
    ----------
    source : the record's name;  channels : "plane.axis" names (a subset of :data:`CHANNELS`, in its order)
    channel_index : (m,) index into [left x, left y, right x, right y]
    speeds_rpm : (s,) the measured mean speed of each fit [r/min];  requested_rpm : (s,) what was asked for (or
        the measured speed of a steady run)
    phasors : (s, m) complex [m];  cov : (s, m, 2, 2) covariance of (Re X, Im X) [m²]
    revolutions : (s,) whole revolutions fitted;  windows : [(t0, t1)] [s] per speed
    kp_bound : (s,) systematic keyphasor bound on the phase [rad];  kp_var : (s,) variance of the phase error
        common to the run's probes at each speed [rad²] (the keyphasor's random part and the bound as uniform)
    """

    source: str
    channels: tuple
    channel_index: np.ndarray
    speeds_rpm: np.ndarray
    requested_rpm: np.ndarray
    phasors: np.ndarray
    cov: np.ndarray
    revolutions: np.ndarray
    windows: list
    kp_bound: np.ndarray = field(default_factory=lambda: np.zeros(0))
    kp_var: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def full_cov(self) -> np.ndarray:
        """(2·s·m, 2·s·m) covariance of the flat (Re, Im) components [m²]: each fit's own (block diagonal) and,
        per speed, the keyphasor's phase error common to its probes (rank one along the tangents j X)."""
        blocks = self.flat_cov
        n = blocks.shape[0]
        out = np.zeros((2 * n, 2 * n))
        for i in range(n):
            out[2 * i:2 * i + 2, 2 * i:2 * i + 2] = blocks[i]
        m = self.phasors.shape[1]
        for s, var in enumerate(self.kp_var):
            if var > 0:
                x = self.phasors[s]
                tangent = np.column_stack([-x.imag, x.real]).reshape(-1)  # (Re, Im) of j X per probe
                sl = slice(2 * s * m, 2 * (s + 1) * m)
                out[sl, sl] += var * np.outer(tangent, tangent)
        return out

    @property
    def flat(self) -> np.ndarray:
        """(s·m,) complex: the phasors speed by speed."""
        return self.phasors.reshape(-1)

    @property
    def flat_cov(self) -> np.ndarray:
        """(s·m, 2, 2)."""
        return self.cov.reshape(-1, 2, 2)

    @property
    def flat_std(self) -> np.ndarray:
        """(s·m,) the isotropic std of each component [m] (sqrt of half the trace): the least squares' weights."""
        c = self.flat_cov
        return np.sqrt(0.5 * (c[:, 0, 0] + c[:, 1, 1]))

    def labels(self) -> list[str]:
        """"left.x @ 9000 r/min" for every flat entry."""
        return [f"{ch} @ {rpm:.6g} r/min" for rpm in self.requested_rpm for ch in self.channels]

    def to_dict(self) -> dict:
        return {"source": self.source, "channels": list(self.channels),
                "speeds_rpm": [float(v) for v in self.speeds_rpm],
                "requested_rpm": [float(v) for v in self.requested_rpm],
                "revolutions": [int(v) for v in self.revolutions],
                "windows_s": [[float(a), float(b)] for a, b in self.windows],
                "amplitude_m": np.abs(self.phasors).tolist(),
                "lag_deg": np.degrees(np.mod(-np.angle(self.phasors), 2 * math.pi)).tolist(),
                "real_m": self.phasors.real.tolist(), "imag_m": self.phasors.imag.tolist(),
                "std_m": self.flat_std.reshape(self.phasors.shape).tolist()}


def one_x(record, *, speeds_rpm=None, window=None, role: str = "record") -> OneX:
    """The 1X vectors of a common-data-model record (module docstring).

    Parameters
    ----------
    record : xarray.Dataset with ``displacement(time, plane, axis)`` [m] and ``rotor_angle`` [rad] (a keyphasor)
    speeds_rpm : sequence of float, optional  speeds [r/min] to take the 1X at (default: one steady run)
    window : (t0, t1) [s], optional
    role : how messages name the record ("REFERENCE", "--trial 1")

    Raises
    ------
    NoKeyphasorError  no ``rotor_angle``;  InputError  a varying speed without ``speeds_rpm``, a speed the record
    does not reach, too few revolutions, no channel of the model
    """
    from amb_validate.metrics._common import model_channels, prepare

    rec = prepare(record, window)
    source = rec.source
    if rec.angle is None:
        raise NoKeyphasorError(f"{source} ({role}): no keyphasor (no rotor_angle): its 1X phase is undefined, so it "
                               "can give no influence coefficient and no correction angle; balancing needs a "
                               "keyphasor in every run (a rig file's [keyphasor] section)")
    index, rows = model_channels(rec)
    if not index:
        raise InputError(f"{source} ({role}): displacement has none of the channels left/right x/y")
    z = rec.cols[rows]  # (m, n)
    t, phi = rec.time, rec.angle
    starts = _revolution_starts(phi)
    if starts.size < MIN_REVOLUTIONS + 1:
        raise InputError(f"{source} ({role}): the window holds {max(starts.size - 1, 0)} whole revolutions; a 1X "
                         f"vector needs at least {MIN_REVOLUTIONS}")
    rev_rpm = _revolution_speeds(t, phi, starts)
    segments = _segments(rev_rpm, speeds_rpm, source, role, _speed_change(t, phi))
    out_ph, out_cov, out_rpm, out_req, out_rev, out_win, out_kp, out_var = [], [], [], [], [], [], [], []
    timing = _record_timing(record)
    for requested, (i0, i1) in segments:
        sl = slice(starts[i0], starts[i1])
        x, cov, resid = _fit(z[:, sl], phi[sl])
        rpm = float(np.polyfit(t[sl], phi[sl], 1)[0] * 30.0 / math.pi)  # the mean speed: the angle's slope
        kp_std, kp_bound = _timing_parts(timing, t[starts[i0]], t[starts[i1]], rpm)
        out_var.append(kp_std**2 + kp_bound**2 / 3.0)  # one phase error for all the probes (full_cov)
        out_ph.append(x)
        out_cov.append(cov)
        out_rpm.append(rpm)
        out_req.append(rpm if requested is None else float(requested))
        out_rev.append(i1 - i0)
        out_win.append((float(t[starts[i0]]), float(t[starts[i1]])))
        out_kp.append(kp_bound)
    return OneX(source=source, channels=tuple(f"{CHANNELS[k][0]}.{CHANNELS[k][1]}" for k in index),
                channel_index=np.asarray(index, dtype=np.int64), speeds_rpm=np.array(out_rpm),
                requested_rpm=np.array(out_req), phasors=np.array(out_ph), cov=np.array(out_cov),
                revolutions=np.array(out_rev), windows=out_win, kp_bound=np.array(out_kp), kp_var=np.array(out_var))


def _revolution_starts(phi: np.ndarray) -> np.ndarray:
    """Indices of the first sample of every revolution (φ crossing a multiple of 2π) in the window."""
    turns = np.floor(phi / (2.0 * math.pi))
    return np.flatnonzero(np.diff(turns) > 0) + 1


#: revolutions on each side of a revolution whose angle gives its speed: a keyphasor event is timed to about half a
#: sample, which over one revolution of ~100 samples is ~1 % of speed; over 2 SPAN + 1 revolutions it is 7x less
SPAN = 3


def _revolution_speeds(t, phi, starts) -> np.ndarray:
    """The speed of every revolution [r/min]: the (interpolated) shaft angle's slope over the revolutions within
    :data:`SPAN` of it (fewer at the ends)."""
    n = starts.size - 1
    out = np.empty(n)
    for i in range(n):
        a, b = max(i - SPAN, 0), min(i + SPAN + 1, n)
        out[i] = (phi[starts[b]] - phi[starts[a]]) / (t[starts[b]] - t[starts[a]])
    return out * 30.0 / math.pi


def _speed_change(t, phi) -> tuple[float, float, float]:
    """(speed at the start, at the end, mean) [r/min] of a quadratic fit of the shaft angle over the window (the
    keyphasor's event jitter averaged out)."""
    c2, c1, _ = np.polyfit(t - t[0], phi, 2)
    span = t[-1] - t[0]
    k = 30.0 / math.pi
    return c1 * k, (c1 + 2 * c2 * span) * k, (c1 + c2 * span) * k


def _segments(rev_rpm, speeds_rpm, source, role, change):
    """[(requested speed or None, (first revolution, end revolution))]."""
    lo, hi = float(rev_rpm.min()), float(rev_rpm.max())
    if speeds_rpm is None:
        first, last, mean = change
        if abs(last - first) > STEADY_TOLERANCE * mean:
            raise InputError(f"{source} ({role}): the speed runs from {first:.6g} to {last:.6g} r/min over the window "
                             f"(more than {100 * STEADY_TOLERANCE:g} %): not one steady run; give --speeds RPM[,RPM...] "
                             "to take the 1X at given speeds (a run-up), or a --window at one speed")
        return [(None, (0, rev_rpm.size))]
    out = []
    for s in speeds_rpm:
        inside = np.abs(rev_rpm - s) <= SPEED_BAND * s
        if not inside.any():
            raise InputError(f"{source} ({role}): it does not reach {s:g} r/min (its revolutions run at "
                             f"{lo:.6g}–{hi:.6g} r/min; the 1X is taken within ±{100 * SPEED_BAND:g} %)")
        # the longest run of consecutive revolutions inside the band
        idx = np.flatnonzero(inside)
        breaks = np.flatnonzero(np.diff(idx) > 1)
        starts = np.concatenate([[0], breaks + 1])
        ends = np.concatenate([breaks + 1, [idx.size]])
        best = int(np.argmax(ends - starts))
        i0, i1 = int(idx[starts[best]]), int(idx[ends[best] - 1]) + 1
        if i1 - i0 < MIN_REVOLUTIONS:
            raise InputError(f"{source} ({role}): only {i1 - i0} whole revolutions within ±{100 * SPEED_BAND:g} % of "
                             f"{s:g} r/min (a 1X vector needs {MIN_REVOLUTIONS}); the run passes that speed too fast "
                             "for this sample rate, or choose another speed")
        out.append((float(s), (i0, i1)))
    return out


def _fit(z: np.ndarray, phi: np.ndarray):
    """(X (m,) complex, cov (m, 2, 2), residual std (m,)) of the mean + orders 1..3 fit of z (m, n) on φ."""
    cols = [np.ones_like(phi)]
    for k in (1, 2, 3):
        cols += [np.cos(k * phi), np.sin(k * phi)]
    basis = np.column_stack(cols)
    coef, *_ = np.linalg.lstsq(basis, z.T, rcond=None)
    resid = z.T - basis @ coef
    dof = max(basis.shape[0] - basis.shape[1], 1)
    sigma = np.sqrt(np.sum(resid**2, axis=0) / dof)
    unit = np.linalg.inv(basis.T @ basis)[1:3, 1:3]
    # X = a − j b: (Re X, Im X) = (a, −b)
    flip = np.diag([1.0, -1.0])
    cov = (sigma**2)[:, None, None] * (flip @ unit @ flip)[None, :, :]
    return coef[1] - 1j * coef[2], cov, sigma


def _record_timing(record):
    """The record's keyphasor timing (:func:`amb_validate.metrics.phase.record_timing`), or None without its
    analysis (no events, or a keyphasor too short or odd to analyse)."""
    from amb_validate.metrics.phase import record_timing

    if "keyphasor_event_time" not in record.variables:
        return None
    try:
        return record_timing(record)
    except (InputError, ValueError):
        return None


def _timing_parts(timing, t0, t1, rpm) -> tuple[float, float]:
    """(random std, systematic bound) [rad] of the keyphasor for a 1X fitted over [t0, t1] (zeros without its
    analysis): :func:`amb_validate.metrics.phase.window_timing` (the window's events, and the bound of their
    rounding's mean there), the one mechanism of every command."""
    from amb_validate.metrics.phase import window_timing

    if timing is None or getattr(timing, "_events", None) is None:
        return 0.0, 0.0
    if np.count_nonzero((timing._events >= t0) & (timing._events <= t1)) < 2:
        return 0.0, 0.0
    kp_std, kp_bound = window_timing(timing, t0, t1).angle_parts(rpm * math.pi / 30.0)
    return float(kp_std), float(kp_bound)


__all__ = ["OneX", "one_x", "NoKeyphasorError", "STEADY_TOLERANCE", "SPEED_BAND", "MIN_REVOLUTIONS"]
