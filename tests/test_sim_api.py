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
from amb_validate.sim.simulate import (CHUNK_SECONDS, MAX_OUTPUT_SAMPLES, OUTPUTS, check_sample_count, check_tolerances,
                                       sample_times)
from helpers import assert_one_error_line, run_cli  # tests/helpers.py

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


@pytest.fixture(scope="module")
def tilted_run():
    """A run whose rotor is tilted (different left/right start displacements): theta_x, theta_y are not 0,
    so every L_c*theta term of the output projection counts (with the symmetric default start they are
    0 exactly and L_a in place of L_c passed)."""
    p = PARAMS.replace(rotor__initial_displacement=(20e-6, -10e-6, -15e-6, 25e-6))
    return simulate(p, t_end=0.004, options=ROTATING_OFF, outputs=OUTPUTS, sample_rate=20000.0)


def test_displacement_is_the_sensor_plane_projection(tilted_run):
    """displacement = T(L_c)·q: x(∓L_c) = x_o ∓ L_c θy, y(∓L_c) = y_o ± L_c θx (docs/model_equations.md),
    on a tilted rotor (|L_c - L_a| θ is ~1e-6 m here, a million times the tolerance)."""
    q = tilted_run.states[:, :4]
    assert np.abs(q[:, 2:4]).max() > 1e-4  # tilted indeed [rad]
    lc = tilted_run.params.rotor.sensor_half_span
    d = tilted_run.displacement
    np.testing.assert_allclose(d[:, 0, 0], q[:, 0] - lc * q[:, 3], rtol=1e-12, atol=1e-20)
    np.testing.assert_allclose(d[:, 0, 1], q[:, 1] + lc * q[:, 2], rtol=1e-12, atol=1e-20)
    np.testing.assert_allclose(d[:, 1, 0], q[:, 0] + lc * q[:, 3], rtol=1e-12, atol=1e-20)
    np.testing.assert_allclose(d[:, 1, 1], q[:, 1] - lc * q[:, 2], rtol=1e-12, atol=1e-20)


def test_amb_force_output_is_k_x_plus_c_v(tilted_run):
    """amb_force (stiffness_damping) = K·s + C·ṡ at the sensors (the sensing planes), from the stored
    states of a tilted rotor, every plane and axis."""
    from amb_validate.sim import kernels as K

    ds = tilted_run.to_dataset()
    p = pack_params(tilted_run.params, omega=tilted_run.omega)
    q, qd = tilted_run.states[:, :4], tilted_run.states[:, 4:8]
    lc = tilted_run.params.rotor.sensor_half_span
    for plane, z in ((0, -lc), (1, lc)):
        s = {0: q[:, 0] + z * q[:, 3], 1: q[:, 1] - z * q[:, 2]}
        sd = {0: qd[:, 0] + z * qd[:, 3], 1: qd[:, 1] - z * qd[:, 2]}
        for axis in (0, 1):
            np.testing.assert_allclose(ds["amb_force"].values[:, plane, axis],
                                       p[K.P_K] * s[axis] + p[K.P_C] * sd[axis], rtol=1e-10, atol=1e-12)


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
    with pytest.raises(InputError, match="no shaft speed") as err:
        simulate_matched(meas2, PARAMS)
    assert "--rpm N" in str(err.value) and "[keyphasor] channel" in str(err.value)  # says what to do (issue 14 D)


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
    """pid_nonlinear: |b_a| ≥ x0 is a SolverError naming the time and the axis (here right x).  The
    touchdown bearing (clearance x0/2) would stop the rotor first, so its check is off here (a clearance
    wider than the gap is refused by the parameter validator: issue 16)."""
    p = load_params(options={"amb_force_law": "pid_nonlinear"})
    y0 = initial_state(p, omega=p.speed, blocks=False)
    x0, la = p.amb.air_gap, p.rotor.bearing_half_span
    y0[0] = 0.6 * x0
    y0[3] = 0.6 * x0 / la  # right bearing x = 1.2 x0, left bearing x = 0
    with pytest.raises(SolverError, match=r"touches the magnet at t = 0 s on axis right x"):
        simulate(p, t_end=0.001, blocks=False, y0=y0, touchdown=False)


