"""LVM reader: the real files against their own header and rows (parsed here independently, by regex,
and values read off the files with ``cat``), and small files written here for each feature/failure."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
import xarray as xr
from hypothesis import given, settings
from hypothesis import strategies as st

import amb_validate
from amb_validate.errors import DataQualityWarning, FormatError, TruncatedFileWarning
from amb_validate.io.lvm import read_lvm


def data_rows(path):
    """Lines after the last ***End_of_Header*** and the X_Value names row (independent of the reader)."""
    text = path.read_text(encoding="latin-1")
    body = text.rsplit("***End_of_Header***", 1)[1].split("\n", 1)[1]
    return [line for line in body.splitlines() if line.strip() and not line.startswith("X_Value")]


def header_values(path, key):
    match = re.search(rf"^{key}\t(.*)$", path.read_text(encoding="latin-1").rsplit("***End_of_Header***", 2)[1], re.M)
    return match.group(1).split("\t")


def read_quiet(path, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataQualityWarning)
        return amb_validate.read(path, **kw)


# --- real files -------------------------------------------------------------------------------


def test_short_lvm_decimal_comma_x_columns_no(realdata):
    path = realdata / "short.lvm"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # header says 10 samples, file has 10 rows: no warning
        ds = amb_validate.read(path)
    assert len(data_rows(path)) == 10 == ds.sizes["time"]
    assert list(ds.data_vars) == ["Excitation (Trigger)", "Response (Trigger)"]
    # first and last rows, read off the file: "\t0,914018\t1,204792" ... "\t0,680572\t1,212775"
    np.testing.assert_array_equal(ds["Excitation (Trigger)"].values[[0, -1]], [0.914018, 0.680572])
    np.testing.assert_array_equal(ds["Response (Trigger)"].values[[0, -1]], [1.204792, 1.212775])
    assert ds["Excitation (Trigger)"].attrs["units"] == "N"  # Y_Unit_Label "Newtons"
    assert ds["Response (Trigger)"].attrs["units"] == "m/s^2"
    assert ds["Excitation (Trigger)"].attrs["Delta_X"] == 3.90625e-5  # "3,906250E-5"
    np.testing.assert_allclose(ds["time"].values, np.arange(10) * 3.90625e-5)
    assert ds.attrs["sample_rate"] == pytest.approx(25600.0)
    assert ds.attrs["format"] == "lvm" and ds.attrs["start_time"] == "2013-02-19T09:51:40.727189"


def test_multi_time_column_keeps_rows_and_warns_about_samples(realdata):
    path = realdata / "multi_time_column.lvm"
    assert header_values(path, "Samples")[0] == "51200"
    with pytest.warns(DataQualityWarning, match=r"multi_time_column\.lvm: header Samples .*51200, rows 3"):
        ds = amb_validate.read(path)
    assert ds.sizes["time"] == len(data_rows(path)) == 3
    np.testing.assert_array_equal(ds["Voltage"].values, [-0.035229, -0.034882, -0.034191])
    np.testing.assert_array_equal(ds["Acceleration"].values, [0.532608, 0.502991, 0.467541])
    np.testing.assert_allclose(ds["time"].values, [0.0, 1.953125e-5, 3.90625e-5])  # also the X columns
    assert ds["Voltage"].attrs["units"] == "V" and ds["Acceleration"].attrs["units"] == "g"


def test_with_empty_fields_samples_zero_channels_are_empty(realdata):
    path = realdata / "with_empty_fields.lvm"
    samples = header_values(path, "Samples")
    assert samples == ["100", "100", "0", "0", "0", "0", "100"]
    with pytest.warns(DataQualityWarning, match="header Samples disagrees"):
        ds = amb_validate.read(path)
    names = ["Dev0/Ai0", "Dev0/Ai2", "Untitled", "Untitled 1", "Untitled 2", "Untitled 3", "Dev0/Ai0 1"]
    assert [ds[v].attrs["original_name"] for v in ds.data_vars] == names
    assert list(ds.data_vars) == [n.replace("/", ".") for n in names]  # netCDF-safe variable names
    rows = data_rows(path)
    assert ds.sizes["time"] == len(rows) == 7
    for name in ("Untitled", "Untitled 1", "Untitled 2", "Untitled 3"):
        assert ds[name].size == 0 and ds[name].dims != ("time",)  # Delta_X 1.0, no samples: own time base
    np.testing.assert_array_equal(ds["Dev0.Ai2"].values[:3], [7.254639, 7.254639, 7.250977])
    np.testing.assert_array_equal(ds["Dev0.Ai0 1"].values, ds["Dev0.Ai0"].values)
    assert ds.attrs["Notes"] == "X values guaranteed valid only for Dev0/Ai0"


def test_no_decimal_separator_line_uses_dot_data(realdata):
    path = realdata / "no_decimal_separator.lvm"
    ds = read_quiet(path)
    assert ds.attrs["decimal_separator"] == "."
    assert list(ds.data_vars) == ["ax", "ay", "az"]
    np.testing.assert_array_equal(ds["az"].values, [0.021503, -0.005606, 0.007789, -0.009433])
    np.testing.assert_allclose(ds["time"].values, np.arange(4) * 0.00025)
    assert ds.attrs["start_time"] == "2016-12-12T09:54:07.483999"  # "09:54:07,483999"


# --- files written here -----------------------------------------------------------------------

FILE_HEADER = (
    "LabVIEW Measurement{s}\nWriter_Version{s}2\nReader_Version{s}2\nSeparator{s}{sep}\n"
    "Decimal_Separator{s}{dec}\nMulti_Headings{s}No\nX_Columns{s}{xcol}\nTime_Pref{s}Relative\n"
    "Date{s}2024/03/01\nTime{s}12:00:00.5\n***End_of_Header***{s}\n\n"
)


def segment(s, names, units, x0, dx, samples, rows, xcol="One"):
    n = len(names)
    lines = [
        f"Channels{s}{n}",
        "Samples" + "".join(f"{s}{v}" for v in samples),
        "Y_Unit_Label" + "".join(f"{s}{u}" for u in units),
        "X0" + "".join(f"{s}{x0}" for _ in names),
        "Delta_X" + "".join(f"{s}{dx}" for _ in names),
        "***End_of_Header***",
        "X_Value" + "".join(f"{s}{name}" for name in names) + f"{s}Comment",
    ]
    for row in rows:
        lines.append(s.join(row))
    return "\n".join(lines) + "\n"


def write_lvm(path, body, sep="Tab", dec=".", xcol="One", encoding="utf-8"):
    s = "\t" if sep == "Tab" else ","
    path.write_bytes((FILE_HEADER.format(s=s, sep=sep, dec=dec, xcol=xcol) + body).encode(encoding))
    return path


def test_comma_separated_cp1252_units_nan_and_empty_cells(tmp_path):
    rows = [["0", "1.5", "NaN"], ["0.01", "", "2"], ["0.02", "3", "4"]]
    body = segment(",", ["a", "b"], ["µm", "Volts"], "0", "0.01", [3, 3], rows)
    path = write_lvm(tmp_path / "c.lvm", body, sep="Comma", encoding="cp1252")
    with pytest.warns(DataQualityWarning) as record:
        ds = amb_validate.read(path)
    messages = " ".join(str(w.message) for w in record)
    assert "empty cells inside a column read as NaN: 'a': 1" in messages
    assert "NaN values: 'b': 1" in messages
    np.testing.assert_array_equal(ds["a"].values, [1.5, np.nan, 3.0])
    np.testing.assert_array_equal(ds["b"].values, [np.nan, 2.0, 4.0])
    assert ds["a"].attrs["units"] == "um" and ds["a"].attrs["unit_label"] == "µm"  # cp1252 byte 0xB5
    assert ds["b"].attrs["units"] == "V"


def test_decimal_comma_with_tabs(tmp_path):
    rows = [["0", "1,25", "-2,5E-3"], ["0,5", "3,0", "4"]]
    path = write_lvm(tmp_path / "d.lvm", segment("\t", ["a", "b"], ["V", "V"], "0", "0,5", [2, 2], rows), dec=",")
    ds = amb_validate.read(path)
    np.testing.assert_array_equal(ds["b"].values, [-2.5e-3, 4.0])
    assert ds.attrs["sample_rate"] == 2.0


def test_segments_with_the_same_channels_are_concatenated_in_time(tmp_path):
    first = segment("\t", ["a"], ["V"], "0", "0.1", [2], [["0", "1"], ["0.1", "2"]])
    second = segment("\t", ["a"], ["V"], "0.2", "0.1", [2], [["0.2", "3"], ["0.3", "4"]])
    path = write_lvm(tmp_path / "m.lvm", first + "\n" + second)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ds = amb_validate.read(path)
    np.testing.assert_array_equal(ds["a"].values, [1, 2, 3, 4])
    np.testing.assert_allclose(ds["time"].values, [0, 0.1, 0.2, 0.3])
    assert ds.attrs["n_segments"] == 2 and ds["a"].attrs["segment_X0"] == [0.0, 0.2]


def test_segment_gap_is_kept_and_warned(tmp_path):
    first = segment("\t", ["a"], ["V"], "0", "0.1", [2], [["0", "1"], ["0.1", "2"]])
    second = segment("\t", ["a"], ["V"], "5", "0.1", [1], [["5", "3"]])
    with pytest.warns(DataQualityWarning, match="starts later"):
        ds = amb_validate.read(write_lvm(tmp_path / "g.lvm", first + second))
    np.testing.assert_allclose(ds["time"].values, [0, 0.1, 5.0])


def test_x_columns_no_uses_x0_and_delta_x(tmp_path):
    rows = [["", "1", "2"], ["", "3", "4"], ["", "5", ""]]
    path = write_lvm(tmp_path / "n.lvm", segment("\t", ["a", "b"], ["V", "V"], "0.5", "0.25", [3, 2], rows), xcol="No")
    ds = amb_validate.read(path)
    np.testing.assert_allclose(ds["time"].values, [0, 0.25, 0.5])  # relative to X0 = 0.5 s
    assert ds["a"].attrs["X0"] == 0.5
    assert ds["b"].size == 2 and ds["b"].dims == ("time_1",)  # shorter channel: trailing empty cell is padding


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("LabVIEW Measurement\t\nWriter_Version\t2\nSeparator\tTab\n", "no \\*\\*\\*End_of_Header\\*\\*\\* line"),
        ("LabVIEW Measurement\t\nSeparator\tSemicolon\n***End_of_Header***\n", "Separator 'Semicolon'"),
        ("LabVIEW Measurement\t\nX_Columns\tSome\n***End_of_Header***\n", "X_Columns 'Some'"),
        ("LabVIEW Measurement\t\n***End_of_Header***\n\nSamples\t2\n***End_of_Header***\n1\t2\n", "no Channels"),
        ("LabVIEW Measurement\t\n***End_of_Header***\n\nChannels\t1\n1\t2\n", "data before"),
        ("LabVIEW Measurement\t\n***End_of_Header***\n\nChannels\t1\nDelta_X\t1\n***End_of_Header***\n0\tabc\n", "line 7: .*'abc' is not a number"),
        ("LabVIEW Measurement\t\n***End_of_Header***\n", "no segment"),
    ],
)
def test_broken_lvm_is_a_format_error_naming_the_file(tmp_path, text, message):
    path = tmp_path / "broken.lvm"
    path.write_text(text)
    with pytest.raises(FormatError, match=rf"broken\.lvm: .*{message}"):
        read_lvm(path)


def test_lvm_dataset_is_netcdf_safe(realdata, tmp_path):
    """Saved as read (no renaming: the names are netCDF-safe), it comes back with the same variables,
    values, units and original channel names (it used to be a save without an assertion)."""
    ds = read_quiet(realdata / "with_empty_fields.lvm")
    ds.to_netcdf(tmp_path / "out.nc")
    with xr.open_dataset(tmp_path / "out.nc") as back:
        assert list(back.data_vars) == list(ds.data_vars)
        for name in ds.data_vars:
            np.testing.assert_array_equal(back[name].values, ds[name].values)
            assert back[name].attrs["units"] == ds[name].attrs["units"]
            assert back[name].attrs["original_name"] == ds[name].attrs["original_name"]
        assert back.attrs["file_status"] == ds.attrs["file_status"]


def test_channel_count_wider_than_every_row_is_a_format_error(tmp_path):
    # a corrupt count must not make the reader build millions of empty channels
    body = segment("\t", ["a"], ["V"], "0", "0.1", [2], [["0", "1"], ["0.1", "2"]]).replace("Channels\t1", "Channels\t5120000")
    with pytest.raises(FormatError, match=r"wide\.lvm: broken LVM header: Channels 5120000"):
        read_lvm(write_lvm(tmp_path / "wide.lvm", body))


@settings(max_examples=60, deadline=None)
@given(
    n_channels=st.integers(1, 4),
    n_rows=st.integers(1, 30),
    dx=st.floats(1e-6, 10.0),
    x_columns=st.sampled_from(["No", "One", "Multi"]),
    sep=st.sampled_from(["Tab", "Comma"]),
    decimal_comma=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
)
def test_hypothesis_written_lvm_reads_back(tmp_path_factory, n_channels, n_rows, dx, x_columns, sep, decimal_comma, seed):
    """A file written here by the format description (values printed with repr) reads back exactly."""
    rng = np.random.default_rng(seed)
    values = rng.standard_normal((n_rows, n_channels)) * 10.0 ** rng.integers(-6, 6)
    s = "\t" if sep == "Tab" else ","
    dec = "," if decimal_comma and sep == "Tab" else "."
    fmt = (lambda v: repr(float(v)).replace(".", ",")) if dec == "," else (lambda v: repr(float(v)))
    names = [f"ch {k}" for k in range(n_channels)]
    stride = 2 if x_columns == "Multi" else 1

    def header_row(key, cells):
        spaced = [c for cell in cells for c in ([cell, ""] if stride == 2 else [cell])]
        return key + s + s.join(spaced)

    lines = [
        f"LabVIEW Measurement{s}", f"Writer_Version{s}2", f"Separator{s}{sep}", f"Decimal_Separator{s}{dec}",
        f"Multi_Headings{s}Yes", f"X_Columns{s}{x_columns}", f"***End_of_Header***{s}", "",
        f"Channels{s}{n_channels}",
        header_row("Samples", [str(n_rows)] * n_channels),
        header_row("Y_Unit_Label", ["Volts"] * n_channels),
        header_row("X0", [fmt(0.0)] * n_channels),
        header_row("Delta_X", [fmt(dx)] * n_channels),
        "***End_of_Header***",
    ]
    if x_columns == "Multi":
        lines.append(s.join(c for name in names for c in ("X_Value", name)) + s + "Comment")
    else:
        lines.append(s.join(["X_Value", *names, "Comment"]))
    for i, row in enumerate(values):
        x = fmt(i * dx)
        if x_columns == "Multi":
            cells = [c for v in row for c in (x, fmt(v))]
        else:
            cells = [x if x_columns == "One" else "", *(fmt(v) for v in row)]
        lines.append(s.join(cells))
    path = tmp_path_factory.mktemp("lvm") / "h.lvm"
    path.write_text("\n".join(lines) + "\n")
    ds = read_lvm(path)
    assert list(ds.data_vars) == names
    for k, name in enumerate(names):
        np.testing.assert_array_equal(ds[name].values, values[:, k])
        assert ds[name].attrs["units"] == "V" and ds[name].attrs["Delta_X"] == dx
    np.testing.assert_allclose(ds["time"].values, np.arange(n_rows) * dx, rtol=1e-12)


# --- bad-input review: truncated files and header contradictions --------------------------------


def test_file_cut_inside_the_last_row_drops_it_and_says_truncated(tmp_path):
    # regression: a copy cut mid-row kept the cut row ("0." of "0.000635") and gave channels of
    # different lengths while file_status said "complete"
    rows = [["0", "1.5", "2.5"], ["0.1", "3.5", "4.5"], ["0.2", "0.000635", "6.5"]]
    whole = segment("\t", ["a", "b"], ["V", "V"], "0", "0.1", [3, 3], rows)
    cut = whole[: whole.index("0.000635") + 2]  # ends "...\t0." with no line end
    path = write_lvm(tmp_path / "cut.lvm", cut)
    last_line = path.read_text().count("\n") + 1
    with pytest.warns(TruncatedFileWarning, match=rf"cut\.lvm: truncated: .*line {last_line} .*2 data rows kept"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DataQualityWarning)  # Samples 3 vs 2 rows
            ds = read_lvm(path)
    np.testing.assert_array_equal(ds["a"].values, [1.5, 3.5])
    np.testing.assert_array_equal(ds["b"].values, [2.5, 4.5])
    assert ds.attrs["file_status"].startswith("truncated:")
    # cut exactly at a line end: nothing is missing from the rows that are there
    path = write_lvm(tmp_path / "at_line_end.lvm", whole[: whole.index("0.2\t")])
    with warnings.catch_warnings():
        warnings.simplefilter("error", TruncatedFileWarning)
        warnings.simplefilter("ignore", DataQualityWarning)
        ds = read_lvm(path)
    assert ds.attrs["file_status"] == "complete" and ds["b"].size == 2


def _two_channel_body(old="", new=""):
    """Channels a, b: 3 rows, X column 0, 0.1, 0.2; with ``old`` replaced by ``new`` (must occur)."""
    rows = [["0", "1", "2"], ["0.1", "3", "4"], ["0.2", "5", "6"]]
    body = segment("\t", ["a", "b"], ["V", "V"], "0", "0.1", [3, 3], rows)
    assert old in body
    return body.replace(old, new)


def test_channels_count_smaller_than_the_data_columns_warns(tmp_path):
    path = write_lvm(tmp_path / "fewer.lvm", _two_channel_body("Channels\t2", "Channels\t1"))
    with pytest.warns(DataQualityWarning, match=r"fewer\.lvm: header Channels disagrees .*Channels 1, but the rows hold 2 channel columns"):
        ds = read_lvm(path)
    assert list(ds.data_vars) == ["a"]


def test_channels_count_larger_than_the_data_columns_warns(tmp_path):
    path = write_lvm(tmp_path / "more.lvm", _two_channel_body("Channels\t2", "Channels\t3"))
    with pytest.warns(DataQualityWarning, match=r"more\.lvm: header Channels disagrees .*Channels 3, but the rows hold only 2 channel columns \(empty channel"):
        ds = read_lvm(path)
    assert len(ds.data_vars) == 3 and ds[list(ds.data_vars)[2]].size == 0


def test_channels_with_samples_0_are_not_a_count_mismatch(realdata):
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        read_lvm(realdata / "with_empty_fields.lvm")  # 4 channels written empty on purpose (Samples 0)
    assert not [w for w in record if "Channels disagrees" in str(w.message)]


@pytest.mark.parametrize("bad", ["0", "-0.1", "NaN"])
def test_unusable_delta_x_warns_and_uses_the_x_column(tmp_path, bad):
    path = write_lvm(tmp_path / "dx.lvm", _two_channel_body("Delta_X\t0.1\t0.1", f"Delta_X\t{bad}\t{bad}"))
    with pytest.warns(DataQualityWarning, match=rf"dx\.lvm: header Delta_X unusable .*'a': Delta_X '{bad}', X column step 0.1 s used"):
        ds = read_lvm(path)
    np.testing.assert_allclose(ds["time"].values, [0, 0.1, 0.2])  # the X column written above
    assert ds["a"].attrs["Delta_X"] == pytest.approx(0.1)


def test_unusable_delta_x_without_x_column_is_a_format_error(tmp_path):
    rows = [["", "1"], ["", "3"]]
    body = segment("\t", ["a"], ["V"], "0", "0", [2], rows)
    with pytest.raises(FormatError, match=r"nox\.lvm: channel 'a': header Delta_X '0' is not a positive number and the file has no X column"):
        read_lvm(write_lvm(tmp_path / "nox.lvm", body, xcol="No"))


def test_inf_cell_warns_like_nan(tmp_path):
    path = write_lvm(tmp_path / "inf.lvm", _two_channel_body("0.1\t3", "0.1\tInf"))
    with pytest.warns(DataQualityWarning, match=r"inf\.lvm: infinite values: 'a': 1"):
        ds = read_lvm(path)
    np.testing.assert_array_equal(ds["a"].values, [1, np.inf, 5])


# --- issue 9 C4/D: irregular X columns, cut column names, unusable Samples ------------------------


def _lvm_text(rows, *, delta_x="1", samples="5"):
    return ("LabVIEW Measurement\t\nWriter_Version\t2\nReader_Version\t2\nSeparator\tTab\nDecimal_Separator\t.\n"
            "Multi_Headings\tNo\nX_Columns\tOne\n***End_of_Header***\t\n\nChannels\t2\n"
            f"Samples\t{samples}\t{samples}\nX0\t0\t0\nDelta_X\t{delta_x}\t{delta_x}\n***End_of_Header***\t\n"
            "X_Value\ta\tb\tComment\n" + "".join(f"{t}\t{i}\t{-i}\n" for i, t in enumerate(rows)))


def _whole_file(path, text):
    path.write_text(text, encoding="utf-8")
    return path


def test_irregular_x_column_is_kept_as_measured_times(tmp_path):
    """X = 0, 0.33, 1.21, ... was resampled to X0 + i*Delta_X and reported at '1 Hz'."""
    path = _whole_file(tmp_path / "irr.lvm", _lvm_text([0, 0.33, 1.21, 1.5, 2.9]))
    with pytest.warns(DataQualityWarning, match=r"irr\.lvm: the X column's times are not uniformly spaced: kept"):
        ds = amb_validate.read(path)
    np.testing.assert_array_equal(ds["time"].values, [0, 0.33, 1.21, 1.5, 2.9])
    assert ds["a"].dims == ds["b"].dims == ("time",)  # one shared (irregular) time base
    assert np.isnan(ds["a"].attrs["sample_rate"]) and "sample_rate" not in ds.attrs
    assert "non-uniform" in ds.attrs["time_base"] and "non-uniform" in ds["a"].attrs["time_base"]
    ds.to_netcdf(tmp_path / "irr.nc")


def test_uniform_x_column_that_contradicts_delta_x_gives_its_own_grid(tmp_path):
    path = _whole_file(tmp_path / "dx.lvm", _lvm_text([0, 0.001, 0.002, 0.003, 0.004], delta_x="1"))
    with pytest.warns(DataQualityWarning, match=r"its own uniform times used: 'a': X column step 0.001 s"):
        ds = amb_validate.read(path)
    np.testing.assert_allclose(ds["time"].values, np.arange(5) * 1e-3)
    assert ds.attrs["sample_rate"] == pytest.approx(1000.0)


def test_x_column_within_half_a_sample_of_the_header_keeps_the_header_grid(tmp_path):
    """Rounded X values (6 decimals) are not irregular: the header's exact grid is used."""
    path = _whole_file(tmp_path / "ok.lvm", _lvm_text([0, 0.333333, 0.666667, 1.0, 1.333333], delta_x="0.3333333333333333"))
    ds = amb_validate.read(path)
    np.testing.assert_allclose(ds["time"].values, np.arange(5) / 3, rtol=0, atol=1e-15)
    assert ds.attrs["sample_rate"] == pytest.approx(3.0)


