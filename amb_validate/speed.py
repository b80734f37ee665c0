"""Shaft speed and phase reference from a once-per-revolution keyphasor signal.

A keyphasor (once-per-revolution probe looking at a notch or a reflective mark) gives one pulse per
revolution.  The *event* of a revolution is the instant the pulse edge crosses a threshold; it is found
with sub-sample accuracy by linear interpolation between the two samples that straddle the threshold.

Noise on a slow edge would cross the threshold several times; a Schmitt trigger (hysteresis) suppresses
that: an edge counts only when the signal goes from below ``threshold - hysteresis/2`` to above
``threshold + hysteresis/2``, and the event time is the *last* crossing of ``threshold`` itself before the
upper level is reached.  An optional dead time (``min_interval``) drops events closer together than a
physically possible revolution (debounce of glitches).

Everything is vectorised over samples (the only Python loop runs over the events, one per revolution,
and only when a dead time is asked for).

Conventions (DESIGN.md): ``rotor_angle`` is the unwrapped shaft angle [rad], exactly ``2πk`` at the k-th
keyphasor event, a C¹ piecewise cubic between events that is exact for a constant angular acceleration
(:class:`EventAngle`; the straight line between events was off an accelerating shaft by αT²/12), continued
by the end events' parabola for one revolution before the first and after the last event.

How well the events time the shaft (:func:`edge_timing`, :class:`EdgeTiming`): a step edge's rounding is a
deterministic error whose mean over a window is bounded by the events' own sample intervals (a linear
program over the constant-acceleration shafts they admit); the noise averages over the events.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from amb_validate.errors import ChannelError

__all__ = [
    "keyphasor_events",
    "edge_timing",
    "event_jitter",
    "EdgeTiming",
    "speed_from_events",
    "rotor_angle_from_events",
    "smooth_event_times",
    "EventAngle",
    "mean_speed_rpm",
    "default_threshold",
]

#: default hysteresis as a fraction of the signal's span (max - min)
DEFAULT_HYSTERESIS_FRACTION = 0.1
#: largest accepted ratio of two consecutive revolution periods.  One missed keyphasor event doubles a
#: period (ratio 2), an extra one (noise on an edge) splits it (ratio <= 1/2); a shaft's own speed changes
#: by a few per cent per revolution at most, so 1.8 lies well between the two
MAX_PERIOD_RATIO = 1.8


def default_threshold(signal: np.ndarray) -> tuple[float, float]:
    """Threshold and span of a pulse train: the midpoint of its finite min and max.

    Parameters
    ----------
    signal : ndarray
        Keyphasor samples [V].

    Returns
    -------
    (threshold, span) : tuple of float
        ``(min + max) / 2`` and ``max - min`` [V].
    """
    finite = np.asarray(signal, dtype=float)
    lo = float(np.nanmin(finite)) if finite.size else math.nan
    hi = float(np.nanmax(finite)) if finite.size else math.nan
    return 0.5 * (lo + hi), hi - lo


def _run_starts(mask: np.ndarray) -> np.ndarray:
    """Indices where a run of True samples begins (vectorised)."""
    starts = np.flatnonzero(mask[1:] & ~mask[:-1]) + 1
    return np.concatenate(([0], starts)) if mask[0] else starts


def keyphasor_events(
    signal,
    time,
    threshold: float | None = None,
    edge: str = "rising",
    *,
    hysteresis: float | None = None,
    min_interval: float | None = None,
) -> np.ndarray:
    """Times of the keyphasor events (threshold crossings of the chosen edge).

    Parameters
    ----------
    signal : array_like
        Keyphasor samples [V]. NaN samples neither arm nor fire the trigger.
    time : array_like
        Sample times [s], same length, increasing.
    threshold : float, optional
        Trigger level [V]. Default: midpoint of the signal's finite min and max.
    edge : {"rising", "falling"}
        Which edge of the pulse marks the revolution.
    hysteresis : float, optional
        Width of the Schmitt-trigger band [V] centred on ``threshold``. Default: 10 % of the signal's
        span. ``0`` gives a plain threshold detector (noise on slow edges then double-triggers).
    min_interval : float, optional
        Dead time [s]: an event closer than this to the previous accepted event is dropped.

    Returns
    -------
    ndarray
        Event times [s], increasing, linearly interpolated between the samples that straddle
        ``threshold``.
    """
    s = np.asarray(signal, dtype=float)
    t = np.asarray(time, dtype=float)
    if s.ndim != 1 or s.shape != t.shape:
        raise ChannelError(f"keyphasor: signal and time must be 1-D of equal length, got {s.shape} and {t.shape}")
    if edge not in ("rising", "falling"):
        raise ChannelError(f"keyphasor: edge must be 'rising' or 'falling', got {edge!r}")
    if s.size < 2 or not np.isfinite(s).any():
        return np.empty(0)
    mid, span = default_threshold(s)
    thr = mid if threshold is None else float(threshold)
    hys = DEFAULT_HYSTERESIS_FRACTION * span if hysteresis is None else float(hysteresis)
    if not (math.isfinite(thr) and math.isfinite(hys)) or hys < 0:
        raise ChannelError(f"keyphasor: threshold {thr!r} and hysteresis {hys!r} must be finite, hysteresis >= 0")
    if edge == "falling":  # a falling edge of s is a rising edge of -s
        s, thr = -s, -thr

    upper = s > thr + 0.5 * hys if hys > 0 else s > thr
    lower = s < thr - 0.5 * hys if hys > 0 else s <= thr
    # Schmitt trigger on the (sparse) band entries: an entry into the upper band fires when the entry
    # before it was into the lower band (the trigger was armed).  NaN samples are in neither band.
    up_entries = _run_starts(upper)
    low_entries = _run_starts(lower)
    index = np.concatenate((up_entries, low_entries))
    is_up = np.concatenate((np.ones(up_entries.size, bool), np.zeros(low_entries.size, bool)))
    order = np.argsort(index, kind="stable")
    index, is_up = index[order], is_up[order]
    fires = is_up[1:] & ~is_up[:-1]
    fire = index[1:][fires]
    if fire.size == 0:
        return np.empty(0)

    # the crossing of thr itself: the last sample j < k with s[j] <= thr (it exists: the arming sample
    # is below thr), then interpolate j -> j+1.  j + 1 may be NaN: that event is dropped below.
    at_or_below = s <= thr
    run_ends = np.flatnonzero(at_or_below[:-1] & ~at_or_below[1:])
    j = run_ends[np.searchsorted(run_ends, fire - 1, side="right") - 1]
    s0, s1 = s[j], s[j + 1]
    t0, t1 = t[j], t[j + 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = (thr - s0) / (s1 - s0)
    events = t0 + frac * (t1 - t0)
    events = events[np.isfinite(events)]
    if min_interval is not None and events.size > 1:
        events = _debounce(events, float(min_interval))
    return events


def _debounce(events: np.ndarray, min_interval: float) -> np.ndarray:
    """Drop events closer than ``min_interval`` [s] to the previously *accepted* one (loop over events)."""
    if np.all(np.diff(events) >= min_interval):  # the usual case: nothing to drop
        return events
    keep = [events[0]]
    for ev in events[1:]:
        if ev - keep[-1] >= min_interval:
            keep.append(ev)
    return np.asarray(keep)


def speed_from_events(times) -> np.ndarray:
    """Per-revolution speed from consecutive keyphasor events.

    Parameters
    ----------
    times : array_like
        Event times [s], increasing.

    Returns
    -------
    ndarray
        Speed of each revolution between events k and k+1 [r/min] (length ``len(times) - 1``).
    """
    ev = np.asarray(times, dtype=float)
    if ev.size < 2:
        return np.empty(0)
    periods = np.diff(ev)
    if np.any(periods <= 0):
        raise ChannelError("keyphasor: event times are not strictly increasing")
    return 60.0 / periods


def mean_speed_rpm(times) -> float:
    """Mean speed over all complete revolutions [r/min]: revolutions / elapsed time (NaN if < 2 events)."""
    ev = np.asarray(times, dtype=float)
    if ev.size < 2:
        return math.nan
    return 60.0 * (ev.size - 1) / (ev[-1] - ev[0])


def check_revolution_periods(times) -> None:
    """ChannelError when two consecutive revolution periods differ by more than ``MAX_PERIOD_RATIO``.

    Counting events as revolutions is only right when every revolution fired exactly once; a NaN gap
    or a dropout on the keyphasor loses events (the angle would then gain 2π over several turns and the
    speed come out too low), noise on an edge adds some.
    """
    periods = np.diff(np.asarray(times, dtype=float))
    if periods.size < 2:
        return
    ratio = periods[1:] / periods[:-1]
    bad = np.flatnonzero((ratio > MAX_PERIOD_RATIO) | (ratio < 1.0 / MAX_PERIOD_RATIO))
    if bad.size:
        k = int(bad[0]) + 1
        raise ChannelError(
            f"keyphasor: irregular revolutions: revolution {k} (from t = {times[k]:.6g} s) lasts "
            f"{ratio[k - 1]:.3g} x the one before ({bad.size} such jump(s)): missed or extra keyphasor events "
            "(NaN gaps, dropouts, or threshold/hysteresis/min_interval in the rig file); the shaft angle "
            "would be wrong")


def _parabola_stencils(ev: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Slope and curvature of the parabola through each event and its two neighbours, as weights.

    Returns ``(cols, slope, curv)``: for event k the slope (curvature) of the shaft angle there is
    ``sum_j slope[k, j] y[cols[k, j]]`` (``curv``), the parabola through events k−1, k, k+1 (one-sided at
    the ends: 0, 1, 2 and N−3, N−2, N−1).  Exact for a constant angular acceleration.  Two events: a line.
    """
    n = ev.size
    if n == 2:
        h = ev[1] - ev[0]
        cols = np.array([[0, 1, 1], [0, 1, 1]])
        slope = np.array([[-1.0 / h, 1.0 / h, 0.0]] * 2)
        return cols, slope, np.zeros_like(slope)
    centre = np.clip(np.arange(n), 1, n - 2)  # the middle event of each one's parabola
    cols = centre[:, None] + np.array([-1, 0, 1])[None, :]
    a, b, c = ev[cols[:, 0]], ev[cols[:, 1]], ev[cols[:, 2]]
    x = ev[:, None]  # where the derivative is taken
    # derivative at x of the Lagrange basis through (a, b, c)
    slope = np.stack([((x[:, 0] - b) + (x[:, 0] - c)) / ((a - b) * (a - c)),
                      ((x[:, 0] - a) + (x[:, 0] - c)) / ((b - a) * (b - c)),
                      ((x[:, 0] - a) + (x[:, 0] - b)) / ((c - a) * (c - b))], axis=1)
    curv = np.stack([2.0 / ((a - b) * (a - c)), 2.0 / ((b - a) * (b - c)), 2.0 / ((c - a) * (c - b))], axis=1)
    return cols, slope, curv


