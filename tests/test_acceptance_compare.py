"""Acceptance of `amb-validate compare --sim` end to end: recording -> TDMS -> reader -> calibration ->
matched simulation -> metrics.

Two tests of different strength:

- Closed form against the simulator (independent): the "recording" is the closed-form periodic steady
  state of the linear loop without blocks (``frequency_response.linear_steady_state``, eq. 5 law: no
  time integration at all), passed through the emulated probe chain; ``compare --sim`` integrates the
  model with the kernels after a run-in that lets the transient die (slowest eigenvalue -689 1/s at
  12 000 r/min: e^-206 over 0.3 s).  Agreement within the emulated noise checks the simulator, the
  calibration and the metrics against a reference that shares no code with the integrator; a 1.5x
  unbalance in the closed form must show as a 1X error of 1/1.5 - 1 = -33 % (the linear response is
  proportional to e_r) and trip a tolerance.
- Self-consistency (not independent): the rig emulator's recording of the same simulator
  (``pid_nonlinear``) compared with a matched run of that simulator.  It checks that the chain
  emulator -> TDMS -> reader -> calibration -> alignment adds nothing beyond the noise; it cannot find
  an error of the model or the integrator, which sits on both sides.
"""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from amb_validate.cli import cli
from amb_validate.export import write_recording
from amb_validate.model.params import load_params
from amb_validate.emulator import SensorChain, emulate, write_rig_file

# the emulator's higher-fidelity reading; the matched simulation is asked for the same one
LAW = "amb_force_law=pid_nonlinear"
NOISE_M = 0.2e-6  # probe noise RMS the emulator adds [m]


def _recording(tmp_path, name, params):
    chain = SensorChain(probe_noise=NOISE_M)
    raw = emulate(params, rpm=12000.0, t_end=0.05, sample_rate=20000.0, blocks=False, chain=chain,
                  seed=7, settle=0.3)
    return write_recording(raw, tmp_path / f"{name}.tdms"), write_rig_file(tmp_path / f"{name}_rig.toml", chain)


def _compare(tmp_path, recording, rig, *extra):
    result = CliRunner().invoke(cli, ["compare", str(recording), "--rig", str(rig), "--sim", "--no-blocks",
                                      "--model-option", LAW, "--run-in", "0.3", "--json", *extra])
    if result.exception and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result


@pytest.fixture(scope="module")
def params():
    return load_params()


def test_emulated_recording_of_the_model_matches_within_the_noise(tmp_path, params):
    """Self-consistency of the chain (module docstring): the same simulator on both sides."""
    rec, rig = _recording(tmp_path, "same", params)
    r = _compare(tmp_path, rec, rig)
    assert r.exit_code == 0, r.stderr
    d = json.loads(r.stdout)["differences"]
    for plane in ("left", "right"):
        for axis in ("x", "y"):
            # 1X from a least-squares fit over ~10 revolutions x 100 samples: noise 0.2 um on a ~7 um
            # amplitude gives a relative scatter of about 0.2/7/sqrt(500) ~ 0.13 %; allow 1 %
            assert abs(d["amplitude_1x_rel"][plane][axis]) < 0.01
            assert abs(d["phase_1x_error_rad"][plane][axis]) < 0.01  # rad (0.57 deg)


def test_changed_unbalance_is_reported(tmp_path, params):
    heavier = params.replace(rotor__unbalance_eccentricity=1.5 * params.rotor.unbalance_eccentricity)
    rec, rig = _recording(tmp_path, "heavier", heavier)
    r = _compare(tmp_path, rec, rig, "--tolerance", "amp_1x_rel=0.1")
    assert r.exit_code == 1, r.stderr  # the tolerance is exceeded
    d = json.loads(r.stdout)["differences"]
    for plane in ("left", "right"):
        for axis in ("x", "y"):
            # the simulated (paper) unbalance is 1/1.5 of the recorded one; the nonlinear magnet force
            # at ~10 um of a 250 um gap bends the proportionality by well under 1 %
            assert d["amplitude_1x_rel"][plane][axis] == pytest.approx(1 / 1.5 - 1, abs=0.01)


# --- closed form against the simulator --------------------------------------------------------------

CLOSED_FORM_LAW = "amb_force_law=stiffness_damping"


def _closed_form_recording(tmp_path, name, params, t_end=0.05, fs=20000.0):
    """Probe recording of the closed-form steady state (no integration): x(t) = T(L_c)(q_s + Re(q^ e^jwt))."""
    import numpy as np
    import xarray as xr

    from amb_validate.model.frequency_response import linear_steady_state
    from amb_validate.model.rotor import planes_from_centre
    from amb_validate.emulator import emulate_from_displacement

    p = params.replace(options__amb_force_law="stiffness_damping")
    y_static, y_hat = linear_steady_state(p)
    t = np.arange(int(round(t_end * fs)) + 1) / fs
    q = y_static[:4, None] + (y_hat[:4, None] * np.exp(1j * p.speed * t)[None, :]).real
    x = (planes_from_centre(p.rotor.sensor_half_span) @ q).T.reshape(-1, 2, 2)
    truth = xr.Dataset({"displacement": (("time", "plane", "axis"), x, {"units": "m"}),
                        "rotor_angle": ("time", p.speed * t, {"units": "rad"})},
                       coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                       attrs={"sample_rate": fs, "speed_rpm": 12000.0})
    chain = SensorChain(probe_noise=NOISE_M)
    raw = emulate_from_displacement(truth, chain=chain, seed=11)
    return write_recording(raw, tmp_path / f"{name}.tdms"), write_rig_file(tmp_path / f"{name}_rig.toml", chain)


def _compare_linear(recording, rig, *extra):
    result = CliRunner().invoke(cli, ["compare", str(recording), "--rig", str(rig), "--sim", "--no-blocks",
                                      "--model-option", CLOSED_FORM_LAW, "--run-in", "0.3", "--json", *extra])
    if result.exception and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result


def test_simulator_agrees_with_the_closed_form_steady_state_through_the_whole_chain(tmp_path, params):
    rec, rig = _closed_form_recording(tmp_path, "closed", params)
    r = _compare_linear(rec, rig)
    assert r.exit_code == 0, r.stderr
    d = json.loads(r.stdout)["differences"]
    for plane in ("left", "right"):
        for axis in ("x", "y"):
            # 0.2 um noise on the 7.3 um 1X amplitude, ~10 revolutions of 100 samples: ~0.1 % scatter
            assert abs(d["amplitude_1x_rel"][plane][axis]) < 0.01
            assert abs(d["phase_1x_error_rad"][plane][axis]) < 0.01


def test_closed_form_with_a_larger_unbalance_is_reported(tmp_path, params):
    heavier = params.replace(rotor__unbalance_eccentricity=1.5 * params.rotor.unbalance_eccentricity)
    rec, rig = _closed_form_recording(tmp_path, "closed_heavier", heavier)
    r = _compare_linear(rec, rig, "--tolerance", "amp_1x_rel=0.1")
    assert r.exit_code == 1, r.stderr
    d = json.loads(r.stdout)["differences"]
    for plane in ("left", "right"):
        for axis in ("x", "y"):
            # linear loop: exactly proportional to e_r, so -1/3 within the noise scatter
            assert d["amplitude_1x_rel"][plane][axis] == pytest.approx(1 / 1.5 - 1, abs=0.005)