def test_nonfinite_state_and_step_budget_raise():
    y0 = initial_state(PARAMS, omega=PARAMS.speed)
    y0[state_layout(PARAMS).block_pos.start] = np.nan
    with pytest.raises(SolverError, match=r"non-finite state at t = 0 s in block 0 x"):
        simulate(PARAMS, t_end=0.001, y0=y0)
    with pytest.raises(SolverError, match="too many steps"):
        simulate(PARAMS, t_end=0.001, max_steps=3)  # the hybrid model takes ~10 steps per ms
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


# --- impossible physics is refused or stopped, never returned (issue 9 C2) -----------------------------


def _fail_if_integrated(*args, **kwargs):
    raise AssertionError("the kernels ran: an unstable loop must be refused before integrating")


@pytest.mark.parametrize("change, rpm, law", [
    ({}, 700.0, "stiffness_damping"),                  # eq. 5 at low speed: C(w) > 0, negative damping
    ({}, 500.0, "stiffness_damping"),
    ({"amb__kp": -2.3}, None, "stiffness_damping"),
    ({"amb__kd": -1.4e-3}, None, "stiffness_damping"),
    ({"amb__kd": -1.4e-3}, None, "pid"),
    ({"amb__kp": -2.3}, None, "pid_nonlinear"),
])
def test_unstable_closed_loop_is_refused_before_running(monkeypatch, change, rpm, law):
    """An unstable linearisation at the run's speed is an UnstableModelError naming the file, the law, the
    speed and the eigenvalue of largest real part -- the one frequency_response.eigenvalues gives (the
    closed form of the linear loop) -- and nothing is integrated (these runs used to end at 1e50 um)."""
    from amb_validate.errors import UnstableModelError
    from amb_validate.model.frequency_response import eigenvalues
    import importlib

    sim_module = importlib.import_module("amb_validate.sim.single")  # where simulate calls _run_single

    p = PARAMS.replace(options__amb_force_law=law, allow_outside_ranges=bool(change), **change)  # negative gains
    omega = p.speed if rpm is None else rpm * 2 * math.pi / 60
    worst = eigenvalues(p, omega)[0]
    assert worst.real > 0  # the configuration is unstable indeed
    monkeypatch.setattr(sim_module, "_run_single", _fail_if_integrated)
    with pytest.raises(UnstableModelError) as info:
        simulate(p, rpm=rpm, t_end=0.01)
    msg = str(info.value)
    assert msg.startswith(p.source_file + ": ")
    assert f"amb_force_law = {law}" in msg and f"{omega * 60 / (2 * math.pi):g} r/min" in msg
    assert f"eigenvalue {worst.real:.4g} {worst.imag:+.4g}j" in msg
    assert isinstance(info.value, SolverError)


@pytest.mark.parametrize("law", ["stiffness_damping", "dynamic_stiffness", "pid", "pid_nonlinear"])
def test_every_law_is_stable_at_the_paper_speed_and_eq6_marginal_passes(law):
    """The paper's configuration passes for every law; eq. 6's undamped spring (real parts 0: marginally
    stable) is not refused."""
    from amb_validate.model.frequency_response import eigenvalues
    from amb_validate.sim.simulate import check_stability

    p = PARAMS.replace(options__amb_force_law=law)
    check_stability(p)
    if law == "dynamic_stiffness":
        lam = eigenvalues(p)
        assert np.max(np.abs(lam.real)) < 1e-9 * np.max(np.abs(lam))


@pytest.mark.parametrize("law", ["stiffness_damping", "dynamic_stiffness", "pid"])
@pytest.mark.parametrize("rpm", [500.0, 820.0, 900.0, 12000.0])
def test_packed_stability_check_agrees_with_the_params_check(law, rpm):
    """Two implementations agreeing: simulate_batch checks packed vectors (closed_loop_matrix from the
    packed coefficients), simulate checks Params (frequency_response.state_matrix)."""
    from amb_validate.errors import UnstableModelError
    from amb_validate.sim.simulate import check_stability, check_stability_packed

    p = PARAMS.replace(options__amb_force_law=law)
    omega = rpm * 2 * math.pi / 60
    outcomes = []
    for check in (lambda: check_stability(p, omega),
                  lambda: check_stability_packed(pack_params(p, omega=omega), p)):
        try:
            check()
            outcomes.append("stable")
        except UnstableModelError:
            outcomes.append("unstable")
    assert outcomes[0] == outcomes[1]


