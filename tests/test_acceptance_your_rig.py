"""Issue 22's Done-when, as a user types it: a recording of a rotor other than the paper's (4.9 kg, bearing
half span 180 mm, API 670 probes at 30/120° around -10 V, channels Ch0..Ch3 and Tach, 5400 r/min) with its
own parameter file (spans outside the paper's plausible ranges, inside the physical limits), a rig file
with a [model] section, and no --allow-outside-ranges.

Reference: the closed form of tests/closed_form_rotors.py (eq. 5's cylindrical mode written by hand,
not the simulator, the filter or frequency_response): e = 15 µm at β = 300°, 1X = 11.30024 µm."""

from __future__ import annotations

import json
import math

import pytest
from click.testing import CliRunner

import closed_form_rotors as cf
from amb_validate.cli import cli

MODEL = '[model]\nparams = "rotor.toml"\nblocks = false\nrunning_speed = { value = 5400, unit = "r/min" }\n'


@pytest.fixture(scope="module")
def user(tmp_path_factory):
    folder = tmp_path_factory.mktemp("your_rig")
    rec, params_file, truth = cf.user_recording(folder)
    (folder / "run.rig.toml").write_text(cf.rig_text(model=MODEL))
    plain = folder / "plain"
    plain.mkdir()
    rec_plain, _, _ = cf.user_recording(plain)
    (plain / "run.rig.toml").write_text(cf.rig_text())  # probes only: the machine is not described
    return {"folder": folder, "rec": rec, "params": params_file, "truth": truth, "plain": rec_plain}


def run(*args):
    res = CliRunner().invoke(cli, [str(a) for a in args])
    if res.exception and not isinstance(res.exception, SystemExit):
        raise res.exception
    return res


def test_the_parameter_file_is_outside_the_papers_plausible_ranges_inside_the_limits(user):
    from amb_validate.model.params import load_params, outside_ranges, plausibility_notes

    p = load_params(user["params"])  # no allow_outside_ranges
    assert outside_ranges(p) == [] and len(plausibility_notes(p)) == 3
    assert p.rotor.mass == 4.9 and p.rotor.bearing_half_span == pytest.approx(0.18)


def test_identify_no_blocks_holds_both_truths(user):
    res = run("identify", user["rec"], "--no-blocks", "--json")
    assert res.exit_code == 0, res.output
    est = json.loads(res.output)["estimates"]
    lo, hi = est["unbalance_eccentricity"]["interval_95"]
    assert lo <= user["truth"]["e"] <= hi
    lo, hi = est["unbalance_phase"]["interval_95"]
    assert lo <= user["truth"]["beta"] <= hi


def test_compare_sim_identified_gives_the_closed_forms_1x_within_1_percent(user):
    res = run("compare", user["rec"], "--sim", "--identified", "--no-blocks", "--json")
    assert res.exit_code == 0, res.output
    sim = json.loads(res.output)["metrics"]["simulated"]["amplitude_1x_m"]
    for plane in ("left", "right"):
        for axis in ("x", "y"):
            assert sim[plane][axis] == pytest.approx(user["truth"]["one_x_m"], rel=0.01)


def test_stability_with_the_users_params_and_pid_nonlinear_is_stable(user):
    res = run("stability", "--params", user["params"], "--model-option", "amb_force_law=pid_nonlinear")
    assert res.exit_code == 0, res.output
    assert res.output.splitlines()[0].endswith("closed loop stable")
    assert "note: stability: assumed.bearing_half_span = 180 mm is outside the paper's plausible range" in res.output


def test_compare_sim_without_a_blocks_flag_names_where_blocks_came_from(user):
    res = run("compare", user["rec"], "--sim")
    assert res.exit_code == 0, res.output
    assert f"note: simulation: blocks no from the rig file's [model] ({user['folder'] / 'run.rig.toml'})" in res.output
    plain = run("compare", user["plain"], "--sim", "--params", user["params"])
    assert plain.exit_code == 0, plain.output
    assert ("note: simulation: blocks yes (package default: no --blocks/--no-blocks, no [model] blocks in a rig "
            "file, nothing in the recording)") in plain.output


def test_rig_check_passes_the_users_machine(user):
    res = run("rig", "check", user["folder"] / "run.rig.toml")
    assert res.exit_code == 0, res.output
    assert "ok: closed loop: stable at the running speed (law stiffness_damping" in res.output
    assert "ok: clearance:" in res.output and "impossible" not in res.output
