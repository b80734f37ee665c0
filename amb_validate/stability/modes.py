"""Eigenvalues against speed (Campbell diagram, damping, log-dec), their nX crossings and the rigid-body
mode shapes of the linear loop (:mod:`amb_validate.stability.loop`).

A mode is a pair of complex eigenvalues λ = −ζω_n ± jω_d of the closed loop; its natural frequency on the
Campbell diagram is the damped one, ω_d = Im λ (the frequency the free motion oscillates at), with the
undamped ω_n = |λ| alongside.  Damping ratio ζ = −Re λ/|λ|; logarithmic decrement δ = 2πζ/√(1 − ζ²).
The whirl direction comes from the eigenvector's motion at the sensor planes (forward when its forward
circular component dominates, :func:`amb_validate.model.critical_speeds._whirl`).  A mode is
*cylindrical* when the rotor translates (the tilt moves the bearing planes less than the centre) and
*conical* when it tilts.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from amb_validate.errors import ParameterError
from amb_validate.model.critical_speeds import _whirl
from amb_validate.model.params import Params
from amb_validate.stability.loop import RPM_PER_RAD_S, linear_loop


#: an eigenvalue pair counts as a mode when Im λ > this × |λ| (ζ below 0.9999995): the PID integrators'
#: nearly real pairs (gyroscopic coupling gives them Im λ ~ 1e-4 |λ|) are not modes of the rotor
OSCILLATION_FLOOR = 1e-3
#: the same floor for a loop with a controller chain (model/controller.py), higher (ζ below 0.99875): the
#: sampled PID's derivative pole is a real pair at ~1000 rad/s whose gyroscopic splitting reaches
#: Im λ = 7e-3 |λ| at 5000 r/min (20 kHz, 50 µs), the continuous delay's Padé loop 9e-4 |λ| — a pair that
#: does not oscillate (AF < 0.5006) but would enter the Campbell table and its crossings
CHAIN_OSCILLATION_FLOOR = 0.05


def _oscillating_modes(loop):
    """(λ with Im λ > 0 sorted by Im λ, their eigenvector columns) of the closed loop."""
    lam, vec = loop.closed_loop_eigen()
    floor = OSCILLATION_FLOOR if loop.chain.is_ideal else CHAIN_OSCILLATION_FLOOR
    keep = lam.imag > floor * np.abs(lam)
    lam, vec = lam[keep], vec[:, keep]
    order = np.argsort(lam.imag, kind="stable")
    return lam[order], vec[:, order]


def _whirl_labels(params: Params, lam: np.ndarray, vec: np.ndarray) -> list:
    """Whirl of each mode; the two modes of a pair with one eigenvalue (to 1e-6, e.g. the translational
    mode of a symmetric rotor, which the gyroscopic terms do not split) are "both": any combination of
    their eigenvectors is one, so forward/backward would be an accident of the eigensolver."""
    whirl = list(_whirl(params, vec)) if lam.size else []
    for i in range(lam.size - 1):
        if abs(lam[i + 1] - lam[i]) <= 1e-6 * abs(lam[i]):
            whirl[i] = whirl[i + 1] = "both"
    return whirl


def mode_kind(params: Params, vec_q: np.ndarray) -> str:
    """"cylindrical" or "conical": which part of the mode moves the bearing planes more."""
    la = params.rotor.bearing_half_span
    translation = np.abs(vec_q[0]) + np.abs(vec_q[1])
    tilt = la * (np.abs(vec_q[2]) + np.abs(vec_q[3]))
    return "cylindrical" if translation >= tilt else "conical"


def log_decrement(zeta) -> np.ndarray:
    """δ = 2πζ/√(1 − ζ²) [-] (inf for ζ ≥ 1)."""
    zeta = np.asarray(zeta, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(zeta < 1, 2 * np.pi * zeta / np.sqrt(np.clip(1 - zeta**2, 0, None)), np.inf)


def campbell(params: Params, rpm, *, blocks: str = "none") -> dict:
    """Eigenvalues of the oscillating modes at each speed.

    Parameters
    ----------
    rpm : array  running speeds [r/min] (> 0 for the eq. 5/6 laws)

    Returns
    -------
    dict with ``rpm`` (n,), ``eigenvalue`` (n, m) complex [1/s], ``damped_hz``, ``undamped_hz`` (n, m)
    [Hz], ``damping_ratio``, ``log_decrement`` (n, m) [-], ``whirl`` and ``kind`` (n, m) str; modes
    sorted by damped frequency at each speed (NaN / "" where a speed has fewer modes).
    """
    rpm = np.atleast_1d(np.asarray(rpm, dtype=float))
    rows = []
    for r in rpm:
        loop = linear_loop(params, r / RPM_PER_RAD_S, blocks=blocks)
        lam, vec = _oscillating_modes(loop)
        rows.append((lam, _whirl_labels(loop.params, lam, vec),
                     [mode_kind(loop.params, vec[:4, i]) for i in range(lam.size)]))
    m = max((r[0].size for r in rows), default=0)
    lam = np.full((rpm.size, m), complex(np.nan, np.nan))
    whirl = np.full((rpm.size, m), "", dtype=object)
    kind = np.full((rpm.size, m), "", dtype=object)
    for i, (lm, wh, kd) in enumerate(rows):
        lam[i, :lm.size], whirl[i, :lm.size], kind[i, :lm.size] = lm, wh, kd
    zeta = -lam.real / np.abs(lam)
    return {"rpm": rpm, "eigenvalue": lam, "damped_hz": lam.imag / (2 * np.pi), "undamped_hz": np.abs(lam) / (2 * np.pi),
            "damping_ratio": zeta, "log_decrement": log_decrement(zeta), "whirl": whirl, "kind": kind}


def order_crossings(params: Params, table: dict, orders=(1, 2), *, blocks: str = "none") -> list[dict]:
    """Speeds where a mode's damped frequency equals an order of the shaft speed (the nX lines).

    Sign changes of f_k(Ω) − nΩ between neighbouring speeds of the :func:`campbell` table are refined by
    Brent's method on the eigenvalues themselves; the mode is read off at the crossing.

    Returns
    -------
    list of dicts: ``order``, ``rpm`` [r/min], ``frequency_hz``, ``damping_ratio``, ``amplification_factor``
    (1/(2ζ)), ``whirl``, ``kind``, ``mode`` (column), sorted by speed
    """
    rpm = table["rpm"]
    out = []
    for n in orders:
        gap = table["damped_hz"] - n * rpm[:, None] / 60.0
        for k in range(gap.shape[1]):
            g = gap[:, k]
            for i in np.flatnonzero(np.isfinite(g[:-1]) & np.isfinite(g[1:]) & (g[:-1] * g[1:] < 0)):
                def residual(r, k=k, n=n):
                    lam = _oscillating_modes(linear_loop(params, r / RPM_PER_RAD_S, blocks=blocks))[0]
                    return lam[k].imag / (2 * np.pi) - n * r / 60.0 if k < lam.size else math.nan

                try:
                    r0 = brentq(residual, rpm[i], rpm[i + 1], xtol=1e-9 * rpm[i + 1])
                except ValueError:  # the sorted curve jumped (a mode appeared or vanished): not a crossing
                    continue
                loop = linear_loop(params, r0 / RPM_PER_RAD_S, blocks=blocks)
                lam, vec = _oscillating_modes(loop)
                zeta = float(-lam[k].real / abs(lam[k]))
                out.append({"order": n, "rpm": float(r0), "frequency_hz": float(lam[k].imag / (2 * np.pi)),
                            "damping_ratio": zeta, "amplification_factor": 1 / (2 * zeta) if zeta > 0 else math.inf,
                            "whirl": _whirl(loop.params, vec[:, k:k + 1])[0],
                            "kind": mode_kind(loop.params, vec[:4, k]), "mode": int(k)})
    out.sort(key=lambda c: (c["order"], c["rpm"]))
    merged = []
    for c in out:  # the two modes of a pair the gyroscopic terms do not split cross at one speed: report once
        if merged and merged[-1]["order"] == c["order"] and abs(merged[-1]["rpm"] - c["rpm"]) <= 1e-6 * c["rpm"]:
            merged[-1]["whirl"] = "both"
            continue
        merged.append(c)
    merged.sort(key=lambda c: (c["rpm"], c["order"]))
    return merged


def mode_shapes(params: Params, rpm: float, *, blocks: str = "none", n_points: int = 41) -> list[dict]:
    """Rigid-body mode shapes at one speed: the whirl radius along the shaft, normalised to 1.

    Returns
    -------
    list of dicts (one per oscillating mode, by frequency): ``frequency_hz``, ``damping_ratio``,
    ``whirl``, ``kind``, ``z`` (n_points,) [m] from −L_s to +L_s, ``amplitude`` (n_points,) [-] the
    largest radius of the (elliptic) whirl at z, ``planes`` {name: z [m]} of the bearing and sensor planes
    """
    if not rpm > 0 and params.options.amb_force_law in ("stiffness_damping", "dynamic_stiffness"):
        raise ParameterError("mode shapes of the eq. 5/6 laws need a running speed > 0")
    loop = linear_loop(params, rpm / RPM_PER_RAD_S, blocks=blocks)
    lam, vec = _oscillating_modes(loop)
    rotor = loop.params.rotor
    span = max(rotor.block_half_span, rotor.sensor_half_span, rotor.bearing_half_span)
    z = np.linspace(-span, span, n_points)
    whirl = _whirl_labels(loop.params, lam, vec)
    out = []
    for i in range(lam.size):
        q = vec[:4, i]
        x, y = q[0] + z * q[3], q[1] - z * q[2]
        # the largest radius of the ellipse traced by (Re(x e^{jt}), Re(y e^{jt})): forward + backward parts
        radius = 0.5 * (np.abs(x + 1j * y) + np.abs(x - 1j * y))
        out.append({"frequency_hz": float(lam[i].imag / (2 * np.pi)), "damping_ratio": float(-lam[i].real / abs(lam[i])),
                    "whirl": whirl[i], "kind": mode_kind(loop.params, q), "z": z,
                    "amplitude": radius / radius.max(),
                    "planes": {"bearing": rotor.bearing_half_span, "sensor": rotor.sensor_half_span}})
    return out


__all__ = ["campbell", "order_crossings", "mode_shapes", "mode_kind", "log_decrement"]
