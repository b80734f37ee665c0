"""The [uncertainty] section (amb_validate/model/uncertainty.py): parsing, its errors, and how an entry maps
onto the model's parameters.

References: the definitions of the distributions (a normal's σ; a uniform of half width a has standard
deviation a/√3 and quantiles x₀ + a(2u − 1); Φ⁻¹(0.8413447) = 1), the bundled paper.toml's own values
(what an input named ``table1.kp`` must read), and the one-line error rule of DESIGN.md.
"""

from __future__ import annotations

import math

import pytest

from amb_validate.errors import ParameterError, RigError
from amb_validate.model.params import DEFAULT_PARAMS_FILE, load_params
from amb_validate.model.uncertainty import (
    UncertainInput,
    nominal_value,
    parse_entry,
    parse_uncertainty,
    replace_changes,
)


def test_sizes_in_si_in_a_unit_and_in_percent():
    e = parse_entry("table1.air_gap", {"distribution": "uniform", "half_width": {"value": 8, "unit": "um"}}, "f")
    assert (e.size, e.relative) == (pytest.approx(8e-6), False)
    assert e.standard_uncertainty() == pytest.approx(8e-6 / math.sqrt(3))
    e = parse_entry("table1.kp", {"distribution": "normal", "std": {"value": 2, "unit": "%"}}, "f")
    assert (e.size, e.relative) == (pytest.approx(0.02), True)
    assert e.standard_uncertainty(2.3) == pytest.approx(0.046)
    e = parse_entry("table2.rotor_mass", {"distribution": "normal", "std": 0.01}, "f")  # a bare number is SI
    assert e.size == 0.01 and not e.relative


def test_quantiles_of_the_distributions():
    normal = UncertainInput("table1.kp", "normal", 0.1)
    assert normal.value_at(0.5, 2.0) == pytest.approx(2.0)
    assert normal.value_at(0.8413447460685429, 2.0) == pytest.approx(2.1, rel=1e-9)
    uniform = UncertainInput("table1.kp", "uniform", 0.1)
    assert uniform.value_at(0.0, 2.0) == pytest.approx(1.9) and uniform.value_at(1.0, 2.0) == pytest.approx(2.1)
    assert uniform.value_at(0.75, 2.0) == pytest.approx(2.05)
    relative = UncertainInput("table1.kp", "uniform", 0.05, relative=True)
    assert relative.value_at(1.0, 2.0) == pytest.approx(2.1)


@pytest.mark.parametrize("name, entry, message", [
    ("table1.kq", {"distribution": "normal", "std": 1}, "paper.toml has no table1.kq"),
    ("tabel1.kp", {"distribution": "normal", "std": 1}, "unknown section"),
    ("table1.kp", {"distribution": "gauss", "std": 1}, "distribution must be one of"),
    ("table1.kp", {"distribution": "normal", "half_width": 1}, "takes std, not half_width"),
    ("table1.kp", {"distribution": "normal"}, "missing std"),
    ("table1.kp", {"distribution": "normal", "std": -1}, "must be >= 0"),
    ("table1.kp", {"distribution": "normal", "std": "1"}, "not a finite number"),
    ("table1.air_gap", {"distribution": "normal", "std": {"value": 1, "unit": "kg"}}, "measures mass"),
    ("table1.kp", {"distribution": "normal", "std": 1, "sigma": 2}, "unknown key(s) sigma"),
    ("text.speed", {"distribution": "normal", "std": 1}, "not an uncertain input"),
    ("assumed.hole_angles_left", {"distribution": "normal", "std": 1}, "is a list"),
    ("options.amb_force_law", {"distribution": "normal", "std": 1}, "not a number"),
    ("measurement.probe_sensitivity", {"distribution": "uniform", "half_width": 0.02}, "relative error"),
    ("measurement.probe_gain", {"distribution": "uniform", "half_width": {"value": 2, "unit": "%"}}, "unknown measurement"),
])
def test_bad_entries_are_one_line_naming_the_key(name, entry, message):
    with pytest.raises(ParameterError) as info:
        parse_entry(name, entry, "my.toml")
    text = str(info.value)
    assert message in text and "my.toml" in text and "\n" not in text


def test_a_section_keeps_or_drops_the_defaults():
    keep, entries = parse_uncertainty({"table1": {"kp": {"distribution": "normal", "std": 0.1}}}, "f")
    assert keep and [e.name for e in entries] == ["table1.kp"]
    keep, entries = parse_uncertainty({"defaults": False}, "f")
    assert not keep and entries == ()
    with pytest.raises(ParameterError, match="unknown key"):
        parse_uncertainty({"table4": {}}, "f")
    with pytest.raises(RigError):
        parse_uncertainty({"defaults": "no"}, "rig.toml", error=RigError)


def test_nominal_values_are_the_papers():
    p = load_params()
    assert nominal_value(p, "table1.kp") == 2.3
    assert nominal_value(p, "table2.gravity_x") == pytest.approx(6.93)  # the magnitude, as the file writes it
    assert nominal_value(p, "table1.air_gap") == pytest.approx(0.25e-3)
    assert nominal_value(p, "assumed.bearing_half_span") == pytest.approx(0.1)


def test_changes_set_the_named_parameters():
    p = load_params()
    q = p.replace(**replace_changes(p, {"table1.kp": 2.0, "table2.gravity_y": 5.0, "table2.gravity_x": 6.0,
                                        "text.amplifier_gain": 0.41}))
    assert q.amb.kp == 2.0 and q.amb.amplifier_gain == 0.41
    assert q.rotor.gravity == (-6.0, -5.0)  # both components, signs of the model's frame kept
    q = p.replace(**replace_changes(p, {"table1.air_gap": 0.26e-3}))
    assert q.amb.air_gap == pytest.approx(0.26e-3)
    assert replace_changes(p, {"text.air_gap": 1.3e-4}) == {}  # the reading the option does not select: no effect


def test_a_parameter_file_with_a_bad_uncertainty_section_is_refused_at_load(tmp_path):
    text = DEFAULT_PARAMS_FILE.read_text() + '\n[uncertainty.table1]\nkp = { distribution = "normal", sdt = 1 }\n'
    path = tmp_path / "p.toml"
    path.write_text(text)
    with pytest.raises(ParameterError, match="uncertainty.table1.kp"):
        load_params(path)


def test_a_rig_file_keeps_its_uncertainty_in_the_calibration_record(tmp_path):
    import json

    from amb_validate.calibration.rig_file import load_rig

    rig = (tmp_path / "r.toml")
    rig.write_text((__import__("pathlib").Path(__file__).parents[1] / "data/rigs/emulator_rig.toml").read_text()
                   + '\n[uncertainty.measurement]\nprobe_sensitivity = { distribution = "uniform", half_width = '
                     '{ value = 5, unit = "%" } }\n')
    r = load_rig(rig)
    keep, entries = r.uncertainty
    assert keep and entries[0].name == "measurement.probe_sensitivity" and entries[0].size == pytest.approx(0.05)
    doc = json.loads(r.to_json())
    assert doc["uncertainty"]["entries"][0]["half_width"] == pytest.approx(0.05)
