"""Bad input found by a new-user review: every case must end in one ``amb-validate: error:`` line and
exit code 2 (or an InputError subclass from the API) -- no traceback, no hang, no silently wrong
number, nothing written.  Each test names the input that used to hang, crash or mislead."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner

from amb_validate.cli import cli
from amb_validate.compare import compare
from amb_validate.errors import InputError, ParameterError
from amb_validate.model.params import DEFAULT_PARAMS_FILE, load_params
from amb_validate.sim.simulate import MAX_OUTPUT_SAMPLES, check_sample_count, check_tolerances, sample_times


def run(*args):
    result = CliRunner().invoke(cli, list(map(str, args)))
    return result.exit_code, result.output, result.exception


def assert_one_error_line(code, output, exception, *fragments):
    assert code == 2, output
    assert isinstance(exception, SystemExit), f"not a clean exit: {exception!r}"
    errors = [line for line in output.splitlines() if line.startswith("amb-validate: error:")]
    assert len(errors) == 1, output
    assert "Traceback" not in output
    for fragment in fragments:
        assert fragment in errors[0], errors[0]


def record(t, *, units="m"):
    """A minimal common-data-model record on the times ``t`` (1 mm/s drift, 200 Hz rotor angle)."""
    x = np.zeros((t.size, 2, 2)) + 1e-6 * t[:, None, None]
    return xr.Dataset({"displacement": (("time", "plane", "axis"), x, {"units": units}),
                       "rotor_angle": ("time", 2 * np.pi * 200.0 * t, {"units": "rad"})},
                      coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                      attrs={"sample_rate": 10000.0, "speed_rpm": 12000.0})


# --- simulate: tolerances and output size ---------------------------------------------------------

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
    assert_one_error_line(*run("simulate", "--t-end", "0.002", "--atol", "0", "--out", out), "atol")
    assert not out.exists()


def test_cli_simulate_huge_t_end_is_one_line(tmp_path):
    out = tmp_path / "run.nc"
    assert_one_error_line(*run("simulate", "--t-end", "1e6", "--out", out), "limit")
    assert not out.exists()


@pytest.mark.parametrize("run_in, fragment", [("inf", "--run-in"), ("1e6", "--run-in")])
def test_cli_compare_unbounded_run_in_is_one_line(tmp_path, run_in, fragment):
    # inf was an OverflowError, 1e6 a MemoryError, both from the t_out built in the CLI
    path = tmp_path / "meas.nc"
    record(np.arange(800) / 10000.0).to_netcdf(path)
    assert_one_error_line(*run("compare", path, "--sim", "--run-in", run_in), fragment)


# --- compare: records that break the common data model ---------------------------------------------

def test_compare_refuses_displacement_not_in_metres():
    # a record in micrometres used to give "+92 075 438 %" differences
    t = np.arange(800) / 10000.0
    with pytest.raises(InputError, match="metres"):
        compare(record(t), record(t, units="um"))


def test_compare_refuses_time_running_backwards():
    # used to be an IndexError traceback inside the alignment
    t = np.arange(800) / 10000.0
    backwards = record(t).isel(time=slice(None, None, -1))
    with pytest.raises(InputError, match="strictly increasing"):
        compare(record(t), backwards)


def test_cli_unreadable_netcdf_is_one_line(tmp_path):
    # xarray's "no backend" message spans three lines
    junk = tmp_path / "junk.nc"
    junk.write_bytes(np.random.default_rng(0).bytes(3000))
    meas = tmp_path / "meas.nc"
    record(np.arange(800) / 10000.0).to_netcdf(meas)
    code, output, exc = run("compare", meas, "--simulated", junk)
    assert_one_error_line(code, output, exc, str(junk), "netCDF")
    assert len(output.strip().splitlines()) == 1


# --- parameter files ------------------------------------------------------------------------------

def edited_params(tmp_path, old, new):
    text = DEFAULT_PARAMS_FILE.read_text()
    assert text.count(old) >= 1, old
    path = tmp_path / "params.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def test_misspelt_options_section_is_refused(tmp_path):
    # "[option]" used to be ignored: the model silently ran with the default amb_force_law
    path = edited_params(tmp_path, "[options]\n", "[option]\n")
    with pytest.raises(ParameterError, match=r"unknown section\(s\) \[option\]"):
        load_params(path)


def test_option_errors_in_the_file_name_the_file(tmp_path):
    path = edited_params(tmp_path, 'holes_rotate = true', 'holes_rotat = true')
    with pytest.raises(ParameterError, match=r"params\.toml: \[options\]: unknown model option\(s\) holes_rotat"):
        load_params(path)


def test_unknown_cli_option_says_model_option():
    with pytest.raises(ParameterError, match=r"unknown model option\(s\) nonsense"):
        load_params(options={"nonsense": 1})


def test_non_numeric_assumption_is_not_called_out_of_range(tmp_path):
    path = edited_params(tmp_path, "value = 100.0\n", 'value = "abc"\n')
    with pytest.raises(ParameterError, match="'abc' is not a number"):
        load_params(path)


@pytest.mark.parametrize("bad_range", ["5", "[1.0, 2.0, 3.0]", '["a", "b"]', "[150.0, 60.0]"])
def test_malformed_assumption_range_is_one_clear_error(tmp_path, bad_range):
    # "range = 5" used to be a TypeError traceback (cannot unpack)
    path = edited_params(tmp_path, "range = [60.0, 150.0]", f"range = {bad_range}")
    with pytest.raises(ParameterError, match=r"range must be \[low, high\]"):
        load_params(path)


# --- synth ----------------------------------------------------------------------------------------

def test_synth_negative_seed_is_one_line(tmp_path):
    # numpy's "expected non-negative integer" traceback
    out = tmp_path / "rec.tdms"
    assert_one_error_line(*run("synth", "--t-end", "0.01", "--settle", "0", "--seed", "-1", "--out", out), "seed")
    assert not out.exists()


def test_synth_nan_drift_is_refused(tmp_path):
    # NaN drift passed the drift checks and wrote a recording of zeros
    out = tmp_path / "rec.tdms"
    assert_one_error_line(*run("synth", "--t-end", "0.01", "--settle", "0", "--drift-rpm-per-s", "nan",
                               "--out", out), "drift")
    assert not out.exists()


def test_synth_rig_out_equal_to_out_is_refused_before_writing(tmp_path):
    # used to write the recording, then fail on the rig file with exit 2 (a half-done run)
    out = tmp_path / "rec.tdms"
    assert_one_error_line(*run("synth", "--t-end", "0.01", "--settle", "0", "--out", out, "--rig-out", out),
                          "--rig-out")
    assert not out.exists()


def test_synth_never_overwrites_its_parameter_file(tmp_path):
    params = tmp_path / "paper.toml"
    shutil.copy(DEFAULT_PARAMS_FILE, params)
    before = params.read_bytes()
    assert_one_error_line(*run("synth", "--t-end", "0.01", "--settle", "0", "--params", params,
                               "--out", tmp_path / "rec.tdms", "--rig-out", params, "--overwrite"),
                          "parameter file")
    assert params.read_bytes() == before
    assert not (tmp_path / "rec.tdms").exists()


# --- keyphasor with gaps ---------------------------------------------------------------------------

def pulse_train(rpm=12000.0, fs=20000.0, t_end=0.1):
    """5 V pulses for the first 10 % of each revolution, 0 V otherwise [V]."""
    t = np.arange(int(round(t_end * fs))) / fs
    phase = (t * rpm / 60.0) % 1.0
    return t, np.where(phase < 0.1, 5.0, 0.0)


def test_keyphasor_with_a_nan_gap_is_refused_not_a_wrong_speed():
    # a dropout of 2.5 revolutions: its pulses were lost, the shaft angle gained 2π over 3 turns and the
    # speed came out low (on a recording with scattered NaNs: 4649 instead of 12000 r/min)
    from amb_validate.speed import keyphasor_events, rotor_angle_from_events

    t, v = pulse_train()
    v[(t > 0.041) & (t < 0.0535)] = np.nan
    events = keyphasor_events(v, t, 2.5)
    assert np.diff(events).max() > 2.5 * np.diff(events).min()  # the test input really lost events
    with pytest.raises(InputError, match="irregular revolutions"):
        rotor_angle_from_events(events, t)


def test_clean_keyphasor_and_a_steady_speed_ramp_pass():
    from amb_validate.speed import check_revolution_periods, keyphasor_events, rotor_angle_from_events

    t, v = pulse_train()
    events = keyphasor_events(v, t, 2.5)
    angle = rotor_angle_from_events(events, t)
    assert angle[-1] / (2 * np.pi) == pytest.approx((t[-1] - events[0]) * 200.0, rel=1e-3)  # 200 rev/s
    # a run-up from 6000 to 12000 r/min over 20 revolutions: consecutive periods differ by < 4 %
    periods = 60.0 / np.linspace(6000.0, 12000.0, 20)
    check_revolution_periods(np.concatenate(([0.0], np.cumsum(periods))))


# --- click's own usage errors ----------------------------------------------------------------------

@pytest.mark.parametrize("args, fragment", [
    (["simulate", "--rpm", "abc", "--out", "x.nc"], "'--rpm'"),
    (["info", "--bogus", "x.tdms"], "--bogus"),
    (["info"], "Missing argument 'FILE'"),
    (["frobnicate"], "frobnicate"),
])
def test_click_usage_errors_are_one_line(args, fragment):
    # click printed three lines (Usage:, Try ..., Error: ...)
    code, output, exc = run(*args)
    assert_one_error_line(code, output, exc, fragment)
    assert len(output.strip().splitlines()) == 1, output


def test_synth_out_being_a_directory_is_one_line(tmp_path):
    code, output, exc = run("synth", "--out", tmp_path)
    assert_one_error_line(code, output, exc, "'--out'", "is a directory")


# --- outputs --------------------------------------------------------------------------------------

def test_output_file_name_taken_by_a_directory_names_the_target(tmp_path):
    # the error used to name the temporary file (".report.html.0oecpzvs.tmp: Is a directory")
    from amb_validate._atomic import write_atomic

    target = tmp_path / "report.html"
    target.mkdir()
    with pytest.raises(InputError, match=r"report\.html: is a directory"):
        write_atomic(target, "x")
    assert [p.name for p in tmp_path.iterdir()] == ["report.html"]  # no temporary file left behind


def test_unknown_unit_lists_the_accepted_ones():
    # "mm/V" (an inverse sensitivity) used to get only "unknown unit 'mm/V'"
    from amb_validate.units import to_si

    with pytest.raises(ParameterError, match=r"unknown unit 'mm/V'; a sensitivity takes V/m, mV/um, V/mm"):
        to_si(50.0, "mm/V", "sensitivity", key="probe[0].sensitivity")