class EventAngle:
    """The shaft angle through keyphasor events as a linear map of the events' angles (2πk at event k).

    Between events a C¹ piecewise cubic (Hermite), its slope at each event that of the parabola through
    the event and its two neighbours: a constant angular acceleration (angle quadratic in time) is
    reproduced exactly, which the chord between events is not (on a 2 000 r/min/s ramp the chord is off by
    −αT²/12 on average, 0.9° at 2 000 r/min); the angle still passes through every event.  Before the
    first (after the last) event: the parabola of the end events for up to one revolution, then its
    tangent (a constant speed) — unless that parabola's speed would fall below half the end speed there,
    then the tangent from the event.

    Linear in the values for fixed event times (the decisions are made once, on 2πk), so the record's
    angle error is this map applied to the events' angle errors (:func:`edge_timing`'s bound).
    """

    def __init__(self, events, time):
        self.events = ev = np.asarray(events, dtype=float)
        self.time = t = np.asarray(time, dtype=float)
        n = ev.size
        self.cols, self.slope_w, self.curv_w = _parabola_stencils(ev)
        self.interval = np.clip(np.searchsorted(ev, t, side="right") - 1, 0, n - 2)
        h = np.diff(ev)[self.interval]
        s = (t - ev[self.interval]) / h
        inside = (t >= ev[0]) & (t <= ev[-1])
        self.inside = inside
        self.h, self.s = h, s
        # the ends: quadratic for up to one revolution, then linear; on 2πk the speed must stay >= half
        turns = 2 * math.pi * np.arange(n, dtype=float)
        m, a = self._slopes(turns)
        self.end = []
        for k, span, sign in ((0, ev[1] - ev[0], -1.0), (n - 1, ev[-1] - ev[-2], 1.0)):
            quad = 1.0 if (m[k] + sign * a[k] * span) >= 0.5 * m[k] else 0.0
            self.end.append((k, span, sign, quad))

    def _slopes(self, y):
        """(slope, curvature) of the angle at every event for values ``y`` (n,)."""
        yy = y[self.cols]
        return np.sum(self.slope_w * yy, axis=1), np.sum(self.curv_w * yy, axis=1)

    def __call__(self, values) -> np.ndarray:
        """The angle [rad] at ``time`` for the events' values ``values`` (n,) [rad]."""
        y = np.asarray(values, dtype=float)
        m, a = self._slopes(y)
        i, h, s = self.interval, self.h, self.s
        s2, s3 = s * s, s * s * s
        out = ((2 * s3 - 3 * s2 + 1) * y[i] + (s3 - 2 * s2 + s) * h * m[i]
               + (-2 * s3 + 3 * s2) * y[i + 1] + (s3 - s2) * h * m[i + 1])
        t, ev = self.time, self.events
        for k, span, sign, quad in self.end:
            mask = (t < ev[0]) if sign < 0 else (t > ev[-1])
            if not mask.any():
                continue
            tau = t[mask] - ev[k]  # < 0 before, > 0 after
            far = np.abs(tau) > span
            ac = quad * a[k]
            near = y[k] + m[k] * tau + 0.5 * ac * tau * tau
            edge = sign * span  # where the parabola gives way to its tangent
            tangent = y[k] + m[k] * edge + 0.5 * ac * edge * edge + (m[k] + ac * edge) * (tau - edge)
            out[mask] = np.where(far, tangent, near)
        return out


