"""TDMS reader: npTDMS is the referee for values and time bases; files we write or cut ourselves."""

from __future__ import annotations

import re
import struct
import warnings
from pathlib import Path

import numpy as np
import nptdms
import pytest
import xarray as xr
from hypothesis import given, settings
from hypothesis import strategies as st
from nptdms import ChannelObject, TdmsWriter

import amb_validate
from amb_validate.errors import ChannelError, DataQualityWarning, FormatError, ScalingError, TruncatedFileWarning
from amb_validate.io.names import variable_name
from amb_validate.io.tdms import read_tdms

REAL_TDMS = ["big_endian.tdms", "crio_basic_float64.tdms", "daqmx_interleaved_int16.tdms"]


def linear_scaling(slope, intercept, **extra):
    return {
        "NI_Number_Of_Scales": 2,
        "NI_Scale[1]_Scale_Type": "Linear",
        "NI_Scale[1]_Linear_Slope": slope,
        "NI_Scale[1]_Linear_Y_Intercept": intercept,
        "NI_Scaling_Status": "unscaled",
        **extra,
    }


def write(path, channels, segments=1):
    """Write ``channels`` = [(group, name, data, properties)], split evenly over ``segments``."""
    with TdmsWriter(str(path)) as writer:
        for s in range(segments):
            objects = []
            for group, name, data, props in channels:
                part = np.array_split(data, segments)[s]
                objects.append(ChannelObject(group, name, part, properties=props if s == 0 else {}))
            writer.write_segment(objects)
    return path


def assert_matches_nptdms(ds, path):
    """Every npTDMS channel is a variable with identical values and npTDMS's own time track."""
    reference = nptdms.TdmsFile.read(str(path))
    n_channels = 0
    for group in reference.groups():
        for channel in group.channels():
            expected = channel[:]
            if len(expected) == 0:
                continue
            n_channels += 1
            var = ds[variable_name(f"{group.name}/{channel.name}")]
            assert var.attrs["original_name"] == f"{group.name}/{channel.name}"
            assert var.dtype == np.float64
            np.testing.assert_array_equal(var.values, expected)
            increment = channel.properties["wf_increment"]
            offset = channel.properties.get("wf_start_offset", 0.0)
            expected_time = offset + np.arange(len(expected)) * increment  # as npTDMS's time_track()
            np.testing.assert_allclose(var[var.dims[0]].values, expected_time, rtol=1e-12, atol=1e-12)
            assert var.attrs["sample_rate"] == pytest.approx(1.0 / increment)
    assert len(ds.data_vars) == n_channels


# --- real files -------------------------------------------------------------------------------


@pytest.mark.parametrize("name", REAL_TDMS)
def test_real_files_equal_nptdms_channel_by_channel(realdata, name):
    path = realdata / name
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a complete real file must read without any warning
        ds = amb_validate.read(path)
    assert_matches_nptdms(ds, path)
    assert ds.attrs["format"] == "tdms"
    assert ds.attrs["file_status"] == "complete"
    # the absolute path (DESIGN.md), which keeps a symlinked ../shared as it is: compare resolved
    assert Path(ds.attrs["source_file"]).is_absolute()
    assert Path(ds.attrs["source_file"]).resolve() == path.resolve()


def test_daqmx_file_layout_and_attrs(realdata):
    ds = amb_validate.read(realdata / "daqmx_interleaved_int16.tdms")
    assert list(ds.dims) == ["time"] and ds.sizes["time"] == 2000  # README: 7 channels x 2000 samples
    assert len(ds.data_vars) == 7
    var = ds["Layer Data.First  Channel"]
    assert var.attrs["units"] == "V"  # unit_string "Volts"
    assert var.attrs["NI_Scale[1]_Linear_Slope"] == pytest.approx(10 / 32767)
    assert ds.attrs["sample_rate"] == pytest.approx(50_000)
    assert ds.attrs["start_time"] == "2016-12-15T22:35:21.000000Z"  # wf_start_time, UTC


