"""Channel names (amb_validate.io.names): netCDF-safe variable names, the file's names in attrs, lookup by
either -- so that read() Datasets can be saved and rig files naming "Group/Channel" keep working."""

from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr
from hypothesis import given, settings
from hypothesis import strategies as st

import amb_validate
from amb_validate.calibration import load_rig, to_displacement
from amb_validate.errors import ChannelError
from amb_validate.io.names import find_channel, variable_name, variable_names, with_original_names


@pytest.mark.parametrize("original, expected", [
    ("Displacement/left_x", "Displacement.left_x"),
    ("Layer Data/First  Channel", "Layer Data.First  Channel"),  # inner spaces are fine
    ("Dev1/ai0/x", "Dev1.ai0.x"),
    (" padded ", "padded"),                                       # netCDF forbids leading/trailing space
    ("a\tb\nc", "a_b_c"),                                        # and control characters
    ("#1 probe", "_#1 probe"),                                   # and an ASCII symbol first
    ("/kp", "_.kp"),
    ("", "channel"),
    ("time", "time_channel"),                                    # never a dimension name
    ("index_2", "index_2_channel"),
    ("Ä/µm", "Ä.µm"),
])
def test_variable_name_rule(original, expected):
    assert variable_name(original) == expected


def test_repeats_are_made_unique_in_file_order():
    assert variable_names(["a/b", "a.b", "a/b"]) == ["a.b", "a.b_1", "a.b_2"]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.text(min_size=0, max_size=12), min_size=1, max_size=4))
def test_any_channel_names_give_a_dataset_netcdf_saves_and_restores(tmp_path_factory, names):
    """Property: whatever the file calls its channels, the variables save to netCDF and come back with the
    same values and their original names."""
    path = tmp_path_factory.mktemp("nc") / "x.nc"
    ds = xr.Dataset({v: ("time", np.full(3, float(i)), {"original_name": n})
                     for i, (v, n) in enumerate(zip(variable_names(names), names))}, coords={"time": np.arange(3.0)})
    ds.to_netcdf(path)
    with xr.open_dataset(path) as back:
        assert list(back.data_vars) == list(ds.data_vars)
        for v in ds.data_vars:
            np.testing.assert_array_equal(back[v].values, ds[v].values)
            assert find_channel(back, ds[v].attrs["original_name"]) in back.data_vars


def test_find_channel_accepts_the_file_name_the_variable_name_and_names_the_file():
    ds = xr.Dataset({"G.a": ("time", np.zeros(2), {"original_name": "G/a"})}, coords={"time": [0.0, 1.0]},
                    attrs={"source_file": "/x/rec.tdms"})
    assert find_channel(ds, "G/a") == find_channel(ds, "G.a") == "G.a"
    with pytest.raises(ChannelError, match=r"^/x/rec\.tdms: no channel 'G/b'; channels: 'G/a'$"):
        find_channel(ds, "G/b")


def test_view_under_the_file_names_keeps_lazy_data_and_prefers_the_rig_names():
    ds = xr.Dataset({"G.a": ("time", np.arange(2.0), {"original_name": "G/a"}),
                     "G.b": ("time", np.arange(2.0), {"original_name": "G/b"})}, coords={"time": [0.0, 1.0]})
    assert list(with_original_names(ds).data_vars) == ["G/a", "G/b"]
    assert list(with_original_names(ds, ["G.b"]).data_vars) == ["G/a", "G.b"]
    assert list(ds.data_vars) == ["G.a", "G.b"]  # the Dataset itself is unchanged


@pytest.mark.parametrize("fmt", ["tdms", "lvm"])
def test_read_datasets_save_as_netcdf_and_rig_files_with_slash_names_still_calibrate(tmp_path, repo_root, fmt):
    """read() Datasets used to fail to_netcdf ("Forward slashes '/' are not allowed"); the emulator's rig
    file names "Displacement/left_x", the variables are "Displacement.left_x": calibration must find them,
    from the file and from the saved netCDF alike, with the same numbers."""
    rec = repo_root / "data" / "recordings" / f"rig12k_blocks.{fmt}"
    rig = load_rig(repo_root / "data" / "rigs" / "emulator_rig.toml")
    raw = amb_validate.read(rec)
    assert "Displacement.left_x" in raw.data_vars and raw["Displacement.left_x"].attrs["original_name"] == "Displacement/left_x"
    raw.to_netcdf(tmp_path / "raw.nc")
    with xr.open_dataset(tmp_path / "raw.nc") as saved:
        again = to_displacement(saved.load(), rig, warn=False)
    direct = to_displacement(raw, rig, warn=False)
    np.testing.assert_array_equal(again["displacement"].values, direct["displacement"].values)
    assert set(json.loads(direct.attrs["quality_flags"])) == set(rig.channels)  # keyed as the rig names them
