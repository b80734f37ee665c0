"""``amb_validate.records``: a file to a record without a rig file when the file describes itself (the
rig in its properties, a rig file beside it, displacement channels named by the convention), the
recorded simulation settings, drafted rig files, and the headline command as typed.  Each test failed
before the fix (``compare X.tdms --sim`` stopped with "give the rig file with --rig", whose hint named a
repository-relative path; channels in µm were refused)."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from amb_validate import read
from amb_validate.calibration import load_rig, to_displacement
from amb_validate.cli import cli
from amb_validate.errors import ChannelError, InputError, RigError
from amb_validate.records import (
    draft_rig_toml,
    find_rig,
    load_record,
    recorded_simulation_settings,
    rig_from_channel_names,
    sidecar_rig_path,
)


@pytest.fixture()
def bundled(repo_root):
    return repo_root / "data" / "recordings"


def run(*args):
    result = CliRunner().invoke(cli, [*map(str, args)])
    if result.exception and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result


def write_tdms(path, channels: dict, units: dict, *, fs=10_000.0, root=None):
    from nptdms import ChannelObject, RootObject, TdmsWriter

    with TdmsWriter(str(path)) as w:
        objects = [RootObject(properties=root or {})]
        for name, data in channels.items():
            group, channel = name.split("/")
            objects.append(ChannelObject(group, channel, np.asarray(data, float),
                                         properties={"wf_increment": 1 / fs, "unit_string": units.get(name, "V")}))
        w.write_segment(objects)
    return path


def orbit(n=4000, fs=10_000.0):
    t = np.arange(n) / fs
    return t, 30e-6 * np.cos(2 * np.pi * 200 * t) - 5e-6, 20e-6 * np.sin(2 * np.pi * 200 * t) + 2e-6


# --- the rig from the file itself ------------------------------------------------------------------

@pytest.mark.parametrize("name", ["rig12k_blocks.tdms", "rig12k_blocks.lvm"])
def test_synth_recording_carries_its_rig(bundled, repo_root, name):
    """The emulator chain in a synth file's properties gives the rig: the same displacement as the
    rig file the same command wrote (data/rigs/emulator_rig.toml), bit for bit."""
    raw = read(bundled / name)
    rig = find_rig(raw)
    assert "emulator_chain" in rig.source and rig.path == ""
    expected = to_displacement(raw, load_rig(repo_root / "data" / "rigs" / "emulator_rig.toml"))
    got = load_record(bundled / name)
    np.testing.assert_array_equal(got["displacement"].values, expected["displacement"].values)
    assert got.attrs["rig_source"] == rig.source


def test_recorded_simulation_settings(bundled):
    blocks = load_record(bundled / "rig12k_blocks.tdms")
    noblocks = load_record(bundled / "rig12k_noblocks.tdms")
    assert json.loads(blocks.attrs["recorded_settings"]) == {"blocks": True,
                                                              "model_options": {"amb_force_law": "pid_nonlinear"}}
    assert json.loads(noblocks.attrs["recorded_settings"])["blocks"] is False
    assert recorded_simulation_settings({}) == {}
    assert recorded_simulation_settings({"blocks": "no", "model_options_requested": "not json"}) == {"blocks": False}


def test_rig_file_beside_the_recording_is_found_and_wins(tmp_path, bundled, repo_root):
    rec = tmp_path / "run7.tdms"
    shutil.copy(bundled / "rig12k_blocks.tdms", rec)
    assert sidecar_rig_path(rec) == tmp_path / "run7.rig.toml"
    text = (repo_root / "data" / "rigs" / "emulator_rig.toml").read_text().replace("sign = 1", "sign = -1")
    sidecar_rig_path(rec).write_text(text)
    ds = load_record(rec)
    assert "beside the recording" in ds.attrs["rig_source"]
    own = load_record(bundled / "rig12k_blocks.tdms")
    np.testing.assert_allclose(ds["displacement"].values, -own["displacement"].values, rtol=0, atol=1e-18)


RIG_TEXT = """
name = "two probes on the rotor axes"
[[probe]]
channel = "P/a"
plane = "left"
axis = "x"
angle = { value = 0.0, unit = "deg" }
sensitivity = { value = 20, unit = "mV/um" }
zero_gap_voltage = { value = 2.5, unit = "V" }
sign = 1
[[probe]]
channel = "P/b"
plane = "left"
axis = "y"
angle = { value = 90.0, unit = "deg" }
sensitivity = { value = 20, unit = "mV/um" }
zero_gap_voltage = { value = 2.5, unit = "V" }
sign = 1
"""


def test_rig_toml_property_in_the_tdms_root(tmp_path):
    t, x, y = orbit()
    volts = {"P/a": 2.5 + 2e4 * x, "P/b": 2.5 + 2e4 * y}
    path = write_tdms(tmp_path / "self.tdms", volts, {}, root={"rig_toml": RIG_TEXT, "speed_rpm": 12000.0})
    ds = load_record(path)
    assert ds.attrs["rig_source"] == "the recording's property rig_toml"
    np.testing.assert_allclose(ds["displacement"].sel(plane="left", axis="x"), x, atol=1e-12)
    np.testing.assert_allclose(ds["displacement"].sel(plane="left", axis="y"), y, atol=1e-12)
    bad = write_tdms(tmp_path / "bad.tdms", volts, {}, root={"rig_toml": "probe = 3"})
    with pytest.raises(RigError, match=r"bad.tdms \(property rig_toml\): probe"):
        load_record(bad)


# --- displacement channels without a rig: the channel-name convention -------------------------------

@pytest.mark.parametrize("names", [
    ("Probes/left_x", "Probes/left_y", "Probes/right_x", "Probes/right_y"),
    ("Disp/Left X", "Disp/Left Y", "Disp/Right X", "Disp/Right Y"),
    ("G/L-X", "G/L-Y", "G/R-X", "G/R-Y"),
    ("G/x_left", "G/y_left", "G/x_right", "G/y_right"),
])
@pytest.mark.parametrize("unit, factor", [("um", 1e6), ("mm", 1e3), ("µm", 1e6)])
def test_displacement_channels_named_by_convention_need_no_rig(tmp_path, names, unit, factor):
    t, x, y = orbit()
    data = dict(zip(names, (x * factor, y * factor, 0.5 * x * factor, 0.5 * y * factor)))
    path = write_tdms(tmp_path / "disp.tdms", data, dict.fromkeys(names, unit), root={"speed_rpm": 12000.0})
    ds = load_record(path)
    assert "channel-name convention" in ds.attrs["rig_source"] and f"{names[0]} -> left/x" in ds.attrs["rig_source"]
    d = ds["displacement"]
    np.testing.assert_allclose(d.sel(plane="left", axis="x"), x, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(d.sel(plane="right", axis="y"), 0.5 * y, rtol=1e-12, atol=1e-18)
    # and the CLI says which mapping it used
    r = run("compare", path)
    assert r.exit_code == 0, r.stderr
    assert f"note: measured: rig from the channel-name convention ({names[0]} -> left/x" in r.stdout


def test_channel_names_give_no_rig_for_volts_or_half_planes(tmp_path):
    t, x, y = orbit()
    volts = write_tdms(tmp_path / "v.tdms", {"P/left_x": 2.5 + x, "P/left_y": 2.5 + y}, {})
    assert rig_from_channel_names(read(volts)) is None  # volts need a sensitivity
    half = write_tdms(tmp_path / "h.tdms", {"P/left_x": x, "P/right_y": y}, {"P/left_x": "um", "P/right_y": "um"})
    assert rig_from_channel_names(read(half)) is None
    two = write_tdms(tmp_path / "2.tdms", {"A/left_x": x, "B/left_x": x, "A/left_y": y},
                     {"A/left_x": "um", "B/left_x": "um", "A/left_y": "um"})
    with pytest.raises(ChannelError, match="all name left x"):
        rig_from_channel_names(read(two))


def test_raw_volts_without_any_rig_says_how_from_any_directory(tmp_path, monkeypatch):
    """The hint names no repository path (it was `data/rigs/emulator_rig.toml`, useless elsewhere)."""
    path = write_tdms(tmp_path / "raw.tdms", {"Probes/a": np.full(100, 2.5), "Probes/b": np.full(100, 2.6)}, {})
    monkeypatch.chdir(tmp_path)
    with pytest.raises(InputError) as err:
        load_record(path)
    message = str(err.value)
    assert str(path) in message and "--rig FILE" in message and "raw.rig.toml" in message
    assert "rig init" in message and "data/rigs" not in message


# --- rig init --------------------------------------------------------------------------------------

def test_rig_init_drafts_a_rig_that_is_refused_until_edited(tmp_path):
    t, x, y = orbit()
    names = ("Probes/left_x", "Probes/left_y", "Probes/right_x", "Probes/right_y")
    volts = {n: 2.5 + 2e4 * v for n, v in zip(names, (x, y, x, y))}
    volts["Tacho/kp"] = np.where(np.mod(2 * np.pi * 200 * t, 2 * np.pi) < 0.5, 5.0, 0.0)
    volts["Aux/temperature"] = np.full(t.size, 21.0)
    rec = write_tdms(tmp_path / "run.tdms", volts, {"Aux/temperature": "degC"})
    out = sidecar_rig_path(rec)
    r = run("rig", "init", rec, "--out", out)
    assert r.exit_code == 0, r.stderr
    text = out.read_text()
    assert text.count("[[probe]]") == 4 and 'channel = "Tacho/kp"' in text and "#   Aux/temperature" in text
    r = run("compare", rec)
    assert r.exit_code == 2 and "draft" in r.stderr and "delete the line `draft = true`" in r.stderr
    out.write_text(text.replace("draft = true\n", ""))  # the user checked the values (they are right here)
    ds = load_record(rec)
    assert "beside the recording" in ds.attrs["rig_source"]
    np.testing.assert_allclose(ds["displacement"].sel(plane="left", axis="x"), x, atol=1e-12)
    assert ds.attrs["speed_rpm"] == pytest.approx(12000.0, rel=1e-3)  # the keyphasor found by name
    # without --out it prints; a self-describing file gives its own rig, complete (not a draft)
    r = run("rig", "init", rec)
    assert r.exit_code == 0 and r.stdout.startswith("# DRAFT rig file")


def test_rig_init_on_a_synth_file_gives_its_rig(tmp_path, bundled):
    out = tmp_path / "own.rig.toml"
    r = run("rig", "init", bundled / "rig12k_blocks.tdms", "--out", out)
    assert r.exit_code == 0, r.stderr
    rig = load_rig(out)
    assert len(rig.probes) == 4 and rig.keyphasor.channel == "Keyphasor/kp"
    text, is_draft = draft_rig_toml(read(bundled / "rig12k_blocks.tdms"))
    assert not is_draft and text == out.read_text()


def test_rig_init_drafts_displacement_probes_without_sensitivity(tmp_path):
    t, x, y = orbit()
    rec = write_tdms(tmp_path / "d.tdms", {"D/left_x": x * 1e6, "D/left_y": y * 1e6},
                     {"D/left_x": "um", "D/left_y": "um"})
    text, is_draft = draft_rig_toml(read(rec))
    assert is_draft and "sensitivity =" not in text
    (tmp_path / "d.rig.toml").write_text(text.replace("draft = true\n", ""))
    np.testing.assert_allclose(load_record(rec)["displacement"].sel(plane="left", axis="y"), y, atol=1e-15)


# --- the headline command, as typed ----------------------------------------------------------------

def test_compare_sim_works_from_any_directory_with_no_other_flag(tmp_path, bundled):
    """`amb-validate compare data/recordings/rig12k_blocks.tdms --sim`, run from another directory (a
    subprocess, as a user types it).  The recording's rig, blocks and model options are used, and the
    output says so."""
    env = dict(os.environ)
    r = subprocess.run([sys.executable, "-m", "amb_validate", "compare", str(bundled / "rig12k_blocks.tdms"), "--sim",
                        "--window", "0.02:0.1", "--json"], capture_output=True, text=True, cwd=tmp_path, env=env,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    notes = d["options"]["notes"]
    assert any("emulator_chain" in n for n in notes)
    assert any("blocks yes, amb_force_law=pid_nonlinear from MEASURED's properties" in n for n in notes)
    assert d["provenance"]["options"]["model_options_used"] == {"amb_force_law": "pid_nonlinear"}
    # the emulator used pid_nonlinear: with the same reading, the mean positions agree (not 4.8 µm apart)
    offset = d["differences"]["mean_position_difference_m"]["left"]["x"]
    assert abs(offset) < 0.05e-6
    assert math.isclose(d["provenance"]["options"]["run_in_s"], 1.0)
    assert not list(tmp_path.iterdir())  # nothing written where it ran


def test_compare_files_gives_the_readme_api_numbers(bundled):
    """The step-by-step API (simulate_matched with its default run-in) and compare_files (what the CLI
    calls) give the same numbers; before, the CLI had a private 1 s run-in (28 % apart in p-p)."""
    import amb_validate as av

    window = (0.02, 0.1)
    cmp = av.compare_files(bundled / "rig12k_blocks.tdms", simulate=True, window=window)
    meas = av.load_record(bundled / "rig12k_blocks.tdms")
    params = av.load_params(options={"amb_force_law": "pid_nonlinear"})
    sim = av.simulate_matched(meas, params, window=window)
    by_hand = av.compare(meas, sim.to_dataset(), window=window)
    assert cmp.metrics["simulated"]["ptp_m"] == by_hand.metrics["simulated"]["ptp_m"]
    assert cmp.differences["amplitude_1x_rel"] == by_hand.differences["amplitude_1x_rel"]


# --- issue 22: the rig file's [model] and the one precedence (records.model_setup) ------------------------

def _synth_with_rig_model(tmp_path, bundled, model: str):
    """The bundled synth recording (it says: blocks yes, amb_force_law=pid_nonlinear) with a rig file beside
    it: the emulator's rig and a [model] section."""
    from amb_validate import emulator

    rec = tmp_path / "rec.tdms"
    shutil.copy(bundled / "rig12k_blocks.tdms", rec)
    (tmp_path / "rec.rig.toml").write_text(emulator.rig_file_text(emulator.SensorChain()) + "\n" + model)
    return load_record(rec)


