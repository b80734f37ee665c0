"""Run-up analysis: order tracking, slow-roll compensation, critical speeds and AF (API 684), waterfall,
the result object — against closed forms and the closed-form linear model."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import xarray as xr

from amb_validate.errors import InputError
from amb_validate.model import frequency_response as fr
from amb_validate.model.params import load_params
from amb_validate.model.critical_speeds import mode_crossings
from amb_validate.model.speed_profile import RPM, SpeedProfile
from amb_validate.runup import order_track, read_critical_speeds, runup, slow_roll_compensate, waterfall
from amb_validate.sim import simulate

FS = 10_000.0


def _record(t, phi, disp, **attrs):
    return xr.Dataset({"displacement": (("time", "plane", "axis"), disp, {"units": "m"}),
                       "rotor_angle": ("time", phi, {"units": "rad"})},
                      coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                      attrs={"sample_rate": FS, "kind": "measured", **attrs})


def _orders_record(prof, duration, a1=3e-6, th1=0.7, a2=1e-6, th2=-2.0, mean=(-4e-6, 2e-6)):
    t = np.arange(int(duration * FS) + 1) / FS
    phi = prof.angle(t)
    disp = np.empty((t.size, 2, 2))
    for i in range(2):
        disp[:, i, 0] = mean[0] + a1 * np.cos(phi - th1) + a2 * np.cos(2 * phi - th2)
        disp[:, i, 1] = mean[1] + a1 * np.sin(phi - th1) + a2 * np.sin(2 * phi - th2)  # forward circle
    return t, phi, _record(t, phi, disp)


def test_order_track_recovers_constant_orders_on_a_ramp_exactly():
    """x = m + A1 cos(φ − θ1) + A2 cos(2φ − θ2) on a 3 000 → 9 000 r/min ramp: every revolution gives the
    amplitudes, lags and mean exactly (least squares in the shaft angle; closed form), and its speed is the
    profile's mean speed over it."""
    prof = SpeedProfile.ramp(3000, 9000, 0.0, 1.0)
    t, phi, ds = _orders_record(prof, 1.0)
    tr = order_track(ds)
    amp = tr["amplitude"].sel(plane="left")
    np.testing.assert_allclose(amp.sel(order=1.0, axis="x"), 3e-6, rtol=1e-9)
    np.testing.assert_allclose(amp.sel(order=2.0, axis="x"), 1e-6, rtol=1e-9)
    np.testing.assert_allclose(tr["phase"].sel(order=1.0, plane="left", axis="x"), 0.7, atol=1e-9)
    np.testing.assert_allclose(tr["phase"].sel(order=1.0, plane="left", axis="y"), 0.7 + np.pi / 2, atol=1e-9)
    np.testing.assert_allclose(tr["phase"].sel(order=2.0, plane="left", axis="x"), 2 * np.pi - 2.0, atol=1e-9)  # lags in [0, 2π)
    np.testing.assert_allclose(tr["mean_position"].sel(plane="left", axis="x"), -4e-6, rtol=1e-9)
    t0, t1 = tr["start_time"].values, tr["start_time"].values + tr["duration"].values
    expected = (prof.angle(t1) - prof.angle(t0)) / (t1 - t0) / RPM
    np.testing.assert_allclose(tr["speed_rpm"].values, expected, rtol=1e-12)
    assert tr.sizes["point"] == int(phi[-1] // (2 * np.pi)) - 1 or tr.sizes["point"] == int(phi[-1] // (2 * np.pi))
    two = order_track(ds, revolutions_per_point=2)
    assert two.sizes["point"] == tr.sizes["point"] // 2


def test_slow_roll_compensation_removes_a_runout_vector():
    """Runout (a vector fixed on the shaft, here 2 µm at 40°) plus a speed-dependent response: after
    subtracting the slow-roll vector the response minus its own slow-roll value is left (exact)."""
    prof = SpeedProfile.ramp(1000, 8000, 0.0, 1.5)
    t = np.arange(int(1.5 * FS) + 1) / FS
    phi, w = prof.angle(t), prof.speed(t)
    resp = 5e-6 * (w / w.max()) ** 2  # grows with speed, in phase
    runout = 2e-6
    disp = np.zeros((t.size, 2, 2))
    disp[:, :, 0] = (resp * np.cos(phi) + runout * np.cos(phi - np.radians(40)))[:, None]
    disp[:, :, 1] = (resp * np.sin(phi) + runout * np.sin(phi - np.radians(40)))[:, None]
    tr = slow_roll_compensate(order_track(_record(t, phi, disp)), 1000, revolutions=3)
    vec = (tr["compensated_vector_real"] + 1j * tr["compensated_vector_imag"]).sel(order=1.0, plane="left", axis="x")
    raw = (tr["vector_real"] + 1j * tr["vector_imag"]).sel(order=1.0, plane="left", axis="x")
    runout_est = (tr["slow_roll_vector_real"] + 1j * tr["slow_roll_vector_imag"]).sel(order=1.0, plane="left", axis="x")
    first3 = json.loads(tr.attrs["slow_roll_points"])
    resp_sr = raw.values[first3].mean() - runout * np.exp(-1j * np.radians(40))  # response part of the slow roll
    np.testing.assert_allclose(runout_est.values, runout * np.exp(-1j * np.radians(40)) + resp_sr, rtol=1e-9)
    np.testing.assert_allclose(vec.values, raw.values - runout_est.values, rtol=1e-12)
    # what is left is the response minus its (small) slow-roll value: in phase with the unbalance
    assert np.all(np.abs(np.angle(vec.values[10:])) < 0.02)
    with pytest.raises(InputError, match="outside the tracked speeds"):
        slow_roll_compensate(order_track(_record(t, phi, disp)), 200)


@pytest.mark.parametrize("zeta", [0.02, 0.05, 0.1])
def test_half_power_af_of_a_one_mode_response_is_one_over_two_zeta(zeta):
    """API 684's AF = N_c/(N_2 − N_1) of the 1-DOF unbalance response r²/(1 − r² + 2jζr) (closed form):
    1/(2ζ) up to O(ζ²) (measured 24.96, 9.90, 4.80); the phase changes by 90° across the half-power band."""
    r = np.linspace(0.3, 2.0, 4001)
    (c,) = read_critical_speeds(10000 * r, r**2 / (1 - r**2 + 2j * zeta * r))
    assert c["method"] == "1X peak"
    assert c["amplification_factor"] == pytest.approx(1 / (2 * zeta), rel=5 * zeta**2 + 1e-3)
    assert c["speed_peak_rpm"] == pytest.approx(10000, rel=2 * zeta**2 + 1e-3)
    assert c["phase_change_deg"] == pytest.approx(90.0, abs=1.0)
    ref = read_critical_speeds(10000 * r, r**2 / (1 - r**2 + 2j * zeta * r), phase_reference_deg=0.0)[0]
    assert ref["speed_phase_rpm"] == pytest.approx(10000, rel=1e-4)  # lag = 90° exactly at ω_n



def test_a_constant_speed_record_reads_no_critical_speed_and_no_damping():
    """Issue 26 (new user): ``runup`` on the constant-speed recording concluded "no resonance
    amplification: critically damped".  Reference (property): at one speed a 1X curve holds one point of
    the response; neither a peak nor a phase passing 90° can be read from it, whatever the damping — the
    heavily (ζ = 0.6) and the lightly (ζ = 0.02) damped 1-DOF responses r²/(1 − r² + 2jζr) at 12 000 ± 1
    r/min, around a 10 000 r/min mode, read the same: nothing."""
    rpm = 12000.0 + np.linspace(-1.0, 1.0, 79)
    r = rpm / 10000.0
    for zeta in (0.6, 0.02):
        (c,) = read_critical_speeds(rpm, r**2 / (1 - r**2 + 2j * zeta * r), phase_reference_deg=0.0)
        assert c["method"] == "no reading"
        assert math.isnan(c["speed_phase_rpm"]) and math.isnan(c["amplification_factor"])
        assert "critically damped" not in c["note"] and "says nothing about damping" in c["note"]
    (c,) = read_critical_speeds(12000.0 * (1 + np.linspace(0, 0.011, 50)), np.ones(50, complex))
    assert c["method"] == "phase only"  # a 1.1 % speed change is a (short) run-up: read as one


def test_no_peak_means_critically_damped_only_where_the_phase_passes_through():
    """Without a 1X peak the phase decides (1-DOF closed form, ζ = 0.8): a range through the mode
    (3 000–20 000 r/min about 10 000) has the lag 90° past the in-phase lag inside it — a critically
    damped mode; a range below the mode (1 000–4 000 r/min) has not — no critical speed there, and no
    damping claim."""
    for lo, hi, crossed in ((3000.0, 20000.0, True), (1000.0, 4000.0, False)):
        rpm = np.linspace(lo, hi, 300)
        r = rpm / 10000.0
        (c,) = read_critical_speeds(rpm, r**2 / (1 - r**2 + 1.6j * r), phase_reference_deg=0.0)
        assert c["method"] == "phase only"
        assert ("critically damped" in c["note"]) is crossed, c["note"]
        assert math.isfinite(c["speed_phase_rpm"]) is crossed
        if crossed:
            assert c["speed_phase_rpm"] == pytest.approx(10000.0, rel=2e-3)  # lag 90° at ω_n exactly
        else:
            assert "no critical speed in this range" in c["note"]

def _simulated_run_up(params, rpm0, rpm1, duration):
    """The kernels through a ramp from the periodic steady state at rpm0, analysed (no waterfall, β = 0)."""
    prof = SpeedProfile.ramp(rpm0, rpm1, 0.0, duration)
    t = np.arange(int(duration * FS) + 1) / FS
    y_static, y_hat = fr.linear_steady_state(params, float(prof.speed(0.0)))
    run = simulate(params, speed_profile=prof, t_out=t, y0=y_static + y_hat.real, blocks=False)
    return runup(run.to_dataset(), waterfall_lines=0, unbalance_angle_deg=0.0)


def test_simulated_run_up_reads_the_closed_form_critical_speed_and_af():
    """A slow simulated run-up (kernels, 8 000 → 14 000 r/min in 8 s) of the lightly damped variant
    (kd / 10) against the closed forms: N_c within 1 % of the eigenvalue crossing (10 919 r/min), AF
    within 5 % of 1/(2ζ) = 8.73 and of the steady response's half-power AF."""
    light = load_params().replace(amb__kd=load_params().amb.kd * 0.1)
    first = mode_crossings(light, 2600, 30000)[0]
    res = _simulated_run_up(light, 8000, 14000, 8.0)
    left_x = res.summary("left", "x")
    (peak,) = [c for c in left_x if c["method"] == "1X peak"]
    assert peak["speed_peak_rpm"] == pytest.approx(first.speed_rpm, rel=0.01)
    assert peak["speed_phase_rpm"] == pytest.approx(first.speed_rpm, rel=0.01)
    assert peak["amplification_factor"] == pytest.approx(first.amplification_estimate, rel=0.05)
    rpm = np.linspace(8000, 14000, 6001)
    (steady,) = read_critical_speeds(rpm, fr.unbalance_response(light, rpm * RPM)[:, 0])
    assert peak["amplification_factor"] == pytest.approx(steady["amplification_factor"], rel=0.05)


def test_paper_model_has_no_peak_and_the_phase_reads_the_critical_speed():
    """The paper's gains (ζ = 0.575): no 1X peak in 3 000–16 000 r/min; with the unbalance angle known
    (β = 0), the lag passes 90° at the eigenvalue crossing 11 434 r/min (within 0.5 %)."""
    params = load_params()
    first = mode_crossings(params, 2000, 30000)[0]
    res = _simulated_run_up(params, 3000, 16000, 2.0)
    for c in res.critical_speeds:
        assert c["method"] == "phase only" and math.isnan(c["amplification_factor"])
        assert c["speed_phase_rpm"] == pytest.approx(first.speed_rpm, rel=0.005)
    assert res.info["direction"] == "run-up"


def test_waterfall_shows_the_orders_at_their_frequencies():
    """A 1X + 2X signal on a ramp: each line's largest bin is the 1X of its segment's speed (within a bin)."""
    prof = SpeedProfile.ramp(3000, 9000, 0.0, 2.0)
    _t, _phi, ds = _orders_record(prof, 2.0)
    wf = waterfall(ds, n_lines=20, nperseg=1024)
    assert wf.sizes["line"] == 20 and wf.attrs["nperseg"] == 1024
    spec = wf.sel(plane="left", axis="x")
    f_peak = spec["frequency"].values[np.argmax(spec.values, axis=1)]
    np.testing.assert_allclose(f_peak, wf["speed_rpm"].values / 60.0, atol=FS / 1024)
    assert float(spec["frequency"].max()) <= 5 * 9000 / 60.0 + FS / 1024  # default max_order 5


def test_result_object_round_trips_and_displays(tmp_path):
    prof = SpeedProfile.ramp(3000, 9000, 0.0, 1.0)
    _t, _phi, ds = _orders_record(prof, 1.0)
    res = runup(ds, slow_roll_rpm=3000, waterfall_lines=8, clearance=2.5e-4, backup_clearance=1.25e-4)
    assert repr(res).startswith("<RunupResult run-up 30") and "<table>" in res._repr_html_()
    assert "slow roll 3000 r/min subtracted" in res.table()
    doc = json.loads(res.to_json())
    assert doc["schema"] == "amb_validate.runup/1" and len(doc["speed_rpm"]) == res.track.sizes["point"]
    back = xr.load_dataset(res.save(tmp_path / "runup.nc"))
    np.testing.assert_array_equal(back["amplitude"].values, res.track["amplitude"].values)
    assert back["waterfall"].sizes["line"] == 8
    assert json.loads(back.attrs["critical_speeds"]) == json.loads(json.dumps(res.to_dict()["critical_speeds"]).replace("NaN", "null"))
    for kind in ("bode", "polar", "waterfall", "centreline"):
        assert res.plot(kind).axes
    with pytest.raises(InputError, match="unknown run-up plot"):
        res.plot("nyquist3d")


def test_records_without_keyphasor_are_refused():
    t = np.arange(1000) / FS
    ds = xr.Dataset({"displacement": (("time", "plane", "axis"), np.zeros((1000, 2, 2)))},
                    coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]}, attrs={"speed_rpm": 6000.0})
    with pytest.raises(InputError, match="keyphasor"):
        runup(ds)


