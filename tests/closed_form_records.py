"""Recordings the simulator did not make: the closed-form steady state plus free vibration of the
linear rotor without blocks (eq. 5's law), written as raw probe volts and a keyphasor and read back
through a rig file, as a user's recording would be.

The reference is independent of the code under test.  With eq. 5 (bearing force K(ω) x + C(ω) ẋ per
bearing, both bearings alike) the symmetric rigid rotor with a static unbalance at its centre of mass
moves in its cylindrical mode only, each axis a one-degree-of-freedom oscillator:

    m ẍ − 2C ẋ − 2K x = m_r e ω² cos(φ + β) + m g_x,    the same for y with sin(φ + β) and g_y,

(K, C < 0 are restoring; :mod:`amb_validate.model.amb` gives their values, the paper's eq. 5).  Written
here by hand — not with ``frequency_response``, the simulator or the filter's matrices:

    steady state  X = m_r e ω² / (−m ω² − 2K − j 2C ω)  (complex amplitude of e^{j(φ+β)}),
    free part     e^{−σ t} (A cos ω_d t + B sin ω_d t)  with σ = −C/m, ω_d = sqrt(−2K/m − σ²).

A couple unbalance C_u = Σ z_i U_i e^{jβ_i} (issue 25) drives the conical mode, here in the tilt β_t = θy − j θx
(x(z) + j y(z) = x + j y + z β_t), with the bearings at z = ±L_a and the sensors at z = ±L_c:

    J β̈_t − j ω J_z β̇_t − 2 L_a L_c (C β̇_t + K β_t) = ω² C_u e^{jφ}
    steady state  B = ω² C_u / ((J_z − J) ω² − 2 L_a L_c K − j 2 L_a L_c C ω)   (complex amplitude of e^{jφ})

(J ω² and the gyroscopic J_z ω² from J θ̈x + ω J_z θ̇y = M_x, J θ̈y − ω J_z θ̇x = M_y; derived in
tests/test_model_unbalance.py).  A trial weight of m at radius r and angle θ in the plane z adds m r e^{jθ} to
the static unbalance and z m r e^{jθ} to the couple.

A probe at angle θ reads (cos θ, sin θ)·(x, y) plus white noise; the keyphasor is an ideal step (or a
linear ramp of ``rise_samples``) whose rising edge sits exactly at φ ≡ 0.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import xarray as xr

from amb_validate.calibration import load_rig, to_displacement
from amb_validate.model import amb as amb_eq
from amb_validate.model.params import load_params

from closed_form_runup import SENSITIVITY, ZERO_GAP, rig_text  # one rig-file writer for the closed-form recordings

LAW = "stiffness_damping"
KP_LOW, KP_HIGH = 0.0, 5.0  # V


def params():
    return load_params(options={"amb_force_law": LAW})


def motion(t, omega, e_r, beta, phi0, free_xy, p=None):
    """Centre displacement x(t), y(t) [m] of the closed form (module docstring)."""
    p = p or params()
    m, rotor = p.rotor.mass, p.rotor
    k, c = float(amb_eq.stiffness(p.amb, omega)), float(amb_eq.damping(p.amb, omega))
    phi = omega * t + phi0
    amp = m * e_r * omega**2 / (-m * omega**2 - 2 * k - 1j * 2 * c * omega)
    steady = amp * np.exp(1j * (phi + beta))
    sag = m * np.array(rotor.gravity) / (-2 * k)
    sigma = -c / m
    wd = math.sqrt(-2 * k / m - sigma**2)
    decay = np.exp(-sigma * t)
    free = [decay * (a * np.cos(wd * t) + b * np.sin(wd * t)) for a, b in free_xy]
    return steady.real + sag[0] + free[0], steady.imag + sag[1] + free[1], phi


def tilt(t, omega, couple, phi0, p=None):
    """Steady conical tilt β_t(t) = θy − j θx (complex) [rad] of a couple unbalance ``couple`` [kg m²] (module
    docstring): a probe at z reads z Re β_t (x) and z Im β_t (y) on top of the centre's motion."""
    p = p or params()
    rotor = p.rotor
    k, c = float(amb_eq.stiffness(p.amb, omega)), float(amb_eq.damping(p.amb, omega))
    la, lc = rotor.bearing_half_span, rotor.sensor_half_span
    b = omega**2 * complex(couple) / ((rotor.polar_moment - rotor.transverse_moment) * omega**2 - 2 * la * lc * k
                                      - 2j * la * lc * c * omega)
    return b * np.exp(1j * (omega * np.asarray(t) + phi0))


