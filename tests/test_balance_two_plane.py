"""Two-plane balancing of synth recordings with a couple unbalance, the correction simulated back (issue 25's
done-when: >= 95 % of the 1X removed in both planes).

References: the hand arithmetic of the two-plane form of (S, C) — the paper's 17.12 g mm static unbalance at 0°
plus the couple of 1 g at 30 mm in the planes ∓100 mm at 90°/270° (C = 6000 g mm² at 270°) — gives the correction
−U_1 = 1.0399 g at 254.07° in z = −100 mm and −U_2 = 1.0399 g at 105.93° in z = +100 mm (U_1 = (z_2 S − C)/(z_2 −
z_1), U_2 = (C − z_1 S)/(z_2 − z_1)); and the simulator itself, run again with the correction added, for the
removal.  The rig emulator's recordings (pid_nonlinear, pinned blocks, probe noise and the NI-9215 board) are
made by the project, but the measured route uses no model: it sees only their 1X vectors.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from amb_validate import emulator, export
from amb_validate.balance import Weight, balance_files, one_x
from amb_validate.balance.weights import with_weights
from amb_validate.ident import InconsistentFilterWarning
from amb_validate.model.params import load_params
from amb_validate.records import load_record

REF_WEIGHTS = ("1:30:90:-100", "1:30:270:100")
TRIALS = ("0.5:30:0:-100", "0.5:30:0:100")
HAND = ((-0.1, 1.0399e-3, 254.07), (0.1, 1.0399e-3, 105.93))


def _synth(path, seed, extra=()):
    params = with_weights(load_params(), [Weight.parse(w) for w in (*REF_WEIGHTS, *extra)])
    raw = emulator.emulate(params, rpm=9000.0, t_end=0.1, sample_rate=20000.0, seed=seed, settle=0.5,
                      chain=emulator.SensorChain(probe_noise=0.2e-6))
    export.write_recording(raw, path)
    return path


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    d = tmp_path_factory.mktemp("two_plane")
    ref = _synth(d / "ref.tdms", 1)
    trials = [(_synth(d / f"t{k + 1}.tdms", 2 + k, [w]), w) for k, w in enumerate(TRIALS)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InconsistentFilterWarning)
        result = balance_files(ref, trials, model=True)
    return d, ref, result


def test_both_routes_give_the_hand_two_plane_correction(job):
    """Measured: influence 1.036/1.038 g at 253.9°/106.2°, model 1.040/1.040 g at 254.0°/105.9°."""
    _, _, r = job
    for route in ("influence", "model"):
        rows = r.routes[route]
        assert [row["plane"] for row in rows] == [-0.1, 0.1]
        for row, (z, mass, angle) in zip(rows, HAND):
            assert row["mass_kg"] == pytest.approx(mass, rel=0.02), route
            assert row["angle_deg"] == pytest.approx(angle, abs=2.0), route
    assert r.model.couple_estimated
    assert abs(r.model.unbalance.couple) == pytest.approx(6e-6, rel=0.01)
    assert r.comparison["relative_difference"] < 0.03  # the model's influence coefficients against the measured


@pytest.mark.parametrize("route", ["influence", "model"])
def test_the_correction_simulated_back_removes_95_percent_in_both_planes(job, route):
    """Done-when: the rig run again with the correction masses added (the route's own, as G:MM:DEG:PLANE); the 1X of
    every probe in both planes falls by at least 95 % (measured: 99.4-99.6 % for the influence route)."""
    d, ref, r = job
    added = [f"{1e3 * row['mass_kg']!r}:{1e3 * row['radius_m']!r}:{row['angle_deg']!r}:{1e3 * row['plane']!r}"
             for row in r.routes[route]]
    after = _synth(d / f"after_{route}.tdms", 11, added)
    before = one_x(load_record(ref))
    now = one_x(load_record(after))
    removed = 1.0 - np.abs(now.flat) / np.abs(before.flat)
    assert np.all(removed >= 0.95), dict(zip(before.channels, removed))
    # and the prediction said so
    assert np.all(r.residual_fraction(route) < 0.05)


def test_one_plane_cannot_remove_a_couple_and_says_so(job):
    """The model route with one plane at the centre of mass removes the static part only: the note names the
    couple left, and ISO 21940-11's 'after' bound keeps it."""
    from amb_validate.balance import balance

    d, ref, _ = job
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InconsistentFilterWarning)
        r = balance(load_record(ref), model=True, planes=[0.0], correction_radius=0.03)
    (row,) = r.corrections  # −S exactly: the plane at the centre of mass does not see the couple (symmetric
    # rotor and probes, every probe weighted alike); measured 0.5714 g at 179.92° against 0.5707 g at 180°
    assert row["mass_kg"] == pytest.approx(17.12e-6 / 0.03, rel=0.005)
    assert row["angle_deg"] == pytest.approx(180.0, abs=0.5)
    assert abs(r.model.remaining.static) < 0.01 * abs(r.model.unbalance.static)
    assert any("cannot remove" in n and "couple" in n for n in r.notes)
    assert r.iso21940["after"]["e_omega_mm_s"] > 0.5 * r.iso21940["before"]["e_omega_mm_s"]


def test_a_run_up_gives_the_correction_at_three_speeds_at_once(tmp_path):
    """One or more speeds: synth run-ups 5000 -> 13000 r/min (reference, and with 0.5 g at 30 mm, 90°), the 1X taken
    at 6000, 9000 and 12000 r/min from each, the least squares over 4 probes x 3 speeds: the correction of the
    paper's 17.12 g mm at 0° is 0.5707 g at 30 mm, 180° (hand); measured 0.5706 g at 180.07°.  The keyphasor's
    timing is judged per window (over the whole run-up its events are no quadratic in their count)."""
    from amb_validate.model.speed_profile import SpeedProfile

    def runup(path, seed, extra=()):
        params = with_weights(load_params(), [Weight.parse(w) for w in extra])
        raw = emulator.emulate(params, t_end=4.0, sample_rate=20000.0, seed=seed, settle=0.5, blocks=False,
                          speed_profile=SpeedProfile.ramp(5000.0, 13000.0, 0.0, 4.0))
        export.write_recording(raw, path)
        return path

    ref = runup(tmp_path / "up.tdms", 1)
    trial = runup(tmp_path / "up_t.tdms", 2, ["0.5:30:90"])
    r = balance_files(ref, [(trial, "0.5:30:90")], speeds_rpm=[6000.0, 9000.0, 12000.0])
    (row,) = r.corrections
    assert row["mass_kg"] == pytest.approx(0.5707e-3, rel=0.01) and row["angle_deg"] == pytest.approx(180.0, abs=1.0)
    assert r.reference.phasors.shape == (3, 4)
    np.testing.assert_allclose(r.reference.speeds_rpm, [6000.0, 9000.0, 12000.0], rtol=0.005)
    assert r.influence.trial_effect[0] > 50 and not r.warnings
