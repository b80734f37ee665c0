"""to_displacement: rotation into the rotor frame against closed form, sign convention, quality flags,
channel/time-base errors, keyphasor and speed, provenance.  Raw Datasets are built in memory here
(the layout of DESIGN.md "Raw data"); end-to-end tests through the TDMS reader are in
test_calibration_tdms.py.
"""

from __future__ import annotations

import json
import math
import re
import warnings

import numpy as np
import pytest
import xarray as xr
from hypothesis import given, settings
from hypothesis import strategies as st

from amb_validate.calibration import (Daq, Keyphasor, Probe, Rig, channel_flags, file_info, load_rig, quality_flags,
                                      to_displacement)
from amb_validate.errors import ChannelError, DataQualityWarning, InputError, RigError
from amb_validate.io import read

FS = 10_000.0
SOURCE = "/data/run_001.tdms"


def raw_dataset(channels: dict, fs=FS, attrs=None, channel_attrs=None):
    n = len(next(iter(channels.values())))
    time = np.arange(n) / fs
    data_vars = {
        name: ("time", np.asarray(v), {"units": "V", "sample_rate": fs, **(channel_attrs or {}).get(name, {})})
        for name, v in channels.items()
    }
    return xr.Dataset(
        data_vars,
        coords={"time": ("time", time, {"units": "s"})},
        attrs={"source_file": SOURCE, "format": "tdms", "file_status": "complete", **(attrs or {})},
    )


def probe(channel, plane, axis, angle_deg, *, sens=2e4, v0=2.5, sign=1, linear=None):
    return Probe(channel, plane, axis, math.radians(angle_deg), sens, v0, sign, linear)


def probe_volts(p: Probe, x, y):
    """Closed-form probe output for a shaft at (x, y): V = V0 + sign*S*(u . r)."""
    ux, uy = p.direction
    return p.zero_gap_voltage + p.sign * p.sensitivity * (ux * x + uy * y)


def orbit(n=2000, radius=40e-6, f=200.0, centre=(-5e-6, 3e-6)):
    t = np.arange(n) / FS
    return centre[0] + radius * np.cos(2 * np.pi * f * t), centre[1] + radius * np.sin(2 * np.pi * f * t)


PAIRS = {
    "plus_minus_45": (45.0, -45.0),
    "45_135": (45.0, 135.0),
    "axes": (0.0, 90.0),
    "swapped_y_then_x": (90.0, 0.0),
    "non_orthogonal_0_60": (0.0, 60.0),
}


@pytest.mark.parametrize("angles", PAIRS.values(), ids=PAIRS.keys())
def test_circular_orbit_recovered_exactly(angles):
    """Two planes with different orbits, probes with different signs/sensitivities/zero-gap voltages."""
    ax, ay = angles
    probes = (
        probe("L/x", "left", "x", ax, sens=2e4, v0=2.5, sign=1),
        probe("L/y", "left", "y", ay, sens=1.9e4, v0=2.4, sign=-1),
        probe("R/x", "right", "x", ax + 180.0, sens=2.1e4, v0=2.6, sign=-1),
        probe("R/y", "right", "y", ay, sens=2e4, v0=2.5, sign=1),
    )
    rig = Rig(probes=probes, max_non_orthogonality=math.radians(45))
    xl, yl = orbit()
    xr_, yr_ = orbit(radius=25e-6, f=-200.0, centre=(1e-6, -2e-6))
    volts = {
        "L/x": probe_volts(probes[0], xl, yl), "L/y": probe_volts(probes[1], xl, yl),
        "R/x": probe_volts(probes[2], xr_, yr_), "R/y": probe_volts(probes[3], xr_, yr_),
    }
    ds = to_displacement(raw_dataset(volts), rig)
    d = ds["displacement"]
    assert d.dims == ("time", "plane", "axis") and d.dtype == np.float64 and d.attrs["units"] == "m"
    assert list(ds.plane.values) == ["left", "right"] and list(ds.axis.values) == ["x", "y"]
    for plane, (x, y), radius in (("left", (xl, yl), 40e-6), ("right", (xr_, yr_), 25e-6)):
        np.testing.assert_allclose(d.sel(plane=plane, axis="x"), x, rtol=0, atol=1e-12 * radius)
        np.testing.assert_allclose(d.sel(plane=plane, axis="y"), y, rtol=0, atol=1e-12 * radius)


