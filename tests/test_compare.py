"""compare(): alignment, differences, reductions, verdict, serialisation, on constructed records whose
differences are known in closed form (ellipse orbits, a scale factor, a phase shift, white noise)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from amb_validate.compare import PAPER_PTP_REDUCTION, TOLERANCE_KEYS, Comparison, compare, reduction, resample
from amb_validate.errors import DataQualityWarning, InputError
from helpers import minimal_record  # tests/helpers.py

RPM = 12000.0
F1 = RPM / 60.0
# per plane: semi-axes along x and y [m], phase lag [rad], sag [m]
ORBITS = [(20e-6, 12e-6, 0.4, -15e-6), (10e-6, 8e-6, -0.8, -12e-6)]


def make_record(scale=1.0, dphase=0.0, *, fs=20000.0, t_end=0.1, angle0=0.3, tilt=0.0, noise=0.0,
                seed=0, kind="measured", rotor_angle=True, rpm=RPM):
    """Ellipse orbits ``x = A cos(phi - th)``, ``y = B sin(phi - th)`` (forward whirl) about a sag,
    rotated by ``tilt``, 1X amplitudes times ``scale``, phases lagging ``dphase`` more."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(t_end * fs))) / fs
    phi = 2 * np.pi * rpm / 60.0 * t + angle0
    x = np.empty((t.size, 2, 2))
    c, s = math.cos(tilt), math.sin(tilt)
    for p, (a, b, th, sag) in enumerate(ORBITS):
        u = scale * a * np.cos(phi - th - dphase)
        v = scale * b * np.sin(phi - th - dphase)
        x[:, p, 0] = sag + c * u - s * v
        x[:, p, 1] = sag + s * u + c * v
    x += noise * rng.standard_normal(x.shape)
    ds = xr.Dataset({"displacement": (("time", "plane", "axis"), x, {"units": "m"})},
                    coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                    attrs={"sample_rate": fs, "speed_rpm": rpm, "kind": kind, "source_file": f"<{kind}>"})
    if rotor_angle:
        ds["rotor_angle"] = ("time", phi, {"units": "rad"})
    return ds


def _all(nested):
    """Every number of a nested {plane: {axis: v}} / {plane: v} dict."""
    out = []
    for v in nested.values():
        out.extend(v.values() if isinstance(v, dict) else [v])
    return np.asarray(out, dtype=float)


def test_identical_records_give_zero_differences_and_pass():
    m = make_record(noise=0.2e-6)
    cmp = compare(m, m.copy(), tolerances={k: 0.0 for k in TOLERANCE_KEYS if k != "reduction_abs"})
    below = cmp.options["below_noise"]
    for name, nested in cmp.differences.items():
        values = _all(nested)
        assert np.all(values[np.isfinite(values)] == 0.0), name
        assert np.isnan(values).sum() == len(below.get(name, {})), name  # undefined only where below noise
    assert cmp.passed is True


def test_scaled_ellipse_gives_ten_percent_errors():
    """Simulated = measured 1X motion scaled by 1.1 on the same samples: every size error is +10 %
    exactly (p-p of sampled sinusoids scales too), phases and tilt agree."""
    cmp = compare(make_record(), make_record(1.1, kind="simulated"))
    d = cmp.differences
    for name in ("ptp_rel", "ptp_rev_mean_rel", "smax_rel", "amplitude_1x_rel", "semi_major_rel", "semi_minor_rel"):
        np.testing.assert_allclose(_all(d[name]), 0.1, rtol=1e-9, err_msg=name)
    np.testing.assert_allclose(_all(d["phase_1x_error_rad"]), 0.0, atol=1e-9)
    np.testing.assert_allclose(_all(d["tilt_error_rad"]), 0.0, atol=1e-9)
    np.testing.assert_allclose(_all(d["mean_position_difference_m"]), 0.0, atol=1e-15)