def test_metrics_and_compare_refuse_irregular_times_with_one_clear_line(tmp_path):
    from amb_validate.compare import compare
    from amb_validate.errors import InputError
    from amb_validate.metrics import peak_to_peak

    t = np.array([0, 0.33, 1.21, 1.5, 2.9])
    ds = xr.Dataset({"displacement": (("time", "plane", "axis"), np.zeros((5, 2, 2)), {"units": "m"})},
                    coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                    attrs={"sample_rate": float("nan"), "speed_rpm": 600.0, "source_file": "irr.lvm"})
    for call in (lambda: peak_to_peak(ds), lambda: compare(ds)):
        with pytest.raises(InputError, match=r"^irr\.lvm: time is not uniformly sampled \(steps from 0\.29 to 1\.4 s"
                                             r".*need a uniform time base"):
            call()


@pytest.mark.parametrize("samples", ["nan", "inf", "1e400", "-inf"])
def test_unusable_samples_count_warns_instead_of_a_traceback(tmp_path, samples):
    """int(samples) was a ValueError/OverflowError traceback."""
    path = _whole_file(tmp_path / "s.lvm", _lvm_text([0, 1, 2, 3, 4], samples=samples))
    with pytest.warns(DataQualityWarning, match=rf"header Samples disagrees .*'a': header {samples}, rows 5"):
        ds = amb_validate.read(path)
    assert ds.sizes["time"] == 5