@settings(max_examples=60, deadline=None)
@given(
    theta_x=st.floats(-360.0, 360.0),
    gap=st.floats(10.0, 170.0),  # angle between the probes, kept away from parallel
    sign_x=st.sampled_from([1, -1]),
    sign_y=st.sampled_from([1, -1]),
    x0=st.floats(-100e-6, 100e-6),
    y0=st.floats(-100e-6, 100e-6),
)
def test_any_non_parallel_pair_is_inverted_exactly(theta_x, gap, sign_x, sign_y, x0, y0):
    """Property: for any pair of probe directions and signs, the 2x2 solve returns the shaft position
    the probe voltages were computed from (error bounded by round-off amplified by 1/sin(gap))."""
    px = probe("a", "left", "x", theta_x, sign=sign_x)
    py = probe("b", "left", "y", theta_x + gap, sign=sign_y, sens=1.7e4, v0=2.2)
    x, y = np.array([x0, -y0, 0.0]), np.array([y0, x0, 0.0])
    rig = Rig(probes=(px, py), max_non_orthogonality=math.radians(89.9))
    raw = raw_dataset({"a": probe_volts(px, x, y), "b": probe_volts(py, x, y)})
    d = to_displacement(raw, rig)["displacement"].sel(plane="left")
    # round-off of the voltages (|V| < 5 V) is eps·5 V, i.e. eps·5 V / S in metres per probe; the solve
    # amplifies it by up to 1/sin(gap); 10x margin for the few operations involved
    tol = 10 * np.finfo(float).eps * 5.0 / 1.7e4 / math.sin(math.radians(gap))
    np.testing.assert_allclose(d.sel(axis="x"), x, rtol=0, atol=tol)
    np.testing.assert_allclose(d.sel(axis="y"), y, rtol=0, atol=tol)


def test_rig_built_in_code_is_checked():
    with pytest.raises(RigError, match="needs one 'x' and one 'y'"):
        Rig(probes=(probe("a", "left", "x", 0.0),))
    with pytest.raises(RigError, match="parallel"):
        Rig(probes=(probe("a", "left", "x", 0.0), probe("b", "left", "y", 180.0)))
    with pytest.raises(RigError, match="distinct"):
        Rig(probes=(probe("a", "left", "x", 0.0), probe("b", "left", "x", 90.0)))


def test_channel_in_mm_with_a_volts_rig_is_refused_with_the_fix():
    raw = raw_dataset({"a": rest(30), "b": rest(30, 1)}, channel_attrs={"b": {"units": "mm"}})
    with pytest.raises(ChannelError, match=r"'b' is already in 'mm'.*remove sensitivity and zero_gap_voltage"):
        to_displacement(raw, rig_ab())
    raw = raw_dataset({"a": rest(30), "b": rest(30, 1)}, channel_attrs={"b": {"units": "mT"}})
    with pytest.raises(ChannelError, match=r"'b' is in 'mT', neither volts nor a length"):
        to_displacement(raw, rig_ab())


def test_sign_convention_probe_on_plus_x_side():
    """An eddy-current probe on the +x side: the gap closes and V falls as the shaft moves to +x.
    θ = 0°, sign = -1 and θ = 180°, sign = +1 describe it equally."""
    x = np.full(10, 10e-6)
    y = np.zeros(10)
    v_x = 2.5 - 2e4 * x  # 0.2 V below the zero-gap voltage
    v_y = 2.5 + 2e4 * y
    raw = raw_dataset({"a": v_x, "b": v_y})
    for angle, sign in ((0.0, -1), (180.0, 1)):
        rig = Rig(probes=(probe("a", "left", "x", angle, sign=sign), probe("b", "left", "y", 90.0)))
        d = to_displacement(raw, rig)["displacement"].sel(plane="left")
        np.testing.assert_allclose(d.sel(axis="x"), 10e-6, rtol=1e-12)
        np.testing.assert_allclose(d.sel(axis="y"), 0.0, atol=1e-18)


def test_nan_stays_nan_and_does_not_leak_across_axis_aligned_probes():
    xl, yl = orbit(n=100)
    rig_axes = Rig(probes=(probe("a", "left", "x", 0.0), probe("b", "left", "y", 90.0)))
    va, vb = probe_volts(rig_axes.probes[0], xl, yl), probe_volts(rig_axes.probes[1], xl, yl)
    vb[10:13] = np.nan
    raw = raw_dataset({"a": va, "b": vb})
    with pytest.warns(DataQualityWarning, match=r"'b': nan: 3 of 100"):
        d = to_displacement(raw, rig_axes)["displacement"].sel(plane="left")
    assert np.isnan(d.sel(axis="y")[10:13]).all() and np.isfinite(d.sel(axis="y")[13:]).all()
    assert np.isfinite(d.sel(axis="x")).all()  # x probe is independent of the y probe here
    # at ±45° both axes depend on both probes: NaN in one gives NaN in both, never a filled value
    rig45 = Rig(probes=(probe("a", "left", "x", 45.0), probe("b", "left", "y", -45.0)))
    va, vb = probe_volts(rig45.probes[0], xl, yl), probe_volts(rig45.probes[1], xl, yl)
    vb[10:13] = np.nan
    with pytest.warns(DataQualityWarning):
        ds = to_displacement(raw_dataset({"a": va, "b": vb}), rig45)
    d = ds["displacement"].sel(plane="left")
    assert np.isnan(d[10:13]).all() and np.count_nonzero(np.isnan(d)) == 6
    flags = json.loads(ds.attrs["quality_flags"])
    assert flags["b"]["nan"] == {"count": 3, "fraction": 0.03, "first": 10, "last": 12}
    assert flags["a"]["nan"]["count"] == 0