def rotor_angle_from_events(times, time, *, event_std: float = 0.0) -> np.ndarray:
    """Unwrapped shaft angle at the sample times, 0 (mod 2π) at every keyphasor event.

    Parameters
    ----------
    times : array_like
        Keyphasor event times [s], increasing, at least two.
    time : array_like
        Sample times [s], increasing.
    event_std : float, optional
        Scatter of one event's time about a smooth shaft angle [s] (:attr:`EdgeTiming.event_std`).  0
        (default): the angle passes through every event (:class:`EventAngle`: C¹, exact for a constant
        angular acceleration).  Above 0 (and with at least 8 events): a cubic smoothing spline through the
        events instead, each weighted by that scatter in angle (scipy's UnivariateSpline, residual sum of
        squares = the number of events: the events fitted to their own error).  It follows the speed
        wherever the events resolve it and removes the events' own timing errors (a step edge's rounding)
        from the angle within each revolution, which a per-revolution fit would otherwise turn into a
        scatter of its vectors (:func:`amb_validate.runup.tracking.track_orders`).  Outside the events
        both continue as :class:`EventAngle` does.

    Returns
    -------
    ndarray
        Angle [rad].
    """
    ev = np.asarray(times, dtype=float)
    t = np.asarray(time, dtype=float)
    if ev.size < 2:
        raise ChannelError(f"keyphasor: {ev.size} event(s) found, at least 2 are needed for a shaft angle")
    if np.any(np.diff(ev) <= 0):
        raise ChannelError("keyphasor: event times are not strictly increasing")
    check_revolution_periods(ev)
    turns = 2.0 * math.pi * np.arange(ev.size, dtype=float)
    if not (event_std > 0 and ev.size >= SMOOTH_MIN_EVENTS):
        return EventAngle(ev, t)(turns)
    spline = _smoothing_spline(ev, float(event_std))
    values = spline(ev)  # the smoothed angle at the events: the ends continue from there
    angle = EventAngle(ev, t)(values)
    inside = (t >= ev[0]) & (t <= ev[-1])
    angle[inside] = spline(t[inside])
    return angle


