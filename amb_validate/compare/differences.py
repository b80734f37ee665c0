"""Metrics of each side and their differences (simulated relative to measured), the log-spectral distance and the reductions with assault blocks (definitions in :mod:`amb_validate.compare`).
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from amb_validate.errors import InputError
from amb_validate.metrics.orbit import ellipse_1x, mean_position
from amb_validate.metrics.ptp import peak_to_peak, peak_to_peak_per_revolution, smax
from amb_validate.metrics.spectra import amplitude_spectrum, broadband_rms, order_amplitudes, psd


#: Log-spectral-distance band in shaft orders, and the PSD floor relative to the larger maximum [dB].
LSD_BAND_ORDERS = (0.25, 10.0)


LSD_FLOOR_DB = -80.0


#: Highest shaft order kept of the amplitude spectra (plots, netCDF file).
SPECTRUM_MAX_ORDER = 20.0


#: Smallest ellipticity 1 - b/a of both 1X orbits for which their tilt error is reported (a round
#: orbit has no major axis: its tilt is noise).
TILT_MIN_ELLIPTICITY = 0.05


#: The paper's peak-to-peak reductions (left journal, x direction, 12 000 r/min), quoted from the text.
PAPER_PTP_REDUCTION = {
    "reference": (
        "Zhu Yili, Zhang Yongchun, 'Influences of Assault Blocks on Rotor Vibrations in AMB System', "
        "Changzhou Institute of Technology"
    ),
    "channel": "left.x",
    "speed_rpm": 12000.0,
    "simulated": 0.35,
    "measured": 0.30,
    "quote_simulated": (
        "Sec. 4 (Fig. 5, left journal, X direction, 0-0.1 s, 12 000 r/min): "
        "'the vibration amplitude has been reduced by about 35%'"
    ),
    "quote_measured": (
        "Sec. 5 (Fig. 7, left radial sensor, X direction, 12 000 r/min): "
        "'the peak to peak amplitude has been reduced about 30%'"
    ),
}


# Metrics whose reduction (1 - with / without) is reported.
_REDUCED = ("ptp", "ptp_rev_mean", "smax", "amplitude_1x")


def _side_metrics(exact, padded) -> dict:
    """Every metric of one aligned record (xarray objects; the ``_`` keys are for plots / LSD)."""
    ptp = peak_to_peak(exact)
    per_rev = peak_to_peak_per_revolution(padded)
    s = smax(exact, diameter=False)
    e = ellipse_1x(padded)
    orders = order_amplitudes(padded, orders=(1, 2, 3))["amplitude"]  # 1X in the basis: no leak into 2X
    spec = amplitude_spectrum(exact)
    f1 = float(e.attrs["speed_hz"])
    spec = spec.sel(frequency=slice(0.0, SPECTRUM_MAX_ORDER * f1))  # what the plots and files need
    has_angle = "rotor_angle" in exact.variables
    return {
        "ptp": ptp,
        "ptp_rev_mean": per_rev["mean"],
        "ptp_rev_std": per_rev["std"],
        "ptp_rev_max": per_rev["max"],
        "ptp_rev_min": per_rev["min"],
        "smax": s["smax"],
        "mean_position": mean_position(exact),
        "amplitude_1x": e["amplitude_1x"],
        "phase_1x": e["phase_1x"] if has_angle else xr.full_like(e["phase_1x"], np.nan),
        "semi_major": e["semi_major"],
        "semi_minor": e["semi_minor"],
        "tilt": e["tilt"],
        "whirl": e["whirl"],
        "amplitude_2x": orders.sel(order=2.0, drop=True),
        "amplitude_3x": orders.sel(order=3.0, drop=True),
        "broadband_rms": broadband_rms(exact),
        "_per_revolution": per_rev["ptp"].transpose("plane", "axis", "revolution"),
        "_spectrum": spec,
        "_record": exact,  # the PSDs need a segment length common to both sides: see _lsd
    }


_UNIT_SUFFIX = {
    "ptp": "_m", "ptp_rev_mean": "_m", "ptp_rev_std": "_m", "ptp_rev_max": "_m", "ptp_rev_min": "_m",
    "smax": "_m", "mean_position": "_m", "amplitude_1x": "_m", "phase_1x": "_rad", "semi_major": "_m",
    "semi_minor": "_m", "tilt": "_rad", "whirl": "", "amplitude_2x": "_m", "amplitude_3x": "_m",
    "broadband_rms": "_m",
}


def _wrap(angle, period):
    """Wrap to (-period/2, period/2]."""
    w = np.mod(np.asarray(angle, float) + period / 2, period) - period / 2
    return np.where(w <= -period / 2, w + period, w)


def _rel(sim, meas):
    with np.errstate(divide="ignore", invalid="ignore"):
        return sim / meas - 1.0


def _ellipticity(side):
    """``1 - b / a`` of the 1X ellipse (0 for a circle, 1 for a line)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return 1.0 - side["semi_minor"] / side["semi_major"]