def rest(n, seed=0):
    """A probe at rest: 2.5 V with 1 mV of noise (a constant channel would be flagged "constant")."""
    return 2.5 + 1e-3 * np.random.default_rng(seed).standard_normal(n)


def rig_ab(**kw):
    return Rig(probes=(probe("a", "left", "x", 0.0, **kw), probe("b", "left", "y", 90.0, **kw)))


def test_clipping_at_daq_range_flagged_and_warned():
    n = 1000
    va = 2.5 + np.sin(np.arange(n) / 10.0)
    va[100:105] = 10.4  # the NI-9215 clips at ±10.4 V
    va[700] = -10.4
    vb = np.full(n, 2.5) + 0.01 * np.random.default_rng(0).standard_normal(n)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ds = to_displacement(raw_dataset({"a": va, "b": vb}), rig_ab())
    messages = [str(w.message) for w in caught if issubclass(w.category, DataQualityWarning)]
    clip_msgs = [m for m in messages if "clipped" in m]
    assert len(clip_msgs) == 1 and SOURCE in clip_msgs[0] and "'a'" in clip_msgs[0] and ": 6 of 1000" in clip_msgs[0]
    assert all("\n" not in m for m in messages)
    flags = json.loads(ds.attrs["quality_flags"])
    assert flags["a"]["clipped"] == {"count": 6, "fraction": 0.006, "first": 100, "last": 700}
    assert flags["b"]["clipped"]["count"] == 0
    # the clipped samples are converted as they are (flagged, not altered)
    assert ds["displacement"].sel(plane="left", axis="x")[100].item() == pytest.approx((10.4 - 2.5) / 2e4)


def test_clipping_one_step_below_range_counts_beyond_range_too():
    daq = Daq(input_range=10.4, adc_bits=16)
    v = np.array([0.0, 10.4 - 0.5 * daq.lsb, 10.4 - 3 * daq.lsb, 11.0, -10.4, -10.39])
    flags = channel_flags(v, input_range=10.4, adc_bits=16)
    assert flags["clipped"]["count"] == 3  # within one 2·10.4/65536 V step of the range, or beyond it


@pytest.mark.filterwarnings("ignore:.*beyond_air_gap")  # 10 V at 20 mV/um is 375 um: beyond the air gap too
def test_extreme_codes_flagged_from_ni_scaling():
    """slope 10/32767 (the real DAQmx files): code +32767 is 10.0 V, inside ±10.4 V, still clipped."""
    slope = 10.0 / 32767
    scale = {"NI_Number_Of_Scales": 2, "NI_Scale[1]_Scale_Type": "Linear",
             "NI_Scale[1]_Linear_Slope": slope, "NI_Scale[1]_Linear_Y_Intercept": 0.0}
    codes = np.array([0, 1000, 32767, 32767, -32768, 32766], dtype=np.int16)
    volts = codes * slope
    raw = raw_dataset({"a": volts, "b": np.full(codes.size, 2.5)}, channel_attrs={"a": scale})
    flags = quality_flags(raw, rig_ab())
    assert flags["a"]["clipped"] == {"count": 3, "fraction": 0.5, "first": 2, "last": 4}
    # the same from a raw-code Dataset (reader called with raw=True): volts are computed from the scaling
    raw_codes = raw_dataset({"a": codes, "b": np.full(codes.size, 2.5)}, channel_attrs={"a": scale})
    with pytest.warns(DataQualityWarning, match="clipped: 3 of 6"):
        ds = to_displacement(raw_codes, rig_ab())
    np.testing.assert_allclose(ds["displacement"].sel(plane="left", axis="x"), (volts - 2.5) / 2e4, rtol=1e-15)


