"""``identify`` on recordings the simulator did not make (tests/closed_form_records.py: the hand-written
closed-form steady state plus free vibration of the linear rotor, probe noise, 0/90° and 45/135° probes,
step and ramp keyphasors at whole and non-whole samples per revolution).

References: the closed form (independent of the filter, the simulator and ``frequency_response``) for
the truth; the binomial distribution for the coverage claim; the ±½-sample bound of a step edge.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.stats import binom

from amb_validate.ident import InconsistentFilterWarning, NotIdentifiableWarning, identify
from amb_validate.metrics.phase import wrap_difference
from closed_form_records import params, record

#: the four kinds of recording, taken in turn by the seeds
CONFIGS = (
    {"rpm": 12000.0, "sample_rate": 25600.0, "angles_deg": (0.0, 90.0), "rise_samples": 0.0},  # 128 samples/rev, step
    {"rpm": 9000.0, "sample_rate": 20000.0, "angles_deg": (45.0, 135.0), "rise_samples": 0.0},  # 133.3, step
    {"rpm": 12000.0, "sample_rate": 25600.0, "angles_deg": (45.0, 135.0), "rise_samples": 3.0},  # 128, ramp
    {"rpm": 9000.0, "sample_rate": 20000.0, "angles_deg": (0.0, 90.0), "rise_samples": 3.0},  # 133.3, ramp
)
#: 60 seeds, at least 53 intervals holding the truth, for the magnitude and for the phase each:
#: P(pass | 95 % coverage) = 0.990 (a false failure 1 % per quantity), P(pass | 68 %) = 2.4e-4, P(pass |
#: 90 %) = 0.75 (binom, computed in the test)
N_SEEDS, MIN_HITS = 60, 53
DURATION = 0.05


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("closed_form")
    out = []
    for seed in range(N_SEEDS):
        cfg = CONFIGS[seed % len(CONFIGS)]
        ds, truth = record(1000 + seed, folder, duration=DURATION, **cfg)
        with warnings.catch_warnings():  # the NIS band is checked in its own test below
            warnings.simplefilter("ignore", InconsistentFilterWarning)
            r = identify(ds, params(), blocks=False)
        out.append((seed % len(CONFIGS), truth, r))
    return out


def test_the_nis_leaves_its_band_rarely_and_by_little(runs):
    """A recorded finding, not a tuned pass: 8 of the 60 mean NIS lie outside their 95 % band (5 %, i.e.
    3, expected; docs/identification.md), by at most ~8 % of the mean.  Guarded so that it cannot grow
    unnoticed: at most 20 % outside, none off by more than 15 %."""
    outside = [r.consistency for _c, _t, r in runs if not r.consistency["inside"]]
    assert len(outside) <= 0.2 * len(runs)
    assert all(abs(c["ratio"] - 1.0) < 0.15 for c in outside)


def _errors(truth, r):
    e, b = r.estimates["unbalance_eccentricity"], r.estimates["unbalance_phase"]
    return e.value - truth["e_r"], wrap_difference(b.value - truth["beta"]), e, b


def test_binomial_numbers_of_the_coverage_rule():
    assert binom.sf(MIN_HITS - 1, N_SEEDS, 0.95) > 0.985
    assert binom.sf(MIN_HITS - 1, N_SEEDS, 0.68) < 1e-3


def test_95_percent_intervals_hold_the_truth(runs):
    hits_e = hits_b = 0
    for _cfg, truth, r in runs:
        assert r.info["method"] == "linear"
        de, db, e, b = _errors(truth, r)
        hits_e += e.interval[0] <= truth["e_r"] <= e.interval[1]
        hits_b += abs(db) <= b.parts["half_width"]
    assert hits_e >= MIN_HITS and hits_b >= MIN_HITS, (hits_e, hits_b)


def test_step_keyphasor_at_whole_samples_per_revolution_is_a_systematic_bound(runs):
    """128 samples per revolution with an ideal step: the events are off by the same fraction of a sample
    on every revolution; the interval carries ±½ sample of shaft angle (1.41° at 128/rev) as a bound, and
    the errors lie inside it but outside the statistical interval alone (the bias the issue found)."""
    half_sample = math.pi / 128
    errs, outside_stat = [], 0
    for cfg, truth, r in runs:
        if cfg != 0:
            continue
        _de, db, _e, b = _errors(truth, r)
        assert b.parts["timing_bound"] == pytest.approx(half_sample, rel=1e-3)
        assert abs(db) <= half_sample + 4 * b.std
        outside_stat += abs(db) > b.parts["statistical_half_width"]
        errs.append(db)
    assert outside_stat >= len(errs) // 2  # the statistical interval alone would miss most of them


def test_the_bias_of_a_ramp_edge_is_removed(runs):
    """Edges with a finite rise (3 samples): the event is interpolated on the ramp, so even at a whole
    number of samples per revolution no bias remains: no systematic bound, errors statistical (< 4 σ),
    and far below the ±½ sample a step would leave."""
    for cfg, truth, r in runs:
        if cfg not in (2, 3):
            continue
        _de, db, _e, b = _errors(truth, r)
        assert b.parts["timing_bound"] == 0.0
        assert abs(db) < 4 * math.hypot(b.std, b.parts["timing_std"])
        assert abs(db) < 0.1 * math.pi / 128


def test_a_rational_number_of_samples_per_revolution_leaves_a_bounded_common_rounding(runs):
    """133.3 = 400/3 samples per revolution with an ideal step (issue 26, keyphasor timing finding 1): the
    events' positions in their sample intervals cycle through three values, so their rounding does not
    average out; over the window's 7 events its mean is bounded by about ⅙ sample plus the partial cycle (not
    the 0 the interval had), the random part no longer counts it, and the truth lies within."""
    for cfg, truth, r in runs:
        if cfg != 1:
            continue
        t = r.info["keyphasor_timing"]
        assert not t["whole"] and t["samples_per_revolution"] == pytest.approx(400 / 3, abs=0.5)
        assert 1 / 6 <= t["systematic_bound"] * 20000 <= 0.5  # [samples]
        assert t["random_std"] < 0.01 / 20000  # the kp noise only
        _de, db, _e, b = _errors(truth, r)
        assert abs(db) <= b.parts["half_width"] + 4 * b.std


def test_the_least_squares_baseline_carries_the_same_timing_interval(runs):
    _cfg, truth, r = runs[0]
    parts = r.baseline.phase_parts
    assert parts["timing_bound"] == pytest.approx(math.pi / 128, rel=1e-3)
    assert abs(wrap_difference(r.baseline.phase - truth["beta"])) <= parts["half_width"]


def test_phases_are_reported_in_0_to_360_degrees(runs):
    for _cfg, _truth, r in runs:
        assert 0.0 <= r.value("unbalance_phase") < 2 * math.pi
        assert 0.0 <= r.baseline.phase < 2 * math.pi


# --- the identifiability rule at its boundary ---------------------------------------------------------

def _no_unbalance_run(folder, prior_std):
    ds, _truth = record(7, folder, duration=DURATION, e_r=0.0, **CONFIGS[3])
    return identify(ds, params(), blocks=False, baseline=False, unbalance_prior_std=prior_std)


def test_identifiability_rule_at_its_boundary(tmp_path):
    """The posterior std of a linear KF does not depend on the data: σ_post = (σ0⁻² + σ_d⁻²)^-½ with σ_d the
    data's own information (closed form of a Gaussian update).  A record without unbalance (so that any
    prior is consistent with it) and priors σ0 = 1.5 σ_d and 2 σ_d give posterior/prior 0.55 and 0.45:
    on the two sides of the rule's 0.5 (identified needs <= 0.5)."""
    wide = _no_unbalance_run(tmp_path, 1e-3)  # prior 40x the unbalance scale: σ_post ≈ σ_d
    sd = wide.estimates["unbalance"].posterior_std
    with pytest.warns(NotIdentifiableWarning, match=r"is 0\.55\d* of the prior .*identified needs <= 0\.5"):
        below = _no_unbalance_run(tmp_path, 1.5 * sd)
    above = _no_unbalance_run(tmp_path, 2.0 * sd)
    r_below = below.estimates["unbalance"].posterior_std / below.estimates["unbalance"].prior_std
    r_above = above.estimates["unbalance"].posterior_std / above.estimates["unbalance"].prior_std
    assert r_below == pytest.approx(1 / math.sqrt(1 + 1.5**2), rel=0.02)
    assert r_above == pytest.approx(1 / math.sqrt(1 + 2.0**2), rel=0.02)
    assert not below.estimates["unbalance_eccentricity"].identifiable
    assert below.value("unbalance_eccentricity") is None and "not identifiable" in below.summary()
    assert above.estimates["unbalance_eccentricity"].identifiable
    assert "not identifiable: not identifiable" not in below.summary()


