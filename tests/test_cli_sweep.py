"""``amb-validate sweep``: options and spec file, outputs, resume on rerun, clean one-line errors (exit 2)."""

from __future__ import annotations

import json
import textwrap

import pytest
from click.testing import CliRunner

from amb_validate.cli import cli
from amb_validate.sweep import open_sweep

#: short runs: the CLI is checked here, the numbers in test_sweep.py
FAST = ["--t-end", "0.03", "--engine", "serial"]


def run(args):
    return CliRunner().invoke(cli, ["sweep", *args], catch_exceptions=False)


def test_speed_grid_writes_store_plot_and_json_and_resumes(tmp_path):
    out = tmp_path / "out"
    res = run(["--rpm", "9000:15000:3", *FAST, "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "3/3 points (0 from the store, 3 computed, 0 failed)" in res.output
    assert "critical speeds of the linear model" in res.output
    assert sorted(p.name for p in out.iterdir()) == ["report.html", "sweep.json", "sweep.nc", "sweep.png"]
    ds = open_sweep(out / "sweep.nc").to_dataset()
    assert list(ds["rpm"].values) == [9000.0, 12000.0, 15000.0] and bool(ds["done"].all())
    again = run(["--rpm", "9000:15000:3", *FAST, "--out", str(out)])
    assert again.exit_code == 0 and "3 from the store, 0 computed" in again.output


def test_spec_file_with_options_on_top_and_json(tmp_path):
    spec = tmp_path / "spec" / "sweep.toml"
    spec.parent.mkdir()
    spec.write_text(textwrap.dedent("""
        t_end = 0.03
        [grid]
        rpm = [12000.0]
        [random]
        rotor__block_half_span = "uniform:0.06:0.15"
        [options]
        holes_rotate = false
        """))
    out = tmp_path / "out"
    res = run([str(spec), "--draws", "3", "--seed", "5", "--param", "blocks__contact_damping=0.2",
               "--model-option", "block_gravity=true", "--engine", "serial", "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output)
    assert summary["dims"] == {"rpm": 1, "draw": 3} and summary["done"] == 3
    ds = open_sweep(out / "sweep.nc").to_dataset()
    stored = json.loads(ds.attrs["spec"])
    assert stored["options"] == {"holes_rotate": False, "block_gravity": True}
    assert stored["fixed"] == {"blocks__contact_damping": "0.2"} and stored["seed"] == 5
    assert ds["rotor__block_half_span"].attrs["distribution"] == "uniform:0.06:0.15"


@pytest.mark.parametrize("args, message", [
    (["--param", "rotor__nope=1"], "rotor has no field 'nope'"),
    (["--param", "rotor__mass"], "expected NAME=SPEC"),
    (["--param", "rotor__mass=normal:1:0"], "standard deviation must be positive"),
    (["--rpm", "1:2:x"], "START:STOP:NUM"),
    (["--draws", "4"], "no random variable"),
    (["--model-option", "amb_force_law=magic"], "amb_force_law"),
    (["--workers", "2"], "--engine serial runs in this process"),
    (["--dashboard"], "--engine serial runs in this process"),
])
def test_bad_options_are_one_line_errors(tmp_path, args, message):
    res = CliRunner().invoke(cli, ["sweep", "--rpm", "12000", *FAST, "--out", str(tmp_path / "o"), *args])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("amb-validate: error:") and message in lines[0]


def test_store_of_another_sweep_and_input_folders_are_refused(tmp_path):
    out = tmp_path / "out"
    assert run(["--rpm", "12000", *FAST, "--out", str(out)]).exit_code == 0
    res = CliRunner().invoke(cli, ["sweep", "--rpm", "13000", *FAST, "--out", str(out)])
    assert res.exit_code == 2 and "holds another sweep" in res.output and "--overwrite" in res.output
    assert run(["--rpm", "13000", *FAST, "--out", str(out), "--overwrite"]).exit_code == 0
    spec = tmp_path / "sweep.toml"
    spec.write_text("t_end = 0.03\n")
    res = CliRunner().invoke(cli, ["sweep", str(spec), "--rpm", "12000", "--engine", "serial",
                                   "--store", str(tmp_path / "s.nc")])
    assert res.exit_code == 2 and "--store folder holds an input" in res.output and "sweep.toml" in res.output
    res = CliRunner().invoke(cli, ["sweep", str(spec), "--rpm", "12000", "--engine", "serial",
                                   "--store", str(tmp_path / "out" / "s.nc"), "--out", str(tmp_path)])
    assert res.exit_code == 2 and "--out holds an input" in res.output and "sweep.toml" in res.output  # up front
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "sweep.toml"]
    assert not (tmp_path / "out" / "s.nc").exists()


def test_missing_spec_file_and_a_directory(tmp_path):
    res = CliRunner().invoke(cli, ["sweep", str(tmp_path / "none.toml"), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "sweep spec file not found" in res.output
    res = CliRunner().invoke(cli, ["sweep", "--rpm", "12000", *FAST, "--store", str(tmp_path)])
    assert res.exit_code == 2 and "directory" in res.output


def test_help_lines_fit_100_columns():
    res = CliRunner().invoke(cli, ["sweep", "--help"])
    assert res.exit_code == 0 and max(len(line) for line in res.output.splitlines()) <= 100


def test_help_states_the_engine_threshold():
    from amb_validate.sweep.engines import SERIAL_BELOW_POINTS

    res = CliRunner().invoke(cli, ["sweep", "--help"])
    assert f"below {SERIAL_BELOW_POINTS} points" in " ".join(res.output.split()) and "--dashboard" in res.output
    assert "data/params/paper.toml" not in res.output