def test_no_code_limit_guessed_for_other_scale_chains():
    """A non-linear last scale (thermocouple over a linear first step): the code -> V map is unknown,
    so the values are not compared with extreme codes (10.0 here is well inside ±10.4 V)."""
    chain = {"NI_Number_Of_Scales": 2, "NI_Scale[0]_Scale_Type": "Linear", "NI_Scale[0]_Linear_Slope": 10.0 / 32767,
             "NI_Scale[0]_Linear_Y_Intercept": 0.0, "NI_Scale[1]_Scale_Type": "Thermocouple"}
    raw = raw_dataset({"a": np.array([0.0, 10.0, 10.0]), "b": np.full(3, 2.5)}, channel_attrs={"a": chain})
    assert quality_flags(raw, rig_ab())["a"]["clipped"]["count"] == 0
    linear = {"NI_Number_Of_Scales": 2, "NI_Scale[1]_Scale_Type": "Linear", "NI_Scale[1]_Linear_Slope": 10.0 / 32767}
    raw = raw_dataset({"a": np.array([0.0, 10.0, 10.0]), "b": np.full(3, 2.5)}, channel_attrs={"a": linear})
    assert quality_flags(raw, rig_ab())["a"]["clipped"]["count"] == 2  # the same values, scaling known


def test_raw_codes_without_scaling_refused():
    raw = raw_dataset({"a": np.zeros(4, dtype=np.int16), "b": np.full(4, 2.5)})
    with pytest.raises(ChannelError, match="raw converter codes"):
        to_displacement(raw, rig_ab())


def test_flat_run_at_extreme_is_saturation():
    n = 2000
    v = 2.5 + 1.5 * np.sin(2 * np.pi * np.arange(n) / 400)
    v = np.minimum(v, 3.6)  # a driver rail at 3.6 V: flat tops of many samples, inside the DAQ range
    flags = channel_flags(v)
    expected = int(np.count_nonzero(v == 3.6))
    assert expected > 5 * 20
    assert flags["saturated"]["count"] == expected
    assert flags["clipped"]["count"] == 0


@pytest.mark.parametrize("length", [19, 20, 21, 57])
def test_flat_run_threshold_at_every_offset(length):
    """A run of exactly flat_run_samples (20) identical extreme samples is saturation, 19 is not, at
    every start offset (the detector looks at a strided subsample first)."""
    for start in range(0, 45):
        v = np.linspace(0.0, 1.0, 300)  # strictly increasing: no accidental runs
        v[start:start + length] = 2.0  # the channel's maximum
        count = channel_flags(v, flat_run_samples=20)["saturated"]["count"]
        assert count == (length if length >= 20 else 0), (start, length)


def test_quantised_clean_sine_is_not_saturated():
    """A clean 1 V sine on the 16-bit NI-9215 at 500 samples/rev sits ~4 samples in its top code."""
    lsb = 2 * 10.4 / 65536
    n = 20_000
    v = np.round((2.5 + 1.0 * np.sin(2 * np.pi * np.arange(n) / 500 + 0.3)) / lsb) * lsb
    assert channel_flags(v)["saturated"]["count"] == 0


def test_outside_linear_range():
    n = 500
    va = np.full(n, 2.5)
    va[50:60] = 4.6  # beyond the 0.5..4.5 V window (= ±100 µm at 20 mV/µm)
    va[400] = 0.4
    raw = raw_dataset({"a": va, "b": rest(n)})
    with pytest.warns(DataQualityWarning, match=r"'a': outside_linear_range: 11 of 500"):
        ds = to_displacement(raw, rig_ab(linear=(0.5, 4.5)))
    flags = json.loads(ds.attrs["quality_flags"])
    assert flags["a"]["outside_linear_range"] == {"count": 11, "fraction": 11 / 500, "first": 50, "last": 400}
    assert flags["b"]["outside_linear_range"]["count"] == 0


def test_clean_data_gives_no_warning():
    xl, yl = orbit()
    rig = rig_ab(linear=(0.5, 4.5))
    raw = raw_dataset({"a": probe_volts(rig.probes[0], xl, yl), "b": probe_volts(rig.probes[1], xl, yl)})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ds = to_displacement(raw, rig)
    flags = json.loads(ds.attrs["quality_flags"])
    assert all(flags[c][f]["count"] == 0 for c in flags for f in ("nan", "clipped", "saturated", "constant", "outside_linear_range"))


def test_constant_channel_flagged_as_constant_not_saturated():
    flags = channel_flags(np.array([2.5] * 30 + [np.nan]))
    assert flags["constant"] == {"count": 30, "fraction": 30 / 31, "first": 0, "last": 29}
    assert flags["saturated"]["count"] == 0
    assert channel_flags(np.full(30, 2.5), flat_run_samples=None)["constant"]["count"] == 0  # keyphasor: unchecked


