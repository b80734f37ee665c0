"""``identify(estimate="unbalance,couple")``: the static and the couple unbalance from four probes in two planes,
the least-squares and Kalman routes agreeing, and the fallback to the static unbalance with probes in one plane.

References: the closed-form recordings of tests/closed_form_records.py with a couple unbalance (the hand-written
conical steady state of eq. 5, derived in tests/test_model_unbalance.py; independent of the filter, the
simulator and ``frequency_response``) for the truth; the exact linear Kalman filter as the second implementation
of the unscented one.
"""

from __future__ import annotations

import cmath
import math
import warnings

import numpy as np
import pytest

from amb_validate.ident import InconsistentFilterWarning, NotIdentifiableWarning, identify
from amb_validate.model.unbalance import Unbalance

import closed_form_records as cf

COUPLE = 2.5e-6 * cmath.exp(1j * math.radians(40.0))  # 2500 g mm² at 40°
CASE = {"rpm": 9000.0, "sample_rate": 20000.0, "duration": 0.1, "e_r": 18.19e-6 / 2.14, "beta": math.radians(120.0),
        "couple": COUPLE}


def _identify(ds, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InconsistentFilterWarning)
        return identify(ds, cf.params(), blocks=False, estimate="unbalance,couple", **kw)


@pytest.fixture(scope="module")
def records(tmp_path_factory):
    folder = tmp_path_factory.mktemp("couple")
    return [cf.record(3100 + k, folder, **CASE) for k in range(6)]


def test_static_and_couple_within_their_intervals(records):
    """Six seeded records: every magnitude (static |S|, couple |C|) within 3 of its standard deviations of the truth
    and inside its 95 % interval in at least 5 of 6.  Phases: the keyphasor's timing error turns S and C alike (here
    ~0.2° per record, several times the filter's statistical std; the static phase alone behaves as without a
    couple, tests/test_ident_closed_form.py), so the couple's own error is γ̂ − γ − (β̂ − β), which must lie within
    the two statistical half widths; and the phase intervals (with the timing) hold the truth in at least 4 of 6."""
    from amb_validate.metrics.phase import wrap_difference

    hits = {"unbalance": 0, "couple_unbalance": 0, "unbalance_phase": 0, "couple_phase": 0}
    for ds, truth in records:
        r = _identify(ds)
        e = r.estimates
        s_true, c_true = truth["static"], truth["couple"]
        assert abs(e["unbalance"].value - abs(s_true)) < 3 * e["unbalance"].std
        assert abs(e["couple_unbalance"].value - abs(c_true)) < 3 * e["couple_unbalance"].std
        hits["unbalance"] += e["unbalance"].interval[0] <= abs(s_true) <= e["unbalance"].interval[1]
        hits["couple_unbalance"] += e["couple_unbalance"].interval[0] <= abs(c_true) <= e["couple_unbalance"].interval[1]
        errors = {}
        for name, true in (("unbalance_phase", cmath.phase(s_true)), ("couple_phase", cmath.phase(c_true))):
            est = e[name]
            errors[name] = wrap_difference(est.value - true)
            hits[name] += abs(errors[name]) <= est.parts["half_width"]
        own = abs(errors["couple_phase"] - errors["unbalance_phase"])
        assert own <= e["couple_phase"].parts["statistical_half_width"] + e["unbalance_phase"].parts["statistical_half_width"]
    assert hits["unbalance"] >= 5 and hits["couple_unbalance"] >= 5, hits
    assert hits["unbalance_phase"] >= 4 and hits["couple_phase"] >= 4, hits


