"""Regression tests for the final review's findings (each names the defect it guards against)."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner
from nptdms import ChannelObject, TdmsFile, TdmsWriter

from amb_validate.calibration import file_info, load_rig
from amb_validate.cli import cli
from amb_validate.errors import DataQualityWarning, InputError
from amb_validate.io import read
from amb_validate.metrics import peak_to_peak


def _bundled(repo_root):
    return repo_root / "data" / "recordings" / "rig12k_blocks.tdms", repo_root / "data" / "rigs" / "emulator_rig.toml"


def test_info_with_rig_on_a_file_without_time_base_warns_instead_of_crashing(tmp_path, repo_root):
    """A TDMS without wf_increment has no sample rate: info --rig used to divide by None (traceback)."""
    rec, rig = _bundled(repo_root)
    src = TdmsFile.read(rec)
    out = tmp_path / "noinc.tdms"
    with TdmsWriter(out) as w:
        w.write_segment([ChannelObject(g.name, c.name, c[:], properties={"unit_string": "V"})
                         for g in src.groups() for c in g.channels()])
    r = CliRunner().invoke(cli, ["info", str(out), "--rig", str(rig), "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["speed_rpm"] is None
    assert "no time base" in r.stderr


def test_info_gives_no_speed_from_a_keyphasor_that_missed_a_pulse(repo_root):
    """info used the mean event rate even when a pulse was missing (about 1.3 % low); compare refused."""
    rec, rig_path = _bundled(repo_root)
    raw = read(rec)
    kp = raw["Keyphasor.kp"].values.copy()
    t = raw["time"].values
    # flatten one pulse in the middle of the record: 5 ms = one revolution at 12 000 r/min
    kp[(t > 0.2) & (t < 0.2045)] = 0.0
    raw["Keyphasor.kp"] = ("time", kp, dict(raw["Keyphasor.kp"].attrs))
    with pytest.warns(DataQualityWarning, match="no speed from the keyphasor"):
        info = file_info(raw, load_rig(rig_path))
    assert info["speed_rpm"] is None or info["speed_source"] != "keyphasor"


def test_nan_message_says_where_and_what_to_do():
    t = np.arange(1000) / 1e4
    d = np.zeros((t.size, 2, 2))
    d[500:503, 0, 0] = np.nan
    ds = xr.Dataset({"displacement": (("time", "plane", "axis"), d, {"units": "m"})},
                    coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                    attrs={"sample_rate": 1e4})
    with pytest.raises(InputError, match=r"between t = 0\.05 s and 0\.0502 s.*--window"):
        peak_to_peak(ds)


def test_csv_needs_both_flags_named_as_flags(tmp_path):
    path = tmp_path / "x.csv"
    path.write_text("2.5,2.5\n2.6,2.4\n")
    r = CliRunner().invoke(cli, ["info", str(path), "--csv-rate", "20000"])
    assert r.exit_code == 2 and "--csv-channels" in r.stderr


def test_read_displacement_leaves_no_file_open(repo_root):
    """The lazy fast path kept the TDMS file open after calibrating (ResourceWarning at collection)."""
    import gc

    from amb_validate.calibration import read_displacement

    rec, rig = _bundled(repo_root)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ds = read_displacement(rec, load_rig(rig), memory_budget=1)
        assert float(np.abs(ds["displacement"]).max()) > 0
        del ds
        gc.collect()
    assert not [w for w in caught if issubclass(w.category, ResourceWarning)]
