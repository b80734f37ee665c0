"""Run-up and steady recordings the simulator did not make: the closed-form 1X response of the rigid
rotor on a linear PID bearing loop, with any gains and an optional loop delay, written as a TDMS file of
raw probe volts and a keyphasor with its rig file beside it, as a user's recording would be.

Independent of the code under test: the bearing stiffnesses and the PID are written here by hand from
the paper's formulas (eqs. 1–4), not taken from :mod:`amb_validate.model.amb`, the loop of
:mod:`amb_validate.stability` or the simulator.  Only the parameter *values* come from a params file,
and the writer is the project's TDMS writer (I/O, not physics).

The model.  A symmetric rigid rotor with its static unbalance at the centre of mass moves in its
cylindrical mode only (no tilt: sensor and bearing planes move alike, gyroscopics drop out).  Each axis
is one degree of freedom on two bearings, each bearing F = K_xx x + K_ix i with the control current
i = −G_A G_S G_PID(s) e^{−sT} A(s) x (eq. 1 with the paper's 8000 A/m = G_A G_S; T a pure loop delay, A(s) =
1/(1 + s/ω_a) a first-order current amplifier of bandwidth ω_a/2π, 1 when ideal):

    m ẍ = 2 F + m e ω² cos(φ + β) − m g_x,   the same for y with sin(φ + β),

so the synchronous response is, per unit unbalance eccentricity,

    X(ω) = m ω² / (−m ω² − 2 K_xx + 2 K_ix G_A G_S G_PID(jω) e^{−jωT} A(jω)),
    K_xx = μ0 A N² I0² / x0³,  K_ix = μ0 A N² I0 / x0²,  G_PID(s) = kp + ki/s + kd s/(1 + τd s),

and x + j y = e X(ω) e^{j(φ + β)} (forward circular whirl).  The same X holds for eq. 5's law, whose
K(ω) + jωC(ω) is exactly K_xx − G_A G_S K_ix G_PID(jω) (eq. 5), and for the linear ``pid`` law.  With an
integrator (ki > 0) the PID law holds the static position at zero; eq. 5 sags by m g / (−2 K(ω)).

A run-up is the quasi-steady response along a linear speed ramp ω(t) = ω0 + α t, φ(t) = φ0 + ω0 t + α t²/2.
Its error against the exact linear run-up is first order in the sweep rate: from 2 000 to 20 000 r/min
in 9 s (2 000 r/min/s), the complex 1X stays within 0.11 % (paper's gains, 1X peak near 26 000 r/min)
and 0.15 % (retuned kp 2.0, kd 1.0e-3: peak near 14 300 r/min) of scipy's DOP853 integration of the same
linear system with the PID states, after the first 20 % of the ramp; 0.055 / 0.075 % in 18 s
(``exact_check`` gives these figures).

A probe at angle θ reads (cos θ, sin θ)·(x, y) plus white noise; the keyphasor is an ideal step whose
rising edge sits exactly at φ ≡ 0 (mod 2π), as the project's keyphasor convention has it (or a linear ramp
centred there, ``kp_rise_deg``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

SENSITIVITY = 20_000.0  # V/m
ZERO_GAP = 2.5  # V
KP_LOW, KP_HIGH = 0.0, 5.0  # V
KEY_WIDTH_DEG = 30.0


@dataclass(frozen=True)
class Loop:
    """The values the closed form needs [SI], read off a Params object (values only, no model code)."""

    mass: float  # rotor mass m [kg]
    kxx: float  # K_xx [N/m], by hand
    kix: float  # K_ix [N/A], by hand
    gags: float  # G_A G_S [A/m]
    kp: float
    ki: float  # [1/s]
    kd: float  # [s]
    tau_d: float  # [s]
    gravity: tuple  # (g_x, g_y) magnitudes towards −x, −y [m/s²]
    delay: float = 0.0  # pure loop delay T [s]
    amplifier_bandwidth: float = 0.0  # first-order current amplifier, -3 dB [Hz] (0: ideal)

    @classmethod
    def from_params(cls, params, *, delay: float = 0.0, amplifier_bandwidth: float = 0.0, **gains) -> "Loop":
        a = params.amb
        kxx = a.mu0 * a.pole_area * a.coil_turns**2 * a.bias_current**2 / a.air_gap**3
        kix = a.mu0 * a.pole_area * a.coil_turns**2 * a.bias_current / a.air_gap**2
        g = params.rotor.gravity  # signed vector in the model (pulls towards −x, −y)
        values = dict(kp=a.kp, ki=a.ki, kd=a.kd, tau_d=a.tau_d)
        values.update(gains)
        return cls(mass=params.rotor.mass, kxx=kxx, kix=kix, gags=a.amplifier_gain * a.sensor_gain,
                   gravity=(abs(g[0]), abs(g[1])), delay=delay, amplifier_bandwidth=amplifier_bandwidth, **values)

    def pid(self, s):
        s = np.asarray(s, dtype=complex)
        return self.kp + self.ki / s + self.kd * s / (1.0 + self.tau_d * s)

    def response(self, omega):
        """X(ω): complex 1X displacement per metre of unbalance eccentricity [-] (module docstring)."""
        w = np.asarray(omega, dtype=float)
        s = 1j * w
        ctrl = 2.0 * self.kix * self.gags * self.pid(s) * np.exp(-s * self.delay)
        if self.amplifier_bandwidth > 0:
            ctrl = ctrl / (1.0 + s / (2.0 * math.pi * self.amplifier_bandwidth))
        return self.mass * w**2 / (-self.mass * w**2 - 2.0 * self.kxx + ctrl)

    def sag(self, omega, law: str):
        """Static position (x, y) [m]: eq. 5 sags by m g / (2 K(ω)) (K < 0); a PID law with an integrator
        (ki > 0) holds it at zero; without one the static stiffness is 2 (K_ix G_A G_S kp − K_xx)."""
        w = np.asarray(omega, dtype=float)
        if law == "stiffness_damping":
            k2 = 2.0 * (self.kxx - self.gags * self.kix * self.pid(1j * w).real)  # 2 K(ω) < 0
        elif self.ki == 0.0:
            k2 = 2.0 * (self.kxx - self.gags * self.kix * self.kp) + 0.0 * w
        else:
            return 0.0 * w, 0.0 * w
        return self.mass * self.gravity[0] / k2, self.mass * self.gravity[1] / k2


def rig_text(angles_deg=(0.0, 90.0), channels=None) -> str:
    """A rig file for the recording: four probes at ``angles_deg`` (x, y) per plane and the keyphasor."""
    channels = channels or {f"{pl}_{ax}": f"Displacement/{pl}_{ax}" for pl in ("left", "right") for ax in "xy"}
    lines = ['name = "closed-form test rig"', "", "[keyphasor]", 'channel = "Keyphasor/kp"',
             'threshold = { value = 2.5, unit = "V" }', 'hysteresis = { value = 0.5, unit = "V" }', 'edge = "rising"']
    for plane in ("left", "right"):
        for axis, ang in zip(("x", "y"), angles_deg):
            lines += ["", "[[probe]]", f'channel = "{channels[f"{plane}_{axis}"]}"', f'plane = "{plane}"',
                      f'axis = "{axis}"', f'angle = {{ value = {ang:g}, unit = "deg" }}',
                      f'sensitivity = {{ value = {SENSITIVITY:g}, unit = "V/m" }}',
                      f'zero_gap_voltage = {{ value = {ZERO_GAP:g}, unit = "V" }}', "sign = 1"]
    return "\n".join(lines) + "\n"


def speed_ramp(t, rpm0: float, rpm1: float, duration: float, phi0: float = 0.0):
    """ω(t) [rad/s] and φ(t) [rad] of a linear ramp from rpm0 to rpm1 over ``duration`` [s]."""
    w0, w1 = rpm0 * math.pi / 30.0, rpm1 * math.pi / 30.0
    alpha = (w1 - w0) / duration if duration > 0 else 0.0
    return w0 + alpha * t, phi0 + w0 * t + 0.5 * alpha * t**2


def motion(t, loop: Loop, *, rpm0: float, rpm1: float, e_r: float, beta: float, law: str, phi0: float = 0.0):
    """Centre displacement x(t), y(t) [m] and shaft angle φ(t) [rad] of the quasi-steady closed form."""
    duration = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    omega, phi = speed_ramp(t - t[0], rpm0, rpm1, duration, phi0)
    z = e_r * loop.response(omega) * np.exp(1j * (phi + beta))
    sx, sy = loop.sag(omega, law)
    return z.real + sx, z.imag + sy, phi


def keyphasor_volts(phi, rng, noise: float = 2e-3, rise_deg: float = 0.0):
    """A keyphasor pulse high for ``KEY_WIDTH_DEG`` from φ ≡ 0 on [V]: an ideal step, or with ``rise_deg`` > 0 a
    rising edge that is a linear ramp of that many degrees of shaft angle centred on φ ≡ 0 (its half-height
    crossing exactly at the mark)."""
    ang = np.mod(phi, 2 * math.pi)
    if rise_deg > 0:
        centred = np.where(ang > math.pi, ang - 2 * math.pi, ang)  # (−π, π], 0 at the mark
        rise = math.radians(rise_deg)
        level = np.clip((centred + 0.5 * rise) / rise, 0.0, 1.0) * (centred < math.radians(KEY_WIDTH_DEG))
    else:
        level = (ang < math.radians(KEY_WIDTH_DEG)).astype(float)
    return KP_LOW + (KP_HIGH - KP_LOW) * level + rng.normal(0.0, noise, len(phi))


def raw_record(loop: Loop, *, rpm0: float, rpm1: float | None = None, duration: float, sample_rate: float,
               e_r: float, beta: float, seed: int = 0, noise: float = 0.2e-6, law: str = "pid",
               angles_deg=(0.0, 90.0), phi0: float = 0.0, kp_rise_deg: float = 0.0) -> xr.Dataset:
    """Raw volts (four probes and a keyphasor) of one seeded closed-form recording; steady when ``rpm1`` is
    None; the keyphasor a step, or an edge ``kp_rise_deg`` of shaft angle wide (:func:`keyphasor_volts`).
    Truth in the attrs: ``truth_e_r`` [m], ``truth_beta`` [rad], gains and delay."""
    rng = np.random.default_rng(seed)
    rpm1 = rpm0 if rpm1 is None else rpm1
    n = int(round(duration * sample_rate)) + 1
    t = np.arange(n) / sample_rate
    x, y, phi = motion(t, loop, rpm0=rpm0, rpm1=rpm1, e_r=e_r, beta=beta, law=law, phi0=phi0)
    data = {}
    for plane in ("left", "right"):
        for axis, ang in zip(("x", "y"), angles_deg):
            th = math.radians(ang)
            d = math.cos(th) * x + math.sin(th) * y + rng.normal(0.0, noise, n)
            data[f"Displacement.{plane}_{axis}"] = ("time", ZERO_GAP + SENSITIVITY * d,
                                                    {"units": "V", "original_name": f"Displacement/{plane}_{axis}",
                                                     "sample_rate": sample_rate})
    data["Keyphasor.kp"] = ("time", keyphasor_volts(phi, rng, rise_deg=kp_rise_deg),
                            {"units": "V", "original_name": "Keyphasor/kp", "sample_rate": sample_rate})
    ds = xr.Dataset(data, coords={"time": ("time", t, {"units": "s"})})
    kind = f"run-up {rpm0:g} to {rpm1:g} r/min over {duration:g} s" if rpm1 != rpm0 else f"steady {rpm0:g} r/min"
    ds.attrs.update({
        "format": "synthetic", "file_status": "complete",
        "synthetic": (f"yes: closed-form test recording (tests/closed_form_runup.py), {kind}, quasi-steady 1X of "
                      f"the cylindrical mode on a linear PID loop (kp {loop.kp:g}, ki {loop.ki:g}, kd {loop.kd:g}, "
                      f"delay {loop.delay:g} s, amplifier {loop.amplifier_bandwidth:g} Hz), not made by the "
                      "project's emulator"),
        "description": "closed-form test recording", "truth_e_r": e_r, "truth_beta": beta,
        "truth_kp": loop.kp, "truth_ki": loop.ki, "truth_kd": loop.kd, "truth_delay": loop.delay,
        "truth_amplifier_bandwidth": loop.amplifier_bandwidth})
    return ds


def write_record(folder: Path, name: str, ds: xr.Dataset, angles_deg=(0.0, 90.0)) -> Path:
    """Write ``ds`` as ``folder/name.tdms`` with its rig file ``folder/name.rig.toml`` beside it."""
    from amb_validate.export import write_tdms

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.tdms"
    write_tdms(ds, path, overwrite=True)
    (folder / f"{name}.rig.toml").write_text(rig_text(angles_deg), encoding="utf-8")
    return path


def peak_rpm(loop: Loop, rpm_lo: float = 1000.0, rpm_hi: float = 30000.0, step: float = 1.0) -> float:
    """Speed of the largest |X| on a grid [r/min] (the closed form's 1X peak)."""
    rpm = np.arange(rpm_lo, rpm_hi + step, step)
    return float(rpm[np.argmax(np.abs(loop.response(rpm * math.pi / 30.0)))])


def exact_check(loop: Loop, *, rpm0: float, rpm1: float, duration: float, skip: float = 0.2) -> float:
    """Largest relative difference of the complex 1X response between the quasi-steady closed form and
    scipy's integration of the same linear system (both axes, PID states, no delay) after the first
    ``skip`` of the ramp (the start transient from rest) [-].  The check behind the module docstring's
    figure; not used as any test's reference."""
    from scipy.integrate import solve_ivp

    if loop.delay:
        raise ValueError("exact_check integrates the loop without delay")
    m, tau = loop.mass, loop.tau_d

    def rhs(t, y):
        omega, phi = speed_ramp(np.asarray(t), rpm0, rpm1, duration)
        out = []
        for axis, force_dir in ((0, math.cos(phi)), (4, math.sin(phi))):
            x, v, integ, filt = y[axis:axis + 4]  # filt: w with kd s/(1+τs) x = kd (x − w)/τ
            u = loop.kp * x + loop.ki * integ + loop.kd * (x - filt) / tau
            force = 2.0 * (loop.kxx * x - loop.kix * loop.gags * u) + m * omega**2 * force_dir
            out += [v, force / m, x, (x - filt) / tau]
        return out

    t = np.linspace(0.0, duration, 20001)
    sol = solve_ivp(rhs, (0.0, duration), [0.0] * 8, t_eval=t, rtol=1e-10, atol=1e-14, method="DOP853")
    omega, phi = speed_ramp(t, rpm0, rpm1, duration)
    z = (sol.y[0] + 1j * sol.y[4]) * np.exp(-1j * phi)  # = X(ω(t)) when quasi-steady holds
    keep = t > skip * duration
    return float(np.max(np.abs(z[keep] / loop.response(omega[keep]) - 1.0)))
