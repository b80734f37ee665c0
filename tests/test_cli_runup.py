"""`amb-validate runup` on the bundled synthetic run-up: table, JSON, files, --sim overlay, clean errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner

from amb_validate.cli import cli
from amb_validate.errors import InputError

REPO = Path(__file__).resolve().parents[1]
RUNUP = REPO / "data" / "recordings" / "runup_2k_20k_noblocks.tdms"
RIG = REPO / "data" / "rigs" / "emulator_rig.toml"


def run(*args):
    result = CliRunner().invoke(cli, ["runup", *map(str, args)])
    return result.exit_code, result.output


def test_table_names_the_phase_critical_and_the_closed_form():
    code, out = run(RUNUP, "--rig", RIG, "--unbalance-angle", "0", "--waterfall-lines", "0")
    assert code == 0, out
    # the last point's speed is the shaft angle's past the last event (its constant acceleration: 19960 with
    # the straight line of the last revolution before)
    assert "run-up: 2291 -> 19988 r/min" in out and "phase only" in out
    # the recording's own law (its properties: amb_force_law=pid_nonlinear), not paper.toml's eq. 5
    assert "closed form (pid (linearised pid_nonlinear), eigenvalues" in out and "11461 r/min" in out
    assert "unbalance angle 0 deg" in out


def _simulation_is_the_record(monkeypatch):
    """simulate_runup replaced by the record itself: the "simulated" curves are the measured ones."""
    import amb_validate.runup as ru

    def twin(record, params, **kwargs):
        return record.assign_attrs(kind="simulated", source_file="<the record itself>")

    monkeypatch.setattr(ru.files, "simulate_runup", twin)  # where runup_files looks it up


@pytest.mark.parametrize("angle", [None, 30.0])
def test_identical_curves_give_identical_critical_speed_readings(monkeypatch, angle):
    """Issue 14 C1. Reference: two readings of one curve must agree exactly, whatever the unbalance angle is
    taken to be; before, the recording was read against its lag at 2 291 r/min and the simulation against
    the model's 0 deg (13 526 against 11 436 r/min on curves lying on top of each other)."""
    from amb_validate.runup import runup_files

    _simulation_is_the_record(monkeypatch)
    report = runup_files(RUNUP, simulate=True, waterfall_lines=0, unbalance_angle_deg=angle,
                         validation=False)  # the simulator is a stub: no budget
    meas, sim = report.measured.critical_speeds, report.simulated.critical_speeds
    assert [c["method"] for c in meas] == [c["method"] for c in sim] == ["phase only"] * 4
    for m, s in zip(meas, sim):
        assert math.isfinite(m["speed_phase_rpm"])
        assert s["speed_phase_rpm"] == m["speed_phase_rpm"], (m["plane"], m["axis"])
    note = [n for n in report.notes if n.startswith("critical from the phase")]
    assert len(note) == 1
    if angle is None:  # says that the angle is unknown and what is assumed instead
        assert "unknown" in note[0] and "2291 r/min" in note[0] and "--unbalance-angle" in note[0]
        assert report.measured.in_phase_lags == report.simulated.in_phase_lags
    else:
        assert "30 deg" in note[0]


def test_one_recording_gives_one_closed_form_with_or_without_the_simulation(monkeypatch):
    """Issue 14 C2. Reference: the recording's own properties (recorded_settings: amb_force_law =
    pid_nonlinear) fix the model; before, the closed form without --sim was paper.toml's eq. 5 (11 434 /
    14 269 / 14 823 r/min) and with --sim the file's pid_nonlinear (11 461 / 15 131 / 15 865)."""
    from amb_validate.records import load_record
    from amb_validate.runup import runup_files

    recorded = json.loads(load_record(RUNUP).attrs["recorded_settings"])["model_options"]["amb_force_law"]
    _simulation_is_the_record(monkeypatch)
    alone = runup_files(RUNUP, waterfall_lines=0, window=(0.0, 1.0))
    with_sim = runup_files(RUNUP, simulate=True, waterfall_lines=0, window=(0.0, 1.0),
                           validation=False)  # the simulator is a stub: no budget
    assert alone.closed_form == with_sim.closed_form
    assert recorded in alone.closed_form["law"]
    assert alone.measured.info["clearance_m"] == with_sim.measured.info["clearance_m"]
    assert any(n.startswith("closed form and clearances") and recorded in n for n in alone.notes)


def test_json_and_output_files_with_the_simulation_overlaid(tmp_path):
    out_dir = tmp_path / "report"
    code, out = run(RUNUP, "--rig", RIG, "--sim", "--run-in", "0.3", "--window", "0:0.6", "--unbalance-angle", "0",
                    "--waterfall-lines", "10", "--out", out_dir, "--json")
    assert code == 0, out
    doc = json.loads(out[out.index("{"):])
    assert doc["schema"] == "amb_validate.runup_report/1"
    assert doc["simulated"]["info"]["kind"] == "simulated"
    assert any("pid_nonlinear" in n for n in doc["notes"])  # the recording's own model options were used
    assert doc["closed_form"]["law"].startswith("pid")
    m, s = doc["measured"], doc["simulated"]
    # the simulation follows the recording's speed: at the same instants the same speed within 0.1 % (away
    # from the ends, where the profile is constant beyond the first and last measured revolution)
    inside = (np.asarray(m["time_s"]) > s["time_s"][1]) & (np.asarray(m["time_s"]) < s["time_s"][-2])
    sim_speed = np.interp(np.asarray(m["time_s"])[inside], s["time_s"], s["speed_rpm"])
    np.testing.assert_allclose(sim_speed, np.asarray(m["speed_rpm"])[inside], rtol=1e-3)
    for name in ("runup.json", "runup.txt", "runup.nc", "runup_sim.nc", "bode.png", "polar.png", "centreline.png",
                 "waterfall.png", "waterfall_sim.png"):
        assert (out_dir / name).stat().st_size > 1000, name
    assert xr.load_dataset(out_dir / "runup.nc")["amplitude"].sizes["order"] == 2
    assert (out_dir / "bode.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("args,word", [
    ((RUNUP, "--rig", RIG, "--orders", "1,x"), "--orders"),
    ((RUNUP, "--rig", RIG, "--model-option", "amb_force_law=pid"), "--sim"),
    ((RUNUP, "--rig", RIG, "--slow-roll", "500"), "outside the tracked speeds"),
    ((RUNUP, "--rig", RIG, "--run-in", "-1", "--sim"), "--run-in"),
])
def test_bad_input_is_one_line_and_exit_2(args, word):  # (no --rig is fine: synth files carry their rig)
    code, out = run(*args)
    assert code == 2 and word in out and out.strip().count("\n") == 0, out


