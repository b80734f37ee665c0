"""load_rig: the example file, SI conversion, and one clear RigError per kind of mistake."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import pytest

from amb_validate.calibration import load_rig
from amb_validate.errors import InputError, RigError

EXAMPLE = Path(__file__).resolve().parents[1] / "data" / "rigs" / "example_rig.toml"


def probe_block(channel, plane, axis, angle_deg=None, extra=""):
    angle = f'angle = {{ value = {angle_deg}, unit = "deg" }}\n' if angle_deg is not None else ""
    return (
        "[[probe]]\n"
        f'channel = "{channel}"\nplane = "{plane}"\naxis = "{axis}"\n{angle}'
        'sensitivity = { value = 20, unit = "mV/um" }\n'
        'zero_gap_voltage = { value = 2.5, unit = "V" }\n'
        f"sign = 1\n{extra}\n"
    )


def pair(plane="left", ax=45, ay=-45):
    return probe_block(f"D/{plane}_x", plane, "x", ax) + probe_block(f"D/{plane}_y", plane, "y", ay)


def write(tmp_path, text, name="rig.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_example_rig_loads_in_si_units():
    rig = load_rig(EXAMPLE)
    assert rig.planes == ("left", "right")
    p = rig.probe("left", "x")
    assert p.sensitivity == pytest.approx(2e4, rel=1e-15)  # 20 mV/um = 2e4 V/m
    assert p.zero_gap_voltage == 2.5
    assert p.angle == pytest.approx(math.pi / 4, rel=1e-15)
    # ±100 um at 20 mV/um around 2.5 V -> 0.5 .. 4.5 V, the same window the y probe gives in volts
    assert p.linear_range == pytest.approx((0.5, 4.5), rel=1e-12)
    assert rig.probe("left", "y").linear_range == (0.5, 4.5)
    assert rig.daq.input_range == 10.4 and rig.daq.adc_bits == 16
    assert rig.keyphasor.channel == "Keyphasor/kp" and rig.keyphasor.min_interval == pytest.approx(1e-3)
    assert rig.sha256 == hashlib.sha256(EXAMPLE.read_bytes()).hexdigest()
    assert Path(rig.path).is_absolute()


def test_default_angles_are_the_rotor_axes(tmp_path):
    rig = load_rig(write(tmp_path, probe_block("a", "left", "x") + probe_block("b", "left", "y")))
    assert rig.probe("left", "x").angle == 0.0
    assert rig.probe("left", "y").angle == pytest.approx(math.pi / 2)
    assert rig.keyphasor is None
    assert rig.daq.input_range == 10.4  # NI-9215 default


def test_rig_frozen(tmp_path):
    rig = load_rig(write(tmp_path, pair()))
    with pytest.raises(Exception):
        rig.probes[0].sensitivity = 1.0


def assert_rig_error(tmp_path, text, *fragments):
    path = write(tmp_path, text)
    with pytest.raises(RigError) as info:
        load_rig(path)
    message = str(info.value)
    assert str(path) in message, message
    assert "\n" not in message
    for fragment in fragments:
        assert fragment in message, message
    assert isinstance(info.value, InputError)


def test_missing_sensitivity_with_a_zero_gap_voltage_says_what_a_displacement_channel_needs(tmp_path):
    text = pair().replace('sensitivity = { value = 20, unit = "mV/um" }\n', "", 1)
    assert_rig_error(tmp_path, text, "probe[0].zero_gap_voltage", "displacement channel", "zero_offset")
    text = pair().replace('sensitivity = { value = 20, unit = "mV/um" }\n', 'unit = "mV"\n', 1)
    assert_rig_error(tmp_path, text, "probe[0].sensitivity", "missing")


def test_missing_sign(tmp_path):
    assert_rig_error(tmp_path, pair().replace("sign = 1\n", "", 1), "probe[0].sign", "missing")


def test_wrong_unit_names_key(tmp_path):
    text = pair().replace('unit = "mV/um"', 'unit = "mm"', 1)
    assert_rig_error(tmp_path, text, "probe[0].sensitivity", "length", "sensitivity")


def test_unknown_unit(tmp_path):
    text = pair().replace('zero_gap_voltage = { value = 2.5, unit = "V" }', 'zero_gap_voltage = { value = 2.5, unit = "Volt" }', 1)
    assert_rig_error(tmp_path, text, "probe[0].zero_gap_voltage", "unknown unit")


def test_bare_number_without_unit(tmp_path):
    text = pair().replace('zero_gap_voltage = { value = 2.5, unit = "V" }', "zero_gap_voltage = 2.5", 1)
    assert_rig_error(tmp_path, text, "probe[0].zero_gap_voltage")


def test_two_probes_in_one_slot(tmp_path):
    text = pair() + probe_block("D/other", "left", "x", 45)
    assert_rig_error(tmp_path, text, "probe[2]", "'left'", "'x'", "probe[0]")


def test_same_channel_twice(tmp_path):
    text = pair("left") + pair("right").replace("D/right_y", "D/left_y")
    assert_rig_error(tmp_path, text, "'D/left_y'", "already used")


def test_unknown_plane(tmp_path):
    assert_rig_error(tmp_path, pair().replace('plane = "left"', 'plane = "middle"', 1), "probe[0].plane", "'middle'")


def test_unknown_axis(tmp_path):
    assert_rig_error(tmp_path, pair().replace('axis = "x"', 'axis = "z"', 1), "probe[0].axis", "'z'")


def test_plane_with_one_probe(tmp_path):
    assert_rig_error(tmp_path, probe_block("a", "left", "x"), "only", "two probes")


def test_non_orthogonal_pair_refused_by_default(tmp_path):
    assert_rig_error(tmp_path, pair(ax=45, ay=100), "from orthogonal", "max_non_orthogonality")


def test_non_orthogonal_pair_accepted_when_declared(tmp_path):
    text = 'max_non_orthogonality = { value = 40, unit = "deg" }\n' + pair(ax=0, ay=60)
    rig = load_rig(write(tmp_path, text))
    assert rig.probe("left", "y").angle == pytest.approx(math.pi / 3)


def test_parallel_pair_always_refused(tmp_path):
    text = 'max_non_orthogonality = { value = 89, unit = "deg" }\n' + pair(ax=45, ay=225)
    assert_rig_error(tmp_path, text, "parallel")


def test_bad_sign(tmp_path):
    assert_rig_error(tmp_path, pair().replace("sign = 1", "sign = 2", 1), "probe[0].sign", "+1 or -1")


def test_negative_sensitivity(tmp_path):
    assert_rig_error(tmp_path, pair().replace("value = 20,", "value = -20,", 1), "probe[0].sensitivity", "> 0")


def test_typo_key_is_refused(tmp_path):
    text = pair().replace("sensitivity =", "sensitivty =", 1)
    assert_rig_error(tmp_path, text, "probe[0]", "sensitivty")


def test_bad_linear_range(tmp_path):
    text = pair().replace("sign = 1\n", 'sign = 1\nlinear_range = { min = 100, max = -100, unit = "um" }\n', 1)
    assert_rig_error(tmp_path, text, "probe[0].linear_range", "min must be < max")
    text = pair().replace("sign = 1\n", 'sign = 1\nlinear_range = { min = 1, max = 2, unit = "deg" }\n', 1)
    assert_rig_error(tmp_path, text, "probe[0].linear_range.min", "angle")


def test_no_probes(tmp_path):
    assert_rig_error(tmp_path, 'name = "empty"\n', "probe", "missing")


def test_keyphasor_without_channel(tmp_path):
    assert_rig_error(tmp_path, pair() + '[keyphasor]\nedge = "rising"\n', "keyphasor.channel", "missing")


def test_keyphasor_bad_edge(tmp_path):
    assert_rig_error(tmp_path, pair() + '[keyphasor]\nchannel = "K"\nedge = "up"\n', "keyphasor.edge")


def test_daq_range_wrong_unit(tmp_path):
    assert_rig_error(tmp_path, '[daq]\ninput_range = { value = 10.4, unit = "A" }\n' + pair(), "daq.input_range", "current")


def test_invalid_toml(tmp_path):
    assert_rig_error(tmp_path, "this is = = not toml", "not a valid TOML")


def test_missing_file(tmp_path):
    with pytest.raises(RigError, match="not found"):
        load_rig(tmp_path / "nope.toml")


# --- values that used to crash or pass (issue 9 C4) and every accepted unit (issue 9 G) ----------


@pytest.mark.parametrize("bits", [1024, 33, 1])
def test_adc_bits_outside_what_a_converter_has_is_refused(tmp_path, bits):
    """adc_bits >= 1024 was an OverflowError traceback in 2.0**adc_bits."""
    assert_rig_error(tmp_path, f"[daq]\nadc_bits = {bits}\n" + pair(), "daq.adc_bits", "2..32")


def test_sign_must_be_an_integer(tmp_path):
    """sign = 1.0 used to pass (1.0 == 1): a float sign is a typo like sign = 2."""
    assert_rig_error(tmp_path, pair().replace("sign = 1", "sign = 1.0", 1), "probe[0].sign", "+1 or -1")


def test_quoted_or_boolean_numbers_are_refused(tmp_path):
    text = pair().replace("value = 20, unit", 'value = "20", unit', 1)
    assert_rig_error(tmp_path, text, "probe[0].sensitivity", "not a number")
    text = pair().replace("value = 2.5, unit", "value = true, unit", 1)
    assert_rig_error(tmp_path, text, "probe[0].zero_gap_voltage", "not a number")


def test_unknown_key_inside_a_quantity_is_refused(tmp_path):
    text = pair().replace('unit = "mV/um" }', 'unit = "mV/um", scale = 2 }', 1)
    assert_rig_error(tmp_path, text, "probe[0].sensitivity", "unknown key(s) scale")


#: (unit as typed, value, SI value worked out by hand)
SENSITIVITY_UNITS = [("V/m", 20000.0, 2.0e4), ("mV/um", 20.0, 2.0e4), ("mV/µm", 20.0, 2.0e4),
                     ("V/mm", 20.0, 2.0e4), ("V/mm", 0.5, 500.0), ("mV/um", 7.87, 7870.0)]


@pytest.mark.parametrize("unit, value, si", SENSITIVITY_UNITS)
def test_every_sensitivity_unit_converts_with_its_hand_computed_factor(tmp_path, unit, value, si):
    """1 mV/um = 1e-3 V / 1e-6 m = 1000 V/m; 1 V/mm = 1 V / 1e-3 m = 1000 V/m (a wrong V/mm factor used to
    pass every test)."""
    text = pair().replace('value = 20, unit = "mV/um"', f'value = {value}, unit = "{unit}"')
    rig = load_rig(write(tmp_path, text))
    assert [p.sensitivity for p in rig.probes] == [pytest.approx(si, rel=1e-12)] * 2


@pytest.mark.parametrize("unit, value, si", [("V", 2.5, 2.5), ("mV", 2500.0, 2.5), ("mV", 1.0, 1e-3)])
def test_every_voltage_unit_converts(tmp_path, unit, value, si):
    text = pair().replace('zero_gap_voltage = { value = 2.5, unit = "V" }',
                          f'zero_gap_voltage = {{ value = {value}, unit = "{unit}" }}')
    text = f'[daq]\ninput_range = {{ value = {4 * value}, unit = "{unit}" }}\n' + text
    text += f'[keyphasor]\nchannel = "K"\nthreshold = {{ value = {value}, unit = "{unit}" }}\n'
    rig = load_rig(write(tmp_path, text))
    assert rig.probes[0].zero_gap_voltage == pytest.approx(si, rel=1e-12)
    assert rig.daq.input_range == pytest.approx(4 * si, rel=1e-12)
    assert rig.keyphasor.threshold == pytest.approx(si, rel=1e-12)


@pytest.mark.parametrize("unit, x_deg, expected_rad", [("deg", 45, math.pi / 4), ("rad", 0.5, 0.5)])
def test_every_angle_unit_converts(tmp_path, unit, x_deg, expected_rad):
    text = (probe_block("D/x", "left", "x").replace("sign = 1\n", f'sign = 1\nangle = {{ value = {x_deg}, unit = "{unit}" }}\n')
            + probe_block("D/y", "left", "y").replace(
                "sign = 1\n", f'sign = 1\nangle = {{ value = {x_deg + (90 if unit == "deg" else math.pi / 2)}, unit = "{unit}" }}\n'))
    rig = load_rig(write(tmp_path, text))
    assert rig.probes[0].angle == pytest.approx(expected_rad, rel=1e-12)


@pytest.mark.parametrize("unit, lo, hi, volts", [
    ("um", -100, 100, (0.5, 4.5)),      # 2.5 V -+ 20 mV/um x 100 um
    ("mm", -0.1, 0.1, (0.5, 4.5)),
    ("m", -1e-4, 1e-4, (0.5, 4.5)),
    ("V", 0.5, 4.5, (0.5, 4.5)),
    ("mV", 500, 4500, (0.5, 4.5)),
])
def test_every_linear_range_unit_converts(tmp_path, unit, lo, hi, volts):
    text = pair().replace("sign = 1\n", f'sign = 1\nlinear_range = {{ min = {lo}, max = {hi}, unit = "{unit}" }}\n', 1)
    rig = load_rig(write(tmp_path, text))
    assert rig.probes[0].linear_range == pytest.approx(volts, rel=1e-12)


@pytest.mark.parametrize("unit, value, si", [("s", 0.001, 1e-3), ("ms", 1.0, 1e-3), ("us", 250.0, 2.5e-4)])
def test_every_time_unit_converts(tmp_path, unit, value, si):
    text = pair() + f'[keyphasor]\nchannel = "K"\nmin_interval = {{ value = {value}, unit = "{unit}" }}\n'
    assert load_rig(write(tmp_path, text)).keyphasor.min_interval == pytest.approx(si, rel=1e-12)
