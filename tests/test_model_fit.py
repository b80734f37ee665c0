"""Model calibration (amb_validate.model_fit): the forward model, the 1X tracking with its uncertainty, the
fit with its intervals and identifiability verdict, the calibrated parameter file.

References: the closed-form recordings of tests/closed_form_runup.py (the rigid rotor's 1X written by
hand from eqs. 1-4, any gains, a delay and an amplifier: not the project's emulator), whose truths the
intervals must hold; frequency_response.unbalance_response (a second implementation of the 1X); synthetic
signals with a known phasor and white noise (closed form of the per-revolution fit and its variance
2σ²/N); the exact speed of a linear ramp; a simulated injection recording whose gains are known.
"""

import json
import math

import numpy as np
import pytest
import xarray as xr

from closed_form_runup import Loop, raw_record, write_record

from amb_validate.errors import InputError, ParameterError
from amb_validate.model import frequency_response as fr
from amb_validate.model.params import DEFAULT_PARAMS_FILE, load_params
from amb_validate.model_fit import calibrate, calibrate_files, load_observation
from amb_validate.model_fit.data import per_revolution_1x
from amb_validate.model_fit.forward import unbalance_response

TRUE = {"kp": 2.0, "kd": 1.0e-3}
E_R, BETA = 9e-6, 1.0


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """A retuned rotor's run-up 2000 -> 20 000 r/min (2000 r/min/s), a steady 15 000 r/min recording, and a
    run-up far above the integrator's corner; 10 kHz, 0.2 um probe noise, seeded."""
    folder = tmp_path_factory.mktemp("closed_form")
    p = load_params()
    loop = Loop.from_params(p, **TRUE)
    out = {}
    for name, kw in (("runup", dict(rpm0=2000, rpm1=20000, duration=9.0, seed=11)),
                     ("steady", dict(rpm0=15000, duration=2.0, seed=21)),
                     ("high", dict(rpm0=12000, rpm1=20000, duration=4.0, seed=5))):
        ds = raw_record(loop, sample_rate=10000, e_r=E_R, beta=BETA, noise=0.2e-6, **kw)
        out[name] = write_record(folder, name, ds)
    return out


def test_forward_1x_is_the_hand_written_closed_form_and_frequency_response():
    """The calibration's 1X equals the closed form of tests/closed_form_runup.py (cylindrical mode, by hand)
    and model.frequency_response (PID and eq. 5 laws) to rounding."""
    w = np.array([300.0, 1000.0, 1500.0, 2000.0])
    for law in ("pid", "stiffness_damping"):
        p = load_params(options={"amb_force_law": law}).replace(amb__kp=2.0, amb__kd=1e-3)
        u = p.rotor.mass * p.rotor.unbalance_eccentricity * np.exp(1j * p.rotor.unbalance_phase)
        x = unbalance_response(p, w, u, blocks=False)
        np.testing.assert_allclose(x, fr.unbalance_response(p, w), rtol=1e-12)
        hand = p.rotor.unbalance_eccentricity * Loop.from_params(p).response(w)
        np.testing.assert_allclose(x[:, 0], hand, rtol=1e-12)
        np.testing.assert_allclose(x[:, 1], -1j * hand, rtol=1e-12)  # y lags x by a quarter turn


def _synthetic(phasor_of_turn, noise, n_turns=40, per_turn=64, seed=0):
    rng = np.random.default_rng(seed)
    phi = np.arange(n_turns * per_turn) * 2 * np.pi / per_turn
    t = phi / (2 * np.pi * 100.0)
    x = np.real(phasor_of_turn(phi) * np.exp(1j * phi)) + rng.normal(0, noise, phi.size)
    disp = np.repeat(x[:, None, None], 2, axis=1).repeat(2, axis=2)
    return xr.Dataset({"displacement": (("time", "plane", "axis"), disp, {"units": "m"}),
                       "rotor_angle": ("time", phi)},
                      coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                      attrs={"sample_rate": 6400.0, "source_file": "synthetic"})


