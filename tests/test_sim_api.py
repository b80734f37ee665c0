"""The simulation API: Dataset contract (DESIGN.md), atomic save, matched runs, batch and advance drivers
agreeing with single runs, solver failures as SolverError naming time and place, the CLI command."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner

from amb_validate.cli import cli
from amb_validate.errors import InputError, ParameterError, SolverError
from amb_validate.model.contact import initial_state, state_layout
from amb_validate.model.params import load_params
from amb_validate.sim import advance_states, pack_params, simulate, simulate_batch, simulate_matched
from amb_validate.sim.simulate import CHUNK_SECONDS, OUTPUTS

PARAMS = load_params()
ROTATING_OFF = {"holes_rotate": False}


@pytest.fixture(scope="module")
def short_run():
    return simulate(PARAMS, t_end=0.004, options=ROTATING_OFF, outputs=OUTPUTS, sample_rate=20000.0)


def test_dataset_follows_the_common_data_model(short_run):
    """displacement(time, plane, axis) [m], rotor_angle, attrs (kind, speed, provenance, solver stats)."""
    ds = short_run.to_dataset()
    assert ds["displacement"].dims == ("time", "plane", "axis")
    assert list(ds["plane"].values) == ["left", "right"] and list(ds["axis"].values) == ["x", "y"]
    assert ds["displacement"].attrs["units"] == "m"
    t = ds["time"].values
    np.testing.assert_allclose(np.diff(t), 1 / 20000.0, rtol=1e-9)
    assert t[0] == 0.0 and t[-1] == pytest.approx(0.004)
    np.testing.assert_allclose(ds["rotor_angle"].values, PARAMS.speed * t)
    assert ds.attrs["kind"] == "simulated" and ds.attrs["speed_rpm"] == pytest.approx(12000.0)
    assert ds.attrs["params_sha256"] == PARAMS.source_sha256 and ds.attrs["params_file"] == PARAMS.source_file
    assert json.loads(ds.attrs["options"])["holes_rotate"] is False
    for key in ("solver_steps", "solver_rejected_steps", "solver_rhs_evaluations", "solver_wall_time"):
        assert ds.attrs[key] >= 0
    assert ds["block_position"].dims == ("time", "block", "axis") and ds.sizes["block"] == 8
    assert ds["contact_force"].dims == ("time", "block") and np.all(ds["contact_force"].values >= 0)
    assert ds["amb_force"].dims == ("time", "plane", "axis")
    assert ds.sizes["impact"] == short_run.stats["impacts"] > 0
    assert set(np.unique(ds["impact_block"].values)) <= set(range(8))
    assert np.all(np.diff(ds["impact_time"].values[ds["impact_block"].values == ds["impact_block"].values[0]]) > 0)


def test_displacement_is_the_sensor_plane_projection(short_run):
    """displacement = T(L_c)·q: left x = x_o − L_c θy, left y = y_o + L_c θx (docs/model_equations.md)."""
    q = short_run.states[:, :4]
    lc = PARAMS.rotor.sensor_half_span
    np.testing.assert_allclose(short_run.displacement[:, 0, 0], q[:, 0] - lc * q[:, 3], rtol=1e-12, atol=1e-20)
    np.testing.assert_allclose(short_run.displacement[:, 1, 1], q[:, 1] - lc * q[:, 2], rtol=1e-12, atol=1e-20)


def test_amb_force_output_is_k_x_plus_c_v(short_run):
    """amb_force (stiffness_damping) = K·s + C·ṡ at the sensors, from the stored states."""
    ds = short_run.to_dataset()
    p = pack_params(PARAMS, omega=PARAMS.speed)
    q, qd = short_run.states[:, :4], short_run.states[:, 4:8]
    lc = PARAMS.rotor.sensor_half_span
    s = q[:, 0] - lc * q[:, 3]
    sd = qd[:, 0] - lc * qd[:, 3]
    np.testing.assert_allclose(ds["amb_force"].values[:, 0, 0], p[10] * s + p[11] * sd, rtol=1e-10, atol=1e-12)


def test_save_is_atomic_and_round_trips(tmp_path, short_run):
    """save() writes netCDF through a temporary file in the target folder, then renames; nothing is left."""
    target = tmp_path / "run.nc"
    short_run.save(target)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.nc"]
    back = xr.load_dataset(target)
    np.testing.assert_array_equal(back["displacement"].values, short_run.displacement)
    assert back.attrs["kind"] == "simulated"
    with pytest.raises(InputError, match="does not exist"):
        short_run.save(tmp_path / "missing" / "run.nc")


def test_plot_returns_a_figure(short_run):
    fig = short_run.plot()
    assert len(fig.axes) == 2 and "µm" in fig.axes[0].get_ylabel()


def test_simulate_matched_uses_the_measured_time_vector_and_speed():
    """Exact sample times (also not starting at 0), speed from attrs or from the rotor_angle slope."""
    t = 0.0013 + np.arange(61) / 10000.0
    meas = xr.Dataset({"displacement": (("time", "plane", "axis"), np.zeros((61, 2, 2)))}, coords={"time": t},
                      attrs={"speed_rpm": 9000.0})
    r = simulate_matched(meas, PARAMS, blocks=False, run_in=None)
    np.testing.assert_array_equal(r.time, t)
    # run_in=None: the run starts at t = 0 of the record's time axis (φ = ωt, hole angles α_k at
    # t = 0): the same as a run sampled from 0
    from_zero = simulate(PARAMS, rpm=9000.0, blocks=False, t_out=np.r_[0.0, t])
    np.testing.assert_array_equal(r.states, from_zero.states[1:])
    assert r.to_dataset().attrs["speed_rpm"] == pytest.approx(9000.0)
    meas2 = meas.drop_attrs() if hasattr(meas, "drop_attrs") else meas.copy()
    meas2.attrs = {}
    meas2["rotor_angle"] = ("time", 2 * math.pi * 100.0 * t + 0.3)
    r2 = simulate_matched(meas2, PARAMS, blocks=False, run_in=None)
    assert r2.omega == pytest.approx(2 * math.pi * 100.0)
    meas2 = meas2.drop_vars("rotor_angle")
    with pytest.raises(InputError, match="no speed"):
        simulate_matched(meas2, PARAMS)


def test_simulate_matched_run_in_and_window():
    """run_in T: samples at simulated times T + (t - t0), reported on the record's own time axis, with the
    shaft angle continuing from the run-in (the state equals a plain run sampled there); window: only up to
    its end plus two revolutions.  The default is the CLI's 1 s (DEFAULT_RUN_IN)."""
    from amb_validate.sim.simulate import DEFAULT_RUN_IN

    t = 0.0013 + np.arange(61) / 10000.0
    meas = xr.Dataset({"displacement": (("time", "plane", "axis"), np.zeros((61, 2, 2)))}, coords={"time": t},
                      attrs={"speed_rpm": 9000.0})
    r = simulate_matched(meas, PARAMS, blocks=False, run_in=0.02)
    np.testing.assert_array_equal(r.time, t)
    plain = simulate(PARAMS, rpm=9000.0, blocks=False, t_out=t + (0.02 - t[0]))  # simulated times
    np.testing.assert_array_equal(r.states, plain.states)
    np.testing.assert_allclose(r.rotor_angle, plain.rotor_angle, rtol=1e-15)
    ds = r.to_dataset()
    np.testing.assert_array_equal(ds["time"].values, t)
    assert ds.attrs["run_in_s"] == pytest.approx(0.02)
    # window (t0, t1): only up to t1 + two revolutions (2/150 s at 9000 r/min): the run of the record cut there
    t_long = 0.0013 + np.arange(400) / 10000.0
    long = meas.reindex(time=t_long, fill_value=0.0)
    short = simulate_matched(long, PARAMS, blocks=False, run_in=0.02, window=(0.005, 0.01))
    n = int(np.searchsorted(t_long, 0.01 + 2 / 150.0)) + 1
    assert short.time.size == n < t_long.size
    cut = simulate_matched(long.isel(time=slice(0, n)), PARAMS, blocks=False, run_in=0.02)
    np.testing.assert_array_equal(short.states, cut.states)
    assert DEFAULT_RUN_IN == 1.0
    import inspect

    assert inspect.signature(simulate_matched).parameters["run_in"].default == DEFAULT_RUN_IN
    with pytest.raises(ParameterError, match="run_in"):
        simulate_matched(meas, PARAMS, run_in=-1.0)


