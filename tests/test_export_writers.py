"""TDMS and LVM writers: npTDMS is the referee for TDMS (values, int16 codes, NI scaling properties); the
LVM layout follows NI's specification; outputs are atomic and never replace an input."""

from __future__ import annotations

import math

import numpy as np
import pytest
import xarray as xr
from nptdms import TdmsFile

from amb_validate import export, io, emulator
from amb_validate.errors import InputError

FS = 10_000.0


@pytest.fixture(scope="module")
def raw():
    t = np.arange(501) / FS
    phi = 0.1 + 2 * math.pi * 200 * t
    d = np.zeros((t.size, 2, 2))
    d[:, 0, 0] = 5e-6 * np.cos(phi)
    d[:, 1, 1] = -3e-6 + 2e-6 * np.sin(phi)
    ds = xr.Dataset({"displacement": (("time", "plane", "axis"), d), "rotor_angle": ("time", phi)},
                    coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]})
    chain = emulator.SensorChain(keyphasor_rise=math.radians(20), keyphasor_width=math.radians(40))
    return emulator.emulate_from_displacement(ds, chain=chain, seed=2)


def test_nptdms_reads_the_same_volts_from_int16_codes(tmp_path, raw):
    path = export.write_recording(raw, tmp_path / "r.tdms")
    f = TdmsFile.read(path)
    slope = emulator.SensorChain().code_slope
    for name in raw.data_vars:  # written under the file name, not the netCDF-safe variable name
        group, channel = raw[name].attrs["original_name"].split("/")
        ch = f[group][channel]
        assert np.array_equal(ch[:], raw[name].values)  # scaled by npTDMS: exactly code * slope
        codes = ch.read_data(scaled=False)
        assert codes.dtype == np.int16
        assert np.array_equal(codes.astype(float) * slope, raw[name].values)
        props = ch.properties
        assert props["NI_Scaling_Status"] == "unscaled"
        assert props["NI_Number_Of_Scales"] == 2
        assert props["NI_Scale[1]_Scale_Type"] == "Linear"
        assert props["NI_Scale[1]_Linear_Slope"] == slope
        assert props["NI_Scale[1]_Linear_Y_Intercept"] == 0.0
        assert props["unit_string"] == "V"
        assert props["wf_increment"] == pytest.approx(1 / FS)
        assert props["wf_start_offset"] == 0.0
        assert props["wf_samples"] == raw.sizes["time"]
        assert props["wf_start_time"] == np.datetime64("2026-01-01T00:00:00")
    assert f.properties["synthetic"].startswith("yes: made by amb_validate rig emulator")
    # int16 storage: 2 bytes per sample plus metadata
    assert path.stat().st_size < 2 * 5 * raw.sizes["time"] + 20_000


def test_reader_round_trip_of_a_written_file(tmp_path, raw):
    first = io.read(export.write_recording(raw, tmp_path / "a.tdms"))
    second = io.read(export.write_recording(first, tmp_path / "b.tdms"))  # a read Dataset can be written back
    for name in raw.data_vars:
        assert np.array_equal(second[name].values, raw[name].values)
    assert second.attrs["synthetic"] == raw.attrs["synthetic"]


def test_float_channels_without_scaling_are_written_as_float64(tmp_path):
    t = np.arange(10) / FS
    ds = xr.Dataset({"G/c": ("time", np.linspace(-1, 1, 10), {"units": "V"})}, coords={"time": t})
    path = export.write_recording(ds, tmp_path / "f.tdms")
    ch = TdmsFile.read(path)["G"]["c"]
    assert ch.dtype == np.float64 and np.array_equal(ch[:], ds["G/c"].values)


def test_values_off_the_code_grid_are_refused(tmp_path, raw):
    bad = raw.copy()
    bad["Displacement.left_x"] = bad["Displacement.left_x"] + 0.3 * emulator.SensorChain().code_slope
    with pytest.raises(InputError, match="not on the grid"):
        export.write_recording(bad, tmp_path / "bad.tdms")
    assert not list(tmp_path.iterdir())  # nothing written, no temporary left


