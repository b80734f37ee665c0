"""Rigid-body critical speeds of the linear closed loop without blocks (closed form, plain numpy): the one
implementation the sweeps, the run-up analysis and the reproduction study use.

A critical speed is a running speed Ω that equals a natural frequency of the rotor on its bearings (the
intersections of the Campbell diagram with the 1X line).  With the eq. 5 law the bearing stiffness and
damping K(Ω), C(Ω) are evaluated at the running speed, and the gyroscopic coupling grows with it, so the
natural frequencies themselves move with speed: the critical speeds are the roots of

    f_k(Ω) − Ω = 0,

where f_k(Ω) is a natural frequency of the k-th oscillating mode (an eigenvalue λ_k with Im λ_k > 0) of
:func:`amb_validate.model.frequency_response.state_matrix` at speed Ω.  Two readings are given:

* **undamped**: f_k = |λ_k| (the natural frequency ω_n of each under-damped pair,
  λ = −ζω_n ± jω_n√(1−ζ²)): the API 684 undamped critical speed of that mode;
* **damped**: f_k = Im λ_k (the frequency at which the free motion oscillates).

Method (:func:`mode_crossings`): the modes are sorted by f_k at each of ``n_grid`` evenly spaced speeds
(sorting keeps each curve f_k continuous); every sign change of f_k − Ω between two grid speeds is
refined with Brent's method (to ~1e-9 relative), and a root where f_k − Ω is not ~0 (a jump of the
sorted curve, not a crossing) is dropped.  At a crossing the damping ratio is ζ = −Re λ/|λ|; for light
damping the amplification factor of the half-power method is AF ≈ 1/(2ζ) (a 1-DOF oscillator:
AF = Q = 1/(2ζ) up to O(ζ²)).  The whirl of the mode is read from the circular components of its
eigenvector's sensor-plane motion; the two modes of a pair the gyroscopic terms do not split (the
translational mode of a symmetric rotor) cross at the same speed and are reported once, as whirl "both".

With the paper's gains the modes are heavily damped (ζ ≈ 0.6), so the two readings lie apart and the
unbalance response has no sharp peak; :func:`critical_speeds` gives both (the sweeps' summary), and the
sweep plots mark the region between them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from amb_validate.errors import ParameterError
from amb_validate.model.frequency_response import state_matrix, unbalance_response
from amb_validate.model.params import Params
from amb_validate.model.rotor import planes_from_centre

RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)
#: the two readings of "a natural frequency equals the speed" (module docstring)
READINGS = ("undamped", "damped")
#: |ζ| below this is the eigensolver's roundoff (~1e-16 relative), reported as 0 (an undamped mode)
ZETA_ROUNDOFF = 1e-12


@dataclass(frozen=True)
class ModeCrossing:
    """A speed where a mode's natural frequency (|λ| for the undamped reading, Im λ for the damped one)
    equals the shaft speed.

    Attributes
    ----------
    speed_rpm : critical speed [r/min];  damped_rpm : damped natural frequency |Im λ| there [r/min]
        (equal to ``speed_rpm`` for the damped reading)
    damping_ratio : ζ = −Re λ/|λ| [-];  amplification_estimate : 1/(2ζ) [-] (light-damping estimate)
    mode : index of the mode in order of increasing |λ| (undamped) or Im λ (damped) [-];  whirl :
        "forward", "backward" or "both" (a pair the gyroscopic terms do not split, e.g. the
        translational mode of a symmetric rotor)
    """

    speed_rpm: float
    damped_rpm: float
    damping_ratio: float
    amplification_estimate: float
    mode: int
    whirl: str

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def _oscillating(lam: np.ndarray) -> np.ndarray:
    """Mask of the eigenvalues of the oscillating modes, one of each conjugate pair (Im λ > 0; real poles,
    e.g. of the PID integrators, do not oscillate)."""
    return lam.imag > 1e-9 * np.abs(lam)


def _frequency(lam: np.ndarray, reading: str) -> np.ndarray:
    """The natural frequency of each eigenvalue in a reading [rad/s]."""
    return np.abs(lam) if reading == "undamped" else lam.imag


def _whirl(params: Params, vec: np.ndarray) -> list[str]:
    """Whirl direction of each mode (eigenvector column) from the circular components of its sensor-plane
    motion: forward, backward, or both when neither dominates by 1 %."""
    t_c = planes_from_centre(params.rotor.sensor_half_span)
    out = []
    for i in range(vec.shape[1]):
        x = t_c @ vec[:4, i]
        fwd = np.abs(x[0::2] + 1j * x[1::2]).sum()
        bwd = np.abs(np.conj(x[0::2]) + 1j * np.conj(x[1::2])).sum()
        out.append("forward" if fwd > 1.01 * bwd else ("backward" if bwd > 1.01 * fwd else "both"))
    return out


def _modes(params: Params, omega: float, reading: str, *, whirl: bool = False):
    """Oscillating modes at speed ω [rad/s] sorted by their natural frequency in ``reading``:
    (frequencies [rad/s], λ, whirl or None)."""
    a = state_matrix(params, omega)
    if whirl:
        lam, vec = np.linalg.eig(a)
    else:
        lam, vec = np.linalg.eigvals(a), None
    keep = _oscillating(lam)
    lam = lam[keep]
    order = np.argsort(_frequency(lam, reading), kind="stable")
    lam = lam[order]
    return _frequency(lam, reading), lam, (_whirl(params, vec[:, keep][:, order]) if whirl else None)


def _check_range(rpm_min, rpm_max) -> None:
    if not (0 < rpm_min < rpm_max and math.isfinite(rpm_max)):
        raise ParameterError(f"critical_speeds: need 0 < rpm_min < rpm_max, got {rpm_min!r}, {rpm_max!r}")


def _frequency_table(params: Params, omega: np.ndarray, reading: str) -> np.ndarray:
    """(n_speed, n_modes) natural frequencies [rad/s] per speed, ascending; NaN where a speed has fewer
    oscillating modes than the most."""
    rows = [_modes(params, float(w), reading)[0] for w in omega]
    table = np.full((len(rows), max((len(r) for r in rows), default=0)), np.nan)
    for i, r in enumerate(rows):
        table[i, : len(r)] = r
    return table


def mode_crossings(params: Params, rpm_min: float = 500.0, rpm_max: float = 30000.0, *,
                   reading: str = "undamped", n_grid: int = 300) -> list[ModeCrossing]:
    """Critical speeds in [rpm_min, rpm_max] [r/min] of the linear model without blocks (module docstring).

    Parameters
    ----------
    reading : "undamped" (|λ(Ω)| = Ω, the API 684 undamped critical speed) or "damped" (Im λ(Ω) = Ω)
    n_grid : speeds of the bracketing grid (each bracket's root is then refined by Brent's method)

    Returns
    -------
    list of ModeCrossing, sorted by speed; a degenerate pair is reported once, as whirl "both".
    """
    if reading not in READINGS:
        raise ParameterError(f"critical_speeds: reading must be one of {', '.join(READINGS)}, got {reading!r}")
    _check_range(rpm_min, rpm_max)
    grid = np.linspace(float(rpm_min), float(rpm_max), int(n_grid)) / RPM_PER_RAD_S
    gap = _frequency_table(params, grid, reading) - grid[:, None]

    def residual(om, k):
        f = _modes(params, om, reading)[0]
        return f[k] - om if k < f.size else math.nan

    out = []
    for k in range(gap.shape[1]):
        g = gap[:, k]
        exact = np.flatnonzero(g == 0)  # a root on a grid speed (then its brackets' product is 0, not < 0)
        roots = [grid[i] for i in exact] + [brentq(residual, grid[i], grid[i + 1], args=(k,), xtol=1e-9, rtol=1e-12)
                                            for i in np.flatnonzero(g[:-1] * g[1:] < 0)]
        for w in sorted(roots):
            crossing = _crossing(params, w, k, reading)
            if crossing is None:  # a jump of the sorted curve, not a crossing
                continue
            if out and abs(out[-1].speed_rpm - crossing.speed_rpm) < 1e-6 * crossing.speed_rpm:
                out[-1] = ModeCrossing(**{**out[-1].to_dict(), "whirl": "both"})  # the twin of a degenerate pair
                continue
            out.append(crossing)
    out.sort(key=lambda c: c.speed_rpm)
    return out


def _crossing(params: Params, w: float, k: int, reading: str) -> ModeCrossing | None:
    """Mode k at a root w [rad/s] of its f_k(Ω) − Ω, or None if f_k(w) is not w (the sign change was a
    jump of the sorted curves where the number of oscillating modes changes)."""
    freq, lam, whirl = _modes(params, w, reading, whirl=True)
    if not (k < freq.size and abs(freq[k] - w) <= 1e-6 * w):
        return None
    zeta = float(-lam[k].real / abs(lam[k]))
    if abs(zeta) < ZETA_ROUNDOFF:  # an undamped mode (eq. 6): ±1e-17 is the eigensolver's roundoff
        zeta = 0.0
    return ModeCrossing(speed_rpm=float(w * RPM_PER_RAD_S), damped_rpm=float(abs(lam[k].imag) * RPM_PER_RAD_S),
                        damping_ratio=zeta, amplification_estimate=1.0 / (2.0 * zeta) if zeta > 0 else math.inf,
                        mode=k, whirl=whirl[k])


def natural_frequencies(params: Params, rpm) -> dict:
    """Natural frequencies of the oscillating modes at each running speed (the Campbell diagram).

    Parameters
    ----------
    rpm : array  running speeds [r/min]

    Returns
    -------
    dict with ``rpm``, ``damped`` and ``undamped`` (n_speed, n_modes) [Hz], ascending per speed, and
    ``damping_ratio`` (n_speed, n_modes) [-] in the order of ``undamped``.  Modes are the eigenvalues
    with Im λ > 0 (real poles, e.g. of the PID integrators, do not oscillate and are left out); a
    speed with fewer oscillating modes than the most has NaN in the missing columns.
    """
    rpm = np.atleast_1d(np.asarray(rpm, dtype=float))
    omega = rpm / RPM_PER_RAD_S
    lams = [_modes(params, float(w), "undamped")[1] for w in omega]  # sorted by |λ|
    n_modes = max((len(r) for r in lams), default=0)
    damped, undamped, zeta = (np.full((len(rpm), n_modes), np.nan) for _ in range(3))
    for i, lam in enumerate(lams):
        damped[i, : len(lam)] = np.sort(lam.imag) / (2 * math.pi)
        undamped[i, : len(lam)] = np.abs(lam) / (2 * math.pi)
        zeta[i, : len(lam)] = -lam.real / np.abs(lam)
    return {"rpm": rpm, "damped": damped, "undamped": undamped, "damping_ratio": zeta}


def critical_speeds(params: Params, rpm_min: float, rpm_max: float, *, n: int = 300) -> dict:
    """Both readings of the critical speeds in ``[rpm_min, rpm_max]`` [r/min] and the closed-form response
    peak: the summary a sweep over speed records (:func:`mode_crossings` on a grid of ``n`` speeds).

    Returns
    -------
    dict with
      ``damped_rpm``, ``undamped_rpm`` : sorted lists of critical speeds [r/min], one per crossing mode
      (a double mode, x and y alike, counts once);
      ``damping_ratio`` : ζ of the mode at each undamped critical speed [-];
      ``response_peak_rpm`` : speed of the largest closed-form 1X amplitude of left x on the grid
      [r/min], or None if the largest is at an end of the range (no peak inside);
      ``rpm_range`` : [rpm_min, rpm_max]; ``law`` : the AMB force law used.
    """
    _check_range(rpm_min, rpm_max)
    undamped = mode_crossings(params, rpm_min, rpm_max, reading="undamped", n_grid=n)
    damped = mode_crossings(params, rpm_min, rpm_max, reading="damped", n_grid=n)
    rpm = np.linspace(float(rpm_min), float(rpm_max), int(n))
    amp = np.abs(unbalance_response(params, rpm / RPM_PER_RAD_S)[:, 0])
    i_peak = int(np.argmax(amp))
    return {
        "damped_rpm": [c.speed_rpm for c in damped],
        "undamped_rpm": [c.speed_rpm for c in undamped],
        "damping_ratio": [c.damping_ratio for c in undamped],
        "response_peak_rpm": float(rpm[i_peak]) if 0 < i_peak < len(rpm) - 1 else None,
        "rpm_range": [float(rpm_min), float(rpm_max)],
        "law": params.options.amb_force_law,
    }


__all__ = ["ModeCrossing", "READINGS", "mode_crossings", "natural_frequencies", "critical_speeds"]