def test_per_revolution_1x_recovers_a_ramping_phasor_at_mid_turn_and_its_noise():
    """A 1X whose amplitude grows linearly through each turn (5 % per turn): the fit gives the mid-turn value
    to the half sample a discrete turn has (0.05/64 relative; without the leak's removal 0.05/4π = 0.4 %);
    with white noise σ its scatter is σ·sqrt(2/N) per component, as the stated σ."""
    x0 = 2e-6 * np.exp(-0.7j)

    def grow(phi):  # amplitude +5 % per turn, linearly in the angle
        return x0 * (1 + 0.05 * phi / (2 * np.pi))

    track = per_revolution_1x(_synthetic(grow, 0.0))
    mid = x0 * (1 + 0.05 * (np.arange(track["vector"].shape[0]) + 0.5))
    np.testing.assert_allclose(track["vector"][:, 0][1:-1], mid[1:-1], rtol=1.2e-3)
    noisy = per_revolution_1x(_synthetic(lambda phi: x0 + 0 * phi, 1e-7, n_turns=400, seed=3))
    scatter = np.std(noisy["vector"][:, 0].real)
    assert scatter == pytest.approx(1e-7 * math.sqrt(2 / 64), rel=0.1)
    assert np.median(noisy["sigma"][:, 0]) == pytest.approx(1e-7 * math.sqrt(2 / 64), rel=0.1)


def test_the_bode_points_are_at_the_closed_form_speeds(recordings):
    """Reference: the closed-form ramp ω(t) = ω0 + α t of the run-up (tests/closed_form_runup.py).  A
    revolution's own period carries both of its events' rounding (at 18 000 r/min and 10 kHz the
    per-revolution speeds jump between levels 3 % apart, and the model's 1X would be compared at the wrong
    speed); the tracking's angle, smoothed through the events, gives every revolution's speed to 1e-5, the
    last one's too (a local quadratic of the events, calibrate's own before, was 0.4 % off there)."""
    from closed_form_runup import speed_ramp

    from amb_validate.records import load_record

    track = per_revolution_1x(load_record(recordings["runup"]))
    omega, _phi = speed_ramp(track["time"], 2000.0, 20000.0, 9.0)
    np.testing.assert_allclose(track["omega"], omega, rtol=1e-5)


def test_calibrate_the_retuned_gains_from_a_run_up(recordings, tmp_path):
    """Issue 23's done-when: kp, kd of the retuned rotor from its run-up, intervals holding the truth with
    half-widths <= 5 % (kp) and <= 10 % (kd); the unbalance nuisance holds its truth too."""
    cal = calibrate_files([recordings["runup"]], fit="kp,kd", blocks=False)
    est = cal.estimates
    for name, tol in (("kp", 0.05), ("kd", 0.10)):
        lo, hi = est[name]["interval_95"]
        assert lo <= TRUE[name] <= hi, (name, est[name])
        assert (hi - lo) / 2 <= tol * est[name]["value"]
        assert est[name]["unit"] == {"kp": "1", "kd": "s"}[name]
    nu = cal.nuisance
    lo, hi = nu["unbalance_eccentricity"]["interval_95"]
    assert lo <= E_R <= hi
    lo, hi = nu["unbalance_phase"]["interval_95"]
    assert lo <= BETA <= hi
    assert cal.outcome.chi2_after < 0.1 * cal.outcome.chi2_before
    doc = json.loads(cal.to_json())
    assert set(doc["estimates"]) == {"kp", "kd"} and doc["recordings"][0]["sha256"]
    assert "kp" in repr(cal) and "<pre>" in cal._repr_html_()


@pytest.mark.slow
def test_calibrated_file_makes_identify_hold_the_true_eccentricity(recordings, tmp_path):
    """The calibrated params.toml: the fitted values in the file's units, everything else unchanged, the
    bundled paper.toml untouched; identify on a steady recording (not used for the fit) holds e_r = 9 um
    within its interval widened by the calibration's own uncertainty at that speed
    (Calibration.unbalance_uncertainty: identify's interval alone is conditional on the model), where the
    paper's gains miss by 17 % (issue 23)."""
    from amb_validate.ident import identify
    from amb_validate.records import load_record

    bundled = DEFAULT_PARAMS_FILE.read_bytes()
    cal = calibrate_files([recordings["runup"]], fit="kp,kd", blocks=False)
    written = cal.save(tmp_path / "cal", protected={recordings["runup"]})
    assert sorted(p.name for p in written.values()) == sorted(
        ["calibration.json", "calibration.txt", "calibration.nc", "calibration.png", "params.toml", "report.html"])
    assert DEFAULT_PARAMS_FILE.read_bytes() == bundled
    text = written["params"].read_text()
    assert str(recordings["runup"]) in text and cal.observations[0].sha256 in text
    p_cal = load_params(written["params"])
    assert p_cal.amb.kp == cal.estimates["kp"]["value"] and p_cal.amb.kd == pytest.approx(cal.estimates["kd"]["value"], rel=1e-14)
    base = load_params()
    assert p_cal.rotor == base.rotor and p_cal.amb.ki == base.amb.ki and p_cal.options == base.options
    record = load_record(recordings["steady"])
    e = identify(record, p_cal, blocks=False).estimates["unbalance_eccentricity"]
    rel = cal.unbalance_uncertainty(15000.0)["eccentricity_relative_std"]
    assert 0 < rel < 1e-3  # the gains' intervals make e_r uncertain by a few 1e-4 at 15 000 r/min
    half = 1.959964 * math.hypot(e.std, rel * e.value)
    assert abs(e.value - E_R) <= half, (e.value, e.std, rel)
    paper = identify(record, base, blocks=False).value("unbalance_eccentricity")
    assert paper > 1.1 * E_R