def test_kalman_and_least_squares_agree_on_the_couple(records):
    """The two routes on the same record: the couples within 3 combined standard deviations, and within 1 % of |C|
    (measured: ~0.2 %), the static parts as before."""
    for ds, _ in records[:3]:
        r = _identify(ds)
        d = r.couple_distance_to_baseline()
        assert d["vector_distance_relative"] < 0.01
        i = r.parameter_names.index("couple_cos")
        c_kf, c_ls = r.parameter_mean[i:i + 2], np.asarray(r.baseline.couple)
        s = np.sqrt(np.diag(r.parameter_cov)[i:i + 2] + np.diag(r.baseline.full_cov)[2:4])
        assert np.all(np.abs(c_kf - c_ls) < 3 * s)
        assert r.distance_to_baseline()["vector_distance_relative"] < 0.01


def test_the_unscented_filter_on_the_kernels_finds_the_same_couple(records):
    """Second implementation: the UKF propagating sigma points through the batch kernels (the couple in the packed
    slots) against the exact linear KF, on one record: the couples within 1 % of |C|."""
    ds, _ = records[0]
    lin = _identify(ds, window=(0.0, 0.04))
    ukf = _identify(ds, window=(0.0, 0.04), method="ukf")
    assert ukf.info["method"] == "ukf" and lin.info["method"] == "linear"
    a, _ = lin.unbalance()
    b, _ = ukf.unbalance()
    assert abs(a.couple - b.couple) < 0.01 * abs(a.couple)
    assert abs(a.static - b.static) < 0.005 * abs(a.static)


def test_probes_in_one_plane_fall_back_to_the_static_unbalance_and_say_so(records):
    """The fallback: probes in the left plane only cannot tell S from C; the couple is not identifiable, said in a warning and in the estimate's note, and the static unbalance is still estimated."""
    ds, truth = records[0]
    left = ds.sel(plane=["left"])
    with pytest.warns(NotIdentifiableWarning, match="one plane only.*static unbalance only"):
        r = _identify(left)
    assert r.estimates["couple_unbalance"].value is None and not r.estimates["couple_unbalance"].identifiable
    assert "one plane only" in r.estimates["couple_unbalance"].note
    assert r.estimates["unbalance"].identifiable
    assert "couple_cos" not in r.parameter_names
    assert any("one plane only" in w for w in r.warnings)
    unb, cov = r.unbalance()
    assert unb.couple == 0 and np.all(cov[2:, 2:] == 0)


def test_the_identified_couple_goes_into_the_model(records):
    """The closed form's truth (2500 g mm² at 40°) reaches Params through parameter_changes / with_identified, and the text, repr and Dataset carry it."""
    ds, truth = records[0]
    r = _identify(ds)
    changes = r.parameter_changes()
    assert changes["rotor__unbalance_couple"] == pytest.approx(abs(COUPLE), rel=0.02)
    p = cf.params().with_identified(r)
    assert Unbalance.of(p.rotor).couple == pytest.approx(COUPLE, rel=0.02)
    text = r.summary()
    assert "couple unbalance C" in text and "least squares couple" in text
    assert "C=" in repr(r)
    assert "couple_cos" in r.to_dataset()


def test_without_a_couple_asked_for_nothing_changes(tmp_path, records):
    """The default estimate is the static unbalance alone: no couple states, no couple entries.  On a record with a
    couple the static-only filter cannot explain the conical response and refuses (it diverges: mean NIS ~500x
    its expected value; it then returns the labelled least-squares 1X answer instead, issue 22), which is why the
    couple is worth estimating."""
    from amb_validate.ident import FilterDivergedWarning

    ds, _ = cf.record(3199, tmp_path, **dict(CASE, couple=0j))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InconsistentFilterWarning)
        r = identify(ds, cf.params(), blocks=False)
    assert r.parameter_names == ["unbalance_cos", "unbalance_sin"]
    assert "couple_unbalance" not in r.estimates and r.baseline.couple is None
    with pytest.warns(FilterDivergedWarning, match="diverged"):
        fallback = identify(records[0][0], cf.params(), blocks=False)
    assert fallback.info["method"] == "least squares (1X)" and fallback.info["fallback"]


