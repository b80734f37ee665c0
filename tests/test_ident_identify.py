"""``identify`` on rig-emulator recordings of known truth: accuracy and intervals for a matched model,
the truth never read from metadata, no keyphasor, a diverging filter, contact stiffness without blocks,
the result object, ``Params.with_identified`` and a small coverage study (the full one:
benchmarks/study_ident_coverage.py)."""

from __future__ import annotations

import json
import math
import re
import warnings

import numpy as np
import pytest
import xarray as xr

from amb_validate.ident import (
    FilterDivergenceError,
    InconsistentFilterWarning,
    NotIdentifiableWarning,
    UndefinedPhaseWarning,
    identified_params,
    identify,
)
from amb_validate.model.params import load_params
from amb_validate.metrics.phase import wrap_difference
from ident_records import TRUE_PHASE, recording, raw_recording, truth_params

E_TRUE = truth_params().rotor.unbalance_eccentricity


@pytest.fixture(scope="module")
def matched():
    """pid_nonlinear record and filter (the emulator's reading), no blocks, 0.1 s at 20 kS/s."""
    ds = recording(seed=0)
    return ds, identify(ds, load_params(options={"amb_force_law": "pid_nonlinear"}), blocks=False)


def test_matched_model_meets_the_goals_and_its_interval_holds_the_truth(matched):
    _ds, r = matched
    e, b = r.estimates["unbalance_eccentricity"], r.estimates["unbalance_phase"]
    assert abs(e.value / E_TRUE - 1) < 0.05 and abs(math.degrees(b.value - TRUE_PHASE)) < 5  # the goals
    assert e.interval[0] <= E_TRUE <= e.interval[1]
    assert b.interval[0] <= TRUE_PHASE <= b.interval[1]
    # 0.1 s of 4 channels with 0.2 µm noise resolve 11.2 µm to about 0.03 %: the interval is that narrow
    assert e.std / E_TRUE < 1e-3
    assert r.consistency["inside"] and r.whiteness["white"]
    assert r.info["method"] == "ukf" and r.info["filter"]["sigma_points"] == 2 * 22 + 1


def test_blocks_that_stay_pinned_are_added_mass(tmp_path):
    """A record with the 8 pinned blocks (emulator): the default filter takes them as added mass
    (pinned_equivalent) and lands where the filter with their 32 states did (docs Table 3: +0.017 %,
    −0.012°), not where the filter without them does (−0.50°)."""
    ds = recording(seed=3, blocks=True, t_end=0.05)
    p = load_params(options={"amb_force_law": "pid_nonlinear"})
    with warnings.catch_warnings():  # a 0.05 s record: its NIS is asserted below, not warned about
        warnings.simplefilter("ignore", InconsistentFilterWarning)
        r = identify(ds, p, blocks=True, baseline=False)
    assert r.consistency["ratio"] < 1.1  # intervals at most ~5 % too narrow
    assert "added mass" in r.info["blocks_model"] and not r.info["blocks"] and r.info["blocks_in_record"]
    assert r.info["filter_rotor_mass"] > r.info["rotor_mass"]
    e, b = r.estimates["unbalance_eccentricity"], r.estimates["unbalance_phase"]
    assert abs(e.value / E_TRUE - 1) < 2e-3 and abs(math.degrees(wrap_difference(b.value - TRUE_PHASE))) < 0.15


def test_least_squares_baseline_is_beside_the_kalman_answer(matched):
    _ds, r = matched
    d = r.distance_to_baseline()
    assert r.baseline is not None and r.baseline.method == "simulation"
    assert abs(d["magnitude_ratio_minus_1"]) < 2e-3 and abs(math.degrees(d["phase_difference_rad"])) < 0.2
    assert abs(r.baseline.eccentricity / E_TRUE - 1) < 0.01