def test_batch_names_the_unstable_run():
    """simulate_batch checks every packed row at its own speed before the one kernel call."""
    from amb_validate.errors import UnstableModelError

    rows = np.stack([pack_params(PARAMS, omega=PARAMS.speed),
                     pack_params(PARAMS, omega=700 * 2 * math.pi / 60)])
    with pytest.raises(UnstableModelError, match=r"^batch run 1: .*unstable at 700 r/min"):
        simulate_batch(rows, base=PARAMS, t_end=0.002, blocks=True)


def test_huge_unbalance_stops_at_touchdown_naming_time_plane_and_clearance():
    """e_r = 1000 mm used to give metre-scale output with exit 0: the rotor leaves the touchdown-bearing
    clearance within microseconds; the error says when, where, the clearance, and that the linear
    steady state itself lies far outside (so the eccentricity is to blame)."""
    from amb_validate.errors import TouchdownError

    p = PARAMS.replace(rotor__unbalance_eccentricity=1.0, allow_outside_ranges=True)
    for blocks in (False, True):
        with pytest.raises(TouchdownError, match=r"left the touchdown-bearing clearance at t = \S+ s in the "
                           r"(left|right) bearing plane \(radius > 0.125 mm, assumed.backup_clearance\).*"
                           r"already reaches .* mm at the bearings.*unbalance_eccentricity"):
            simulate(p, t_end=0.01, blocks=blocks)


def _lifted(params):
    """The reproduction study's start: at rest on the touchdown bearing, along gravity."""
    c = params.rotor.backup_clearance
    g = np.asarray(params.rotor.gravity)
    u = g / np.linalg.norm(g)
    return params.replace(rotor__initial_displacement=(c * u[0], c * u[1], c * u[0], c * u[1]))


def test_a_rotor_starting_on_the_clearance_circle_is_not_a_touchdown():
    """The lifted start lies on the clearance circle (radius c to round-off: the boundary case itself);
    the bearings lift the rotor off, so the run completes.  A start a relative 1e-6 beyond is refused."""
    from amb_validate.model.rotor import initial_coordinates, planes_from_centre

    p = _lifted(PARAMS)
    planes = planes_from_centre(p.rotor.bearing_half_span) @ initial_coordinates(p.rotor)
    radius = np.hypot(planes[[0, 2]], planes[[1, 3]])
    assert np.all(np.abs(radius / p.rotor.backup_clearance - 1) < 1e-14)
    for law in ("stiffness_damping", "pid", "pid_nonlinear"):
        r = simulate(p, t_end=0.01, options={"amb_force_law": law}, blocks=True)
        assert np.max(np.abs(r.displacement)) < 2 * p.rotor.backup_clearance
    beyond = p.replace(rotor__initial_displacement=tuple(1.000001 * v for v in p.rotor.initial_displacement))
    with pytest.raises(ParameterError, match=r"initial_rotor_displacement puts the rotor .* beyond the "
                       r"touchdown-bearing clearance 0.125 mm"):
        simulate(beyond, t_end=0.01)


def _free_flight_run(y0, h_max, t_end=0.02, gravity=(0.0, 0.0)):
    """The kernels on a free rigid rotor (no bearing force: stiffness_damping with K = C = 0, no
    unbalance, no spin, no blocks), so that its path is a closed form."""
    p = PARAMS.replace(options__amb_force_law="stiffness_damping")
    packed = pack_params(p, omega=0.0, blocks=False)
    from amb_validate.sim import kernels as K
    from amb_validate.sim.simulate import option_codes, tolerance_vectors

    packed[K.P_K] = packed[K.P_C] = packed[K.P_ER] = 0.0
    packed[K.P_GX], packed[K.P_GY] = gravity
    opts = option_codes(p.options, n_blocks=0)
    rv, av = tolerance_vectors(p, omega=0.0, blocks=False, rtol=1e-6, atol=1e-10)
    t_out = np.linspace(0.0, t_end, 11)
    status, _ys, stats, *_ = K.integrate_one(np.asarray(y0, float), packed, opts, 0.0, t_out, rv, av, 0.0, h_max,
                                             10**6, np.arange(4), 10)
    return status, stats, packed


