"""Run-up analysis against references the code does not make (issue 16 E: the mutation audit's survivors).

Each test names its reference and the mutant it catches:
- N1/N2 of a coarse, hand-computed piecewise-linear curve (the half-power bracket one point too far gives
  another number; a crossing at the last sample made it an IndexError);
- the in-phase reference of an unbalance at β = 30° from the keyphasor, on a 1-DOF response built in closed
  form (r² e^{-jθ}/|1 − r² + 2jζr|): the lag is 90° past −β at ω_n (a +β reference misses ω_n);
- the order-track points tile the record revolution by revolution: at a constant speed of exactly 100
  samples per revolution every point lasts 1/f = 10 ms (the end index one sample short gives 9.9 ms);
- the waterfall's 1X and 2X lines have the amplitudes of the sinusoids put in (a halved spectrum passed the
  peak-frequency test);
- the CLI's 1X curve against a least-squares fit made here, on the record's own samples and keyphasor.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner

from amb_validate.model.speed_profile import SpeedProfile
from amb_validate.runup import HALF_POWER, order_track, read_critical_speeds, runup, waterfall

FS = 10_000.0
REPO = Path(__file__).resolve().parents[1]


def _record(t, phi, x, y):
    disp = np.stack([np.stack([x, y], axis=-1)] * 2, axis=1)  # (time, plane, axis), both planes alike
    return xr.Dataset({"displacement": (("time", "plane", "axis"), disp, {"units": "m"}),
                       "rotor_angle": ("time", phi, {"units": "rad"})},
                      coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                      attrs={"sample_rate": FS, "kind": "measured"})


# --- N1, N2 on a coarse curve ----------------------------------------------------------------------

def _by_hand(x0, y0, x1, y1, level):
    return x0 + (level - y0) / (y1 - y0) * (x1 - x0)


def test_half_power_points_of_a_coarse_curve_by_hand():
    """Five points, peak 10 at 3 000 r/min: the level 10/√2 is crossed between 2 000 and 3 000 (N1) and
    between 3 000 and 4 000 (N2), linear interpolation by hand (the bracket one point too far would
    interpolate N2 between 4 000 and 5 000: 3 482 instead of 3 586 r/min)."""
    speed = np.array([1000.0, 2000.0, 3000.0, 4000.0, 5000.0])
    amp = np.array([1.0, 2.0, 10.0, 5.0, 1.0])
    level = 10.0 * HALF_POWER
    (c,) = read_critical_speeds(speed, amp.astype(complex))
    n1, n2 = _by_hand(2000, 2, 3000, 10, level), _by_hand(3000, 10, 4000, 5, level)
    assert c["n1_rpm"] == pytest.approx(n1, rel=1e-12) and c["n2_rpm"] == pytest.approx(n2, rel=1e-12)
    assert c["amplification_factor"] == pytest.approx(3000.0 / (n2 - n1), rel=1e-12)


def test_a_half_power_crossing_at_the_last_sample():
    """The curve falls below the half-power level only at its last sample: N2 lies in the last interval
    (by hand: 4 309.6 r/min), no IndexError; the mirror case at the first sample for N1."""
    speed = np.array([1000.0, 2000.0, 3000.0, 4000.0, 5000.0])
    level = 10.0 * HALF_POWER
    (c,) = read_critical_speeds(speed, np.array([1.0, 2.0, 10.0, 8.0, 5.0], dtype=complex))
    assert c["n2_rpm"] == pytest.approx(_by_hand(4000, 8, 5000, 5, level), rel=1e-12)
    (c,) = read_critical_speeds(speed, np.array([5.0, 8.0, 10.0, 2.0, 1.0], dtype=complex))
    assert c["n1_rpm"] == pytest.approx(_by_hand(1000, 5, 2000, 8, level), rel=1e-12)
    assert c["n2_rpm"] == pytest.approx(_by_hand(3000, 10, 4000, 2, level), rel=1e-12)


# --- the unbalance angle's phase reference ----------------------------------------------------------

def test_the_phase_reading_uses_minus_beta_for_an_unbalance_at_beta():
    """A 1-DOF forward whirl x + jy = e r²/(1 − r² + 2jζr) e^{j(φ+β)} (closed form) on a slow 3 000 → 15 000
    r/min ramp, ω_n at 9 000 r/min, ζ = 0.05, β = 30°: the lag of x behind the mark is θ(r) − β, so with the
    unbalance angle known the critical speed read from the phase (lag 90° past −β) is ω_n on both axes."""
    zeta, beta, rpm_n = 0.05, math.radians(30.0), 9000.0
    prof = SpeedProfile.ramp(3000, 15000, 0.0, 6.0)
    t = np.arange(int(6.0 * FS) + 1) / FS
    phi = prof.angle(t)
    r = prof.speed(t) / (rpm_n * 2 * math.pi / 60)
    z = 1e-5 * r**2 / (1 - r**2 + 2j * zeta * r) * np.exp(1j * (phi + beta))
    res = runup(_record(t, phi, z.real, z.imag), waterfall_lines=0, unbalance_angle_deg=30.0)
    peaks = [c for c in res.critical_speeds if c["method"] == "1X peak" and c["plane"] == "left"]
    assert {c["axis"] for c in peaks} == {"x", "y"}
    for c in peaks:
        assert c["speed_phase_rpm"] == pytest.approx(rpm_n, rel=0.003), c
        assert c["lag_at_peak_deg"] % 360 == pytest.approx((90.0 - 30.0 + (90.0 if c["axis"] == "y" else 0.0)) % 360,
                                                            abs=3.0)


# --- order-track point boundaries -------------------------------------------------------------------

def test_order_track_points_last_one_revolution_each_and_tile_the_record():
    """6 000 r/min at 10 kHz: exactly 100 samples per revolution, so every point lasts 1/(100 Hz) = 10 ms
    and starts where the previous one ended (reference: the period; independent of the code's bounds)."""
    t = np.arange(int(1.0 * FS) + 1) / FS
    phi = 2 * math.pi * 100.0 * t - 0.3  # the mark is crossed between samples
    tr = order_track(_record(t, phi, 2e-6 * np.cos(phi - 0.4), 2e-6 * np.sin(phi - 0.4)))
    np.testing.assert_allclose(tr["duration"].values, 0.01, rtol=1e-9)
    np.testing.assert_allclose(tr["start_time"].values[1:], (tr["start_time"] + tr["duration"]).values[:-1], rtol=1e-12)
    np.testing.assert_allclose(tr["speed_rpm"].values, 6000.0, rtol=1e-9)
    assert tr.sizes["point"] in (98, 99)  # 100 revolutions in the second, the partial ends dropped


# --- waterfall amplitudes ---------------------------------------------------------------------------

def test_waterfall_lines_have_the_amplitudes_put_in():
    """x = 3 µm cos(φ − 0.7) + 1 µm cos(2φ + 2) at 6 000 r/min, 1000-sample segments (10 Hz bins, the 1X at
    100 Hz and the 2X at 200 Hz on bins): the peak amplitude spectrum reads 3 µm and 1 µm (closed form:
    a Hann-windowed sinusoid on a bin, amplitude-corrected)."""
    t = np.arange(int(1.0 * FS) + 1) / FS
    phi = 2 * math.pi * 100.0 * t
    x = 3e-6 * np.cos(phi - 0.7) + 1e-6 * np.cos(2 * phi + 2.0)
    wf = waterfall(_record(t, phi, x, x), n_lines=5, nperseg=1000).sel(plane="left", axis="x")
    np.testing.assert_allclose(wf.sel(frequency=100.0).values, 3e-6, rtol=1e-3)
    np.testing.assert_allclose(wf.sel(frequency=200.0).values, 1e-6, rtol=1e-3)


# --- the command against an independent fit ----------------------------------------------------------

def test_cli_1x_curve_against_a_least_squares_fit_of_the_record():
    """`amb-validate runup REC --json`: its left-x 1X amplitude at three points against a fit made here,
    x = m + a cos φ + b sin φ over the revolution (between two keyphasor events) holding the point's
    mid-time, on the calibrated samples (records.load_record) — an independent implementation."""
    from amb_validate.cli import cli
    from amb_validate.records import load_record

    rec_path = REPO / "data" / "recordings" / "runup_2k_20k_noblocks.tdms"
    rig = REPO / "data" / "rigs" / "emulator_rig.toml"
    r = CliRunner().invoke(cli, ["runup", str(rec_path), "--rig", str(rig), "--waterfall-lines", "0",
                                 "--unbalance-angle", "0", "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout[r.stdout.index("{"):])["measured"]
    record = load_record(rec_path, rig)
    t = record["time"].values
    phi = record["rotor_angle"].values
    x = record["displacement"].sel(plane="left", axis="x").values
    events = record["keyphasor_event_time"].values
    amp_cli = np.asarray(doc["curves_1x"]["left"]["x"]["amplitude_m"])
    for k in (5, len(doc["time_s"]) // 2, len(doc["time_s"]) - 5):
        mid = doc["time_s"][k]
        j = int(np.searchsorted(events, mid)) - 1
        sel = (t >= events[j]) & (t < events[j + 1])
        a = np.column_stack([np.ones(sel.sum()), np.cos(phi[sel]), np.sin(phi[sel])])
        coef = np.linalg.lstsq(a, x[sel], rcond=None)[0]
        assert amp_cli[k] == pytest.approx(math.hypot(coef[1], coef[2]), rel=0.02), k
    record.close()


def test_cli_phase_reading_follows_the_unbalance_angle_given():
    """The emulator's keyphasor marks the unbalance (β = 0): with `--unbalance-angle 0` the 1X lag passes 90°
    at the closed-form crossing of the recording's (linearised PID) law, from the eigenvalues
    (mode_crossings: 11 461 r/min), within 1 %; with `--unbalance-angle 60` the reading must move (a CLI that
    dropped the angle would still give the crossing)."""
    from amb_validate.cli import cli
    from amb_validate.model.critical_speeds import mode_crossings
    from amb_validate.model.params import load_params

    crossing = mode_crossings(load_params(options={"amb_force_law": "pid"}), 2000, 20000)[0].speed_rpm
    rec_path = REPO / "data" / "recordings" / "runup_2k_20k_noblocks.tdms"
    readings = {}
    for angle in ("0", "60"):
        r = CliRunner().invoke(cli, ["runup", str(rec_path), "--waterfall-lines", "0", "--unbalance-angle", angle,
                                     "--json"])
        assert r.exit_code == 0, r.output
        doc = json.loads(r.stdout[r.stdout.index("{"):])["measured"]
        assert doc["options"]["unbalance_angle_deg"] == float(angle)
        readings[angle] = [c["speed_phase_rpm"] for c in doc["critical_speeds"]]
    assert all(v == pytest.approx(crossing, rel=0.01) for v in readings["0"]), readings
    assert all(v is None or abs(v - crossing) > 0.01 * crossing for v in readings["60"]), readings