def test_the_truth_is_never_read_from_metadata(matched):
    ds, r = matched
    planted = ds.copy()
    raw_attrs = dict(raw_recording(0).attrs)
    # everything the emulator wrote into the file, plus plainly wrong values of the very quantities sought
    planted.attrs.update({k: v for k, v in raw_attrs.items() if isinstance(v, (str, int, float))})
    planted.attrs.update({"unbalance_eccentricity": 99e-6, "unbalance_phase": 2.0, "params_file": "/nonexistent.toml",
                          "model_options": json.dumps({"amb_force_law": "stiffness_damping"}),
                          "rotor.unbalance_eccentricity": "99 um"})
    again = identify(planted, load_params(options={"amb_force_law": "pid_nonlinear"}), blocks=False)
    np.testing.assert_array_equal(again.parameter_mean, r.parameter_mean)
    np.testing.assert_array_equal(again.parameter_cov, r.parameter_cov)


def test_without_a_keyphasor_the_phase_is_undefined_and_said_so():
    ds = recording(seed=0).drop_vars(["rotor_angle", "keyphasor", "keyphasor_event_time", "speed_per_revolution"])
    with pytest.warns(UndefinedPhaseWarning, match="phase is undefined"):
        r = identify(ds, load_params(options={"amb_force_law": "pid_nonlinear"}), blocks=False)
    b = r.estimates["unbalance_phase"]
    assert b.value is None and not b.identifiable and "no keyphasor" in b.note
    assert abs(r.value("unbalance_eccentricity") / E_TRUE - 1) < 0.01  # the magnitude needs no phase reference
    assert "undefined" in r.summary() and "β=undefined" in repr(r)
    with pytest.raises(Exception, match="phase is undefined"):
        r.parameter_changes()


def test_a_diverging_filter_says_why_and_returns_the_least_squares_answer_labelled():
    """Issue 22: a noise level ten times too small makes the innovations ~10x larger than the filter
    believes (NIS ~100x): the filter's answer is not given; the least-squares 1X answer of the same record
    is, labelled as such (reference: :func:`least_squares_unbalance` on the same window, a second method)."""
    from amb_validate.ident import FilterDivergedWarning

    ds = recording(seed=0)
    with pytest.warns(FilterDivergedWarning, match="diverged: mean NIS"):
        r = identify(ds, load_params(options={"amb_force_law": "pid_nonlinear"}), blocks=False, noise=0.02e-6)
    assert r.info["method"] == "least squares (1X)" and "mean NIS" in r.info["fallback"]
    assert r.value("unbalance_eccentricity") == pytest.approx(r.baseline.eccentricity, rel=1e-12)
    assert r.value("unbalance_phase") == pytest.approx(r.baseline.phase, rel=1e-12)
    assert "ARE the least-squares 1X answer" in r.summary() and "the Kalman filter diverged" in r.summary()
    assert r.estimates["unbalance_eccentricity"].interval is not None


def test_a_diverging_filter_without_a_least_squares_answer_is_an_error():
    """Fewer than 2 revolutions hold no least-squares answer: the divergence stays an error, saying so."""
    ds = recording(seed=0)
    t = ds["time"].values
    short = ds.sel(time=slice(t[0], t[0] + 1.5 * 60.0 / 12000.0))
    with pytest.raises(FilterDivergenceError, match="no least-squares answer either"):
        identify(short, load_params(options={"amb_force_law": "pid_nonlinear"}), blocks=False, noise=0.002e-6,
                 start="model")


def test_contact_stiffness_without_blocks_in_the_model_is_not_identifiable():
    ds = recording(seed=0)
    with pytest.warns(NotIdentifiableWarning, match="no blocks"):
        r = identify(ds, load_params(options={"amb_force_law": "pid"}), blocks=False,
                     estimate="unbalance,contact_stiffness")
    k = r.estimates["contact_stiffness"]
    assert k.value is None and not k.identifiable
    assert "blocks__contact_stiffness" not in r.parameter_changes()
    assert "contact stiffness" in r.summary() and "not identifiable" in r.summary()