def test_raw_codes_of_daqmx_file_times_slope_give_scaled_values(realdata):
    path = realdata / "daqmx_interleaved_int16.tdms"
    raw = amb_validate.read(path, raw=True)
    scaled = amb_validate.read(path)
    var = raw["Layer Data.Third Chan"]
    assert var.dtype == np.int16
    assert var.attrs["scaling"] == "not applied (raw codes)" and var.attrs["units"] == "counts"
    np.testing.assert_allclose(var.values * (10 / 32767), scaled["Layer Data.Third Chan"].values, rtol=1e-12)


def test_crio_start_at_labview_epoch_means_unknown(realdata):
    ds = amb_validate.read(realdata / "crio_basic_float64.tdms")
    assert ds.attrs["start_time"] == ""  # wf_start_time == 1904-01-01 (LabVIEW epoch 0) is "not set"
    var = ds["b-ni-crio-9064-030dbfed.ai.0"]
    assert var.attrs["wf_start_time"].startswith("1904-01-01T00:00:00")  # the property is still kept
    assert var.attrs["units"] == "degC"


def test_lazy_mode_reads_the_same_values_slice_by_slice(realdata):
    path = realdata / "big_endian.tdms"
    eager = amb_validate.read(path)
    with amb_validate.read(path, memory_budget=0) as lazy:
        assert lazy.attrs["loading"].startswith("lazy")
        name = "Measured Data.Phase sweep"
        np.testing.assert_array_equal(lazy[name][600:1700].values, eager[name][600:1700].values)  # spans segments
        np.testing.assert_array_equal(lazy[name][::13].values, eager[name][::13].values)
        np.testing.assert_array_equal(lazy[name][3000:10:-7].values, eager[name][3000:10:-7].values)
        np.testing.assert_array_equal(lazy[name][[5, 1, 3400]].values, eager[name][[5, 1, 3400]].values)
        assert float(lazy[name][-1]) == float(eager[name][-1])
        np.testing.assert_array_equal(lazy[name].values, eager[name].values)


def test_netcdf_safe_attrs(realdata, tmp_path):
    """A read() Dataset is saved as it is (it used to need renaming: netCDF forbids '/' in names) and
    comes back with the same variables, values and file names in attrs."""
    ds = amb_validate.read(realdata / "daqmx_interleaved_int16.tdms")
    ds.to_netcdf(tmp_path / "out.nc")
    with xr.open_dataset(tmp_path / "out.nc") as back:
        assert list(back.data_vars) == list(ds.data_vars)
        for name in ds.data_vars:
            np.testing.assert_array_equal(back[name].values, ds[name].values)
            assert back[name].attrs["original_name"] == ds[name].attrs["original_name"]
    for attrs in [ds.attrs] + [v.attrs for v in ds.data_vars.values()]:
        for value in attrs.values():
            assert isinstance(value, (str, int, float, list))


# --- files we write ---------------------------------------------------------------------------


def test_float64_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    data = rng.standard_normal(1000)
    path = write(tmp_path / "f.tdms", [("g", "c", data, {"wf_increment": 1e-4, "unit_string": "V"})], segments=3)
    ds = amb_validate.read(path)
    assert ds["g.c"].attrs["scaling"] == "none in file (values as stored)"
    np.testing.assert_array_equal(ds["g.c"].values, data)
    assert_matches_nptdms(ds, path)


def test_int16_linear_scaling_applied_like_nptdms(tmp_path):
    codes = np.array([-32768, -1, 0, 1, 32767] * 20, dtype=np.int16)
    props = linear_scaling(0.5, 1.0, wf_increment=1e-3)
    path = write(tmp_path / "s.tdms", [("g", "c", codes, props)])
    ds = amb_validate.read(path)
    assert ds["g.c"].attrs["scaling"] == "applied by npTDMS"
    np.testing.assert_array_equal(ds["g.c"].values, codes * 0.5 + 1.0)  # closed form y = slope*x + b
    assert_matches_nptdms(ds, path)