def test_intervals_widen_when_the_stated_uncertainties_are_too_small(recordings):
    """Least squares' weights: the same data with every stated uncertainty a third of the truth give a
    reduced χ² 9 times larger, and the covariance scaled by it is the correctly weighted one's (times the
    latter's own reduced χ², here below 1) — an interval does not shrink because the noise was understated."""
    import dataclasses

    obs = load_observation(recordings["runup"])
    right = calibrate([obs], load_params(), "kp,kd", blocks=False).outcome
    under = dataclasses.replace(obs, sigma=obs.sigma / 3.0, phase_var=obs.phase_var / 9.0)
    wrong = calibrate([under], load_params(), "kp,kd", blocks=False).outcome
    assert wrong.chi2_reduced == pytest.approx(9.0 * right.chi2_reduced, rel=1e-3)
    factor = math.sqrt(min(1.0, right.chi2_reduced))
    for name in ("kp", "kd"):
        assert wrong.std[name] == pytest.approx(right.std[name] * factor, rel=0.02)


def test_a_parameter_the_recordings_cannot_inform_is_refused_with_one_line(recordings):
    """ki from a run-up 12 000-20 000 r/min (280x the integrator's corner): a doubling of ki moves the 1X by
    under 1 %; J from the 1X of a static unbalance on a symmetric rotor: no effect at all."""
    with pytest.raises(ParameterError, match=r"--fit ki: these recordings cannot inform it .*integrator acts below"):
        calibrate_files([recordings["high"]], fit="ki", blocks=False)
    with pytest.raises(ParameterError, match="--fit transverse_moment: .* without tilt"):
        calibrate_files([recordings["runup"]], fit="transverse_moment", blocks=False)
    with pytest.raises(ParameterError, match="--fit kq: not a parameter"):
        calibrate_files([recordings["runup"]], fit="kp,kq", blocks=False)
    with pytest.raises(ParameterError, match="contact_stiffness: not fitted by calibrate"):
        calibrate_files([recordings["runup"]], fit="contact_stiffness")


def test_redundant_gain_has_no_number_and_the_others_are_fitted(recordings):
    """kp, ki, kd and amplifier_gain: G_A multiplies the whole PID, so with the three gains free it is not
    determined — reported without a value, held at the file's, the gains fitted (their truths held)."""
    cal = calibrate_files([recordings["runup"]], fit="kp,ki,kd,amplifier_gain", blocks=False)
    est = cal.estimates
    assert est["amplifier_gain"]["value"] is None and est["amplifier_gain"]["interval_95"] is None
    assert not est["amplifier_gain"]["identifiable"] and "not determined" in est["amplifier_gain"]["note"]
    for name in ("kp", "kd"):
        lo, hi = est[name]["interval_95"]
        assert lo <= TRUE[name] <= hi
    lo, hi = est["ki"]["interval_95"]
    assert lo <= 10.0 <= hi
    assert cal.params_after.amb.amplifier_gain == load_params().amb.amplifier_gain