def test_model_setup_precedence_flags_rig_recording_package(tmp_path, bundled):
    """Flags > the rig file's [model] > the recording's own properties > the package (issue 22).  Reference:
    the values written in each place (the recording: blocks yes, pid_nonlinear, from its properties; the rig:
    blocks no, pid; the flags: dynamic_stiffness), and what the notes must name."""
    from amb_validate.records import PACKAGE_DEFAULT, model_setup

    plain = load_record(bundled / "rig12k_blocks.tdms")
    s = model_setup(plain)
    assert s.blocks is True and s.params.options.amb_force_law == "pid_nonlinear"
    assert s.sources["blocks"]["source"] == "recording" and s.sources["params"]["source"] == PACKAGE_DEFAULT
    assert any("from MEASURED's properties" in n for n in s.notes)
    assert any(n.startswith("simulation: parameters from the bundled paper.toml (package default") for n in s.notes)

    rec = _synth_with_rig_model(tmp_path, bundled, '[model]\nblocks = false\n[model.options]\namb_force_law = "pid"\n')
    s = model_setup(rec)
    assert s.blocks is False and s.params.options.amb_force_law == "pid"
    assert s.sources["blocks"]["source"].startswith("rig file ") and s.sources["amb_force_law"]["source"].startswith("rig")
    assert any("blocks no from the rig file's [model]" in n for n in s.notes)
    assert not any("from MEASURED's properties" in n for n in s.notes)  # the rig said both

    s = model_setup(rec, blocks=True, model_options={"amb_force_law": "dynamic_stiffness"})
    assert s.blocks is True and s.params.options.amb_force_law == "dynamic_stiffness"
    assert s.sources["blocks"] == {"value": True, "source": "flag"}
    assert not any("blocks" in n.split(":")[1] for n in s.notes)