def test_compare_sim_identified_simulates_the_couple(records):
    """The matched run: ``compare --sim --identified`` on a record with a couple identifies static and couple and
    simulates with both; the simulated 1X per probe then matches the recording's (closed form) within 1 % and
    1°, in both planes (a static-only model would miss the conical part: left and right differ by 45 % here)."""
    from amb_validate.compare import compare_files

    ds, _ = records[1]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cmp = compare_files(ds, simulate=True, identified=True, params=cf.params(), blocks=False, run_in=0.3)
    note = next(n for n in cmp.options["notes"] if n.startswith("--identified"))
    assert "C=" in note
    d = cmp.differences  # {plane: {axis: value}}; measured: amplitudes within 0.2 %, phases within 0.08°
    amp = [v for axes in d["amplitude_1x_rel"].values() for v in axes.values()]
    phase = [v for axes in d["phase_1x_error_rad"].values() for v in axes.values()]
    assert len(amp) == 4 and max(abs(v) for v in amp) < 0.01
    assert math.degrees(max(abs(v) for v in phase)) < 1.0


def test_the_four_unknown_least_squares_is_the_textbook_weighted_one():
    """solve_weighted on a random complex G (6 probes x 4 unknowns) with unequal noise per component: the estimate is
    the weighted least squares of the whitened real system (numpy.linalg.lstsq on [Re; Im] rows divided by their
    σ, a second implementation) and, for a scatter at the stated noise (χ²/dof ≤ 1), its covariance is
    (Aᵀ Σ⁻¹ A)⁻¹ (Gauss–Markov); a Monte Carlo of 2000 seeded draws has that covariance (to 8 %: 3 % s.e.)."""
    from amb_validate.ident.couple import solve_weighted

    rng = np.random.default_rng(41)
    g = rng.normal(size=(6, 4)) + 1j * rng.normal(size=(6, 4))
    v_true = np.array([1.0, -0.5, 0.3, 0.8])
    std = rng.uniform(0.02, 0.2, size=(6, 2))
    a = np.vstack([g.real, g.imag])
    s = np.concatenate([std[:, 0], std[:, 1]])
    gm = np.linalg.inv(a.T @ (a / s[:, None] ** 2))
    draws = []
    for _ in range(2000):
        x = g @ v_true + std[:, 0] * rng.standard_normal(6) + 1j * std[:, 1] * rng.standard_normal(6)
        v, cov, _r, chi2 = solve_weighted(x, std, g)
        b = np.concatenate([x.real, x.imag])
        np.testing.assert_allclose(v, np.linalg.lstsq(a / s[:, None], b / s, rcond=None)[0], rtol=1e-9, atol=1e-12)
        if chi2 <= 1.0:
            np.testing.assert_allclose(cov, gm, rtol=1e-9)
        draws.append(v)
    np.testing.assert_allclose(np.cov(np.array(draws).T), gm, rtol=0.08, atol=0.05 * np.max(np.abs(gm)))


def test_the_simulated_static_and_couple_influence_coefficients_are_the_closed_forms():
    """The simulation route (five runs of the full model in one batch, each started on its linear steady state and
    fitted over whole revolutions) against the closed-form static and couple coefficients of the linear law
    (``frequency_response.influence_coefficients``: the steady state of the state matrix, another implementation):
    for eq. 5 without blocks they are the same quantity, the simulated ones to the integrator's accuracy."""
    from amb_validate.ident.couple import influence_static_couple
    from amb_validate.model.params import load_params

    p = load_params()
    idx = np.arange(4)
    closed, method = influence_static_couple(p, p.speed, idx, blocks=False, method="closed form")
    simulated, method_sim = influence_static_couple(p, p.speed, idx, blocks=False, method="simulation")
    assert (method, method_sim) == ("closed form", "simulation")
    np.testing.assert_allclose(simulated, closed, rtol=0, atol=1e-5 * np.max(np.abs(closed)))
    assert np.min(np.abs(closed[:, 2:])) > 1e-3 * np.max(np.abs(closed[:, 2:]))  # the couple's columns are not empty
