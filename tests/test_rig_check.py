"""``amb-validate rig check`` (amb_validate/rig_check.py): one finding per check, exit 2 on an impossible rig.

References: closed forms written out here (the static sag of eq. 5's symmetric rotor, m g / (−2K) per axis,
K from eqs. 2-5 in tests/closed_form_rotors.py), the physical limits stated in paper.toml, and the
uniform-cylinder half length sqrt(3 (J − J_z/2)/m)."""

from __future__ import annotations

import json
import math

import pytest
from click.testing import CliRunner

import closed_form_rotors as cf
from amb_validate.cli import cli
from amb_validate.rig_check import bearing_sag, check_rig


def _rig(tmp_path, rotor=cf.USER_ROTOR, model_extra="", law="stiffness_damping"):
    (tmp_path / "rotor.toml").write_text(cf.params_text(rotor, law), encoding="utf-8")
    path = tmp_path / "machine.rig.toml"
    path.write_text(cf.rig_text(model='[model]\nparams = "rotor.toml"\nblocks = false\n' + model_extra), encoding="utf-8")
    return path


def _levels(result):
    return {check: level for level, check, _ in result.findings}


def test_the_user_rotor_is_a_rig_the_model_can_run(tmp_path):
    r = check_rig(_rig(tmp_path))
    levels = _levels(r)
    assert not r.impossible
    assert levels["ranges"] == "ok" and levels["closed loop"] == "ok" and levels["clearance"] == "ok"
    # the spans outside the paper's plausible range are notes, never refusals
    assert any(lv == "note" and "bearing_half_span = 180 mm" in text for lv, _, text in r.findings)


def test_the_sag_is_the_closed_form_of_eq5(tmp_path):
    """bearing_sag against m g/(−2K) per axis of the cylindrical mode (K by hand, tests/closed_form_rotors.py)."""
    from amb_validate.model.params import load_params

    rotor = cf.USER_ROTOR
    (tmp_path / "rotor.toml").write_text(cf.params_text(rotor))
    sag = bearing_sag(load_params(tmp_path / "rotor.toml"))
    expected = rotor.sag()
    assert sag[0] == pytest.approx(expected[0], abs=1e-12) and sag[1] == pytest.approx(expected[1], rel=1e-9)
    assert sag[3] == pytest.approx(expected[1], rel=1e-9)


def test_a_heavy_rotor_on_the_papers_bearings_cannot_lift_off(tmp_path):
    """200 kg on the paper's bearing: sag m g/(−2K) = 200 * 9.81 / 2.8e6 = 0.69 mm > the 0.2 mm clearance:
    impossible (exit 2), the line names the sag and the clearance."""
    heavy = cf.with_values(cf.LARGE_ROTOR, pole_area=1.96e-4)
    expected = abs(heavy.sag()[1])
    assert expected > heavy.backup_clearance  # the reference says it cannot lift off
    path = _rig(tmp_path, heavy)
    r = check_rig(path)
    assert r.impossible and _levels(r)["clearance"] == "impossible"
    text = next(t for lv, c, t in r.findings if c == "clearance")
    assert f"{expected * 1e6:.4g} µm" in text and "cannot lift off" in text
    res = CliRunner().invoke(cli, ["rig", "check", str(path)])
    assert res.exit_code == 2 and "impossible: clearance:" in res.output


def test_an_unstable_loop_and_a_value_beyond_the_physical_limits_are_impossible(tmp_path):
    """eq. 5 below sqrt(ki/kd) (807 r/min with the paper's gains) has C > 0, a negative damping: the
    closed loop is unstable there; a 8 m bearing half span is beyond [ranges.assumed]'s 5 m."""
    path = _rig(tmp_path)
    slow = check_rig(path, rpm=500.0)
    assert slow.impossible and _levels(slow)["closed loop"] == "impossible"
    far = cf.with_values(cf.USER_ROTOR, bearing_half_span=8.0, sensor_half_span=8.1, block_half_span=8.2)
    r = check_rig(_rig(tmp_path, far))
    assert r.impossible and _levels(r)["ranges"] == "impossible"
    assert "outside its physical limits" in r.findings[0][2]
    allowed = check_rig(_rig(tmp_path, far), allow_outside_ranges=True)
    assert _levels(allowed)["ranges"] == "warning"