def test_record_without_keyphasor_is_refused(tmp_path):
    t = np.arange(2000) / 10000.0
    path = tmp_path / "nokp.nc"
    xr.Dataset({"displacement": (("time", "plane", "axis"), np.zeros((2000, 2, 2)), {"units": "m"})},
               coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
               attrs={"speed_rpm": 6000.0, "sample_rate": 10000.0}).to_netcdf(path)
    code, out = run(path)
    assert code == 2 and "keyphasor" in out, out


def _comparable(doc):
    """A report document without what differs between two runs: the creation time and the command line."""
    doc = json.loads(json.dumps(doc))
    for prov in (doc["provenance"], doc["measured"]["provenance"]):
        prov.pop("created_utc")
        prov.pop("command_line")
    return doc


def test_runup_files_gives_the_json_of_the_command():
    """The command is thin: runup_files with the same settings gives the same document (two calls agreeing)."""
    from amb_validate.runup import runup_files

    args = ["--sim", "--run-in", "0.1", "--window", "0:0.3", "--unbalance-angle", "0", "--waterfall-lines", "5"]
    code, out = run(RUNUP, "--rig", RIG, *args, "--json")
    assert code == 0, out
    report = runup_files(RUNUP, rig=RIG, simulate=True, run_in=0.1, window=(0.0, 0.3), unbalance_angle_deg=0.0,
                         waterfall_lines=5, orders=[1.0, 2.0])
    assert _comparable(json.loads(out[out.index("{"):])) == _comparable(json.loads(report.to_json()))
    assert report.text().splitlines()[0].startswith("measured: run-up: 2291 -> ")
    assert len(repr(report)) < 300 and "closed form" in repr(report) and "<table>" in report._repr_html_()


def test_out_folder_holding_an_input_is_refused_before_any_work(tmp_path, monkeypatch):
    """--out must not name a folder that holds an input (it is replaced as a whole): refused with one line,
    before the analysis runs, and the folder is left as it was."""
    import shutil

    import amb_validate.runup as runup_module

    folder = tmp_path / "data"
    folder.mkdir()
    rec = folder / RUNUP.name
    shutil.copy(RUNUP, rec)  # a synth recording: it carries its own rig
    shutil.copy(REPO / "amb_validate" / "model" / "paper.toml", folder / "my.toml")
    before = sorted(p.name for p in folder.iterdir())
    code, out = run(rec, "--out", folder)
    assert code == 2 and f"holds an input {rec}" in out and out.strip().count("\n") == 0, out
    code, out = run(RUNUP, "--rig", RIG, "--params", folder / "my.toml", "--out", folder)  # the parameter file too
    assert code == 2 and "my.toml" in out and out.strip().count("\n") == 0, out
    assert sorted(p.name for p in folder.iterdir()) == before

    def no_work(*args, **kwargs):
        raise AssertionError("the analysis ran before the output folder was checked")

    monkeypatch.setattr(runup_module.files, "runup", no_work)  # where runup_files looks it up
    with pytest.raises(InputError, match="holds an input"):
        runup_module.runup_files(rec, out=folder)


def test_interrupted_write_leaves_the_previous_report_intact(tmp_path, monkeypatch):
    """The --out folder is written beside and renamed as a whole: a run killed while writing leaves the
    previous report complete (no mix of old and new files, no temporary folder)."""
    import amb_validate.plot as plot_module

    out_dir = tmp_path / "report"
    code, out = run(RUNUP, "--rig", RIG, "--waterfall-lines", "0", "--out", out_dir)
    assert code == 0, out
    old = {p.name: p.read_bytes() for p in out_dir.iterdir()}

    def killed(fig):
        raise KeyboardInterrupt

    monkeypatch.setattr(plot_module, "figure_png", killed)
    result = CliRunner().invoke(cli, ["runup", str(RUNUP), "--rig", str(RIG), "--window", "0:1", "--out", str(out_dir)])
    assert result.exit_code == 130 and "interrupted (Ctrl-C)" in result.output, result.output  # killed while writing
    assert {p.name: p.read_bytes() for p in out_dir.iterdir()} == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]
    (out_dir / "mine.txt").write_text("a file of the user")
    code, out = run(RUNUP, "--rig", RIG, "--waterfall-lines", "0", "--out", out_dir)
    assert code == 2 and "holds mine.txt, which the runup report did not write" in out, out


def test_help_names_the_bundled_parameter_file():
    code, out = run("--help")
    assert code == 0 and "data/params/paper.toml" not in out and "amb_validate/model/paper.toml" in " ".join(out.split())
