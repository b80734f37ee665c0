"""Critical speeds from a 1X curve (API 684: peak, half-power band, amplification factor; or the phase alone)
and the in-phase reference lag: functions of a speed grid and complex 1X vectors, used by the run-up
analysis (:mod:`amb_validate.runup`) and by the validation budget (:mod:`amb_validate.vv`).
"""

from __future__ import annotations

import math

import numpy as np

from amb_validate.metrics.phase import unwrap_along

#: relative speed change over a record below which it is called "constant" rather than a run-up (no
#: critical speed can be read from it; :func:`amb_validate.runup.tracking` names the direction by it too)
CONSTANT_SPEED = 0.01

#: the half-power level of API 684 (1/√2 of the peak amplitude)
HALF_POWER = 1.0 / math.sqrt(2.0)


#: least prominence of a 1X peak, as a fraction of the curve's largest amplitude
MIN_PROMINENCE = 0.10


#: least 1X amplitude, as a fraction of the largest, of the points whose phase the phase-only reading uses
PHASE_MIN_FRACTION = 0.02


def _crossing(x, y, level, i, j):
    """x where y crosses ``level`` between points i and j (linear)."""
    if y[j] == y[i]:
        return float(x[i])
    return float(x[i] + (level - y[i]) / (y[j] - y[i]) * (x[j] - x[i]))


def _speed_at_lag(speed, lag, target, lo, hi):
    """First speed in [lo, hi] where the (unwrapped) lag crosses ``target`` (NaN if it does not)."""
    inside = np.flatnonzero((speed >= lo) & (speed <= hi))
    if inside.size < 2:
        inside = np.arange(speed.size)
    s, g = speed[inside], lag[inside] - target
    cross = np.flatnonzero(np.sign(g[:-1]) != np.sign(g[1:]))
    if cross.size == 0:
        return math.nan
    i = int(cross[0])
    return _crossing(s, g, 0.0, i, i + 1)


def read_critical_speeds(speed_rpm, vector, *, min_prominence: float = MIN_PROMINENCE,
                         phase_reference_deg: float | None = None,
                         assumed_in_phase_lag_deg: float | None = None) -> list[dict]:
    """Critical speeds of one 1X curve (module docstring): API 684 half-power AF and the phase reading.

    Parameters
    ----------
    speed_rpm : (n,) speeds [r/min];  vector : (n,) complex 1X vectors X = A e^{−jθ} [m]
    min_prominence : least prominence of a peak as a fraction of the largest amplitude
    phase_reference_deg : lag [deg] meaning "in phase with the unbalance", known (from the unbalance
        angle): the phase reading is then where the lag is 90° past it; default unknown: the half-power
        midpoint for a peak, and for the phase-only reading ``assumed_in_phase_lag_deg``
    assumed_in_phase_lag_deg : the in-phase lag [deg] the phase-only reading assumes when the unbalance
        angle is unknown (e.g. another record's, so that a recording and its simulation share one
        reference); default the lag of this curve at its lowest speed with a usable 1X
        (:func:`low_speed_lag`)

    Returns
    -------
    list of dict  ``speed_peak_rpm``, ``amplitude_peak_m``, ``n1_rpm``, ``n2_rpm``, ``amplification_factor``
        (None when a half-power point is outside the range), ``speed_phase_rpm``, ``phase_change_deg``,
        ``lag_at_peak_deg``, ``method`` ("1X peak", "phase only", or "no reading" when the speed varies by
        less than :data:`CONSTANT_SPEED` of its mean), ``phase_reference``
        (what the phase reading is 90° past, in words) and ``note``.
    """
    from scipy.signal import find_peaks

    speed = np.asarray(speed_rpm, dtype=float)
    vec = np.asarray(vector, dtype=complex)
    order = np.argsort(speed, kind="stable")
    speed, vec = speed[order], vec[order]
    amp = np.abs(vec)
    lag = unwrap_along(-np.angle(vec))  # the first point in [0, 2π), continuous along speed (metrics/phase.py)
    if speed.size < 3 or not np.any(amp > 0):
        return []
    if _speed_span(speed) < CONSTANT_SPEED:  # a constant-speed record says nothing about a resonance
        return [_no_reading(speed)]
    peaks, _props = find_peaks(amp, prominence=min_prominence * float(amp.max()))
    out = []
    for i in peaks:
        level = HALF_POWER * amp[i]
        below = np.flatnonzero(amp[:i] < level)
        above = np.flatnonzero(amp[i:] < level)
        n1 = _crossing(speed, amp, level, below[-1], below[-1] + 1) if below.size else math.nan
        n2 = _crossing(speed, amp, level, i + above[0] - 1, i + above[0]) if above.size else math.nan
        af = speed[i] / (n2 - n1) if math.isfinite(n1) and math.isfinite(n2) and n2 > n1 else math.nan
        rec = {
            "method": "1X peak",
            "speed_peak_rpm": float(speed[i]),
            "amplitude_peak_m": float(amp[i]),
            "n1_rpm": n1,
            "n2_rpm": n2,
            "amplification_factor": af,
            "lag_at_peak_deg": float(np.degrees(lag[i])),
            "speed_phase_rpm": math.nan,
            "phase_change_deg": math.nan,
            "phase_reference": "",
            "note": "",
        }
        if math.isfinite(af):
            lag1, lag2 = np.interp([n1, n2], speed, lag)
            rec["phase_change_deg"] = float(np.degrees(lag2 - lag1))
            if phase_reference_deg is None:
                target = 0.5 * (lag1 + lag2)
                rec["phase_reference"] = "the lag midway between N1 and N2"
            else:  # the in-phase lag is known: the critical is where the lag is 90° past it (mod 360°)
                ref = math.radians(float(phase_reference_deg)) + 0.5 * math.pi
                target = ref + 2 * math.pi * round((0.5 * (lag1 + lag2) - ref) / (2 * math.pi))
                rec["phase_reference"] = f"90 deg past the in-phase lag {float(phase_reference_deg):g} deg"
            rec["speed_phase_rpm"] = _speed_at_lag(speed, lag, target, n1, n2)
            if af < 2.5:
                rec["note"] = "AF < 2.5: critically damped (API 684)"
        else:
            rec["note"] = "a half-power point lies outside the tracked speeds: AF not measurable"
        out.append(rec)
    if not out:
        out.append(_phase_only(speed, vec, amp, PHASE_MIN_FRACTION, phase_reference_deg, assumed_in_phase_lag_deg))
    return out