@pytest.mark.slow
def test_delay_and_amplifier_bandwidth_from_a_run_up(tmp_path):
    """A rig with a 60 us loop delay and a 1.5 kHz amplifier (closed form): both fitted with the gains,
    from the ideal model's start (delay 0, ideal amplifier); intervals hold the truths."""
    p = load_params()
    loop = Loop.from_params(p, kp=2.0, kd=1.0e-3, delay=6e-5, amplifier_bandwidth=1500.0)
    ds = raw_record(loop, rpm0=2000, rpm1=24000, duration=11.0, sample_rate=10000, e_r=E_R, beta=BETA,
                    noise=0.2e-6, seed=31)
    path = write_record(tmp_path, "digital", ds)
    cal = calibrate_files([path], fit="kp,kd,controller_delay,amplifier_bandwidth", blocks=False)
    est = cal.estimates
    for name, truth in (("kp", 2.0), ("kd", 1e-3), ("controller_delay", 6e-5), ("amplifier_bandwidth", 1500.0)):
        assert est[name]["identifiable"], (name, est[name])
        lo, hi = est[name]["interval_95"]
        assert lo <= truth <= (math.inf if hi is None else hi), (name, est[name])
    assert est["amplifier_bandwidth"]["unit"] == "Hz"
    q = load_params(cal.save(tmp_path / "out")["params"])
    assert q.options.controller_delay == pytest.approx(est["controller_delay"]["value"], rel=1e-12)
    assert q.options.amplifier_bandwidth == pytest.approx(est["amplifier_bandwidth"]["value"], rel=1e-12)


def test_recording_without_keyphasor_is_refused_for_a_1x_fit(tmp_path):
    rng = np.random.default_rng(2)
    t = np.arange(4000) / 4000.0
    disp = 1e-6 * np.sin(2 * np.pi * 200 * t)[:, None, None] + rng.normal(0, 1e-8, (t.size, 2, 2))
    ds = xr.Dataset({"displacement": (("time", "plane", "axis"), disp, {"units": "m"})},
                    coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                    attrs={"sample_rate": 4000.0, "speed_rpm": 12000.0, "kind": "measured"})
    path = tmp_path / "nokey.nc"
    ds.to_netcdf(path)
    with pytest.raises(InputError, match="nokey.nc: a 1X \\(Bode\\) fit needs the shaft angle of a keyphasor"):
        calibrate_files([path], fit="kp")


@pytest.mark.slow
def test_gains_and_delay_from_a_simulated_sensitivity(tmp_path):
    """An injection recording of a sampled 20 kHz controller with a 50 us delay and kd 1.2e-3 (the project's
    simulator, noise-free): calibrate from the ideal model (delay 0, kd 1.4e-3) recovers kd and the delay."""
    from amb_validate.model.injection import Injection
    from amb_validate.sim.simulate import simulate

    truth = load_params(options={"amb_force_law": "pid", "controller_sample_rate": 20000.0,
                                 "controller_delay": 5e-5}).replace(amb__kd=1.2e-3)
    period, settle = 0.05, 1.0
    inj = Injection.multisine(2e-6, 20, 4000, period, exclude_hz=[200.0 * k for k in range(1, 11)])
    run = simulate(truth, rpm=12000, t_end=settle + 5 * period, sample_rate=20000.0, blocks=False,
                   injection=inj.shifted(settle)).to_dataset()
    path = tmp_path / "inject.nc"
    run.to_netcdf(path)
    start = load_params(options={"amb_force_law": "pid", "controller_sample_rate": 20000.0})
    obs = load_observation(path)
    assert obs.kind == "sensitivity"
    cal = calibrate([obs], start, "kd,controller_delay", blocks=False)
    est = cal.estimates
    assert est["kd"]["value"] == pytest.approx(1.2e-3, rel=0.01)
    assert est["controller_delay"]["value"] == pytest.approx(5e-5, rel=0.02)
    for name, truth_value in (("kd", 1.2e-3), ("controller_delay", 5e-5)):
        lo, hi = est[name]["interval_95"]
        assert lo <= truth_value <= hi, (name, est[name])


def test_calibrated_file_keeps_the_input_text_and_writes_options(tmp_path):
    """The edit changes the fitted values only (in the file's units: kd in s, J in kg*mm^2) and adds an
    option line; the file reads back with the values."""
    from amb_validate.model_fit.params_file import calibrated_text

    src = DEFAULT_PARAMS_FILE.read_text()
    out = calibrated_text(src, {"kd": 1.1e-3, "transverse_moment": 0.0165, "controller_delay": 4e-5},
                          ["header line"])
    assert out.startswith("# header line\n")
    assert "kd = { value = 0.0011, unit = \"s\"" in out
    assert "transverse_moment = { value = 16500.0, unit = \"kg*mm^2\"" in out
    assert "controller_delay = 4e-05" in out
    path = tmp_path / "p.toml"
    path.write_text(out)
    q = load_params(path)
    assert q.amb.kd == 1.1e-3 and q.rotor.transverse_moment == pytest.approx(0.0165, rel=1e-15)
    assert q.options.controller_delay == 4e-5
    untouched = [line for line in src.splitlines() if line.startswith(("kp =", "pole_area =", "amb_force_law ="))]
    assert all(line in out for line in untouched)


