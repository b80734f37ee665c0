"""``amb-validate info``: human table, --json keys (docs/info_json.md), --rig, clean errors (exit 2)."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

nptdms = pytest.importorskip("nptdms")

from amb_validate.cli import cli  # noqa: E402
from nptdms import ChannelObject, TdmsFile, TdmsWriter

REPO = Path(__file__).resolve().parents[1]
EXAMPLE_RIG = REPO / "data" / "rigs" / "example_rig.toml"
FS = 50_000.0


def write_run(path, *, rpm=12_000.0, n=5000, clip_left_x=0, file_props=None):
    """A recording matching the example rig: 4 probes at rest around 2.5 V, a keyphasor at ``rpm``."""
    t = np.arange(n) / FS
    phi = 2 * math.pi * rpm / 60.0 * t - 0.5
    psi = np.mod(phi + math.pi, 2 * math.pi) - math.pi
    w = 4 * (2 * math.pi * rpm / 60.0) / FS
    kp = 5.0 * np.minimum(np.clip(0.5 + psi / w, 0, 1), np.clip(0.5 + (0.5 - psi) / w, 0, 1))
    rng = np.random.default_rng(11)
    probes = {name: 2.5 + 0.2 * np.cos(phi + k) + 1e-3 * rng.standard_normal(n)
              for k, name in enumerate(["left_x", "left_y", "right_x", "right_y"])}
    probes["left_x"][100:100 + clip_left_x] = 10.4
    with nptdms.TdmsWriter(str(path)) as writer:
        objects = [nptdms.RootObject(properties=file_props or {})]
        for group, channels in (("Displacement", probes), ("Keyphasor", {"kp": kp})):
            objects.append(nptdms.GroupObject(group))
            for name, data in channels.items():
                objects.append(nptdms.ChannelObject(group, name, data, properties={
                    "wf_increment": 1.0 / FS, "wf_start_offset": 0.0, "unit_string": "V"}))
        writer.write_segment(objects)
    return path


DOC_KEYS = {"schema", "file", "format", "file_status", "start_time", "synthetic", "samples", "sample_rate",
            "duration", "units", "time_bases", "channels", "quality_flags", "speed_rpm", "speed_source",
            "revolutions", "speed_first_rpm", "speed_last_rpm", "speed_min_rpm", "speed_max_rpm", "speed_kind", "rig"}
DOC_CHANNEL_KEYS = {"name", "variable", "units", "role", "time_dim", "samples", "sample_rate", "min", "max"}
DOC_FLAGS = {"nan", "clipped", "saturated", "constant", "outside_linear_range", "beyond_air_gap"}


def test_documented_keys_match_the_doc_file():
    """docs/info_json.md lists exactly the keys this test (and the code, below) uses."""
    doc = (REPO / "docs" / "info_json.md").read_text(encoding="utf-8")
    in_tables = set(re.findall(r"^\| `([a-z_]+)`", doc, flags=re.M))  # first key of each table row
    assert "| `min`, `max` |" in doc
    assert in_tables == (DOC_KEYS | DOC_CHANNEL_KEYS | DOC_FLAGS) - {"max"}


def test_json_with_rig_keyphasor_speed_and_roles(tmp_path):
    path = write_run(tmp_path / "run.tdms", rpm=12_000.0)
    result = CliRunner().invoke(cli, ["info", str(path), "--rig", str(EXAMPLE_RIG), "--json"])
    assert result.exit_code == 0, result.output
    info = json.loads(result.stdout)
    assert set(info) == DOC_KEYS
    assert info["schema"] == "amb-validate-info/1"
    assert info["file"] == str(path.resolve()) and info["format"] == "tdms" and info["file_status"] == "complete"
    assert info["samples"] == 5000 and info["sample_rate"] == pytest.approx(FS)
    assert info["duration"] == pytest.approx(0.1)
    assert info["units"] == ["V"]
    # noise-free 4-sample edges, linear interpolation: the keyphasor speed is exact to round-off
    assert info["speed_rpm"] == pytest.approx(12_000.0, rel=1e-9) and info["speed_source"] == "keyphasor"
    assert info["revolutions"] == 19  # 0.1 s at 200 rev/s, events at φ = 2πk, first at t = 0.5/(2π·200)
    assert info["rig"]["file"] == str(EXAMPLE_RIG.resolve()) and len(info["rig"]["sha256"]) == 64
    by_name = {c["name"]: c for c in info["channels"]}
    assert set(next(iter(by_name.values()))) == DOC_CHANNEL_KEYS
    assert by_name["Displacement/left_x"]["role"] == "left/x" and by_name["Keyphasor/kp"]["role"] == "keyphasor"
    assert by_name["Keyphasor/kp"]["min"] == 0.0 and by_name["Keyphasor/kp"]["max"] == 5.0
    assert by_name["Keyphasor/kp"]["variable"] == "Keyphasor.kp"  # the read() Dataset's netCDF-safe name
    assert set(info["quality_flags"]["Displacement/left_x"]) == DOC_FLAGS | {"samples"}


def test_json_clipping_flag_with_rig_and_metadata_speed_without_rig(tmp_path):
    path = write_run(tmp_path / "run.tdms", clip_left_x=7, file_props={"rpm": 6000.0})
    result = CliRunner().invoke(cli, ["info", str(path), "--json", "--rig", str(EXAMPLE_RIG)])
    assert result.exit_code == 0, result.output
    info = json.loads(result.stdout)
    assert info["quality_flags"]["Displacement/left_x"]["clipped"] == {
        "count": 7, "fraction": 7 / 5000, "first": 100, "last": 106}
    # without a rig the board is unknown: float volts at 10.4 V are not judged against the NI-9215's range
    result = CliRunner().invoke(cli, ["info", str(path), "--json"])
    assert result.exit_code == 0, result.output
    info = json.loads(result.stdout)
    assert info["quality_flags"]["Displacement/left_x"]["clipped"]["count"] == 0
    assert info["speed_rpm"] == 6000.0 and info["speed_source"] == "metadata"
    assert info["rig"] is None and all(c["role"] is None for c in info["channels"])


def test_human_table(tmp_path):
    path = write_run(tmp_path / "run.tdms", clip_left_x=3)
    result = CliRunner().invoke(cli, ["info", str(path), "--rig", str(EXAMPLE_RIG)])
    assert result.exit_code == 0, result.output
    out = result.stdout
    assert f"file         {path.resolve()}" in out
    assert "samples      5000 at 50000 Hz, duration 0.1 s" in out
    assert "speed        12000 r/min (keyphasor, 19 revolutions)" in out
    row = next(line for line in out.splitlines() if line.startswith("Displacement/left_x"))
    assert row.split()[1:5] == ["left/x", "V", "5000", "50000"]
    # 10.4 V is beyond the 0.5..4.5 V window too, and 395 µm from the centre: beyond the 0.25 mm air gap
    assert row.endswith("clipped 3, outside_linear_range 3, beyond_air_gap 3")
    assert "beyond_air_gap" in result.stderr and "check the probe sensitivity" in result.stderr
    assert next(line for line in out.splitlines() if line.startswith("Keyphasor/kp")).endswith("-")


def test_rig_naming_absent_channels_is_one_clean_line(tmp_path, realdata):
    result = CliRunner().invoke(cli, ["info", str(realdata / "daqmx_interleaved_int16.tdms"), "--rig", str(EXAMPLE_RIG)])
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("amb-validate: error: ")
    assert "'Displacement/left_x'" in lines[0] and "'Layer Data/First  Channel'" in lines[0]


def test_bad_rig_file_is_one_clean_line(tmp_path):
    path = write_run(tmp_path / "run.tdms")
    rig = tmp_path / "rig.toml"
    rig.write_text(EXAMPLE_RIG.read_text(encoding="utf-8").replace(
        'sensitivity = { value = 20, unit = "mV/um" }', 'sensitivity = { value = 20, unit = "mm" }', 1), encoding="utf-8")
    result = CliRunner().invoke(cli, ["info", str(path), "--rig", str(rig)])
    assert result.exit_code == 2
    assert result.stderr.strip() == (
        f"amb-validate: error: {rig}: probe[0].sensitivity: unit 'mm' measures length, expected sensitivity")


def test_missing_file(tmp_path):
    result = CliRunner().invoke(cli, ["info", str(tmp_path / "absent.tdms")])
    assert result.exit_code == 2
    assert result.stderr.count("\n") == 1 and result.stderr.startswith("amb-validate: error: ")


def test_subprocess_bad_file_exit_2_one_line_no_traceback(tmp_path):
    bad = tmp_path / "bad.tdms"
    bad.write_bytes(b"this is not a TDMS file at all" * 10)
    proc = subprocess.run([sys.executable, "-m", "amb_validate", "info", str(bad)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("amb-validate: error: ") and str(bad) in lines[0]
    assert "Traceback" not in proc.stderr


def test_table_says_no_time_base_instead_of_a_dash_rate(tmp_path):
    """'samples 5000 at - Hz' for a file without wf_increment: say there is no time base."""
    from nptdms import ChannelObject, TdmsWriter

    path = tmp_path / "noinc.tdms"
    with TdmsWriter(path) as w:
        w.write_segment([ChannelObject("G", "c", np.linspace(0, 1, 50), properties={"unit_string": "V"})])
    r = CliRunner().invoke(cli, ["info", str(path)])
    assert r.exit_code == 0, r.output
    line = next(line for line in r.stdout.splitlines() if line.startswith("samples"))
    assert line.startswith("samples      50 (no time base)") and "- Hz" not in r.stdout


def test_info_with_rig_on_a_file_without_time_base_warns_instead_of_crashing(tmp_path, repo_root):
    """A TDMS without wf_increment has no sample rate: info --rig used to divide by None (traceback)."""
    rec = repo_root / "data" / "recordings" / "rig12k_blocks.tdms"
    rig = repo_root / "data" / "rigs" / "emulator_rig.toml"
    src = TdmsFile.read(rec)
    out = tmp_path / "noinc.tdms"
    with TdmsWriter(out) as w:
        w.write_segment([ChannelObject(g.name, c.name, c[:], properties={"unit_string": "V"})
                         for g in src.groups() for c in g.channels()])
    r = CliRunner().invoke(cli, ["info", str(out), "--rig", str(rig), "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["speed_rpm"] is None
    assert "no time base" in r.stderr


def test_info_gives_a_run_up_its_speed_range():
    """Issue 14 D: the 2 000 -> 20 000 r/min run-up was reported as one "11072.8 r/min". Reference: the
    run-up analysis' order track (amb_validate.runup, another implementation of the per-revolution
    speed: angle span over time span of each keyphasor revolution) and the file's own ramp (2 000 ->
    20 000 r/min); a constant-speed recording stays one number."""
    import json
    from pathlib import Path

    from click.testing import CliRunner

    from amb_validate.cli import cli
    from amb_validate.records import load_record
    from amb_validate.runup import order_track

    rec_dir = Path(__file__).resolve().parents[1] / "data" / "recordings"
    res = CliRunner().invoke(cli, ["info", str(rec_dir / "runup_2k_20k_noblocks.tdms"), "--json"])
    info = json.loads(res.stdout)
    track = order_track(load_record(rec_dir / "runup_2k_20k_noblocks.tdms"), orders=(1,))["speed_rpm"].values
    assert info["speed_kind"] == "run-up"
    assert info["speed_first_rpm"] == pytest.approx(track[0], rel=0.01)
    assert info["speed_last_rpm"] == pytest.approx(track[-1], rel=0.01)
    assert 2000 < info["speed_min_rpm"] < 2400 and 19500 < info["speed_max_rpm"] < 20000
    text = CliRunner().invoke(cli, ["info", str(rec_dir / "runup_2k_20k_noblocks.tdms")]).output
    assert f"run-up {info['speed_first_rpm']:.0f} -> {info['speed_last_rpm']:.0f} r/min" in text
    steady = CliRunner().invoke(cli, ["info", str(rec_dir / "rig12k_blocks.tdms"), "--json"])
    assert json.loads(steady.stdout)["speed_kind"] == "constant speed"