def _tilt_error(m, s):
    """Tilt ``sim - meas`` wrapped to (-pi/2, pi/2]; NaN where either orbit is too round for its
    tilt to mean anything (ellipticity below :data:`TILT_MIN_ELLIPTICITY`)."""
    err = xr.apply_ufunc(_wrap, s["tilt"] - m["tilt"], kwargs={"period": math.pi})
    defined = (_ellipticity(m) >= TILT_MIN_ELLIPTICITY) & (_ellipticity(s) >= TILT_MIN_ELLIPTICITY)
    return err.where(defined)


def _differences(m, s) -> dict:
    out = {
        "ptp_rel": _rel(s["ptp"], m["ptp"]),
        "ptp_rev_mean_rel": _rel(s["ptp_rev_mean"], m["ptp_rev_mean"]),
        "smax_rel": _rel(s["smax"], m["smax"]),
        "amplitude_1x_rel": _rel(s["amplitude_1x"], m["amplitude_1x"]),
        "phase_1x_error_rad": xr.apply_ufunc(_wrap, s["phase_1x"] - m["phase_1x"], kwargs={"period": 2 * math.pi}),
        "semi_major_rel": _rel(s["semi_major"], m["semi_major"]),
        "semi_minor_rel": _rel(s["semi_minor"], m["semi_minor"]),
        "tilt_error_rad": _tilt_error(m, s),
        "mean_position_difference_m": s["mean_position"] - m["mean_position"],
        "amplitude_2x_rel": _rel(s["amplitude_2x"], m["amplitude_2x"]),
        "broadband_rms_rel": _rel(s["broadband_rms"], m["broadband_rms"]),
    }
    for name, da in out.items():
        da.attrs = {"units": "rad" if name.endswith("_rad") else ("m" if name.endswith("_m") else "1")}
    return out


def _lsd(meas: xr.Dataset, sim: xr.Dataset, options: dict) -> xr.DataArray:
    """Log-spectral distance [dB] per probe (definition in the module docstring)."""
    p_m = psd(meas)
    nperseg = min(int(p_m.attrs["nperseg"]), sim.sizes["time"])
    if nperseg != p_m.attrs["nperseg"]:
        p_m = psd(meas, nperseg=nperseg)
    p_s = psd(sim, nperseg=nperseg)
    f1 = options["speed_rpm"]["measured"] / 60.0
    lo = LSD_BAND_ORDERS[0] * f1
    hi = min(LSD_BAND_ORDERS[1] * f1, 0.5 * options["sample_rate_hz"])
    freq = p_m["frequency"].values
    sel = (freq >= lo) & (freq <= hi)
    if np.count_nonzero(sel) < 2:
        raise InputError(f"log-spectral distance: the band {lo:g}-{hi:g} Hz holds fewer than 2 PSD bins")
    a = p_m.values[sel]
    b = p_s.values[sel]
    floor = np.maximum(a.max(axis=0), b.max(axis=0)) * 10.0 ** (LSD_FLOOR_DB / 10.0)
    floor = np.where(floor > 0, floor, np.finfo(float).tiny)  # both spectra zero (constant records): 0 dB, not 0/0
    d = 10.0 * np.log10(np.maximum(b, floor) / np.maximum(a, floor))
    lsd = np.sqrt(np.mean(d * d, axis=0))
    options["lsd"] = {"band_hz": [float(lo), float(hi)], "nperseg": int(nperseg),
                      "resolution_hz": float(p_m.attrs["resolution_hz"]), "floor_db": LSD_FLOOR_DB,
                      "taper": "hann", "overlap": 0.5}
    out = xr.DataArray(lsd, dims=("plane", "axis"), coords={"plane": p_m["plane"].values,
                                                            "axis": p_m["axis"].values})
    out.attrs["units"] = "dB"
    return out


def _reductions(metrics) -> dict | None:
    out = {}
    for side, base in (("measured", "baseline_measured"), ("simulated", "baseline_simulated")):
        if side in metrics and base in metrics:
            out[side] = {name: 1.0 - metrics[side][name] / metrics[base][name] for name in _REDUCED}
    if not out:
        return None
    if len(out) == 2:
        out["reduction_ptp_difference"] = out["simulated"]["ptp"] - out["measured"]["ptp"]
    return out
