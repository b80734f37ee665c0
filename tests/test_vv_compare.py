"""The budget of ``compare --sim`` (amb_validate/vv/compare.py) end to end.

References:
- the bundled recordings were made by the rig emulator from this very model and parameter file (their
  properties say so): every quantity must be consistent, with each u term present;
- closed-form steady recordings of the retuned rotor made outside the project (tests/closed_form_runup.py,
  the linear PID loop written by hand) with the proportional gain off by δ: the comparison error of the 1X
  phase must be the closed form's θ(kp) − θ(kp (1 + δ)), u_input the closed form's |∂θ/∂ln kp| σ, and the
  verdict must flip from consistent to model error as |E| passes k u_val;
- compare's own metrics: S and D are the numbers compare reports for the same records.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from amb_validate.compare import compare_files
from amb_validate.model.params import DEFAULT_PARAMS_FILE, load_params

from closed_form_runup import Loop, raw_record, write_record

DATA = Path(__file__).resolve().parents[1] / "data" / "recordings"


@pytest.mark.slow
def test_the_bundled_recording_is_consistent_with_its_own_model_in_every_quantity():
    cmp = compare_files(DATA / "rig12k_blocks.tdms", simulate=True, progress=False)  # the defaults: 32 members, k 2
    b = cmp.validation
    assert len(b.entries) == 18  # the unbalance is the recording's own model's: 1X and p-p validated too
    assert [e.verdict for e in b.entries] == ["consistent"] * 18
    for e in b.entries:
        assert e.u_num > 0 and e.u_input > 0 and e.u_D > 0, (e.quantity, e.channel)
        # both numerical variants ran and moved S; the record's noise is in every u_D
        assert e.parts["u_num"]["tolerance"] > 0 and e.parts["u_num"]["run_in"] > 0, (e.quantity, e.channel)
        assert e.parts["u_D"]["noise"] > 0, (e.quantity, e.channel)
    # S and D are compare's own numbers
    e = b.entry("amplitude_1x", "left.x")
    assert e.S == pytest.approx(cmp.metrics["simulated"]["amplitude_1x_m"]["left"]["x"], rel=1e-12)
    assert e.D == pytest.approx(cmp.metrics["measured"]["amplitude_1x_m"]["left"]["x"], rel=1e-12)
    e = b.entry("mean_position", "right.y")
    assert e.D == pytest.approx(cmp.metrics["measured"]["mean_position_m"]["right"]["y"], rel=1e-12)
    assert cmp.to_dict()["validation"][0]["verdict"] == "consistent"
    prov = cmp.provenance["validation"]
    assert {i["name"] for i in prov["inputs"]} >= {"table1.kp", "measurement.probe_sensitivity",
                                                   "table2.unbalance_eccentricity"}
    assert prov["settings"]["members"] == 32 and len(prov["settings"]["varied_inputs"]) >= 10


def test_without_a_known_unbalance_only_unbalance_free_quantities_are_validated(tmp_path):
    """A parameter file other than the one the recording was made with (same values, other bytes): the
    recording's unbalance is then unknown, and 1X and p-p are left out with a note."""
    params = tmp_path / "copy.toml"
    params.write_text(DEFAULT_PARAMS_FILE.read_text() + "\n# a copy\n")
    cmp = compare_files(DATA / "rig12k_noblocks.tdms", simulate=True, params=params, window=(0.02, 0.12),
                        progress=False, validation={"members": 8})
    names = {e.quantity for e in cmp.validation.entries}
    assert names == {"mean_position", "ellipse_ratio"}
    assert any("not validated: amplitude_1x, phase_1x, ptp" in n for n in cmp.validation.notes)


def test_no_validation_skips_the_budget():
    cmp = compare_files(DATA / "rig12k_noblocks.tdms", simulate=True, window=(0.02, 0.06), progress=False,
                        validation=False)
    assert cmp.validation is None and cmp.to_dict()["validation"] is None


# ---- the verdict flips with a true offset of an input --------------------------------------------------------

RPM = 10000.0
SIGMA_KP = 0.02  # the [uncertainty] of kp the model is run with