def test_phase_shift_of_20_degrees():
    cmp = compare(make_record(), make_record(dphase=math.radians(20), kind="simulated"))
    np.testing.assert_allclose(np.degrees(_all(cmp.differences["phase_1x_error_rad"])), 20.0, atol=1e-6)
    np.testing.assert_allclose(_all(cmp.differences["amplitude_1x_rel"]), 0.0, atol=1e-9)
    # the orbit shape does not depend on the phase
    np.testing.assert_allclose(_all(cmp.differences["semi_major_rel"]), 0.0, atol=1e-9)


def test_phase_error_is_wrapped_to_plus_minus_180():
    cmp = compare(make_record(), make_record(dphase=math.radians(350), kind="simulated"))
    np.testing.assert_allclose(np.degrees(_all(cmp.differences["phase_1x_error_rad"])), -10.0, atol=1e-6)


def test_tilt_error_is_wrapped_to_plus_minus_90():
    """Major axes at +85 and -85 degrees are 10 degrees apart (an axis has no direction)."""
    cmp = compare(make_record(tilt=math.radians(85)), make_record(tilt=math.radians(-85), kind="simulated"))
    np.testing.assert_allclose(np.degrees(_all(cmp.differences["tilt_error_rad"])), 10.0, atol=1e-6)


def test_log_spectral_distance_of_scaled_white_noise():
    """PSD of 1.1 x noise is 1.21 x the PSD in every bin: LSD = 20 log10(1.1) dB (closed form)."""
    m = make_record(scale=0.0, noise=1e-6, seed=3)
    s = m.copy(deep=True)
    s["displacement"] = m["displacement"] * 1.1
    cmp = compare(m, s)
    np.testing.assert_allclose(_all(cmp.differences["lsd_db"]), 20 * math.log10(1.1), rtol=1e-9)
    band = cmp.options["lsd"]["band_hz"]
    assert band[0] == pytest.approx(0.25 * F1) and band[1] == pytest.approx(10 * F1)


def test_windows_are_whole_revolutions_starting_at_a_mark():
    m, s = make_record(angle0=0.3), make_record(angle0=2.0, kind="simulated", t_end=0.12)
    cmp = compare(m, s)
    n = cmp.options["n_revolutions"]
    for role, ds in cmp.aligned.items():
        phi = ds["rotor_angle"].values
        dphi = 2 * np.pi * F1 / ds.attrs["sample_rate"]
        assert np.mod(phi[0], 2 * np.pi) < dphi  # first sample at (just after) a keyphasor mark
        assert (phi[-1] + dphi - phi[0]) / (2 * np.pi) == pytest.approx(n, abs=1.01 * dphi / (2 * np.pi))
        assert ds["time"].values[0] >= 0.02  # default settle
    # 0.02 .. 0.1 s at 200 Hz holds 16 marks -> 15 whole revolutions in the shorter (measured) record
    assert n == 15
    assert len(cmp.per_revolution["measured"]["left"]["x"]) == n


def test_resampling_to_the_slower_rate():
    """Simulated at 2.5x the rate (polyphase path) and at an irrational ratio (filter + interpolation)."""
    m = make_record()
    for fs in (50000.0, 20000.0 * math.sqrt(3)):
        cmp = compare(m, make_record(1.1, fs=fs, kind="simulated"))
        assert cmp.options["sample_rate_hz"] == 20000.0
        assert "simulated" in cmp.options["resampled"]
        np.testing.assert_allclose(_all(cmp.differences["amplitude_1x_rel"]), 0.1, atol=2e-3)
        np.testing.assert_allclose(np.degrees(_all(cmp.differences["phase_1x_error_rad"])), 0.0, atol=0.1)


def test_resample_keeps_a_sinusoid():
    ds = make_record(fs=50000.0)
    out = resample(ds, 20000.0)
    assert out.attrs["sample_rate"] == 20000.0
    t = out["time"].values
    assert t[-1] <= ds["time"].values[-1]
    np.testing.assert_allclose(np.diff(t), 1 / 20000.0, rtol=1e-9)
    ref = make_record(fs=20000.0).interp(time=t)
    core = slice(100, -100)  # filter edge effects at both ends
    err = np.abs(out["displacement"].values[core] - ref["displacement"].values[core]).max()
    assert err < 1e-3 * 20e-6