#: fewest events a smoothed shaft angle is made from (fewer: the angle through the events)
SMOOTH_MIN_EVENTS = 8


def _smoothing_spline(ev: np.ndarray, event_std: float):
    """scipy's cubic smoothing spline of the angle 2πk through the events at ``ev`` [s], each weighted by its
    timing scatter ``event_std`` [s] in angle (the local speed times it), residual sum of squares N."""
    from scipy.interpolate import UnivariateSpline

    turns = 2.0 * math.pi * np.arange(ev.size, dtype=float)
    speed = EventAngle(ev, ev)._slopes(turns)[0]
    # events closer to a smooth angle than their stated scatter: FITPACK warns "s too small" and returns its
    # closest spline, which is what is wanted
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*s too small", category=UserWarning)
        return UnivariateSpline(ev, turns, w=1.0 / (speed * event_std), k=3, s=float(ev.size))


def smooth_event_times(events, event_std: float) -> np.ndarray:
    """The times [s] at which the smoothed shaft angle (:func:`rotor_angle_from_events` with ``event_std``)
    reaches 2πk: the events with their scatter about a smooth angle taken out (one Newton step from each
    event).  Fewer than SMOOTH_MIN_EVENTS events or no scatter: the events themselves."""
    ev = np.asarray(events, dtype=float)
    if not (event_std > 0 and ev.size >= SMOOTH_MIN_EVENTS):
        return ev.copy()
    spline = _smoothing_spline(ev, float(event_std))
    residual = spline(ev) - 2.0 * math.pi * np.arange(ev.size)
    return ev - residual / spline.derivative()(ev)


# --- how well the keyphasor times the shaft -----------------------------------------------------------

#: an edge whose two threshold-straddling samples both lie inside this fraction of the pulse span
#: (measured from each level) is on the ramp: linear interpolation there is unbiased
RAMP_MARGIN = 0.05
#: the fractional sample position of the events drifts by less than this many samples over the window:
#: the number of samples per revolution is "whole" (reported; the bound below covers every case)
WHOLE_DRIFT = 1.0
#: grid offsets [fractions of a sample] over which the scatter a step's rounding alone would leave about
#: a smooth angle is averaged (:func:`edge_timing`'s excess jitter)
ROUNDING_OFFSETS = 8
#: an event on an edge's ramp is held, in the bound, within this many of its noise std of the truth
RAMP_SIGMAS = 4.0
#: fewest events a window's bound is solved on; fewer (or an infeasible window of fewer than twice this):
#: the bound of each event's own cell
BOUND_MIN_EVENTS = 4