def _params_file(folder: Path) -> Path:
    """The retuned rotor as the user knows it: gains 2.0 / 1.0e-3, the linear PID law, the unbalance known
    exactly (9 µm at 40°), and kp the only uncertain input (σ 2 %)."""
    text = DEFAULT_PARAMS_FILE.read_text()
    text = text.replace('kp = { value = 2.3,', 'kp = { value = 2.0,').replace('kd = { value = 1.4e-3,', 'kd = { value = 1.0e-3,')
    text = text.replace('unbalance_eccentricity = { value = 0.008,', 'unbalance_eccentricity = { value = 0.009,')
    text = text.replace('[assumed.unbalance_phase]\nvalue = 0.0', '[assumed.unbalance_phase]\nvalue = 40.0')
    text = text.replace('amb_force_law = "stiffness_damping"', 'amb_force_law = "pid"')
    text += ('\n[uncertainty]\ndefaults = false\n[uncertainty.table1]\nkp = { distribution = "normal", std = '
             f'{{ value = {100 * SIGMA_KP:g}, unit = "%" }} }}\n[uncertainty.table2]\nunbalance_eccentricity = '
             '{ distribution = "normal", std = 0 }\n[uncertainty.assumed]\nunbalance_phase = { distribution = '
             '"normal", std = 0 }\n')
    path = folder / "retuned.toml"
    path.write_text(text)
    p = load_params(path)
    assert (p.amb.kp, p.amb.kd, p.rotor.unbalance_eccentricity) == (2.0, 1.0e-3, 9e-6)
    return path


def _lag(kp: float) -> float:
    """The closed form's 1X lag of an x probe behind the mark [rad] at RPM (β = 40°): θ = −β − arg X."""
    loop = Loop.from_params(load_params(), kp=kp, kd=1.0e-3)
    return float(-math.radians(40.0) - np.angle(loop.response(RPM * math.pi / 30.0)))


@pytest.mark.slow
def test_the_verdict_flips_when_the_gains_true_offset_passes_k_u_val(tmp_path):
    params = _params_file(tmp_path)
    d_lag = (_lag(2.0 * 1.001) - _lag(2.0 * 0.999)) / 0.002  # ∂θ/∂ln kp of the closed form
    results = {}
    for delta in (0.01, 0.10):
        loop = Loop.from_params(load_params(), kp=2.0 * (1 + delta), kd=1.0e-3)
        ds = raw_record(loop, rpm0=RPM, duration=0.2, sample_rate=20480.0, e_r=9e-6, beta=math.radians(40.0),
                        seed=11, law="pid")
        path = write_record(tmp_path, f"offset_{delta:g}", ds)
        cmp = compare_files(path, simulate=True, params=params, blocks=False, progress=False,
                            validation={"members": 16})
        results[delta] = cmp.validation.entry("phase_1x", "left.x")
    for delta, e in results.items():
        predicted = _lag(2.0) - _lag(2.0 * (1 + delta))  # the model runs kp = 2.0, the rotor had 2.0 (1 + δ)
        assert e.E == pytest.approx(predicted, rel=0.1, abs=math.radians(0.1)), delta
        assert e.u_input == pytest.approx(abs(d_lag) * SIGMA_KP, rel=0.25)
        assert e.dominant_input == "table1.kp"
    small, large = results[0.01], results[0.10]
    assert small.verdict == "consistent" and abs(small.E) <= 2 * small.u_val
    assert large.verdict == "model error" and large.excess == pytest.approx(abs(large.E) - 2 * large.u_val)
    # the flip lies where the offset's E reaches k u_val: between the two offsets
    threshold = 2 * large.u_val / abs(d_lag)
    assert 0.01 < threshold < 0.10


@pytest.mark.slow
def test_an_unbalance_identified_on_the_same_record_is_calibrated_not_validated():
    cmp = compare_files(DATA / "rig12k_noblocks.tdms", simulate=True, identified=True, window=(0.02, 0.2),
                        progress=False, validation={"members": 8})
    status = {e.quantity: e.status for e in cmp.validation.entries}
    assert status["amplitude_1x"] == status["phase_1x"] == status["ptp"] == "calibrated, not validated"
    assert status["mean_position"] == status["ellipse_ratio"] == "validated"
    assert "calibrated, not validated" in cmp.validation.table()
