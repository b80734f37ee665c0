"""Header-less CSV from the command line: --csv-rate / --csv-channels, and --rpm against a keyphasor."""

from __future__ import annotations

import json

import numpy as np
from click.testing import CliRunner

from amb_validate.cli import cli
from amb_validate.export import write_recording
from amb_validate.emulator import SensorChain, emulate_from_displacement, write_rig_file


def _emulated(tmp_path):
    """A short emulated recording of a known orbit (as a reader returns it) and its rig file."""
    import xarray as xr

    fs, f = 20000.0, 200.0
    t = np.arange(2000) / fs
    phi = 2 * np.pi * f * t
    d = np.zeros((t.size, 2, 2))
    d[:, :, 0] = 5e-6 * np.cos(phi)[:, None]
    d[:, :, 1] = 5e-6 * np.sin(phi)[:, None]
    truth = xr.Dataset({"displacement": (("time", "plane", "axis"), d, {"units": "m"}),
                        "rotor_angle": ("time", phi, {"units": "rad"})},
                       coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                       attrs={"sample_rate": fs, "speed_rpm": 60 * f})
    chain = SensorChain()
    raw = emulate_from_displacement(truth, chain=chain, seed=3)
    return raw, write_rig_file(tmp_path / "rig.toml", chain)


def _csv(tmp_path, raw):
    names = list(raw.data_vars)
    table = np.column_stack([raw[n].values for n in names])
    path = tmp_path / "export.csv"
    np.savetxt(path, table, delimiter=",", fmt="%.6f")
    return path, names


def run(*args):
    return CliRunner().invoke(cli, [*map(str, args)])


def test_info_and_compare_read_a_headerless_csv(tmp_path):
    raw, rig = _emulated(tmp_path)
    path, names = _csv(tmp_path, raw)
    r = run("info", path, "--csv-rate", 20000, "--csv-channels", ",".join(names), "--json")
    assert r.exit_code == 0, r.output
    info = json.loads(r.stdout)
    assert info["samples"] == raw.sizes["time"] and info["sample_rate"] == 20000
    r = run("compare", path, "--rig", rig, "--csv-rate", 20000, "--csv-channels", ",".join(names), "--json")
    assert r.exit_code == 0, r.output
    # the orbit of 5 um radius comes back through the CSV (6 decimals of a volt = 0.05 um)
    meas = json.loads(r.stdout)["metrics"]["measured"]
    assert abs(meas["amplitude_1x_m"]["left"]["x"] - 5e-6) < 0.1e-6


def test_csv_without_its_options_is_one_clear_line(tmp_path):
    raw, rig = _emulated(tmp_path)
    path, _ = _csv(tmp_path, raw)
    r = run("info", path)
    assert r.exit_code == 2
    assert "--csv-rate" in r.stderr and r.stderr.count("\n") == 1


def test_rpm_contradicting_the_keyphasor_is_refused(tmp_path):
    raw, rig = _emulated(tmp_path)
    rec = write_recording(raw, tmp_path / "rec.tdms")
    r = run("compare", rec, "--rig", rig, "--rpm", 6000, "--sim")
    assert r.exit_code == 2
    assert "contradicts the keyphasor" in r.stderr


def test_a_dead_probe_stops_the_comparison(tmp_path):
    raw, rig = _emulated(tmp_path)
    name = "Displacement.left_x"  # the file's "Displacement/left_x", netCDF-safe
    assert name in raw.data_vars
    raw[name] = raw[name] * 0 + 10.4  # railed at the top of the NI-9215 range for the whole record
    rec = write_recording(raw, tmp_path / "dead.tdms")
    r = run("compare", rec, "--rig", rig)
    assert r.exit_code == 2
    assert "left_x" in r.stderr and "constant" in r.stderr


def test_csv_needs_both_flags_named_as_flags(tmp_path):
    path = tmp_path / "x.csv"
    path.write_text("2.5,2.5\n2.6,2.4\n")
    r = CliRunner().invoke(cli, ["info", str(path), "--csv-rate", "20000"])
    assert r.exit_code == 2 and "--csv-channels" in r.stderr
