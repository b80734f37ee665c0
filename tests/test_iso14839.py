"""ISO 14839-2/-3 zones and the API separation margin (amb_validate.stability.zones): hand-made cases on
and beside every boundary, the package data file's content and honesty notes, the formula of API 617."""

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