@pytest.mark.parametrize("scale_type", ["Bogus", "Reciprocal"])
def test_unsupported_scaling_is_an_error_unless_raw(tmp_path, scale_type):
    codes = np.arange(-50, 50, dtype=np.int16)
    props = linear_scaling(0.5, 1.0, wf_increment=1e-3)
    props["NI_Scale[1]_Scale_Type"] = scale_type
    path = write(tmp_path / "u.tdms", [("g", "c", codes, props)])
    assert nptdms.TdmsFile.read(str(path))["g"]["c"][:].dtype == np.int16  # npTDMS silently returns codes
    with pytest.raises(ScalingError, match=rf"u\.tdms.*'g/c'.*{scale_type}.*raw=True"):
        amb_validate.read(path)
    ds = amb_validate.read(path, raw=True)
    np.testing.assert_array_equal(ds["g.c"].values, codes)
    assert ds.attrs["scaling"] == "not applied (raw codes)"


def test_channels_on_other_time_bases_get_their_own_dimension(tmp_path):
    start = np.datetime64("2024-03-01T12:00:00")
    channels = [
        ("g", "fast", np.arange(100.0), {"wf_increment": 1e-3, "wf_start_time": start}),
        ("g", "fast2", np.arange(100.0), {"wf_increment": 1e-3, "wf_start_time": start}),
        ("g", "slow", np.arange(10.0), {"wf_increment": 1e-2, "wf_start_time": start + np.timedelta64(2, "s")}),
    ]
    ds = amb_validate.read(write(tmp_path / "t.tdms", channels))
    assert ds["g.fast"].dims == ds["g.fast2"].dims == ("time",)
    assert ds["g.slow"].dims == ("time_1",)
    np.testing.assert_allclose(ds["time"].values, np.arange(100) * 1e-3)
    np.testing.assert_allclose(ds["time_1"].values, 2.0 + np.arange(10) * 1e-2)  # starts 2 s later
    assert ds.attrs["start_time"] == "2024-03-01T12:00:00.000000Z"


def test_channel_selection(tmp_path):
    channels = [("g", "a", np.arange(5.0), {"wf_increment": 1.0}), ("g", "b", np.ones(5), {"wf_increment": 1.0})]
    path = write(tmp_path / "c.tdms", channels)
    assert list(read_tdms(path, channels=["g/b"]).data_vars) == ["g.b"]
    assert list(read_tdms(path, channels=["g.b"]).data_vars) == ["g.b"]  # the variable name works too
    assert list(read_tdms(path, channels=["a"]).data_vars) == ["g.a"]  # unique bare channel name
    with pytest.raises(ChannelError, match=r"c\.tdms.*'g/zz'.*not in the file"):
        read_tdms(path, channels=["g/zz"])


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(1, 400),
    rate=st.floats(1.0, 1e6),
    slope=st.floats(1e-6, 1e3),
    intercept=st.floats(-100, 100),
    segments=st.integers(1, 4),
    seed=st.integers(0, 2**32 - 1),
)
def test_hypothesis_round_trip(tmp_path_factory, n, rate, slope, intercept, segments, seed):
    rng = np.random.default_rng(seed)
    codes = rng.integers(-32768, 32767, n, endpoint=True).astype(np.int16)
    floats = rng.standard_normal(n) * 1e3
    path = tmp_path_factory.mktemp("rt") / "r.tdms"
    write(
        path,
        [
            ("g", "codes", codes, linear_scaling(slope, intercept, wf_increment=1.0 / rate)),
            ("g", "floats", floats, {"wf_increment": 1.0 / rate}),
        ],
        segments=min(segments, n),
    )
    ds = amb_validate.read(path)
    np.testing.assert_array_equal(ds["g.floats"].values, floats)
    np.testing.assert_allclose(ds["g.codes"].values, codes * slope + intercept, rtol=1e-12, atol=1e-9 * abs(intercept))
    assert_matches_nptdms(ds, path)
    np.testing.assert_allclose(ds["time"].values, np.arange(n) / rate, rtol=1e-12, atol=0)