class EdgeTiming:
    """How well keyphasor events time the shaft (:func:`edge_timing`).  All times in seconds.

    The error of an event is a step edge's rounding (the event is put at the middle of the sample interval
    that holds the true edge: off by up to ±½ Δt, a deterministic function of where the edge falls) plus
    noise.  A phase fitted over a window sees the window's mean of the errors: the rounding's mean is
    bounded (``systematic_bound``: the worst case over every constant-acceleration shaft whose edges fall
    in the events' own sample intervals — ±½ Δt at a whole number of samples per revolution, about
    ±Δt/(2q) at p/q, a fraction of Δt/N when the positions drift); the noise averages as 1/√N
    (``random_std``).  A single revolution sees an event's whole scatter about a smooth angle
    (``event_std``: the rounding's scatter and the noise).

    Attributes
    ----------
    sample_interval : Δt [s];  n_events : events analysed
    on_ramp_fraction : fraction of events whose interpolation lies on the edge's ramp (both straddling
        samples strictly between the pulse levels): no rounding, error from the noise on the ramp only
    rise_samples : median 10–90 % rise of the edges [samples] (0: an ideal step)
    noise_v : RMS noise on the keyphasor's low level [V]
    ramp_std : std of one ramp-interpolated event from that noise, σ_V / slope [s] (0 without ramps)
    step_std : std of a rounding uniform over one sample, Δt/√12 [s] (for reference)
    jitter_std : scatter of the events about a smooth shaft angle [s] (:func:`event_jitter`)
    rounding_jitter_std : the scatter the step events' rounding alone leaves about the same smooth angle [s]
    excess_jitter_std : what the events scatter beyond their rounding and noise [s] (counted as random)
    event_std : an event's scatter about a smooth shaft angle, rounding included [s] (a revolution's phase)
    samples_per_revolution : mean Δt-periods per revolution;  shortest_revolution : the shortest
        revolution period [s] (the highest speed);  drift_samples : how far the events'
        fractional sample position moves over the window [samples]
    whole : a whole (or near-whole) number of samples per revolution (drift < :data:`WHOLE_DRIFT`)
    random_std : std of one event time that averages out over revolutions [s] (noise, excess jitter)
    systematic_bound : ± bound of the window's mean rounding error [s] (over the whole record here; a
        window's from :meth:`window`)
    """

    def __init__(self, **kw):
        self.__dict__.update(kw)

    def to_dict(self) -> dict:
        """The public figures (the event arrays a window's bound is solved on are left out)."""
        return {k: v for k, v in self.__dict__.items() if not k.startswith("_")}

    def __repr__(self) -> str:
        return (f"<EdgeTiming {self.n_events} events, {self.samples_per_revolution:.6g} samples/rev"
                f"{' (whole)' if self.whole else ''}, on ramp {self.on_ramp_fraction:.0%}, random "
                f"{self.random_std * 1e6:.3g} µs, systematic ±{self.systematic_bound * 1e6:.3g} µs>")

    def angle_parts(self, omega: float) -> tuple[float, float]:
        """(random std, systematic bound) of the phase [rad] that the events give a fit over the
        window at speed ``omega`` [rad/s]: the random part averages over the events, the systematic one not."""
        n = max(self.n_events, 1)
        return omega * self.random_std / math.sqrt(n), omega * self.systematic_bound

    def window(self, t0: float, t1: float) -> "EdgeTiming":
        """The timing of a phase fitted over the samples in [t0, t1] [s]: the events inside it (the count
        the random part averages over) and the bound of the rounding's mean over that window."""
        out = type(self)(**self.__dict__)
        ev = getattr(self, "_events", None)
        if ev is None:
            n = 0
        else:
            n = int(np.count_nonzero((ev >= t0) & (ev <= t1)))
            out.systematic_bound = _rounding_bound(self, float(t0), float(t1))
        out.n_events = max(n, 1)
        return out


#: consecutive events per block of :func:`event_jitter`'s fit (three coefficients: 5 degrees of freedom
#: per block; short enough that a run-up's angular acceleration is constant over it)
JITTER_EVENTS = 8


def _jitter_residuals(ev: np.ndarray, block: int) -> tuple[np.ndarray, int]:
    """(residual time of every event [s], degrees of freedom) about :func:`event_jitter`'s block fits."""
    n = ev.size
    starts = list(range(0, n, block))
    if n - starts[-1] < 5 and len(starts) > 1:  # too short for a quadratic with a residual: joins the last
        starts.pop()
    ends = starts[1:] + [n]
    resid = np.zeros(n)
    dof = 0
    regular = [(a, b) for a, b in zip(starts, ends) if b - a == block and block >= 5]
    if regular:  # the equal blocks at once: batched least squares of k on (1, τ, τ²)
        a = np.array([r[0] for r in regular])
        idx = a[:, None] + np.arange(block)[None, :]
        t, k = ev[idx], idx.astype(float)
        mid, half = 0.5 * (t[:, :1] + t[:, -1:]), np.maximum(0.5 * (t[:, -1:] - t[:, :1]), 1e-300)
        tau = (t - mid) / half
        basis = np.stack([np.ones_like(tau), tau, tau * tau], axis=-1)  # (nb, block, 3)
        coef = np.linalg.solve(np.einsum("bij,bik->bjk", basis, basis), np.einsum("bij,bi->bj", basis, k)[..., None])[..., 0]
        rate = (coef[:, 1:2] + 2 * coef[:, 2:3] * tau) / half
        resid[idx] = (k - np.einsum("bij,bj->bi", basis, coef)) / rate
        dof += len(regular) * (block - 3)
    for a, b in zip(starts, ends):
        if (a, b) in regular:
            continue
        t, k = ev[a:b], np.arange(a, b, dtype=float)
        deg = 2 if b - a >= 5 else 1
        mid, half = 0.5 * (t[0] + t[-1]), max(0.5 * (t[-1] - t[0]), 1e-300)
        tau = (t - mid) / half  # scaled time: a well-conditioned fit
        coef = np.polyfit(tau, k, deg)
        rate = np.polyval(np.polyder(coef), tau) / half  # revolutions per second at each event
        resid[a:b] = (k - np.polyval(coef, tau)) / rate  # angle residual [rev] -> time [s]
        dof += (b - a) - deg - 1
    return resid, dof


