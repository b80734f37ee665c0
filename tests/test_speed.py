"""Keyphasor events, per-revolution speed and shaft angle against closed-form pulse trains.

The synthetic keyphasor is a trapezoid in *shaft angle*: the rising edge is a linear ramp of width
``w`` centred on φ = 2πk, so with the threshold at half height the exact event times are the solutions of
φ(t_k) = 2πk:
- constant speed f [rev/s]: t_k = (k - φ0/2π) / f
- linear ramp φ(t) = 2π (f0 t + a t²/2): t_k = (-f0 + sqrt(f0² + 2 a k)) / a.

Error budget of an interpolated crossing with Gaussian noise σ on a ramp of slope s [V/sample]: the two
straddling samples each carry σ, so the crossing time errs by about σ/s samples (rms) — 0.04 sample for
σ = 1 % of the 5 V pulse and a 4-sample edge (s = 1.25 V/sample).  Over ~100 events the maximum is below
~4 rms = 0.16 sample; the tests allow 0.25 sample.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from amb_validate.errors import ChannelError, InputError
from amb_validate.speed import (
    keyphasor_events,
    mean_speed_rpm,
    rotor_angle_from_events,
    speed_from_events,
)

FS = 50_000.0  # [Hz], NI-9215 rate used in the real files
HIGH = 5.0  # [V] pulse height


def trapezoid_pulse(phi, edge_samples_rad, duty=0.3):
    """Keyphasor voltage as a function of shaft angle: rising ramp centred on φ ≡ 0, falling at duty·2π."""
    psi = np.mod(phi + math.pi, 2 * math.pi) - math.pi  # in [-π, π)
    w = edge_samples_rad
    rise = np.clip(0.5 + psi / w, 0.0, 1.0)
    fall = np.clip(0.5 + (duty * 2 * math.pi - psi) / w, 0.0, 1.0)
    return HIGH * np.minimum(rise, fall)


def constant_speed_case(rpm=12_000.0, duration=0.5, phi0=-1.0, noise=0.01, seed=1):
    f = rpm / 60.0
    t = np.arange(int(duration * FS)) / FS
    phi = 2 * math.pi * f * t + phi0
    w = 4 * (2 * math.pi * f / FS)  # edge spans 4 samples
    rng = np.random.default_rng(seed)
    v = trapezoid_pulse(phi, w) + noise * HIGH * rng.standard_normal(t.size)
    k = np.arange(0, int(f * duration) + 2)
    exact = (k - phi0 / (2 * math.pi)) / f  # φ(t_k) = 2πk; the signal starts low (φ0 = -1 rad)
    return t, v, exact[(exact > 4 / FS) & (exact < t[-1] - 4 / FS)]


def test_constant_speed_event_times_within_a_quarter_sample():
    t, v, exact = constant_speed_case()
    events = keyphasor_events(v, t)
    assert events.size == exact.size
    assert np.max(np.abs(events - exact)) * FS < 0.25


def test_constant_speed_rpm():
    t, v, exact = constant_speed_case()
    events = keyphasor_events(v, t)
    rpm = speed_from_events(events)
    # per revolution: period 250 samples, each end errs < 0.25 sample -> relative error < 0.5/250
    assert np.max(np.abs(rpm / 12_000.0 - 1.0)) < 0.5 / 250
    # mean over ~100 revolutions: end errors over the whole span
    assert mean_speed_rpm(events) == pytest.approx(12_000.0, rel=0.5 / (FS * (events[-1] - events[0])))


def test_ramping_speed_closed_form():
    f0, a, duration = 50.0, 200.0, 0.5  # 3000 r/min ramping at 200 rev/s² to 9000 r/min
    t = np.arange(int(duration * FS)) / FS
    phi = 2 * math.pi * (f0 * t + 0.5 * a * t**2)
    # edge width: 4 samples at the final (fastest) speed, so the edge never spans < 4 samples
    w = 4 * (2 * math.pi * (f0 + a * duration) / FS)
    rng = np.random.default_rng(7)
    v = trapezoid_pulse(phi, w) + 0.01 * HIGH * rng.standard_normal(t.size)
    n_rev = int(f0 * duration + 0.5 * a * duration**2)
    k = np.arange(1, n_rev + 1)
    exact = (-f0 + np.sqrt(f0**2 + 2 * a * k)) / a
    exact = exact[exact < t[-1] - 4 / FS]
    events = keyphasor_events(v, t)
    assert events.size == exact.size
    # the edge is 4..12 samples wide (slower at the start), so the slope is at most 4x smaller there
    assert np.max(np.abs(events - exact)) * FS < 0.25
    # per-revolution speed = 1/period; the exact mean speed over [t_k, t_k+1] is 1/(t_k+1 - t_k) too
    rpm = speed_from_events(events)
    rpm_exact = 60.0 / np.diff(exact)
    period_samples = np.diff(exact) * FS
    assert np.all(np.abs(rpm / rpm_exact - 1) < 0.5 / period_samples)


def test_falling_edge_with_inverted_pulse():
    t, v, exact = constant_speed_case(noise=0.0)
    events = keyphasor_events(HIGH - v, t, edge="falling")
    assert events.size == exact.size
    assert np.max(np.abs(events - exact)) * FS < 1e-6  # noise-free linear edge: interpolation is exact


def test_noise_free_linear_edge_exact():
    t, v, exact = constant_speed_case(noise=0.0)
    events = keyphasor_events(v, t, threshold=HIGH / 2)
    np.testing.assert_allclose(events, exact, rtol=0, atol=1e-9 / FS)


def test_hysteresis_prevents_double_triggers_on_slow_noisy_edges():
    # a slow edge (40 samples) with noise σ = 5 % of the pulse crosses the threshold several times per edge
    f, phi0 = 100.0, -1.0
    t = np.arange(25_000) / FS
    phi = 2 * math.pi * f * t + phi0
    sigma = 0.05 * HIGH
    v = trapezoid_pulse(phi, 40 * 2 * math.pi * f / FS) + sigma * np.random.default_rng(3).standard_normal(t.size)
    n_rev = int(f * t[-1] + phi0 / (2 * math.pi)) + 1  # events k = 0 .. at φ = 2πk inside the record
    plain = keyphasor_events(v, t, threshold=HIGH / 2, hysteresis=0.0)
    assert plain.size > n_rev + 10  # the failure the hysteresis exists for really happens here
    # a band of 8σ (wider than the noise's peak-to-peak over a 40-sample edge) fires once per edge
    schmitt = keyphasor_events(v, t, threshold=HIGH / 2, hysteresis=8 * sigma)
    assert schmitt.size == n_rev
    assert np.all(np.abs(np.diff(schmitt) * f - 1.0) < 0.1)


def test_dead_time_drops_glitches():
    t, v, exact = constant_speed_case(noise=0.0)  # 200 rev/s: 250 samples per revolution
    v = v.copy()
    # one-sample glitches to full height 0.8 rev after each of the first five events, where the pulse
    # (duty 0.3) is low: each fires an extra event unless the dead time drops it
    v[np.round(exact[:5] * FS).astype(int) + 200] = HIGH
    assert keyphasor_events(v, t).size == exact.size + 5
    debounced = keyphasor_events(v, t, min_interval=0.9 / 200.0)
    np.testing.assert_allclose(debounced, exact, rtol=0, atol=1e-9)


def test_no_pulses_gives_no_events():
    t = np.arange(1000) / FS
    assert keyphasor_events(np.zeros(1000), t).size == 0
    assert keyphasor_events(np.full(1000, np.nan), t).size == 0


def test_nan_samples_do_not_fire():
    t, v, exact = constant_speed_case(noise=0.0)
    v = v.copy()
    v[(exact[3] * FS).astype(int) + 50] = np.nan  # in the high part of a pulse
    events = keyphasor_events(v, t)
    np.testing.assert_allclose(events, exact, atol=1e-9)


def test_rotor_angle_zero_mod_2pi_at_events_and_smooth_between():
    """Reference: hand-placed events.  The angle is 2πk at event k, increases, and continues a constant
    speed with a constant speed; between and outside irregular events it is C¹ (no kink at an event: the
    one-sided slopes agree to the sampling's resolution)."""
    events = np.array([0.01, 0.02, 0.035, 0.045])
    t = np.linspace(0.0, 0.06, 6001)
    angle = rotor_angle_from_events(events, t)
    at_events = rotor_angle_from_events(events, events)
    np.testing.assert_allclose(at_events, 2 * math.pi * np.arange(4), rtol=0, atol=1e-12)
    assert np.all(np.diff(angle) > 0)
    slope = np.diff(angle) / np.diff(t)
    for ev in events[1:-1]:  # C¹: the slope just before and just after an event agree
        i = int(np.searchsorted(t, ev))
        assert slope[i - 2] == pytest.approx(slope[i + 1], rel=0.02)
    # equally spaced events (a constant speed, 100 rev/s): the angle is that line, outside the events too
    even = np.arange(0.01, 0.05, 0.01)
    line = rotor_angle_from_events(even, t)
    np.testing.assert_allclose(line, 2 * math.pi * 100.0 * (t - 0.01), rtol=0, atol=1e-9)


def test_the_angle_through_the_events_of_an_accelerating_shaft_is_the_closed_form():
    """Issue 26 (keyphasor timing, finding 2).  Reference: the closed-form shaft angle of a linear speed ramp,
    φ(t) = ω0 t + α t²/2, and its events t_k = (√(ω0² + 4παk) − ω0)/α.  The straight line between events
    (the record's angle before) lies above the convex angle by a parabola of mean αT²/12 over each revolution: 0.87° at
    2 000 r/min on a 2 000 r/min/s ramp, hand computed (α = 209.4 rad/s², T = 30 ms); the angle through the
    events is exact inside them and for one revolution beyond either end."""
    w0 = alpha = 2000.0 * math.pi / 30.0  # 2 000 r/min, 2 000 r/min/s
    k = np.arange(0, 40)
    events = (np.sqrt(w0**2 + 4 * math.pi * alpha * k) - w0) / alpha + 0.05
    t = np.arange(0.0, events[-1] + 0.02, 1e-5)
    phi = w0 * (t - 0.05) + 0.5 * alpha * (t - 0.05) ** 2
    near = (t >= events[0] - (events[1] - events[0])) & (t <= events[-1] + (events[-1] - events[-2]))
    angle = rotor_angle_from_events(events, t)
    assert np.max(np.abs(angle - phi)[near]) < 1e-9
    first = (t >= events[0]) & (t < events[1])
    chord = np.interp(t, events, 2 * math.pi * k)
    period = events[1] - events[0]
    assert math.degrees(np.mean((chord - phi)[first])) == pytest.approx(
        math.degrees(alpha * period**2 / 12.0), rel=0.05)
    assert math.degrees(alpha * period**2 / 12.0) == pytest.approx(0.87, abs=0.02)


def test_a_smoothed_angle_keeps_a_steps_rounding_out_of_the_revolutions():
    """Reference: the same closed-form ramp, its events rounded to the middle of the 10 kHz sample interval
    that holds them (a step edge).  The angle through the rounded events errs by up to ½ sample of shaft angle
    at each event; smoothed with the events' scatter (Δt/√12) its error is a small fraction of that, and the
    smoothing keeps exact events of a constant acceleration exact."""
    w0 = alpha = 2000.0 * math.pi / 30.0
    k = np.arange(0, 300)
    dt = 1e-4
    events = (np.sqrt(w0**2 + 4 * math.pi * alpha * k) - w0) / alpha + 0.0123
    rounded = (np.floor(events / dt) + 0.5) * dt
    t = np.arange(int(rounded[-1] / dt)) * dt
    inside = (t > rounded[0]) & (t < rounded[-1])
    phi = w0 * (t - 0.0123) + 0.5 * alpha * (t - 0.0123) ** 2
    through = rotor_angle_from_events(rounded, t) - phi
    smooth = rotor_angle_from_events(rounded, t, event_std=dt / math.sqrt(12)) - phi
    middle = inside & (t > t[inside][0] + 0.25 * np.ptp(t[inside])) & (t < t[inside][-1] - 0.25 * np.ptp(t[inside]))
    rms = lambda e, m: float(np.sqrt(np.mean(e[m] ** 2)))  # noqa: E731
    assert rms(smooth, inside) < 0.2 * rms(through, inside)
    assert rms(smooth, middle) < 0.1 * rms(through, middle)
    exact = rotor_angle_from_events(events, t, event_std=dt / math.sqrt(12)) - phi
    assert np.max(np.abs(exact[inside])) < 1e-6


def test_rotor_angle_recovers_constant_speed_phase():
    t, v, exact = constant_speed_case()
    events = keyphasor_events(v, t)
    angle = rotor_angle_from_events(events, t)
    phi_true = 2 * math.pi * 200.0 * t - 1.0
    # the angle is counted from the first event: φ_true - angle is constant = 2π·(turn of first event)
    offset = phi_true - angle
    offset -= 2 * math.pi * np.round(offset[0] / (2 * math.pi))
    # event errors < 0.25 sample of a 250-sample revolution -> < 2π·0.25/250 rad (doubled for the ends)
    assert np.max(np.abs(offset)) < 2 * 2 * math.pi * 0.25 / 250


def test_rotor_angle_needs_two_events():
    with pytest.raises(ChannelError, match="at least 2"):
        rotor_angle_from_events([0.1], np.arange(10.0))


def test_speed_from_events_short_and_bad():
    assert speed_from_events([1.0]).size == 0
    assert speed_from_events([0.0, 0.005, 0.010]) == pytest.approx([12_000.0, 12_000.0])
    with pytest.raises(ChannelError):
        speed_from_events([0.0, 0.0])


def test_bad_edge_name():
    with pytest.raises(ChannelError, match="edge"):
        keyphasor_events(np.zeros(3), np.arange(3.0), edge="up")


def pulse_train(rpm=12000.0, fs=20000.0, t_end=0.1):
    """5 V pulses for the first 10 % of each revolution, 0 V otherwise [V]."""
    t = np.arange(int(round(t_end * fs))) / fs
    phase = (t * rpm / 60.0) % 1.0
    return t, np.where(phase < 0.1, 5.0, 0.0)


def test_keyphasor_with_a_nan_gap_is_refused_not_a_wrong_speed():
    # a dropout of 2.5 revolutions: its pulses were lost, the shaft angle gained 2π over 3 turns and the
    # speed came out low (on a recording with scattered NaNs: 4649 instead of 12000 r/min)
    from amb_validate.speed import keyphasor_events, rotor_angle_from_events

    t, v = pulse_train()
    v[(t > 0.041) & (t < 0.0535)] = np.nan
    events = keyphasor_events(v, t, 2.5)
    assert np.diff(events).max() > 2.5 * np.diff(events).min()  # the test input really lost events
    with pytest.raises(InputError, match="irregular revolutions"):
        rotor_angle_from_events(events, t)


def test_clean_keyphasor_and_a_steady_speed_ramp_pass():
    from amb_validate.speed import check_revolution_periods, keyphasor_events, rotor_angle_from_events

    t, v = pulse_train()
    events = keyphasor_events(v, t, 2.5)
    angle = rotor_angle_from_events(events, t)
    assert angle[-1] / (2 * np.pi) == pytest.approx((t[-1] - events[0]) * 200.0, rel=1e-3)  # 200 rev/s
    # a run-up from 6000 to 12000 r/min over 20 revolutions: consecutive periods differ by < 4 %
    periods = 60.0 / np.linspace(6000.0, 12000.0, 20)
    check_revolution_periods(np.concatenate(([0.0], np.cumsum(periods))))


# --- independent audit of the keyphasor timing (docs/testing.md): the angle's ends, the smoothing, the jitter


def _events_of(phi, n, t_hi):
    """Times where the closed-form angle ``phi`` reaches 2πk, k = 0..n−1 (bisection: scipy's brentq)."""
    from scipy.optimize import brentq

    return np.array([brentq(lambda t, k=k: phi(t) - 2 * math.pi * k, -1e-9, t_hi) for k in range(n)])


def test_the_angle_through_the_events_of_a_jerking_shaft_is_good_to_the_hand_bound_at_its_ends():
    """Reference: the closed-form angle of a constant jerk, φ = ω0 t + α t²/2 + J t³/6, which no parabola fits
    over the record (a constant acceleration, or any three of its events, would).  The cubic through the
    events errs, by hand, by at most (4/27)·h·|slope error| in an interval of length h; the slope of the
    parabola through an end event and its two neighbours errs by J h²/3 there, the centred one by J h²/6, so
    the end intervals are within 2 J h³/27 (equal spacing; the test allows twice that).  A slope at the first
    event taken from a parabola through far events is off by J·h·(record length)."""
    w0, alpha, jerk = 200.0, 100.0, 60.0
    phi = lambda t: w0 * t + 0.5 * alpha * t**2 + jerk * t**3 / 6  # noqa: E731
    ev = _events_of(phi, 300, 100.0)
    t = np.linspace(ev[0], ev[-1], 200001)
    err = np.abs(rotor_angle_from_events(ev, t) - phi(t))
    for inside, h in (((t < ev[1]), ev[1] - ev[0]), ((t > ev[-2]), ev[-1] - ev[-2])):
        assert np.max(err[inside]) < 2 * (2 * jerk * h**3 / 27)


def test_beyond_one_revolution_the_angle_continues_on_the_end_parabolas_tangent():
    """Reference: a constant acceleration φ = ω0 t + α t²/2 (its end parabolas are φ itself): for up to one
    revolution before the first event (after the last) the angle is φ, beyond that the tangent of φ at one
    revolution out, φ(t_e) + φ'(t_e)(t − t_e): value and slope continuous (C¹), a constant speed."""
    w0, alpha = 200.0, 200.0
    phi = lambda t: w0 * t + 0.5 * alpha * t * t  # noqa: E731
    k = np.arange(30)
    ev = (np.sqrt(w0**2 + 4 * math.pi * alpha * k) - w0) / alpha
    before, after = ev[1] - ev[0], ev[-1] - ev[-2]
    t = np.concatenate([np.linspace(ev[0] - 3 * before, ev[0] - before, 200),
                        np.linspace(ev[-1] + after, ev[-1] + 3 * after, 200)])
    edge = np.where(t < ev[0], ev[0] - before, ev[-1] + after)
    tangent = phi(edge) + (w0 + alpha * edge) * (t - edge)
    assert np.max(np.abs(rotor_angle_from_events(ev, t) - tangent)) < 1e-9


@pytest.mark.parametrize("end", ["start", "stop"])
def test_an_angle_past_a_standstill_does_not_turn_back(end):
    """Reference: a constant acceleration from (to) standstill, φ = 25 t² rad (a shaft starting from rest;
    time-reversed, one coasting to a stop 0.3 revolution after its last event).  The end parabola (the
    closed form itself) would reach zero speed inside the revolution before the first (after the last) event
    and turn back; the angle is then continued by the tangent from the event, φ(t_e) + φ'(t_e)(t − t_e), its
    speed the event's (module docstring of EventAngle: the parabola only while its speed stays above half)."""
    n, start = 16, 0.3  # the first event 0.3 revolution after standstill
    ev = np.sqrt(2 * math.pi * (np.arange(n) + start) / 25.0)  # φ(t_k) − φ(t_0) = 2πk
    speed = 50.0 * ev  # φ' = 50 t
    if end == "stop":  # time reversed: the shaft coasts to standstill 0.3 revolution after its last event
        ev, speed = np.sort(ev[-1] - ev), speed[::-1]
        te, we, span = ev[-1], speed[-1], ev[-1] - ev[-2]
        t = np.linspace(te, te + 2 * span, 1001)
    else:
        te, we, span = ev[0], speed[0], ev[1] - ev[0]
        t = np.linspace(te - 2 * span, te, 1001)
    angle = rotor_angle_from_events(ev, t)
    assert np.all(np.diff(angle) > 0)
    turns = 0.0 if end == "start" else 2 * math.pi * (n - 1)
    assert np.max(np.abs(angle - (turns + we * (t - te)))) < 1e-9


def test_the_smoothed_angle_of_an_exponential_spin_up_errs_less_than_its_events_scatter():
    """Reference: the closed-form angle of a spin-up against a viscous drag, ω = ω∞ (1 − e^(−t/τ)), whose
    angle is no polynomial (a constant acceleration is reproduced by any smoothing, whatever its weights),
    its events rounded to the middle of their 10 kHz sample interval (a step edge: scatter Δt/√12).  The
    spline is fitted to the events' own error (its weighted residual sum of squares the number of events, the
    weights 1/(ω σ) in angle), so its error against the truth, rms in units of ω σ, stays below 1 (0.40
    measured); weights 2π too small (revolutions for radians) let it leave the events by 2π σ (7.6)."""
    winf, tau, dt = 2000.0, 1.0, 1e-4
    phi = lambda t: winf * (t - tau * (1 - np.exp(-t / tau))) - 2 * math.pi * 8.0  # noqa: E731
    omega = lambda t: winf * (1 - np.exp(-t / tau))  # noqa: E731
    ev = _events_of(phi, 400, 20.0)
    rounded = (np.floor(ev / dt) + 0.5) * dt
    sigma = dt / math.sqrt(12.0)
    t = np.arange(int(rounded[0] / dt) + 1, int(rounded[-1] / dt)) * dt
    err = (rotor_angle_from_events(rounded, t, event_std=sigma) - phi(t)) / (omega(t) * sigma)
    assert math.sqrt(np.mean(err**2)) < 1.0


def test_event_jitter_is_the_block_fits_of_a_second_implementation():
    """Reference: a second implementation with numpy's polyfit (event_jitter's documented estimator): per block
    of 8 events the revolution count k fitted as a quadratic in time, each residual turned into time by the
    fitted polynomial's own derivative there, the squares pooled over n − 3 per block; 4 events alone: a
    straight line (n − 2).  On a hard spin-up (the speed doubles within the 16 events) where a wrong derivative
    (the quadratic's without its factor 2) moves each residual's conversion by a tenth."""
    from amb_validate.speed import event_jitter

    def by_hand(ev, deg):
        k = np.arange(ev.size, dtype=float)
        resid, dof = [], 0
        for a in range(0, ev.size, 8):
            t, kk = ev[a:a + 8], k[a:a + 8]
            coef = np.polyfit(t, kk, deg)
            resid.append((kk - np.polyval(coef, t)) / np.polyval(np.polyder(coef), t))
            dof += t.size - deg - 1
        return math.sqrt(np.sum(np.concatenate(resid) ** 2) / dof)

    exact = np.sqrt(2 * math.pi * (np.arange(16) + 0.5) / 25.0)  # φ = 25 t² from rest
    noisy = exact + np.random.default_rng(3).normal(0.0, 2e-3, exact.size)
    assert event_jitter(noisy) == pytest.approx(by_hand(noisy, 2), rel=1e-9)
    assert event_jitter(exact) < 1e-9
    four = exact[4:8]  # a straight line through four events of an accelerating shaft
    assert event_jitter(four) == pytest.approx(by_hand(four, 1), rel=1e-9) and event_jitter(four) > 1e-3


def _step_train(fs, rpm, n_rev, phase0):
    """(t, 5 V step pulses, the exact marks): a pulse over the first 0.5 rad of each revolution of the closed-form
    angle φ = ω t + phase0 (an ideal step edge, no sample on it)."""
    t = np.arange(int(n_rev * 60 / rpm * fs)) / fs
    ang = np.mod(2 * math.pi * rpm / 60 * t + phase0 + math.pi, 2 * math.pi) - math.pi
    marks = (2 * math.pi * np.arange(1, n_rev + 2) - phase0) / (2 * math.pi * rpm / 60)
    return t, 5.0 * ((ang >= 0) & (ang < 0.5)), marks[marks < t[-1]]


def test_a_low_threshold_step_is_bounded_by_the_far_end_of_its_sample_interval():
    """Reference: the closed-form angle of a 128-samples-per-revolution step train of three revolutions, its
    events found at a threshold of a quarter of the pulse (the interpolation puts a step's event a quarter of the
    way into the sample interval holding the true edge, so it is off by up to ¾ sample one way, ¼ the other).
    Too few events for the linear programs: each event's own interval bounds it, its far end: the bound is at
    least ¾ sample (the weights sum to one) and the record angle's mean error stays inside it for every phase
    offset, while coming near ¾ sample."""
    from amb_validate.speed import edge_timing

    fs, rpm = 25600.0, 12000.0
    omega, worst = rpm * math.pi / 30, 0.0
    for phase0 in np.random.default_rng(8).uniform(0.0, 2 * math.pi, 8):
        t, s, _marks = _step_train(fs, rpm, 3, phase0)
        ev = keyphasor_events(s, t, threshold=1.25)
        kt = edge_timing(s, t, ev, threshold=1.25)
        err = rotor_angle_from_events(ev, t) - (omega * t + phase0)
        err -= 2 * math.pi * np.round(np.mean(err) / (2 * math.pi))
        assert kt.n_events == 3 and 0.75 - 1e-9 <= kt.systematic_bound * fs <= 1.25 * 0.75
        assert abs(np.mean(err)) / omega <= kt.systematic_bound * (1 + 1e-6)
        worst = max(worst, abs(np.mean(err)) / omega * fs)
    assert worst > 0.6


def test_a_step_edges_figures_are_the_uniform_roundings_and_a_windows_random_part_averages():
    """Reference: a rounding uniform over one sample has the std Δt/√12 (by hand); independent random errors of
    std σ average over N events to σ/√N, and a time error δt is ω δt of shaft angle (EdgeTiming.angle_parts),
    while the systematic bound does not average."""
    from amb_validate.speed import edge_timing

    t, s, _marks = _step_train(25600.0, 12000.0, 40, 0.4)
    ev = keyphasor_events(s, t)
    kt = edge_timing(s, t, ev)
    assert kt.step_std == pytest.approx(1 / 25600 / math.sqrt(12.0), rel=1e-12)
    kt.random_std = 3e-6  # a stated random part (a step record has none of its own)
    omega = 1256.6
    random, bound = kt.angle_parts(omega)
    assert random == pytest.approx(omega * 3e-6 / math.sqrt(kt.n_events), rel=1e-12)
    assert bound == pytest.approx(omega * kt.systematic_bound, rel=1e-12)


@pytest.mark.parametrize("first", [3, 0])
def test_the_bound_of_a_one_revolution_window_is_the_worst_vertex_of_its_events_intervals(first):
    """Reference: brute force.  A window of one revolution has too few events for the linear programs: each
    event's error may lie anywhere in ±½ sample (its step's interval); the window's mean angle error is linear in
    those errors, so its largest magnitude is on a vertex of the box: every sign pattern of ±½ sample on the
    events the window's angle depends on, each applied by moving the event times themselves and taking the
    record angle again.  The bound is that maximum (a signed sum of the weights would let the neighbours'
    negative weights cancel: ½ sample exactly).  A revolution inside the record (five events: the linear
    programs) and the first one short of its end event (three events: each event's own interval)."""
    import itertools

    from amb_validate.speed import edge_timing

    fs, rpm = 25600.0, 12000.0
    t, s, _marks = _step_train(fs, rpm, 40, 0.4)
    ev = keyphasor_events(s, t)
    kt = edge_timing(s, t, ev)
    t0, t1 = float(ev[first]), float(ev[first + 1]) - (1e-9 if first == 0 else 0.0)
    bound = kt.window(t0, t1).systematic_bound
    inside = (t >= t0) & (t <= t1)
    base = rotor_angle_from_events(ev, t[inside])
    omega, half, worst = rpm * math.pi / 30, 0.5 / fs, 0.0
    for signs in itertools.product((-1.0, 1.0), repeat=7):  # events 0..6: every one the window's angle uses
        moved = ev.copy()
        moved[:7] += half * np.array(signs)
        worst = max(worst, abs(float(np.mean(rotor_angle_from_events(moved, t[inside]) - base))) / omega)
    assert bound == pytest.approx(worst, rel=2e-3)
    assert bound * fs > 0.55