def test_coast_down_is_tracked_and_named_as_such():
    """A coast-down (9 000 -> 3 000 r/min): points in time order with falling speeds, the same exact orders."""
    _t, _phi, ds = _orders_record(SpeedProfile.ramp(9000, 3000, 0.0, 1.0), 1.0)
    res = runup(ds, waterfall_lines=0)
    assert res.info["direction"] == "coast-down" and "coast-down" in repr(res)
    assert np.all(np.diff(res.track["speed_rpm"].values) < 0)
    np.testing.assert_allclose(res.track["amplitude"].sel(order=1.0, plane="right", axis="y"), 3e-6, rtol=1e-9)


def test_runup_files_takes_a_record_and_params_objects(tmp_path):
    """What Python users pass: a record in the common data model and a Params object.  The report's measured
    analysis is runup() of that record with the parameters' clearances; the closed form is the parameters'
    law; its folder is written as a whole and holds what the command writes."""
    from amb_validate.runup import REPORT_SCHEMA, runup_files

    params = load_params()
    _t, _phi, ds = _orders_record(SpeedProfile.ramp(3000, 9000, 0.0, 1.0), 1.0)
    report = runup_files(ds, params=params, waterfall_lines=0, out=tmp_path / "rep")
    from amb_validate.compare.files import touchdown_clearance

    c_min, c_min_source = touchdown_clearance(ds, params)  # the rig's touchdown clearance, else the model's
    direct = runup(ds, waterfall_lines=0, clearance=params.amb.air_gap, backup_clearance=c_min,
                   backup_clearance_source=c_min_source)
    assert report.measured.to_dict()["critical_speeds"] == direct.to_dict()["critical_speeds"]
    assert report.measured.info == direct.info and report.simulated is None
    assert report.closed_form["law"] == "stiffness_damping" and report.closed_form["range_rpm"][0] < 3000
    assert report.to_dict()["schema"] == REPORT_SCHEMA and json.loads(report.to_json())["simulated"] is None
    assert sorted(p.name for p in (tmp_path / "rep").iterdir()) == [".amb-validate-report.json", "bode.png",
                                                                   "centreline.png", "polar.png",
                                                                   "report.html", "runup.json", "runup.nc",
                                                                   "runup.txt", "trends.png"]
    with pytest.raises(InputError, match="need --sim"):
        runup_files(ds, blocks=False)


@pytest.mark.slow
def test_the_readme_run_up_example_starts_past_the_start_up():
    """Issue 14 D: the README's run-up example analyses from 0.05 s "past the start-up". Reference: the
    closed-form static equilibrium (frequency_response.linear_steady_state) at the first point's speed:
    the tracked mean position is on it (a transient would put it elsewhere), -5.33 µm for eq. 5."""
    p = load_params()
    up = simulate(p, speed_profile=SpeedProfile.ramp(2000, 20000, 0.0, 2.0), t_end=2.0, blocks=False)
    res = runup(up.to_dataset(), window=(0.05, 2.0), unbalance_angle_deg=0.0, waterfall_lines=0)
    first = res.track.isel(point=0)
    y_static, _ = fr.linear_steady_state(p, float(first["speed_rpm"]) * RPM)
    assert np.allclose(y_static[2:4], 0.0)  # (x, y, tilts): no static tilt, so each plane sits at (x, y)
    np.testing.assert_allclose(first["mean_position"].sel(plane="left").values, y_static[:2], atol=0.02e-6)