# --- bad input -----------------------------------------------------------------------------------------

def test_a_window_without_keyphasor_edges_gives_the_magnitude_and_no_phase(tmp_path):
    from amb_validate.ident import UndefinedPhaseWarning

    ds, truth = record(11, tmp_path, duration=0.1, **CONFIGS[2])
    ev = ds["keyphasor_event_time"].values
    ds = ds.assign(keyphasor_event_time=("keyphasor_event", np.where(ev < 0.02, ev, np.nan)))  # a dropout after 20 ms
    with pytest.warns(UndefinedPhaseWarning, match="holds no keyphasor edge"):
        r = identify(ds, params(), blocks=False, window=(0.03, 0.09))
    b = r.estimates["unbalance_phase"]
    assert b.value is None and "no keyphasor edge" in b.note
    e = r.estimates["unbalance_eccentricity"]
    assert abs(e.value - truth["e_r"]) < 4 * e.std  # the magnitude needs no phase reference


def test_absurd_displacements_are_one_error_naming_where(tmp_path):
    from amb_validate.errors import InputError

    ds, _ = record(12, tmp_path, duration=DURATION, **CONFIGS[0])
    ds["displacement"][40, 1, 0] = 1e308
    with pytest.raises(InputError, match=r"beyond 10 mm in the window \(up to 1e\+308 m, between t = 0.0015625 s"):
        identify(ds, params(), blocks=False)


