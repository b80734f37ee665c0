"""study.reproduce and ``amb-validate reproduce``: scenario files, the verdict, the guard.

``test_reproduce_check_on_every_bundled_scenario`` is the CI check the users asked for: it runs the
check on every scenario file (the first members of the study's ensembles, same seeds) and the test log
prints the paper's claim next to what the model gives (terminal summary).  The verdict and guard logic
is tested on hand-made ensembles whose p-p are given (so the expected answers are known exactly).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from amb_validate.cli import cli
from amb_validate.errors import ParameterError
from amb_validate.study.ensemble import EnsembleDesign, EnsembleResult
from amb_validate.study.reproduce import (
    Reproduction,
    ScenarioResult,
    bundled_names,
    load_scenario,
    resolve_scenarios,
    scenario_dir,
)


def test_bundled_scenarios_are_the_physical_and_the_literal_reading_and_the_paper_numerics():
    names = bundled_names()
    assert {"physical", "paper_literal", "paper_numerics"} <= set(names)
    for sc in resolve_scenarios():
        assert 1 <= sc.check_members <= sc.design.size
        assert sc.window == (0.0, 0.1) and sc.rpm == 12000.0
        assert sc.finding and sc.start_reason
        if sc.kind == "mechanism":
            # the guard: growth > 1.3x, converged reduction < 5 %; the loose setting is never banded
            assert sc.band is None and sc.loose.min_growth_without == 1.3
            assert sc.loose.max_converged_reduction == 0.05 and not sc.touchdown
            continue
        assert sc.band[0] < sc.band[1]
        assert 1 <= sc.check_members <= sc.design.size
        assert sc.window == (0.0, 0.1) and sc.rpm == 12000.0
        assert sc.finding and sc.start_reason
        # the band is the study's: it contains the study's own full-ensemble median
        assert sc.band[0] <= sc.study["median_reduction"] <= sc.band[1]


def test_reproduce_check_on_every_bundled_scenario(record_for_summary):
    result = CliRunner().invoke(cli, ["reproduce"])
    record_for_summary("reproduction check: amb-validate reproduce (the paper's 30-35 % against the model)",
                       result.output)
    assert result.exit_code == 0, result.output
    first = result.output.splitlines()[0]
    assert first.startswith("VERDICT: the paper's 30-35 % reduction is NOT reproduced"), first
    assert "integration error" in first and "guard passed" in first
    assert "35 % simulated, 30 % measured" in result.output
    for name in bundled_names():
        assert f"{name} --" in result.output
    assert result.output.count("  verdict    ") == len(bundled_names())
    assert "information only, not banded" in result.output


def _scenario_copy(tmp_path, name="physical", **replace):
    src = scenario_dir() / f"{name}.toml"
    text = src.read_text()
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    dst = tmp_path / f"{name}_edited.toml"
    dst.write_text(text)
    return dst


def test_a_result_outside_its_band_exits_1(tmp_path):
    sc = load_scenario(scenario_dir() / "physical.toml")
    lo, hi = sc.band
    edited = _scenario_copy(tmp_path, **{f"reduction = [{lo:.4f}, {hi:.4f}]": "reduction = [0.30, 0.35]"})
    result = CliRunner().invoke(cli, ["reproduce", str(edited), "--members", "2"])
    assert result.exit_code == 1, result.output
    assert "FAILED: the finding has moved" in result.output and "GUARD FAILED" in result.output.splitlines()[0]


@pytest.mark.parametrize("name, edit, message", [
    ("physical", {'reading = "eq5-rot-g-phys"': 'reading = "eq9-rot-g-phys"'}, "unknown reading"),
    ("physical", {"window = [0.0, 0.1]": "window = [0.1, 0.0]"}, "window"),
    ("physical", {'start = "centred"': 'start = "hovering"'}, "start"),
    ("physical", {"check_members = 16": "check_members = 99"}, "check_members"),
    ("physical", {"[finding]": "[findings]"}, "unknown table"),
    ("physical", {"reduction = [-0.0054, 0.0055]": "reduction = [0.0]"}, "band.reduction"),
    ("physical", {"reduction = [-0.0054, 0.0055]": 'reduction = ["a", 1]'}, "band.reduction"),
    # the mechanism scenario's [loose] and [guard]
    ("paper_numerics", {"[guard]": "[guards]"}, "unknown table"),
    ("paper_numerics", {"min_growth_without = 1.3": "min_growth_without = 0.9"}, "min_growth_without"),
    ("paper_numerics", {"max_converged_reduction = 0.05": "max_converged_reduction = 5"}, "max_converged_reduction"),
    ("paper_numerics", {'solver = "rkf45"': 'solver = "euler"'}, "unknown solver"),
    ("paper_numerics", {"rtol = 5e-3": "rtol = 5"}, "rtol"),
    ("paper_numerics", {"touchdown = false": "touchdown = 0"}, "touchdown"),
    ("paper_numerics", {'block_model = "hertz"': "block_model = 5"}, "block_model"),
    ("paper_numerics", {"[finding]": "[band]\nreduction = [0.3, 0.35]\n[finding]"}, "never banded"),
])
def test_bad_scenario_file_is_one_line_naming_the_file(tmp_path, name, edit, message):
    edited = _scenario_copy(tmp_path, name, **edit)
    result = CliRunner().invoke(cli, ["reproduce", str(edited)])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and str(edited) in lines[0] and message in lines[0], result.output


def test_missing_scenario_and_directory_are_bad_input(tmp_path):
    for arg in ["no_such_scenario", str(tmp_path)]:
        result = CliRunner().invoke(cli, ["reproduce", arg])
        assert result.exit_code == 2 and len(result.output.strip().splitlines()) == 1, result.output
    with pytest.raises(ParameterError):
        load_scenario(_scenario_copy(tmp_path, **{"rpm = 12000.0": "rpm = -5.0"}))


def _ensemble(ptp_with, ptp_without):
    w, wo = np.asarray(ptp_with, dtype=float), np.asarray(ptp_without, dtype=float)
    return EnsembleResult(design=EnsembleDesign("physical", "centred", "nominal", "option", w.size, 1),
                          members=np.arange(w.size), assumptions=[{}] * w.size,
                          ptp_with={"check": w}, ptp_without={"check": wo}, impacts=np.zeros(w.size))


def _fake_result(reductions):
    sc = load_scenario(scenario_dir() / "physical.toml")
    r = np.asarray(reductions, dtype=float)
    return ScenarioResult(scenario=sc, ensemble=_ensemble(1.0 - r, np.ones_like(r)), members=r.size)


def _fake_mechanism(converged_reduction, growth, loose_reduction):
    """A paper_numerics result: converged p-p without blocks 1, with 1 − r; at the loose setting without
    blocks ``growth``, with growth·(1 − loose_reduction)."""
    sc = load_scenario(scenario_dir() / "paper_numerics.toml")
    n = 8
    conv = _ensemble(np.full(n, 1.0 - converged_reduction), np.ones(n))
    loose = _ensemble(np.full(n, growth * (1.0 - loose_reduction)), np.full(n, growth))
    return ScenarioResult(scenario=sc, ensemble=conv, members=n, loose=loose)


def test_verdict_needs_the_median_in_30_35_and_80_percent_of_members_in_25_40():
    assert _fake_result([0.32] * 10).reproduced
    assert not _fake_result([0.36] * 10).reproduced                       # median above 35 %
    assert not _fake_result([0.10, 0.12, 0.31, 0.32, 0.33, 0.5, 0.6]).reproduced  # median ok, spread not
    assert _fake_result([0.2, 0.3, 0.31, 0.32, 0.33, 0.34, 0.3, 0.3, 0.3, 0.3]).reproduced  # 90 % in range
    assert "NOT REPRODUCED" in _fake_result([0.0] * 4).verdict()


def test_mechanism_guard_is_the_no_block_growth_and_the_converged_reduction_not_the_loose_number():
    ok = _fake_mechanism(0.01, 1.59, 0.33)
    assert ok.guard_passed and not ok.reproduced
    assert [c["passed"] for c in ok.guard_checks] == [True, True]
    assert ok.artefact()["reduction"]["median"] == pytest.approx(0.33)
    assert ok.artefact()["growth_without_median"] == pytest.approx(1.59)
    # a better stepper removes the artefact: the science has not changed, the guard still holds
    assert _fake_mechanism(0.01, 1.59, 0.0).guard_passed
    assert not _fake_mechanism(0.01, 1.29, 0.33).guard_passed   # no numerical growth: mechanism gone
    assert _fake_mechanism(0.01, 1.31, 0.33).guard_passed
    assert not _fake_mechanism(0.051, 1.59, 0.33).guard_passed  # converged reduction >= 5 %
    assert not _fake_mechanism(0.33, 1.59, 0.33).guard_passed
    # the converged reduction is the one the verdict on the paper reads, never the loose one
    assert _fake_mechanism(0.32, 1.59, 0.33).reproduced
    assert _fake_mechanism(0.32, 1.59, 0.10).reproduced
    assert not _fake_mechanism(0.10, 1.59, 0.32).reproduced


def test_reproduction_splits_the_guard_from_the_paper_claim():
    rep = Reproduction(results=[_fake_result([0.001] * 4), _fake_mechanism(0.01, 1.59, 0.33)])
    assert rep.guard_passed and not rep.paper_claim_reproduced
    d = rep.to_dict()
    assert list(d)[:4] == ["verdict", "paper_claim_reproduced", "guard_passed", "integration_artefact"]
    assert d["paper_claim_reproduced"] is False and d["guard_passed"] is True and "passed" not in d
    (art,) = d["integration_artefact"]
    assert (art["scenario"], art["solver"], art["rtol"], art["atol"]) == ("paper_numerics", "rkf45", 5e-3, 5e-6)
    assert rep.text().splitlines()[0] == rep.verdict()
    assert "NOT reproduced" in rep.verdict() and "+33.0 %" in rep.verdict() and "exit 0" in rep.verdict()
    failed = Reproduction(results=[_fake_result([0.1] * 4)])  # outside the physical band
    assert not failed.guard_passed and "GUARD FAILED: physical" in failed.verdict()
    claimed = Reproduction(results=[_fake_mechanism(0.32, 1.59, 0.33)])
    assert claimed.paper_claim_reproduced and claimed.verdict().startswith("VERDICT: the paper's 30-35 % reduction IS")


def test_json_and_report_files(tmp_path):
    out = tmp_path / "rep"
    result = CliRunner().invoke(cli, ["reproduce", "physical", "--members", "2", "--json", "--out", str(out)])
    assert result.exit_code == 0, result.output  # 2 pinned members stay far inside the study's band
    doc = json.loads(result.stdout)
    assert doc["guard_passed"] is True and doc["paper_claim_reproduced"] is False
    assert doc["verdict"].startswith("VERDICT: the paper's 30-35 % reduction is NOT reproduced")
    s = doc["scenarios"][0]
    assert s["scenario"] == "physical" and s["members"] == 2
    assert {"ptp_with_m", "ptp_without_m", "reduction", "verdict", "band", "in_band", "paper_simulated",
            "guard_passed", "guard"} <= set(s)
    assert sorted(p.name for p in out.iterdir()) == [".amb-validate-report.json", "reduction.png", "report.html",
                                                    "reproduction.json", "reproduction.nc"]
    assert json.loads((out / "reproduction.json").read_text())["provenance"]["inputs"]
    # a second run replaces its own previous report (issue 16 D7), and --json reports a failed guard
    sc = load_scenario(scenario_dir() / "physical.toml")
    edited = _scenario_copy(tmp_path, **{f"reduction = [{sc.band[0]:.4f}, {sc.band[1]:.4f}]": "reduction = [0.30, 0.35]"})
    again = CliRunner().invoke(cli, ["reproduce", str(edited), "--members", "2", "--json", "--out", str(out)])
    assert again.exit_code == 1, again.output
    assert json.loads(again.stdout)["guard_passed"] is False


def test_report_folder_holding_other_files_is_refused_before_the_work(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    result = CliRunner().invoke(cli, ["reproduce", "physical", "--members", "1", "--out", str(tmp_path)])
    assert result.exit_code == 2 and "notes.txt" in result.output
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_members_and_full_exclude_each_other():
    result = CliRunner().invoke(cli, ["reproduce", "--members", "2", "--full"])
    assert result.exit_code == 2


def test_scenarios_are_package_data():
    """The scenario files ship inside the package (an installed wheel runs the check too)."""
    import amb_validate

    assert scenario_dir().is_relative_to(__import__("pathlib").Path(amb_validate.__file__).parent)


def test_the_command_shows_no_progress_bar_when_not_on_a_terminal(monkeypatch):
    """Issue 14 F: the bar leaked into pytest's output (CliRunner's stderr is no terminal). Reference:
    tqdm's bar format ("reproduce:  50%|") must not appear in what the command wrote."""
    import amb_validate.study.reproduce as rp

    monkeypatch.setattr(rp, "run_scenario", lambda sc, params, members=None: _fake_result([0.0] * 4))
    result = CliRunner().invoke(cli, ["reproduce", "physical", "paper_literal"])
    assert result.exit_code in (0, 1), result.output
    assert "%|" not in result.output and "reproduce:" not in result.output


def test_study_imports_no_higher_layer():
    """DESIGN.md's layer order: study may import model, sim, metrics (and the helpers below them), never
    plot, report, compare or the CLI — not even inside a function (issue 14 G: the report of the check
    is written by amb_validate.report.reproduction)."""
    import ast
    from pathlib import Path

    import amb_validate.study as study

    higher = ("amb_validate.plot", "amb_validate.report", "amb_validate.cli", "amb_validate.compare",
              "amb_validate.runup", "amb_validate.sweep", "amb_validate.ident", "amb_validate.records")
    for path in Path(study.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            for name in names:
                assert not name.startswith(higher), f"{path.name} imports {name}"
