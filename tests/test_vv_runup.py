"""``runup --sim --no-blocks`` writes the validation budget into runup.json (amb_validate/vv/runup.py).

Reference: a closed-form run-up of the retuned rotor (kp 2.0, kd 1.0e-3) made outside the project
(tests/closed_form_runup.py: the quasi-steady 1X of the cylindrical mode on a linear PID loop, written by
hand; within 0.2 % of an exact integration at this sweep rate).  The truth is known: against the paper's
gains (kp 2.3, kd 1.4e-3) and its eq. 5 reading, which holds no integrator's zero sag, the comparison must
find model errors; against a parameter file holding the true gains and the PID law it must find none.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from amb_validate.cli import cli
from amb_validate.model.params import DEFAULT_PARAMS_FILE, load_params

from closed_form_runup import Loop, raw_record, write_record


@pytest.fixture(scope="module")
def retuned(tmp_path_factory):
    folder = tmp_path_factory.mktemp("retuned")
    loop = Loop.from_params(load_params(), kp=2.0, kd=1.0e-3)
    ds = raw_record(loop, rpm0=6000.0, rpm1=20000.0, duration=4.0, sample_rate=10000.0, e_r=9e-6, beta=0.7,
                    seed=5, law="pid")
    path = write_record(folder, "retuned_runup", ds)
    true = DEFAULT_PARAMS_FILE.read_text().replace('kp = { value = 2.3,', 'kp = { value = 2.0,')
    true = true.replace('kd = { value = 1.4e-3,', 'kd = { value = 1.0e-3,')
    true = true.replace('amb_force_law = "stiffness_damping"', 'amb_force_law = "pid"')
    (folder / "true_gains.toml").write_text(true)
    return path, folder / "true_gains.toml"


def budget_of(path, *extra, out):
    result = CliRunner().invoke(cli, ["runup", str(path), "--sim", "--no-blocks", "--waterfall-lines", "0",
                                      "--members", "12", "--out", str(out), *map(str, extra)])
    assert result.exit_code == 0, result.output
    assert "validation (ASME V&V 20)" in result.output
    doc = json.loads((Path(out) / "runup.json").read_text())
    assert (Path(out) / "validation.png").is_file()
    assert "Validation (ASME V&V 20)" in (Path(out) / "report.html").read_text()
    return doc["validation"], doc


@pytest.mark.slow
def test_the_papers_gains_read_model_error_against_the_retuned_rotor(retuned, tmp_path):
    path, _true = retuned
    entries, doc = budget_of(path, out=tmp_path / "paper")
    for e in entries:
        assert {"quantity", "channel", "E", "u_num", "u_input", "u_D", "u_val", "k", "verdict"} <= set(e)
    errors = {e["quantity"] for e in entries if e["verdict"] == "model error"}
    assert errors, entries
    assert "mean_position" in errors  # eq. 5 sags where the integrator holds zero: model form
    assert errors & {"phase_change_critical", "phase_change_top", "amplitude_ratio_top"}  # the 1X shape too
    assert doc["provenance"]["validation"]["settings"]["members"] == 12


@pytest.mark.slow
def test_the_true_gains_read_no_model_error(retuned, tmp_path):
    path, true = retuned
    entries, _doc = budget_of(path, "--params", true, out=tmp_path / "true")
    compared = [e for e in entries if e["verdict"] != "not comparable"]
    assert len({e["quantity"] for e in compared}) >= 3
    assert [e for e in compared if e["verdict"] == "model error"] == []
    for e in compared:
        assert e["u_input"] > 0 and e["u_D"] > 0 and e["u_num"] > 0, e


def test_no_validation_writes_none(retuned, tmp_path):
    path, true = retuned
    result = CliRunner().invoke(cli, ["runup", str(path), "--sim", "--no-blocks", "--waterfall-lines", "0",
                                      "--no-validation", "--json", "--params", str(true), "--window", "0:1"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.output)["validation"] is None


def test_a_tracked_point_s_stated_noise_is_the_tracker_s_scatter(tmp_path):
    """A run-up 6000 -> 12 000 r/min of white noise alone (closed form, e_r = 0, sigma 0.2 um, seeded): the 1X
    vectors the run-up tracker fits per revolution scatter with the per-quadrature std the budget states for
    them, sigma sqrt(2/n) (the least-squares variance of a sine's quadrature over n samples; a Monte Carlo over
    the ~300 points and 4 probes: 1.4 % standard error, 8 % allowed); the points' speeds in rad/s are 2 pi/60
    of their r/min."""
    import math

    import numpy as np

    from amb_validate.metrics.noise import noise_floor
    from amb_validate.records import load_record
    from amb_validate.runup import runup
    from amb_validate.vv.quantities import RunupSide
    from amb_validate.vv.runup import point_speeds, tracked_point_noise

    ds = raw_record(Loop.from_params(load_params()), rpm0=6000.0, rpm1=12000.0, duration=2.0, sample_rate=10000.0,
                    e_r=0.0, beta=0.0, seed=3, noise=0.2e-6)
    record = load_record(write_record(tmp_path, "noise", ds))
    result = runup(record, orders=(1,), waterfall_lines=0)
    stated = tracked_point_noise(result.track, noise_floor(record)["white_rms"], 10000.0)
    vec = result.vectors(1.0)
    z = []
    for key, std in stated.items():
        plane, axis = key.split(".")
        v = vec.sel(plane=plane, axis=axis).values[5:]  # the first revolutions' angle is extrapolated
        z += [v.real / std[5:], v.imag / std[5:]]
    assert float(np.std(np.concatenate(z))) == pytest.approx(1.0, abs=0.08)  # 1.035; sqrt(1/n): 1.46
    side = RunupSide([6000.0, 9000.0], {"left.x": [0j, 0j]}, {"left.x": 0.0})
    np.testing.assert_allclose(point_speeds(side), [2 * math.pi * 100.0, 2 * math.pi * 150.0], rtol=1e-15)