def test_a_non_finite_filter_state_names_the_file_and_the_sample():
    from amb_validate.ident import FilterDivergenceError
    from amb_validate.ident.identify import _Recorder

    rec = _Recorder(10, np.arange(10), np.array([0, 1]), 2)
    with pytest.raises(FilterDivergenceError, match=r"rec\.tdms: the filter's state became non-finite .* at sample 3 "
                                                     r"\(t = 0\.003 s\)"):
        rec.store(3, np.array([1.0, np.nan, 0.0]), np.eye(3), np.zeros(2), np.eye(2), "rec.tdms", 0.003)


def test_the_issue_recording_whose_sigma_points_went_through_a_wall_runs_to_its_end(tmp_path):
    """Issue 17: a closed-form 9 000 r/min, 45/135° record through the model with the blocks' 32 states
    (which the record does not have) ended at a sigma point with "block 5 went through its hole wall".
    Sigma points outside the domain are now clipped, and a mean pushed through a wall by an update is
    projected back onto it: the run reaches the end of its window, and the verdict is the innovations'
    (this model does not fit this record: its mean NIS says so), not a wall crossing."""
    from amb_validate.ident import FilterDivergenceError
    from amb_validate.model.params import load_params

    ds, _truth = record(2, tmp_path, rpm=9000.0, sample_rate=20000.0, duration=0.014, angles_deg=(45.0, 135.0),
                        rise_samples=3.0)
    # With the Hertz blocks the innovations said the model does not fit (a FilterDivergenceError on the mean
    # NIS); with the hybrid default the pinned blocks are added mass, which fits this record too.  Either
    # way the run must end on the innovations' verdict or reach the end of its window, never on a wall.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            r = identify(ds, load_params(), blocks=True, block_model="states", baseline=False)
        except FilterDivergenceError as exc:
            assert "the filter diverged: mean NIS" in str(exc) and "hole wall" not in str(exc)
        else:
            t = np.asarray(ds["time"].values)
            assert float(np.max(r.sample_time)) >= t[-1] - 2.0 * (t[1] - t[0])  # the whole window


