"""The CSV reader (amb_validate.io.csv): header-less exports with a given rate and names, exports with a
header row (names, units, a time column, uniform or not), netCDF-safe names."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

import amb_validate
from amb_validate.cli import cli
from amb_validate.errors import DataQualityWarning, FormatError, InputError
from amb_validate.io.csv import read_csv


# --- header-less --------------------------------------------------------------------------------------


def test_csv_values_time_and_units(tmp_path):
    path = tmp_path / "x.csv"
    path.write_text("1.5;2\n3;-4e-3\n5;6\n")
    ds = read_csv(path, sample_rate=1000.0, channels=["a", "b"], units=["V", "mV"])
    np.testing.assert_array_equal(ds["b"].values, [2.0, -4e-3, 6.0])
    np.testing.assert_allclose(ds["time"].values, [0, 1e-3, 2e-3])
    assert ds["a"].attrs["units"] == "V" and ds["b"].attrs["units"] == "mV"
    assert ds.attrs["format"] == "csv" and ds.attrs["sample_rate"] == 1000.0 and ds.attrs["delimiter"] == ";"


def test_csv_decimal_comma_tabs_skip_rows(tmp_path):
    path = tmp_path / "x.txt"
    path.write_text("exported by a spreadsheet\n1,5\t2\n3\t4,25\n")
    ds = amb_validate.read(path, sample_rate=10, channels=["a", "b"], decimal=",", skip_rows=1)
    np.testing.assert_array_equal(ds["a"].values, [1.5, 3.0])
    np.testing.assert_array_equal(ds["b"].values, [2.0, 4.25])


@pytest.mark.parametrize(
    ("text", "kwargs", "error", "message"),
    [
        ("1,2,3\n", {"channels": ["a", "b"]}, FormatError, "line 1: 3 columns but 2 channel names"),
        ("1,2\n3,x\n", {"channels": ["a", "b"]}, FormatError, "line 2, column 2: 'x' is not a number"),
        ("1,2\n", {"channels": ["a", "a"]}, InputError, "channel names repeat"),
        ("1,2\n", {"channels": ["a", "b"], "sample_rate": -1}, InputError, "sample_rate must be positive"),
        ("1,2\n", {"channels": ["a", "b"], "units": ["V"]}, InputError, "1 units given for 2 channels"),
        ("\n\n", {"channels": ["a"]}, FormatError, "no data rows"),
    ],
)
def test_csv_errors(tmp_path, text, kwargs, error, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    kwargs = {"sample_rate": 100.0, **kwargs}
    with pytest.raises(error, match=rf"bad\.csv: {message}"):
        read_csv(path, **kwargs)


def test_csv_empty_cells_warn(tmp_path):
    path = tmp_path / "e.csv"
    path.write_text("1,\n2,3\n")
    with pytest.warns(DataQualityWarning, match="1 empty or NaN cells"):
        ds = read_csv(path, sample_rate=1.0, channels=["a", "b"])
    assert np.isnan(ds["b"].values[0])


# --- with a header row (issue 9 D: refused before) -----------------------------------------------


def _write(tmp_path, text, name="h.csv"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_header_gives_names_and_units_and_a_time_column_the_time_base(tmp_path):
    path = _write(tmp_path, "Time [s],Displacement/left_x [V],right (mV),plain\n"
                            "0.0,2.5,1,7\n0.001,2.6,2,8\n0.002,2.4,3,9\n")
    ds = amb_validate.read(path)  # no sample rate, no channel names needed
    assert list(ds.data_vars) == ["Displacement.left_x", "right", "plain"]  # netCDF-safe
    assert [ds[v].attrs["original_name"] for v in ds.data_vars] == ["Displacement/left_x", "right", "plain"]
    assert [ds[v].attrs["units"] for v in ds.data_vars] == ["V", "mV", "V"]  # no unit given: V (documented)
    np.testing.assert_allclose(ds["time"].values, [0.0, 1e-3, 2e-3])
    assert ds.attrs["sample_rate"] == pytest.approx(1000.0)
    np.testing.assert_array_equal(ds["right"].values, [1.0, 2.0, 3.0])
    ds.to_netcdf(tmp_path / "h.nc")  # saveable as read
    assert amb_validate.io.find_channel(ds, "Displacement/left_x") == "Displacement.left_x"


def test_header_time_column_in_ms_and_given_rate_must_agree(tmp_path):
    path = _write(tmp_path, "t (ms);a\n10;1\n10.5;2\n11;3\n")
    ds = read_csv(path, sample_rate=2000.0)
    np.testing.assert_allclose(ds["time"].values, [0.0, 5e-4, 1e-3])  # from the first sample
    with pytest.raises(InputError, match=r"h\.csv: sample_rate 1000 Hz disagrees with the time column \(2000 Hz\)"):
        read_csv(path, sample_rate=1000.0)


def test_header_without_time_column_needs_the_rate(tmp_path):
    path = _write(tmp_path, "a,b\n1,2\n3,4\n")
    with pytest.raises(InputError, match=r"h\.csv: give the sample rate \(sample_rate=, on the command line --csv-rate HZ\)"):
        read_csv(path)
    ds = read_csv(path, sample_rate=100.0)
    assert list(ds.data_vars) == ["a", "b"] and ds.attrs["header"] == 1
    ds = read_csv(path, sample_rate=100.0, channels=["x", "y"])  # given names win over the header's
    assert list(ds.data_vars) == ["x", "y"]
    with pytest.raises(InputError, match="3 channel names given for a header of 2 columns"):
        read_csv(path, sample_rate=100.0, channels=["x", "y", "z"])


def test_irregular_time_column_is_kept_not_resampled(tmp_path):
    path = _write(tmp_path, "time,a\n0,1\n0.33,2\n1.21,3\n1.5,4\n")
    with pytest.warns(DataQualityWarning, match="not uniformly sampled: its times are kept"):
        ds = read_csv(path)
    np.testing.assert_array_equal(ds["time"].values, [0.0, 0.33, 1.21, 1.5])
    assert np.isnan(ds.attrs["sample_rate"]) and "non-uniform" in ds.attrs["time_base"]


def test_time_column_that_goes_back_is_refused(tmp_path):
    path = _write(tmp_path, "time,a\n0,1\n0.2,2\n0.1,3\n")
    with pytest.raises(FormatError, match=r"h\.csv: time column 'time' does not increase \(data row 3\)"):
        read_csv(path)


def test_cli_info_reads_a_csv_with_a_header_without_flags(tmp_path):
    path = _write(tmp_path, "Time [s],left_x [V]\n" + "".join(f"{i / 1000},{2.5 + 0.1 * (i % 3)}\n" for i in range(50)))
    r = CliRunner().invoke(cli, ["info", str(path)])
    assert r.exit_code == 0, r.output
    assert "50 at 1000 Hz" in r.stdout and "left_x" in r.stdout