def test_absent_channels_named_with_the_present_ones():
    raw = raw_dataset({"Displacement/left_x": np.zeros(4), "Displacement/other": np.zeros(4)})
    rig = Rig(probes=(probe("Displacement/left_x", "left", "x", 0), probe("Displacement/left_y", "left", "y", 90)),
              keyphasor=Keyphasor("Keyphasor/kp"), path="/rigs/r.toml")
    with pytest.raises(ChannelError) as info:
        to_displacement(raw, rig)
    msg = str(info.value)
    assert "\n" not in msg and SOURCE in msg and "/rigs/r.toml" in msg
    assert "'Displacement/left_y', 'Keyphasor/kp'" in msg
    assert "the file has: 'Displacement/left_x', 'Displacement/other'" in msg


def test_probe_channels_on_different_time_bases():
    raw = raw_dataset({"a": np.zeros(10)})
    raw["b"] = xr.DataArray(np.zeros(8), dims="time_1", coords={"time_1": np.arange(8) / 500.0})
    with pytest.raises(RigError, match=r"different time bases.*'a': time \(10 samples\).*'b': time_1 \(8 samples\)"):
        to_displacement(raw, rig_ab())


def keyphasor_raw(rpm=6000.0, n=5000, phase_samples=17):
    """Probes at rest plus a 5 V, 20-sample keyphasor pulse whose rising edge crosses 2.5 V at known times."""
    per_rev = FS * 60.0 / rpm
    i = np.arange(n)
    pos = np.mod(i - phase_samples, per_rev)
    kp = np.where(pos < 20, 5.0, 0.0)
    kp[np.isclose(pos, 0.0)] = 2.5  # edge exactly at the threshold: the event is this sample
    return raw_dataset({"a": rest(n, 1), "b": rest(n, 2), "kp": kp}), per_rev, phase_samples


def test_keyphasor_gives_rotor_angle_and_speed():
    raw, per_rev, phase = keyphasor_raw()
    rig = Rig(probes=rig_ab().probes, keyphasor=Keyphasor("kp", threshold=2.5))
    ds = to_displacement(raw, rig)
    assert ds.attrs["speed_rpm"] == pytest.approx(6000.0, rel=1e-12)
    assert ds.attrs["speed_source"] == "keyphasor"
    np.testing.assert_allclose(ds["speed_per_revolution"], 6000.0, rtol=1e-12)
    angle = ds["rotor_angle"].values
    assert ds["rotor_angle"].attrs["units"] == "rad" and ds["keyphasor"].attrs["units"] == "V"
    # events at samples phase + k*per_rev: the angle is 2πk there and linear (2π/per_rev per sample)
    events = (phase + per_rev * np.arange(int((raw.time.size - phase) / per_rev) + 1)).astype(int)
    np.testing.assert_allclose(angle[events], 2 * np.pi * np.arange(events.size), rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.diff(angle), 2 * np.pi / per_rev, rtol=1e-9)
    np.testing.assert_array_equal(ds["keyphasor"].values, raw["kp"].values)
    assert "keyphasor" in json.loads(ds.attrs["channels"])


def test_speed_argument_overrides_and_warns_on_disagreement():
    raw, _, _ = keyphasor_raw()
    rig = Rig(probes=rig_ab().probes, keyphasor=Keyphasor("kp"))
    with pytest.warns(DataQualityWarning, match="differs from the keyphasor"):
        ds = to_displacement(raw, rig, speed_rpm=12_000)
    assert ds.attrs["speed_rpm"] == 12_000.0 and ds.attrs["speed_source"] == "argument"
    assert "rotor_angle" in ds  # the phase reference still comes from the keyphasor


def test_keyphasor_without_pulses_is_an_error():
    raw = raw_dataset({"a": rest(100, 1), "b": rest(100, 2), "kp": np.zeros(100)})
    with pytest.raises(ChannelError, match="'kp': 0 event"):
        to_displacement(raw, Rig(probes=rig_ab().probes, keyphasor=Keyphasor("kp")))


def test_speed_from_file_metadata():
    raw = raw_dataset({"a": np.full(10, 2.5), "b": np.full(10, 2.5)}, attrs={"group.Displacement.rpm": "12000"})
    ds = to_displacement(raw, rig_ab())
    assert ds.attrs["speed_rpm"] == 12_000.0 and ds.attrs["speed_source"] == "metadata"
    assert "rotor_angle" not in ds  # no keyphasor: no phase reference


def test_no_speed_known():
    ds = to_displacement(raw_dataset({"a": np.full(10, 2.5), "b": np.full(10, 2.5)}), rig_ab())
    assert "speed_rpm" not in ds.attrs


