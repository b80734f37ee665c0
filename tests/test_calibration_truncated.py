"""A truncated recording whose cut leaves rig channels without any sample: the error says so."""

from __future__ import annotations

import warnings

import pytest

from amb_validate.calibration import load_rig, to_displacement
from amb_validate.errors import ChannelError, TruncatedFileWarning
from amb_validate.io import read


def test_channels_lost_by_truncation_are_named_as_lost(tmp_path, repo_root):
    whole = (repo_root / "data" / "recordings" / "rig12k_blocks.tdms").read_bytes()
    cut = tmp_path / "cut.tdms"
    cut.write_bytes(whole[:22497])  # inside the first channel's raw data: the other channels get nothing
    with pytest.warns(TruncatedFileWarning):
        raw = read(cut)
    rig = load_rig(repo_root / "data" / "rigs" / "emulator_rig.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ChannelError, match=r"truncated.*'Keyphasor/kp'.*lost all their samples"):
            to_displacement(raw, rig)


def test_info_on_a_netcdf_record_says_what_it_is(tmp_path):
    """`info` reads raw recordings; a saved simulation (netCDF) gets a line saying what it is instead of
    'unknown file format'."""
    from click.testing import CliRunner

    from amb_validate.cli import cli
    from amb_validate.model.params import load_params
    from amb_validate.sim import simulate

    path = simulate(load_params(), t_end=0.002, blocks=False).save(tmp_path / "run.nc")
    r = CliRunner().invoke(cli, ["info", str(path)])
    assert r.exit_code == 2
    assert "netCDF" in r.stderr and "--simulated" in r.stderr and r.stderr.count("\n") == 1
