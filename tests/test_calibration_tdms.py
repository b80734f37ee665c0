"""End to end: TDMS file -> amb_validate.io.read -> to_displacement.

1. A synthetic TDMS file written with nptdms.TdmsWriter, calibrated with the shipped example rig
   (``data/rigs/example_rig.toml``: ±45° probes, 20 mV/µm, 2.5 V zero gap, keyphasor): the recovered
   orbit, speed and shaft angle are compared with the closed form the file was written from.
2. The real DAQmx file ``daqmx_interleaved_int16.tdms`` (``realdata`` fixture, skipped if absent)
   with a rig mapping four of its seven channels: the displacement equals (V - V0)/S computed from the
   values npTDMS itself reads (npTDMS is the referee for what a TDMS file holds).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

nptdms = pytest.importorskip("nptdms")

from amb_validate.calibration import load_rig, to_displacement  # noqa: E402
from amb_validate.io import read  # noqa: E402

EXAMPLE_RIG = Path(__file__).resolve().parents[1] / "data" / "rigs" / "example_rig.toml"
FS = 50_000.0
RPM = 12_000.0


def write_tdms(path, groups: dict[str, dict[str, np.ndarray]], fs=FS, file_props=None):
    with nptdms.TdmsWriter(str(path)) as writer:
        objects = [nptdms.RootObject(properties=file_props or {})]
        for group, channels in groups.items():
            objects.append(nptdms.GroupObject(group))
            for name, data in channels.items():
                props = {"wf_increment": 1.0 / fs, "wf_start_offset": 0.0, "unit_string": "V"}
                objects.append(nptdms.ChannelObject(group, name, np.asarray(data, dtype=np.float64), properties=props))
        writer.write_segment(objects)


def synthetic_run(n=10_000, phi0=-0.7):
    """Orbits of both planes (closed form) and a keyphasor rising through 2.5 V at φ = 2πk."""
    t = np.arange(n) / FS
    omega = RPM / 60.0 * 2 * math.pi
    phi = omega * t + phi0
    orbits = {
        "left": (-3e-6 + 30e-6 * np.cos(phi + 0.2), 2e-6 + 20e-6 * np.sin(phi + 0.2)),
        "right": (1e-6 + 15e-6 * np.cos(phi - 1.0), -1e-6 + 25e-6 * np.sin(phi - 1.0)),
    }
    psi = np.mod(phi + math.pi, 2 * math.pi) - math.pi
    w = 4 * omega / FS  # 4-sample edges
    kp = 5.0 * np.minimum(np.clip(0.5 + psi / w, 0, 1), np.clip(0.5 + (0.5 - psi) / w, 0, 1))
    return t, phi, orbits, kp


def test_example_rig_end_to_end(tmp_path):
    rig = load_rig(EXAMPLE_RIG)
    t, phi, orbits, kp = synthetic_run()
    channels = {}
    for plane in ("left", "right"):
        x, y = orbits[plane]
        for axis in ("x", "y"):
            p = rig.probe(plane, axis)
            ux, uy = p.direction
            channels[f"{plane}_{axis}"] = p.zero_gap_voltage + p.sign * p.sensitivity * (ux * x + uy * y)
    path = tmp_path / "run.tdms"
    write_tdms(path, {"Displacement": channels, "Keyphasor": {"kp": kp}})
    before = path.read_bytes()

    ds = to_displacement(read(path), rig)

    assert path.read_bytes() == before  # nothing written into the input
    assert ds.attrs["source_file"] == str(path.resolve()) and ds.attrs["sample_rate"] == pytest.approx(FS)
    for plane, (x, y) in orbits.items():
        np.testing.assert_allclose(ds["displacement"].sel(plane=plane, axis="x"), x, rtol=0, atol=1e-12 * 30e-6)
        np.testing.assert_allclose(ds["displacement"].sel(plane=plane, axis="y"), y, rtol=0, atol=1e-12 * 30e-6)
    # noise-free linear edges: events exact, so speed and angle are exact up to round-off
    assert ds.attrs["speed_rpm"] == pytest.approx(RPM, rel=1e-9)
    angle = ds["rotor_angle"].values
    offset = phi - angle
    np.testing.assert_allclose(offset, offset[0], atol=1e-7)
    assert offset[0] / (2 * math.pi) == pytest.approx(round(offset[0] / (2 * math.pi)), abs=1e-8)
    cal = json.loads(ds.attrs["calibration"])
    assert cal["rig_file"] == str(EXAMPLE_RIG.resolve()) and len(cal["rig_sha256"]) == 64
    flags = json.loads(ds.attrs["quality_flags"])
    assert set(flags) == {"Displacement/left_x", "Displacement/left_y", "Displacement/right_x",
                          "Displacement/right_y", "Keyphasor/kp"}


def test_real_daqmx_file_four_channels(tmp_path, realdata):
    real_file = realdata / "daqmx_interleaved_int16.tdms"
    names = ["First  Channel", "Second Chan", "Third Chan", "Fourth Chan"]
    slots = [("left", "x"), ("left", "y"), ("right", "x"), ("right", "y")]
    blocks = []
    for name, (plane, axis) in zip(names, slots):
        blocks.append(
            f'[[probe]]\nchannel = "Layer Data/{name}"\nplane = "{plane}"\naxis = "{axis}"\n'
            'sensitivity = { value = 20, unit = "mV/um" }\nzero_gap_voltage = { value = 2.5, unit = "V" }\n'
            "sign = -1\n"
        )
    rig_path = tmp_path / "real_rig.toml"
    rig_path.write_text("\n".join(blocks), encoding="utf-8")
    rig = load_rig(rig_path)

    ds = to_displacement(read(real_file), rig)

    referee = nptdms.TdmsFile.read(str(real_file))["Layer Data"]
    for name, (plane, axis) in zip(names, slots):
        volts = referee[name][:]
        expected = -(volts - 2.5) / 2e4  # axis-aligned probes, sign -1: d = -(V - V0)/S
        np.testing.assert_allclose(ds["displacement"].sel(plane=plane, axis=axis), expected, rtol=1e-14, atol=0)
    assert ds.sizes["time"] == 2000
    assert ds.attrs["sample_rate"] == pytest.approx(50_000.0, rel=1e-12)
    flags = json.loads(ds.attrs["quality_flags"])
    assert all(flags[f"Layer Data/{n}"]["clipped"]["count"] == 0 for n in names)  # all well inside ±10 V
    assert all(flags[f"Layer Data/{n}"]["nan"]["count"] == 0 for n in names)


def test_lazy_read_gives_the_same_displacement(tmp_path):
    """Large files are read lazily by the TDMS reader; the calibration must not depend on that."""
    rig = load_rig(EXAMPLE_RIG)
    t, phi, orbits, kp = synthetic_run(n=3000)
    rng = np.random.default_rng(5)
    channels = {f"{plane}_{axis}": 2.5 + 0.3 * rng.standard_normal(t.size) for plane in ("left", "right") for axis in "xy"}
    path = tmp_path / "run.tdms"
    write_tdms(path, {"Displacement": channels, "Keyphasor": {"kp": kp}})
    eager = to_displacement(read(path), rig)
    with read(path, memory_budget=0) as lazy_raw:
        lazy = to_displacement(lazy_raw, rig)
    np.testing.assert_array_equal(lazy["displacement"].values, eager["displacement"].values)
    np.testing.assert_array_equal(lazy["rotor_angle"].values, eager["rotor_angle"].values)
    assert lazy.attrs["quality_flags"] == eager.attrs["quality_flags"]
