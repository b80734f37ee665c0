"""compare/noise.py: the measured record's noise floor and the below-noise rule (issue 14 C3).

References: closed forms — one ADC code of the bundled recording's chain (2 x 10.4 V / 2^16 / 20 000 V/m
= 15.87 nm, its calibration's numbers), the RMS of seeded white noise of known sigma, the standard
deviation sigma sqrt(2/n) of a least-squares order amplitude — and records built here with known order
content: a difference between two quantities above the floor must stay a number (the rule hides noise,
not findings)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from amb_validate.compare import compare
from amb_validate.compare.noise import NOISE_SIGMAS, converter_step, noise_floor

REPO = Path(__file__).resolve().parents[1]
FS, RPM, SIGMA = 20000.0, 12000.0, 0.2e-6


#: the bundled recordings' acquisition chain (NI-9215: +-10.4 V, 16 bit; probes 20 000 V/m)
CHAIN = json.dumps({"daq": {"adc_bits": 16, "input_range": 10.4},
                    "probes": [{"sensitivity_V_per_m": 20000.0}] * 4})


def _record(*, a1=5e-6, a2=3e-9, noise=0.0, ellipse=0.0, seed=0, duration=0.4, kind="measured", chain=False):
    """left/right x, y: a forward 1X orbit (semi-axes a1, a1 (1 - ellipse)), a 2X of a2, white noise."""
    t = np.arange(int(duration * FS)) / FS
    phi = 2 * np.pi * RPM / 60.0 * t
    x = a1 * np.cos(phi) + a2 * np.cos(2 * phi + 0.3)
    y = a1 * (1 - ellipse) * np.sin(phi) + a2 * np.sin(2 * phi + 0.3)
    disp = np.stack([np.stack([x, y], -1)] * 2, 1)
    disp = disp + noise * np.random.default_rng(seed).standard_normal(disp.shape)
    return xr.Dataset({"displacement": (("time", "plane", "axis"), disp, {"units": "m"}),
                       "rotor_angle": ("time", phi, {"units": "rad"})},
                      coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                      attrs={"sample_rate": FS, "speed_rpm": RPM, "kind": kind, "source_file": f"<{kind}>",
                             **({"calibration": CHAIN} if chain else {})})


def test_converter_step_of_the_bundled_chain():
    from amb_validate.records import load_record

    rec = load_record(REPO / "data" / "recordings" / "rig12k_blocks.tdms")
    assert converter_step(rec) == pytest.approx(2 * 10.4 / 2**16 / 20000.0, rel=1e-12)   # 15.87 nm
    assert converter_step(_record()) is None                                             # not said: unknown


def test_white_noise_rms_and_amplitude_floor_are_the_closed_forms():
    rec = _record(noise=SIGMA, a2=0.0)
    c = compare(rec, _record(kind="simulated"), settle=0.0)
    floor = c.options["noise_floor"]
    for plane in ("left", "right"):
        for axis in ("x", "y"):
            assert floor["white_noise_rms_m"][plane][axis] == pytest.approx(SIGMA, rel=0.05)
            n = floor["n_samples"]
            white = floor["white_noise_rms_m"][plane][axis]
            assert floor["amplitude_floor_m"][plane][axis] == pytest.approx(NOISE_SIGMAS * white * math.sqrt(2 / n))
    # the floor is what it claims: the 2X amplitude of pure noise (a2 = 0) lies below it in nearly every draw
    below = [compare(_record(noise=SIGMA, a2=0.0, seed=s), _record(kind="simulated"), settle=0.0)
             .options["below_noise"].get("amplitude_2x_rel", {}) for s in range(8)]
    assert sum(len(b) for b in below) >= 30                # of 32 probes (Rayleigh: 1 - e^-4.5 = 98.9 % expected)


def test_noise_level_quantities_are_below_noise_not_differences():
    """The issue's case against a noise-free simulation: 2X of 3 nm (recording) and 1 nm (model) under
    0.2 um of probe noise and a 15.9 nm converter step, a circular orbit; before, these read tens of %,
    -99.9 %, a tilt error and ~20 dB."""
    c = compare(_record(noise=SIGMA, chain=True), _record(a2=1e-9, kind="simulated"), settle=0.0)
    below, d = c.options["below_noise"], c.differences
    assert c.options["noise_floor"]["amplitude_floor_m"]["left"]["x"] == pytest.approx(2 * 10.4 / 2**16 / 20000.0)
    assert set(below["amplitude_2x_rel"]) == {"left.x", "left.y", "right.x", "right.y"}
    assert all(v is None for axes in d["amplitude_2x_rel"].values() for v in axes.values())
    assert all(v is None for axes in d["broadband_rms_rel"].values() for v in axes.values())
    assert set(below["tilt_error_rad"]) == {"left", "right"} and set(below["round_orbits"]["measured"]) == {"left", "right"}
    assert max(v for axes in d["lsd_db"].values() for v in axes.values()) < 3.0
    assert all(math.isfinite(v) for axes in d["amplitude_1x_rel"].values() for v in axes.values())
    text = c.table()
    assert "below noise (floor" in text and "undefined (round orbit)" in text and "noise floor of the measured" in text
    assert json.loads(c.to_json())["differences"]["amplitude_2x_rel"]["left"]["x"] is None


def test_differences_above_the_floor_stay_numbers():
    """The mutant "everything is below noise" fails here: a 0.5 um 2X and an elliptic orbit are findings."""
    meas = _record(a2=0.5e-6, ellipse=0.3, noise=SIGMA)
    sim = _record(a2=0.4e-6, ellipse=0.3, kind="simulated")
    c = compare(meas, sim, settle=0.0)
    assert "amplitude_2x_rel" not in c.options["below_noise"] and "tilt_error_rad" not in c.options["below_noise"]
    assert c.differences["amplitude_2x_rel"]["left"]["x"] == pytest.approx(-0.2, abs=0.02)
    assert math.isfinite(c.differences["tilt_error_rad"]["left"])


def test_converter_step_is_the_finest_probes():
    """Probes of 20 000 and 8 000 V/m on one ±10.4 V, 16-bit converter: one code is 15.87 nm on the finer
    probe and 39.7 nm on the coarser; the floor takes the finer (the smallest step a probe of the record
    resolves), 2 × 10.4 / 2^16 / 20 000 by hand."""
    chain = json.dumps({"daq": {"adc_bits": 16, "input_range": 10.4},
                        "probes": [{"sensitivity_V_per_m": 8000.0}, {"sensitivity_V_per_m": 20000.0},
                                   {"sensitivity_V_per_m": 8000.0}, {"sensitivity_V_per_m": 8000.0}]})
    assert converter_step(_record().assign_attrs(calibration=chain)) == pytest.approx(2 * 10.4 / 2**16 / 20000.0,
                                                                                       rel=1e-12)


def test_phase_is_below_noise_when_the_simulated_1x_is():
    """The measured 1X is 5 µm, the simulated one 1 nm, below the measured floor (3 σ √(2/n) = 9.5 nm for
    0.2 µm of noise over 8 000 samples): the simulated phase is that of noise, so the phase error is no
    finding (below noise, with the reason), while the amplitude error (−100 %) is one."""
    c = compare(_record(noise=SIGMA), _record(a1=1e-9, kind="simulated"), settle=0.0)
    floor = c.options["noise_floor"]["amplitude_floor_m"]["left"]["x"]
    assert 1e-9 < floor == pytest.approx(NOISE_SIGMAS * SIGMA * math.sqrt(2 / 8000), rel=0.05)
    below = c.options["below_noise"]
    assert set(below["phase_1x_error_rad"]) == {"left.x", "left.y", "right.x", "right.y"}
    assert all(v is None for axes in c.differences["phase_1x_error_rad"].values() for v in axes.values())
    assert "amplitude_1x_rel" not in below
    assert c.differences["amplitude_1x_rel"]["left"]["x"] == pytest.approx(-1.0, abs=1e-3)


def test_a_nearly_round_orbit_has_no_tilt_even_above_the_floor():
    """Semi-axes 5 µm and 4.95 µm: a − b = 50 nm is five times the floor, but the ellipticity 1 − b/a = 1 %
    is below TILT_MIN_ELLIPTICITY (5 %): the major axis is not defined well enough for a tilt (either
    condition makes an orbit round).  An orbit of ellipticity 30 % keeps its tilt."""
    from amb_validate.compare.differences import TILT_MIN_ELLIPTICITY

    assert TILT_MIN_ELLIPTICITY == 0.05
    c = compare(_record(noise=SIGMA, ellipse=0.01), _record(ellipse=0.3, kind="simulated"), settle=0.0)
    below = c.options["below_noise"]
    assert set(below["round_orbits"]["measured"]) == {"left", "right"} and below["round_orbits"]["simulated"] == []
    assert c.differences["tilt_error_rad"] == {"left": None, "right": None}
    c = compare(_record(noise=SIGMA, ellipse=0.3), _record(ellipse=0.3, kind="simulated"), settle=0.0)
    assert c.options["below_noise"]["round_orbits"] == {"measured": [], "simulated": []}


def test_a_flat_orbit_has_its_semi_minor_axis_below_noise():
    """Semi-axes 5 µm and 2 nm (a line): the semi-minor axis is below the 9.5 nm floor, the semi-major is not;
    only the semi-minor difference is below noise."""
    c = compare(_record(noise=SIGMA, ellipse=1 - 2e-9 / 5e-6), _record(ellipse=0.5, kind="simulated"), settle=0.0)
    below = c.options["below_noise"]
    assert set(below["semi_minor_rel"]) == {"left", "right"}
    assert "semi_major_rel" not in below
    assert math.isfinite(c.differences["semi_major_rel"]["left"])


def test_white_noise_reads_its_own_floor_over_the_non_synchronous_bins():
    """broadband_rms leaves every order line ± 4 bins out: white noise of σ reads σ √(kept bins / all bins)
    there, ~0.78 σ for these records, not σ.  The rule compares it with the flat floor over the same bins
    (white_noise_broadband_rms_m = √(median PSD × df × kept bins)), which white noise meets to a few % in
    every probe of 8 seeded records (the median PSD is a little below the mean: ratios 1.01-1.04), well
    inside WHITE_MARGIN.  Fails when the margin is dropped (every ratio is above 1)."""
    from amb_validate.compare.noise import WHITE_MARGIN

    for seed in range(8):
        c = compare(_record(noise=SIGMA, seed=seed, a2=0.0), _record(kind="simulated"), settle=0.0)
        meas = json.loads(c.to_json())["metrics"]["measured"]["broadband_rms_m"]
        floor = c.options["noise_floor"]
        assert set(c.options["below_noise"]["broadband_rms_rel"]) == {"left.x", "left.y", "right.x", "right.y"}
        for plane in ("left", "right"):
            for axis in ("x", "y"):
                ratio = meas[plane][axis] / floor["white_noise_broadband_rms_m"][plane][axis]
                assert 0.95 < ratio < 1.1 < WHITE_MARGIN
                full = floor["white_noise_rms_m"][plane][axis]
                assert floor["white_noise_broadband_rms_m"][plane][axis] < 0.85 * full


def test_a_non_synchronous_tone_as_large_as_the_noise_is_a_finding():
    """A sub-synchronous whirl at 0.43X with the RMS of the noise over the non-synchronous bins doubles their
    power (√2 × the floor, above 1.25 ×): a finding, not noise.  Against the full-band white RMS (0.78 of
    it here) it passed as noise."""
    rec = _record(noise=SIGMA, seed=1, a2=0.0)
    c0 = compare(rec, _record(kind="simulated"), settle=0.0)
    wbb = c0.options["noise_floor"]["white_noise_broadband_rms_m"]["left"]["x"]
    t = rec["time"].values
    rec["displacement"].values[:] += (math.sqrt(2) * wbb * np.sin(2 * np.pi * 0.43 * RPM / 60 * t))[:, None, None]
    c = compare(rec, _record(kind="simulated"), settle=0.0)
    assert "broadband_rms_rel" not in c.options["below_noise"]
    assert c.differences["broadband_rms_rel"]["left"]["x"] == pytest.approx(-1.0, abs=1e-6)