def test_sensor_planes_beyond_the_rotor_are_a_warning(tmp_path):
    """J − J_z/2 = 0.102 − 0.0008 kg m² on 4.9 kg: a uniform rotor reaches ±sqrt(3·0.1012/4.9) = ±249 mm; planes
    at ±600 mm are more than twice that."""
    rotor = cf.USER_ROTOR
    uniform = math.sqrt(3 * (rotor.transverse_moment - rotor.polar_moment / 2) / rotor.mass)
    assert 0.2 < uniform < 0.3
    far = cf.with_values(rotor, sensor_half_span=2.4 * uniform)
    r = check_rig(_rig(tmp_path, far))
    assert _levels(r)["sensor planes"] == "warning" and not r.impossible
    assert _levels(check_rig(_rig(tmp_path)))["sensor planes"] == "ok"


def test_the_cli_prints_one_line_per_finding_and_json(tmp_path):
    path = _rig(tmp_path)
    res = CliRunner().invoke(cli, ["rig", "check", str(path)])
    assert res.exit_code == 0, res.output
    lines = res.output.strip().splitlines()
    assert all(ln.split(":", 1)[0] in ("ok", "note", "warning", "impossible") for ln in lines)
    assert any(ln.startswith("ok: closed loop: stable at the running speed") for ln in lines)
    doc = json.loads(CliRunner().invoke(cli, ["rig", "check", str(path), "--json"]).output)
    assert doc["impossible"] is False and doc["settings"]["params"]["source"].startswith("rig file")
    pid = CliRunner().invoke(cli, ["rig", "check", str(path), "--model-option", "amb_force_law=pid_nonlinear"])
    assert pid.exit_code == 0 and "law pid_nonlinear" in pid.output


def test_a_disc_rotors_minimal_extent_counts_its_radial_inertia(tmp_path):
    """A disc-like rotor (J_z = 1.9 J): ∫ z² dm = J − J_z/2 = 0.005 kg m², so the rotor reaches at least
    sqrt(0.005/4.9) = 31.9 mm from its centre and a uniform one 55.3 mm; sensor planes at ±200 mm are then
    far beyond (a warning).  Reference: the definitions of the moments of inertia."""
    disc = cf.with_values(cf.USER_ROTOR, transverse_moment=0.1, polar_moment=0.19)
    z_min = math.sqrt((0.1 - 0.095) / 4.9)
    r = check_rig(_rig(tmp_path, disc))
    text = next(t for lv, c, t in r.findings if c == "sensor planes")
    assert f"reaches at least ±{z_min * 1e3:.4g} mm (a uniform one ±{math.sqrt(3) * z_min * 1e3:.4g} mm)" in text
    assert _levels(r)["sensor planes"] == "warning"


def test_an_orbit_that_reaches_the_touchdown_bearing_is_a_warning(tmp_path):
    """The user rotor with a large unbalance: its 1X orbit at the running speed, by hand m e ω²/(−mω² − 2K −
    2jCω) (tests/closed_form_rotors.py), plus the sag exceeds the 0.125 mm clearance at e = 150 µm (a warning:
    the rotor lifts off, its orbit reaches the touchdown bearing) and stays inside it at e = 100 µm (ok)."""
    for e_um, level in ((150.0, "warning"), (100.0, "ok")):
        rotor = cf.with_values(cf.USER_ROTOR, eccentricity=e_um * 1e-6)
        reach = abs(rotor.sag()[1]) + abs(rotor.steady_amplitude(rotor.eccentricity))
        assert (reach >= rotor.backup_clearance) == (level == "warning")  # the closed form decides
        assert abs(rotor.sag()[1]) < rotor.backup_clearance
        r = check_rig(_rig(tmp_path, rotor))
        assert _levels(r)["clearance"] == level, r.lines()
        if level == "warning":
            assert "the orbit reaches the touchdown bearing" in next(t for lv, c, t in r.findings if c == "clearance")