def event_jitter(events, block: int = JITTER_EVENTS) -> float:
    """Scatter [s] of once-per-revolution event times about a smooth shaft angle.

    The k-th event marks the shaft angle 2πk.  Over each block of ``block`` consecutive events the angle
    is fitted as a quadratic in *time* (a constant angular acceleration: exact at constant speed and on a
    linear speed ramp, which a polynomial of the event time in k is not — on a run-up from 2 000 to
    20 000 r/min a quadratic t(k) misses by 36 ms); each residual angle is turned into time by the local
    speed, and the squares are pooled over the blocks with their degrees of freedom (n − 3 per block).
    A last block of fewer than 5 events joins the one before; 4 events alone get a straight line (a
    constant speed).  Fewer than 4 events: 0.
    """
    ev = np.asarray(events, dtype=float)
    if ev.size < 4:
        return 0.0
    resid, dof = _jitter_residuals(ev, int(block))
    return float(math.sqrt(float(np.sum(resid**2)) / max(dof, 1)))


def _rounded(times: np.ndarray, step: np.ndarray, t0: float, dt: float, offset: float) -> np.ndarray:
    """What a step edge's detector gives for edges at ``times`` + offset·Δt, less that offset [s]: the
    middle of the sample interval holding each (ramp events, ``~step``, unchanged)."""
    shifted = times + offset * dt
    cell = np.floor((shifted - t0) / dt)
    return np.where(step, t0 + (cell + 0.5) * dt - offset * dt, times)


#: an excess of the events' scatter over what their rounding and noise explain counts when its variance
#: exceeds this many standard errors of the scattered variance, sqrt(2/dof) (else it is chance)
EXCESS_SIGNIFICANCE = 2.0


def _excess_jitter(jitter: float, rounding: float, noise_std: float, n_events: int) -> float:
    """The events' scatter beyond their rounding and noise [s], or 0 when the excess variance is within
    EXCESS_SIGNIFICANCE standard errors of the measured one (pooled blocks: about 5/8 of the events are
    degrees of freedom).  Without steps (``rounding`` 0) the whole measured scatter beyond the noise counts."""
    if rounding <= 0:
        return math.sqrt(max(jitter**2 - noise_std**2, 0.0)) if jitter > noise_std else 0.0
    dof = max(n_events * (JITTER_EVENTS - 3) / JITTER_EVENTS, 1.0)
    explained = rounding**2 + noise_std**2
    if jitter**2 - explained <= EXCESS_SIGNIFICANCE * math.sqrt(2.0 / dof) * jitter**2:
        return 0.0
    return math.sqrt(jitter**2 - explained)


def edge_timing(signal, time, events, threshold: float | None = None, edge: str = "rising") -> EdgeTiming:
    """Timing uncertainty of keyphasor ``events`` found in ``signal`` (:func:`keyphasor_events`).

    From the record itself (:class:`EdgeTiming` for what each figure means): the sample interval and
    which events are steps (an edge faster than a sample: interpolating its two straddling samples gives
    the middle of the sample interval that holds the true edge) and which lie on a ramp; the noise on a
    ramp (σ_V / slope); the scatter of the events about a smooth shaft angle (:func:`event_jitter`), and
    the part of it that the steps' rounding does not explain (the same estimator applied to the rounding
    a smooth angle through the events would get, averaged over the grid's offset).  The rounding is a
    deterministic error: its mean over a window is bounded, not averaged (``systematic_bound``; a
    window's with :meth:`EdgeTiming.window`), and it is not counted in the random part.

    Parameters
    ----------
    signal : keyphasor samples [V];  time : sample times [s] (uniform);  events : event times [s]
    threshold : trigger level [V] (default the midpoint);  edge : "rising" or "falling"
    """
    s = np.asarray(signal, dtype=float)
    t = np.asarray(time, dtype=float)
    ev = np.asarray(events, dtype=float)
    dt = float(np.median(np.diff(t))) if t.size > 1 else math.nan
    if edge == "falling":
        s = -s
        threshold = None if threshold is None else -float(threshold)
    finite = s[np.isfinite(s)]
    lo, hi = (float(np.percentile(finite, 2)), float(np.percentile(finite, 98))) if finite.size else (0.0, 0.0)
    span = hi - lo
    low = finite[finite < lo + 0.1 * span]
    noise = float(1.4826 * np.median(np.abs(low - np.median(low)))) if low.size > 2 else 0.0
    j = np.clip(np.searchsorted(t, ev, side="right") - 1, 0, max(t.size - 2, 0))
    s0, s1 = s[j], s[np.minimum(j + 1, t.size - 1)]
    margin = RAMP_MARGIN * span
    on_ramp = (s0 > lo + margin) & (s0 < hi - margin) & (s1 > lo + margin) & (s1 < hi - margin)
    slope = np.abs(s1 - s0) / dt if dt > 0 else np.zeros_like(s0)
    with np.errstate(divide="ignore", invalid="ignore"):
        per_event_noise = np.where(slope > 0, noise / slope, 0.0)  # σ_V / slope of each event [s]
    ramp_std = float(np.median(per_event_noise[on_ramp])) if on_ramp.any() and noise > 0 else 0.0
    step = ~on_ramp
    step_noise = float(np.median(per_event_noise[step])) if step.any() and noise > 0 else 0.0
    # 10-90 % rise: samples inside the band around each event (an ideal step has none)
    band = (s > lo + 0.1 * span) & (s < hi - 0.1 * span)
    near = np.clip(j[:, None] + np.arange(-20, 22)[None, :], 0, t.size - 1)
    rise = float(np.median(band[near].sum(axis=1))) if ev.size else 0.0
    n_ev = int(ev.size)
    spr, drift, jitter, shortest, rounding = math.nan, math.inf, 0.0, math.nan, 0.0
    if n_ev >= 2 and dt > 0:
        spr = float((ev[-1] - ev[0]) / (n_ev - 1) / dt)
        shortest = float(np.min(np.diff(ev)))
        # how far the events' fractional sample positions move over the window
        drift = abs(spr - round(spr)) * (n_ev - 1)
        jitter = event_jitter(ev)
        if n_ev >= 4 and step.any():
            # the rounding a smooth shaft through the events would get, for every offset of the sample grid
            # (the smooth times from the smoothing spline: a block's own fit carries its events' rounding back
            # into the positions, and read the rounding's scatter 6 % low)
            smooth = smooth_event_times(ev, jitter) if jitter > 0.01 * dt else ev
            rounding = math.sqrt(float(np.mean([
                event_jitter(_rounded(smooth, step, float(t[0]), dt, (i + 0.5) / ROUNDING_OFFSETS)) ** 2
                for i in range(ROUNDING_OFFSETS)])))
    f_ramp = float(on_ramp.mean()) if n_ev else 0.0
    noise_std = math.sqrt(f_ramp * ramp_std**2 + (1.0 - f_ramp) * step_noise**2)
    excess = _excess_jitter(jitter, rounding, noise_std, ev.size)
    random_std = max(noise_std, excess)
    event_std = max(jitter, noise_std)
    out = EdgeTiming(sample_interval=dt, n_events=n_ev, on_ramp_fraction=f_ramp, rise_samples=rise, noise_v=noise,
                     ramp_std=ramp_std, step_std=dt / math.sqrt(12.0), jitter_std=jitter,
                     rounding_jitter_std=rounding, excess_jitter_std=excess, event_std=float(event_std),
                     samples_per_revolution=spr, shortest_revolution=shortest, drift_samples=float(drift),
                     whole=bool(drift < WHOLE_DRIFT), random_std=float(random_std), systematic_bound=0.0)
    if n_ev >= 2 and dt > 0 and t.size > 1:
        out._events, out._step, out._time = ev, step, t
        out._cell = (t[j], t[np.minimum(j + 1, t.size - 1)])  # the sample interval holding each true edge
        out._ramp_std = np.where(on_ramp, per_event_noise, 0.0)
        out.systematic_bound = _rounding_bound(out, float(t[0]), float(t[-1]))
    return out