def low_speed_lag(speed_rpm, vector, *, min_fraction: float = PHASE_MIN_FRACTION) -> tuple[float, float]:
    """(speed [r/min], lag [deg] in (−180°, 180°]) of a 1X curve at its lowest speed whose amplitude is at
    least ``min_fraction`` of the largest: the in-phase lag a reading assumes when the unbalance angle is
    unknown (late by the lag the response already has there)."""
    speed = np.asarray(speed_rpm, dtype=float)
    vec = np.asarray(vector, dtype=complex)
    order = np.argsort(speed, kind="stable")
    speed, vec = speed[order], vec[order]
    amp = np.abs(vec)
    if not np.any(amp > 0):
        return math.nan, math.nan
    i0 = int(np.flatnonzero(amp >= min_fraction * float(amp.max()))[0])
    return float(speed[i0]), float(np.degrees(-np.angle(vec[i0])))


def _phase_only(speed, vec, amp, min_fraction, phase_reference_deg, assumed_deg=None) -> dict:
    """The phase reading of a curve without a 1X peak: where the lag is 90° past the in-phase lag.

    Only points with at least ``min_fraction`` of the largest amplitude are used (the phase of a vector
    lost in noise, e.g. after slow-roll compensation at low speed, means nothing); the in-phase lag is
    ``phase_reference_deg`` (known), else ``assumed_deg``, else the lag of the first such point.
    """
    i0 = int(np.flatnonzero(amp >= min_fraction * float(amp.max()))[0])
    lag = unwrap_along(-np.angle(vec[i0:]))
    given = phase_reference_deg if phase_reference_deg is not None else assumed_deg
    if given is None:
        ref, ref_text = lag[0], f"the lag at {speed[i0]:.0f} r/min (lowest usable speed; assumed in phase)"
    else:
        ref = math.radians(float(given))
        lag = lag + 2 * math.pi * round((ref - lag[0]) / (2 * math.pi))  # the branch nearest the in-phase lag
        ref_text = (f"{float(given):.1f} deg (from the unbalance angle)" if phase_reference_deg is not None
                    else f"{float(given):.1f} deg (given; assumed in phase)")
    crossing = _speed_at_lag(speed[i0:], lag, ref + 0.5 * math.pi, speed[i0], speed[-1])
    return {
        "method": "phase only",
        "speed_peak_rpm": math.nan, "amplitude_peak_m": math.nan, "n1_rpm": math.nan, "n2_rpm": math.nan,
        "amplification_factor": math.nan, "lag_at_peak_deg": math.nan,
        "speed_phase_rpm": crossing,
        "phase_change_deg": float(np.degrees(lag[-1] - lag[0])),
        "phase_reference": f"90 deg past {ref_text}",
        "note": _phase_only_note(speed, math.isfinite(crossing)),
    }


def _phase_only_note(speed, crossed: bool) -> str:
    """What a curve without a 1X peak says: a critically damped mode when the lag passes 90° past the
    in-phase lag inside the range (the phase of a mode moves through it with or without amplification),
    else no critical speed in the range (a mode outside it, or none)."""
    where = f"no 1X amplitude peak in {speed[0]:.0f}..{speed[-1]:.0f} r/min"
    if crossed:
        return (f"{where}, but the lag passes 90 deg past the in-phase lag inside it: a critically damped mode "
                "(no resonance amplification); speed_phase_rpm is where the lag is 90 deg past the in-phase lag")
    return (f"{where} and the lag does not pass 90 deg past the in-phase lag: no critical speed in this range "
            "(a mode below or above it, or none)")


def _speed_span(speed) -> float:
    """(max − min) / mean of the tracked speeds [-]."""
    mean = float(np.mean(speed))
    return float(np.ptp(speed)) / mean if mean > 0 else 0.0


def _no_reading(speed) -> dict:
    """The record of a curve whose speed hardly varies (< :data:`CONSTANT_SPEED` of its mean): neither a
    peak nor a phase reading exists, and nothing about damping follows from it."""
    nan = math.nan
    return {
        "method": "no reading",
        "speed_peak_rpm": nan, "amplitude_peak_m": nan, "n1_rpm": nan, "n2_rpm": nan,
        "amplification_factor": nan, "lag_at_peak_deg": nan, "speed_phase_rpm": nan, "phase_change_deg": nan,
        "phase_reference": "",
        "note": (f"the speed hardly varies ({float(np.min(speed)):.0f}..{float(np.max(speed)):.0f} r/min, "
                 f"{100 * _speed_span(speed):.2g} % of its mean): a constant-speed record shows no critical "
                 "speed and says nothing about damping; record a run-up or coast-down through the speed range"),
    }