@pytest.mark.slow
def test_contact_stiffness_from_a_recording_without_blocks_is_not_identifiable():
    """The rig had no blocks, the model has them (pinned, the default reading): the record's own local
    information on ln K_s (the model from the filter's prior over the record's sample times) is nil, so
    the tool says so, with the numbers, and returns no value."""
    ds = recording(seed=1)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = identify(ds, load_params(options={"amb_force_law": "pid_nonlinear"}), blocks=True,
                     estimate=("unbalance", "contact_stiffness"), window=(0.0, 0.0105))
    assert [w for w in caught if issubclass(w.category, NotIdentifiableWarning)
            and "contact stiffness not identifiable" in str(w.message)]
    # the model has blocks, the record none: its NIS may leave the 95 % band (issue 14 F: asserted, not
    # leaked into the test output), but only by a few per cent of the interval width
    for w in caught:
        if issubclass(w.category, InconsistentFilterWarning):
            assert float(re.search(r"too narrow by about ([0-9.]+)x", str(w.message)).group(1)) < 1.1
    k = r.estimates["contact_stiffness"]
    check = r.info["stiffness_check"]
    assert k.value is None and not k.identifiable and "the record cannot show it" in k.note
    assert check["posterior_ratio_bound"] > 0.99  # even with everything else known, the data would not help
    assert check["rms_sensitivity_m"] < 1e-10  # against 200 nm of probe noise
    assert r.estimates["unbalance_eccentricity"].identifiable  # the unbalance still is
    assert abs(r.value("unbalance_eccentricity") / E_TRUE - 1) < 0.01


def test_result_object_round_trips_and_renders(matched, tmp_path):
    _ds, r = matched
    ds = r.to_dataset()
    assert {"unbalance_eccentricity", "unbalance_phase_std", "innovation", "nis"} <= set(ds.variables)
    path = r.save(tmp_path / "ident.nc")
    back = xr.load_dataset(path)
    np.testing.assert_allclose(back["unbalance_eccentricity"].values, ds["unbalance_eccentricity"].values)
    est = json.loads(back.attrs["estimates"])
    assert est["unbalance_eccentricity"]["value"] == pytest.approx(r.value("unbalance_eccentricity"))
    doc = json.loads(r.to_json())
    assert doc["consistency"]["expected"] == 4 and doc["least_squares"]["method"] == "simulation"
    assert "<table>" in r._repr_html_() and len(repr(r)) < 200
    text = r.summary()
    assert "unbalance e_r" in text and "least squares" in text and "NIS" in text
    fig = r.plot()
    assert len(fig.axes) >= 4
    written = r.export(tmp_path / "out")
    assert all(p.exists() for p in written.values())


def test_with_identified_feeds_a_simulation_that_matches_the_record(matched):
    from amb_validate.metrics.spectra import order_amplitudes
    from amb_validate.sim.simulate import simulate

    ds, r = matched
    base = load_params(options={"amb_force_law": "pid_nonlinear"})
    p = base.with_identified(r)
    assert p.rotor.unbalance_eccentricity == pytest.approx(r.value("unbalance_eccentricity"))
    assert p.rotor.unbalance_phase == pytest.approx(r.value("unbalance_phase"))
    p2, _ = identified_params(ds, base, blocks=False, baseline=False)
    assert p2.rotor.unbalance_eccentricity == pytest.approx(p.rotor.unbalance_eccentricity, rel=1e-9)
    sim = simulate(p, t_end=0.4, sample_rate=20000, blocks=False).to_dataset()
    a_sim = order_amplitudes(sim, (0.3, 0.4), orders=(1,))
    a_rec = order_amplitudes(ds, orders=(1,))
    np.testing.assert_allclose(a_sim["amplitude"].values, a_rec["amplitude"].values, rtol=2e-3)
    dphase = np.angle(np.exp(1j * (a_sim["phase"].values - a_rec["phase"].values)))
    assert np.max(np.abs(np.degrees(dphase))) < 0.2


