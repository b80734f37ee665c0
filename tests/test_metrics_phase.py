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


def test_step_edges_at_non_whole_samples_per_revolution_are_random():
    t, s, marks = _pulse_train(20000, 9000, 0.0)  # 133.3 samples per revolution
    ev = keyphasor_events(s, t)
    kt = edge_timing(s, t, ev)
    assert not kt.whole and kt.systematic_bound == 0.0
    assert kt.random_std == pytest.approx(np.std(ev - marks[: ev.size]), rel=0.5)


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