# --- truncated and corrupt files ----------------------------------------------------------------


def segment_layout(data: bytes):
    """(start, data_start, end) of each segment, from the lead-ins (test's own little walker)."""
    out, pos = [], 0
    while pos + 28 <= len(data):
        (toc,) = struct.unpack("<i", data[pos + 4 : pos + 8])
        endian = ">" if toc & (1 << 6) else "<"
        next_offset, raw_offset = struct.unpack(endian + "QQ", data[pos + 12 : pos + 28])
        out.append((pos, pos + 28 + raw_offset, pos + 28 + next_offset))
        pos += 28 + next_offset
    return out


def cut_points(data: bytes):
    """Byte offsets inside the lead-in, the metadata and the raw data of the last segment holding data."""
    start, data_start, end = [seg for seg in segment_layout(data) if seg[2] > seg[1]][-1]
    return {
        "lead-in": start + 10,
        "metadata": (start + 28 + data_start) // 2,
        "raw data (early)": data_start + (end - data_start) // 4 + 1,
        "raw data (late)": end - 3,
    }


TRUNCATIONS = [
    ("big_endian.tdms", "lead-in"),
    ("big_endian.tdms", "metadata"),
    ("big_endian.tdms", "raw data (early)"),
    ("big_endian.tdms", "raw data (late)"),
    # the DAQmx file's first segment holds metadata only, so only cuts in its data segment leave data
    ("daqmx_interleaved_int16.tdms", "raw data (early)"),
    ("daqmx_interleaved_int16.tdms", "raw data (late)"),
]


@pytest.mark.parametrize(("name", "where"), TRUNCATIONS)
def test_truncated_file_warns_and_returns_the_recovered_samples(realdata, tmp_path, name, where):
    data = (realdata / name).read_bytes()
    path = tmp_path / name
    path.write_bytes(data[: cut_points(data)[where]])
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        ds = amb_validate.read(path)
    truncation = [w for w in record if issubclass(w.category, TruncatedFileWarning)]
    assert len(truncation) == 1
    assert re.search(rf"{name}: truncated: .*recovered \d+ samples", str(truncation[0].message))
    assert ds.attrs["file_status"].startswith("truncated: ")
    if name.startswith("daqmx"):  # its wf_* properties are in the (lost) last segment
        assert any("no wf_increment" in str(w.message) for w in record if issubclass(w.category, DataQualityWarning))
    full = nptdms.TdmsFile.read(str(realdata / name))
    n = ds.sizes[next(iter(ds.dims))]
    assert f"recovered {n} samples" in str(truncation[0].message)
    assert 0 < n < len(full.groups()[0].channels()[0])
    assert len(ds.data_vars) == sum(len(g.channels()) for g in full.groups())
    for var_name, var in ds.data_vars.items():
        group, channel = var.attrs["tdms_group"], var.attrs["tdms_channel"]
        np.testing.assert_array_equal(var.values, full[group][channel][:n])  # a prefix of the full data


def test_cut_in_trailing_metadata_segment_keeps_all_samples(realdata, tmp_path):
    # daqmx_interleaved_int16.tdms ends with a segment of properties only (wf_increment among them)
    data = (realdata / "daqmx_interleaved_int16.tdms").read_bytes()
    start, data_start, end = segment_layout(data)[-1]
    assert data_start == end  # no raw data in it
    path = tmp_path / "meta_cut.tdms"
    path.write_bytes(data[: start + 100])
    with pytest.warns(TruncatedFileWarning, match="recovered 2000 samples"), pytest.warns(
        DataQualityWarning, match="no wf_increment"
    ):
        ds = amb_validate.read(path)
    assert ds["Layer Data.First  Channel"].dims == ("index",)  # no time base: sample numbers, no made-up time
    np.testing.assert_array_equal(
        ds["Layer Data.First  Channel"].values,
        nptdms.TdmsFile.read(str(realdata / "daqmx_interleaved_int16.tdms"))["Layer Data"]["First  Channel"][:],
    )