def test_kernel_touchdown_time_and_plane_against_the_free_flight_closed_form():
    """Free flight x_o = v t, theta_y = (v / L_a) t: the left bearing plane stays at x = x_o - L_a theta_y = 0,
    the right one moves at 2v and reaches the clearance c at t* = c / (2v).  The kernel stops with
    TOUCHDOWN on the right plane at the first accepted step end past t* (steps <= h_max here)."""
    from amb_validate.sim import kernels as K

    c, la, v, h_max = PARAMS.rotor.backup_clearance, PARAMS.rotor.bearing_half_span, 0.01, 1e-5
    y0 = np.zeros(8)
    y0[4], y0[7] = v, v / la
    status, stats, packed = _free_flight_run(y0, h_max)
    t_star = c / (2 * v)
    assert status == K.TOUCHDOWN and int(stats[K.S_WHERE]) == 1
    assert t_star <= stats[K.S_TFAIL] <= t_star + h_max
    # the same flight with the check switched off (P_BACKUP <= 0) runs to the end
    no_check = PARAMS.replace(rotor__backup_clearance=0.0)
    from amb_validate.sim.simulate import option_codes, tolerance_vectors

    packed[K.P_BACKUP] = 0.0
    rv, av = tolerance_vectors(no_check, omega=0.0, blocks=False, rtol=1e-6, atol=1e-10)
    status, *_ = K.integrate_one(y0, packed, option_codes(no_check.options, n_blocks=0), 0.0,
                                 np.linspace(0, 0.02, 11), rv, av, 0.0, h_max, 10**6, np.arange(4), 10)
    assert status == K.OK


def test_kernel_touchdown_under_gravity_matches_half_g_t_squared():
    """Dropped from the centre, r(t) = |g| t^2 / 2 reaches c at t* = sqrt(2 c / |g|) (5.05 ms) in both planes:
    the left plane is reported; a state already beyond c is stopped at t0."""
    from amb_validate.sim import kernels as K

    c = PARAMS.rotor.backup_clearance
    g = PARAMS.rotor.gravity
    status, stats, _ = _free_flight_run(np.zeros(8), 1e-5, gravity=g)
    t_star = math.sqrt(2 * c / math.hypot(*g))
    assert status == K.TOUCHDOWN and int(stats[K.S_WHERE]) == 0
    assert t_star <= stats[K.S_TFAIL] <= t_star + 1e-5
    y0 = np.zeros(8)
    y0[1] = 1.001 * c
    status, stats, _ = _free_flight_run(y0, 1e-5)
    assert status == K.TOUCHDOWN and stats[K.S_TFAIL] == 0.0


def test_block_through_its_hole_wall_is_stopped():
    """A contact a million times too soft lets the centrifugally loaded blocks sink through the wall."""
    from amb_validate.errors import BlockPenetrationError

    with pytest.raises(BlockPenetrationError, match=r"block \d went through its hole wall at t = .*R_h - R_s = 1 mm"):
        simulate(PARAMS.replace(blocks__contact_stiffness=1e3, allow_outside_ranges=True), t_end=0.01)


def test_speed_error_shows_the_value_that_was_used():
    """'speed must be positive, got None r/min' showed the argument, not the file's speed."""
    with pytest.raises(ParameterError, match=r"text.speed must be positive, got 0 r/min"):
        simulate(PARAMS.replace(speed=0.0, allow_outside_ranges=True), t_end=0.01)
    with pytest.raises(ParameterError, match=r"got 'fast'"):
        simulate(PARAMS, rpm="fast", t_end=0.01)