def raw_record(seed: int, *, rpm: float, sample_rate: float, duration: float = 0.1, angles_deg=(0.0, 90.0),
               rise_samples: float = 0.0, noise: float = 0.2e-6, kp_noise: float = 2e-3, e_r: float | None = None,
               beta: float | None = None, couple: complex = 0j, trial_weights=()):
    """Raw volts (probes and keyphasor) of one seeded closed-form recording, and its truth.

    ``e_r`` [m] and ``beta`` [rad] replace the drawn static unbalance, ``couple`` [kg m²] adds a couple unbalance,
    ``trial_weights`` adds masses (mass [kg], radius [m], angle [rad], plane z [m]) to both (module docstring);
    the random draws are made in the same order whatever is given, so a seed's noise stays the same."""
    rng = np.random.default_rng(seed)
    p = params()
    omega = rpm * math.pi / 30.0
    draw = float(rng.uniform(0.5, 2.0)) * p.rotor.unbalance_eccentricity
    e_r = draw if e_r is None else float(e_r)
    drawn_beta = float(rng.uniform(0.0, 2 * math.pi))
    beta = drawn_beta if beta is None else float(beta)
    phi0 = float(rng.uniform(0.0, 2 * math.pi))
    free = rng.normal(0.0, 2e-6, size=(2, 2))
    static = p.rotor.mass * e_r * complex(math.cos(beta), math.sin(beta))
    couple = complex(couple)
    for mass, radius, angle, z in trial_weights:
        u = mass * radius * complex(math.cos(angle), math.sin(angle))
        static += u
        couple += z * u
    if trial_weights:  # (without them e_r and β stay exactly as given or drawn: the same samples as before)
        e_r, beta = abs(static) / p.rotor.mass, math.atan2(static.imag, static.real) % (2 * math.pi)
    n = int(round(duration * sample_rate)) + 1
    t = np.arange(n) / sample_rate
    x, y, phi = motion(t, omega, e_r, beta, phi0, free, p)
    tl = tilt(t, omega, couple, phi0, p) if couple else np.zeros(n, dtype=complex)
    lc = p.rotor.sensor_half_span
    data = {}
    for plane, z in (("left", -lc), ("right", lc)):  # cylindrical mode alike, the conical one opposite
        for axis, ang in zip(("x", "y"), angles_deg):
            th = math.radians(ang)
            d = math.cos(th) * (x + z * tl.real) + math.sin(th) * (y + z * tl.imag) + rng.normal(0.0, noise, n)
            data[f"Displacement.{plane}_{axis}"] = ("time", ZERO_GAP + SENSITIVITY * d,
                                                    {"units": "V", "original_name": f"Displacement/{plane}_{axis}",
                                                     "sample_rate": sample_rate})
    # keyphasor: rising edge at φ ≡ 0 — an ideal step, or a linear ramp centred on the mark
    ang = np.mod(phi, 2 * math.pi)
    ang = np.where(ang > math.pi, ang - 2 * math.pi, ang)  # (−π, π]
    width = math.radians(30.0)
    rise = rise_samples * omega / sample_rate  # [rad of shaft angle]
    if rise > 0:
        level = np.clip((ang + 0.5 * rise) / rise, 0.0, 1.0) * np.clip((width - ang + 0.5 * rise) / rise, 0.0, 1.0)
    else:
        level = ((ang >= 0.0) & (ang < width)).astype(float)
    kp = KP_LOW + (KP_HIGH - KP_LOW) * level + rng.normal(0.0, kp_noise, n)
    data["Keyphasor.kp"] = ("time", kp, {"units": "V", "original_name": "Keyphasor/kp", "sample_rate": sample_rate})
    ds = xr.Dataset(data, coords={"time": ("time", t, {"units": "s"})})
    ds.attrs.update({"source_file": f"<closed form seed {seed}>", "format": "synthetic", "file_status": "complete",
                     "synthetic": "yes: closed-form test recording (tests/closed_form_records.py)"})
    return ds, {"e_r": e_r, "beta": beta, "omega": omega, "static": static, "couple": couple}


def record(seed: int, folder: Path, **kw):
    """The calibrated record (through a rig file with the probes' angles) and its truth."""
    angles = kw.get("angles_deg", (0.0, 90.0))
    rig_path = Path(folder) / f"rig_{angles[0]:g}_{angles[1]:g}.toml"
    if not rig_path.exists():
        rig_path.write_text(rig_text(angles), encoding="utf-8")
    raw, truth = raw_record(seed, **kw)
    return to_displacement(raw, load_rig(rig_path), warn=False), truth


def write_recording(seed: int, path: Path, **kw) -> dict:
    """A closed-form recording written as a TDMS file with its rig file beside it (``X.rig.toml``, found by
    ``load_record`` as a user's would be); its truth."""
    from amb_validate.export import write_recording as write

    angles = kw.get("angles_deg", (0.0, 90.0))
    raw, truth = raw_record(seed, **kw)
    path = Path(path)
    write(raw, path)
    path.with_suffix(".rig.toml").write_text(rig_text(angles), encoding="utf-8")
    return truth


#: the closed-form pair of issue 25: the paper's rotor at 9000 r/min without blocks, U0 = 18.19 g mm at 120 deg,
#: then the same with 0.5 g added at 30 mm, 0 deg (the correction: 0.6063 g at 30 mm, 300 deg)
PAIR = {"rpm": 9000.0, "sample_rate": 20000.0, "duration": 0.1, "e_r": 18.19e-6 / 2.14, "beta": math.radians(120.0)}
PAIR_TRIAL = (0.5e-3, 30e-3, 0.0, 0.0)


def write_pair(folder: Path, seeds=(2501, 2502)) -> tuple[Path, Path]:
    """The reference and the trial run of :data:`PAIR` as TDMS files (with rig files) in ``folder``."""
    folder = Path(folder)
    ref, trial = folder / "reference.tdms", folder / "trial.tdms"
    write_recording(seeds[0], ref, **PAIR)
    write_recording(seeds[1], trial, trial_weights=[PAIR_TRIAL], **PAIR)
    return ref, trial
