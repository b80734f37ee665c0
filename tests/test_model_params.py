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


def test_assumption_outside_its_plausible_range_is_a_note_not_a_refusal(tmp_path):
    """Issue 22: an [assumed] range is the paper's guess for a value it does not print, not a limit.
    Reference: the file's own numbers (180 mm > the range's 150 mm; 8 m > the physical 5 m of
    [ranges.assumed]); a note names the key and the range, and only the physical limit refuses."""
    from amb_validate.model.params import outside_ranges, plausibility_notes

    path = _edited(tmp_path, r"^value = 100\.0$", "value = 180.0")  # bearing half span
    p = load_params(path)
    assert p.rotor.bearing_half_span == pytest.approx(0.18)
    assert outside_ranges(p) == []
    (note,) = plausibility_notes(p)
    assert note.startswith("assumed.bearing_half_span = 180 mm is outside the paper's plausible range [60, 150] mm")
    assert plausibility_notes(load_params()) == []
    far = _edited(tmp_path, r"^value = 100\.0$", "value = 8000.0")
    with pytest.raises(ParameterError, match=r"assumed\.bearing_half_span = 8000 mm is outside its physical limits"):
        load_params(far)


def test_an_assumption_without_a_range_is_the_files_own_value(tmp_path):
    """A measured value needs no guessed range: ``range`` may be left out; the note then still names the
    paper's range (reference: the bundled file's [60, 150] mm), the physical limits still apply."""
    from amb_validate.model.params import plausibility_notes

    path = _edited(tmp_path, r"^value = 100\.0\nunit = \"mm\"\nrange = \[60\.0, 150\.0\]$",
                   'value = 40.0\nunit = "mm"')
    p = load_params(path)
    assert p.rotor.bearing_half_span == pytest.approx(0.04)
    assert "the paper's plausible range [60, 150] mm" in plausibility_notes(p)[0]
    own = _edited(tmp_path, r"^range = \[60\.0, 150\.0\]$", "range = [20.0, 50.0]")  # bearing span's own range
    q = load_params(own).replace(rotor__bearing_half_span=0.18)
    assert "the plausible range its file states [20, 50] mm" in plausibility_notes(q)[0]


def test_overlapping_holes_stay_refused(tmp_path):
    path = _edited(tmp_path, r"^value = 20\.0$", "value = 5.0")  # hole pitch radius: holes would overlap
    with pytest.raises(ParameterError, match=r"hole_angles_left: holes 1 and 2 .* overlap"):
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


# --- values that used to be accepted or to crash (issue 9 C4) -------------------------------------


@pytest.mark.parametrize("pattern, replacement, message", [
    # a scalar where a list belongs was "'float' object is not iterable" (a traceback)
    (r"^value = \[0\.0, 0\.0, 0\.0, 0\.0\]$", "value = 0.0", r"initial_rotor_displacement must be a list of 4"),
    (r"^value = \[0\.0, 90\.0, 180\.0, 270\.0\]$", "value = 90.0", r"hole_angles_left must be a list of blocks_per_end"),
    # a list where one number belongs went into the kernels as a list
    (r"^value = 2\.0$", "value = [2.0, 2.0]", r"current_limit must be one number"),
    # `true` ran as 1 kg, "2.14" was accepted
    (r'rotor_mass = \{ value = 2.14,', "rotor_mass = { value = true,", r"table2\.rotor_mass: True is not a number"),
    (r'rotor_mass = \{ value = 2.14,', 'rotor_mass = { value = "2.14",', r"table2\.rotor_mass: '2\.14' is not a number"),
    (r'journal_radius = \{ value = 5.875,', "journal_radius = { value = 0,", r"table2\.journal_radius must be positive"),
    (r'journal_radius = \{ value = 5.875,', "journal_radius = { value = -5.875,", r"journal_radius must be positive"),
    (r'^kp = \{ value = 2.3,', "kp = { value = -2.3,", r"table1\.kp must be positive"),
    (r'^kd = \{ value = 1.4e-3,', "kd = { value = -1.4e-3,", r"table1\.kd must not be negative"),
    (r'unbalance_eccentricity = \{ value = 0.008,', "unbalance_eccentricity = { value = -0.008,",
     r"unbalance_eccentricity must not be negative"),
    (r'^speed = \{ value = 12000,', "speed = { value = 0,", r"text\.speed must be positive"),
    # unknown keys: in a table and inside a quantity (the rig reader refuses them, this one ignored them)
    (r"^\[table2\]$", "[table2]\nrotor_inertia = { value = 1, unit = \"kg\" }", r"unknown key\(s\) table2\.rotor_inertia"),
    (r'rotor_mass = \{ value = 2.14, unit = "kg"', 'rotor_mass = { value = 2.14, unit = "kg", unti = "g"',
     r"table2\.rotor_mass: unknown key\(s\) unti in the quantity"),
    (r"^\[assumed.backup_clearance\]$", "[assumed.backup_clearence]", r"unknown assumption\(s\) \[assumed\.backup_clearence\]"),
    (r'^reason = "Only used by', 'valeu = 3\nreason = "Only used by', r"\[assumed\.current_limit\] has unknown key\(s\) valeu"),
])
def test_bad_values_are_one_error_naming_file_and_key(tmp_path, pattern, replacement, message):
    path = _edited(tmp_path, pattern, replacement)
    with pytest.raises(ParameterError, match=r"params\.toml: .*" + message):
        load_params(path)