def test_provenance_and_netcdf_safe_attrs(tmp_path):
    xl, yl = orbit()
    rig = Rig(probes=rig_ab().probes, path="/rigs/r.toml", sha256="ab" * 32)
    raw = raw_dataset({"a": probe_volts(rig.probes[0], xl, yl), "b": probe_volts(rig.probes[1], xl, yl)})
    ds = to_displacement(raw, rig)
    assert ds.attrs["kind"] == "measured" and ds.attrs["source_file"] == SOURCE
    assert ds.attrs["sample_rate"] == FS and ds.attrs["file_status"] == "complete"
    cal = json.loads(ds.attrs["calibration"])
    assert cal["rig_file"] == "/rigs/r.toml" and cal["rig_sha256"] == "ab" * 32
    assert cal["probes"][0]["sensitivity_V_per_m"] == 2e4 and cal["probes"][0]["zero_gap_voltage_V"] == 2.5
    assert json.loads(ds.attrs["channels"]) == {"left/x": "a", "left/y": "b"}
    out = tmp_path / "d.nc"
    ds.to_netcdf(out)  # every attr is netCDF-safe
    back = xr.load_dataset(out)
    assert back.attrs["calibration"] == ds.attrs["calibration"]
    np.testing.assert_array_equal(back["displacement"].values, ds["displacement"].values)


def test_unusable_speed_property_warns_and_is_ignored():
    raw = raw_dataset({"a": rest(10), "b": rest(10, 1)}, attrs={"speed_rpm": "fast"})
    with pytest.warns(DataQualityWarning, match=r"property 'speed_rpm' = 'fast' is not a positive speed"):
        ds = to_displacement(raw, rig_ab())
    assert "speed_rpm" not in ds.attrs


@pytest.mark.parametrize("bad", [0, -100.0, float("nan"), "fast"])
def test_bad_speed_argument(bad):
    from amb_validate.errors import InputError

    with pytest.raises(InputError, match="speed_rpm must be a positive number"):
        to_displacement(raw_dataset({"a": rest(10), "b": rest(10, 1)}), rig_ab(), speed_rpm=bad)


def test_boolean_synthetic_property_stays_netcdf_safe(tmp_path):
    ds = to_displacement(raw_dataset({"a": rest(10), "b": rest(10, 1)}, attrs={"synthetic": True}), rig_ab())
    assert ds.attrs["synthetic"] == 1
    ds.to_netcdf(tmp_path / "s.nc")


# --- channels already in displacement (DAQmx custom scales in µm, mm) ------------------------------

def displacement_rig(**probe_kw):
    return Rig(probes=(Probe("a", "left", "x", math.radians(30.0), None, 0.0, 1, **probe_kw),
                       Probe("b", "left", "y", math.radians(120.0), None, 0.0, -1, **probe_kw)))


@pytest.mark.parametrize("unit, factor", [("um", 1e6), ("mm", 1e3), ("m", 1.0)])
def test_displacement_channels_through_a_rig_without_sensitivity(unit, factor):
    """Channels logged in µm/mm: the rig maps them to plane/axis/angle/sign; closed form
    reading = sign*(u . r) + offset (the old code refused them: "is in 'um', but the rig converts volts")."""
    xs, ys = orbit(n=500)
    rig = displacement_rig(zero_offset=1.25e-3)
    readings = {}
    for p in rig.probes:
        ux, uy = p.direction
        readings[p.channel] = (p.sign * (ux * xs + uy * ys) + 1.25e-3) * factor
    raw = raw_dataset(readings, channel_attrs={"a": {"units": unit}, "b": {"units": unit}})
    ds = to_displacement(raw, rig)
    np.testing.assert_allclose(ds["displacement"].sel(plane="left", axis="x"), xs, rtol=0, atol=1e-15)
    np.testing.assert_allclose(ds["displacement"].sel(plane="left", axis="y"), ys, rtol=0, atol=1e-15)
    flags = json.loads(ds.attrs["quality_flags"])
    assert flags["a"]["clipped"]["count"] == 0  # a length is not judged against the ±10.4 V input range


def test_displacement_channel_rig_file(tmp_path):
    from amb_validate.calibration import load_rig

    path = tmp_path / "rig.toml"
    path.write_text("""
[[probe]]
channel = "a"
plane = "left"
axis = "x"
sign = 1
linear_range = { min = -100, max = 100, unit = "um" }
[[probe]]
channel = "b"
plane = "left"
axis = "y"
sign = -1
zero_offset = { value = 1.0, unit = "mm" }
unit = "mm"
""")
    rig = load_rig(path)
    a, b = rig.probes
    assert a.is_displacement and a.linear_range == pytest.approx((-1e-4, 1e-4))
    assert b.zero_offset == pytest.approx(1e-3) and b.unit == "mm"
    raw = raw_dataset({"a": np.array([0.0, 150.0, 20.0]), "b": np.array([1.0, 0.99, 1.02])},
                      channel_attrs={"a": {"units": "um"}, "b": {"units": ""}})
    ds = to_displacement(raw, rig, warn=False)
    np.testing.assert_allclose(ds["displacement"].sel(plane="left", axis="y"), [0.0, 1e-5, -2e-5], atol=1e-15)
    assert json.loads(ds.attrs["quality_flags"])["a"]["outside_linear_range"]["count"] == 1  # 150 µm
    raw = raw_dataset({"a": np.zeros(3), "b": np.zeros(3)}, channel_attrs={"a": {"units": "V"}})
    with pytest.raises(ChannelError, match=r"'a' is in 'V', but rig .* gives no sensitivity"):
        to_displacement(raw, rig)


