"""Acceptance of `amb-validate compare --sim` end to end: rig emulator -> TDMS -> reader ->
calibration -> matched simulation -> metrics.

Two implementations agreeing: the recording is made by the rig emulator from the reference model's own
parameters (and the same force law), so the comparison must find agreement within the noise the
emulator added; a recording made with a 1.5x larger unbalance must show up as a 1X amplitude error of
1/1.5 - 1 = -33 % (the blocks-off linear response is proportional to e_r), and trip a tolerance.
"""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from amb_validate.cli import cli
from amb_validate.export import write_recording
from amb_validate.model.params import load_params
from amb_validate.rig import SensorChain, emulate, write_rig_file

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
