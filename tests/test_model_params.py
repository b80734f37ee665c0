"""Parameter loading: the paper's values arrive in SI, bad files name the key and the file."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from amb_validate.errors import ParameterError
from amb_validate.model.params import DEFAULT_PARAMS_FILE, ModelOptions, load_params


def test_paper_values_in_si():
    # Literature values (Tables 1 and 2 of the paper), converted by hand to SI.
    p = load_params()
    assert p.amb.pole_area == pytest.approx(1.96e-4)
    assert p.amb.air_gap == pytest.approx(0.25e-3)  # Table 1 reading is the default
    assert p.amb.mu0 == pytest.approx(4 * math.pi * 1e-7)
    assert p.rotor.mass == pytest.approx(2.14)
    assert p.rotor.transverse_moment == pytest.approx(1.612e-2)
    assert p.rotor.polar_moment == pytest.approx(3.8e-4)
    assert p.rotor.unbalance_eccentricity == pytest.approx(8e-6)
    assert p.rotor.gravity == pytest.approx((-6.93, -6.93))  # down-and-left at 45 degrees
    assert p.blocks.mass == pytest.approx(2.5e-3)
    assert p.blocks.clearance == pytest.approx(1e-3)
    assert p.blocks.n_blocks == 8
    assert p.speed == pytest.approx(12000 * 2 * math.pi / 60)
    assert len(p.source_sha256) == 64


def test_air_gap_option_selects_the_text_value():
    assert load_params(options={"air_gap": "text"}).amb.air_gap == pytest.approx(1.25e-4)


def test_unknown_option_value_is_named():
    with pytest.raises(ParameterError, match="amb_force_law"):
        ModelOptions(amb_force_law="magic")


def test_replace_nested_and_unknown_field():
    p = load_params()
    q = p.replace(rotor__mass=3.0, options__holes_rotate=False)
    assert q.rotor.mass == 3.0 and q.options.holes_rotate is False and p.rotor.mass == 2.14
    with pytest.raises(ParameterError, match="no field"):
        p.replace(rotor__colour="red")


def _edited(tmp_path, pattern, replacement):
    text = DEFAULT_PARAMS_FILE.read_text(encoding="utf-8")
    new, count = re.subn(pattern, replacement, text, count=1, flags=re.MULTILINE)
    assert count == 1, pattern
    path = tmp_path / "params.toml"
    path.write_text(new, encoding="utf-8")
    return path


def test_wrong_unit_names_key_and_file(tmp_path):
    path = _edited(tmp_path, r'rotor_mass = \{ value = 2.14, unit = "kg"', 'rotor_mass = { value = 2.14, unit = "mm"')
    with pytest.raises(ParameterError, match=r"params\.toml.*table2\.rotor_mass.*measures length"):
        load_params(path)


def test_missing_key(tmp_path):
    path = _edited(tmp_path, r"^kp = .*$", "")
    with pytest.raises(ParameterError, match=r"table1\.kp"):
        load_params(path)


def test_assumption_out_of_range(tmp_path):
    path = _edited(tmp_path, r"^value = 20\.0$", "value = 5.0")  # hole pitch radius: holes would overlap
    with pytest.raises(ParameterError, match=r"hole_pitch_radius.*outside its plausible range"):
        load_params(path)


def test_assumption_needs_a_reason(tmp_path):
    path = _edited(tmp_path, r'^reason = "Only used by.*$', "")
    with pytest.raises(ParameterError, match=r"current_limit.*reason"):
        load_params(path)


@pytest.mark.parametrize("content", [b"", b"not = [valid", b"\xff\xfe"])
def test_bad_files(tmp_path, content):
    path = tmp_path / "bad.toml"
    path.write_bytes(content)
    with pytest.raises(ParameterError, match="bad.toml"):
        load_params(path)


def test_directory_and_missing(tmp_path):
    with pytest.raises(ParameterError, match="directory"):
        load_params(tmp_path)
    with pytest.raises(ParameterError, match="not found"):
        load_params(tmp_path / "nope.toml")


def test_air_gap_option_via_replace_switches_x0():
    # Params.replace(options=...) must keep amb.air_gap consistent with the air_gap reading
    p = load_params()
    q = p.replace(options=p.options.replace(air_gap="text"))
    assert q.amb.air_gap == pytest.approx(1.25e-4)
    assert q.replace(options=q.options.replace(air_gap="table1")).amb.air_gap == pytest.approx(2.5e-4)
    # an explicit x0 given together with the option wins
    r = p.replace(options__air_gap="text", amb__air_gap=2e-4)
    assert r.amb.air_gap == pytest.approx(2e-4)


def test_default_parameter_file_is_package_data(repo_root):
    """A wheel install failed with ".../site-packages/data/params/paper.toml: parameter file not found":
    the default file lives in the package now and pyproject ships it (.ci/run installs a wheel)."""
    import importlib.resources
    import tomllib

    packaged = importlib.resources.files("amb_validate.model").joinpath("paper.toml")
    assert packaged.is_file() and DEFAULT_PARAMS_FILE == Path(str(packaged))
    package_data = tomllib.loads((repo_root / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    assert "model/paper.toml" in package_data["amb_validate"]
    assert load_params().source_file == str(DEFAULT_PARAMS_FILE)
