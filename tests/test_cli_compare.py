"""`amb-validate compare`: exit codes (0 done, 1 tolerance exceeded, 2 bad input in one line), the
table, --json, --out, the matched-simulation wiring, and a raw recording through a rig file."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner

from amb_validate.cli import cli
from helpers import assert_one_error_line, minimal_record, run_cli  # tests/helpers.py


def make_record(scale=1.0, dphase=0.0, *, fs=10000.0, t_end=0.08, kind="measured", angle0=0.3):
    t = np.arange(int(round(t_end * fs))) / fs
    phi = 2 * np.pi * 200.0 * t + angle0
    x = np.empty((t.size, 2, 2))
    for p, (a, b, sag) in enumerate([(20e-6, 12e-6, -15e-6), (10e-6, 8e-6, -12e-6)]):
        x[:, p, 0] = sag + scale * a * np.cos(phi - 0.4 - dphase)
        x[:, p, 1] = sag + scale * b * np.sin(phi - 0.4 - dphase)
    return xr.Dataset({"displacement": (("time", "plane", "axis"), x, {"units": "m"}),
                       "rotor_angle": ("time", phi, {"units": "rad"})},
                      coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                      attrs={"sample_rate": fs, "speed_rpm": 12000.0, "kind": kind})


@pytest.fixture()
def files(tmp_path):
    paths = {}
    for name, ds in {"meas": make_record(), "sim": make_record(1.1, kind="simulated"),
                     "base": make_record(1.4)}.items():
        paths[name] = tmp_path / f"{name}.nc"
        ds.to_netcdf(paths[name])
    return paths


class StubResult:
    """What the monkeypatched simulate_matched returns: a result whose to_dataset() is a given record."""

    def __init__(self, ds):
        self.ds = ds

    def to_dataset(self):
        return self.ds


def run(*args):
    result = CliRunner().invoke(cli, ["compare", *map(str, args)])
    if result.exception and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result


def test_tolerance_exceeded_exits_1(files):
    r = run(files["meas"], "--simulated", files["sim"], "--tolerance", "ptp_rel=0.05")
    assert r.exit_code == 1
    assert "verdict: FAIL" in r.stdout and "EXCEEDED" in r.stdout


def test_tolerance_met_exits_0_and_prints_the_table(files):
    r = run(files["meas"], "--simulated", files["sim"], "--tolerance", "ptp_rel=0.15", "--tolerance", "phase_deg=1")
    assert r.exit_code == 0, r.stdout + r.stderr
    assert "p-p [µm]" in r.stdout and "+10.0 %" in r.stdout and "verdict: PASS" in r.stdout


def test_no_tolerances_no_verdict_exit_0(files):
    r = run(files["meas"], "--simulated", files["sim"])
    assert r.exit_code == 0 and "verdict: none" in r.stdout


@pytest.mark.parametrize("args, message", [
    (["missing.nc"], "no such file"),
    (["{meas}", "--simulated", "{sim}", "--tolerance", "nonsense=1"], "unknown tolerance"),
    (["{meas}", "--simulated", "{sim}", "--tolerance", "ptp_rel"], "KEY=VALUE"),
    (["{meas}", "--window", "0.1"], "T0:T1"),
    (["{meas}", "--window", "0.05:0.051"], "no whole revolution"),
    (["{meas}", "--tolerance", "ptp_rel=0.1"], "needs something to compare with"),
    (["{meas}", "--sim", "--simulated", "{sim}"], "exclude each other"),
    (["{meas}", "--sim", "--run-in", "-1"], "--run-in"),
    (["{meas}", "--simulated", "{sim}", "--channel", "middle.z"], "unknown channel"),
])
def test_bad_input_exits_2_with_one_line(files, tmp_path, args, message):
    args = [a.format(**files) if "{" in a else (tmp_path / a if a.endswith(".nc") else a) for a in args]
    r = run(*args)
    assert r.exit_code == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("amb-validate: error:") and message in lines[0]


def test_raw_recording_without_rig_is_a_clean_error(tmp_path):
    from nptdms import ChannelObject, TdmsWriter

    path = tmp_path / "raw.tdms"
    with TdmsWriter(str(path)) as w:
        w.write_segment([ChannelObject("Probes", "left_x", np.full(100, 2.5),
                                       properties={"wf_increment": 1e-4, "unit_string": "V"})])
    r = run(path)
    assert r.exit_code == 2
    assert "--rig" in r.stderr and str(path) in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_json_output_parses(files):
    r = run(files["meas"], "--simulated", files["sim"], "--baseline", files["base"], "--json")
    assert r.exit_code == 0
    d = json.loads(r.stdout)
    assert d["schema"] == "amb_validate.compare/1"
    assert d["reductions"]["measured"]["ptp_m"]["left"]["x"] == pytest.approx(1 - 1 / 1.4, rel=1e-9)
    assert d["provenance"]["inputs"]["measured"]["path"] == str(files["meas"])


def test_out_writes_the_report(files, tmp_path):
    out = tmp_path / "out" / "deeper"
    r = run(files["meas"], "--simulated", files["sim"], "--out", out, "--channel", "left.x")
    assert r.exit_code == 0, r.stderr
    assert (out / "report.html").is_file() and (out / "comparison.json").is_file()
    assert "right x" not in r.stdout  # --channel restricts the table
    assert f"report: {out / 'report.html'}" in r.stdout


def test_sim_runs_the_matched_simulation_with_and_without_blocks(files, monkeypatch):
    """The wiring of --sim/--baseline, with the simulator replaced by a stub that records its calls."""
    import importlib

    simulate_module = importlib.import_module("amb_validate.sim.simulate")  # the package re-exports a function of that name

    calls = []

    def fake_simulate_matched(record, params, **kw):
        calls.append({"n": record.sizes["time"], "blocks": kw["blocks"], "params": params.source_file,
                      "window": kw.get("window"), "run_in": kw.get("run_in")})
        scale = 1.1 if kw["blocks"] else 1.4 * 1.2
        return StubResult(make_record(scale, kind="simulated"))

    monkeypatch.setattr(simulate_module, "simulate_matched", fake_simulate_matched)
    r = run(files["meas"], "--sim", "--run-in", "0", "--baseline", files["base"], "--tolerance", "reduction_abs=0.2",
            "--no-validation")  # the simulator is a stub: no budget
    assert r.exit_code == 0, r.stdout + r.stderr
    assert [c["blocks"] for c in calls] == [True, False]
    assert all(c["params"].endswith("paper.toml") for c in calls)
    assert "~30 %" in r.stdout and "~35 %" in r.stdout
    assert [c["run_in"] for c in calls] == [0.0, 0.0]
    # the window reaches the library, which bounds the simulated time with it (tests/test_sim_api.py)
    calls.clear()
    run(files["meas"], "--sim", "--run-in", "0", "--window", "0.02:0.05")
    assert calls[0]["window"] == (0.02, 0.05)


def test_sim_run_in_is_simulated_then_discarded(files, monkeypatch):
    """--run-in T: the model runs from t = 0 and samples from T on, at the record's spacing; the
    record keeps its own time base, the shaft angle continues (phase reference = the simulated unbalance)."""
    import importlib

    matched_module = importlib.import_module("amb_validate.sim.matched")  # where simulate_matched calls simulate
    seen = {}

    class Stub:
        def __init__(self, t_out):
            self.t_out = t_out
            self.time_offset = 0.0

        def to_dataset(self):
            phi = 2 * np.pi * 200.0 * (self.time + self.time_offset)
            ds = make_record(1.1, kind="simulated", t_end=self.t_out.size / 10000.0, angle0=0.0)
            return ds.assign(rotor_angle=("time", phi)).assign_coords(time=self.time)

    def fake_simulate(params, *, rpm, t_out, blocks, speed_profile=None):
        assert speed_profile is None  # a steady recording is simulated at constant speed
        seen.update(rpm=rpm, t_out=t_out, blocks=blocks)
        stub = Stub(t_out)
        stub.time = t_out
        return stub

    monkeypatch.setattr(matched_module, "simulate", fake_simulate)
    r = run(files["meas"], "--sim", "--run-in", "0.5", "--json", "--no-validation")  # a stub simulator: no budget
    assert r.exit_code == 0, r.stderr
    t_out = seen["t_out"]
    assert t_out[0] == 0.5 and t_out.size == 800  # the record's samples, after the run-in
    np.testing.assert_allclose(np.diff(t_out), 1e-4, rtol=1e-9)
    assert seen["rpm"] == pytest.approx(12000.0) and seen["blocks"] is True
    d = json.loads(r.stdout)
    assert d["options"]["window_s"]["simulated"][0] >= 0.02  # the record's own time base
    assert d["provenance"]["options"]["run_in_s"] == 0.5
    np.testing.assert_allclose(d["differences"]["amplitude_1x_rel"]["left"]["x"], 0.1, rtol=1e-6)


def test_raw_recording_through_the_rig_emulator_agrees_with_its_truth(tmp_path):
    """Emulated probes + NI-9215 + keyphasor, read back through the rig file: 1X amplitude and
    phase agree with the constructed motion (the keyphasor marks phi = 0, DESIGN.md)."""
    emulator = pytest.importorskip("amb_validate.emulator")
    export = pytest.importorskip("amb_validate.export")
    truth = make_record(fs=20000.0, t_end=0.1, angle0=0.0)
    raw = emulator.emulate_from_displacement(truth, seed=1)
    rec = export.write_recording(raw, tmp_path / "rec.tdms")
    rig_file = emulator.write_rig_file(tmp_path / "rig.toml")
    truth.to_netcdf(tmp_path / "truth.nc")
    r = run(rec, "--rig", rig_file, "--simulated", tmp_path / "truth.nc", "--json")
    assert r.exit_code == 0, r.stderr
    d = json.loads(r.stdout)["differences"]
    for p in ("left", "right"):
        for a in ("x", "y"):
            assert abs(d["amplitude_1x_rel"][p][a]) < 0.01
            assert abs(math.degrees(d["phase_1x_error_rad"][p][a])) < 1.0


def test_model_options_reach_the_simulation(files, monkeypatch):
    import importlib

    simulate_module = importlib.import_module("amb_validate.sim.simulate")
    seen = []

    def fake_simulate_matched(record, params, **kw):
        seen.append((params.options.amb_force_law, params.options.holes_rotate))
        return StubResult(make_record(1.1, kind="simulated"))

    monkeypatch.setattr(simulate_module, "simulate_matched", fake_simulate_matched)
    r = run(files["meas"], "--sim", "--run-in", "0", "--no-validation", "--model-option", "amb_force_law=pid",
            "--model-option", "holes_rotate=false", "--json")
    assert r.exit_code == 0, r.stderr
    assert seen == [("pid", False)]
    assert json.loads(r.stdout)["provenance"]["options"]["model_options"] == {"amb_force_law": "pid",
                                                                            "holes_rotate": False}
    r = run(files["meas"], "--model-option", "amb_force_law=pid")
    assert r.exit_code == 2 and "needs --sim" in r.stderr


def test_no_blocks_simulates_without_blocks_and_needs_sim(files, monkeypatch):
    import importlib

    simulate_module = importlib.import_module("amb_validate.sim.simulate")
    seen = []

    def fake_simulate_matched(record, params, **kw):
        seen.append(kw.get("blocks"))
        return StubResult(make_record(1.1, kind="simulated"))

    monkeypatch.setattr(simulate_module, "simulate_matched", fake_simulate_matched)
    r = run(files["meas"], "--sim", "--no-blocks", "--run-in", "0", "--json", "--no-validation")  # a stub: no budget
    assert r.exit_code == 0, r.stderr
    assert seen == [False]
    r = run(files["meas"], "--no-blocks")
    assert r.exit_code == 2 and "--blocks/--no-blocks need --sim" in r.stderr
    r = run(files["meas"], "--sim", "--no-blocks", "--baseline", files["base"])
    assert r.exit_code == 2 and "--no-blocks needs --sim and no --baseline" in r.stderr


def test_a_synth_recording_gives_sim_its_blocks_and_model_options(repo_root, monkeypatch):
    """The no-blocks recording is simulated without blocks and with the amb_force_law it was made with,
    unless the command line says otherwise; the table says where the settings came from."""
    import importlib

    simulate_module = importlib.import_module("amb_validate.sim.simulate")
    seen = []

    def fake_simulate_matched(record, params, **kw):
        seen.append((kw["blocks"], params.options.amb_force_law))
        sim = record[["displacement", "rotor_angle"]].copy()
        sim.attrs = {"kind": "simulated", "speed_rpm": 12000.0, "sample_rate": 20000.0}
        return StubResult(sim)

    monkeypatch.setattr(simulate_module, "simulate_matched", fake_simulate_matched)
    rec = repo_root / "data" / "recordings" / "rig12k_noblocks.tdms"
    r = run(rec, "--sim", "--no-validation")  # the simulator is a stub: no budget
    assert r.exit_code == 0, r.stderr
    assert seen == [(False, "pid_nonlinear")]
    assert "note: simulation: blocks no, amb_force_law=pid_nonlinear from MEASURED's properties" in r.stdout
    seen.clear()
    r = run(rec, "--sim", "--blocks", "--model-option", "amb_force_law=pid", "--no-validation")
    assert r.exit_code == 0, r.stderr
    assert seen == [(True, "pid")] and "note: simulation: blocks" not in r.stdout
    assert "note: simulation: force law" not in r.stdout and "from MEASURED's properties" not in r.stdout
    # issue 22: what still comes from the package is named (the bundled parameter file)
    assert "note: simulation: parameters from the bundled paper.toml (package default" in r.stdout


@pytest.mark.parametrize("run_in, fragment", [("inf", "--run-in"), ("1e6", "--run-in")])
def test_cli_compare_unbounded_run_in_is_one_line(tmp_path, run_in, fragment):
    # inf was an OverflowError, 1e6 a MemoryError, both from the t_out built in the CLI
    path = tmp_path / "meas.nc"
    minimal_record(np.arange(800) / 10000.0).to_netcdf(path)
    assert_one_error_line(*run_cli("compare", path, "--sim", "--run-in", run_in), fragment)


def test_cli_unreadable_netcdf_is_one_line(tmp_path):
    # xarray's "no backend" message spans three lines
    junk = tmp_path / "junk.nc"
    junk.write_bytes(np.random.default_rng(0).bytes(3000))
    meas = tmp_path / "meas.nc"
    minimal_record(np.arange(800) / 10000.0).to_netcdf(meas)
    code, output, exc = run_cli("compare", meas, "--simulated", junk)
    assert_one_error_line(code, output, exc, str(junk), "netCDF")
    assert len(output.strip().splitlines()) == 1