# --- the bound of the rounding's mean over a window ------------------------------------------------------


def _window_mean(angle: EventAngle, values: np.ndarray) -> float:
    return float(np.mean(angle(values)))


def _rounding_bound(timing: EdgeTiming, t0: float, t1: float) -> float:
    """± bound [s] of the mean, over the samples in [t0, t1], of the record's angle error that the step
    events' rounding makes (module docstring of :class:`EdgeTiming`).

    The record's angle interpolates the events (:class:`EventAngle`, exact for a quadratic angle), so its
    error is that map applied to the events' angle errors d_k = 2πk − φ(t̂_k), φ the true angle.  φ is
    taken as a constant angular acceleration over the window: the least-squares quadratic φ̃ through the
    events plus an unknown quadratic p(t) = x0 + x1 s + x2 s².  Each step event's true edge lies in its
    sample interval (lo_k, hi_k], i.e. φ(lo_k) ≤ 2πk ≤ φ(hi_k) (ramp events: within RAMP_SIGMAS of their
    noise); both are linear in x, and so is the window's mean error M(x) = mean(A r) − Σ_j x_j mean(A s_j)
    (A the map, r_k = 2πk − φ̃(t̂_k)).  The bound is max |M| over that polytope: two linear programs
    (scipy's HiGHS).  It is ½ Δt at a whole number of samples per revolution (every edge in the same
    place of its interval), about Δt/(2q) at p/q samples and shrinks like 1/N where the positions drift.
    A window whose events no such shaft can fit (jitter, a speed that changes unevenly) is split in two and
    the halves' bounds are combined by their sample counts; below BOUND_MIN_EVENTS events, each event's
    own interval bounds it (the map's weights times the largest error the interval allows).
    """
    time = timing._time
    inside = (time >= t0) & (time <= t1)
    if not inside.any() or not timing._step.any():
        return 0.0
    bound_angle, speed = _bound_over(timing, np.flatnonzero(inside))
    return float(bound_angle / speed) if speed > 0 else 0.0