def test_a_no_blocks_flag_wins_over_a_recording_that_says_blocks(bundled):
    """--no-blocks is a flag like --blocks: False from the caller beats the recording's "blocks yes" (the documented
    precedence, flags first; a flag that is False is still a flag)."""
    from amb_validate.records import model_setup

    s = model_setup(load_record(bundled / "rig12k_blocks.tdms"), blocks=False)
    assert s.blocks is False and s.sources["blocks"] == {"value": False, "source": "flag"}


def test_a_users_parameter_file_keeps_its_own_options_over_a_command_default(tmp_path):
    """A command's package default options (sensitivity's pid_nonlinear) apply under the bundled paper.toml only:
    a user's file stating amb_force_law = "pid" in its [options] keeps it (issue 22: a user's file states its own
    options); with the bundled file the command's default applies."""
    from amb_validate.model.params import DEFAULT_PARAMS_FILE
    from amb_validate.records import model_setup

    text = DEFAULT_PARAMS_FILE.read_text().replace('amb_force_law = "stiffness_damping"', 'amb_force_law = "pid"')
    assert text != DEFAULT_PARAMS_FILE.read_text()
    mine = tmp_path / "mine.toml"
    mine.write_text(text)
    default = {"amb_force_law": "pid_nonlinear"}
    assert model_setup(None, params=mine, default_options=default).params.options.amb_force_law == "pid"
    assert model_setup(None, default_options=default).params.options.amb_force_law == "pid_nonlinear"