def test_batch_equals_single_runs():
    """simulate_batch (prange over runs, one kernel call) reproduces simulate exactly (same steps)."""
    sets = [PARAMS, PARAMS.replace(rotor__unbalance_eccentricity=4e-6), PARAMS.replace(blocks__mass=3e-3)]
    t_end = 2.5 * CHUNK_SECONDS  # crosses chunk boundaries
    batch = simulate_batch(sets, t_end=t_end, sample_rate=10000.0, options=ROTATING_OFF, keep_states=True)
    for i, p in enumerate(sets):
        single = simulate(p, t_end=t_end, sample_rate=10000.0, options=ROTATING_OFF)
        np.testing.assert_array_equal(batch.states[i], single.states)
        np.testing.assert_array_equal(batch.displacement[i], single.displacement)
        np.testing.assert_array_equal(batch.impacts[i]["time"], single.impact_time)
    packed = np.stack([pack_params(p, omega=PARAMS.speed) for p in sets])
    again = simulate_batch(packed, base=PARAMS, t_end=t_end, sample_rate=10000.0, options=ROTATING_OFF)
    np.testing.assert_array_equal(again.displacement, batch.displacement)
    assert again.to_dataset()["displacement"].dims == ("run", "time", "plane", "axis")


def test_advance_equals_simulation_end_state():
    """advance_states (Kalman predict) ends where a simulation with dense output ends (same steps)."""
    p = PARAMS
    y0 = initial_state(p, omega=p.speed)
    rng = np.random.default_rng(11)
    ys = np.stack([y0, y0 + np.r_[rng.normal(0, 1e-6, 2), np.zeros(len(y0) - 2)]])
    t1 = 0.8 * CHUNK_SECONDS
    out = advance_states(ys, pack_params(p, omega=p.speed), p, 0.0, t1)
    for i in range(2):
        r = simulate(p, t_out=np.array([0.0, t1]), y0=ys[i])
        np.testing.assert_array_equal(out[i], r.states[-1])