def test_solver_errors_name_the_parameter_file_and_an_existing_cli_option(tmp_path):
    """The step-budget error names the file and --max-steps, which simulate accepts."""
    with pytest.raises(SolverError, match=rf"^{PARAMS.source_file}: too many steps .*--max-steps"):
        simulate(PARAMS, t_end=0.001, max_steps=3)  # the hybrid model takes ~10 steps per ms
    r = CliRunner().invoke(cli, ["simulate", "--t-end", "0.001", "--max-steps", "3", "--out", str(tmp_path / "x.nc")])
    assert r.exit_code == 2 and "--max-steps" in r.stderr and "paper.toml" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    with pytest.raises(ParameterError, match="max_steps"):
        simulate(PARAMS, t_end=0.001, max_steps=0)


def test_cli_unstable_speed_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "x.nc"
    r = CliRunner().invoke(cli, ["simulate", "--rpm", "500", "--out", str(out)])
    assert r.exit_code == 2 and "unstable at 500 r/min" in r.stderr and not out.exists()
    assert len(r.stderr.strip().splitlines()) == 1


def test_parameters_so_large_that_the_coefficients_overflow_are_named():
    """A pole area of 1e308 m^2 made K_xx infinite: check_stability raised numpy's LinAlgError."""
    with pytest.raises(ParameterError, match=r"non-finite coefficients \(.*P_KXX.*\): a parameter is beyond"):
        simulate(PARAMS.replace(amb__pole_area=1e308, allow_outside_ranges=True), t_end=0.001)


def test_batch_end_time_a_rounding_error_past_a_chunk_boundary():
    """t_out = arange(n)·(1/fs) with n/fs a multiple of the chunk length: 300·(1/20000) is
    0.015000000000000001 but 3·0.005 is 0.015, so the kernel's last chunk boundary sat 2e-18 s
    before t_end and the final step (below h_min) raised a spurious step-size underflow in
    simulate_batch.  The batch run must finish and take the same steps as simulate (bit-identical)."""
    dt = 1.0 / 20000.0
    t_out = np.arange(301) * dt
    chunk_stop = round(t_out[-1] / CHUNK_SECONDS) * CHUNK_SECONDS
    assert 0.0 < t_out[-1] - chunk_stop < 1e-15  # the configuration that used to fail
    single = simulate(PARAMS, t_out=t_out, blocks=False, progress=False)
    batch = simulate_batch([PARAMS], t_out=t_out, blocks=False)
    np.testing.assert_array_equal(batch.displacement[0], single.displacement)


@pytest.mark.parametrize("rtol, atol", [(-1.0, 1e-10), (2.0, 1e-10), (float("nan"), 1e-10),
                                        (1e-6, 0.0), (1e-6, -1.0), (1e-6, float("nan"))])
def test_bad_solver_tolerances_are_refused(rtol, atol):
    # atol <= 0 or NaN never accepted a step (the run hung); rtol < 0 or >= 1 accepted any step
    # (a different impact count and p-p, silently)
    with pytest.raises(ParameterError, match="rtol|atol"):
        check_tolerances(rtol, atol)


def test_good_solver_tolerances_pass():
    """Pure absolute control (rtol = 0) is legitimate: accepted, and a run with it agrees with a run at
    the default tolerances to within their accuracy (it used to be a call without an assertion)."""
    from amb_validate.sim import simulate

    assert check_tolerances(0.0, 1e-10) is None and check_tolerances(1e-6, 1e-10) is None
    params = load_params()
    absolute = simulate(params, t_end=0.002, blocks=False, rtol=0.0, atol=1e-12, progress=False)
    default = simulate(params, t_end=0.002, blocks=False, rtol=1e-9, atol=1e-13, progress=False)
    assert absolute.stats["steps"] > 0
    np.testing.assert_allclose(absolute.displacement, default.displacement, rtol=0, atol=1e-10)


@pytest.mark.parametrize("t_end, rate", [(1e6, 50000.0), (0.002, 1e12)])
def test_huge_output_is_refused_before_allocating(t_end, rate):
    # used to be numpy's _ArrayMemoryError traceback (or the OOM killer) from np.arange
    with pytest.raises(ParameterError, match="more than the limit"):
        sample_times(t_end, rate)


