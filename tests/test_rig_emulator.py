"""Rig emulator: constructed shaft motion (exact answer known) → emulated chain → file → reader →
calibration → the motion again, within the stated quantisation/noise bounds.

Bounds used (closed form):
* quantisation: one code is ``slope = 10.4/32767`` V; rounding moves a probe voltage by at most slope/2,
  i.e. a probe displacement by ``slope / (2 G_S)`` = 7.9 nm.  The rotor-frame x, y are
  ``M @ (d1, d2)`` with ``M`` the inverse of the probe directions; the error of each is at most
  ``sum_j |M_ij| * slope / (2 G_S)`` (√2 · 7.9 nm for the ±45° pair).  LVM text adds the 6-decimal rounding
  of the volts (0.5 µV).
* white noise σ [m RMS] per probe: the recovered error has RMS sqrt(σ² + (LSB/G_S)²/12) per probe, and the
  same per rotor axis for an orthogonal pair.
"""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
import xarray as xr

from amb_validate import calibration, export, io, emulator
from amb_validate.errors import DataQualityWarning, InputError

FS = 20_000.0
RPM = 12_000.0
OMEGA = RPM * 2 * math.pi / 60
PHI0 = 0.3  # shaft angle at t = 0 [rad], deliberately not on a sample


def constructed_motion(duration=0.05, fs=FS, phi0=PHI0, scale=1.0):
    """Ellipse orbits with sag, different per plane: displacement(time, plane, axis) [m], rotor_angle."""
    t = np.arange(int(round(duration * fs)) + 1) / fs
    phi = phi0 + OMEGA * t
    left = np.stack([-4e-6 + 6e-6 * np.cos(phi), -4e-6 + 3e-6 * np.sin(phi + 0.4)], axis=-1)
    right = np.stack([-2e-6 + 2e-6 * np.cos(phi - 1.0), -2e-6 + 5e-6 * np.sin(phi)], axis=-1)
    d = scale * np.stack([left, right], axis=1)
    return xr.Dataset(
        {"displacement": (("time", "plane", "axis"), d, {"units": "m"}), "rotor_angle": ("time", phi)},
        coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
        attrs={"speed_rpm": RPM},
    )


QUIET = emulator.SensorChain(probe_noise=0.0, keyphasor_noise=0.0)


@pytest.fixture(scope="module")
def rig_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("rig") / "emulator_rig.toml"
    path.write_text(emulator.rig_file_text(QUIET))
    return path


def _quantisation_bound(chain: emulator.SensorChain, extra_volts: float = 0.0) -> np.ndarray:
    """Max |error| per rotor axis [m] (module docstring)."""
    u = np.array([[math.cos(a), math.sin(a)] for a in chain.probe_angles])
    m = np.linalg.inv(u)
    per_probe = (0.5 * chain.code_slope + extra_volts) / chain.sensitivity
    return np.abs(m).sum(axis=1) * per_probe * (1 + 1e-9)


def _recover(raw, path, rig_path, fmt):
    export.write_recording(raw, path, format=fmt)
    return calibration.to_displacement(io.read(path), calibration.load_rig(rig_path))


@pytest.mark.parametrize("fmt, extra_volts", [("tdms", 0.0), ("lvm", 0.5e-6)])
def test_round_trip_recovers_displacement_within_quantisation(tmp_path, rig_file, fmt, extra_volts):
    truth = constructed_motion()
    raw = emulator.emulate_from_displacement(truth, chain=QUIET, seed=1)
    out = _recover(raw, tmp_path / f"rec.{fmt}", rig_file, fmt)
    err = out["displacement"].transpose("time", "plane", "axis").values - truth["displacement"].values
    bound = _quantisation_bound(QUIET, extra_volts)
    assert np.all(np.abs(err) <= bound[None, None, :])
    # and the bound is not vacuous: quantisation errors do reach a good part of it
    assert np.abs(err).max() > 0.3 * bound.min()