# --- issue 22: rotors other than the paper's, through a user's files --------------------------------------

import closed_form_rotors as cf  # noqa: E402  (the generalised closed form: any rotor, written as files)


def _user_files(folder, rotor, *, e, runout_um=None, file_eccentricity=None, seed=22):
    """A user's folder for ``rotor``: the TDMS (Ch0..Ch3, Tach) and their parameter file; a rig file beside the
    recording (input range 12 V: a heavy rotor's sag moves the API 670 probes' -10 V towards the rail)."""
    if file_eccentricity is not None:
        rotor = cf.with_values(rotor, eccentricity=file_eccentricity)
    rec, params_file, truth = cf.user_recording(folder, rotor, e=e, duration=0.5, sample_rate=10000.0, seed=seed,
                                                runout_um=runout_um)
    (folder / "run.rig.toml").write_text(cf.rig_text(input_range=12.0))
    return rec, params_file, truth


def _holds(estimate, value) -> bool:
    lo, hi = estimate.interval
    return lo <= value <= hi


@pytest.mark.parametrize("rotor", [cf.SMALL_ROTOR, cf.MEDIUM_ROTOR, cf.LARGE_ROTOR, cf.USER_ROTOR],
                         ids=lambda r: r.name)
def test_identify_holds_the_truth_on_rotors_of_half_a_kilo_to_200_kg(tmp_path, rotor):
    """0.5, 4.9, 10 and 200 kg rotors (their own bearings: the pole area scaled with the mass), each with its
    own parameter file.  Reference: the closed form (tests/closed_form_rotors.py); the file's e_r 1.5x away
    from the truth (the filter's prior only)."""
    from amb_validate.records import load_record

    rec, params_file, truth = _user_files(tmp_path, rotor, e=1.5 * rotor.eccentricity)
    r = identify(load_record(rec), params_file, blocks=False)
    assert r.info["method"] == "linear"
    assert _holds(r.estimates["unbalance_eccentricity"], truth["e"])
    assert _holds(r.estimates["unbalance_phase"], truth["beta"])
    assert r.value("unbalance_eccentricity") == pytest.approx(truth["e"], rel=2e-3)


def test_a_parameter_files_guess_far_from_this_rotor_does_not_set_the_prior(tmp_path):
    """The 200 kg rotor's file says e_r = 0.9 mm (a guess 150x the truth): the prior is scaled to the rotor
    from the least-squares answer (at most 30 |u_LS| + 10 sigma), and the interval holds the closed form's truth."""
    from amb_validate.ident.identify import PRIOR_LS_CEILING
    from amb_validate.records import load_record

    rotor = cf.LARGE_ROTOR
    rec, params_file, truth = _user_files(tmp_path, rotor, e=6e-6, file_eccentricity=0.9e-3)
    r = identify(load_record(rec), params_file, blocks=False)
    u_true = rotor.mass * truth["e"]
    prior = r.info["settings"]["unbalance_prior_std"]
    assert 3 * u_true * 0.99 <= prior <= PRIOR_LS_CEILING * u_true * 1.01 + 10 * r.baseline.magnitude_std
    assert prior < 0.1 * 10 * rotor.mass * 0.9e-3  # not the file's 10 m e_r
    assert _holds(r.estimates["unbalance_eccentricity"], truth["e"]) and _holds(r.estimates["unbalance_phase"],
                                                                                truth["beta"])


