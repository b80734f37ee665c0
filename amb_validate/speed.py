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
keyphasor event, linear in time between events, and extrapolated before the first and after the last event
with the speed of the neighbouring revolution.
"""

from __future__ import annotations

import math

import numpy as np

from amb_validate.errors import ChannelError

__all__ = [
    "keyphasor_events",
    "edge_timing",
    "event_jitter",
    "EdgeTiming",
    "speed_from_events",
    "rotor_angle_from_events",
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


def rotor_angle_from_events(times, time) -> np.ndarray:
    """Unwrapped shaft angle at the sample times, 0 (mod 2π) at every keyphasor event.

    Parameters
    ----------
    times : array_like
        Keyphasor event times [s], increasing, at least two.
    time : array_like
        Sample times [s], increasing.

    Returns
    -------
    ndarray
        Angle [rad]: ``2πk`` at event k, linear in between, extrapolated before the first (after the
        last) event with the speed of the first (last) revolution.
    """
    ev = np.asarray(times, dtype=float)
    t = np.asarray(time, dtype=float)
    if ev.size < 2:
        raise ChannelError(f"keyphasor: {ev.size} event(s) found, at least 2 are needed for a shaft angle")
    if np.any(np.diff(ev) <= 0):
        raise ChannelError("keyphasor: event times are not strictly increasing")
    check_revolution_periods(ev)
    turns = np.arange(ev.size, dtype=float)
    angle = np.interp(t, ev, turns)
    # outside the events: linear with the neighbouring revolution's speed (t is increasing, so the
    # extrapolated parts are slices at the ends)
    first = int(np.searchsorted(t, ev[0], side="left"))
    last = int(np.searchsorted(t, ev[-1], side="right"))
    angle[:first] = (t[:first] - ev[0]) / (ev[1] - ev[0])
    angle[last:] = turns[-1] + (t[last:] - ev[-1]) / (ev[-1] - ev[-2])
    angle *= 2.0 * math.pi
    return angle


# --- how well the keyphasor times the shaft -----------------------------------------------------------

#: an edge whose two threshold-straddling samples both lie inside this fraction of the pulse span
#: (measured from each level) is on the ramp: linear interpolation there is unbiased
RAMP_MARGIN = 0.05
#: the fractional sample position of the events drifts by less than this many samples over the window:
#: the number of samples per revolution is "whole" and a step edge's rounding is the same on every
#: revolution (systematic, bounded by ±½ sample)
WHOLE_DRIFT = 1.0


class EdgeTiming:
    """How well keyphasor events time the shaft (:func:`edge_timing`).  All times in seconds.

    Attributes
    ----------
    sample_interval : Δt [s];  n_events : events analysed
    on_ramp_fraction : fraction of events whose interpolation lies on the edge's ramp (both straddling
        samples strictly between the pulse levels): unbiased, error from the noise on the ramp only
    rise_samples : median 10–90 % rise of the edges [samples] (0: an ideal step)
    noise_v : RMS noise on the keyphasor's low level [V]
    ramp_std : std of one ramp-interpolated event from that noise, σ_V / slope [s] (0 without ramps)
    step_std : std of one step event, Δt/√12 [s] (its rounding, uniform over one sample)
    jitter_std : scatter of the events about a smooth shaft angle [s] (:func:`event_jitter`)
    samples_per_revolution : mean Δt-periods per revolution;  shortest_revolution : the shortest
        revolution period [s] (the highest speed);  drift_samples : how far the events'
        fractional sample position moves over the window [samples]
    whole : a whole (or near-whole) number of samples per revolution (drift < :data:`WHOLE_DRIFT`)
    random_std : std of one event time that averages out over revolutions [s]
    systematic_bound : ± bound of the error common to every event [s]: ½ Δt for step edges at a whole
        number of samples per revolution (then the rounding does not average out), else 0
    """

    def __init__(self, **kw):
        self.__dict__.update(kw)

    def to_dict(self) -> dict:
        return dict(self.__dict__)

    def __repr__(self) -> str:
        return (f"<EdgeTiming {self.n_events} events, {self.samples_per_revolution:.6g} samples/rev"
                f"{' (whole)' if self.whole else ''}, on ramp {self.on_ramp_fraction:.0%}, random "
                f"{self.random_std * 1e6:.3g} µs, systematic ±{self.systematic_bound * 1e6:.3g} µs>")

    def angle_parts(self, omega: float) -> tuple[float, float]:
        """(random std, systematic bound) of the phase [rad] that the events give a fit over the
        window at speed ``omega`` [rad/s]: the random part averages over the events, the systematic one not."""
        n = max(self.n_events, 1)
        return omega * self.random_std / math.sqrt(n), omega * self.systematic_bound


#: consecutive events per block of :func:`event_jitter`'s fit (three coefficients: 5 degrees of freedom
#: per block; short enough that a run-up's angular acceleration is constant over it)
JITTER_EVENTS = 8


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
    n = ev.size
    if n < 4:
        return 0.0
    starts = list(range(0, n, block))
    if n - starts[-1] < 5 and len(starts) > 1:  # too short for a quadratic with a residual: joins the last
        starts.pop()
    bounds = list(zip(starts, starts[1:] + [n]))
    squares, dof = 0.0, 0
    for a, b in bounds:
        t, k = ev[a:b], np.arange(a, b, dtype=float)
        deg = 2 if b - a >= 5 else 1
        mid, half = 0.5 * (t[0] + t[-1]), max(0.5 * (t[-1] - t[0]), 1e-300)
        tau = (t - mid) / half  # scaled time: a well-conditioned fit
        coef = np.polyfit(tau, k, deg)
        rate = np.polyval(np.polyder(coef), tau) / half  # revolutions per second at each event
        resid = (k - np.polyval(coef, tau)) / rate  # angle residual [rev] -> time [s]
        squares += float(np.sum(resid ** 2))
        dof += (b - a) - deg - 1
    return float(math.sqrt(squares / max(dof, 1)))


def edge_timing(signal, time, events, threshold: float | None = None, edge: str = "rising") -> EdgeTiming:
    """Timing uncertainty of keyphasor ``events`` found in ``signal`` (:func:`keyphasor_events`).

    Three parts, each from the record itself: the sample interval and the edge's rise over samples
    (an edge faster than a sample is a step: interpolating its two straddling samples gives the middle of
    the sample interval, off by up to ±½ Δt); the noise on the ramp of a finite edge (σ_V / slope); and
    the jitter of the once-per-revolution times about a smooth speed.  Where the number of samples per
    revolution is whole or near-whole, a step's rounding is the same on every revolution: it does not
    average out, and is returned as a systematic bound of ±½ Δt instead.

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
    ramp_std = float(np.median(noise / slope[on_ramp])) if on_ramp.any() and noise > 0 else 0.0
    # 10-90 % rise: samples inside the band around each event (an ideal step has none)
    band = (s > lo + 0.1 * span) & (s < hi - 0.1 * span)
    near = np.clip(j[:, None] + np.arange(-20, 22)[None, :], 0, t.size - 1)
    rise = float(np.median(band[near].sum(axis=1))) if ev.size else 0.0
    n_ev = int(ev.size)
    spr, drift, jitter, shortest = math.nan, math.inf, 0.0, math.nan
    if n_ev >= 2 and dt > 0:
        spr = float((ev[-1] - ev[0]) / (n_ev - 1) / dt)
        shortest = float(np.min(np.diff(ev)))
        # how far the events' fractional sample positions move over the window (a whole sample covered:
        # a step's rounding takes every value once and averages out)
        drift = abs(spr - round(spr)) * (n_ev - 1)
        jitter = event_jitter(ev)
    step_fraction = 1.0 - float(on_ramp.mean()) if n_ev else 1.0
    whole = bool(drift < WHOLE_DRIFT)
    step_std = dt / math.sqrt(12.0)
    per_event = math.hypot(ramp_std * (1.0 - step_fraction), step_std * step_fraction)
    systematic = 0.5 * dt if (whole and step_fraction > 0) else 0.0
    if whole and step_fraction > 0:  # the step's rounding is the common error: only the noise is random
        per_event = ramp_std * (1.0 - step_fraction)
    random_std = max(per_event, jitter if not whole else per_event)
    return EdgeTiming(sample_interval=dt, n_events=n_ev, on_ramp_fraction=float(on_ramp.mean()) if n_ev else 0.0,
                      rise_samples=rise, noise_v=noise, ramp_std=ramp_std, step_std=step_std, jitter_std=jitter,
                      samples_per_revolution=spr, shortest_revolution=shortest, drift_samples=float(drift), whole=whole,
                      random_std=float(random_std), systematic_bound=float(systematic))
