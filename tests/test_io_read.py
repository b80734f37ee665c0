"""``amb_validate.read``: choosing the reader by content, clear errors for non-recordings, fuzzing (CSV: test_io_csv.py)."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest
import xarray as xr
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import amb_validate
from amb_validate.errors import AmbValidateError, AmbValidateWarning, FormatError, InputError
from amb_validate.io import (
    EmptyFileError,
    LfsPointerError,
    MissingFileError,
    NotAFileError,
    TdmsIndexFileError,
    UnknownFormatError,
    detect_format,
)

LFS_POINTER = (
    "version https://git-lfs.github.com/spec/v1\n"
    "oid sha256:4d7a214614ab2935c943f9e0ff69d22eadbb8f32b1258daaa5e2ca24d17e2393\nsize 12345\n"
)


@pytest.mark.parametrize(
    ("make", "error", "message"),
    [
        (lambda p: p.write_bytes(b""), EmptyFileError, "file is empty"),
        (lambda p: p.mkdir(), NotAFileError, "is a directory"),
        (lambda p: None, MissingFileError, "no such file"),
        (lambda p: p.write_text(LFS_POINTER), LfsPointerError, "is a Git-LFS pointer.*git lfs pull"),
        (lambda p: p.write_bytes(b"TDSh" + bytes(40)), TdmsIndexFileError, "is a TDMS index file"),
        (lambda p: p.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(20)), FormatError, "corrupt TDMS file"),
    ],
)
def test_non_recordings_give_one_line_input_errors(tmp_path, make, error, message):
    path = tmp_path / "rec.tdms"
    make(path)
    with pytest.raises(error, match=rf"rec\.tdms: {message}") as info:
        amb_validate.read(path)
    assert isinstance(info.value, InputError)
    assert "\n" not in str(info.value)


def test_unknown_format_without_known_suffix(tmp_path):
    path = tmp_path / "rec.bin"
    path.write_bytes(b"\x00\x01\x02 binary")
    with pytest.raises(UnknownFormatError, match=r"rec\.bin: unknown file format"):
        amb_validate.read(path)


def test_reader_chosen_by_content_not_suffix(realdata, tmp_path):
    tdms = tmp_path / "looks_like.csv"
    tdms.write_bytes((realdata / "crio_basic_float64.tdms").read_bytes())
    lvm = tmp_path / "export.dat"
    lvm.write_bytes((realdata / "short.lvm").read_bytes())
    assert detect_format(tdms) == "tdms" and detect_format(lvm) == "lvm"
    assert amb_validate.read(tdms).attrs["format"] == "tdms"
    assert amb_validate.read(lvm).attrs["format"] == "lvm"


def test_csv_needs_rate_and_channels(tmp_path):
    path = tmp_path / "x.csv"
    path.write_text("1,2\n3,4\n")
    with pytest.raises(InputError, match=r"x\.csv: the CSV file has no header row; give the channel names "
                       r"\(channels=.*--csv-channels.*and the sample rate \(sample_rate=, --csv-rate HZ\)"):
        amb_validate.read(path)


def test_import_of_read_does_not_load_numba_or_matplotlib():
    code = "import sys, amb_validate; amb_validate.read; print('numba' in sys.modules, 'matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]


# --- fuzzing: only a Dataset or our own exception/warning types may come out ---------------------

SEEDS = ["daqmx_interleaved_int16.tdms", "crio_basic_float64.tdms", "big_endian.tdms", "short.lvm", "with_empty_fields.lvm"]


@st.composite
def mutated(draw, originals):
    name = draw(st.sampled_from(sorted(originals)))
    data = bytearray(originals[name])
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["flip", "truncate", "insert", "byte"]))
        if not data:
            break
        position = draw(st.integers(0, len(data) - 1))
        if kind == "flip":
            data[position] ^= 1 << draw(st.integers(0, 7))
        elif kind == "byte":
            data[position] = draw(st.integers(0, 255))
        elif kind == "truncate":
            del data[position:]
        else:  # insert a piece of a real file somewhere (segments/lines out of place)
            source = originals[draw(st.sampled_from(sorted(originals)))]
            start = draw(st.integers(0, len(source) - 1))
            data[position:position] = source[start : start + draw(st.integers(1, 200))]
    return name, bytes(data)


def test_fuzzed_files_give_dataset_or_own_errors(realdata, tmp_path):
    originals = {name: (realdata / name).read_bytes() for name in SEEDS}

    @settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(mutated(originals))
    def check(case):
        name, data = case
        path = tmp_path / name
        path.write_bytes(data)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                ds = amb_validate.read(path)
            except AmbValidateError as exc:
                assert str(path) in str(exc) and "\n" not in str(exc)
                return
        assert isinstance(ds, xr.Dataset)
        for var in ds.data_vars.values():
            assert var.dtype == np.float64
        foreign = [w for w in caught if not issubclass(w.category, AmbValidateWarning)]
        assert not foreign, [str(w.message) for w in foreign]

    check()


def test_options_of_another_format_are_an_input_error(realdata):
    with pytest.raises(InputError, match=r"short\.lvm: option\(s\) raw do not apply to LVM files"):
        amb_validate.read(realdata / "short.lvm", raw=True)
