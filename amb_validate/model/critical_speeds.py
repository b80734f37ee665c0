"""Rigid-body critical speeds of the linear closed loop without blocks (closed form, plain numpy).

A critical speed is a running speed that equals a natural frequency of the rotor on its bearings
(the intersections of the Campbell diagram with the 1X line).  With the eq. 5 law the bearing stiffness
and damping K(ω), C(ω) are evaluated at the running speed, and the gyroscopic coupling grows with it, so
the natural frequencies themselves move with speed: the critical speeds are the roots of

    f_k(ω) − ω / 2π = 0,

where f_k(ω) is the k-th natural frequency of :func:`amb_validate.model.frequency_response.state_matrix`
at speed ω.  Two readings are given:

* **damped**: f_k = Im λ_k / 2π (the frequency at which the free motion oscillates), and
* **undamped**: f_k = |λ_k| / 2π (the natural frequency ω_n of each under-damped pair, λ = −ζω_n ± jω_n√(1−ζ²)).

With the paper's gains the modes are heavily damped (ζ ≈ 0.5), so the two readings lie apart and the
unbalance response has no sharp peak; both are reported, and plots mark the region between them.
"""

from __future__ import annotations

import math

import numpy as np

from amb_validate.model.frequency_response import eigenvalues, unbalance_response
from amb_validate.model.params import Params

RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)


def natural_frequencies(params: Params, rpm) -> dict:
    """Natural frequencies of the oscillating modes at each running speed.

    Parameters
    ----------
    rpm : array  running speeds [r/min]

    Returns
    -------
    dict with ``damped`` and ``undamped`` (n_speed, n_modes) [Hz], ascending per speed, and
    ``damping_ratio`` (n_speed, n_modes) [-] in the order of ``undamped``.  Modes are the eigenvalues
    with Im λ > 0 (real poles, e.g. of the PID integrators, do not oscillate and are left out); a
    speed with fewer oscillating modes than the most has NaN in the missing columns.
    """
    rpm = np.atleast_1d(np.asarray(rpm, dtype=float))
    rows = []
    for w in rpm / RPM_PER_RAD_S:
        lam = eigenvalues(params, float(w))
        rows.append(lam[lam.imag > 1e-9 * max(1.0, float(np.max(np.abs(lam))))])
    n_modes = max((len(r) for r in rows), default=0)
    damped = np.full((len(rpm), n_modes), np.nan)
    undamped = np.full((len(rpm), n_modes), np.nan)
    zeta = np.full((len(rpm), n_modes), np.nan)
    for i, lam in enumerate(rows):
        damped[i, : len(lam)] = np.sort(lam.imag) / (2 * math.pi)
        order = np.argsort(np.abs(lam))
        undamped[i, : len(lam)] = np.abs(lam[order]) / (2 * math.pi)
        zeta[i, : len(lam)] = -lam[order].real / np.abs(lam[order])
    return {"rpm": rpm, "damped": damped, "undamped": undamped, "damping_ratio": zeta}


def _crossings(rpm: np.ndarray, freq_hz: np.ndarray) -> list[float]:
    """Speeds [r/min] where a sampled frequency curve [Hz] crosses the 1X line, by linear interpolation
    of f − rpm/60 between the bracketing samples (the curves are smooth on the grid used)."""
    gap = freq_hz - rpm / 60.0
    out = []
    for i in range(len(rpm) - 1):
        a, b = gap[i], gap[i + 1]
        if not (np.isfinite(a) and np.isfinite(b)):
            continue
        if a == 0.0:
            out.append(float(rpm[i]))
        elif a * b < 0.0:
            out.append(float(rpm[i] + (rpm[i + 1] - rpm[i]) * a / (a - b)))
    if len(gap) and gap[-1] == 0.0:
        out.append(float(rpm[-1]))
    return out


def _distinct(sorted_speeds: list[float], scale: float) -> list[int]:
    """Indices of the distinct entries of a sorted list: a mode that is double (the cylindrical mode of
    an axisymmetric rotor moves alike in x and y) crosses the 1X line once, not twice."""
    keep = []
    for i, s in enumerate(sorted_speeds):
        if not keep or s - sorted_speeds[keep[-1]] > 1e-9 * scale:
            keep.append(i)
    return keep


def critical_speeds(params: Params, rpm_min: float, rpm_max: float, *, n: int = 300) -> dict:
    """Rigid-body critical speeds in ``[rpm_min, rpm_max]`` [r/min] of the linear model without blocks.

    The natural frequencies are evaluated on ``n`` speeds spaced evenly and each curve's crossing of the
    1X line is interpolated linearly (the error is second order in the spacing: with the default grid
    over 2 000–30 000 r/min, about 0.02 r/min for the paper's bearings).

    Returns
    -------
    dict with
      ``damped_rpm``, ``undamped_rpm`` : sorted lists of critical speeds [r/min], one per crossing mode
      (a double mode, x and y alike, counts once);
      ``damping_ratio`` : ζ of the mode at each undamped critical speed [-];
      ``response_peak_rpm`` : speed of the largest closed-form 1X amplitude of left x in the range
      [r/min], or None if the largest is at an end of the range (no peak inside);
      ``rpm_range`` : [rpm_min, rpm_max]; ``law`` : the AMB force law used.
    """
    if not (0 < rpm_min < rpm_max and math.isfinite(rpm_max)):
        raise ValueError(f"need 0 < rpm_min < rpm_max, got {rpm_min!r}, {rpm_max!r}")
    rpm = np.linspace(float(rpm_min), float(rpm_max), int(n))
    nat = natural_frequencies(params, rpm)
    damped = sorted(s for k in range(nat["damped"].shape[1]) for s in _crossings(rpm, nat["damped"][:, k]))
    undamped, zeta = [], []
    for k in range(nat["undamped"].shape[1]):
        for s in _crossings(rpm, nat["undamped"][:, k]):
            undamped.append(s)
            zeta.append(float(np.interp(s, rpm, nat["damping_ratio"][:, k])))
    damped = [damped[i] for i in _distinct(damped, rpm_max)]
    order = np.argsort(undamped)
    undamped, zeta = [undamped[i] for i in order], [zeta[i] for i in order]
    keep = _distinct(undamped, rpm_max)
    amp = np.abs(unbalance_response(params, rpm / RPM_PER_RAD_S)[:, 0])
    i_peak = int(np.argmax(amp))
    peak = float(rpm[i_peak]) if 0 < i_peak < len(rpm) - 1 else None
    return {
        "damped_rpm": damped,
        "undamped_rpm": [undamped[i] for i in keep],
        "damping_ratio": [zeta[i] for i in keep],
        "response_peak_rpm": peak,
        "rpm_range": [float(rpm_min), float(rpm_max)],
        "law": params.options.amb_force_law,
    }


__all__ = ["natural_frequencies", "critical_speeds"]
