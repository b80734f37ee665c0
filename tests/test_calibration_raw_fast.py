"""read_displacement's fast path (calibration straight from the raw int16 codes) against the volts path.

Two implementations agreeing: for the same file, ``read_displacement(path, rig)`` (raw codes, scale
folded into the probe rotation, flags computed on the codes) must give what
``to_displacement(read(path), rig)`` gives (npTDMS scales the codes to float volts first):

* displacement within the rounding of the two orders of arithmetic (a few ulps of
  ``|k| (|V| + |V0| + |intercept|)`` per term, k the rotation coefficient [m/V]);
* the quality-flags dict, every other variable, coordinate and attr identical, and the same warnings.

Files: TDMS files written here with nptdms.TdmsWriter (int16 codes, NI linear scaling; clipped codes,
a flat run at a channel's extreme, a dead channel, negative slope, nonzero intercept), and the bundled
``data/recordings/rig12k_blocks.tdms`` (a two-step linear NI scale chain) with
``data/rigs/emulator_rig.toml``.  A scaling that is not linear must take the normal (scaled) read.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

nptdms = pytest.importorskip("nptdms")

from amb_validate import calibration  # noqa: E402
from amb_validate.calibration import load_rig, read_displacement, to_displacement  # noqa: E402
from amb_validate.errors import InputError, ScalingError  # noqa: E402
from amb_validate.io import read  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
BUNDLED = REPO / "data" / "recordings" / "rig12k_blocks.tdms"
EMULATOR_RIG = REPO / "data" / "rigs" / "emulator_rig.toml"
FS = 20_000.0
N = 12_000
PROBES = ("left_x", "left_y", "right_x", "right_y")

RIG = """
name = "raw fast path test rig"
[daq]
input_range = {{ value = 10.4, unit = "V" }}
adc_bits = 16
[keyphasor]
channel = "Keyphasor/kp"
{probes}
"""
PROBE = """
[[probe]]
channel = "Displacement/{name}"
plane = "{plane}"
axis = "{axis}"
angle = {{ value = {angle}, unit = "deg" }}
sensitivity = {{ value = 20, unit = "mV/um" }}
zero_gap_voltage = {{ value = {zero}, unit = "V" }}
sign = {sign}
linear_range = {{ min = -300, max = 300, unit = "um" }}
"""


def write_rig(path: Path) -> Path:
    slots = [("left", "x", 45, 1), ("left", "y", -45, -1), ("right", "x", 0, 1), ("right", "y", 90, 1)]
    probes = "".join(PROBE.format(name=n, plane=p, axis=a, angle=ang, zero=2.5 - 0.7 * i, sign=s)
                     for i, (n, (p, a, ang, s)) in enumerate(zip(PROBES, slots)))
    path.write_text(RIG.format(probes=probes))
    return path


def ni_linear(slope: float, intercept: float) -> dict:
    return {
        "NI_Number_Of_Scales": 2,
        "NI_Scale[1]_Scale_Type": "Linear",
        "NI_Scale[1]_Linear_Slope": slope,
        "NI_Scale[1]_Linear_Y_Intercept": intercept,
        "NI_Scaling_Status": "unscaled",
    }


def write_codes(path: Path, codes: dict[str, np.ndarray], scaling: dict) -> Path:
    base = {"wf_increment": 1.0 / FS, "wf_start_offset": 0.0, "unit_string": "V"}
    with nptdms.TdmsWriter(str(path)) as writer:
        objects = [nptdms.RootObject(properties={"speed_rpm": 6000.0})]
        for name, data in codes.items():
            group, channel = name.split("/")
            objects.append(nptdms.ChannelObject(group, channel, np.asarray(data, dtype=np.int16),
                                                properties=base | scaling))
        writer.write_segment(objects)
    return path


def recording(slope: float, intercept: float, *, dead: bool = False) -> dict[str, np.ndarray]:
    """int16 codes: orbit + noise around each probe's zero gap, clipped codes, a flat run at a channel's
    own extreme, optionally a dead (constant) channel; a keyphasor pulse train."""
    rng = np.random.default_rng(20241214)
    t = np.arange(N) / FS
    codes = {}
    for i, name in enumerate(PROBES):
        volts = (2.5 - 0.7 * i) + 1.5 * np.sin(2 * np.pi * 100.0 * t + i) + 0.02 * rng.standard_normal(N)
        codes[f"Displacement/{name}"] = np.clip(np.round((volts - intercept) / slope), -32768, 32767).astype(np.int16)
    left_x = codes["Displacement/left_x"]
    left_x[[100, 5000]] = 32767  # extreme converter codes: clipped
    left_x[[200, 7000, 7001]] = -32768
    left_y = codes["Displacement/left_y"]
    left_y[3000:3100] = left_y.max() + 7  # a driver stuck at its rail: a flat run at the channel's extreme
    left_y[9000:9005] = left_y.max()  # too short for a run, at the same extreme
    right_x = codes["Displacement/right_x"]
    right_x[4000:4050] = int(round((9.5 - intercept) / slope))  # outside the probe's linear range
    if dead:
        codes["Displacement/right_y"] = np.full(N, codes["Displacement/right_y"][0], dtype=np.int16)
    pulse = np.where(np.mod(100.0 * t, 1.0) < 0.2, 5.0, 0.0)
    codes["Keyphasor/kp"] = np.round((pulse - intercept) / slope).astype(np.int16)
    return codes


def calibrate_both(path: Path, rig):
    """(fast, volts path, fast warnings, volts-path warnings, from_codes of each read_displacement call)."""
    used = []
    inner = calibration.probes._to_displacement

    def spy(*args, **kwargs):
        used.append(kwargs["from_codes"])
        return inner(*args, **kwargs)

    with warnings.catch_warnings(record=True) as fast_warnings:
        warnings.simplefilter("always")
        fast = read_displacement(path, rig)
    with pytest.MonkeyPatch.context() as mp:  # again, to see which path is taken
        mp.setattr(calibration.probes, "_to_displacement", spy)
        read_displacement(path, rig, warn=False)
    with warnings.catch_warnings(record=True) as slow_warnings:
        warnings.simplefilter("always")
        slow = to_displacement(read(path), rig)
    assert all(w.filename == __file__ for w in fast_warnings)  # the warnings point at the caller's line
    messages = [[str(w.message) for w in ws] for ws in (fast_warnings, slow_warnings)]
    return fast, slow, messages[0], messages[1], used


def rounding_bound(rig, intercept: float) -> float:
    """Bound on |fast - slow| [m]: each side rounds a few times numbers of size |k|(|V| + |V0| + |b|)."""
    scale = 0.0
    for plane in rig.planes:
        pair = (rig.probe(plane, "x"), rig.probe(plane, "y"))
        m = rig.inverse_projection(plane)
        for row in m:
            scale = max(scale, sum(abs(c) / p.sensitivity * (11.0 + abs(p.zero_gap_voltage) + abs(intercept))
                                   for c, p in zip(row, pair)))
    return 8 * np.finfo(float).eps * scale


def assert_same(fast, slow, bound: float):
    assert json.loads(fast.attrs["quality_flags"]) == json.loads(slow.attrs["quality_flags"])
    assert fast.attrs == slow.attrs  # nothing has to differ: the output does not say how it was read
    diff = np.abs(fast["displacement"].values - slow["displacement"].values)
    assert np.isnan(diff).sum() == 0
    assert diff.max() <= bound
    assert fast["displacement"].attrs == slow["displacement"].attrs
    assert set(fast.variables) == set(slow.variables)
    for name in fast.variables:
        if name != "displacement":
            assert fast[name].equals(slow[name]), name
            assert fast[name].attrs == slow[name].attrs, name


@pytest.mark.parametrize(
    "slope, intercept, dead",
    [
        (10.0 / 32767.0, 0.0, False),  # NI-9215 style
        (-3.3e-4, 0.37, False),  # negative slope, nonzero intercept (codes ±32767: ±10.8 V, beyond the input range too)
        (3.3e-4, -0.21, True),  # a dead channel
    ],
)
def test_fast_path_equals_volts_path(tmp_path, slope, intercept, dead):
    rig = load_rig(write_rig(tmp_path / "rig.toml"))
    path = write_codes(tmp_path / "rec.tdms", recording(slope, intercept, dead=dead), ni_linear(slope, intercept))
    fast, slow, fast_warnings, slow_warnings, used = calibrate_both(path, rig)
    assert used == [True]  # the fast path was taken
    assert_same(fast, slow, rounding_bound(rig, intercept))
    assert fast_warnings == slow_warnings

    flags = json.loads(slow.attrs["quality_flags"])  # the data do trigger the flags compared above
    assert flags["Displacement/left_x"]["clipped"]["count"] == 5
    assert flags["Displacement/left_y"]["saturated"]["count"] == 100
    assert flags["Displacement/right_x"]["clipped"]["count"] == 0
    assert flags["Displacement/right_x"]["outside_linear_range"]["count"] >= 50
    assert flags["Displacement/right_y"]["constant"]["count"] == (N if dead else 0)


def test_bundled_recording_fast_path_equals_volts_path():
    rig = load_rig(EMULATOR_RIG)
    fast, slow, fast_warnings, slow_warnings, used = calibrate_both(BUNDLED, rig)
    assert used == [True]  # a two-step linear NI chain (slope 1, then the volts slope)
    assert_same(fast, slow, rounding_bound(rig, 0.0))
    assert fast_warnings == slow_warnings


def test_polynomial_scaling_takes_the_scaled_read(tmp_path):
    rig = load_rig(write_rig(tmp_path / "rig.toml"))
    slope = 3.0e-4
    scaling = {
        "NI_Number_Of_Scales": 1,
        "NI_Scale[0]_Scale_Type": "Polynomial",
        "NI_Scale[0]_Polynomial_Coefficients_Size": 3,
        "NI_Scale[0]_Polynomial_Coefficients[0]": 0.01,
        "NI_Scale[0]_Polynomial_Coefficients[1]": slope,
        "NI_Scale[0]_Polynomial_Coefficients[2]": 1e-12,
        "NI_Scaling_Status": "unscaled",
    }
    path = write_codes(tmp_path / "poly.tdms", recording(slope, 0.0), scaling)
    fast, slow, fast_warnings, slow_warnings, used = calibrate_both(path, rig)
    assert used == [False]
    assert fast.identical(slow)
    assert fast_warnings == slow_warnings


def test_unknown_scaling_fails_as_the_scaled_read(tmp_path):
    rig = load_rig(write_rig(tmp_path / "rig.toml"))
    scaling = {"NI_Number_Of_Scales": 1, "NI_Scale[0]_Scale_Type": "NoSuchScale", "NI_Scaling_Status": "unscaled"}
    path = write_codes(tmp_path / "odd.tdms", recording(3e-4, 0.0), scaling)
    with pytest.raises(ScalingError) as scaled:
        read(path)
    with pytest.raises(ScalingError) as fast:
        read_displacement(path, rig)
    assert str(fast.value) == str(scaled.value)


def test_linear_chain_follows_npTDMS_input_sources():
    two_step = {"NI_Number_Of_Scales": 2, "NI_Scale[0]_Scale_Type": "Linear", "NI_Scale[0]_Linear_Slope": 2.0,
                "NI_Scale[0]_Linear_Y_Intercept": 1.0, "NI_Scale[1]_Scale_Type": "Linear",
                "NI_Scale[1]_Linear_Slope": 3.0, "NI_Scale[1]_Linear_Y_Intercept": 0.5,
                "NI_Scale[1]_Linear_Input_Source": 0}
    assert calibration._linear_chain(two_step) == ((2.0, 1.0), (3.0, 0.5))
    assert calibration._folded(((2.0, 1.0), (3.0, 0.5))) == (6.0, 3.5)
    direct = two_step | {"NI_Scale[1]_Linear_Input_Source": 0xFFFFFFFF}  # raw data: scale 0 unused
    assert calibration._linear_chain(direct) == ((3.0, 0.5),)
    assert calibration._linear_chain(two_step | {"NI_Scaling_Status": "scaled"}) is None
    assert calibration._linear_chain(two_step | {"NI_Scale[1]_Linear_Input_Source": 1}) is None  # a loop
    assert calibration._linear_chain({k: v for k, v in two_step.items() if k != "NI_Number_Of_Scales"}) is None


def test_raw_argument_is_refused(tmp_path):
    rig = load_rig(write_rig(tmp_path / "rig.toml"))
    path = write_codes(tmp_path / "rec.tdms", recording(3e-4, 0.0), ni_linear(3e-4, 0.0))
    with pytest.raises(InputError, match="chooses raw itself"):
        read_displacement(path, rig, raw=True)


def test_lazy_export():
    import amb_validate

    assert amb_validate.read_displacement is read_displacement


def test_real_daqmx_file_fast_path_equals_volts_path(tmp_path, realdata):
    """LabVIEW/DAQmx file (``realdata`` fixture, skipped if absent): scale on DAQmx raw scaler 0."""
    names = ["First  Channel", "Second Chan", "Third Chan", "Fourth Chan"]
    slots = [("left", "x"), ("left", "y"), ("right", "x"), ("right", "y")]
    blocks = [
        f'[[probe]]\nchannel = "Layer Data/{name}"\nplane = "{plane}"\naxis = "{axis}"\n'
        'sensitivity = { value = 20, unit = "mV/um" }\nzero_gap_voltage = { value = 2.5, unit = "V" }\nsign = -1\n'
        for name, (plane, axis) in zip(names, slots)
    ]
    rig_path = tmp_path / "real_rig.toml"
    rig_path.write_text("\n".join(blocks), encoding="utf-8")
    rig = load_rig(rig_path)
    fast, slow, fast_warnings, slow_warnings, used = calibrate_both(realdata / "daqmx_interleaved_int16.tdms", rig)
    assert used == [True]
    assert_same(fast, slow, rounding_bound(rig, 0.0))
    assert fast_warnings == slow_warnings


def test_read_displacement_leaves_no_file_open(repo_root):
    """The lazy fast path kept the TDMS file open after calibrating (ResourceWarning at collection)."""
    import gc

    from amb_validate.calibration import read_displacement

    rec = repo_root / "data" / "recordings" / "rig12k_blocks.tdms"
    rig = repo_root / "data" / "rigs" / "emulator_rig.toml"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ds = read_displacement(rec, load_rig(rig), memory_budget=1)
        assert float(np.abs(ds["displacement"]).max()) > 0
        del ds
        gc.collect()
    assert not [w for w in caught if issubclass(w.category, ResourceWarning)]