def test_no_recording_and_no_rig_names_every_package_default():
    """stability/simulate without flags: the bundled file, blocks and speed are the package's, each named."""
    from amb_validate.records import model_setup

    s = model_setup(None, default_blocks=False, with_speed=True, purpose="stability")
    text = "\n".join(s.notes)
    assert "parameters from the bundled paper.toml (package default" in text
    assert "blocks no (package default" in text
    assert "running speed 12000 r/min from the bundled paper.toml's text.speed (package default)" in text
    assert "force law stiffness_damping from the bundled paper.toml's [options] (package default)" in text
    assert {v["source"] for v in s.sources.values()} == {"package default"}


def test_rig_model_params_relative_to_the_rig_file_speed_and_clearance(tmp_path):
    """[model] params is read relative to the rig file (not the working directory); running_speed and
    touchdown_clearance go into the model.  Reference: the numbers written in the files."""
    from amb_validate.model.params import DEFAULT_PARAMS_FILE
    from amb_validate.records import model_setup

    folder = tmp_path / "rig"
    folder.mkdir()
    text = DEFAULT_PARAMS_FILE.read_text().replace("rotor_mass = { value = 2.14,", "rotor_mass = { value = 3.5,")
    (folder / "mine.toml").write_text(text)
    rig_path = folder / "r.rig.toml"
    from amb_validate import emulator

    rig_path.write_text(emulator.rig_file_text(emulator.SensorChain()) + '\n[model]\nparams = "mine.toml"\n'
                        'running_speed = { value = 5400, unit = "r/min" }\n'
                        'touchdown_clearance = { value = 0.1, unit = "mm" }\n')
    s = model_setup(None, rig=rig_path, with_speed=True)
    assert s.params.rotor.mass == 3.5 and s.params.source_file == str((folder / "mine.toml").resolve())
    assert s.rpm == pytest.approx(5400.0) and s.params.rotor.backup_clearance == pytest.approx(1e-4)
    assert load_rig(rig_path).touchdown_clearance == pytest.approx(1e-4)  # C_min of ISO 14839-2 too
    assert any("running speed 5400 r/min from the rig file's [model]" in n for n in s.notes)
    flagged = model_setup(None, rig=rig_path, rpm=6000.0, params=DEFAULT_PARAMS_FILE)
    assert flagged.rpm == pytest.approx(6000.0) and flagged.params.rotor.mass == 2.14