def test_reductions_and_the_paper_values():
    """Baselines with 1X amplitudes 1/(1 - r): the reduction 1 - with/without is r exactly."""
    m, s = make_record(), make_record(kind="simulated")
    bm = make_record(1 / (1 - 0.30))
    bs = make_record(1 / (1 - 0.35), kind="simulated")
    cmp = compare(m, s, baseline_measured=bm, baseline_simulated=bs, tolerances={"reduction_abs": 0.06})
    np.testing.assert_allclose(_all(cmp.reductions["measured"]["ptp_m"]), 0.30, rtol=1e-9)
    np.testing.assert_allclose(_all(cmp.reductions["simulated"]["amplitude_1x_m"]), 0.35, rtol=1e-9)
    np.testing.assert_allclose(_all(cmp.differences["reduction_ptp_difference"]), 0.05, rtol=1e-9)
    assert cmp.passed is True
    assert cmp.paper["measured"] == 0.30 and cmp.paper["simulated"] == 0.35
    r = reduction(bm, m)
    np.testing.assert_allclose(_all(r["ptp_m"]), 0.30, rtol=1e-9)


def test_paper_quotes_are_verbatim():
    """The quoted sentences are in the seed paper's text (skipped when the paper is not beside the repo)."""
    paper = Path(__file__).resolve().parents[2] / "shared" / "seeds" / "000_02db62cf8100eb73.txt"
    if not paper.is_file():
        pytest.skip("seed paper not found")
    text = " ".join(paper.read_text(encoding="utf-8").split())
    for key in ("quote_measured", "quote_simulated"):
        quote = PAPER_PTP_REDUCTION[key].split("'")[1]
        assert quote in text


def test_verdict_names_the_worst_channel_and_respects_channel_selection():
    m = make_record()
    s = m.copy(deep=True)
    s["displacement"].loc[dict(plane="right", axis="y")] *= 1.2
    cmp = compare(m, s, tolerances={"ptp_rel": 0.1})
    (check,) = cmp.verdict["checks"]
    assert not check["passed"] and check["channel"] == "right.y"
    assert check["value"] == pytest.approx(0.2, rel=1e-9)
    assert compare(m, s, tolerances={"ptp_rel": 0.1}, channels=["left.x", "left.y"]).passed is True


def test_bad_tolerances_and_channels():
    m = make_record()
    with pytest.raises(InputError, match="unknown tolerance"):
        compare(m, m, tolerances={"ptp": 0.1})
    with pytest.raises(InputError, match=">= 0"):
        compare(m, m, tolerances={"ptp_rel": -1})
    with pytest.raises(InputError, match="both baselines"):
        compare(m, m, tolerances={"reduction_abs": 0.1})
    with pytest.raises(InputError, match="rotor_angle"):
        compare(m, make_record(rotor_angle=False), tolerances={"phase_deg": 10})
    with pytest.raises(InputError, match="unknown channel"):
        compare(m, m, channels=["middle.z"])
    with pytest.raises(InputError, match="need a simulated record"):
        compare(m, tolerances={"ptp_rel": 0.1})


def test_bad_records():
    m = make_record()
    with pytest.raises(InputError, match="no 'displacement'"):
        compare(m, m.drop_vars("displacement"))
    with pytest.raises(InputError, match="differ"):
        compare(m, m.assign_coords(plane=["a", "b"]))
    with pytest.raises(InputError, match="no whole revolution"):
        compare(m, m, window=(0.05, 0.052))
    with pytest.raises(InputError, match="neither 'rotor_angle' nor"):
        ds = make_record(rotor_angle=False)
        del ds.attrs["speed_rpm"]
        compare(m, ds)


def test_without_rotor_angle_phases_are_not_compared():
    cmp = compare(make_record(rotor_angle=False), make_record(1.1, rotor_angle=False, kind="simulated"))
    assert all(v is None for v in _all_objects(cmp.differences["phase_1x_error_rad"]))
    np.testing.assert_allclose(_all(cmp.differences["amplitude_1x_rel"]), 0.1, rtol=1e-9)
    json.loads(cmp.to_json())  # strict JSON: NaN became null