def test_file_cut_inside_first_lead_in_is_a_format_error(realdata, tmp_path):
    path = tmp_path / "cut.tdms"
    path.write_bytes((realdata / "crio_basic_float64.tdms").read_bytes()[:20])
    with pytest.raises(FormatError, match=r"cut\.tdms: .*lead-in"):
        amb_validate.read(path)


def test_corrupt_lead_in_is_a_format_error_naming_the_file(realdata, tmp_path):
    data = bytearray((realdata / "crio_basic_float64.tdms").read_bytes())
    data[:4] = b"XXXX"
    path = tmp_path / "corrupt.tdms"
    path.write_bytes(bytes(data))
    with pytest.raises(FormatError, match=r"corrupt\.tdms: corrupt TDMS file"):
        amb_validate.read(path)
    path.write_bytes(b"\x00\x17garbage" * 50)
    with pytest.raises(FormatError, match=r"corrupt\.tdms"):
        read_tdms(path)


def test_over_budget_reads_lazily_and_still_reports_truncation(realdata, tmp_path):
    data = (realdata / "big_endian.tdms").read_bytes()
    path = tmp_path / "cut.tdms"
    path.write_bytes(data[: cut_points(data)["raw data (early)"]])
    with pytest.warns(TruncatedFileWarning):
        eager = amb_validate.read(path)
    with pytest.warns(TruncatedFileWarning):
        lazy = amb_validate.read(path, memory_budget=1000)  # 1000 bytes: far below the data size
    with lazy:
        assert lazy.attrs["loading"].startswith("lazy")
        assert lazy.attrs["file_status"] == eager.attrs["file_status"]
        for name in eager.data_vars:
            np.testing.assert_array_equal(lazy[name].values, eager[name].values)


def test_lazy_raw_codes(realdata):
    path = realdata / "daqmx_interleaved_int16.tdms"
    with amb_validate.read(path, raw=True, memory_budget=0) as lazy:
        eager = amb_validate.read(path, raw=True)
        var = lazy["Layer Data.Fifth Chan"]
        assert var.dtype == np.int16
        np.testing.assert_array_equal(var[100:900].values, eager["Layer Data.Fifth Chan"][100:900].values)


def test_file_and_group_properties_become_dataset_attrs(tmp_path):
    from nptdms import GroupObject, RootObject

    with TdmsWriter(str(tmp_path / "p.tdms")) as writer:
        writer.write_segment(
            [
                RootObject(properties={"synthetic": True, "operator": "rig emulator"}),
                GroupObject("probes", properties={"rpm": 3000.0}),
                ChannelObject("probes", "x", np.zeros(3), properties={"wf_increment": 0.5}),
            ]
        )
    ds = amb_validate.read(tmp_path / "p.tdms")
    assert ds.attrs["synthetic"] == 1 and ds.attrs["operator"] == "rig emulator"  # bool -> int (netCDF)
    assert ds.attrs["group.probes.rpm"] == 3000.0


def test_segment_length_never_written_reads_to_the_end_and_warns(realdata, tmp_path):
    # LabVIEW leaves next_segment_offset = 0xFFFFFFFFFFFFFFFF when it stops before closing the file
    data = bytearray((realdata / "big_endian.tdms").read_bytes())
    start, _data_start, _end = segment_layout(bytes(data))[-1]
    data[start + 12 : start + 20] = b"\xff" * 8
    path = tmp_path / "crash.tdms"
    path.write_bytes(bytes(data))
    with pytest.warns(TruncatedFileWarning, match=r"crash\.tdms: truncated: the length of segment 2 was never written"):
        ds = amb_validate.read(path)
    assert_matches_nptdms(ds, path)
    assert ds.sizes["time"] == 3500  # every sample is still there


