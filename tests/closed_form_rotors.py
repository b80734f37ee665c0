"""Closed-form recordings of rotors other than the paper's, written as a user's files: a parameter file
(the bundled paper.toml with the rotor's values replaced, as a user makes one), probe volts and a keyphasor
in a TDMS file with the user's own channel names, and a rig file.  Generalises
``tests/closed_form_records.py`` (the paper's rotor) to any rotor: nothing here calls the simulator, the
filter or the package's equations.

The reference: eq. 5's law (bearing force K(ω) x + C(ω) ẋ per bearing, both bearings alike, sensed at the
sensor planes) on a symmetric rigid rotor with a static unbalance at its centre of mass.  The rotor moves in
its cylindrical mode only (every plane alike), each axis a one-degree-of-freedom oscillator

    m ẍ − 2C ẋ − 2K x = m e ω² cos(φ + β) − m g_x,    the same for y with sin(φ + β) and g_y,

with K and C written out here by hand from the paper's eqs. 2-5 (kx = μ0 A N² I0²/x0³, ki = μ0 A N² I0/x0²,
G = G_A G_S, G_PID(jω) = kp + ki/(jω) + kd jω/(1 + jω τd)):

    K = kx − G ki Re G_PID(jω),    C = −G ki Im G_PID(jω) / ω,

so that the steady state is X = m e ω² / (−m ω² − 2K − j 2C ω) (complex amplitude of e^{j(φ+β)}), the sag
is −m g/(−2K) along each gravity component (K < 0: towards −x, −y), and the free part decays as
e^{−σ t}(A cos ω_d t + B sin ω_d t) with σ = −C/m, ω_d = sqrt(−2K/m − σ²).  A probe at angle θ reads
(cos θ, sin θ)·(x, y) plus white noise, as volts ``zero_gap + sensitivity · d``; the keyphasor is a 0/5 V
pulse whose rising edge sits exactly at φ ≡ 0.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

MU0 = 4e-7 * math.pi
PAPER_TOML = Path(__file__).resolve().parents[1] / "amb_validate" / "model" / "paper.toml"


@dataclass(frozen=True)
class Rotor:
    """A rotor and its bearings, SI units; the AMB gains are the paper's unless given.  ``pole_area`` scales
    the bearing with the rotor (K and C scale with it: a heavier rotor needs larger poles)."""

    name: str
    mass: float  # [kg]
    transverse_moment: float  # [kg m^2]
    polar_moment: float  # [kg m^2]
    journal_radius: float  # [m]
    bearing_half_span: float  # [m]
    sensor_half_span: float  # [m]
    block_half_span: float  # [m]
    rpm: float  # running speed [r/min]
    eccentricity: float = 10e-6  # the parameter file's unbalance (a prior's scale, not the truth) [m]
    gravity: tuple = (0.0, 9.81)  # gravity components towards -x, -y [m/s^2]
    pole_area: float = 1.96e-4  # [m^2]
    bias_current: float = 2.0  # [A]
    coil_turns: float = 130.0
    air_gap: float = 0.25e-3  # [m]
    kp: float = 2.3
    ki_gain: float = 10.0  # [1/s]
    kd: float = 1.4e-3  # [s]
    tau_d: float = 7e-5  # [s]
    amplifier_gain: float = 0.4  # [A/V]
    sensor_gain: float = 20000.0  # [V/m] (the AMB's own sensors, not the measuring probes)
    backup_clearance: float = 0.125e-3  # [m]
    hole_pitch_radius: float = 20e-3  # [m]
    extra: dict = field(default_factory=dict)

    # --- eq. 5 by hand ---------------------------------------------------------------------------
    def stiffness_damping(self) -> tuple[float, float]:
        """(K [N/m], C [N s/m]) of eq. 5 at the running speed (module docstring)."""
        w = self.omega
        kx = MU0 * self.pole_area * self.coil_turns**2 * self.bias_current**2 / self.air_gap**3
        ki = MU0 * self.pole_area * self.coil_turns**2 * self.bias_current / self.air_gap**2
        g = self.amplifier_gain * self.sensor_gain
        g_pid = self.kp + self.ki_gain / (1j * w) + self.kd * 1j * w / (1 + 1j * w * self.tau_d)
        return kx - g * ki * g_pid.real, -g * ki * g_pid.imag / w

    @property
    def omega(self) -> float:
        return self.rpm * math.pi / 30.0

    def steady_amplitude(self, e: float) -> complex:
        """X [m], complex amplitude of e^{j(φ+β)} of the centre (every plane) for an unbalance e [m]."""
        k, c = self.stiffness_damping()
        w = self.omega
        return self.mass * e * w**2 / (-self.mass * w**2 - 2 * k - 2j * c * w)

    def sag(self) -> np.ndarray:
        """Static (x, y) [m] under gravity (towards −x, −y)."""
        k, _ = self.stiffness_damping()
        return self.mass * np.array([-self.gravity[0], -self.gravity[1]]) / (-2 * k)


#: the issue 22 rotor: 4.9 kg, bearing half span 180 mm (the paper's plausible range is 60-150 mm)
USER_ROTOR = Rotor("user 4.9 kg", mass=4.9, transverse_moment=0.102, polar_moment=1.53e-3, journal_radius=12e-3,
                   bearing_half_span=0.180, sensor_half_span=0.200, block_half_span=0.230, rpm=5400.0)
#: rotors of the identification tests: the paper's bearing scaled with the mass (pole area)
SMALL_ROTOR = Rotor("0.5 kg spindle", mass=0.5, transverse_moment=2.6e-3, polar_moment=5e-5, journal_radius=5e-3,
                    bearing_half_span=0.05, sensor_half_span=0.06, block_half_span=0.07, rpm=12000.0,
                    pole_area=0.49e-4, eccentricity=5e-6)
MEDIUM_ROTOR = Rotor("10 kg", mass=10.0, transverse_moment=0.3, polar_moment=5e-3, journal_radius=15e-3,
                     bearing_half_span=0.2, sensor_half_span=0.22, block_half_span=0.25, rpm=6000.0, eccentricity=10e-6)
LARGE_ROTOR = Rotor("200 kg", mass=200.0, transverse_moment=40.0, polar_moment=2.0, journal_radius=60e-3,
                    bearing_half_span=0.6, sensor_half_span=0.65, block_half_span=0.7, rpm=3000.0,
                    pole_area=1.96e-2, eccentricity=20e-6, backup_clearance=0.2e-3, hole_pitch_radius=100e-3)


# --- the user's files --------------------------------------------------------------------------------

def _set_value(text: str, section: str, key: str, value) -> str:
    """``key = { value = X, ...`` in [section], or ``value = X`` in [assumed.key], replaced by ``value``."""
    if section == "assumed":
        pattern = rf"(\[assumed\.{key}\]\nvalue = )[^\n]+"
        new, n = re.subn(pattern, lambda m: m.group(1) + repr(value), text, count=1)
    else:
        start = text.index(f"[{section}]\n")
        head, body = text[:start], text[start:]
        new_body, n = re.subn(rf"^({key} = \{{ value = )[^,]+", lambda m: m.group(1) + repr(value), body, count=1,
                              flags=re.M)
        new = head + new_body
    assert n == 1, (section, key)
    return new


def params_text(rotor: Rotor, force_law: str = "stiffness_damping") -> str:
    """The bundled paper.toml with this rotor's values (units as the file writes them: mm, kg mm², g)."""
    text = PAPER_TOML.read_text(encoding="utf-8")
    values = {
        ("table1", "pole_area"): rotor.pole_area, ("table1", "bias_current"): rotor.bias_current,
        ("table1", "coil_turns"): rotor.coil_turns, ("table1", "kp"): rotor.kp, ("table1", "ki"): rotor.ki_gain,
        ("table1", "kd"): rotor.kd, ("table1", "tau_d"): rotor.tau_d, ("table1", "air_gap"): rotor.air_gap * 1e3,
        ("table2", "rotor_mass"): rotor.mass, ("table2", "transverse_moment"): rotor.transverse_moment * 1e6,
        ("table2", "polar_moment"): rotor.polar_moment * 1e6, ("table2", "journal_radius"): rotor.journal_radius * 1e3,
        ("table2", "unbalance_eccentricity"): rotor.eccentricity * 1e3,
        ("table2", "gravity_x"): rotor.gravity[0], ("table2", "gravity_y"): rotor.gravity[1],
        ("text", "speed"): rotor.rpm, ("text", "amplifier_gain"): rotor.amplifier_gain,
        ("text", "sensor_gain"): rotor.sensor_gain,
        ("assumed", "bearing_half_span"): rotor.bearing_half_span * 1e3,
        ("assumed", "sensor_half_span"): rotor.sensor_half_span * 1e3,
        ("assumed", "block_half_span"): rotor.block_half_span * 1e3,
        ("assumed", "hole_pitch_radius"): rotor.hole_pitch_radius * 1e3,
        ("assumed", "backup_clearance"): rotor.backup_clearance * 1e3,
    }
    for (section, key), value in values.items():
        text = _set_value(text, section, key, float(value))
    text = re.sub(r'^amb_force_law = "[a-z_]+"', f'amb_force_law = "{force_law}"', text, count=1, flags=re.M)
    return f"# Parameter file of the {rotor.name} rotor (paper.toml with its values replaced)\n" + text


@dataclass(frozen=True)
class ProbeChain:
    """The measuring chain: channel names as the file has them, probe angles [deg], sensitivity [V/m],
    zero-gap voltage [V]; the keyphasor a 0/5 V pulse (rising edge at φ = 0)."""

    channels: tuple = ("Data/Ch0", "Data/Ch1", "Data/Ch2", "Data/Ch3")  # left x, left y, right x, right y
    keyphasor: str = "Data/Tach"
    angles_deg: tuple = (30.0, 120.0)
    sensitivity: float = 7874.0  # API 670: 200 mV/mil = 7.874 mV/µm
    zero_gap: float = -10.0  # API 670 proximitors sit near -10 V
    noise: float = 0.2e-6  # [m RMS per probe]


API670 = ProbeChain()


def rig_text(chain: ProbeChain = API670, *, model: str = "", input_range: float = 10.4) -> str:
    """A rig file for ``chain`` (a ``[model]`` section's text appended if given)."""
    lines = ['name = "closed-form test rig (API 670 probes)"', "", "[daq]", 'model = "NI-9215"',
             f'input_range = {{ value = {input_range:g}, unit = "V" }}', "adc_bits = 16", "",
             "[keyphasor]", f'channel = "{chain.keyphasor}"', 'threshold = { value = 2.5, unit = "V" }',
             'hysteresis = { value = 0.5, unit = "V" }', 'edge = "rising"']
    slots = [("left", "x"), ("left", "y"), ("right", "x"), ("right", "y")]
    for channel, (plane, axis) in zip(chain.channels, slots):
        angle = chain.angles_deg[0 if axis == "x" else 1]
        lines += ["", "[[probe]]", f'channel = "{channel}"', f'plane = "{plane}"', f'axis = "{axis}"',
                  f'angle = {{ value = {angle:g}, unit = "deg" }}',
                  f'sensitivity = {{ value = {chain.sensitivity * 1e-3:g}, unit = "mV/um" }}',
                  f'zero_gap_voltage = {{ value = {chain.zero_gap:g}, unit = "V" }}', "sign = 1"]
    return "\n".join(lines) + "\n" + (("\n" + model.strip() + "\n") if model else "")


def volts(rotor: Rotor, chain: ProbeChain = API670, *, seed: int, e: float, beta: float, duration: float,
          sample_rate: float, free_um: float = 2.0, runout_um: dict | None = None) -> tuple[np.ndarray, dict, dict]:
    """(time [s], {channel: volts}, truth) of one seeded closed-form recording (module docstring).
    ``runout_um``: {order: amplitude [µm]} of probe runout (a shaft surface or electrical pattern each probe
    reads at that order of the shaft angle, seeded phases): what no rotor model has."""
    rng = np.random.default_rng(seed)
    n = int(round(duration * sample_rate)) + 1
    t = np.arange(n) / sample_rate
    phi0 = float(rng.uniform(0.0, 2 * math.pi))
    phi = rotor.omega * t + phi0
    k, c = rotor.stiffness_damping()
    sigma = -c / rotor.mass
    wd = math.sqrt(-2 * k / rotor.mass - sigma**2)
    free = rng.normal(0.0, free_um * 1e-6, size=(2, 2))
    decay = np.exp(-sigma * t)
    steady = rotor.steady_amplitude(e) * np.exp(1j * (phi + beta))
    sag = rotor.sag()
    x = steady.real + sag[0] + decay * (free[0, 0] * np.cos(wd * t) + free[0, 1] * np.sin(wd * t))
    y = steady.imag + sag[1] + decay * (free[1, 0] * np.cos(wd * t) + free[1, 1] * np.sin(wd * t))
    out = {}
    for i, channel in enumerate(chain.channels):
        theta = math.radians(chain.angles_deg[i % 2])
        d = math.cos(theta) * x + math.sin(theta) * y + rng.normal(0.0, chain.noise, n)
        for order, amplitude in (runout_um or {}).items():
            d = d + amplitude * 1e-6 * np.cos(order * phi + rng.uniform(0.0, 2 * math.pi))
        out[channel] = chain.zero_gap + chain.sensitivity * d
    ang = np.mod(phi, 2 * math.pi)
    out[chain.keyphasor] = np.where(ang < math.radians(30.0), 5.0, 0.0) + rng.normal(0.0, 2e-3, n)
    one_x = rotor.steady_amplitude(e)
    truth = {"e": e, "beta": beta, "omega": rotor.omega, "one_x_m": abs(one_x), "sag_m": sag.tolist(),
             "rpm": rotor.rpm, "phi0": phi0}
    return t, out, truth


def write_tdms(path: Path, t: np.ndarray, channels: dict) -> Path:
    """The channels as float64 volts in a TDMS file (nptdms: a writer of its own, not the package's export);
    group and channel names from ``"Group/Channel"``, each with its unit and time step."""
    from nptdms import ChannelObject, RootObject, TdmsWriter

    dt = float(t[1] - t[0])
    objects = [RootObject(properties={"name": "closed-form recording"})]
    for name, values in channels.items():
        group, channel = name.split("/", 1)
        objects.append(ChannelObject(group, channel, np.asarray(values, dtype=np.float64),
                                     properties={"unit_string": "V", "wf_increment": dt, "wf_start_offset": 0.0}))
    with TdmsWriter(str(path)) as writer:
        writer.write_segment(objects)
    return path


def user_recording(folder, rotor: Rotor = USER_ROTOR, chain: ProbeChain = API670, *, seed: int = 22,
                   e: float = 15e-6, beta_deg: float = 300.0, duration: float = 1.0, sample_rate: float = 10000.0,
                   name: str = "run", runout_um: dict | None = None):
    """A user's folder: ``run.tdms`` (Ch0..Ch3, Tach), ``rotor.toml`` (their parameter file); returns
    (recording path, parameter file path, truth)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    t, channels, truth = volts(rotor, chain, seed=seed, e=e, beta=math.radians(beta_deg), duration=duration,
                               sample_rate=sample_rate, runout_um=runout_um)
    rec = write_tdms(folder / f"{name}.tdms", t, channels)
    params = folder / "rotor.toml"
    params.write_text(params_text(rotor), encoding="utf-8")
    return rec, params, truth


def with_values(rotor: Rotor, **changes) -> Rotor:
    return replace(rotor, **changes)