def _all_objects(nested):
    out = []
    for v in nested.values():
        out.extend(v.values() if isinstance(v, dict) else [v])
    return out


def test_speed_mismatch_warns():
    with pytest.warns(DataQualityWarning, match="speed"):
        compare(make_record(), make_record(rpm=RPM * 1.05, kind="simulated"))


def test_json_round_trip():
    cmp = compare(make_record(noise=1e-7), make_record(1.1, kind="simulated"),
                  baseline_measured=make_record(1.4), tolerances={"ptp_rel": 0.2})
    text = cmp.to_json()
    back = Comparison.from_json(text)
    assert back.to_json() == text
    assert back.passed is True and back.verdict == json.loads(text)["verdict"]
    with pytest.raises(InputError, match="schema"):
        Comparison.from_json('{"schema": "something else"}')


def test_to_dataset_is_netcdf_safe(tmp_path):
    cmp = compare(make_record(), make_record(1.1, kind="simulated"), baseline_measured=make_record(1.4),
                  tolerances={"ptp_rel": 0.05})
    ds = cmp.to_dataset()
    np.testing.assert_allclose(ds["diff_ptp_rel"].values, 0.1, rtol=1e-9)
    assert list(ds["ptp_m"]["role"].values) == ["measured", "simulated", "baseline_measured"]
    assert ds["ptp_per_revolution"].sizes["revolution"] == cmp.options["n_revolutions"]
    path = tmp_path / "c.nc"
    ds.to_netcdf(path)
    back = xr.load_dataset(path)
    assert json.loads(back.attrs["verdict"])["passed"] is False
    np.testing.assert_allclose(back["reduction_ptp_m"].sel(side="measured").values, 1 - 1 / 1.4, rtol=1e-9)


def test_tilt_of_round_orbits_is_not_compared():
    """A circle has no major axis: its tilt error is undefined (None), listed as not available, and a
    tilt check with no defined value fails rather than passing vacuously."""
    m = make_record()
    circ = m.copy(deep=True)
    phi = circ["rotor_angle"].values
    for p, r in (("left", 10e-6), ("right", 5e-6)):
        circ["displacement"].loc[dict(plane=p, axis="x")] = r * np.cos(phi)
        circ["displacement"].loc[dict(plane=p, axis="y")] = r * np.sin(phi)
    cmp = compare(circ, circ.copy(deep=True), tolerances={"tilt_deg": 5.0})
    assert cmp.differences["tilt_error_rad"] == {"left": None, "right": None}
    (check,) = cmp.verdict["checks"]
    assert check["passed"] is False and check["not_available"] == ["left", "right"]


def test_repr_is_short_and_the_notebook_view_is_a_table():
    """print(cmp) was 21 k characters (the dataclass repr of every metric and trace)."""
    cmp = compare(make_record(), make_record(1.1), baseline_measured=make_record(1.3))
    text = repr(cmp)
    assert len(text) < 1500 and text.startswith("<amb_validate.Comparison")
    assert "p-p [µm]" in text and "left x" in text and "verdict: none" in text
    html = cmp._repr_html_()
    assert "<table>" in html and "sim vs meas" in html and len(html) < 5000


def _ramp_record(rpm0, rpm1, *, kind="measured", t_end=0.2, fs=20000.0, profile_attr=False):
    """The ellipse orbits of make_record on a shaft whose speed ramps from rpm0 to rpm1 over the record."""
    from amb_validate.model.speed_profile import SpeedProfile

    ramp = SpeedProfile.ramp(rpm0, rpm1, 0.0, t_end)
    ds = make_record(kind=kind, t_end=t_end, fs=fs, rpm=0.5 * (rpm0 + rpm1))
    t = ds["time"].values
    phi = ramp.angle(t) + 0.3
    for p, (a, b, th, sag) in enumerate(ORBITS):
        ds["displacement"].values[:, p, 0] = sag + a * np.cos(phi - th)
        ds["displacement"].values[:, p, 1] = sag + b * np.sin(phi - th)
    ds["rotor_angle"] = ("time", phi, {"units": "rad"})
    if profile_attr:
        ds.attrs["speed_profile"] = ramp.to_json()
    return ds