# --- clipping: resolution from the codes, input range only for known volts ------------------------

NI_9234_SLOPE = 2.79e-8  # int32 codes of a 24-bit board, as in the real DAQmx log of the issue


def scale_attrs(slope):
    return {"NI_Number_Of_Scales": 2, "NI_Scale[1]_Scale_Type": "Linear", "NI_Scale[1]_Linear_Slope": slope,
            "NI_Scale[1]_Linear_Y_Intercept": 0.0}


def test_24_bit_codes_are_not_clipped_at_the_16_bit_extremes():
    """int32 codes with slope 2.79e-8 V: every sample beyond ±32767 codes (±0.9 mV) was flagged clipped."""
    rng = np.random.default_rng(3)
    codes = (3e6 * np.sin(np.linspace(0, 20, 4000)) + rng.normal(0, 100, 4000)).astype(np.int32)
    volts = codes * NI_9234_SLOPE
    assert channel_flags(volts, scale=(NI_9234_SLOPE, 0.0), input_range=None)["clipped"]["count"] == 0
    assert channel_flags(volts, raw_codes=codes, input_range=None)["clipped"]["count"] == 0
    # the 24-bit extremes still clip
    codes[10:13] = 2**23 - 1
    codes[20] = -(2**23)
    assert channel_flags(codes * NI_9234_SLOPE, scale=(NI_9234_SLOPE, 0.0), input_range=None)["clipped"]["count"] == 4
    assert channel_flags(codes * NI_9234_SLOPE, raw_codes=codes, input_range=None)["clipped"]["count"] == 4
    # and a file read scaled, without a rig
    raw = raw_dataset({"v": volts}, channel_attrs={"v": scale_attrs(NI_9234_SLOPE)})
    assert quality_flags(raw)["v"]["clipped"]["count"] == 0


def test_16_bit_codes_still_clip_with_the_resolution_inferred():
    codes = np.array([0, 1000, 32767, -32768, 5], dtype=np.int16)
    assert channel_flags(codes * 3e-4, scale=(3e-4, 0.0), adc_bits=None, input_range=None)["clipped"]["count"] == 2


@pytest.mark.parametrize("unit, values", [("", np.full(50, 11.0)), ("mT", np.full(50, 12.0)),
                                          ("deg", np.linspace(0, 359, 50)), ("V", 325 * np.sin(np.arange(50.0)))])
def test_channels_not_known_volts_on_a_known_board_are_not_judged_against_10_4_V(unit, values):
    """Without a rig (unknown board) no channel is checked against ±10.4 V: mT, degrees, mains volts and
    unit-less channels were flagged clipped.  With a rig, only its own channels are."""
    values = values + np.linspace(0, 1e-3, values.size)  # not constant
    raw = raw_dataset({"a": rest(50), "b": rest(50, 1), "other": values}, channel_attrs={"other": {"units": unit}})
    assert quality_flags(raw)["other"]["clipped"]["count"] == 0
    assert quality_flags(raw, rig_ab(), channels=["other"])["other"]["clipped"]["count"] == 0
    if unit in ("", "V"):  # a rig's own probe channel, in volts (or read as volts by the rig): checked
        rig_channel = raw_dataset({"a": values, "b": rest(50, 1)}, channel_attrs={"a": {"units": unit}})
        expected = np.count_nonzero(np.abs(values) >= 10.4 - 2 * 10.4 / 2**16)
        assert expected > 0 and quality_flags(rig_channel, rig_ab())["a"]["clipped"]["count"] == expected


# --- displacement beyond the air gap ---------------------------------------------------------------

