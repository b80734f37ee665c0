"""study.reproduce and ``amb-validate reproduce``: scenario files, the verdict, the regression band.

``test_reproduce_check_on_every_bundled_scenario`` is the CI check the users asked for: it runs the
check on every scenario file (the first members of the study's ensembles, same seeds) and the test log
prints the paper's claim next to what the model gives (terminal summary).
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
    ScenarioResult,
    bundled_names,
    load_scenario,
    resolve_scenarios,
    scenario_dir,
)


def test_bundled_scenarios_are_the_physical_and_the_literal_reading():
    names = bundled_names()
    assert {"physical", "paper_literal"} <= set(names)
    for sc in resolve_scenarios():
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
    assert "35 % simulated, 30 % measured" in result.output
    for name in bundled_names():
        assert f"{name} --" in result.output
    assert result.output.count("verdict") == len(bundled_names())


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
    assert "OUTSIDE" in result.output


@pytest.mark.parametrize("edit, message", [
    ({'reading = "eq5-rot-g-phys"': 'reading = "eq9-rot-g-phys"'}, "unknown reading"),
    ({"window = [0.0, 0.1]": "window = [0.1, 0.0]"}, "window"),
    ({'start = "centred"': 'start = "hovering"'}, "start"),
    ({"check_members = 16": "check_members = 99"}, "check_members"),
    ({"[finding]": "[findings]"}, "unknown table"),
])
def test_bad_scenario_file_is_one_line_naming_the_file(tmp_path, edit, message):
    edited = _scenario_copy(tmp_path, **edit)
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


def _fake_result(reductions):
    sc = load_scenario(scenario_dir() / "physical.toml")
    r = np.asarray(reductions, dtype=float)
    ens = EnsembleResult(design=EnsembleDesign("physical", "centred", "nominal", "option", r.size, 1),
                         members=np.arange(r.size), assumptions=[{}] * r.size,
                         ptp_with={"check": 1.0 - r}, ptp_without={"check": np.ones_like(r)},
                         impacts=np.zeros(r.size))
    return ScenarioResult(scenario=sc, ensemble=ens, members=r.size)


def test_verdict_needs_the_median_in_30_35_and_80_percent_of_members_in_25_40():
    assert _fake_result([0.32] * 10).reproduced
    assert not _fake_result([0.36] * 10).reproduced                       # median above 35 %
    assert not _fake_result([0.10, 0.12, 0.31, 0.32, 0.33, 0.5, 0.6]).reproduced  # median ok, spread not
    assert _fake_result([0.2, 0.3, 0.31, 0.32, 0.33, 0.34, 0.3, 0.3, 0.3, 0.3]).reproduced  # 90 % in range
    assert "NOT REPRODUCED" in _fake_result([0.0] * 4).verdict()


def test_json_and_report_files(tmp_path):
    out = tmp_path / "rep"
    result = CliRunner().invoke(cli, ["reproduce", "physical", "--members", "2", "--json", "--out", str(out)])
    assert result.exit_code in (0, 1), result.output
    doc = json.loads(result.stdout)
    s = doc["scenarios"][0]
    assert s["scenario"] == "physical" and s["members"] == 2
    assert {"ptp_with_m", "ptp_without_m", "reduction", "verdict", "band", "in_band", "paper_simulated"} <= set(s)
    assert sorted(p.name for p in out.iterdir()) == ["reduction.png", "report.html", "reproduction.json",
                                                    "reproduction.nc"]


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