def test_rotor_touching_the_magnet_raises_with_time_and_axis():
    """pid_nonlinear: |b_a| ≥ x0 is a SolverError naming the time and the axis (here right x)."""
    p = load_params(options={"amb_force_law": "pid_nonlinear"})
    y0 = initial_state(p, omega=p.speed, blocks=False)
    x0, la = p.amb.air_gap, p.rotor.bearing_half_span
    y0[0] = 0.6 * x0
    y0[3] = 0.6 * x0 / la  # right bearing x = 1.2 x0, left bearing x = 0
    with pytest.raises(SolverError, match=r"touches the magnet at t = 0 s on axis right x"):
        simulate(p, t_end=0.001, blocks=False, y0=y0)


def test_nonfinite_state_and_step_budget_raise():
    y0 = initial_state(PARAMS, omega=PARAMS.speed)
    y0[state_layout(PARAMS).block_pos.start] = np.nan
    with pytest.raises(SolverError, match=r"non-finite state at t = 0 s in block 0 x"):
        simulate(PARAMS, t_end=0.001, y0=y0)
    with pytest.raises(SolverError, match="too many steps"):
        simulate(PARAMS, t_end=0.001, max_steps=20)
    # an accuracy below round-off cannot be met: the step shrinks until it underflows
    with pytest.raises(SolverError, match=r"step size underflow at t = 0 s"):
        simulate(PARAMS, t_end=0.001, blocks=False, rtol=0.0, atol=1e-300)


def test_bad_arguments_are_parameter_errors():
    with pytest.raises(ParameterError):
        simulate(PARAMS, rpm=-5.0, t_end=0.001)
    with pytest.raises(ParameterError):
        simulate(PARAMS, t_end=0.001, outputs=("nonsense",))
    with pytest.raises(ParameterError):
        simulate(PARAMS, t_end=0.001, options={"no_such_option": 1})



def test_air_gap_option_on_modified_params_switches_x0():
    """The air_gap reading works on modified parameters too: x0 (hence K(ω)) changes, the run differs."""
    modified = PARAMS.replace(rotor__mass=2.0)
    text = simulate(modified, t_end=0.002, blocks=False, options={"air_gap": "text"}).to_dataset()
    table1 = simulate(modified, t_end=0.002, blocks=False).to_dataset()
    assert text.attrs["options"] != table1.attrs["options"]
    assert not np.allclose(text["displacement"].values, table1["displacement"].values, rtol=1e-3, atol=0)