# --- bad-input review ---------------------------------------------------------------------------


def test_cut_in_first_of_consecutive_channels_names_the_lost_ones(tmp_path):
    # regression: channels stored one after another (not interleaved) after the cut got no values and
    # were dropped silently while the warning said "recovered N samples per channel"
    n = 100
    chans = [("g", name, np.arange(n, dtype=np.float64) + k, {"wf_increment": 1e-3}) for k, name in enumerate("abc")]
    whole = write(tmp_path / "whole.tdms", chans).read_bytes()
    (start, data_start, end), = segment_layout(whole)
    assert end - data_start == 3 * n * 8  # a, b, c one after another
    path = tmp_path / "cut.tdms"
    path.write_bytes(whole[: data_start + (n // 2) * 8 + 3])  # inside channel a: 50 whole values
    with pytest.warns(TruncatedFileWarning) as record:
        ds = amb_validate.read(path)
    message = " ".join(str(w.message) for w in record if issubclass(w.category, TruncatedFileWarning))
    assert re.search(r"cut\.tdms: truncated: .*no samples recovered for 2 channel\(s\), left out: 'g/b', 'g/c'", message)
    assert "'g/b', 'g/c'" in ds.attrs["file_status"]
    assert list(ds.data_vars) == ["g.a"]
    np.testing.assert_array_equal(ds["g.a"].values, np.arange(n // 2))
    with pytest.raises(ChannelError, match=r"cut\.tdms: channel 'g/b' has no samples in the file \(lost by truncation\)"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TruncatedFileWarning)
            amb_validate.read(path, channels=["g/b"])


def test_number_of_scales_without_scale_properties_is_a_scaling_error(tmp_path):
    # regression: gave "corrupt TDMS metadata (TypeError: 'NoneType' object is not subscriptable)"
    codes = np.arange(10, dtype=np.int16)
    path = write(tmp_path / "noscale.tdms", [("g", "c", codes, {"NI_Number_Of_Scales": 2, "wf_increment": 1e-3})])
    with pytest.raises(
        ScalingError,
        match=r"noscale\.tdms: channel 'g/c' has NI_Number_Of_Scales = 2 but no NI_Scale\[0\]_Scale_Type, "
        r"NI_Scale\[1\]_Scale_Type properties .*raw=True",
    ):
        amb_validate.read(path)
    ds = amb_validate.read(path, raw=True)  # the codes themselves are intact
    np.testing.assert_array_equal(ds["g.c"].values, codes)


# --- issue 9 C4/C5: a corrupt raw-data index, wording a user can act on -----------------------------


def _set_raw_index(data: bytes, path_text: str, *, count=None, type_code=None, occurrence=0) -> bytes:
    """The TDMS raw-data index of one object (after its path: index length 20, data type, dimension,
    number of values) with its value count or data type overwritten."""
    data = bytearray(data)
    key = path_text.encode()
    pos = -1
    for _ in range(occurrence + 1):
        pos = data.index(key, pos + 1)
    p = pos + len(key)
    assert struct.unpack("<I", data[p:p + 4])[0] == 20
    if type_code is not None:
        data[p + 4:p + 8] = struct.pack("<I", type_code)
    if count is not None:
        data[p + 12:p + 20] = struct.pack("<Q", count)
    return bytes(data)


def _two_channels(tmp_path, segments=1):
    n = 1000 * segments
    return write(tmp_path / "ok.tdms", [("G", "a", np.arange(float(n)), {"wf_increment": 1e-3}),
                                        ("G", "b", -np.arange(float(n)), {"wf_increment": 1e-3})], segments=segments)


@pytest.mark.parametrize("count, type_code", [(500, None), (3000, None), (1500, None), (None, 0x19), (None, 3)])
def test_corrupt_raw_data_index_in_a_complete_file_is_an_error(tmp_path, count, type_code):
    """A wrong value count or data type of channel a made npTDMS split the bytes by the wrong counts
    (samples of b ending up in a) and the file was reported 'truncated' or even complete: the segment
    holds 16000 bytes but the declared counts/types make chunks of another size, and no segment is cut."""
    path = tmp_path / "bad.tdms"
    path.write_bytes(_set_raw_index(_two_channels(tmp_path).read_bytes(), "/'G'/'a'", count=count, type_code=type_code))
    with pytest.raises(FormatError, match=r"bad\.tdms: corrupt TDMS raw-data index: a segment holds 16000 bytes "
                                          r"of raw data, but .* chunks of \d+ bytes"):
        amb_validate.read(path)


@pytest.mark.parametrize("segments, occurrence", [(1, 0), (3, 1)])
def test_corrupt_index_that_still_makes_whole_chunks_is_flagged_inconsistent(tmp_path, segments, occurrence):
    """Channel a's count set to 0 makes the segment two whole chunks of b: b gets a's samples.  Channels of
    one group on one time base hold equal counts, so the file is not reported complete."""
    path = tmp_path / "bad.tdms"
    data = _two_channels(tmp_path, segments).read_bytes()
    path.write_bytes(_set_raw_index(data, "/'G'/'a'", count=0, occurrence=occurrence))
    with pytest.warns(DataQualityWarning, match=r"bad\.tdms: channels of group 'G' on one time base hold different "
                                                r"numbers of values .*corrupt raw-data index"):
        ds = amb_validate.read(path)
    assert ds.attrs["file_status"].startswith("inconsistent: ")


def test_intact_files_stay_complete_and_silent(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for segments in (1, 3):
            assert amb_validate.read(_two_channels(tmp_path, segments)).attrs["file_status"] == "complete"


def test_npTDMS_failures_are_explained_in_words(tmp_path):
    """'corrupt TDMS file (KeyError: 255)' and '(error: unpack requires a buffer of 4 bytes)' spoke npTDMS."""
    good = _two_channels(tmp_path).read_bytes()
    p = good.index(b"wf_increment") + len(b"wf_increment")
    bad = tmp_path / "type.tdms"
    bad.write_bytes(good[:p] + struct.pack("<I", 0xFF) + good[p + 4:])
    with pytest.raises(FormatError, match=r"type\.tdms: corrupt TDMS file: its metadata holds an unknown data type code 255"):
        amb_validate.read(bad)
    p = good.index(b"wf_increment")
    bad = tmp_path / "len.tdms"
    bad.write_bytes(good[:p - 4] + struct.pack("<I", 0xFFFFFFF0) + good[p:])
    with pytest.raises(FormatError, match=r"len\.tdms: corrupt TDMS file: a length or count in its metadata points past"):
        amb_validate.read(bad)


def test_memory_error_of_a_huge_declared_size_is_explained(tmp_path, monkeypatch):
    """A declared 4 GiB string gave '(MemoryError: )'.  npTDMS's open is made to raise as it does then."""
    import nptdms

    def huge(*args, **kwargs):
        raise MemoryError()

    monkeypatch.setattr(nptdms.TdmsFile, "open", huge)
    with pytest.raises(FormatError, match=r"ok\.tdms: corrupt TDMS file: a length or count in its metadata declares "
                                          r"more data than fits in memory"):
        amb_validate.read(_two_channels(tmp_path))


def test_unsupported_scaling_message_names_both_ways_out(tmp_path):
    """'pass raw=True' spoke to Python users only; the CLI has no such option."""
    codes = np.arange(5, dtype=np.int16)
    props = {"NI_Number_Of_Scales": 1, "NI_Scale[0]_Scale_Type": "Bogus", "wf_increment": 1.0, "unit_string": "V"}
    path = write(tmp_path / "u.tdms", [("g", "c", codes, props)])
    with pytest.raises(ScalingError, match=r"values would be raw converter codes, not V; only the raw codes can be "
                                           r"read: amb_validate\.io\.read\(path, raw=True\) in Python \(the command line"):
        amb_validate.read(path)