def test_round_trip_noise_level_matches_the_chain(tmp_path, rig_file):
    chain = emulator.SensorChain(probe_noise=0.3e-6, keyphasor_noise=0.0)
    truth = constructed_motion(duration=0.1)
    raw = emulator.emulate_from_displacement(truth, chain=chain, seed=7)
    out = _recover(raw, tmp_path / "noisy.tdms", rig_file, "tdms")
    err = out["displacement"].values - truth["displacement"].values
    expected = emulator.noise_figures(chain)["total_rms_per_probe_m"]
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    # 2001 samples per axis: the RMS estimate has a relative standard error of 1/sqrt(2N) = 1.6 %
    np.testing.assert_allclose(rms, expected, rtol=0.08)
    assert abs(np.mean(err)) < 5 * expected / math.sqrt(err.size)


def test_noise_figures_closed_form():
    f = emulator.noise_figures(emulator.SensorChain())
    assert f["lsb_V"] == pytest.approx(10.4 / 32767)
    assert f["lsb_m"] == pytest.approx(10.4 / 32767 / 2e4)  # 15.9 nm
    assert f["quantisation_rms_m"] == pytest.approx(f["lsb_m"] / math.sqrt(12))
    assert f["total_rms_per_probe_m"] == pytest.approx(math.hypot(0.2e-6, f["quantisation_rms_m"]))
    assert f["rotation_gain"] == pytest.approx(1.0)  # ±45° is an orthonormal pair


def test_probe_projection_and_sign_convention():
    """V = 2.5 V + sign·G_S·(u·r): a shaft at (+10 µm, 0) reads 2.5 + 0.2·cos(θ) V on each probe."""
    t = np.arange(11) / FS
    d = np.zeros((t.size, 2, 2))
    d[:, :, 0] = 10e-6
    ds = xr.Dataset({"displacement": (("time", "plane", "axis"), d), "rotor_angle": ("time", OMEGA * t)},
                    coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]})
    for sign in (1, -1):
        chain = QUIET.replace(sign=sign, probe_angles=(math.radians(30), math.radians(120)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DataQualityWarning)  # 11 samples: keyphasor edge check irrelevant
            raw = emulator.emulate_from_displacement(ds, chain=chain, speed_rpm=RPM)
        expected_x = 2.5 + sign * 2e4 * 10e-6 * math.cos(math.radians(30))
        expected_y = 2.5 + sign * 2e4 * 10e-6 * math.cos(math.radians(120))
        assert np.allclose(raw["Displacement.left_x"], expected_x, atol=chain.code_slope / 2)
        assert np.allclose(raw["Displacement.right_y"], expected_y, atol=chain.code_slope / 2)


@pytest.mark.filterwarnings("ignore:.*(saturated|constant):amb_validate.errors.DataQualityWarning")  # flat runs: by construction
def test_clipping_is_flagged_by_emulator_and_calibration(tmp_path):
    """A 600 µm excursion along +x drives the +45° probe to 2.5 + 0.02·600·cos45° = 10.99 V > 10.4 V."""
    t = np.arange(2001) / FS
    phi = OMEGA * t
    x = 600e-6 * np.clip(np.sin(2 * math.pi * 5 * t), 0, None)  # half of the record pushes out
    d = np.zeros((t.size, 2, 2))
    d[:, 0, 0] = x
    ds = xr.Dataset({"displacement": (("time", "plane", "axis"), d), "rotor_angle": ("time", phi)},
                    coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]})
    volts = 2.5 + 2e4 * x * math.cos(math.pi / 4)
    expected = int(np.count_nonzero(np.rint(volts / QUIET.code_slope) > 32767))
    assert expected > 0
    with pytest.warns(DataQualityWarning, match="clipped"):
        raw = emulator.emulate_from_displacement(ds, chain=QUIET, speed_rpm=RPM)
    assert raw["Displacement.left_x"].attrs["emulator_clipped_samples"] == expected
    assert raw["Displacement.left_x"].max() == pytest.approx(32767 * QUIET.code_slope)
    path = tmp_path / "clip.tdms"
    export.write_recording(raw, path)
    rig_path = tmp_path / "rig.toml"
    rig_path.write_text(emulator.rig_file_text(QUIET))
    with pytest.warns(DataQualityWarning) as caught:
        out = calibration.to_displacement(io.read(path), calibration.load_rig(rig_path))
    messages = [str(w.message) for w in caught]
    assert any("clipped" in m for m in messages)
    # a shaft driven past the air gap (to clip the board) is also flagged as beyond it: asserted here,
    # not leaked into the test output (issue 14 F)
    assert any("beyond_air_gap" in m and "'Displacement/left_x'" in m for m in messages)
    flags = json.loads(out.attrs["quality_flags"])
    assert flags["Displacement/left_x"]["clipped"]["count"] >= expected
    assert flags["Displacement/right_x"]["clipped"]["count"] == 0


