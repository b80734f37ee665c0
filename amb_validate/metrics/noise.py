"""The noise floor of a measured record: converter step, white-noise RMS and the floor of an order amplitude
(docs/compare.md; the below-noise rule of a comparison that uses it is :mod:`amb_validate.compare.noise`).

* **converter step** ``q`` [m]: one code of the acquisition's ADC in displacement, ``2 input_range /
  2^bits / sensitivity`` (the record's ``calibration`` attr), None when the record does not say;
* **amplitude floor** ``max(3 σ_A, q)`` [m]: ``σ_A = σ_r √(2/n)`` is the standard deviation of a
  least-squares order amplitude fitted over ``n`` samples with a white residual of RMS ``σ_r``;
* **white-noise RMS** [m]: ``√(median PSD × band)`` over the PSD's band (DC left out), and the RMS that flat
  floor has over the bins the non-synchronous RMS sums (``white_broadband``).
"""

from __future__ import annotations

import json
import math

import numpy as np

#: least-squares order amplitudes below this many standard deviations are noise
NOISE_SIGMAS = 3.0


def converter_step(ds) -> float | None:
    """One ADC code in displacement [m] (module docstring), or None when the record does not say."""
    try:
        cal = json.loads(ds.attrs.get("calibration") or "{}")
        daq = cal.get("daq") or {}
        span = 2.0 * float(daq["input_range"]) / 2.0 ** int(daq["adc_bits"])
        sens = [abs(float(p["sensitivity_V_per_m"])) for p in cal.get("probes") or () if p.get("sensitivity_V_per_m")]
    except (KeyError, TypeError, ValueError):
        return None
    if not sens or not (span > 0 and math.isfinite(span)):
        return None
    return span / max(sens)


def noise_floor(ds) -> dict:
    """The floors of a measured record (module docstring) as xarray objects over (plane, axis):
    ``amplitude_floor`` [m], ``white_rms`` [m], ``noise_psd`` [m²/Hz], and the numbers behind them:
    ``converter_step_m`` (or None), ``n_samples``, ``sigmas``."""
    from amb_validate.metrics.spectra import psd

    n = int(ds.sizes["time"])
    step = converter_step(ds)
    p = psd(ds)
    f = p["frequency"].values
    keep = np.flatnonzero(f > 0)
    noise_psd = p.isel(frequency=keep).median("frequency")
    white = np.sqrt(noise_psd * float(f[keep][-1] - f[keep][0]))
    floor = np.maximum(NOISE_SIGMAS * white * math.sqrt(2.0 / n), step or 0.0)
    return {"amplitude_floor": floor, "white_rms": white, "white_broadband": _white_broadband(ds, p, noise_psd),
            "noise_psd": noise_psd, "converter_step_m": step, "n_samples": n, "sigmas": NOISE_SIGMAS}


def _white_broadband(ds, p, noise_psd):
    """The RMS the flat floor ``noise_psd`` has over the bins :func:`~amb_validate.metrics.spectra.broadband_rms`
    sums (DC and every order line ± its half width left out, its band [df, fs/2 + df)): what the measured
    non-synchronous RMS of white noise reads [m] (plane, axis).  Without a known speed no line is left out."""
    from amb_validate.metrics._common import prepare
    from amb_validate.metrics.spectra import _LINE_HALFWIDTH_BINS

    rec = prepare(ds)
    f = p["frequency"].values
    df = float(p.attrs["resolution_hz"])
    keep = (f >= df) & (f < 0.5 * rec.sample_rate + df)
    f1 = rec.speed_hz
    if f1:
        for line in f1 * np.arange(1, int(0.5 * rec.sample_rate / f1) + 1):
            keep &= np.abs(f - line) > _LINE_HALFWIDTH_BINS * df
    return np.sqrt(noise_psd * df * int(keep.sum()))


