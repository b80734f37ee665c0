"""ISO 14839-2/-3 zones and the API separation margin (amb_validate.stability.zones): hand-made cases on
and beside every boundary, the package data file's content and honesty notes, the formula of API 617."""

from pathlib import Path

import pytest

from amb_validate.errors import ParameterError
from amb_validate.stability import zones


@pytest.mark.parametrize("value, zone", [(0.0, "A"), (2.999, "A"), (3.0, "B"), (3.999, "B"), (4.0, "C"),
                                         (4.999, "C"), (5.0, "D"), (1e9, "D"), (float("inf"), "D")])
def test_iso14839_3_zone_at_each_boundary(value, zone):
    assert zones.sensitivity_zone(value) == zone


@pytest.mark.parametrize("fraction, zone", [(0.0, "A"), (0.2999, "A"), (0.3, "B"), (0.3999, "B"), (0.4, "C"),
                                            (0.4999, "C"), (0.5, "D"), (1.2, "D")])
def test_iso14839_2_zone_at_each_boundary(fraction, zone):
    c_min = 1.25e-4
    assert zones.clearance_zone(fraction * c_min, c_min) == zone


def test_iso14839_2_needs_a_clearance():
    for bad in (None, 0.0, -1.0, float("nan")):
        with pytest.raises(ParameterError, match="ISO 14839-2 needs the touchdown clearance"):
            zones.clearance_zone(1e-5, bad)


def test_zone_file_is_package_data_with_its_sources():
    text = zones.ZONES_FILE.read_text(encoding="utf-8")
    assert "could NOT be confirmed" in text
    s3, s2 = zones.sensitivity_limits(), zones.clearance_limits()
    assert s3.boundaries == (3.0, 4.0, 5.0) and s2.boundaries == (0.3, 0.4, 0.5)
    for lim in (s3, s2):
        assert "not confirmed" in lim.status and lim.source
    # the dB values as commonly cited are the ratios rounded
    assert [round(float(v), 1) for v in zones.to_db(s3.boundaries)] == [9.5, 12.0, 14.0]


def test_api_separation_margin_formula():
    """API 617: AF < 2.5 none; otherwise below min(16, 17(1 − 1/(AF − 1.5))), above min(26, 10 + that)."""
    assert zones.required_separation_margin(2.4, above=False) == 0.0
    assert zones.required_separation_margin(5.0, above=False) == pytest.approx(17 * (1 - 1 / 3.5))
    assert zones.required_separation_margin(5.0, above=True) == pytest.approx(10 + 17 * (1 - 1 / 3.5))
    assert zones.required_separation_margin(100.0, above=False) == 16.0
    assert zones.required_separation_margin(100.0, above=True) == 26.0
    sm = zones.separation_margin(10000.0, 8000.0, 5.0)
    assert sm["margin_percent"] == pytest.approx(20.0) and sm["ok"] and sm["position"] == "below"
    assert not zones.separation_margin(10000.0, 10500.0, 5.0)["ok"]


def _circle_record(radius, offset, n_rev=20, fs=20000.0, rpm=12000.0):
    import numpy as np
    import xarray as xr

    t = np.arange(int(n_rev * 60 / rpm * fs)) / fs
    phi = rpm / 60 * 2 * np.pi * t
    d = np.zeros((t.size, 2, 2))
    for i in range(2):
        d[:, i, 0] = offset[0] + radius * np.cos(phi)
        d[:, i, 1] = offset[1] + radius * np.sin(phi)
    return xr.Dataset({"displacement": (("time", "plane", "axis"), d, {"units": "m"}),
                       "rotor_angle": ("time", phi)},
                      coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                      attrs={"sample_rate": fs, "speed_rpm": rpm, "kind": "measured"})


def test_clearance_evaluation_of_a_hand_made_orbit():
    """Circle of radius 20 µm about (30, 40) µm: D_max = 50 + 20 = 70 µm from the centre, S_max = 20 µm."""
    ev = zones.clearance_evaluation(_circle_record(20e-6, (30e-6, 40e-6)), 125e-6, source="test")
    left = ev["planes"]["left"]
    assert left["d_max_m"] == pytest.approx(70e-6, rel=1e-4)
    assert left["s_max_m"] == pytest.approx(20e-6, rel=1e-4)
    assert left["zone"] == "D" and left["zone_about_mean"] == "A"  # 0.56 and 0.16 C_min


def test_compare_reports_iso14839_2_with_the_rig_clearance(tmp_path):
    from amb_validate.compare import compare

    rec = _circle_record(10e-6, (0.0, 0.0))
    cmp = compare(rec, c_min=30e-6, c_min_source="rig file x: touchdown_clearance")
    ev = cmp.iso14839_2["measured"]
    assert ev["planes"]["left"]["zone"] == "B"  # 10/30 = 0.33 C_min
    assert "ISO 14839-2" in cmp.table() and "rig file x" in cmp.table()
    again = type(cmp).from_json(cmp.to_json())
    assert again.iso14839_2["measured"]["planes"]["right"]["zone"] == ev["planes"]["right"]["zone"]


def test_c_min_from_the_rig_file_else_the_model(tmp_path):
    from amb_validate.calibration import load_rig
    from amb_validate.compare.files import touchdown_clearance
    from amb_validate.model.params import load_params

    text = (Path(__file__).parents[1] / "data" / "rigs" / "example_rig.toml").read_text()
    rig = load_rig_text(tmp_path, text.replace('touchdown_clearance = { value = 0.125, unit = "mm" }',
                                               'touchdown_clearance = { value = 0.2, unit = "mm" }'))
    assert rig.touchdown_clearance == pytest.approx(2e-4)
    rec = _circle_record(1e-6, (0, 0)).assign_attrs(calibration=rig.to_json())
    c, src = touchdown_clearance(rec)
    assert c == pytest.approx(2e-4) and "touchdown_clearance" in src
    c, src = touchdown_clearance(_circle_record(1e-6, (0, 0)))
    assert c == load_params().rotor.backup_clearance and "backup_clearance" in src
    bad = text.replace('touchdown_clearance = { value = 0.125, unit = "mm" }', 'touchdown_clearance = { value = 0, unit = "mm" }')
    from amb_validate.errors import RigError
    with pytest.raises(RigError, match="touchdown_clearance"):
        load_rig_text(tmp_path, bad)


def load_rig_text(tmp_path, text):
    from amb_validate.calibration import load_rig

    path = tmp_path / "r.rig.toml"
    path.write_text(text)
    return load_rig(path)


def test_compare_without_a_clearance_warns_and_goes_on():
    from amb_validate.compare import compare
    from amb_validate.errors import DataQualityWarning

    with pytest.warns(DataQualityWarning, match="ISO 14839-2 needs the touchdown clearance"):
        cmp = compare(_circle_record(10e-6, (0.0, 0.0)), c_min=0.0, c_min_source="rig file r.toml")
    assert cmp.iso14839_2 is None and "ISO 14839-2" not in cmp.table()