def test_lvm_layout_follows_the_specification(tmp_path, raw):
    path = export.write_recording(raw, tmp_path / "r.lvm")
    lines = path.read_text(encoding="utf-8").split("\n")
    tags = [ln.split("\t")[0] for ln in lines[:12]]
    assert tags == ["LabVIEW Measurement", "Writer_Version", "Reader_Version", "Separator", "Decimal_Separator",
                    "Multi_Headings", "X_Columns", "Time_Pref", "Operator", "Description", "Date", "Time"]
    assert lines[3] == "Separator\tTab" and lines[4] == "Decimal_Separator\t." and lines[6] == "X_Columns\tOne"
    ends = [i for i, ln in enumerate(lines) if ln.startswith("***End_of_Header***")]
    assert len(ends) == 2
    segment = {ln.split("\t")[0]: ln.split("\t")[1:] for ln in lines[ends[0] + 1: ends[1]]}
    n_ch = len(raw.data_vars)
    assert segment["Channels"] == [str(n_ch)]
    assert segment["Samples"] == [str(raw.sizes["time"])] * n_ch
    for key in ("Date", "Time", "Y_Unit_Label", "X_Dimension", "X0", "Delta_X"):
        assert len(segment[key]) == n_ch
    assert float(segment["Delta_X"][0]) == pytest.approx(1 / FS, rel=1e-15)
    names = [raw[n].attrs["original_name"] for n in raw.data_vars]  # the file names, e.g. "Displacement/left_x"
    assert lines[ends[1] + 1].split("\t") == ["X_Value", *names, "Comment"]
    rows = [ln for ln in lines[ends[1] + 2:] if ln]
    assert len(rows) == raw.sizes["time"] and len(rows[0].split("\t")) == n_ch + 1
    back = io.read(path)
    for name in raw.data_vars:
        np.testing.assert_allclose(back[name].values, raw[name].values, rtol=0, atol=0.5e-6 + 1e-12)
    np.testing.assert_allclose(back["time"].values, raw["time"].values, rtol=0, atol=1e-12)


def test_existing_outputs_and_inputs_are_never_overwritten(tmp_path, raw):
    path = export.write_recording(raw, tmp_path / "r.tdms")
    before = path.read_bytes()
    with pytest.raises(InputError, match="exists"):
        export.write_recording(raw, path)
    back = io.read(path)
    with pytest.raises(InputError, match="own input file"):
        export.write_recording(back, path, overwrite=True)
    assert path.read_bytes() == before
    export.write_recording(raw, path, overwrite=True)  # an output may be replaced on request


def test_atomic_output_leaves_target_untouched_on_failure(tmp_path):
    target = tmp_path / "out.tdms"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with export.atomic_output(target) as tmp:
            tmp.write_bytes(b"half-written")
            raise RuntimeError("writer crashed")
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.tdms"]


def test_format_errors(tmp_path, raw):
    with pytest.raises(InputError, match="suffix"):
        export.write_recording(raw, tmp_path / "r.csv")
    with pytest.raises(InputError, match="unknown output format"):
        export.write_recording(raw, tmp_path / "r.x", format="hdf5")
    with pytest.raises(InputError, match="does not exist"):
        export.write_recording(raw, tmp_path / "missing" / "r.tdms")


def test_format_and_overwrite_errors_name_the_python_and_the_cli_spelling(tmp_path, raw):
    """'give format='tdms'' and 'pass overwrite=True' spoke to Python users only."""
    with pytest.raises(InputError, match=r"rec\.foo: cannot tell the format .*format='tdms' or 'lvm'; on the command line --format tdms\|lvm"):
        export.write_recording(raw, tmp_path / "rec.foo")
    path = export.write_recording(raw, tmp_path / "rec.tdms")
    with pytest.raises(InputError, match=r"file exists; .*overwrite=True; on the command line --overwrite"):
        export.write_recording(raw, path)


def test_a_read_dataset_is_written_back_under_its_file_names(tmp_path, raw):
    """read() names variables "Displacement.left_x"; the TDMS written back has group "Displacement" and
    channel "left_x" again (from tdms_group/tdms_channel), and reading it gives the same Dataset names."""
    first = export.write_recording(raw, tmp_path / "a.tdms")
    again = amb_validate_read(first)
    second = export.write_recording(again, tmp_path / "b.tdms")
    f = TdmsFile.read(second)
    assert sorted(f"{g.name}/{c.name}" for g in f.groups() for c in g.channels()) == sorted(
        raw[n].attrs["original_name"] for n in raw.data_vars)
    assert list(amb_validate_read(second).data_vars) == list(again.data_vars) == list(raw.data_vars)


def amb_validate_read(path):
    from amb_validate.io import read

    return read(path)
