"""The noise floor of the measured record and the below-noise rule of a comparison (issue 14 C3).

The floor itself is a property of a measured record, computed in :mod:`amb_validate.metrics.noise` (re-exported
here) so that the validation budget (:mod:`amb_validate.vv`) uses the same floor without importing compare.

A difference between two numbers that are both noise is no finding: against a noise-free simulation a
2X amplitude of 0.002–0.009 µm (below the 15.9 nm converter step) gave "−76.9 %", the non-synchronous
RMS "−99.9 %" and the log-spectral distance 22.7 dB.  So every comparison measures the floor of its
measured record, per probe, and reports what lies below it as **below noise** (with the floor), not
as a difference:

* **converter step** ``q`` [m]: one code of the acquisition's ADC in displacement, ``2 input_range /
  2^bits / sensitivity`` (the record's ``calibration`` attr: ``daq.input_range`` [V], ``daq.adc_bits``,
  each probe's ``sensitivity_V_per_m``; the finest probe), None when the record does not say;
* **amplitude floor** ``max(3 σ_A, q)`` [m] of an order amplitude: ``σ_A = σ_r √(2/n)`` is the standard
  deviation of a least-squares order amplitude fitted over ``n`` samples with a white residual of RMS
  ``σ_r`` (each quadrature's estimate has variance ``2σ_r²/n``; pure noise exceeds 3 σ_A in
  e^{−4.5} ≈ 1 % of records), ``σ_r`` the white-noise RMS below; below one converter step an amplitude is a property of the quantiser
  (its code steps and their differential nonlinearity), not of the shaft;
* **white-noise RMS** [m]: ``√(median PSD × band)`` over the PSD's band (DC left out): the level of a
  flat floor, which the few order lines do not move.  The measured non-synchronous RMS
  (:func:`amb_validate.metrics.spectra.broadband_rms`: every order line ± 4 bins left out, some 40 % of the
  bins at 16 bins per order) counts as noise when it is within :data:`WHITE_MARGIN` of what that flat
  floor gives over the *same* bins (``white_broadband``; nothing but a flat floor).  Against the full-band
  RMS instead, white noise itself read 0.80 of it on the bundled recordings, and a non-synchronous
  component as large as the noise passed as noise.  The log-spectral distance compares the two PSDs
  only above the measured noise PSD (both floored at it).

The rule, for the measured record's floor (the recording is the reference of every difference):
1X/2X amplitude and semi-axis differences are below noise where the measured value is below the
amplitude floor; the 1X phase error where a 1X amplitude is; the ellipse tilt where either orbit's
``a − b`` is below the floor or its ellipticity ``1 − b/a`` is below
:data:`amb_validate.compare.differences.TILT_MIN_ELLIPTICITY` (a round orbit has no major axis); the
non-synchronous RMS difference where the measured one is white noise.  Such differences are NaN (null
in JSON, not counted by a tolerance, listed as not available) and ``options["below_noise"]`` says why.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from amb_validate.compare.differences import TILT_MIN_ELLIPTICITY
from amb_validate.metrics.noise import NOISE_SIGMAS, converter_step, noise_floor  # noqa: F401 (re-exported)

#: a measured non-synchronous RMS up to this factor above the white-noise RMS is the noise itself
WHITE_MARGIN = 1.25


def _per_plane(da):
    """A per-probe floor as a per-plane one (the larger of the plane's probes)."""
    return da.max("axis") if "axis" in da.dims else da


def apply_below_noise(measured: dict, simulated: dict, differences: dict, floors: dict) -> dict:
    """Set the differences that are below the measured noise floor to NaN (module docstring), in place;
    returns ``{difference key: {channel: reason}}`` and ``"round_orbits": {role: [plane, ...]}`` (orbits
    without a tilt) for ``options["below_noise"]``."""
    amp = floors["amplitude_floor"]
    plane_amp = _per_plane(amp)

    def below(value, floor):
        return value < floor

    masks = {
        "amplitude_1x_rel": below(measured["amplitude_1x"], amp),
        "amplitude_2x_rel": below(measured["amplitude_2x"], amp),
        "phase_1x_error_rad": below(measured["amplitude_1x"], amp) | below(simulated["amplitude_1x"], amp),
        "semi_major_rel": below(measured["semi_major"], plane_amp),
        "semi_minor_rel": below(measured["semi_minor"], plane_amp),
        "broadband_rms_rel": (floors["white_rms"] > 0)
        & (measured["broadband_rms"] <= WHITE_MARGIN * floors["white_broadband"]),
    }
    rounds = {role: round_orbits(side, plane_amp) for role, side in (("measured", measured), ("simulated", simulated))}
    masks["tilt_error_rad"] = rounds["measured"] | rounds["simulated"]
    reasons = {}
    for key, mask in masks.items():
        if key not in differences:
            continue
        mask = mask.broadcast_like(differences[key]) if mask.dims != differences[key].dims else mask
        attrs = differences[key].attrs
        differences[key] = differences[key].where(~mask)
        differences[key].attrs = attrs
        for idx in zip(*np.nonzero(mask.values)):
            labels = [str(mask[d].values[i]) for d, i in zip(mask.dims, idx)]
            reasons.setdefault(key, {})[".".join(labels)] = _reason(key, labels, floors, plane_amp)
    reasons["round_orbits"] = {role: [str(p) for p in r["plane"].values[r.values]] for role, r in rounds.items()}
    return reasons


def round_orbits(side: dict, plane_floor) -> xr.DataArray:
    """Per plane: True where the 1X orbit is round, i.e. has no major axis worth a tilt (``a − b`` below
    the floor or ``1 − b/a`` below :data:`TILT_MIN_ELLIPTICITY`)."""
    a, b = side["semi_major"], side["semi_minor"]
    with np.errstate(divide="ignore", invalid="ignore"):
        return ((a - b) < plane_floor) | ((1.0 - b / a) < TILT_MIN_ELLIPTICITY)


def _reason(key, labels, floors, plane_amp) -> str:
    if key == "broadband_rms_rel":
        w = float(floors["white_broadband"].sel(plane=labels[0], axis=labels[1]))
        return f"noise (white noise {w * 1e6:.3g} µm over the non-synchronous bins)"
    floor = float(plane_amp.sel(plane=labels[0])) if len(labels) == 1 else \
        float(floors["amplitude_floor"].sel(plane=labels[0], axis=labels[1]))
    if key == "tilt_error_rad":
        return "undefined (round orbit)"
    return f"below noise (floor {floor * 1e6:.3g} µm)"


def floors_to_options(floors: dict) -> dict:
    """The floors as JSON-ready numbers for ``options["noise_floor"]`` (per probe, metres)."""
    def nested(da):
        return {str(p): {str(a): float(da.sel(plane=p, axis=a)) for a in da["axis"].values} for p in da["plane"].values}

    return {"amplitude_floor_m": nested(floors["amplitude_floor"]), "white_noise_rms_m": nested(floors["white_rms"]),
            "white_noise_broadband_rms_m": nested(floors["white_broadband"]),
            "converter_step_m": floors["converter_step_m"], "n_samples": floors["n_samples"],
            "sigmas": floors["sigmas"], "white_margin": WHITE_MARGIN}


__all__ = ["converter_step", "noise_floor", "apply_below_noise", "floors_to_options",
           "NOISE_SIGMAS", "WHITE_MARGIN"]
