"""The bundled synthetic recordings (data/recordings/, made by ``amb-validate synth``; see its README):
they say they are synthetic, read with data/rigs/emulator_rig.toml, the LVM copy holds the TDMS samples,
and the command stored in a file regenerates it."""

from __future__ import annotations

import json
import shlex
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from amb_validate import calibration, io, emulator
from amb_validate.cli import cli

REPO = Path(__file__).resolve().parents[1]
RECORDINGS = REPO / "data" / "recordings"
RIG = REPO / "data" / "rigs" / "emulator_rig.toml"
FILES = ["rig12k_blocks.tdms", "rig12k_noblocks.tdms", "rig12k_blocks.lvm"]


@pytest.mark.parametrize("name", FILES)
def test_bundled_recording_is_labelled_and_calibrates(name):
    raw = io.read(RECORDINGS / name)
    assert raw.attrs["synthetic"].startswith("yes: made by amb_validate rig emulator")
    assert raw.attrs["command"].startswith(f"amb-validate synth --out {name}")
    assert (RECORDINGS / name).stat().st_size < 1_000_000
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no quality flag may fire on these files
        ds = calibration.to_displacement(raw, calibration.load_rig(RIG))
    assert ds.attrs["speed_rpm"] == pytest.approx(12000, abs=0.05)
    flags = json.loads(ds.attrs["quality_flags"])
    assert all(entry["clipped"]["count"] == 0 for entry in flags.values())
    assert ds.sizes["time"] == 8001 and ds.attrs["sample_rate"] == 20000.0


def test_bundled_lvm_holds_the_tdms_samples():
    tdms = io.read(RECORDINGS / "rig12k_blocks.tdms")
    lvm = io.read(RECORDINGS / "rig12k_blocks.lvm")
    for name in tdms.data_vars:
        np.testing.assert_allclose(lvm[name].values, tdms[name].values, rtol=0, atol=0.5e-6 + 1e-12)


def test_bundled_rig_file_is_the_emulator_default():
    assert RIG.read_text() == emulator.rig_file_text(emulator.SensorChain())


def test_stored_command_regenerates_the_recording(tmp_path):
    """Golden file check (the bundled no-blocks file, labelled as such): its own command, re-run, gives the
    same converter codes (±1 code allowed for last-bit differences of another platform's simulation)."""
    bundled = io.read(RECORDINGS / "rig12k_noblocks.tdms")
    stale = "bundled recording out of date: regenerate with the commands in data/recordings/README.md"
    from amb_validate.model.params import load_params

    assert bundled.attrs["params_sha256"] == load_params().source_sha256, stale
    args = shlex.split(bundled.attrs["command"])[1:]  # drop the program name
    args[args.index("--out") + 1] = str(tmp_path / "rig12k_noblocks.tdms")
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    again = io.read(tmp_path / "rig12k_noblocks.tdms")
    slope = emulator.SensorChain().code_slope
    for name in bundled.data_vars:
        codes = np.rint(np.asarray(again[name].values) / slope) - np.rint(np.asarray(bundled[name].values) / slope)
        assert np.max(np.abs(codes)) <= 1, f"{name}: {stale}"


RUNUP = "runup_2k_20k_noblocks.tdms"


def test_bundled_run_up_is_labelled_small_and_a_run_up():
    raw = io.read(RECORDINGS / RUNUP)
    assert raw.attrs["synthetic"].startswith("yes: made by amb_validate rig emulator")
    assert raw.attrs["command"].startswith(f"amb-validate synth --out {RUNUP} --ramp 2000:20000")
    assert json.loads(raw.attrs["speed_profile"])["kind"] == "ramp"
    assert (RECORDINGS / RUNUP).stat().st_size < 1_000_000
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ds = calibration.to_displacement(raw, calibration.load_rig(RIG))
    speed = ds["speed_per_revolution"].values
    assert np.all(np.diff(speed) > 0) and speed[0] < 2500 and speed[-1] > 19500


def test_bundled_run_up_reads_the_closed_form_critical_speed():
    """The run-up analysis of the bundled recording (pid_nonlinear emulator, noise, 16-bit board) against
    the closed form of the linearised PID law: no 1X peak (ζ = 0.64: AF ≈ 0.78, critically damped), and the
    1X lag passes 90° past the unbalance (β = 0) within 1 % of the eigenvalue crossing 11 461 r/min."""
    from amb_validate.model.params import load_params
    from amb_validate.model.critical_speeds import mode_crossings
    from amb_validate.runup import runup

    first = mode_crossings(load_params(options={"amb_force_law": "pid"}), 1000, 25000)[0]
    assert first.amplification_estimate < 2.5
    ds = calibration.to_displacement(io.read(RECORDINGS / RUNUP), calibration.load_rig(RIG))
    res = runup(ds, unbalance_angle_deg=0.0, waterfall_lines=0)
    for c in res.critical_speeds:
        assert c["method"] == "phase only"
        assert c["speed_phase_rpm"] == pytest.approx(first.speed_rpm, rel=0.01)


def test_stored_command_regenerates_the_run_up(tmp_path):
    """Golden file check of the bundled run-up (labelled as such): its command, re-run, gives the same codes
    (±1 code for last-bit differences of another platform)."""
    bundled = io.read(RECORDINGS / RUNUP)
    stale = "bundled run-up out of date: regenerate with the command in data/recordings/README.md"
    from amb_validate.model.params import load_params

    assert bundled.attrs["params_sha256"] == load_params().source_sha256, stale
    args = shlex.split(bundled.attrs["command"])[1:]
    args[args.index("--out") + 1] = str(tmp_path / RUNUP)
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    again = io.read(tmp_path / RUNUP)
    slope = emulator.SensorChain().code_slope
    for name in bundled.data_vars:
        codes = np.rint(np.asarray(again[name].values) / slope) - np.rint(np.asarray(bundled[name].values) / slope)
        assert np.max(np.abs(codes)) <= 1, f"{name}: {stale}"


@pytest.mark.parametrize("name", ["rig12k_blocks.tdms", "rig12k_noblocks.tdms", "rig12k_blocks.lvm", RUNUP])
def test_bundled_recordings_name_a_parameter_file_that_exists(name):
    """Issue 14 D: the run-up's own ``synthetic`` property named data/params/paper.toml, which no longer
    exists. Reference: the file system — the parameter file a bundled recording says it was made from
    is the package's bundled one (DEFAULT_PARAMS_FILE), under the path it names."""
    import re

    from amb_validate.model.params import DEFAULT_PARAMS_FILE

    raw = io.read(RECORDINGS / name)
    named = re.search(r"reference model \(([^,]+),", raw.attrs["synthetic"]).group(1)
    assert (RECORDINGS.parents[1] / named).resolve() == DEFAULT_PARAMS_FILE.resolve(), named
    assert (RECORDINGS.parents[1] / raw.attrs["params_file"]).resolve() == DEFAULT_PARAMS_FILE.resolve()