@pytest.mark.parametrize("model, fragment", [
    ("[model]\nblock = false\n", "unknown key(s) block"),
    ("[model]\nblocks = \"no\"\n", "model.blocks: must be true"),
    ("[model.options]\namb_force_law = \"magic\"\n", "model.options: option amb_force_law"),
    ("[model]\nrunning_speed = { value = -5, unit = \"r/min\" }\n", "model.running_speed: must be a positive"),
    ("[model]\nrunning_speed = { value = 5, unit = \"mm\" }\n", "running_speed"),
    ("touchdown_clearance = { value = 0.2, unit = \"mm\" }\n[model]\ntouchdown_clearance = { value = 0.1, unit = \"mm\" }\n",
     "contradicts the top-level touchdown_clearance"),
])
def test_a_bad_model_section_is_one_line_naming_the_key(tmp_path, model, fragment):
    from amb_validate import emulator

    text = emulator.rig_file_text(emulator.SensorChain())
    if model.startswith("touchdown"):
        head, sep, tail = model.partition("[model]")
        text = head + text + "\n" + sep + tail
    else:
        text += "\n" + model
    path = tmp_path / "bad.rig.toml"
    path.write_text(text)
    with pytest.raises(RigError) as err:
        load_rig(path)
    assert fragment in str(err.value) and str(path) in str(err.value)