def test_cli_simulate_writes_netcdf(tmp_path):
    out = tmp_path / "run.nc"
    runner = CliRunner()
    res = runner.invoke(cli, ["simulate", "--t-end", "0.002", "--rpm", "9000", "--no-blocks", "--option",
                              "amb_force_law=pid", "--sample-rate", "10000", "--out", str(out)])
    assert res.exit_code == 0, res.output
    ds = xr.load_dataset(out)
    assert ds.sizes["time"] == 21 and ds.attrs["speed_rpm"] == pytest.approx(9000.0) and ds.attrs["blocks"] == 0
    assert json.loads(ds.attrs["options"])["amb_force_law"] == "pid"
    again = runner.invoke(cli, ["simulate", "--t-end", "0.002", "--out", str(out)])
    assert again.exit_code == 2 and "exists" in again.output
    bad = runner.invoke(cli, ["simulate", "--t-end", "0.002", "--option", "holes_rotate", "--out",
                              str(tmp_path / "b.nc")])
    assert bad.exit_code == 2 and "NAME=VALUE" in bad.output


def test_simulation_result_repr_is_short(short_run):
    """print(result) was 2.7 k characters (numpy arrays of the dataclass repr)."""
    text = repr(short_run)
    assert len(text) < 800 and text.startswith("<amb_validate.SimulationResult>")
    assert "r/min" in text and "p-p [µm]" in text
    assert "<table>" in short_run._repr_html_()


# ---- variable speed -------------------------------------------------------------------------------------

from amb_validate.model.speed_profile import RPM, SpeedProfile  # noqa: E402
from amb_validate.sim import measured_speed_profile  # noqa: E402


@pytest.mark.parametrize("blocks", [False, True])
def test_constant_profile_is_bit_for_bit_the_constant_speed_run(blocks):
    a = simulate(PARAMS, rpm=11000, t_end=0.004, blocks=blocks)
    b = simulate(PARAMS, speed_profile=SpeedProfile.constant(11000), t_end=0.004, blocks=blocks)
    np.testing.assert_array_equal(a.states, b.states)
    assert b.speed_profile is None and a.to_dataset().attrs["speed_rpm"] == b.to_dataset().attrs["speed_rpm"]


def test_profile_run_outputs_the_integrated_shaft_angle_and_says_so(tmp_path):
    prof = SpeedProfile.ramp(9000, 15000, 0.001, 0.006)
    r = simulate(PARAMS, speed_profile=prof, t_end=0.008, blocks=False, outputs=("rotor_angle", "amb_force"))
    ds = r.to_dataset()
    np.testing.assert_allclose(ds["rotor_angle"].values, prof.angle(r.time), rtol=1e-15)
    assert r.omega == pytest.approx(9000 * RPM)  # ω(0), which the initial state uses
    assert ds.attrs["speed_start_rpm"] == pytest.approx(9000) and ds.attrs["speed_end_rpm"] == pytest.approx(15000)
    assert ds.attrs["speed_rpm"] == pytest.approx(prof.mean_rpm(0.0, 0.008))
    assert SpeedProfile.from_dict(json.loads(ds.attrs["speed_profile"])) == prof
    assert "quasi-static" in ds.attrs["speed_law_reading"]
    # the AMB force output uses the same packed profile: F = K(ω(t)) s + C(ω(t)) ṡ (eq. 5, left x)
    from amb_validate.model import amb as amb_eq

    lc = PARAMS.rotor.sensor_half_span
    s = r.states[:, 0] - lc * r.states[:, 3]
    sd = r.states[:, 4] - lc * r.states[:, 7]
    expected = amb_eq.stiffness(PARAMS.amb, r.speed) * s + amb_eq.damping(PARAMS.amb, r.speed) * sd
    np.testing.assert_allclose(ds["amb_force"].sel(plane="left", axis="x").values, expected, rtol=1e-9,
                               atol=1e-12 * np.abs(expected).max())
    back = xr.load_dataset(r.save(tmp_path / "ramp.nc"))
    assert back.attrs["speed_profile"] == ds.attrs["speed_profile"]