def test_scaled_unbalance_prior_bounds():
    """The rule by itself (reference: its definition): 3|u| <= prior <= 30|u| + 10 sigma, the file's in between."""
    from types import SimpleNamespace

    from amb_validate.ident.identify import scaled_unbalance_prior

    ls = SimpleNamespace(magnitude=1.0, magnitude_std=0.01)
    assert scaled_unbalance_prior(0.5, ls) == 3.0
    assert scaled_unbalance_prior(10.0, ls) == 10.0
    assert scaled_unbalance_prior(1e3, ls) == pytest.approx(30.1)


def test_a_2x_runout_diverges_the_filter_and_the_least_squares_answer_holds_the_truth(tmp_path):
    """A 2 µm probe runout at 2X (a shaft surface pattern: no rotor model has it) on the 10 kg rotor: the
    filter's innovations carry it (NIS ~50x), so the filter diverges and says so, naming 2X; the
    least-squares 1X answer (the synchronous vectors only) holds the closed form's truth."""
    from amb_validate.ident import FilterDivergedWarning
    from amb_validate.records import load_record

    rotor = cf.MEDIUM_ROTOR
    rec, params_file, truth = _user_files(tmp_path, rotor, e=15e-6, runout_um={2: 2.0})
    with pytest.warns(FilterDivergedWarning, match=r"largest at [0-9.]+ Hz = 2X"):
        r = identify(load_record(rec), params_file, blocks=False)
    assert r.info["method"] == "least squares (1X)" and "2X" in r.info["fallback"]
    assert _holds(r.estimates["unbalance_eccentricity"], truth["e"])
    assert _holds(r.estimates["unbalance_phase"], truth["beta"])


# --- the keyphasor's rounding across speeds (issue 26, keyphasor timing finding 1) --------------------------

#: step keyphasors at a whole, rational (small q) and spread number of samples per revolution:
#: (samples per revolution, r/min, sample rate [Hz], duration [s])
ROUNDING_CONFIGS = (("128 (whole)", 12000.0, 25600.0, 0.25), ("500/3", 3600.0, 10000.0, 1.0),
                    ("400/3", 9000.0, 20000.0, 0.5), ("375/4", 6400.0, 10000.0, 0.75),
                    ("131.618 (golden)", 1.2e6 / (131 + (math.sqrt(5) - 1) / 2), 20000.0, 0.3))


@pytest.mark.slow
def test_phase_intervals_hold_the_truth_at_their_rate_whatever_the_samples_per_revolution(tmp_path):
    """Reference: the closed form (tests/closed_form_records.py) for β, and the binomial rule of the coverage
    claim (60 records, at least 53 hold: P(pass | 95 %) = 0.99).  At 500/3, 400/3 and 375/4 samples per
    revolution the step's rounding leaves a common error of up to Δt/(2q), which the interval counted as random
    (Δt/√12 per event, averaged over N): before the fix 8 of 12, 6 of 12 and 9 of 12 of these intervals held
    the truth (47 of 60 over the ensemble).  Now the rounding's mean is bounded by the
    events' own sample intervals (speed.EdgeTiming.window) and every kind holds at the nominal rate."""
    hits, per_kind = 0, {}
    for i, (name, rpm, fs, duration) in enumerate(ROUNDING_CONFIGS):
        for seed in range(12):
            ds, truth = record(6000 + 100 * i + seed, tmp_path, rpm=rpm, sample_rate=fs, duration=duration,
                               rise_samples=0.0)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                r = identify(ds, params(), blocks=False, baseline=False)
            b = r.estimates["unbalance_phase"]
            ok = abs(wrap_difference(b.value - truth["beta"])) <= b.parts["half_width"]
            hits += ok
            per_kind[name] = per_kind.get(name, 0) + ok
    assert hits >= MIN_HITS and min(per_kind.values()) >= 10, per_kind