@pytest.mark.parametrize("cut_in", ["X_Val", "X_Value\ta\t"])
def test_file_cut_inside_the_column_names_row_is_truncated_not_complete(tmp_path, cut_in):
    """A cut inside the names row passed as 'complete' (names cut short, no rows)."""
    text = _lvm_text([0, 1, 2])
    path = tmp_path / "cut.lvm"
    path.write_text(text[: text.index("X_Value")] + cut_in, encoding="utf-8")
    with pytest.raises(FormatError, match=r"cut\.lvm: truncated: the file ends inside line \d+ \(the column-names "
                                          r"row, no line end.*before the first data row"):
        amb_validate.read(path)


def test_cut_inside_a_later_segment_header_keeps_the_whole_segments(tmp_path):
    text = _lvm_text([0, 1, 2], samples="3")
    second = text[text.index("Channels"):]  # one more segment of the same channels
    cut = text + "\n" + second[: second.index("Delta_X") + 4]
    path = tmp_path / "two.lvm"
    path.write_text(cut, encoding="utf-8")
    with pytest.warns(TruncatedFileWarning, match=r"two\.lvm: truncated: the file ends inside line \d+ \(a header line"):
        ds = amb_validate.read(path)
    assert ds.attrs["file_status"].startswith("truncated: ") and ds.sizes["time"] == 3