def test_small_coverage_study():
    """Ten seeded emulator recordings (noise and start angle differ), the exact linear filter on the matching
    pid law: a smoke test that the emulator's path works (the coverage claim itself, with the power the
    seeds allow, is tests/test_ident_closed_form.py, on recordings the simulator did not make)."""
    p = load_params(options={"amb_force_law": "pid"})
    hits_e = hits_b = inconsistent = 0
    for seed in range(10):
        ds = recording(seed=seed + 100, law="pid", settle=0.3 + 0.01 * seed)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", InconsistentFilterWarning)
            r = identify(ds, p, blocks=False, baseline=False)
        inconsistent += any(issubclass(w.category, InconsistentFilterWarning) for w in caught)
        assert r.info["method"] == "linear"
        e, b = r.estimates["unbalance_eccentricity"], r.estimates["unbalance_phase"]
        hits_e += e.interval[0] <= E_TRUE <= e.interval[1]
        hits_b += abs(wrap_difference(b.value - TRUE_PHASE)) <= b.parts["half_width"]
    assert hits_e >= 8 and hits_b >= 8, (hits_e, hits_b)
    # the matching model's mean NIS leaves its 95 % band in ~5 % of records (issue 14 F: one of these
    # ten did, which leaked into the test output): binomial, P(>= 3 of 10) = 0.012
    assert inconsistent <= 2, inconsistent


def test_bad_inputs_are_one_line_errors():
    from amb_validate.errors import InputError, ParameterError

    ds = recording(seed=0)
    with pytest.raises(ParameterError, match="cannot estimate"):
        identify(ds, estimate="unbalance,mass")
    with pytest.raises(ParameterError, match="method='linear' needs"):
        identify(ds, load_params(options={"amb_force_law": "pid_nonlinear"}), blocks=False, method="linear")
    with pytest.raises(InputError, match="revolutions"):
        identify(ds, blocks=False, window=(0.0, 0.004))
    with pytest.raises(ParameterError, match="noise must be positive"):
        identify(ds, blocks=False, noise=-1.0)
    bad = ds.copy()
    bad["displacement"][5, 0, 0] = np.nan
    with pytest.raises(InputError, match="non-finite"):
        identify(bad, blocks=False)


def test_the_kernel_tangent_of_a_linear_law_is_its_state_matrix():
    """Two implementations: the compiled right-hand side differentiated numerically at its equilibrium
    (filters.nonlinear_tangent) and the closed-form closed-loop matrix of frequency_response."""
    from amb_validate.ident._model import FilterModel
    from amb_validate.ident.filters import nonlinear_tangent
    from amb_validate.model.frequency_response import linear_steady_state, state_matrix

    p = load_params(options={"amb_force_law": "pid"})
    model = FilterModel(p, omega=p.speed, blocks=False, estimate=("unbalance",), channel_index=[0, 1, 2, 3],
                        rtol=1e-6, atol=1e-10)
    a, y_eq = nonlinear_tangent(model)
    a_ref = state_matrix(p, p.speed)
    assert np.max(np.abs(a - a_ref)) < 1e-6 * np.max(np.abs(a_ref))
    y_ref = linear_steady_state(p.replace(rotor__unbalance_eccentricity=0.0), p.speed)[0]
    np.testing.assert_allclose(y_eq, y_ref, rtol=1e-6, atol=1e-12)


def test_the_linearised_filter_with_its_harmonic_correction_lands_on_the_unscented_one(matched):
    """pid_nonlinear through the tangent KF: uncorrected it is off by ~0.08 % / −0.07° (the magnet's
    third-order terms); with the describing-function correction within 0.5 σ of the unscented filter."""
    ds, r_ukf = matched
    r = identify(ds, load_params(options={"amb_force_law": "pid_nonlinear"}), blocks=False, method="linearised")
    assert "tangent" in r.info["filter_name"] and r.info["harmonic_correction"]["relative"] > 3e-4
    for name in ("unbalance_eccentricity", "unbalance_phase"):
        a, b = r.estimates[name], r_ukf.estimates[name]
        assert abs(a.value - b.value) < 0.5 * b.std, name