def test_a_bandwidth_is_reported_with_the_delta_method_std_of_its_time_constant():
    """A bandwidth is fitted as τ = 1/(2π f): its reported std is |df/dτ| σ_τ = σ_τ/(2π τ²) (first-order
    propagation, the derivative by hand) and its 95 % interval the image of τ ± 1.96 σ_τ, end to end."""
    from types import SimpleNamespace

    from amb_validate.model_fit.result import Calibration

    tau, s = 1.0 / (2 * math.pi * 1500.0), 2e-6
    outcome = SimpleNamespace(start={"amplifier_bandwidth": 0.0}, identifiable={"amplifier_bandwidth": True},
                              value={"amplifier_bandwidth": tau}, std={"amplifier_bandwidth": s}, notes={})
    p = load_params()
    cal = Calibration(observations=[], names=["amplifier_bandwidth"], blocks=False, params_before=p, params_after=p,
                      outcome=outcome, before=[], after=[], unbalance_before=0j)
    e = cal.estimates["amplifier_bandwidth"]
    assert e["value"] == pytest.approx(1500.0, rel=1e-12) and e["unit"] == "Hz"
    assert e["std"] == pytest.approx(s / (2 * math.pi * tau**2), rel=1e-12)
    from scipy.stats import norm

    z = norm.ppf(0.975)
    ends = [1 / (2 * math.pi * (tau + z * s)), 1 / (2 * math.pi * (tau - z * s))]
    assert e["interval_95"] == pytest.approx(ends, rel=1e-12)


def test_the_fitted_rotor_mass_divides_the_fitted_unbalance(tmp_path):
    """A rotor 10 % heavier than the file's (closed form, 0.05 um noise): calibrate fits its mass, and the unbalance
    nuisance u = m e_r gives back the true e_r = |u|/m with the *fitted* mass (with the file's it would read
    10 % high); the model's 1X after the fit is the closed form's (tests/closed_form_runup.py) to 1e-3."""
    import dataclasses

    p = load_params()
    loop = dataclasses.replace(Loop.from_params(p), mass=1.1 * p.rotor.mass)  # the file's gains
    ds = raw_record(loop, rpm0=4000, rpm1=20000, duration=4.0, sample_rate=10000, e_r=E_R, beta=BETA, noise=0.05e-6,
                    seed=1)
    cal = calibrate_files([write_record(tmp_path, "heavy", ds)], fit="rotor_mass", blocks=False)
    assert cal.estimates["rotor_mass"]["value"] == pytest.approx(1.1 * p.rotor.mass, rel=1e-3)
    assert cal.nuisance["unbalance_eccentricity"]["value"] == pytest.approx(E_R, rel=1e-3)
    obs = cal.observations[0]
    hand = E_R * loop.response(obs.omega) * np.exp(1j * BETA)
    v = obs.valid[:, 0]
    rel = np.abs(cal.after[0][:, 0] - hand)[v] / np.abs(hand)[v]
    assert np.median(rel) < 1e-3, np.median(rel)


def test_a_steady_1x_carries_the_keyphasors_rounding_bound_as_a_uniform_phase_error(tmp_path):
    """Reference: a steady closed-form recording, 15 000 r/min at 10 kHz: 40 samples per revolution, a whole
    number, its marks 0.3 rad off the sample instants (phi0; at 0 every edge would fall on a sample and be
    rounded either way by floating point), so every step event is rounded alike and the mean 1X's phase error
    is one uniform draw within ±½ sample (by hand: the bound ½ Δt, the variance ω² (½ Δt)²/3 [rad²]); its
    scatter between revolutions cannot show it (it is the same every revolution)."""
    loop = Loop.from_params(load_params(), **TRUE)
    ds = raw_record(loop, sample_rate=10000, e_r=E_R, beta=BETA, noise=0.2e-6, rpm0=15000, duration=1.0,
                    seed=22, phi0=0.3)
    obs = load_observation(write_record(tmp_path, "steady", ds))
    assert obs.kind == "steady"
    omega = 15000.0 * math.pi / 30.0
    assert obs.settings["keyphasor_systematic_bound_s"] == pytest.approx(0.5e-4, rel=1e-3)
    assert obs.phase_var[0] == pytest.approx(omega**2 * 0.5e-4**2 / 3.0, rel=2e-3)