def test_a_rig_unit_typo_puts_the_shaft_beyond_the_air_gap_and_is_flagged():
    """20 V/m instead of 20 mV/µm: 16 mm p-p reported with exit 0 before; now a flag and a warning."""
    xs, ys = orbit(n=400, radius=8e-6, centre=(0.0, 0.0))
    good = rig_ab()
    volts = {p.channel: probe_volts(p, xs, ys) for p in good.probes}
    typo = Rig(probes=tuple(Probe(p.channel, p.plane, p.axis, p.angle, 20.0, p.zero_gap_voltage, p.sign)
                            for p in good.probes))
    with pytest.warns(DataQualityWarning, match=r"beyond_air_gap: 400 of 400 .*air gap 0.25 mm.*check the probe sensitivity"):
        ds = to_displacement(raw_dataset(volts), typo)
    flags = json.loads(ds.attrs["quality_flags"])
    assert flags["a"]["beyond_air_gap"]["count"] == 400 and flags["a"]["beyond_air_gap"]["max_m"] > 1e-3
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ds = to_displacement(raw_dataset(volts), good)  # the right sensitivity: 8 µm, no flag
    assert json.loads(ds.attrs["quality_flags"])["a"]["beyond_air_gap"]["count"] == 0
    # the rig's own air gap wins over the model's
    small = Rig(probes=good.probes, air_gap=5e-6)
    with pytest.warns(DataQualityWarning, match="air gap 0.005 mm"):
        to_displacement(raw_dataset(volts), small)


def test_keyphasor_errors_name_the_file_the_channel_and_the_rig(repo_root, tmp_path):
    """compare's 'keyphasor: irregular revolutions ...' did not say which file (issue 9 C5)."""
    from amb_validate.cli import cli
    from amb_validate.export import write_recording
    from click.testing import CliRunner

    rec = repo_root / "data" / "recordings" / "rig12k_blocks.tdms"
    rig_path = repo_root / "data" / "rigs" / "emulator_rig.toml"
    raw = read(rec)
    t = raw["time"].values
    kp = raw["Keyphasor.kp"].values.copy()
    kp[(t > 0.2) & (t < 0.2045)] = 0.0  # one pulse missing (5 ms = one revolution at 12 000 r/min)
    raw["Keyphasor.kp"] = ("time", kp, dict(raw["Keyphasor.kp"].attrs))
    with pytest.raises(ChannelError, match=rf"^{re.escape(str(rec))}: keyphasor channel 'Keyphasor/kp': irregular "
                                           rf"revolutions.*\(rig {re.escape(str(rig_path.resolve()))}\)$"):
        to_displacement(raw, load_rig(rig_path), warn=False)
    gap = write_recording(raw, tmp_path / "gap.tdms")
    r = CliRunner().invoke(cli, ["compare", str(gap), "--rig", str(rig_path)])
    assert r.exit_code == 2 and f"{gap}: keyphasor channel 'Keyphasor/kp'" in r.stderr


def test_info_gives_no_speed_from_a_keyphasor_that_missed_a_pulse(repo_root):
    """info used the mean event rate even when a pulse was missing (about 1.3 % low); compare refused."""
    rec = repo_root / "data" / "recordings" / "rig12k_blocks.tdms"
    rig_path = repo_root / "data" / "rigs" / "emulator_rig.toml"
    raw = read(rec)
    kp = raw["Keyphasor.kp"].values.copy()
    t = raw["time"].values
    # flatten one pulse in the middle of the record: 5 ms = one revolution at 12 000 r/min
    kp[(t > 0.2) & (t < 0.2045)] = 0.0
    raw["Keyphasor.kp"] = ("time", kp, dict(raw["Keyphasor.kp"].attrs))
    with pytest.warns(DataQualityWarning, match="no speed from the keyphasor"):
        info = file_info(raw, load_rig(rig_path))
    assert info["speed_rpm"] is None or info["speed_source"] != "keyphasor"


def test_non_uniform_sample_times_give_no_sample_rate_and_their_span():
    """Measured times that are not uniformly spaced (an irregular LVM X column) have no sample rate: the
    calibrated record says NaN (its mean rate would be a made-up rate), info says None with the span as
    the duration, and the metrics refuse the record."""
    from amb_validate.metrics import peak_to_peak

    t = np.array([0.0, 0.33, 1.21, 1.5, 2.9, 3.0, 3.7])
    raw = xr.Dataset({"a": ("time", rest(t.size, 1), {"units": "V", "sample_rate": float("nan")}),
                      "b": ("time", rest(t.size, 2), {"units": "V", "sample_rate": float("nan")})},
                     coords={"time": t}, attrs={"source_file": SOURCE, "speed_rpm": 60.0})
    ds = to_displacement(raw, rig_ab(), warn=False)
    assert np.isnan(ds.attrs["sample_rate"])
    info = file_info(raw)
    assert info["sample_rate"] is None and info["duration"] == pytest.approx(3.7)
    with pytest.raises(InputError, match="not uniformly sampled"):
        peak_to_peak(ds)
