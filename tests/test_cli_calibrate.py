"""`amb-validate calibrate`: the done-when run (kp, kd of a retuned rotor from a closed-form run-up, --no-blocks),
--json's estimates (value, interval_95, unit), --out's six files with the calibrated params.toml (the bundled
paper.toml untouched), and bad input as one line with exit 2.  References: the truths of the closed-form
recording (tests/closed_form_runup.py, not the project's emulator); the bundled file's bytes."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from closed_form_runup import Loop, raw_record, write_record

from amb_validate.cli import cli
from amb_validate.model.params import DEFAULT_PARAMS_FILE, load_params


@pytest.fixture(scope="module")
def runup(tmp_path_factory):
    loop = Loop.from_params(load_params(), kp=2.0, kd=1.0e-3)
    ds = raw_record(loop, rpm0=2000, rpm1=20000, duration=9.0, sample_rate=10000, e_r=9e-6, beta=1.0, seed=11,
                    noise=0.2e-6)
    return write_record(tmp_path_factory.mktemp("cli_cal"), "runup", ds)


def run(*args):
    result = CliRunner().invoke(cli, [*map(str, args)])
    if result.exception and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result


def test_calibrate_json_estimates_hold_the_truth(runup):
    r = run("calibrate", runup, "--fit", "kp,kd", "--no-blocks", "--json")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert set(doc["estimates"]) == {"kp", "kd"}
    for name, truth, unit, tol in (("kp", 2.0, "1", 0.05), ("kd", 1.0e-3, "s", 0.10)):
        e = doc["estimates"][name]
        assert e["unit"] == unit
        lo, hi = e["interval_95"]
        assert lo <= truth <= hi and (hi - lo) / 2 <= tol * e["value"]
    assert doc["recordings"][0]["sha256"] and doc["fit"] == ["kp", "kd"] and doc["blocks"] is False


def test_calibrate_out_writes_the_folder_and_never_the_bundled_file(runup, tmp_path):
    bundled = DEFAULT_PARAMS_FILE.read_bytes()
    out = tmp_path / "cal"
    r = run("calibrate", runup, "--fit", "kp,kd", "--no-blocks", "--out", out)
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [".amb-validate-report.json", "calibration.json", "calibration.txt", "calibration.nc", "calibration.png",
         "params.toml", "report.html"])  # the marker: a report folder the toolkit wrote (issue 26)
    assert DEFAULT_PARAMS_FILE.read_bytes() == bundled
    p = load_params(out / "params.toml")
    assert abs(p.amb.kp - 2.0) < 0.01 and abs(p.amb.kd - 1e-3) < 1e-5
    assert "sha256" in (out / "params.toml").read_text().split("\n\n")[0]
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html and "kp" in html
    # the calibrated file is an input like any: calibrating from it into a folder beside it is refused
    r2 = run("calibrate", runup, "--fit", "kd", "--no-blocks", "--params", out / "params.toml", "--out", out)
    assert r2.exit_code == 2 and r2.output.count("\n") == 1 and "holds" in r2.output


@pytest.mark.parametrize("args, message", [
    (["--fit", "kp,stiffness"], "--fit stiffness: not a parameter calibrate can fit"),
    (["--fit", "contact_stiffness"], "contact_stiffness: not fitted by calibrate"),
    (["--fit", "ki", "--window", "6:9"], "--fit ki: these recordings cannot inform it"),
    (["--fit", ""], "--fit: name at least one parameter"),
])
def test_bad_input_is_one_line_with_exit_2(runup, args, message):
    r = run("calibrate", runup, *args, "--no-blocks")
    assert r.exit_code == 2
    assert message in r.output and r.output.count("\n") == 1, r.output
