"""compare/verdict.py: tolerances checked in their own units against records whose differences are
known in closed form (tests/test_compare.py's ellipse orbits: a phase lag of 20°, a tilt of 10°, one
probe 20 % too small, a semi-minor axis 20 % too long), and the verdict re-derived here from the
differences (the worst |value| × the unit's scale, 180/π for the angles)."""

from __future__ import annotations

import math

import pytest

from amb_validate.compare import compare
from test_compare import make_record  # tests/test_compare.py: ellipse orbits with known differences


def _check(cmp, key):
    (check,) = [c for c in cmp.verdict["checks"] if c["key"] == key]
    return check


def test_phase_tolerance_is_in_degrees():
    """Simulated phases lag 20° more: phase_deg = 25 passes, 15 fails, the value is 20 [deg].  Fails when the
    error [rad] is compared with the limit [deg] (0.35 < 15)."""
    m, s = make_record(), make_record(dphase=math.radians(20), kind="simulated")
    ok = _check(compare(m, s, tolerances={"phase_deg": 25.0}), "phase_deg")
    assert ok["passed"] and ok["value"] == pytest.approx(20.0, abs=1e-6)
    bad = _check(compare(m, s, tolerances={"phase_deg": 15.0}), "phase_deg")
    assert not bad["passed"] and bad["value"] == pytest.approx(20.0, abs=1e-6)


def test_tilt_tolerance_is_in_degrees():
    """The simulated ellipses are tilted 10° more: tilt_deg = 15 passes, 5 fails, the value is 10 [deg]."""
    m, s = make_record(), make_record(tilt=math.radians(10), kind="simulated")
    ok = _check(compare(m, s, tolerances={"tilt_deg": 15.0}), "tilt_deg")
    assert ok["passed"] and ok["value"] == pytest.approx(10.0, abs=1e-6)
    assert not _check(compare(m, s, tolerances={"tilt_deg": 5.0}), "tilt_deg")["passed"]


def test_a_simulation_too_small_fails_as_one_too_large():
    """One probe simulated 20 % too small (ptp_rel = −0.2), the others 5 % too large: |−0.2| is the worst,
    so ptp_rel = 0.1 fails on that probe with the value 0.2.  Fails when the sign is not dropped (the −0.2
    then never counts and +0.05 passes)."""
    m = make_record()
    s = make_record(1.05, kind="simulated")
    s["displacement"].loc[dict(plane="left", axis="y")] = m["displacement"].sel(plane="left", axis="y") * 0.8
    check = _check(compare(m, s, tolerances={"ptp_rel": 0.1}), "ptp_rel")
    assert not check["passed"] and check["channel"] == "left.y"
    assert check["value"] == pytest.approx(0.2, rel=1e-9)


def test_semi_axes_tolerance_checks_both_axes():
    """y scaled by 1.2 about the sag on the simulated side: the semi-minor axes (along y, 12 and 8 µm, below
    the 20 and 10 µm along x even so) are 20 % long, the semi-major exact; semi_axes_rel = 0.1 fails with the
    value 0.2.  Fails when the tolerance looks at the semi-major axis only."""
    m = make_record()
    s = make_record(kind="simulated")
    s["displacement"].loc[dict(axis="y")] = m["displacement"].sel(axis="y") * 1.2 \
        - 0.2 * m["displacement"].sel(axis="y").mean("time")  # the sag kept
    cmp = compare(m, s, tolerances={"semi_axes_rel": 0.1})
    for plane in ("left", "right"):
        assert cmp.differences["semi_major_rel"][plane] == pytest.approx(0.0, abs=1e-9)
        assert cmp.differences["semi_minor_rel"][plane] == pytest.approx(0.2, rel=1e-6)
    check = _check(cmp, "semi_axes_rel")
    assert not check["passed"] and check["value"] == pytest.approx(0.2, rel=1e-6)


def test_value_equal_to_its_limit_passes():
    """A limit is inclusive: identical records (every difference 0) pass tolerances of 0; and 20° passes
    phase_deg = 20 + 1e-6 (the computed error is 20° to 1e-9)."""
    m, s = make_record(), make_record(dphase=math.radians(20), kind="simulated")
    assert _check(compare(m, s, tolerances={"phase_deg": 20.0 + 1e-6}), "phase_deg")["passed"]
    assert compare(m, m.copy(), tolerances={"amp_1x_rel": 0.0}).passed is True


def test_a_tolerance_with_no_defined_value_cannot_pass():
    """The tilt of two round orbits is undefined on every plane (NaN): the check lists them as not available
    and fails (a limit on nothing is no evidence); one defined value within the limit passes.  Reference: the
    rule stated in compare/verdict.py and docs/compare.md, on differences given by hand."""
    from types import SimpleNamespace

    from amb_validate.compare.verdict import _verdict

    chans = ["left.x", "left.y", "right.x", "right.y"]
    none = SimpleNamespace(differences={"tilt_error_rad": {"left": math.nan, "right": None}})
    (check,) = _verdict(none, {"tilt_deg": 5.0}, chans)["checks"]
    assert not check["passed"] and check["value"] is None and check["not_available"] == ["left", "right"]
    one = SimpleNamespace(differences={"tilt_error_rad": {"left": math.radians(2.0), "right": math.nan}})
    verdict = _verdict(one, {"tilt_deg": 5.0}, chans)
    assert verdict["passed"] and verdict["checks"][0]["value"] == pytest.approx(2.0)