def test_run_up_compared_with_a_constant_speed_simulation_warns():
    """The case of the issue: a run-up 10 090 -> 13 935 r/min against a constant 12 008 r/min (equal means, so
    the mean-speed check is silent); the simulation following the same ramp, and a steady pair, do not warn."""
    import warnings

    meas = _ramp_record(10090, 13935)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*differs from the measured")  # the window's mean differs too
        _check_run_up_warning(meas)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DataQualityWarning)
        compare(meas, _ramp_record(10090, 13935, kind="simulated", profile_attr=True))
        compare(make_record(), make_record(kind="simulated"))


def _check_run_up_warning(meas):
    with pytest.warns(DataQualityWarning, match=r"varies from 10[0-9]{3}.* to 13[0-9]{3}.*constant 12012(\.[0-9])? r/min"):
        compare(meas, make_record(kind="simulated", t_end=0.2, rpm=0.5 * (10090 + 13935)))


def test_sample_rate_attribute_contradicting_the_time_is_one_error():
    """A sample_rate attr of 1e300 Hz on a 20 kHz record went into the resampling filter design
    (LinAlgError: Singular matrix); a non-number one was a ValueError."""
    m = make_record()
    bad = m.copy()
    bad.attrs["sample_rate"] = 1e300
    with pytest.raises(InputError, match=r"<measured>: attribute sample_rate = 1e\+300 Hz disagrees with the time"):
        compare(m, bad)
    for value in ("abc", -1.0, 0.0, float("inf")):
        bad.attrs["sample_rate"] = value
        with pytest.raises(InputError, match=r"<measured>: attribute sample_rate = .* is not a positive number"):
            compare(m, bad)
    bad.attrs["sample_rate"] = float("nan")  # what a reader writes when it knows no rate: the time says it
    assert compare(m, bad).options is not None


def test_compare_refuses_displacement_not_in_metres():
    # a record in micrometres used to give "+92 075 438 %" differences
    t = np.arange(800) / 10000.0
    with pytest.raises(InputError, match="metres"):
        compare(minimal_record(t), minimal_record(t, units="um"))


def test_compare_refuses_time_running_backwards():
    # used to be an IndexError traceback inside the alignment
    t = np.arange(800) / 10000.0
    backwards = minimal_record(t).isel(time=slice(None, None, -1))
    with pytest.raises(InputError, match="strictly increasing"):
        compare(minimal_record(t), backwards)


def test_constant_records_warn_and_give_no_numpy_warnings():
    """Zeroed (dead) records: the log-spectral distance was 0/0 (a RuntimeWarning leaked from numpy) and
    the infinite relative differences passed without a word (found by test_compare_mutations)."""
    import warnings

    m = make_record()
    dead = m.copy(deep=True)
    dead["displacement"][:] = 0.0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cmp = compare(dead, dead.copy(deep=True))
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)]
    assert any(issubclass(w.category, DataQualityWarning) and "left.x, left.y, right.x, right.y hold one constant"
               in str(w.message) for w in caught)
    assert np.all(cmp.differences["lsd_db"]["left"]["x"] == 0.0)


def test_channels_may_be_named_as_the_readme_and_the_rig_files_name_them():
    """Issue 26 (new user): ``--channel left_x`` was refused while the README names probes ``left_x``.
    Reference: the README's channel-name convention (plane and axis, either spelling); ``left_x``,
    ``Left X`` and ``left.x`` select the same probe, giving the same table; a wrong name still fails."""
    m, s = make_record(), make_record(scale=1.1, kind="simulated")
    by_dot = compare(m, s, channels=["left.x", "right.y"])
    by_underscore = compare(m, s, channels=["left_x", "Right Y"])
    assert by_underscore.options["channels_checked"] == by_dot.options["channels_checked"] == ["left.x", "right.y"]
    assert by_underscore.table(["left_x"]) == by_dot.table(["left.x"])
    assert "right x" not in by_underscore.table(["left_x", "right_y"])
    with pytest.raises(InputError, match="front_x"):
        compare(m, s, channels=["front_x"])