def test_fewer_than_two_output_samples_is_refused():
    with pytest.raises(ParameterError, match="at least 2"):
        sample_times(0.002, 1.0)


def test_sample_count_limit_is_inclusive():
    check_sample_count(MAX_OUTPUT_SAMPLES, "exactly the limit")
    with pytest.raises(ParameterError):
        check_sample_count(MAX_OUTPUT_SAMPLES + 1, "one more")


def test_cli_simulate_bad_atol_is_one_line(tmp_path):
    out = tmp_path / "run.nc"
    assert_one_error_line(*run_cli("simulate", "--t-end", "0.002", "--atol", "0", "--out", out), "atol")
    assert not out.exists()


def test_cli_simulate_huge_t_end_is_one_line(tmp_path):
    out = tmp_path / "run.nc"
    assert_one_error_line(*run_cli("simulate", "--t-end", "1e6", "--out", out), "limit")
    assert not out.exists()


def test_kernel_penetration_stop_time_against_free_flight_closed_form():
    """K_s = 0 (no contact force), rotor held at the centre, holes turning at w, no gravity: every block
    flies straight from its pinned start, p(t) = p0 + v0 t, while its hole centre turns, c(t) =
    r_p (cos(a + w t), sin(a + w t)).  The penetration |p - c| - (R_h - R_s) reaches the whole clearance
    R_h - R_s at a t* found from this closed form; the kernel stops with BLOCK_PENETRATION at the first
    accepted step end past it (steps <= h_max)."""
    from scipy.optimize import brentq

    from amb_validate.sim import kernels as K
    from amb_validate.sim.simulate import option_codes, tolerance_vectors

    p = PARAMS.replace(options__block_gravity=False)
    y0 = initial_state(p, omega=p.speed, blocks=True)
    lay = state_layout(p, blocks=True)
    packed = pack_params(p, omega=p.speed)
    packed[K.P_KS] = 0.0
    opts = option_codes(p.options, n_blocks=lay.n_blocks, rotor_fixed=True)
    rv, av = tolerance_vectors(p, omega=p.speed, blocks=True, rtol=1e-8, atol=1e-12)
    h_max = 1e-6
    status, _ys, stats, *_ = K.integrate_one(y0, packed, opts, 0.0, np.array([0.0, 0.01]), rv, av, 0.0, h_max,
                                             10**7, np.arange(4), 10)
    cl, rp, w = p.blocks.clearance, p.blocks.pitch_radius, p.speed
    p0 = y0[lay.block_pos].reshape(-1, 2)[0]
    v0 = y0[lay.block_vel].reshape(-1, 2)[0]
    a0 = p.blocks.hole_angles_left[0]

    def excess(t):
        c = rp * np.array([np.cos(a0 + w * t), np.sin(a0 + w * t)])
        return np.hypot(*(p0 + v0 * t - c)) - 2 * cl  # penetration minus the clearance

    t_star = brentq(excess, 1e-9, 2e-3)
    assert status == K.BLOCK_PENETRATION and int(stats[K.S_WHERE]) == 0
    assert t_star <= stats[K.S_TFAIL] <= t_star + h_max


def test_touchdown_stop_can_be_switched_off_for_the_papers_equations():
    """eq. 6 (no damping) released from the touchdown bearing swings past the clearance: a TouchdownError
    by default; ``touchdown=False`` integrates the paper's equations (which have no touchdown bearing)
    on, and the batch does the same."""
    from amb_validate.errors import TouchdownError
    from amb_validate.sim import simulate_batch
    from amb_validate.study.readings import apply_reading, apply_start

    p = apply_start(apply_reading(PARAMS, "paper_literal"), "lifted")
    with pytest.raises(TouchdownError):
        simulate(p, blocks=False, t_end=0.01)
    r = simulate(p, blocks=False, t_end=0.01, touchdown=False)
    radius = np.hypot(r.displacement[:, 0, 0], r.displacement[:, 0, 1])
    assert radius.max() > 1.1 * p.rotor.backup_clearance
    b = simulate_batch([p], blocks=False, t_end=0.01, touchdown=False)
    np.testing.assert_array_equal(b.displacement[0], r.displacement)
