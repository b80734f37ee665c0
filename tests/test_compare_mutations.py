"""Property tests of compare() on mutated common-data-model Datasets (issue 9 C4): whatever a user hands
in -- NaNs, wrong units, wrong dims, constant channels, nonsense attrs, time going back -- the answer is a
Comparison or one InputError line naming the record, never a traceback; warnings are our own; and the
verdict of every Comparison re-derived here from its differences (the worst |value| in the tolerance's
unit: degrees for phase_deg, 180/π per radian written out), so that a wrong unit cannot hide behind a
record that merely did not crash."""

from __future__ import annotations

import math
import warnings

import numpy as np
import xarray as xr
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from amb_validate.compare import Comparison, compare
from amb_validate.errors import AmbValidateError, AmbValidateWarning

RPM = 12000.0


def record(kind, *, fs=10000.0, n=600, seed=0):
    """A steady forward orbit of 10 um about a 5 um sag with a keyphasor angle (a valid record)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    phi = 2 * np.pi * RPM / 60 * t
    d = np.empty((n, 2, 2))
    d[:, :, 0] = -5e-6 + 10e-6 * np.cos(phi)[:, None]
    d[:, :, 1] = -5e-6 + 8e-6 * np.sin(phi)[:, None]
    d += 0.1e-6 * rng.standard_normal(d.shape)
    return xr.Dataset({"displacement": (("time", "plane", "axis"), d, {"units": "m"}),
                       "rotor_angle": ("time", phi, {"units": "rad"})},
                      coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                      attrs={"sample_rate": fs, "speed_rpm": RPM, "kind": kind, "source_file": f"<{kind} file>"})


NONSENSE = [float("nan"), float("inf"), -1.0, 0.0, "abc", "", None, [1, 2], 1e300, True]


def _set_attr(ds, draw):
    key = draw(st.sampled_from(["sample_rate", "speed_rpm", "source_file", "kind"]))
    value = draw(st.sampled_from(NONSENSE))
    if value is None:
        ds.attrs.pop(key, None)
    else:
        ds.attrs[key] = value
    return ds


def _values(ds, draw):
    x = ds["displacement"].values.astype(float)
    kind = draw(st.sampled_from(["nan", "inf", "constant", "zero", "huge", "all_nan"]))
    p, a = draw(st.integers(0, 1)), draw(st.integers(0, 1))
    i = draw(st.integers(0, x.shape[0] - 1))
    if kind == "nan":
        x[i:i + draw(st.integers(1, 50)), p, a] = np.nan
    elif kind == "inf":
        x[i, p, a] = np.inf
    elif kind == "constant":
        x[:, p, a] = 3e-6
    elif kind == "zero":
        x[:] = 0.0
    elif kind == "huge":
        x[:, p, a] *= 1e30
    else:
        x[:] = np.nan
    ds["displacement"] = (ds["displacement"].dims, x, ds["displacement"].attrs)
    return ds


def _layout(ds, draw):
    kind = draw(st.sampled_from(["units", "transpose", "rename_dim", "drop_angle", "nan_angle", "axis_labels",
                                 "one_plane", "short", "time_back", "time_dup", "time_nan", "no_displacement",
                                 "extra_dim", "int_values", "angle_back"]))
    if kind == "units":
        ds["displacement"].attrs["units"] = draw(st.sampled_from(["um", "mm", "", "V", 5]))
    elif kind == "transpose":
        ds["displacement"] = ds["displacement"].transpose("axis", "time", "plane")
    elif kind == "rename_dim":
        ds = ds.rename({"axis": "direction"})
    elif kind == "drop_angle":
        ds = ds.drop_vars("rotor_angle")
    elif kind == "nan_angle":
        ds["rotor_angle"][draw(st.integers(0, ds.sizes["time"] - 1))] = np.nan
    elif kind == "axis_labels":
        ds = ds.assign_coords(axis=draw(st.sampled_from([["u", "v"], ["x", "x"], ["y", "x"]])))
    elif kind == "one_plane":
        ds = ds.isel(plane=[0])
    elif kind == "short":
        ds = ds.isel(time=slice(0, draw(st.integers(0, 30))))
    elif kind == "time_back":
        ds = ds.assign_coords(time=ds["time"].values[::-1].copy())
    elif kind == "time_dup":
        t = ds["time"].values.copy()
        t[5] = t[4]
        ds = ds.assign_coords(time=t)
    elif kind == "time_nan":
        t = ds["time"].values.copy()
        t[draw(st.integers(0, t.size - 1))] = np.nan
        ds = ds.assign_coords(time=t)
    elif kind == "no_displacement":
        ds = ds.drop_vars("displacement")
    elif kind == "extra_dim":
        ds["displacement"] = ds["displacement"].expand_dims(run=2)
    elif kind == "int_values":
        ds["displacement"] = ds["displacement"].astype(int)
    else:
        ds["rotor_angle"] = ("time", ds["rotor_angle"].values[::-1].copy(), {"units": "rad"})
    return ds


@st.composite
def mutated_pair(draw):
    meas, sim = record("measured"), record("simulated", seed=1)
    if draw(st.booleans()):  # another rate or length on the simulated side
        sim = record("simulated", fs=draw(st.sampled_from([5000.0, 10000.0, 20000.0])),
                     n=draw(st.sampled_from([200, 600, 1500])), seed=1)
    for _ in range(draw(st.integers(1, 3))):
        which = draw(st.sampled_from(["measured", "simulated"]))
        ds = meas if which == "measured" else sim
        try:
            ds = draw(st.sampled_from([_set_attr, _values, _layout]))(ds.copy(deep=True), draw)
        except (KeyError, ValueError, TypeError, IndexError):
            continue  # this mutation does not apply to what an earlier one left (e.g. no displacement)
        if which == "measured":
            meas = ds
        else:
            sim = ds
    window = draw(st.sampled_from([None, (0.0, 0.05), (0.05, 0.02), (0.0, 1e6), (float("nan"), 1.0)]))
    tolerances = draw(st.sampled_from([None, {"ptp_rel": 0.1}, {"phase_deg": 5.0}, {"nonsense": 1}, {"ptp_rel": -1}]))
    return meas, sim, window, tolerances


#: the tolerances the cases use, with the difference they check and its scale to the tolerance's unit
BY_HAND = {"ptp_rel": ("ptp_rel", 1.0), "phase_deg": ("phase_1x_error_rad", 180.0 / math.pi)}


def _check_verdict_by_hand(result, tolerances):
    """Each check's value is the largest |difference| × scale over the channels, its verdict value <= limit;
    no defined value: no value, not passed."""
    for check in (result.verdict or {}).get("checks", []):
        name, scale = BY_HAND[check["key"]]
        values = []
        for per_plane in result.differences[name].values():
            for v in (per_plane.values() if isinstance(per_plane, dict) else [per_plane]):
                if v is not None and math.isfinite(v):
                    values.append(abs(v) * scale)
        if not values:
            assert check["value"] is None and check["passed"] is False
            continue
        assert check["value"] == max(values) or math.isclose(check["value"], max(values), rel_tol=1e-12)
        assert check["passed"] is (max(values) <= tolerances[check["key"]])


def test_verdict_by_hand_sees_a_phase_in_degrees():
    """The re-derivation itself: a simulated 1X lagging 10° more against phase_deg = 5 fails with 10 [deg]."""
    meas, sim = record("measured"), record("simulated", seed=1)
    phi = sim["rotor_angle"].values
    d = sim["displacement"].values.copy()
    d[:, :, 0] = -5e-6 + 10e-6 * np.cos(phi - math.radians(10))[:, None]
    d[:, :, 1] = -5e-6 + 8e-6 * np.sin(phi - math.radians(10))[:, None]
    sim["displacement"] = (sim["displacement"].dims, d, sim["displacement"].attrs)
    result = compare(meas, sim, tolerances={"phase_deg": 5.0})
    (check,) = result.verdict["checks"]
    assert not check["passed"] and abs(check["value"] - 10.0) < 0.5  # 0.1 µm noise on the measured side
    _check_verdict_by_hand(result, {"phase_deg": 5.0})


@settings(max_examples=150, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(mutated_pair())
def test_compare_on_mutated_records_gives_a_comparison_or_one_error_line(case):
    meas, sim, window, tolerances = case
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            result = compare(meas, sim, window=window, tolerances=tolerances)
        except AmbValidateError as exc:
            message = str(exc)
            assert "\n" not in message and message
            return
    assert isinstance(result, Comparison)
    result.to_json()  # what --json and --out write must serialise too
    _check_verdict_by_hand(result, tolerances)
    foreign = [w for w in caught if not issubclass(w.category, AmbValidateWarning)]
    assert not foreign, [f"{w.category.__name__}: {w.message}" for w in foreign]
