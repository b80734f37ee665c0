"""``amb-validate synth`` (cli/synth.py): bad options end in one error line, nothing is written, the
parameter file is never overwritten."""

from __future__ import annotations

import shutil

from amb_validate.model.params import DEFAULT_PARAMS_FILE
from helpers import assert_one_error_line, run_cli  # tests/helpers.py


def test_synth_negative_seed_is_one_line(tmp_path):
    # numpy's "expected non-negative integer" traceback
    out = tmp_path / "rec.tdms"
    assert_one_error_line(*run_cli("synth", "--t-end", "0.01", "--settle", "0", "--seed", "-1", "--out", out), "seed")
    assert not out.exists()


def test_synth_nan_drift_is_refused(tmp_path):
    # NaN drift passed the drift checks and wrote a recording of zeros
    out = tmp_path / "rec.tdms"
    assert_one_error_line(*run_cli("synth", "--t-end", "0.01", "--settle", "0", "--drift-rpm-per-s", "nan",
                               "--out", out), "drift")
    assert not out.exists()


def test_synth_rig_out_equal_to_out_is_refused_before_writing(tmp_path):
    # used to write the recording, then fail on the rig file with exit 2 (a half-done run)
    out = tmp_path / "rec.tdms"
    assert_one_error_line(*run_cli("synth", "--t-end", "0.01", "--settle", "0", "--out", out, "--rig-out", out),
                          "--rig-out")
    assert not out.exists()


def test_synth_never_overwrites_its_parameter_file(tmp_path):
    params = tmp_path / "paper.toml"
    shutil.copy(DEFAULT_PARAMS_FILE, params)
    before = params.read_bytes()
    assert_one_error_line(*run_cli("synth", "--t-end", "0.01", "--settle", "0", "--params", params,
                               "--out", tmp_path / "rec.tdms", "--rig-out", params, "--overwrite"),
                          "parameter file")
    assert params.read_bytes() == before
    assert not (tmp_path / "rec.tdms").exists()


def test_synth_out_being_a_directory_is_one_line(tmp_path):
    code, output, exc = run_cli("synth", "--out", tmp_path)
    assert_one_error_line(code, output, exc, "'--out'", "is a directory")
