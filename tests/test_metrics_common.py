"""Metrics input handling, plus the Dataset builder the other ``test_metrics_*`` files import.

The builder makes common-data-model Datasets (DESIGN.md) from arrays the tests write in closed form.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr

import amb_validate.metrics as m
from amb_validate.errors import ChannelError, InputError

PLANES = ["left", "right"]
AXES = ["x", "y"]


def make_dataset(disp, fs, *, speed_hz=None, rotor_angle=None, t0=0.0, source="synthetic.tdms"):
    """Common-data-model Dataset from ``disp`` of shape (n, 2, 2) [m] sampled at ``fs`` [Hz].

    ``speed_hz`` sets attr ``speed_rpm``; ``rotor_angle`` (n,) [rad] adds the angle variable.
    """
    disp = np.asarray(disp, dtype=float)
    n = disp.shape[0]
    time = t0 + np.arange(n) / fs
    ds = xr.Dataset(
        {"displacement": (("time", "plane", "axis"), disp, {"units": "m"})},
        coords={"time": time, "plane": PLANES, "axis": AXES},
        attrs={"sample_rate": float(fs), "kind": "simulated", "source_file": source},
    )
    if speed_hz is not None:
        ds.attrs["speed_rpm"] = 60.0 * float(speed_hz)
    if rotor_angle is not None:
        ds["rotor_angle"] = ("time", np.asarray(rotor_angle, dtype=float), {"units": "rad"})
    return ds


def channels(n, **by_probe):
    """(n, 2, 2) array from keyword arrays named ``left_x``, ``right_y``, ... (missing ones are 0)."""
    out = np.zeros((n, 2, 2))
    for name, values in by_probe.items():
        plane, axis = name.split("_")
        out[:, PLANES.index(plane), AXES.index(axis)] = values
    return out


def sine_dataset(n=4000, fs=10_000.0, f=50.0, amp=1e-5):
    t = np.arange(n) / fs
    phi = 2 * np.pi * f * t
    disp = channels(n, left_x=amp * np.cos(phi), left_y=amp * np.sin(phi))
    return make_dataset(disp, fs, speed_hz=f, rotor_angle=phi)


# ---------------------------------------------------------------- input errors (one clean line each)


def test_missing_displacement_names_the_file():
    ds = sine_dataset().drop_vars("displacement")
    with pytest.raises(ChannelError, match="synthetic.tdms.*displacement"):
        m.peak_to_peak(ds)


def test_wrong_dims_rejected():
    ds = sine_dataset()
    bad = xr.Dataset({"displacement": (("time", "probe"), np.zeros((10, 4)))}, coords={"time": np.arange(10.0)})
    with pytest.raises(InputError, match="dims"):
        m.peak_to_peak(bad)
    assert m.peak_to_peak(ds.transpose("axis", "time", "plane")).shape == (2, 2)  # any dim order is fine


def test_non_uniform_time_rejected():
    ds = sine_dataset()
    t = ds["time"].values.copy()
    t[100:] += 0.3 / ds.attrs["sample_rate"]  # one step 30 % too long
    with pytest.raises(InputError, match="uniformly sampled"):
        m.peak_to_peak(ds.assign_coords(time=t))


def test_sample_rate_attr_must_match_time_step():
    ds = sine_dataset()
    ds.attrs["sample_rate"] = 2 * ds.attrs["sample_rate"]
    with pytest.raises(InputError, match="sample_rate"):
        m.peak_to_peak(ds)


def test_nan_samples_rejected_not_propagated():
    ds = sine_dataset()
    ds["displacement"][5, 0, 0] = np.nan
    with pytest.raises(InputError, match="1 non-finite"):
        m.peak_to_peak(ds)
    # outside the window they do not matter
    assert np.isfinite(m.peak_to_peak(ds, window=(0.1, 0.3)).values).all()


@pytest.mark.parametrize("window", [(0.3, 0.2), (5.0, 6.0), (0.0,), "abc"])
def test_bad_windows_rejected(window):
    with pytest.raises(InputError, match="window"):
        m.peak_to_peak(sine_dataset(), window=window)


def test_speed_needed_for_per_revolution_metrics():
    ds = sine_dataset().drop_vars("rotor_angle")
    del ds.attrs["speed_rpm"]
    for func in (m.peak_to_peak_per_revolution, m.ellipse_1x, m.order_amplitudes, m.subsynchronous_rms):
        with pytest.raises(InputError, match="speed"):
            func(ds)


def test_decreasing_rotor_angle_rejected():
    ds = sine_dataset()
    ds["rotor_angle"] = -ds["rotor_angle"]
    with pytest.raises(InputError, match="does not increase"):
        m.ellipse_1x(ds)


def test_window_shorter_than_a_revolution_rejected():
    with pytest.raises(InputError, match="no whole revolution"):
        m.peak_to_peak_per_revolution(sine_dataset(), window=(0.0, 0.015))


def test_dataarray_with_speed_keyword_equals_dataset():
    """The bare displacement DataArray plus speed_rpm/rotor_angle gives the same numbers as the Dataset."""
    ds = sine_dataset()
    a = m.ellipse_1x(ds)
    b = m.ellipse_1x(ds["displacement"], rotor_angle=ds["rotor_angle"])
    xr.testing.assert_allclose(a["semi_major"], b["semi_major"])
    c = m.peak_to_peak_per_revolution(ds["displacement"], speed_rpm=3000.0)
    assert c.attrs["n_revolutions"] == 20  # 4000 samples at 200 per revolution


def test_nested_dict_is_plain_json():
    d = m.nested_dict(m.peak_to_peak(sine_dataset()))
    assert set(d) == {"left", "right"} and set(d["left"]) == {"x", "y"}
    assert json.loads(json.dumps(d, allow_nan=False)) == d


def test_revolutions_are_keyphasor_to_keyphasor_with_record_indices():
    """rotor_angle = 2 pi (k - 50) / 200 (mark at samples 50, 250, ...): in the window starting at
    sample 120 the whole revolutions are [250, 450), [450, 650), ...; indices refer to the record."""
    n, per_rev = 2000, 200
    k = np.arange(n)
    phi = 2 * np.pi * (k - 50) / per_rev
    ds = make_dataset(np.zeros((n, 2, 2)), 10_000.0, rotor_angle=phi)
    rev = m.revolutions(ds, window=(120 / 10_000.0, 1.0))
    np.testing.assert_array_equal(rev["start_index"].values, np.arange(250, 1851, 200)[:-1])
    np.testing.assert_array_equal(rev["stop_index"].values - rev["start_index"].values, 200)
    np.testing.assert_allclose(rev["duration"].values, 0.02)
    assert rev["stop_index"].values[-1] == 1850  # the next mark (2050) is beyond the record


def test_model_channels_map_a_records_own_order_onto_the_models():
    """A record with its axes stored y before x and only the right plane: the model's channels it holds are right x
    (model index 2) and right y (3), found in rows 1 and 0 of its columns (by hand); a record of none of them gives
    nothing."""
    from amb_validate.metrics._common import MODEL_CHANNELS, model_channels, prepare

    t = np.arange(200) / 1000.0
    disp = np.random.default_rng(3).normal(0.0, 1e-6, (t.size, 1, 2))
    ds = xr.Dataset({"displacement": (("time", "plane", "axis"), disp, {"units": "m"})},
                    coords={"time": t, "plane": ["right"], "axis": ["y", "x"]}, attrs={"sample_rate": 1000.0})
    rec = prepare(ds, speed_rpm=3000.0)
    index, rows = model_channels(rec)
    assert [MODEL_CHANNELS[k] for k in index] == [("right", "x"), ("right", "y")] and index == [2, 3] and rows == [1, 0]
    np.testing.assert_array_equal(rec.cols[rows[0]], disp[:, 0, 1])  # right x is the record's second axis
    other = ds.assign_coords(plane=["middle"])
    assert model_channels(prepare(other, speed_rpm=3000.0)) == ([], [])
