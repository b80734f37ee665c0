"""The one phase convention of the package, and the keyphasor's part of every phase interval.

Convention (Bently–Nevada, API 670/684 practice; stated in docs/phase.md)
-------------------------------------------------------------------------
* **Order phase = phase lag** θ_k: degrees of shaft rotation from the keyphasor mark to the next
  positive peak of the k-th order component, x(t) = A_k cos(k φ(t) − θ_k), φ the shaft angle
  (0 mod 2π at the mark).  Reported in **[0°, 360°)**.  A lag is what a vibration analyst reads off a
  Bently–Nevada display and what API 684 plots; it grows through a critical speed (by ~180° over
  one mode), so a lag never needs a sign to be explained.
* **Unbalance angle** β: where the heavy spot is, measured from the keyphasor mark *in the direction
  of rotation* (u = m_r e_r e^{jβ}), also in **[0°, 360°)**.  (At low speed the high spot lags the heavy
  spot by ~0°, so a lag θ and β are then related by θ ≈ −β mod 360°.)
* **Curves along speed** (Bode plots, run-up tables): the lag is unwrapped along the points from the
  first usable one, which is put in [0°, 360°); every later point is on the branch continuous with it
  (it may exceed 360°: a lag of 400° means one more turn of lag, not 40°).
* **Differences** of phases (simulated − measured, Kalman − least squares) are wrapped to (−180°, 180°]:
  a difference has no branch of its own.

Keyphasor timing
----------------
Every phase is referred to keyphasor events, whose timing error shifts it.
:func:`record_timing` reads the event-timing uncertainty from the record's own keyphasor samples
(:func:`amb_validate.speed.edge_timing`) and :func:`phase_interval` adds it to a statistical interval:
``half width = z·sqrt(σ_stat² + σ_kp²) + b_kp`` with σ_kp the random part (the events' noise, which
averages over the N revolutions of the window: σ/√N) and b_kp the systematic bound of the window's mean
rounding error (a step edge is timed at the middle of its sample interval: a deterministic error, whose
mean over the window is bounded exactly by the events' own sample intervals, :meth:`EdgeTiming.window
<amb_validate.speed.EdgeTiming.window>`: ±½ sample at a whole number of samples per revolution, about
±1/(2q) sample at p/q, less where the positions drift).  Both parts are reported.  docs/phase.md.
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi
#: two-sided 95 % normal quantile
Z95 = 1.959963984540054
#: a record whose shortest revolution is this fraction shorter than its mean one has a varying speed
SPEED_VARIES = 0.05


def wrap_positive(angle):
    """Angle(s) [rad] in [0, 2π) (the reporting range of lags and of the unbalance angle)."""
    a = np.mod(np.asarray(angle, dtype=float), TWO_PI)
    a = np.where(a >= TWO_PI, 0.0, a)  # mod can round up to 2π itself
    return float(a) if np.ndim(a) == 0 else a


def wrap_difference(angle):
    """Phase difference(s) [rad] in (−π, π]."""
    a = np.asarray(angle, dtype=float)
    w = -np.mod(-a + math.pi, TWO_PI) + math.pi
    return float(w) if np.ndim(w) == 0 else w


def lag_from_phasor(phasor):
    """Phase lag θ [rad] in [0, 2π) of phasor(s) X = A e^{−jθ} (``metrics._orders`` convention)."""
    return wrap_positive(-np.angle(phasor))


def unwrap_along(angle, valid=None):
    """Unwrap phase(s) [rad] along a curve: the first valid point in [0, 2π), the rest continuous with it.

    Parameters
    ----------
    angle : (n,) [rad];  valid : (n,) bool, points whose phase means something (e.g. amplitude above
        noise); the others are NaN in the result.
    """
    a = np.asarray(angle, dtype=float)
    out = np.full(a.shape, np.nan)
    ok = np.isfinite(a) if valid is None else (np.asarray(valid, bool) & np.isfinite(a))
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        return out
    u = np.unwrap(a[idx])
    u -= TWO_PI * math.floor(u[0] / TWO_PI)
    out[idx] = u
    return out


def near_branch(angle, reference):
    """``angle`` [rad] moved by whole turns onto the branch nearest ``reference`` [rad] (e.g. a Kalman
    history plotted beside its least-squares line)."""
    a = np.asarray(angle, dtype=float)
    return a + TWO_PI * np.round((reference - a) / TWO_PI)


def record_timing(record, *, edge: str = "rising", threshold=None):
    """:class:`amb_validate.speed.EdgeTiming` of a common-data-model record's keyphasor, or None.

    Reads ``keyphasor`` (raw samples [V]) and ``keyphasor_event_time`` [s] (what
    :func:`amb_validate.calibration.to_displacement` adds); without the raw samples only the jitter of
    the events and the sample interval are known: step edges are then assumed (the safe side)."""
    from amb_validate.speed import edge_timing

    if "keyphasor_event_time" not in record.variables:
        return None
    events = np.asarray(record["keyphasor_event_time"].values, dtype=float)
    events = events[np.isfinite(events)]
    time = np.asarray(record["time"].values, dtype=float)
    if "keyphasor" in record.variables and record["keyphasor"].dims == ("time",):
        signal = np.asarray(record["keyphasor"].values, dtype=float)
    else:  # no samples: a step (no ramp to interpolate on) at the events
        signal = np.zeros_like(time)
        idx = np.searchsorted(time, events)
        for i in idx:
            signal[i:i + 2] = 1.0
    return edge_timing(signal, time, events, threshold=threshold, edge=edge)


def window_timing(timing, t0: float, t1: float, events=None):
    """``timing`` for a phase fitted over [t0, t1] [s]: the events inside it (the count that averages the
    random part) and the bound of the rounding's mean over that window
    (:meth:`amb_validate.speed.EdgeTiming.window`).  ``events`` is not needed (kept for callers)."""
    if timing is None:
        return None
    return timing.window(float(t0), float(t1))


def phase_interval(value: float, statistical_std: float, timing=None, omega: float | None = None,
                   z: float = Z95) -> dict:
    """Interval of a keyphasor-referenced phase [rad] with the keyphasor's timing included.

    Returns ``{"low", "high", "half_width", "statistical_half_width", "timing_std", "timing_bound"}``
    [rad]: half width = z·sqrt(σ_stat² + σ_kp²) + b_kp.  Without ``timing`` (no keyphasor analysis) the
    interval is the statistical one."""
    kp_std, kp_bound = (0.0, 0.0) if timing is None or omega is None else timing.angle_parts(float(omega))
    half = z * math.hypot(statistical_std, kp_std) + kp_bound
    return {"low": value - half, "high": value + half, "half_width": half,
            "statistical_half_width": z * statistical_std, "timing_std": kp_std, "timing_bound": kp_bound}


def timing_note(record, role: str = "measured") -> str | None:
    """One line on what the keyphasor's timing adds to ``record``'s keyphasor-referenced phases (the 1X
    phase of ``compare``, the lags of ``runup``), or None without a keyphasor: the systematic bound of a
    phase fitted over the whole record and an event's scatter (what one revolution's phase sees; its noise
    part averages over the revolutions of a longer fit), in degrees of shaft angle.  A time error δt is
    ω·δt of shaft angle: on a record whose speed varies (a run-up) the degrees are given at its highest
    speed, the largest they get."""
    timing = record_timing(record)
    if timing is None or not timing.n_events >= 2 or not math.isfinite(timing.samples_per_revolution):
        return None
    period = timing.samples_per_revolution * timing.sample_interval  # the mean revolution [s]
    shortest = getattr(timing, "shortest_revolution", period)
    varies = math.isfinite(shortest) and shortest < (1.0 - SPEED_VARIES) * period
    per_second = 360.0 / (shortest if varies else period)  # degrees of shaft angle per second of time
    per_event = per_second * timing.event_std
    bound = per_second * timing.systematic_bound
    at = f" at the highest speed, {60.0 / shortest:.0f} r/min" if varies else ""
    if timing.on_ramp_fraction > 0.5:
        kind = "edges interpolated on their ramp"
    elif timing.whole:
        kind = "step edges at a whole number of samples per revolution: the rounding is the same every revolution"
    else:
        kind = "step edges: the rounding's mean over the events bounded by their sample intervals"
    return (f"{role}: keyphasor timing adds ±{bound:.3g}° (systematic bound) and {per_event:.2g}° per event{at} "
            f"(scatter, {timing.n_events} events, {timing.samples_per_revolution:.5g} samples/rev; {kind}) to its "
            "phases")