def _bound_over(timing: EdgeTiming, samples: np.ndarray) -> tuple[float, float]:
    """(bound of the mean angle error [rad], mean speed [rad/s]) over the record's ``samples`` (indices)."""
    from scipy.optimize import linprog

    ev, step, time = timing._events, timing._step, timing._time
    tw = time[samples]
    angle = EventAngle(ev, tw)
    i_lo, i_hi = int(angle.interval.min()), int(angle.interval.max())
    ks = np.arange(max(i_lo - 1, 0), min(i_hi + 3, ev.size))  # every event the window's angle depends on
    te = ev[ks]
    centre, half = 0.5 * (te[0] + te[-1]), max(0.5 * (te[-1] - te[0]), 1e-300)
    turns = 2 * math.pi * (ks - ks[0]).astype(float)
    coef = np.polyfit((te - centre) / half, turns, min(2, ks.size - 1))  # φ̃ [rad], from event ks[0]
    law = lambda tt: np.polyval(coef, (tt - centre) / half)  # noqa: E731
    # the window's mean speed (a time error δt is ω δt of angle: the bound is returned in angle)
    speed = float((law(tw[-1]) - law(tw[0])) / (tw[-1] - tw[0])) if tw.size > 1 else float(
        np.polyval(np.polyder(coef), (tw[0] - centre) / half) / half) if coef.size > 1 else 0.0
    if not step[ks].any():
        return 0.0, speed
    if ks.size < max(BOUND_MIN_EVENTS, 4):
        return _box_bound(timing, angle, ks), speed
    rate = np.polyval(np.polyder(coef), (te - centre) / half) / half  # φ̃' at the events [rad/s]
    n_all = ev.size

    def mean_of(values_at_ks):
        full = np.zeros(n_all)
        full[ks] = values_at_ks
        return _window_mean(angle, full)

    s_ev = (te - centre) / half
    r = turns - law(te)
    objective_const = mean_of(r)
    objective = np.array([mean_of(s_ev**j) for j in range(3)])  # M(x) = const − objective · x
    rows, rhs = [], []
    margin = 1e-9 * timing.sample_interval  # (floating point: an edge exactly on a sample)
    cell_lo, cell_hi = timing._cell[0][ks], timing._cell[1][ks]
    st = step[ks]
    for k in np.flatnonzero(st):  # φ̃(lo) + p(lo) <= 2πk + margin·ω <= ... φ̃(hi) + p(hi) + margin·ω
        a, b = (cell_lo[k] - centre) / half, (cell_hi[k] - centre) / half
        rows.append([1.0, a, a * a])
        rhs.append(turns[k] - law(cell_lo[k]) + margin * rate[k])
        rows.append([-1.0, -b, -b * b])
        rhs.append(-(turns[k] - law(cell_hi[k])) + margin * rate[k])
    ramp_tol = RAMP_SIGMAS * timing._ramp_std[ks] + margin
    for k in np.flatnonzero(~st):  # |r_k − p(t̂_k)| <= tolerance·ω
        sk = s_ev[k]
        rows.append([1.0, sk, sk * sk])
        rhs.append(r[k] + ramp_tol[k] * rate[k])
        rows.append([-1.0, -sk, -sk * sk])
        rhs.append(-r[k] + ramp_tol[k] * rate[k])
    a_ub, b_ub = np.asarray(rows), np.asarray(rhs)
    extremes = []
    for sign in (1.0, -1.0):  # minimise ±objective·x: M at its largest and its smallest
        res = linprog(sign * objective, A_ub=a_ub, b_ub=b_ub, bounds=[(None, None)] * 3, method="highs")
        if res.status != 0:
            break
        extremes.append(objective_const - float(objective @ res.x))
    if len(extremes) == 2:
        return max(abs(extremes[0]), abs(extremes[1])), speed
    if res.status == 2 and ks.size >= 2 * BOUND_MIN_EVENTS and samples.size > 2:  # infeasible: split the window
        cut = int(np.searchsorted(tw, ev[ks[ks.size // 2]]))
        if 0 < cut < samples.size:
            parts = [_bound_over(timing, samples[:cut]), _bound_over(timing, samples[cut:])]
            total = sum(b * n for (b, _s), n in zip(parts, (cut, samples.size - cut)))
            return total / samples.size, speed  # |mean| <= the halves' bounds weighted by their samples
    return _box_bound(timing, angle, ks), speed


#: windows of more events than this get the box bound's cheap form (no weight per event)
BOX_WEIGHTS_MAX = 64
#: the largest a C¹ Hermite cubic through values within ±1 with its parabolic slopes reaches, by hand:
#: 1 + max s(1 − s) = 1.25
HERMITE_OVERSHOOT = 1.25


def _box_bound(timing: EdgeTiming, angle: EventAngle, ks: np.ndarray) -> float:
    """Σ_k |w_k| D_k [rad]: each event's error as large as its own interval allows (D_k), the window's mean
    weights w_k of the map (one evaluation per event: for the few events of a short window); for more than
    BOX_WEIGHTS_MAX events, the largest D_k times the map's overshoot."""
    ev, step = timing._events, timing._step
    rate = np.gradient(2 * math.pi * np.arange(ev.size), ev) if ev.size > 1 else np.zeros(ev.size)
    lo, hi = timing._cell
    largest = np.where(step[ks], np.maximum(ev[ks] - lo[ks], hi[ks] - ev[ks]), RAMP_SIGMAS * timing._ramp_std[ks])
    if ks.size > BOX_WEIGHTS_MAX:
        return float(HERMITE_OVERSHOOT * np.max(largest * rate[ks]))
    total = 0.0
    for k, d in zip(ks, largest):
        unit = np.zeros(ev.size)
        unit[k] = 1.0
        total += abs(_window_mean(angle, unit)) * d * rate[k]
    return float(total)