def test_bad_profiles_are_refused_before_running():
    with pytest.raises(ParameterError, match="either rpm or speed_profile"):
        simulate(PARAMS, rpm=9000, speed_profile=SpeedProfile.constant(9000), t_end=0.001)
    with pytest.raises(ParameterError, match="standstill"):
        simulate(PARAMS, speed_profile=SpeedProfile.ramp(0, 3000, 0.0, 0.01), t_end=0.001, blocks=False)
    with pytest.raises(ParameterError, match="SpeedProfile"):
        simulate(PARAMS, speed_profile=[0, 1], t_end=0.001)
    # a PID law has nothing undefined at standstill: a start from rest runs
    pid = load_params(options={"amb_force_law": "pid"})
    r = simulate(pid, speed_profile=SpeedProfile.ramp(0, 3000, 0.0, 0.01), t_end=0.002, blocks=False)
    assert r.rotor_angle[0] == 0.0 and np.all(np.diff(r.rotor_angle) >= 0)


def _record_with_angle(t, angle, speed_rpm=None):
    ds = xr.Dataset({"displacement": (("time", "plane", "axis"), np.zeros((t.size, 2, 2))),
                     "rotor_angle": ("time", angle)}, coords={"time": t})
    if speed_rpm is not None:
        ds.attrs["speed_rpm"] = speed_rpm
    return ds


def test_simulate_matched_follows_a_measured_run_up():
    """A recorded run-up is simulated as a run-up: the measured per-revolution speeds are the profile."""
    ramp = SpeedProfile.ramp(10090, 13935, 0.0, 0.05)
    t = np.arange(1001) / 20000.0
    meas = _record_with_angle(t, ramp.angle(t) - 0.4, speed_rpm=12008.0)  # keyphasor mark anywhere
    r = simulate_matched(meas, PARAMS, blocks=False)
    # the profile on the simulated time axis: the record's, after the 1 s run-in (held at its first speed)
    assert r.speed_profile is not None and r.speed_profile == measured_speed_profile(meas).shifted(r.time_offset)
    assert r.time_offset == pytest.approx(1.0)
    knots = r.speed_profile.time
    inner = (t >= knots[0]) & (t <= knots[-1])  # between the first and last revolution mid-times: on the ramp
    np.testing.assert_allclose(r.speed[inner], ramp.speed(t[inner]), rtol=1e-6)
    mean = simulate_matched(meas, PARAMS, blocks=False, follow_speed=False)
    assert mean.speed_profile is None and mean.omega == pytest.approx(12008.0 * RPM)
    with pytest.raises(ParameterError, match="follow_speed"):
        simulate_matched(meas, PARAMS, follow_speed="yes")


def test_simulate_matched_keeps_a_steady_record_at_constant_speed():
    """Keyphasor jitter (1e-5) is not followed: the run is exactly the constant-speed one."""
    t = np.arange(801) / 20000.0
    jitter = 1e-5 * np.sin(2 * np.pi * 37.0 * t)
    meas = _record_with_angle(t, 12000 * RPM * (t + jitter / (2 * np.pi * 37.0)))
    r = simulate_matched(meas, PARAMS, blocks=False)
    assert r.speed_profile is None
    with pytest.raises(InputError, match="rotor_angle"):
        measured_speed_profile(meas.drop_vars("rotor_angle"))


def test_batch_displacement_is_each_runs_own_sensor_planes():
    """Members with different sensor half spans L_c: each displacement is at its own sensor planes,
    as simulate() gives it (the batch once projected every run with the first run's L_c).  Uniform
    tolerances, because the scaled ones of a batch are those of its first run (angles atol/L_c)."""
    tilted = PARAMS.replace(rotor__initial_displacement=(1e-5, -5e-6, -1e-5, 5e-6))  # conical motion: L_c matters
    sets = [tilted, tilted.replace(rotor__sensor_half_span=0.08)]
    kw = dict(t_end=0.004, sample_rate=10000.0, blocks=False, tolerance_scaling="uniform", atol=1e-12)
    batch = simulate_batch(sets, **kw)
    for i, p in enumerate(sets):
        single = simulate(p, **kw)
        np.testing.assert_array_equal(batch.displacement[i], single.displacement)