def test_rig_init_writes_a_commented_model_section_that_loads_once_uncommented(tmp_path, bundled):
    """The draft's [model] block is commented (the rig loads as it is); uncommented and pointed at a file,
    it is a valid [model] section (reference: load_rig reading it)."""
    import re

    text, _ = draft_rig_toml(read(bundled / "rig12k_blocks.tdms"))
    assert "# [model]" in text and "# [model.options]" in text and "\n[model]" not in text
    (tmp_path / "my_rotor.toml").write_text((tmp_path / "x").as_posix())  # a path only: not read by load_rig
    uncommented = re.sub(r"^# (\[model|params|blocks|touchdown_clearance|running_speed|amb_force_law)", r"\1", text,
                         flags=re.M)
    path = tmp_path / "r.rig.toml"
    path.write_text(uncommented)
    m = load_rig(path).model
    assert m.blocks is False and m.options_dict == {"amb_force_law": "pid_nonlinear"}
    assert m.params == str((tmp_path / "my_rotor.toml").resolve()) and m.running_rpm == pytest.approx(5400.0)


def test_record_for_notes_the_rig_a_file_went_through_and_keeps_a_dataset_as_it_is(tmp_path):
    """``record_for`` (compare's, runup's and balance's one way to take an input).  Reference: the rig file written
    by hand beside a closed-form TDMS recording (tests/closed_form_records.py): the note names that file and where
    it was found, the record's ``rig_file`` is its path (what the provenance cites); a Dataset given as it is comes
    back as the same object with no note."""
    import closed_form_records as cf

    from amb_validate.records import record_for

    path = tmp_path / "run.tdms"
    cf.write_recording(4, path, rpm=9000.0, sample_rate=20000.0, duration=0.05, e_r=5e-6, beta=1.0)
    rig_path = path.with_suffix(".rig.toml")
    notes = []
    ds = record_for(path, role="reference", notes=notes)
    assert len(notes) == 1 and notes[0].startswith("reference: rig from ") and str(rig_path) in notes[0]
    assert "beside the recording" in notes[0]
    assert os.path.samefile(ds.attrs["rig_file"], rig_path)
    plain = ds.copy()
    plain.attrs = {k: v for k, v in ds.attrs.items() if k not in ("rig_source", "calibration", "rig_file")}
    kept = []
    assert record_for(plain, role="trial 1", notes=kept) is plain and kept == [] and "rig_file" not in plain.attrs
