"""The emulator on the simulator (short runs): what the file holds, after reading and calibration, is the
simulated displacement within the chain's quantisation bound; the CLI writes what the library makes."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from amb_validate import calibration, export, io, emulator
from amb_validate.cli import cli
from amb_validate.model.params import load_params
from amb_validate.sim.simulate import simulate

FS = 20_000.0
T_END = 0.02
QUIET = emulator.SensorChain(probe_noise=0.0, keyphasor_noise=0.0)


def test_emulated_recording_recovers_the_simulation(tmp_path):
    params = load_params()
    raw = emulator.emulate(params, rpm=12000, t_end=T_END, sample_rate=FS, blocks=False, chain=QUIET, settle=0.0061)
    path = export.write_recording(raw, tmp_path / "sim.tdms")
    rig_path = emulator.write_rig_file(tmp_path / "rig.toml", QUIET)
    got = calibration.to_displacement(io.read(path), calibration.load_rig(rig_path))
    # the reference: the same simulation run directly, sampled at the same instants
    ref = simulate(params, rpm=12000, t_end=0.0061 + T_END, sample_rate=FS, blocks=False,
                   options={"amb_force_law": "pid_nonlinear"})
    k0 = int(round(0.0061 * FS))
    expected = ref.displacement[k0:k0 + got.sizes["time"]]
    per_axis = math.sqrt(2) * 0.5 * QUIET.code_slope / QUIET.sensitivity  # ±45° pair: Σ|M_ij| = √2
    assert np.max(np.abs(got["displacement"].values - expected)) <= per_axis * (1 + 1e-9)
    # keyphasor events where the simulated shaft angle is 0 mod 2π (phi = ω t_sim, t_sim = t + settle)
    omega = 12000 * 2 * math.pi / 60
    events = got["keyphasor_event_time"].values
    k = np.ceil(omega * 0.0061 / (2 * math.pi)) + np.arange(events.size)
    np.testing.assert_allclose(events, 2 * math.pi * k / omega - 0.0061, rtol=0, atol=0.01 / FS)
    # provenance
    assert raw.attrs["params_sha256"] == params.source_sha256
    assert json.loads(raw.attrs["model_options"])["amb_force_law"] == "pid_nonlinear"
    assert raw.attrs["blocks"] == "no" and raw.attrs["settle_s"] == 0.0061


def test_cli_synth_writes_recording_and_rig(tmp_path):
    out, rig_out = tmp_path / "r.lvm", tmp_path / "r.toml"
    args = ["synth", "--out", str(out), "--t-end", "0.02", "--no-blocks", "--seed", "4", "--rig-out", str(rig_out)]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    assert "LSB 317.4 uV = 15.9 nm" in result.output
    raw = io.read(out)
    assert raw.attrs["synthetic"].startswith("yes: made by amb_validate rig emulator")
    assert raw.attrs["emulator_seed"] == "4" and raw.attrs["blocks"] == "no"
    ds = calibration.to_displacement(raw, calibration.load_rig(rig_out))
    assert ds.attrs["speed_rpm"] == pytest.approx(12000, rel=1e-4)
    # an existing output is refused (exit 2, one line), as is an unknown suffix
    again = CliRunner().invoke(cli, args)
    assert again.exit_code == 2 and "file exists" in again.output
    bad = CliRunner().invoke(cli, ["synth", "--out", str(tmp_path / "r.csv"), "--t-end", "0.01"])
    assert bad.exit_code == 2 and "suffix" in bad.output
    opt = CliRunner().invoke(cli, ["synth", "--out", str(tmp_path / "o.tdms"), "--option", "nonsense"])
    assert opt.exit_code == 2 and "NAME=VALUE" in opt.output


def test_drift_on_the_simulator_puts_the_keyphasor_where_the_ramp_angle_is_zero(tmp_path):
    """The drift is simulated as the ramp ω(t) = ω0 + α (t − T/2) over the record, after a run-in at its
    first speed ω_s = ω0 − αT/2: φ(t) = ω_s settle + ω0 t + α (t² − T t)/2 (closed form); keyphasor events
    where φ ≡ 0 (mod 2π)."""
    beta, settle = 3000.0, 0.0031  # r/min per s: ±30 r/min over the 0.02 s record
    raw = emulator.emulate(None, rpm=12000, t_end=T_END, sample_rate=FS, blocks=False, chain=QUIET, settle=settle,
                      drift_rpm_per_s=beta)
    path = export.write_recording(raw, tmp_path / "drift.tdms")
    got = calibration.to_displacement(io.read(path), calibration.load_rig(emulator.write_rig_file(tmp_path / "r.toml", QUIET)))
    omega0, alpha, duration = 12000 * 2 * math.pi / 60, beta * 2 * math.pi / 60, T_END
    events = got["keyphasor_event_time"].values
    t_fine = np.linspace(0, duration, 200_001)
    omega_start = omega0 - 0.5 * alpha * duration
    phi = omega_start * settle + omega0 * t_fine + 0.5 * alpha * (t_fine ** 2 - duration * t_fine)
    k = np.arange(np.ceil(phi[0] / (2 * math.pi)), np.floor(phi[-1] / (2 * math.pi)) + 1)
    expected = np.interp(2 * math.pi * k, phi, t_fine)
    assert events.size == expected.size
    np.testing.assert_allclose(events, expected, rtol=0, atol=0.01 / FS)
    assert raw.attrs["speed_start_rpm"] == pytest.approx(12000 - 30) and raw.attrs["speed_end_rpm"] == pytest.approx(12000 + 30)
    assert raw.attrs["simulation_sample_rate_Hz"] == FS  # simulated through the ramp: no time warp
    assert "speed profile" in raw.attrs["drift_method"] and json.loads(raw.attrs["speed_profile"])["kind"] == "ramp"


def test_synth_ramp_writes_a_run_up_and_refuses_bad_ramps(tmp_path):
    """`synth --ramp RPM0:RPM1`: the model simulated through the ramp; the keyphasor's speeds follow it."""
    out = tmp_path / "ramp.tdms"
    rig_out = tmp_path / "r.toml"
    args = ["synth", "--out", str(out), "--ramp", "6000:9000", "--t-end", "0.05", "--settle", "0",
            "--no-blocks", "--rig-out", str(rig_out)]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    raw = io.read(out)
    assert "--ramp 6000:9000" in raw.attrs["command"] and "--rpm" not in raw.attrs["command"]
    ds = calibration.to_displacement(raw, calibration.load_rig(rig_out))
    events = ds["keyphasor_event_time"].values
    mid = 0.5 * (events[1:] + events[:-1])
    np.testing.assert_allclose(ds["speed_per_revolution"].values, 6000 + 3000 * mid / 0.05, rtol=2e-3)
    for bad, word in ((["--ramp", "6000"], "RPM0:RPM1"), (["--ramp", "0:100"], "positive"),
                      (["--ramp", "100:200", "--drift-rpm-per-s", "5"], "exclude")):
        res = CliRunner().invoke(cli, ["synth", "--out", str(tmp_path / "x.tdms"), "--t-end", "0.01", *bad])
        assert res.exit_code == 2 and word in res.output and res.output.count("\n") == 1, res.output