def test_holes_at_one_angle_overlap_and_are_refused(tmp_path):
    """Four holes at 0 deg (four blocks in one hole, blind to each other) used to run."""
    path = _edited(tmp_path, r"^value = \[0\.0, 90\.0, 180\.0, 270\.0\]$", "value = [0.0, 0.0, 0.0, 0.0]")
    with pytest.raises(ParameterError, match=r"hole_angles_left: holes 1 and 2 \(0 and 0 deg\) overlap"):
        load_params(path)


@pytest.mark.parametrize("spacing_deg, ok", [(60.0, True), (59.0, False)])
def test_hole_overlap_threshold_is_two_hole_radii(tmp_path, spacing_deg, ok):
    """Closed form: centres 2 r_p sin(d/2) apart must be >= 2 R_h; with r_p = 20 mm and R_h = 10 mm the
    holes touch at d = 60 deg (2 * 20 * sin 30 deg = 20 mm)."""
    angles = [0.0, spacing_deg, 180.0, 270.0]
    path = _edited(tmp_path, r"^value = \[0\.0, 90\.0, 180\.0, 270\.0\]$", f"value = {angles}")
    if ok:
        assert load_params(path).blocks.hole_angles_left[1] == pytest.approx(math.radians(spacing_deg))
    else:
        with pytest.raises(ParameterError, match="overlap"):
            load_params(path)


def edited_params(tmp_path, old, new):
    """The default parameter file with the first ``old`` (plain text) replaced by ``new``."""
    return _edited(tmp_path, re.escape(old), new.replace("\\", "\\\\"))


def test_misspelt_options_section_is_refused(tmp_path):
    # "[option]" used to be ignored: the model silently ran with the default amb_force_law
    path = edited_params(tmp_path, "[options]\n", "[option]\n")
    with pytest.raises(ParameterError, match=r"unknown section\(s\) \[option\]"):
        load_params(path)


def test_option_errors_in_the_file_name_the_file(tmp_path):
    path = edited_params(tmp_path, 'holes_rotate = true', 'holes_rotat = true')
    with pytest.raises(ParameterError, match=r"params\.toml: \[options\]: unknown model option\(s\) holes_rotat"):
        load_params(path)


def test_unknown_cli_option_says_model_option():
    with pytest.raises(ParameterError, match=r"unknown model option\(s\) nonsense"):
        load_params(options={"nonsense": 1})


def test_non_numeric_assumption_is_not_called_out_of_range(tmp_path):
    path = edited_params(tmp_path, "value = 100.0\n", 'value = "abc"\n')
    with pytest.raises(ParameterError, match="'abc' is not a number"):
        load_params(path)


@pytest.mark.parametrize("bad_range", ["5", "[1.0, 2.0, 3.0]", '["a", "b"]', "[150.0, 60.0]"])
def test_malformed_assumption_range_is_one_clear_error(tmp_path, bad_range):
    # "range = 5" used to be a TypeError traceback (cannot unpack)
    path = edited_params(tmp_path, "range = [60.0, 150.0]", f"range = {bad_range}")
    with pytest.raises(ParameterError, match=r"range must be \[low, high\]"):
        load_params(path)


def test_a_touchdown_clearance_beyond_the_air_gap_is_refused_even_when_ranges_are_allowed():
    """A touchdown bearing's radial clearance larger than the magnet's air gap (0.25 mm, table 1) would let the
    rotor hit the poles before the touchdown bearing catches it: physically impossible, so refused with
    --allow-outside-ranges too; a clearance equal to the gap is the limit and passes (the geometry, by hand)."""
    p = load_params()
    assert p.amb.air_gap == pytest.approx(0.25e-3)
    for allow in (False, True):
        with pytest.raises(ParameterError, match="backup_clearance 0.3 mm must not exceed the air gap 0.25 mm"):
            p.replace(rotor__backup_clearance=0.3e-3, allow_outside_ranges=allow)
    assert p.replace(rotor__backup_clearance=0.25e-3).rotor.backup_clearance == 0.25e-3