@pytest.mark.parametrize("noise, tol_samples", [(0.0, 0.005), (5e-3, 0.05)])
def test_keyphasor_events_at_zero_shaft_angle(tmp_path, rig_file, noise, tol_samples):
    truth = constructed_motion(duration=0.05)
    chain = QUIET.replace(keyphasor_noise=noise)
    raw = emulator.emulate_from_displacement(truth, chain=chain, seed=3)
    out = _recover(raw, tmp_path / "kp.tdms", rig_file, "tdms")
    events = out["keyphasor_event_time"].values
    # closed form: phi0 + ω t = 2πk
    k = np.arange(1, 1 + events.size)
    true_times = (2 * math.pi * k - PHI0) / OMEGA
    assert events.size == int((PHI0 + OMEGA * 0.05) // (2 * math.pi))
    assert np.max(np.abs(events - true_times)) * FS < tol_samples
    assert out.attrs["speed_rpm"] == pytest.approx(RPM, rel=1e-5)


def test_keyphasor_waveform_shape():
    chain = emulator.SensorChain()
    deg = np.radians
    v = emulator.keyphasor_waveform(np.array([deg(-90), deg(-5), 0.0, deg(5), deg(15), deg(30), deg(35), deg(90)]), chain)
    np.testing.assert_allclose(v, [0, 0, 2.5, 5, 5, 2.5, 0, 0], atol=1e-12)
    # periodic in 2π
    np.testing.assert_allclose(emulator.keyphasor_waveform(np.array([2 * math.pi * 7]), chain), [2.5])


def test_drift_time_warp_keeps_the_synchronous_response_locked_to_the_shaft_angle(tmp_path, rig_file):
    """With a drift, the record at t is the motion at τ(t): A·cos(φ(t) − φ0 + φ0) exactly (closed form)."""
    beta = 600.0  # r/min per s: 12 000 → ±15 r/min over 0.05 s
    alpha = beta * 2 * math.pi / 60
    truth = constructed_motion(duration=0.06, fs=4 * FS)  # oversampled input, as emulate() does
    n = int(round(0.05 * FS)) + 1
    raw = emulator.emulate_from_displacement(truth, chain=QUIET, drift_rpm_per_s=beta, sample_rate=FS, n_samples=n,
                                        speed_rpm=RPM)
    out = _recover(raw, tmp_path / "drift.tdms", rig_file, "tdms")
    t = np.arange(n) / FS
    duration = t[-1]
    phi = PHI0 + OMEGA * t + 0.5 * alpha * (t ** 2 - duration * t)
    expected_left_x = -4e-6 + 6e-6 * np.cos(phi)
    got = out["displacement"].sel(plane="left", axis="x").values
    assert np.max(np.abs(got - expected_left_x)) < _quantisation_bound(QUIET)[0] + 1e-10  # spline error < 0.1 nm
    # speed from the keyphasor follows ω0 + α(t − T/2)
    speeds = out["speed_per_revolution"].values
    events = out["keyphasor_event_time"].values
    mid = 0.5 * (events[1:] + events[:-1])
    np.testing.assert_allclose(speeds, RPM + beta * (mid - duration / 2), atol=0.01)
    assert raw.attrs["drift_rpm_per_s"] == beta
    assert "approximation" in raw.attrs["drift_method"]


def test_large_drift_warns_and_impossible_drift_is_refused():
    truth = constructed_motion(duration=0.05, fs=4 * FS)
    with pytest.warns(DataQualityWarning, match="time-warp approximation"):
        emulator.emulate_from_displacement(truth, chain=QUIET, drift_rpm_per_s=20_000, sample_rate=FS, speed_rpm=RPM)
    with pytest.raises(InputError, match="stop or reverse"):
        emulator.emulate_from_displacement(truth, chain=QUIET, drift_rpm_per_s=600_000, sample_rate=FS, speed_rpm=RPM)


def test_short_keyphasor_edge_warns():
    truth = constructed_motion(duration=0.01)
    with pytest.warns(DataQualityWarning, match="keyphasor edge"):
        emulator.emulate_from_displacement(truth, chain=QUIET.replace(keyphasor_rise=math.radians(4)))


def test_file_properties_say_synthetic_and_hold_the_chain(tmp_path):
    chain = emulator.SensorChain(probe_noise=0.25e-6)
    raw = emulator.emulate_from_displacement(constructed_motion(duration=0.01), chain=chain, seed=11)
    for fmt in ("tdms", "lvm"):
        path = tmp_path / f"props.{fmt}"
        export.write_recording(raw, path)
        back = io.read(path)
        assert back.attrs["synthetic"].startswith("yes: made by amb_validate rig emulator")
        stored = json.loads(back.attrs["emulator_chain"])
        assert stored["probe_noise"] == chain.probe_noise
        assert stored["sensitivity"] == chain.sensitivity
        assert stored["probe_angles"] == list(chain.probe_angles)
        assert int(back.attrs["emulator_seed"]) == 11
        description = back.attrs["description"] if fmt == "tdms" else back.attrs["Description"]
        assert "not measured" in description
        assert "sign = +1" in back.attrs["sign_convention"]


def test_seed_reproducible_and_distinct():
    truth = constructed_motion(duration=0.01)
    a = emulator.emulate_from_displacement(truth, seed=5)
    b = emulator.emulate_from_displacement(truth, seed=5)
    c = emulator.emulate_from_displacement(truth, seed=6)
    assert all(np.array_equal(a[n], b[n]) for n in a.data_vars)
    assert not np.array_equal(a["Displacement.left_x"], c["Displacement.left_x"])


def test_rig_file_matches_chain():
    chain = emulator.SensorChain(probe_angles=(math.radians(45), math.radians(135)), sign=-1, zero_gap_voltage=-8.0)
    path_text = emulator.rig_file_text(chain)
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "r.toml"
        p.write_text(path_text)
        r = calibration.load_rig(p)
    assert r.keyphasor.channel == chain.keyphasor_channel
    for probe in r.probes:
        assert probe.channel == chain.probe_channel(probe.plane, probe.axis)
        assert probe.angle == pytest.approx(chain.probe_angle(probe.axis))
        assert probe.sign == -1 and probe.zero_gap_voltage == -8.0 and probe.sensitivity == chain.sensitivity


def test_bad_chain_values_are_refused():
    with pytest.raises(InputError, match="sensitivity"):
        emulator.SensorChain(sensitivity=-1)
    with pytest.raises(InputError, match="probe_angles"):
        emulator.SensorChain(probe_angles=(0.0, math.pi))
    with pytest.raises(InputError, match="sign"):
        emulator.SensorChain(sign=2)


def test_missing_rotor_angle_is_a_clear_error():
    truth = constructed_motion(duration=0.01).drop_vars("rotor_angle")
    with pytest.raises(InputError, match="rotor_angle"):
        emulator.emulate_from_displacement(truth)
