"""Which uncertain inputs a run has (amb_validate/vv/uncertainty.py).

References: the documented precedence (defaults, then the parameter file, then the rig file; ``defaults =
false`` drops the defaults), the bundled default file itself (every entry with a reason), and the
recordings' own statement of the parameter file they were made with (synth's params_sha256).
"""

from __future__ import annotations

import json

import pytest
import xarray as xr

from amb_validate.model.params import DEFAULT_PARAMS_FILE, load_params
from amb_validate.vv.uncertainty import default_inputs, own_model_unbalance, resolve_inputs


def params_with(tmp_path, section: str):
    path = tmp_path / "p.toml"
    path.write_text(DEFAULT_PARAMS_FILE.read_text() + "\n" + section)
    return load_params(path)


def record_with_rig_uncertainty(entries, defaults=True):
    cal = {"uncertainty": {"defaults": defaults, "entries": entries}}
    return xr.Dataset(attrs={"calibration": json.dumps(cal)})


def test_every_default_has_a_reason_and_the_unbalance_is_not_among_them():
    names = {e.name for e in default_inputs()}
    assert all(e.reason for e in default_inputs())
    assert "measurement.probe_sensitivity" in names and "table1.kp" in names
    assert not names & {"table2.unbalance_eccentricity", "assumed.unbalance_phase"}


def test_the_defaults_apply_and_a_file_replaces_one_of_them(tmp_path):
    base = resolve_inputs(load_params())
    kp = next(e for e in base.model if e.name == "table1.kp")
    assert kp.source == "default" and kp.size == pytest.approx(0.01)
    assert base.known == set()
    p = params_with(tmp_path, '[uncertainty.table1]\nkp = { distribution = "uniform", half_width = { value = 5, unit = "%" } }\n')
    got = resolve_inputs(p)
    kp = next(e for e in got.model if e.name == "table1.kp")
    assert (kp.distribution, kp.size, kp.source) == ("uniform", pytest.approx(0.05), p.source_file)
    assert len(got.model) == len(base.model)  # the other defaults stay


def test_the_rig_file_comes_after_the_parameter_file_and_defaults_false_drops_the_rest(tmp_path):
    p = params_with(tmp_path, '[uncertainty.table1]\nkp = { distribution = "normal", std = { value = 3, unit = "%" } }\n')
    rig = record_with_rig_uncertainty([{"name": "table1.kp", "distribution": "normal", "std": 0.07, "relative": True,
                                        "source": "rig.toml"}], defaults=False)
    got = resolve_inputs(p, rig)
    assert [e.name for e in got.model] == ["table1.kp"]
    assert got.model[0].size == pytest.approx(0.07) and got.model[0].source == "rig.toml"
    assert got.measurement == [] and any("defaults = false" in n for n in got.notes)


def test_naming_the_unbalance_states_it_known(tmp_path):
    p = params_with(tmp_path, '[uncertainty.table2]\nunbalance_eccentricity = { distribution = "normal", std = { value = 0.5, unit = "um" } }\n')
    got = resolve_inputs(p)
    assert got.known == {"unbalance_eccentricity"}
    e_r = next(e for e in got.model if e.name == "table2.unbalance_eccentricity")
    assert e_r.standard_uncertainty(got.nominal[e_r.name]) == pytest.approx(0.5e-6)


def test_a_recording_made_with_this_very_file_knows_its_unbalance(tmp_path):
    p = load_params()
    made = xr.Dataset(attrs={"recorded_params_sha256": p.source_sha256})
    entries = own_model_unbalance(made, p)
    assert {e.name for e in entries} == {"table2.unbalance_eccentricity", "assumed.unbalance_phase"}
    assert all(e.size == 0 for e in entries) and "own model" in entries[0].source
    other = params_with(tmp_path, "# another file\n")
    assert own_model_unbalance(made, other) == ()
    assert own_model_unbalance(xr.Dataset(), p) == ()


def test_the_inputs_recorded_in_the_provenance_give_nominal_and_standard_uncertainty():
    got = resolve_inputs(load_params())
    doc = {d["name"]: d for d in got.to_list()}
    assert doc["table1.kp"]["nominal"] == 2.3
    assert doc["table1.kp"]["standard_uncertainty"] == pytest.approx(0.023)
    assert doc["table1.air_gap"]["standard_uncertainty"] == pytest.approx(8e-6 / 3 ** 0.5)
    assert doc["text.air_gap"]["propagated"].startswith("not used")
    assert doc["measurement.probe_sensitivity"]["propagated"] == "measurement (u_D)"


def test_an_unbalance_identified_elsewhere_enters_with_the_identification_s_standard_deviations():
    """A phase identified as beta +- z sigma (95 %, z = Phi^-1(0.975) from scipy.stats.norm: the normal's
    quantile, independent of the code's constant) enters as a normal of std sigma, not of the half width;
    e_r with its std as given."""
    from types import SimpleNamespace

    from scipy.stats import norm

    from amb_validate.vv.uncertainty import identified_unbalance

    sigma, beta = 0.03, 1.2
    z = norm.ppf(0.975)
    ident = SimpleNamespace(estimates={
        "unbalance_eccentricity": SimpleNamespace(value=9e-6, std=4e-8),
        "unbalance_phase": SimpleNamespace(value=beta, interval=(beta - z * sigma, beta + z * sigma))})
    e_r, phase = identified_unbalance(ident, "other.tdms")
    assert (e_r.name, e_r.distribution, e_r.size) == ("table2.unbalance_eccentricity", "normal", 4e-8)
    assert (phase.name, phase.distribution) == ("assumed.unbalance_phase", "normal")
    assert phase.standard_uncertainty() == pytest.approx(sigma, rel=1e-9)
    assert e_r.source == phase.source == "other.tdms"
