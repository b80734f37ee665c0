"""The one phase convention (metrics/phase.py) and the keyphasor's timing (speed.edge_timing).

References: hand-computed angles; the ±½-sample rounding of a step edge; an ideal ramp's exact
interpolation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amb_validate.metrics.phase import lag_from_phasor, phase_interval, unwrap_along, wrap_difference, wrap_positive
from amb_validate.speed import edge_timing, keyphasor_events


def test_reporting_ranges():
    assert wrap_positive(-0.1) == pytest.approx(2 * math.pi - 0.1)
    assert wrap_positive(2 * math.pi) == 0.0 and wrap_positive(7.0) == pytest.approx(7.0 - 2 * math.pi)
    assert wrap_difference(math.radians(190)) == pytest.approx(math.radians(-170))
    assert wrap_difference(math.pi) == pytest.approx(math.pi)  # (−π, π]
    # x = A cos(φ − θ) with θ = 100°: phasor A e^{−jθ}; the lag reads 100°, not −260° or 460°
    assert math.degrees(lag_from_phasor(2.0 * np.exp(-1j * math.radians(100)))) == pytest.approx(100)
    assert math.degrees(lag_from_phasor(np.exp(-1j * math.radians(-175)))) == pytest.approx(185)


def test_a_bode_curve_is_continuous_from_its_first_point():
    lag = np.radians([350.0, 10.0, 60.0, 170.0, 200.0])  # through a critical: the lag grows past 360°
    u = np.degrees(unwrap_along(lag))
    np.testing.assert_allclose(u, [350, 370, 420, 530, 560])
    v = np.degrees(unwrap_along(np.radians([-20.0, 10.0, 40.0]), valid=[False, True, True]))
    assert np.isnan(v[0]) and v[1:] == pytest.approx([10, 40])


def test_interval_parts_add_as_documented():
    class T:
        def angle_parts(self, omega):
            return 0.003, 0.02

    q = phase_interval(1.0, 0.004, T(), omega=1.0)
    assert q["half_width"] == pytest.approx(1.959963984540054 * 0.005 + 0.02)
    assert q["low"] == pytest.approx(1.0 - q["half_width"]) and q["timing_bound"] == 0.02


def _pulse_train(fs, rpm, rise_samples, n_rev=20, phase0=0.3):
    t = np.arange(int(n_rev * 60 / rpm * fs)) / fs
    phi = 2 * math.pi * rpm / 60 * t + phase0
    ang = np.mod(phi + math.pi, 2 * math.pi) - math.pi
    rise = rise_samples * 2 * math.pi * rpm / 60 / fs
    if rise > 0:
        s = np.clip((ang + rise / 2) / rise, 0, 1) * np.clip((0.5 - ang + rise / 2) / rise, 0, 1)
    else:
        s = ((ang >= 0) & (ang < 0.5)).astype(float)
    marks = (2 * math.pi * np.arange(1, n_rev + 2) - phase0) / (2 * math.pi * rpm / 60)
    return t, 5.0 * s, marks[marks < t[-1]]


def test_step_edges_at_whole_samples_per_revolution_are_a_systematic_half_sample():
    t, s, marks = _pulse_train(25600, 12000, 0.0)  # 128 samples per revolution
    ev = keyphasor_events(s, t)
    err = ev - marks[: ev.size]
    assert np.ptp(err) < 1e-9 and abs(err[0]) <= 0.5 / 25600 + 1e-12  # the same rounding every revolution
    kt = edge_timing(s, t, ev)
    assert kt.whole and kt.on_ramp_fraction == 0.0
    assert kt.systematic_bound == pytest.approx(0.5 / 25600)


def _mean_angle_error(fs, rpm, n_rev, phase0):
    """(the record angle's mean error over the record [s], its EdgeTiming) of a step keyphasor: the
    reference is the closed-form shaft angle φ = ω t + phase0 of the pulse train."""
    from amb_validate.speed import rotor_angle_from_events

    t, s, _marks = _pulse_train(fs, rpm, 0.0, n_rev=n_rev, phase0=phase0)
    ev = keyphasor_events(s, t)
    omega = 2 * math.pi * rpm / 60
    err = rotor_angle_from_events(ev, t) - (omega * t + phase0)
    err -= 2 * math.pi * np.round(np.mean(err) / (2 * math.pi))  # the angle counts from its first event
    return float(np.mean(err)) / omega, edge_timing(s, t, ev)


@pytest.mark.parametrize("fs, rpm, n_rev, q", [
    (25600.0, 12000.0, 20, 1),  # 128 samples per revolution: whole
    (10000.0, 3600.0, 60, 3),  # 500/3: the finding's 3 600 r/min at 10 kHz
    (20000.0, 9000.0, 45, 3),  # 400/3: the finding's 9 000 r/min at 20 kHz
    (10000.0, 6400.0, 48, 4),  # 375/4
    (20000.0, 1.2e6 / (131 + (math.sqrt(5) - 1) / 2), 45, 0),  # 131.618…: no small denominator, positions spread
])
def test_the_rounding_bound_holds_the_mean_error_for_every_phase_offset(fs, rpm, n_rev, q):
    """Issue 26 (keyphasor timing, finding 1).  A step edge is timed at the middle of the sample interval that
    holds it; at p/q samples per revolution the events' positions in their intervals cycle through q values,
    so the rounding's mean over the events does not average out: it can reach ±Δt/(2q), not the ±Δt/√(12N)
    a random error would give (the old interval at 3 600 r/min and 10 kHz: identify's β 0.25° off, its
    interval ±0.17°).  Reference: the record's angle against the closed-form shaft angle of the pulse train,
    over 24 seeded phase offsets: its mean error lies within the bound every time, the bound is never looser
    than the worst error by more than a tenth of a sample plus half the bound (it is the worst case over the
    offset: ±½ sample at a whole number, about 1/(2q) at p/q, well below 1/(2·3) without a small q), and the
    random part does not count the rounding again (no noise here: 0)."""
    rng = np.random.default_rng(int(rpm))
    errors, bounds = [], []
    for phase0 in rng.uniform(0.0, 2 * math.pi, 24):
        err, kt = _mean_angle_error(fs, rpm, n_rev, phase0)
        assert abs(err) <= kt.systematic_bound * (1 + 1e-6), (phase0, err * fs, kt.systematic_bound * fs)
        assert kt.random_std == 0.0 and kt.on_ramp_fraction == 0.0
        errors.append(abs(err) * fs)
        bounds.append(kt.systematic_bound * fs)
    assert max(bounds) <= 1.5 * max(errors) + 0.1  # a worst case, not a loose one
    if q:
        assert 0.5 / q <= max(bounds) <= 0.5 / q + 2.0 / n_rev  # the rounding of q positions, plus partial cycles
        assert max(errors) >= 0.7 * 0.5 / q  # and the truth does come near it
    else:
        assert max(bounds) < 4.0 / n_rev  # spread evenly over the interval: of the order of 1/N


def test_a_record_of_three_events_is_bounded_by_each_events_own_interval():
    """Too few events for the linear programs (fewer than BOUND_MIN_EVENTS): the bound is each event's own
    sample interval through the angle's weights (the box bound, in shaft angle, then in seconds).  Reference:
    the closed-form shaft angle of a 128-samples-per-revolution pulse train of three revolutions: every event's
    rounding is the same, so the bound is ½ sample (the weights sum to one; at most 1.25 of it, by hand) and the
    record angle's mean error stays inside it for every phase offset, while coming near it."""
    worst = 0.0
    for phase0 in np.random.default_rng(5).uniform(0.0, 2 * math.pi, 8):
        err, kt = _mean_angle_error(25600.0, 12000.0, 3, phase0)
        assert kt.n_events == 3
        assert 0.5 - 1e-9 <= kt.systematic_bound * 25600 <= 1.25 * 0.5
        assert abs(err) <= kt.systematic_bound * (1 + 1e-6)
        worst = max(worst, abs(err) * 25600)
    assert worst > 0.4


def test_a_window_holds_the_bound_of_its_own_events():
    """The bound is the window's (EdgeTiming.window): at 500/3 samples per revolution a window of 15
    revolutions (a multiple of q = 3) has about Δt/6; the whole record's at a whole number of samples, ½ Δt, and
    any window's of it too (every event has the same rounding).  Reference: the closed forms above."""
    t, s, _m = _pulse_train(10000.0, 3600.0, 0.0, n_rev=60, phase0=0.4)
    ev = keyphasor_events(s, t)
    kt = edge_timing(s, t, ev)
    w = kt.window(float(ev[10]), float(ev[25]))
    assert w.n_events == 16
    assert (1 - 1e-3) / 6 <= w.systematic_bound * 10000.0 <= 1 / 6 + 2.0 / 15
    t, s, _m = _pulse_train(25600.0, 12000.0, 0.0, n_rev=40, phase0=0.4)
    ev = keyphasor_events(s, t)
    kt = edge_timing(s, t, ev)
    assert kt.systematic_bound == pytest.approx(0.5 / 25600, rel=1e-3)
    assert kt.window(float(ev[3]), float(ev[9])).systematic_bound == pytest.approx(0.5 / 25600, rel=1e-3)
    # one revolution (too few events for the linear programs: each event's own interval, through the angle's
    # weights, which overshoot a little between events: at most 1.25 of it, by hand)
    single = kt.window(float(ev[3]), float(ev[4])).systematic_bound * 25600
    assert 0.5 <= single <= 1.25 * 0.5
    # positions that spread over the interval: 200 events bound the record's mean to about 1/100 sample, but a
    # window of 10 of them only to about 1/10, and its own mean error (reference: the closed-form angle) exceeds
    # the record's bound while it stays within the window's
    from amb_validate.speed import rotor_angle_from_events

    fs, rpm = 20000.0, 1.2e6 / (131 + (math.sqrt(5) - 1) / 2)
    omega, worst = rpm * math.pi / 30, 0.0
    for phase0 in np.random.default_rng(1).uniform(0.0, 2 * math.pi, 6):
        t, s, _m = _pulse_train(fs, rpm, 0.0, n_rev=200, phase0=phase0)
        ev = keyphasor_events(s, t)
        kt = edge_timing(s, t, ev)
        err = rotor_angle_from_events(ev, t) - (omega * t + phase0)
        err -= 2 * math.pi * np.round(np.mean(err) / (2 * math.pi))
        inside = (t >= ev[50]) & (t <= ev[60])
        window = kt.window(float(ev[50]), float(ev[60]))
        assert abs(np.mean(err)) / omega <= kt.systematic_bound < 0.02 / fs
        assert abs(np.mean(err[inside])) / omega <= window.systematic_bound
        worst = max(worst, abs(np.mean(err[inside])) / omega)
    assert worst > 2 * kt.systematic_bound


def test_jitter_beyond_the_rounding_is_counted_as_random_and_rounding_alone_is_not():
    """Reference: step events of a constant speed at 400/3 samples per revolution (exact marks, then rounded to
    the middle of their 20 kHz sample interval), with and without a white timing jitter of known std added to
    the marks before the rounding.  The events' scatter about a smooth angle (jitter_std) holds both; the
    part beyond what the rounding explains (excess_jitter_std, the random part) recovers the added std, and
    is 0 without it (the rounding is the bound's, not counted twice)."""
    dt, omega = 1 / 20000.0, 9000.0 * math.pi / 30.0
    marks = 0.00123 + np.arange(600) * 2 * math.pi / omega
    t = np.arange(int(marks[-1] / dt) + 10) * dt
    for jitter in (0.0, 0.4 * dt):
        true = marks + np.random.default_rng(5).normal(0.0, jitter, marks.size)
        ev = (np.floor(true / dt) + 0.5) * dt
        s = np.zeros(t.size)
        for i in np.searchsorted(t, ev):
            s[i:i + 30] = 5.0
        kt = edge_timing(s, t, ev)
        assert kt.on_ramp_fraction == 0.0
        if jitter == 0.0:
            assert kt.excess_jitter_std == 0.0 and kt.random_std == 0.0
            assert kt.jitter_std == pytest.approx(np.std(ev - marks), rel=0.25)  # the rounding's own scatter
        else:
            assert kt.excess_jitter_std == pytest.approx(jitter, rel=0.25)
            assert kt.random_std == kt.excess_jitter_std
        assert kt.event_std == kt.jitter_std
        # the record's mean error against the true marks: within the bound and the random part's 3 σ/√N (no
        # constant-acceleration shaft fits jittered events: the bound is the pieces' it is split into)
        assert abs(np.mean(ev - marks)) <= kt.systematic_bound + 3 * kt.random_std / math.sqrt(ev.size)


def test_ramp_edges_are_interpolated_without_bias():
    t, s, marks = _pulse_train(25600, 12000, 3.0)
    ev = keyphasor_events(s, t)
    assert np.max(np.abs(ev - marks[: ev.size])) < 1e-3 / 25600  # a thousandth of a sample
    kt = edge_timing(s, t, ev)
    assert kt.on_ramp_fraction == 1.0 and kt.systematic_bound == 0.0 and kt.rise_samples >= 2


def test_window_timing_counts_the_events_inside_the_window():
    """Events every 5 ms over 1 s (200 of them), window [0.1, 0.2] s: 21 events inside (both ends count),
    so the random part of a phase fitted over the window averages over 21, not 200, events."""
    from amb_validate.metrics.phase import window_timing

    t, s, _marks = _pulse_train(25600, 12000, 0.0, n_rev=200)
    ev = keyphasor_events(s, t)
    timing = edge_timing(s, t, ev)
    t0, t1 = float(ev[20]), float(ev[40])  # 21 events, the ends on events
    w = window_timing(timing, t0, t1, ev)
    assert w.n_events == 21 and timing.n_events == ev.size > 190
    omega = 12000 * 2 * math.pi / 60
    assert w.angle_parts(omega)[0] == pytest.approx(omega * timing.random_std / math.sqrt(21))
    assert window_timing(None, t0, t1, ev) is None


def test_timing_note_is_in_degrees_of_shaft_angle():
    """Step edges at 128 samples per revolution: the systematic bound is ±½ sample = ±180°/128 = ±1.41° of
    shaft angle (by hand), the note says so in degrees."""
    import xarray as xr

    from amb_validate.metrics.phase import timing_note

    t, s, _marks = _pulse_train(25600, 12000, 0.0)
    ev = keyphasor_events(s, t)
    rec = xr.Dataset({"keyphasor": ("time", s), "keyphasor_event_time": ("event", ev)}, coords={"time": t})
    note = timing_note(rec)
    assert f"±{180 / 128:.3g}°" in note


def _runup_pulse_train(fs=25000.0, rpm0=2000.0, rpm1=20000.0, duration=2.0, edge_deg=10.0, noise_v=0.005, seed=3):
    """A keyphasor on a linear speed ramp (the bundled run-up's): φ(t) = ω0 t + α t²/2, a 5 V pulse whose
    rising edge is a linear ramp ``edge_deg`` wide centred on φ ≡ 0 (mod 2π), white noise on the volts.
    Returns (t, signal, the exact marks t_k where φ = 2πk)."""
    w0, w1 = rpm0 * math.pi / 30, rpm1 * math.pi / 30
    alpha = (w1 - w0) / duration
    t = np.arange(int(duration * fs) + 1) / fs
    phi = w0 * t + 0.5 * alpha * t**2
    ang = np.mod(phi + math.pi, 2 * math.pi) - math.pi  # (−π, π], 0 at each mark
    rise = math.radians(edge_deg)
    s = 5.0 * np.clip((ang + rise / 2) / rise, 0, 1) * (ang < math.radians(30))
    s += np.random.default_rng(seed).normal(0.0, noise_v, t.size)
    k = np.arange(1, int(phi[-1] / (2 * math.pi)) + 1)
    marks = (-w0 + np.sqrt(w0**2 + 2 * alpha * 2 * math.pi * k)) / alpha  # φ(t_k) = 2πk, closed form
    return t, s, marks


def test_the_event_scatter_of_a_run_up_is_the_edge_noise_not_the_speed_change():
    """Issue 26 (new user): ``runup`` noted "keyphasor timing 2.4e+03° per event" on the bundled run-up,
    where compare says 0.01°: the scatter of the events was taken about a quadratic of the event time in
    the revolution count, which a run-up's t(k) = (√(ω0² + 4παk) − ω0)/α is not (36 ms off).  Reference:
    the exact marks of the closed-form shaft angle φ = ω0 t + α t²/2; the events' real error is their
    difference from them."""
    t, s, marks = _runup_pulse_train()
    ev = keyphasor_events(s, t)
    assert ev.size == marks.size
    truth = float(np.std(ev - marks))
    assert truth < 1e-6  # interpolated on the edge ramp: a fraction of a 40 µs sample
    kt = edge_timing(s, t, ev)
    assert not kt.whole and kt.systematic_bound < 0.01 * kt.sample_interval  # 99 % on the ramp
    assert kt.jitter_std == pytest.approx(truth, rel=0.3)
    assert kt.random_std == pytest.approx(truth, rel=0.5) and kt.event_std == pytest.approx(truth, rel=0.3)


def test_event_jitter_is_exact_at_constant_speed_and_on_a_ramp():
    """Reference: events at t_k of a constant speed and of a linear speed ramp (closed form) with added
    white errors of a known std: the pooled scatter recovers that std (property of the least-squares fit
    with its degrees of freedom); without errors it is zero."""
    from amb_validate.speed import event_jitter

    k = np.arange(1, 301)
    w0, alpha = 240.0, 940.0
    for exact in (k * 2 * math.pi / 1256.6, (-w0 + np.sqrt(w0**2 + 4 * math.pi * alpha * k)) / alpha):
        assert event_jitter(exact) < 1e-12
        noisy = exact + np.random.default_rng(7).normal(0.0, 2e-6, exact.size)
        assert event_jitter(noisy) == pytest.approx(2e-6, rel=0.12)
    assert event_jitter(np.arange(3.0)) == 0.0


@pytest.mark.parametrize("n_events", [4, 11, 13])
def test_event_jitter_of_a_block_that_is_not_the_regular_length_keeps_its_degrees_of_freedom(n_events):
    """Records whose events do not fill blocks of JITTER_EVENTS = 8 (4 events: one straight line; 11: a block of
    8 with a tail of 3 joined to it; 13: 8 + 5): the pooled variance divides by n − (degree + 1) per block, so
    its mean over draws is the errors' variance (the least-squares property E[RSS] = σ²(n − p), by hand); over n
    it would read (n − p)/n of it (0.5 for 4 events, 0.73 for 11).  Reference: 4000 seeded draws of white
    errors of std 2 µs on the events of a constant speed."""
    from amb_validate.speed import event_jitter

    rng = np.random.default_rng(21)
    exact = np.arange(n_events) * 2 * math.pi / 1256.6
    variance = np.mean([event_jitter(exact + rng.normal(0.0, 2e-6, n_events)) ** 2 for _ in range(4000)])
    assert math.sqrt(variance) == pytest.approx(2e-6, rel=0.03)


def test_the_timing_note_of_a_run_up_is_in_degrees_at_its_highest_speed():
    """The note's degrees are ω·σ_t: on the bundled run-up about 0.02° per event at 19 960 r/min, the
    order of compare's 0.01° at 12 000 r/min (reference: the same edge noise and ω, hand computed: 0.18 µs
    × 360° × 19 960/60 /s = 0.021°), never thousands."""
    from pathlib import Path

    import amb_validate as av
    from amb_validate.metrics.phase import timing_note

    rec = av.load_record(Path(__file__).resolve().parents[1] / "data" / "recordings" / "runup_2k_20k_noblocks.tdms")
    note = timing_note(rec)
    assert "at the highest speed, 19960 r/min" in note, note
    degrees = float(note.split(" and ")[1].split("°")[0])
    assert 0.005 < degrees < 0.05, note
    from amb_validate.metrics.phase import record_timing

    kt = record_timing(rec)  # the conversion: ω_max·σ_t, with ω_max from the record's own speed range
    assert degrees == pytest.approx(360.0 * kt.event_std * 19960.0 / 60.0, rel=0.03)


def test_a_step_keyphasor_on_a_run_up_scatters_by_its_rounding_and_its_mean_averages_out():
    """Issue 26 (keyphasor timing, item 4).  A step keyphasor on the bundled run-up's ramp (2 000 -> 20 000 r/min
    in 2 s at 25 kHz): the samples per revolution change all the time, so the events' positions in their sample
    intervals spread and the rounding's mean over the run is a small fraction of a sample, while each event
    scatters by the rounding's Δt/√12.  Reference: the exact marks of the closed-form angle φ = ω0 t + α t²/2.
    The scatter about a smooth angle (the constant-acceleration blocks of event_jitter) is that of the events
    about the marks, the bound holds the events' mean error, nothing of it is counted as random, and what
    runup's note and its validation budget use is that split (event_std per revolution, the bound common)."""
    from amb_validate.metrics.phase import timing_note
    from amb_validate.vv.measurement import runup_event_timing
    import xarray as xr

    fs, w0, w1, duration = 25000.0, 2000 * math.pi / 30, 20000 * math.pi / 30, 2.0
    alpha = (w1 - w0) / duration
    t = np.arange(int(duration * fs) + 1) / fs
    phi = w0 * t + 0.5 * alpha * t**2 + 0.3
    s = 5.0 * (np.mod(phi, 2 * math.pi) < math.radians(30)) + np.random.default_rng(4).normal(0.0, 2e-3, t.size)
    k = np.arange(1, int(phi[-1] / (2 * math.pi)) + 1)
    marks = (-w0 + np.sqrt(w0**2 + 2 * alpha * (2 * math.pi * k - 0.3))) / alpha
    ev = keyphasor_events(s, t)
    assert ev.size == marks.size
    err = ev - marks
    kt = edge_timing(s, t, ev)
    assert kt.on_ramp_fraction == 0.0
    assert kt.event_std == pytest.approx(np.std(err), rel=0.2)
    assert np.std(err) == pytest.approx(1 / fs / math.sqrt(12), rel=0.1)  # the rounding's own
    assert abs(np.mean(err)) <= kt.systematic_bound < 0.02 / fs
    assert kt.random_std < 0.01 / fs
    per_point = runup_event_timing(kt)
    assert per_point.random_std == kt.event_std and per_point.systematic_bound == kt.systematic_bound
    rec = xr.Dataset({"keyphasor": ("time", s), "keyphasor_event_time": ("event", ev)}, coords={"time": t})
    degrees = float(timing_note(rec).split(" and ")[1].split("°")[0])
    assert degrees == pytest.approx(360.0 * kt.event_std / kt.shortest_revolution, rel=0.03)
