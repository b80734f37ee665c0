"""``amb-validate balance``: the closed-form pair through TDMS files and their rig files (both routes, text, JSON
keys, the report folder) and every bad input as one line with exit 2.

References: the closed-form recordings of tests/closed_form_records.py (made outside the project; U0 = 18.19 g mm
at 120°, the trial 0.5 g at 30 mm, 0°: the correction 0.6063 g at 30 mm, 300°, e·ω = ω U0/m = 8.011 mm/s by hand).
"""

from __future__ import annotations

import json
import shutil
import warnings

import pytest

import closed_form_records as cf
from helpers import assert_one_error_line, run_cli


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli_balance")
    ref, trial = cf.write_pair(d)
    fast = d / "fast.tdms"  # the trial run at another speed
    cf.write_recording(2503, fast, trial_weights=[cf.PAIR_TRIAL], **dict(cf.PAIR, rpm=9300.0))
    blind = d / "blind"  # the trial run through a rig without a keyphasor
    blind.mkdir()
    shutil.copy(trial, blind / "trial.tdms")
    text = cf.rig_text((0.0, 90.0))
    head, probes = text.split("[[probe]]", 1)
    (blind / "trial.rig.toml").write_text('name = "no keyphasor"\n\n[[probe]]' + probes, encoding="utf-8")
    return {"ref": ref, "trial": trial, "fast": fast, "blind": blind / "trial.tdms", "dir": d}


def _json(*args):
    code, out, exc = run_cli("balance", *args, "--json")
    assert code == 0, out
    return json.loads(out[out.index("{"):])


def test_the_influence_route_on_the_closed_form_pair(files):
    """Done-when: `balance reference.tdms --trial trial.tdms --trial-weight 0.5:30:0 --no-blocks` gives 0.6063 g
    (±2 %) at 30 mm and 300° (±2°); e·ω 8.011 mm/s (±1 %)."""
    doc = _json(files["ref"], "--trial", files["trial"], "--trial-weight", "0.5:30:0", "--no-blocks")
    (c,) = doc["corrections"]
    assert {"plane", "mass_kg", "radius_m", "angle_deg", "mass_interval_kg", "angle_interval_deg"} <= set(c)
    assert 1e3 * c["mass_kg"] == pytest.approx(0.6063, rel=0.02) and c["radius_m"] == pytest.approx(0.03)
    assert c["angle_deg"] == pytest.approx(300.0, abs=2.0) and c["plane"] == 0.0
    assert doc["iso21940"]["e_omega_mm_s"] == pytest.approx(8.011, rel=0.01)
    assert doc["primary_route"] == "influence" and doc["trials"][0]["effect_over_noise"] > 50


def test_the_model_route_from_the_reference_alone(files):
    """Done-when: `balance reference.tdms --model --correction-radius 30 --no-blocks`: 0.6063 g at 300°."""
    doc = _json(files["ref"], "--model", "--correction-radius", "30", "--no-blocks")
    (c,) = doc["corrections"]
    assert c["route"] == "model"
    assert 1e3 * c["mass_kg"] == pytest.approx(0.6063, rel=0.02) and c["angle_deg"] == pytest.approx(300.0, abs=2.0)
    assert doc["identified_unbalance"]["static_kg_m"] == pytest.approx(18.19e-6, rel=0.01)


def test_text_report_and_folder(files, tmp_path):
    """The report folder holds the five documented files (replaced as a whole on a second run); text and JSON name the grade, the split and the model comparison."""
    out = tmp_path / "report"
    code, text, exc = run_cli("balance", files["ref"], "--trial", files["trial"], "--trial-weight", "0.5:30:0",
                              "--no-blocks", "--model", "--grade", "G2.5", "--holes", "12", "--out", out)
    assert code == 0, text
    assert "add 0.60" in text and "300." in text and "G2.5" in text and "split:" in text
    assert "Model vs measured influence coefficients" in text and "report:" in text
    assert sorted(p.name for p in out.iterdir()) == [".amb-validate-report.json", "balance.json", "balance.nc",
                                                     "balance.txt", "balance_polar.png", "report.html"]
    doc = json.loads((out / "balance.json").read_text())
    assert doc["iso21940"]["requested_grade"] == "G2.5" and doc["iso21940"]["before"]["grade_ok"] is False
    assert set(doc["routes"]) == {"influence", "model"} and doc["comparison_model_vs_measured"]["relative_difference"] < 0.02
    # a second run replaces the folder as a whole
    code, text, exc = run_cli("balance", files["ref"], "--trial", files["trial"], "--trial-weight", "0.5:30:0",
                              "--no-blocks", "--out", out)
    assert code == 0, text


@pytest.mark.parametrize("case, fragments", [
    ("speeds", ("at one speed", "--speeds")),
    ("keyphasor", ("no keyphasor", "keyphasor in every run")),
    ("zero", ("trial weight of zero",)),
    ("same", ("same plane", "singular")),
    ("count", ("--trial run(s) and", "trial weight")),
    ("grade", ("not a balance quality grade",)),
    ("holes", ("at least 3",)),
    ("fast speed", ("--speeds",)),
    ("nothing", ("nothing to balance with",)),
    ("radius", ("--correction-radius",)),
    ("planes", ("one or two correction planes",)),
    ("into input", ("report folder",)),
])
def test_bad_input_is_one_line(files, case, fragments):
    """Every bad input of the issue (and a few more) is one `amb-validate: error:` line with exit 2, no traceback."""
    ref, trial = str(files["ref"]), str(files["trial"])
    args = {
        "speeds": [ref, "--trial", files["fast"], "--trial-weight", "0.5:30:0"],
        "keyphasor": [ref, "--trial", files["blind"], "--trial-weight", "0.5:30:0"],
        "zero": [ref, "--trial", trial, "--trial-weight", "0:30:0"],
        "same": [ref, "--trial", trial, "--trial-weight", "0.5:30:0", "--trial", trial, "--trial-weight", "0.5:30:0"],
        "count": [ref, "--trial", trial],
        "grade": [ref, "--trial", trial, "--trial-weight", "0.5:30:0", "--grade", "G3"],
        "holes": [ref, "--trial", trial, "--trial-weight", "0.5:30:0", "--holes", "2"],
        "fast speed": [ref, "--trial", trial, "--trial-weight", "0.5:30:0", "--speeds", "1e9"],
        "nothing": [ref],
        "radius": [ref, "--model"],
        "planes": [ref, "--model", "--planes", "1,2,3"],
        "into input": [ref, "--trial", trial, "--trial-weight", "0.5:30:0", "--out", files["dir"]],
    }[case]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert_one_error_line(*run_cli("balance", *args, "--no-blocks"), *fragments)
