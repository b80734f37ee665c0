"""`amb-validate identify` (and `compare --sim --identified`): a raw TDMS through the rig file, the
summary, --json, --out, contact stiffness without blocks, and bad input as one line with exit 2."""

from __future__ import annotations

import json
import math

import pytest
from click.testing import CliRunner

from amb_validate.cli import cli
from amb_validate.export import write_recording
from ident_records import raw_recording, recording, rig_file, truth_params


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli_ident")
    tdms = write_recording(raw_recording(seed=5), d / "rec.tdms")
    nc = d / "rec.nc"
    recording(seed=5).to_netcdf(nc)
    return {"tdms": tdms, "nc": nc, "rig": rig_file(), "dir": d}


def run(*args):
    result = CliRunner().invoke(cli, [*map(str, args)])
    if result.exception and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result


def test_identify_a_raw_recording_prints_estimates_and_the_least_squares_answer(files):
    r = run("identify", files["tdms"], "--rig", files["rig"], "--no-blocks", "--model-option",
            "amb_force_law=pid_nonlinear")
    assert r.exit_code == 0, r.output
    assert "unbalance e_r" in r.stdout and "unbalance phase β" in r.stdout and "least squares" in r.stdout
    e_true = truth_params().rotor.unbalance_eccentricity * 1e6
    value = float(r.stdout.split("unbalance e_r")[1].split("µm")[0])
    assert abs(value / e_true - 1) < 0.01


def test_json_and_out(files, tmp_path):
    out = tmp_path / "ident"
    r = run("identify", files["nc"], "--no-blocks", "--json", "--out", out)
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["estimates"]["unbalance_phase"]["value"] == pytest.approx(math.radians(40.0), abs=math.radians(0.5))
    assert {p.name for p in out.iterdir()} == {"identification.json", "identification.nc", "identification.png",
                                               "report.html"}


def test_contact_stiffness_without_blocks_says_not_identifiable(files):
    r = run("identify", files["nc"], "--no-blocks", "--estimate", "unbalance,contact_stiffness")
    assert r.exit_code == 0, r.output
    assert "contact stiffness" in r.stdout and "not identifiable" in r.stdout


@pytest.mark.parametrize("args, message", [
    (["--estimate", "unbalance,mass"], "cannot estimate"),
    (["--window", "0:0.004"], "revolutions"),
    (["--window", "abc"], "expected T0:T1"),
    (["--noise-um", "0"], "--noise-um"),
])
def test_bad_options_are_one_line_exit_2(files, args, message):
    r = run("identify", files["nc"], "--no-blocks", *args)
    assert r.exit_code == 2
    assert message in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_bad_files_are_one_line_exit_2(files, tmp_path):
    r = run("identify", tmp_path / "missing.tdms", "--no-blocks")
    assert r.exit_code == 2 and len(r.stderr.strip().splitlines()) == 1
    r = run("identify", tmp_path, "--no-blocks")  # a folder, not a recording
    assert r.exit_code == 2 and len(r.stderr.strip().splitlines()) == 1


def test_each_warning_is_printed_once(files, tmp_path):
    import xarray as xr

    ds = xr.load_dataset(files["nc"]).drop_vars(["rotor_angle", "keyphasor", "keyphasor_event_time",
                                                 "speed_per_revolution"], errors="ignore")
    path = tmp_path / "nokp.nc"
    ds.to_netcdf(path)
    r = run("identify", path, "--no-blocks")
    assert r.exit_code == 0, r.output
    assert (r.stdout + r.stderr).count("the unbalance phase is undefined") == 1


def test_help_fits_100_columns():
    r = run("identify", "--help")
    assert r.exit_code == 0 and max(len(line) for line in r.stdout.splitlines()) <= 100


def test_compare_sim_identified(files):
    r = run("compare", files["nc"], "--sim", "--identified", "--no-blocks", "--run-in", "0.3")
    assert r.exit_code == 0, r.output
    assert "--identified: simulating with the unbalance the Kalman filter found" in r.stdout + r.stderr
    r = run("compare", files["nc"], "--identified")
    assert r.exit_code == 2 and "--identified needs --sim" in r.stderr
