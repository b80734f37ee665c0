"""Rig emulator: synthetic recordings made of the simulated rotor plus an emulated measurement chain.

The project has no real rig.  This module makes recordings that look like what the paper's rig (20 mV/µm
displacement probes, NI-9215 boards, LabVIEW/DAQmx) would log, so that the whole chain read → calibrate →
compare can be exercised on files whose true displacement is known.  Everything the emulator adds is
written into the file's properties, and every file says it is synthetic.

Chain (applied in this order, per sample)
-----------------------------------------
1. **Shaft displacement** ``r = (x, y)`` per sensor plane [m] (rotor frame, DESIGN.md): from the
   simulator (:func:`emulate`) or from any displacement Dataset (:func:`emulate_from_displacement`).
2. **Speed** (optional): :func:`emulate` simulates the model through a speed profile
   (:class:`amb_validate.model.speed_profile.SpeedProfile`, e.g. a run-up), so the unbalance force, the
   gyroscopic terms and the bearing coefficients follow ω(t) exactly as the simulator defines them; a
   ``drift_rpm_per_s`` there is the ramp ``ω(t) = ω0 + α (t − T/2)`` (mean ω0 over the record of length
   T).  :func:`emulate_from_displacement`, which is given a fixed shaft motion, can only emulate a drift
   by a quasi-static *time warp*: the shaft angle ``φ(t) = φ0 + ω0 t + α (t² − T t)/2`` and every
   signal read at ``τ(t) = (φ(t) − φ0)/ω0`` (cubic spline).  That keeps the synchronous response locked
   to the shaft angle, but it also scales the frequencies of the non-synchronous content (transients,
   impacts, natural modes) by ω(t)/ω0 and it does not change the unbalance force (∝ ω²) or the AMB's
   speed dependence: valid only for small relative drifts (|α|T/ω0 ≪ 1; a warning is given above 5 %).
3. **Probes**: probe k of a plane points along ``u_k = (cos θ_k, sin θ_k)`` and reads the projection
   ``d_k = u_k · r``.  Output (eq. 1 of the paper: ``v_s = (0.5 x0 + x1) G_S = 2.5 V + G_S x1``)::

       V_k = zero_gap_voltage + sign · sensitivity · d_k + n_k,     n_k ~ N(0, (sensitivity·probe_noise)²)

   ``sign = +1``: the voltage rises as the shaft moves along ``u_k`` (the calibration's ``sign`` field,
   see :mod:`amb_validate.calibration`).  Defaults: 2.5 V, 20 mV/µm, probes at +45° and −45°
   (``data/rigs/example_rig.toml``), 0.2 µm RMS white noise.
4. **Keyphasor**: once per revolution, a trapezoid in shaft angle: ``keyphasor_low`` baseline, pulse of
   ``keyphasor_high``, linear edges ``keyphasor_rise`` wide (in shaft angle).  The *middle of the rising
   edge* is at φ ≡ 0 (mod 2π), so a threshold at the midpoint of low and high fires exactly at φ ≡ 0
   (DESIGN.md); the falling edge's middle is ``keyphasor_width`` later.  Plus white noise.
5. **Board** (NI-9215, ±10.4 V, 16 bit): optional extra white noise (``electrical_noise``), then
   ``code = round(V / slope)`` clipped to [−32768, 32767], ``slope = input_range / 32767`` V per code
   (10.4/32767 = 317.4 µV: full scale ±10.4 V, as the NI-9215's typical measurement range).  The Dataset
   holds ``code · slope`` [V]; the TDMS file holds the int16 codes with the NI linear scaling.

Noise and quantisation figures
------------------------------
One code is 317.4 µV = 15.9 nm of displacement at 20 mV/µm; rounding adds ``LSB/√12`` = 4.6 nm RMS and at
most LSB/2 = 7.9 nm per sample.  With the default 0.2 µm probe noise the recovered displacement has
sqrt(0.2² + 0.0046²) µm ≈ 0.2 µm RMS white noise per probe, and per rotor axis as well (the ±45° pair is
orthonormal, so the rotation keeps the noise level).  :func:`noise_figures` computes these for any chain.
"""

from __future__ import annotations

import dataclasses
import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from amb_validate.errors import DataQualityWarning, InputError
from amb_validate.io.names import variable_name

__all__ = [
    "SensorChain",
    "emulate",
    "emulate_from_displacement",
    "drift_time_warp",
    "keyphasor_waveform",
    "quantise",
    "noise_figures",
    "rig_file_text",
    "write_rig_file",
    "DEFAULT_SAMPLE_RATE",
    "DEFAULT_START_TIME",
    "DEFAULT_OPTIONS",
]

#: NI-9215 default sample rate used by the emulator [Hz]
DEFAULT_SAMPLE_RATE = 20_000.0
#: fixed nominal acquisition start written as wf_start_time (a fixed value keeps files reproducible)
DEFAULT_START_TIME = "2026-01-01T00:00:00Z"
#: the emulator reads the model with more fidelity than the reference: time-domain PID, nonlinear magnet
DEFAULT_OPTIONS = {"amb_force_law": "pid_nonlinear"}
#: relative speed change over the record above which the time-warp drift model is warned about
_DRIFT_WARN_FRACTION = 0.05
#: the sensor planes, in the order of DESIGN.md
_PLANES = ("left", "right")
_SLOTS = ("x", "y")


@dataclass(frozen=True)
class SensorChain:
    """The emulated measurement chain (SI units).  Defaults: the paper's rig as far as it is described.

    Attributes
    ----------
    sensitivity : float
        Probe sensitivity G_S [V/m] (paper: 20 mV/µm = 2e4 V/m).
    zero_gap_voltage : float
        Probe output with the shaft centred [V] (paper eq. 1: 2.5 V).
    sign : int
        +1: the output rises as the shaft moves along the probe direction (paper eq. 1), −1: it falls.
    probe_angles : tuple of float
        Directions of the two probes of each plane (slots "x" and "y") from the rotor +x axis towards +y
        [rad]; default +45° and −45° (as ``data/rigs/example_rig.toml``).
    probe_noise : float
        White noise of each probe, as displacement [m RMS] (default 0.2 µm).
    electrical_noise : float
        Extra white noise at the board input of every channel [V RMS] (default 0: not specified by the
        paper; the probe noise dominates).
    keyphasor_low, keyphasor_high : float
        Keyphasor baseline and pulse level [V] (0 V / 5 V).
    keyphasor_width : float
        Shaft angle from the middle of the rising edge to the middle of the falling edge [rad] (30°).
    keyphasor_rise : float
        Width of each edge in shaft angle [rad] (10°: ≈ 2.8 samples at 12 000 r/min and 20 kS/s; the
        event is interpolated exactly only if half the edge spans at least one sample).
    keyphasor_noise : float
        White noise on the keyphasor [V RMS] (5 mV).
    input_range : float
        Board input range ±value [V] (NI-9215: 10.4 V); beyond it the codes clip.
    adc_bits : int
        Converter resolution (16).
    probe_group : str
        TDMS group of the probe channels; channels are ``"<group>/<plane>_<slot>"``.
    keyphasor_channel : str
        Keyphasor channel name ``"<group>/<channel>"``.
    device : str
        DAQmx device name used for the ``physical_channel`` property (cosmetic).
    """

    sensitivity: float = 2.0e4
    zero_gap_voltage: float = 2.5
    sign: int = 1
    probe_angles: tuple[float, float] = (math.radians(45.0), math.radians(-45.0))
    probe_noise: float = 0.2e-6
    electrical_noise: float = 0.0
    keyphasor_low: float = 0.0
    keyphasor_high: float = 5.0
    keyphasor_width: float = math.radians(30.0)
    keyphasor_rise: float = math.radians(10.0)
    keyphasor_noise: float = 5e-3
    input_range: float = 10.4
    adc_bits: int = 16
    probe_group: str = "Displacement"
    keyphasor_channel: str = "Keyphasor/kp"
    device: str = "cDAQ1Mod1"

    def __post_init__(self):
        def bad(field, why):
            raise InputError(f"SensorChain.{field}: {why}, got {getattr(self, field)!r}")

        if not (self.sensitivity > 0 and math.isfinite(self.sensitivity)):
            bad("sensitivity", "must be a positive number of V/m")
        if self.sign not in (1, -1) or isinstance(self.sign, bool):
            bad("sign", "must be +1 or -1")
        if len(self.probe_angles) != 2 or abs(math.sin(self.probe_angles[1] - self.probe_angles[0])) < 1e-6:
            bad("probe_angles", "must be two non-parallel directions [rad]")
        for name in ("probe_noise", "electrical_noise", "keyphasor_noise"):
            if not (getattr(self, name) >= 0 and math.isfinite(getattr(self, name))):
                bad(name, "must be >= 0")
        if not self.input_range > 0:
            bad("input_range", "must be > 0")
        if not (isinstance(self.adc_bits, int) and 2 <= self.adc_bits <= 16):
            bad("adc_bits", "must be an integer in 2..16 (codes are stored as int16)")
        if not self.keyphasor_high > self.keyphasor_low:
            bad("keyphasor_high", "must exceed keyphasor_low")
        if not (0 < self.keyphasor_rise and self.keyphasor_rise <= self.keyphasor_width
                and self.keyphasor_width + self.keyphasor_rise < math.pi):
            bad("keyphasor_width", "need 0 < keyphasor_rise <= keyphasor_width and width + rise < 180°")
        if "/" not in self.keyphasor_channel:
            bad("keyphasor_channel", "must be '<group>/<channel>'")

    @property
    def code_slope(self) -> float:
        """Volts per converter code [V]: input_range / (2**(bits-1) - 1)."""
        return self.input_range / (2 ** (self.adc_bits - 1) - 1)

    @property
    def code_limits(self) -> tuple[int, int]:
        """Smallest and largest converter code."""
        return -(2 ** (self.adc_bits - 1)), 2 ** (self.adc_bits - 1) - 1

    def probe_channel(self, plane: str, slot: str) -> str:
        """Channel name of the probe in (plane, slot)."""
        return f"{self.probe_group}/{plane}_{slot}"

    def probe_angle(self, slot: str) -> float:
        """Direction of the probe in ``slot`` [rad]."""
        return self.probe_angles[_SLOTS.index(slot)]

    def replace(self, **changes) -> "SensorChain":
        """A modified copy."""
        return dataclasses.replace(self, **changes)

    def to_json(self) -> str:
        """The chain in SI units (angles also in degrees) as a JSON string, for the file properties."""
        doc = dataclasses.asdict(self)
        doc["probe_angles"] = list(self.probe_angles)
        doc["probe_angles_deg"] = [_clean_number(math.degrees(a)) for a in self.probe_angles]
        doc["keyphasor_width_deg"] = _clean_number(math.degrees(self.keyphasor_width))
        doc["keyphasor_rise_deg"] = _clean_number(math.degrees(self.keyphasor_rise))
        doc["code_slope_V"] = self.code_slope
        doc["units"] = ("sensitivity V/m; voltages, noise of electrical/keyphasor V (RMS); probe_noise m RMS; "
                        "angles rad")
        return json.dumps(doc, sort_keys=True)


# --- pieces of the chain ---------------------------------------------------------------------------


def drift_time_warp(t, omega0: float, alpha: float, duration: float) -> np.ndarray:
    """Simulated time τ(t) read at record time t for a linear speed drift (see module docstring).

    Parameters
    ----------
    t : array_like
        Record times from the start of the record [s].
    omega0 : float
        Simulated (and mean recorded) speed [rad/s].
    alpha : float
        Angular acceleration of the emulated drift [rad/s²].
    duration : float
        Record length T [s]; the speed is ω0 at T/2.

    Returns
    -------
    ndarray
        ``τ = t + α (t² − T t) / (2 ω0)`` [s]: τ(0) = 0, τ(T) = T, dτ/dt = ω(t)/ω0.
    """
    t = np.asarray(t, dtype=float)
    return t + alpha * (t * t - duration * t) / (2.0 * omega0)


def keyphasor_waveform(phi, chain: SensorChain) -> np.ndarray:
    """Noise-free keyphasor voltage at shaft angles ``phi`` [rad] (trapezoid, rising-edge middle at φ ≡ 0)."""
    psi = np.mod(np.asarray(phi, dtype=float) + math.pi, 2.0 * math.pi) - math.pi  # in [-π, π)
    half = 0.5 * chain.keyphasor_rise
    up = np.clip((psi + half) / chain.keyphasor_rise, 0.0, 1.0)
    down = np.clip((chain.keyphasor_width + half - psi) / chain.keyphasor_rise, 0.0, 1.0)
    return chain.keyphasor_low + (chain.keyphasor_high - chain.keyphasor_low) * np.minimum(up, down)


def quantise(volts, chain: SensorChain) -> tuple[np.ndarray, np.ndarray]:
    """Board conversion: (int16 codes, clipped mask).  ``code = round(V/slope)`` clipped to the code range."""
    lo, hi = chain.code_limits
    exact = np.asarray(volts, dtype=float) / chain.code_slope
    codes = np.rint(exact)
    clipped = (codes < lo) | (codes > hi)
    return np.clip(codes, lo, hi).astype(np.int16), clipped


def noise_figures(chain: SensorChain) -> dict:
    """Expected noise and quantisation figures of the chain (all SI).

    Returns
    -------
    dict
        ``lsb_V`` (one code [V]), ``lsb_m`` (one code as displacement [m]), ``quantisation_rms_m``
        (LSB/√12 [m]), ``quantisation_max_m`` (LSB/2 [m]), ``probe_noise_rms_m``, ``electrical_noise_rms_m``
        (board noise as displacement), ``total_rms_per_probe_m`` (root sum of squares, [m]),
        ``rotation_gain`` (noise gain of the 2×2 rotation into x, y: 1 for orthogonal probes, [-]).
    """
    lsb_v = chain.code_slope
    lsb_m = lsb_v / chain.sensitivity
    q_rms = lsb_m / math.sqrt(12.0)
    e_m = chain.electrical_noise / chain.sensitivity
    total = math.sqrt(chain.probe_noise ** 2 + e_m ** 2 + q_rms ** 2)
    u = np.array([[math.cos(a), math.sin(a)] for a in chain.probe_angles])
    gain = float(np.sqrt(np.max(np.sum(np.linalg.inv(u) ** 2, axis=1))))
    return {
        "lsb_V": lsb_v,
        "lsb_m": lsb_m,
        "quantisation_rms_m": q_rms,
        "quantisation_max_m": 0.5 * lsb_m,
        "probe_noise_rms_m": chain.probe_noise,
        "electrical_noise_rms_m": e_m,
        "total_rms_per_probe_m": total,
        "rotation_gain": gain,
    }


# --- the emulator ----------------------------------------------------------------------------------


def emulate_from_displacement(
    ds: xr.Dataset,
    *,
    chain: SensorChain = SensorChain(),
    seed: int = 0,
    drift_rpm_per_s: float = 0.0,
    sample_rate: float | None = None,
    n_samples: int | None = None,
    speed_rpm: float | None = None,
    start_time: str = DEFAULT_START_TIME,
    provenance: dict | None = None,
) -> xr.Dataset:
    """Emulate the measurement chain on a given shaft motion: the raw channels a reader would return.

    Parameters
    ----------
    ds : xarray.Dataset
        Common data model (DESIGN.md): ``displacement(time, plane, axis)`` [m] and ``rotor_angle(time)``
        [rad] on a uniform ``time`` [s] (it need not start at 0; the record's time starts at 0).
    chain : SensorChain
        The sensor chain.
    seed : int
        Seed of :func:`numpy.random.default_rng` for all noise.
    drift_rpm_per_s : float
        Speed drift [r/min per s] emulated by the time warp of the module docstring (0: none).
    sample_rate : float, optional
        Record sample rate [Hz]; default the input's.
    n_samples : int, optional
        Record length [samples]; default: as many as the input spans.
    speed_rpm : float, optional
        Mean speed [r/min]; default ``ds.attrs["speed_rpm"]`` or the slope of ``rotor_angle``.
    start_time : str
        Acquisition start (ISO-8601 UTC), written as ``wf_start_time``.
    provenance : dict, optional
        Extra file properties (str/int/float values) to record.

    Returns
    -------
    xarray.Dataset
        Raw channels [V], float64 ``code · slope``, named as :func:`amb_validate.io.read` names the channel
        ``"<group>/<channel>"`` of the exported file (``"<group>.<channel>"``, the TDMS name in
        ``attrs["original_name"]``) on ``time`` [s]; channel attrs carry the NI linear scaling and the emulated probe's constants, Dataset attrs the file
        properties (``synthetic``, ``description``, ``emulator_chain``, ...).

    Warns
    -----
    DataQualityWarning
        Samples clipped at the board's input range; a large relative drift.
    """
    source = str(ds.attrs.get("source_file", "<displacement dataset>"))
    _check_seed_and_drift(seed, drift_rpm_per_s, source)
    time_in, disp, phi_in, planes = _check_motion(ds, source)
    rate_in = (time_in.size - 1) / (time_in[-1] - time_in[0])
    fs = float(sample_rate) if sample_rate is not None else rate_in
    if not (math.isfinite(fs) and fs > 0):
        raise InputError(f"{source}: sample_rate must be a positive number of Hz, got {sample_rate!r}")
    span = time_in[-1] - time_in[0]
    n = int(n_samples) if n_samples is not None else int(math.floor(span * fs * (1 + 1e-12))) + 1
    if n < 2 or (n - 1) / fs > span * (1 + 1e-9) + 1e-12:
        raise InputError(f"{source}: the displacement spans {span:g} s; {n} samples at {fs:g} Hz do not fit")
    t = np.arange(n) / fs
    omega0 = _mean_speed(ds, time_in, phi_in, speed_rpm, source)
    alpha = float(drift_rpm_per_s) * 2.0 * math.pi / 60.0
    duration = (n - 1) / fs

    tau = t if alpha == 0.0 else drift_time_warp(t, omega0, alpha, duration)
    if alpha != 0.0:
        _check_drift(alpha, omega0, duration, source)
    _check_keyphasor_edge(chain, omega0 + 0.5 * abs(alpha) * duration, fs, source)
    disp_rec, phi_rec = _resample(time_in - time_in[0], disp, phi_in, tau, fs, rate_in)

    rng = np.random.default_rng(seed)
    channels: dict[str, tuple[np.ndarray, dict]] = {}
    for ip, plane in enumerate(planes):
        for slot in _SLOTS:
            angle = chain.probe_angle(slot)
            d = math.cos(angle) * disp_rec[:, ip, 0] + math.sin(angle) * disp_rec[:, ip, 1]
            volts = chain.zero_gap_voltage + chain.sign * chain.sensitivity * d
            volts = volts + rng.normal(0.0, chain.sensitivity * chain.probe_noise, n) if chain.probe_noise else volts
            channels[chain.probe_channel(plane, slot)] = (volts, _probe_properties(chain, plane, slot))
    kp = keyphasor_waveform(phi_rec, chain)
    if chain.keyphasor_noise:
        kp = kp + rng.normal(0.0, chain.keyphasor_noise, n)
    channels[chain.keyphasor_channel] = (kp, _keyphasor_properties(chain))
    if "injection" in ds:  # the analyser's generator output, noise-free (drawn after every other channel's noise)
        inj = _resample(time_in - time_in[0], np.asarray(ds["injection"].transpose("time", "plane", "axis").values),
                        phi_in, tau, fs, rate_in)[0]
        for ip, plane in enumerate(planes):
            for ia, slot in enumerate(_SLOTS):
                channels[f"{INJECTION_GROUP}/{plane}_{slot}"] = (
                    chain.sensitivity * inj[:, ip, ia], _injection_properties(chain, ds, plane, slot))

    data_vars = {}
    clipped_total = {}
    for index, (name, (volts, props)) in enumerate(channels.items()):
        if chain.electrical_noise and not name.startswith(INJECTION_GROUP + "/"):
            volts = volts + rng.normal(0.0, chain.electrical_noise, n)
        codes, clipped = quantise(volts, chain)
        count = int(np.count_nonzero(clipped))
        attrs = {
            **_ni_scaling_properties(chain, name),
            **props,
            "physical_channel": f"{chain.device}/ai{index}",
            "emulator_clipped_samples": count,
            "units": "V",
            "sample_rate": fs,
            "wf_increment": 1.0 / fs,
            "wf_start_offset": 0.0,
            "wf_start_time": start_time,
            "wf_samples": n,
        }
        attrs["original_name"] = name  # the TDMS "group/channel"; the variable name is netCDF-safe (as read() names it)
        data_vars[variable_name(name)] = xr.Variable(("time",), codes.astype(float) * chain.code_slope, attrs=attrs)
        if count:
            clipped_total[name] = count
    for name, count in clipped_total.items():
        warnings.warn(f"{source}: emulated channel {name!r}: {count} of {n} samples beyond the board's "
                      f"±{chain.input_range:g} V input range were clipped", DataQualityWarning, stacklevel=2)

    rpm = float(speed_rpm) if speed_rpm is not None else omega0 * 60.0 / (2.0 * math.pi)
    attrs = _file_properties(chain, seed, drift_rpm_per_s, rpm, duration, fs, start_time, planes)
    attrs.update(provenance or {})
    attrs["start_time"] = start_time  # as a reader sets it (not written as a file property)
    coords = {"time": ("time", t, {"units": "s", "long_name": "time from the start of the record"})}
    return xr.Dataset(data_vars, coords=coords, attrs=attrs)


def emulate(
    params=None,
    *,
    rpm: float = 12000.0,
    t_end: float = 0.2,
    sample_rate: float = DEFAULT_SAMPLE_RATE,
    blocks: bool = True,
    chain: SensorChain = SensorChain(),
    seed: int = 0,
    drift_rpm_per_s: float = 0.0,
    settle: float = 0.0,
    options: dict | None = None,
    oversample: int = 4,
    start_time: str = DEFAULT_START_TIME,
    properties: dict | None = None,
    speed_profile=None,
    injection=None,
) -> xr.Dataset:
    """Simulate the rotor and emulate the rig's measurement chain: a synthetic raw recording.

    Parameters
    ----------
    params : Params, str, Path or None
        Model parameters (a :class:`~amb_validate.model.params.Params` or a TOML file; default
        the bundled ``amb_validate/model/paper.toml``).
    rpm : float
        Shaft speed [r/min] (mean speed when drifting; not used with ``speed_profile``).
    t_end : float
        Length of the record [s].
    sample_rate : float
        Board sample rate [Hz].
    blocks : bool
        Assault blocks fitted.
    chain : SensorChain
        Sensor chain.
    seed : int
        Noise seed (:func:`numpy.random.default_rng`).
    drift_rpm_per_s : float
        Speed drift [r/min per s]: the model is simulated through the ramp ω0 + α (t − T/2) (mean ``rpm``).
    settle : float
        Run-in simulated and discarded before the record starts [s] (steady state).
    options : dict, optional
        Model options on top of :data:`DEFAULT_OPTIONS` (``{"amb_force_law": "pid_nonlinear"}``).
    oversample : int
        Not used any more (the drift was a time warp of an oversampled constant-speed simulation; it is
        now simulated); kept for callers that pass it.
    start_time : str
        Nominal acquisition start (ISO-8601 UTC) for ``wf_start_time``.
    properties : dict, optional
        Extra file properties (str/int/float), e.g. the command that made the file.
    speed_profile : SpeedProfile, optional
        The shaft speed over the record, in record time (t = 0 at its first sample), e.g.
        ``SpeedProfile.ramp(2000, 20000, 0, t_end)`` for a run-up; the run-in ``settle`` before it runs
        at the profile's first speed.  Replaces ``rpm``; not together with ``drift_rpm_per_s``.
    injection : Injection, optional
        The ISO 14839-3 test signal (:class:`amb_validate.model.injection.Injection`, in record time) at
        the controller's summing point (PID laws); recorded as the channels ``Injection/<plane>_<axis>``
        [V] at the probes' sensitivity (property ``injection_scale_V_per_m``).

    Returns
    -------
    xarray.Dataset
        As :func:`emulate_from_displacement`; the file properties also name the parameter file and its
        sha256, the model options, the run-in, the speed profile and the simulator's own attrs.
    """
    from amb_validate.model.speed_profile import SpeedProfile
    from amb_validate.sim.simulate import simulate

    for name, value in (("rpm", rpm), ("t_end", t_end), ("sample_rate", sample_rate)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise InputError(f"emulate: {name} must be a positive number, got {value!r}")
    if not (math.isfinite(settle) and settle >= 0):
        raise InputError(f"emulate: settle must be >= 0 s, got {settle!r}")
    _check_seed_and_drift(seed, drift_rpm_per_s, "emulate")  # before the simulation, not after it
    if speed_profile is not None and not isinstance(speed_profile, SpeedProfile):
        raise InputError(f"emulate: speed_profile must be a SpeedProfile, got {type(speed_profile).__name__}")
    if speed_profile is not None and float(drift_rpm_per_s) != 0.0:
        raise InputError("emulate: give a speed_profile or a drift_rpm_per_s, not both")
    model_options = {**DEFAULT_OPTIONS, **(options or {})}
    p = _load_params(params, model_options)
    n = int(round(t_end * sample_rate)) + 1
    duration = (n - 1) / sample_rate
    if speed_profile is None and float(drift_rpm_per_s) != 0.0:
        half = 0.5 * float(drift_rpm_per_s) * duration
        if not rpm - abs(half) > 0:
            raise InputError(f"emulate: a drift of {float(drift_rpm_per_s):g} r/min/s over {duration:g} s would stop "
                             "or reverse the shaft")
        speed_profile = SpeedProfile.ramp(rpm - half, rpm + half, 0.0, duration)
    sim_rate = sample_rate
    k0 = int(round(settle * sim_rate))
    settle_used = k0 / sim_rate
    sim_end = settle_used + (n - 1) / sample_rate
    speed = {"rpm": rpm}
    if speed_profile is not None:
        speed = {"speed_profile": speed_profile.shifted(settle_used)}
        lo, hi = speed_profile.range_rpm(0.0, duration)
        _check_keyphasor_edge(chain, hi * 2.0 * math.pi / 60.0, sample_rate, "emulate")
        rpm = speed_profile.mean_rpm(0.0, duration)
    if injection is not None:
        injection.check_sampling(sample_rate, "emulate: injection")  # before the simulation
        speed["injection"] = injection.shifted(settle_used)
    result = simulate(p, t_end=sim_end + 2.0 / sim_rate, sample_rate=sim_rate, blocks=blocks,
                      outputs=("rotor_angle", "impacts"), **speed)
    sim = result.to_dataset()
    window = sim.isel(time=slice(k0, k0 + n))
    if window.sizes["time"] < n:
        raise InputError(f"emulate: the simulation returned {sim.sizes['time']} samples, fewer than the "
                         f"{k0 + n} the record needs")
    window = window.assign_attrs(source_file=f"<simulation of {_display_path(str(p.source_file))}>")
    if injection is not None:  # the signal in record time (the simulation's is delayed by the run-in)
        window = window.assign_attrs(injection=injection.to_json())
    provenance = _simulation_provenance(p, sim, rpm, blocks, settle_used, sim_rate, model_options)
    provenance["synthetic"] = (
        f"yes: made by amb_validate rig emulator {_version()} from a simulation of the reference model "
        f"({provenance['params_file']}, amb_force_law={p.options.amb_force_law}, blocks {provenance['blocks']}) "
        "+ emulated probes, keyphasor and NI-9215 board; not a measurement")
    if speed_profile is not None:
        provenance.update(_profile_provenance(speed_profile, duration, drift_rpm_per_s))
    provenance.update(properties or {})
    return emulate_from_displacement(
        window, chain=chain, seed=seed, drift_rpm_per_s=0.0, sample_rate=sample_rate,
        n_samples=n, speed_rpm=rpm, start_time=start_time, provenance=provenance,
    )


def _profile_provenance(profile, duration: float, drift_rpm_per_s: float) -> dict:
    """File properties of a recording simulated through a speed profile (record time)."""
    lo, hi = profile.range_rpm(0.0, duration)
    return {
        "speed_profile": profile.to_json(),
        "speed_start_rpm": float(profile.rpm(0.0)),
        "speed_end_rpm": float(profile.rpm(duration)),
        "speed_min_rpm": lo,
        "speed_max_rpm": hi,
        "drift_rpm_per_s": float(drift_rpm_per_s),
        "drift_method": ("simulated through the speed profile (speed_profile, record time; the run-in at its "
                         "first speed): unbalance force, gyroscopics and bearing coefficients follow w(t)"),
    }


# --- helpers ---------------------------------------------------------------------------------------


def _check_motion(ds: xr.Dataset, source: str):
    if "displacement" not in ds:
        raise InputError(f"{source}: no 'displacement' variable (expected displacement(time, plane, axis) [m])")
    d = ds["displacement"].transpose("time", "plane", "axis")
    axes = [str(a) for a in d["axis"].values]
    if axes != ["x", "y"]:
        d = d.sel(axis=["x", "y"])
    planes = [p for p in _PLANES if p in [str(v) for v in d["plane"].values]]
    if not planes:
        raise InputError(f"{source}: displacement has no plane 'left' or 'right'")
    d = d.sel(plane=planes)
    if "rotor_angle" not in ds:
        raise InputError(f"{source}: no 'rotor_angle' variable: the keyphasor needs the shaft angle [rad]")
    time = np.asarray(ds["time"].values, dtype=float)
    if time.size < 2 or np.any(np.diff(time) <= 0):
        raise InputError(f"{source}: time must be strictly increasing with at least 2 samples")
    values = np.asarray(d.values, dtype=float)
    phi = np.asarray(ds["rotor_angle"].values, dtype=float)
    if not (np.all(np.isfinite(values)) and np.all(np.isfinite(phi))):
        raise InputError(f"{source}: displacement or rotor_angle holds NaN/inf")
    return time, values, phi, planes


def _mean_speed(ds, time, phi, speed_rpm, source) -> float:
    if speed_rpm is None:
        speed_rpm = ds.attrs.get("speed_rpm")
    if speed_rpm is not None:
        omega = float(speed_rpm) * 2.0 * math.pi / 60.0
    else:
        omega = float(np.polyfit(time - time[0], phi, 1)[0])
    if not (math.isfinite(omega) and omega > 0):
        raise InputError(f"{source}: the shaft speed must be positive, got {omega!r} rad/s")
    return omega


def _check_seed_and_drift(seed, drift_rpm_per_s, source) -> None:
    """InputError for a seed numpy's default_rng refuses (negative, not an integer) or a non-finite
    drift (NaN would pass the drift checks and give an all-zero recording)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"{source}: seed must be an integer >= 0, got {seed!r}")
    from amb_validate.limits import check_seed

    check_seed(int(seed), f"{source}: seed")  # the file stores it as a 64-bit integer
    try:
        drift = float(drift_rpm_per_s)
    except (TypeError, ValueError):
        drift = math.nan
    if not math.isfinite(drift):
        raise InputError(f"{source}: drift_rpm_per_s must be a finite number of r/min per s, got {drift_rpm_per_s!r}")


def _check_drift(alpha, omega0, duration, source) -> None:
    change = abs(alpha) * duration / omega0  # relative speed change over the record
    if change >= 2.0:
        raise InputError(f"{source}: a drift of {alpha * 60 / (2 * math.pi):g} r/min/s over {duration:g} s "
                         "would stop or reverse the shaft")
    if change > _DRIFT_WARN_FRACTION:
        warnings.warn(f"{source}: emulated drift changes the speed by {100 * change:.3g} % over the record; "
                      "the time-warp approximation is meant for small drifts", DataQualityWarning, stacklevel=3)


def _check_keyphasor_edge(chain: SensorChain, omega_max: float, fs: float, source: str) -> None:
    """Warn when half a keyphasor edge is shorter than one sample (the event would be interpolated
    between a flat sample and an edge sample: biased by up to a fraction of a sample)."""
    per_sample = omega_max / fs  # shaft angle per sample [rad]
    if 0.5 * chain.keyphasor_rise < per_sample:
        warnings.warn(f"{source}: keyphasor edge ({math.degrees(chain.keyphasor_rise):.3g}°) is shorter than two "
                      f"samples ({math.degrees(per_sample):.3g}° per sample): event times will be biased; widen "
                      "keyphasor_rise or sample faster", DataQualityWarning, stacklevel=3)


def _resample(t_in, disp, phi, tau, fs, rate_in):
    """Displacement and shaft angle at simulated times ``tau`` (direct indexing when on the input grid)."""
    ratio = rate_in / fs
    step = int(round(ratio))
    if step >= 1 and abs(ratio - step) < 1e-9 * step:
        index = np.arange(tau.size) * step
        if index[-1] < t_in.size and np.allclose(t_in[index], tau, rtol=0, atol=1e-6 / rate_in):
            return disp[index], phi[index]
    from scipy.interpolate import CubicSpline

    return CubicSpline(t_in, disp, axis=0)(tau), CubicSpline(t_in, phi)(tau)


def _ni_scaling_properties(chain: SensorChain, name: str) -> dict:
    """NI linear scaling as DAQmx logs it: scale 0 = raw code (identity), scale 1 = volts from scale 0."""
    return {
        "NI_ChannelName": name.split("/", 1)[1],
        "NI_Scaling_Status": "unscaled",
        "NI_Number_Of_Scales": 2,
        "NI_Scale[0]_Scale_Type": "Linear",
        "NI_Scale[0]_Linear_Slope": 1.0,
        "NI_Scale[0]_Linear_Y_Intercept": 0.0,
        "NI_Scale[1]_Scale_Type": "Linear",
        "NI_Scale[1]_Linear_Slope": chain.code_slope,
        "NI_Scale[1]_Linear_Y_Intercept": 0.0,
        "NI_Scale[1]_Linear_Input_Source": 0,
        "unit_string": "V",
        "NI_UnitDescription": "Volts",
    }


def _probe_properties(chain: SensorChain, plane: str, slot: str) -> dict:
    angle = chain.probe_angle(slot)
    return {
        "emulated": "displacement probe",
        "probe_plane": plane,
        "probe_slot": slot,
        "probe_angle_rad": angle,
        "probe_angle_deg": _clean_number(math.degrees(angle)),
        "probe_sensitivity_V_per_m": chain.sensitivity,
        "probe_zero_gap_voltage_V": chain.zero_gap_voltage,
        "probe_sign": chain.sign,
        "probe_noise_m_rms": chain.probe_noise,
        "electrical_noise_V_rms": chain.electrical_noise,
        "probe_equation": "V = zero_gap_voltage + sign*sensitivity*(cos(angle)*x + sin(angle)*y) + noise",
    }


#: TDMS group of the injection channels (amb_validate.stability.measured reads them)
INJECTION_GROUP = "Injection"


def _injection_properties(chain: SensorChain, ds: xr.Dataset, plane: str, slot: str) -> dict:
    return {
        "emulated": "ISO 14839-3 injection at the controller's summing point (generator output, no noise)",
        "injection_plane": plane,
        "injection_axis": slot,
        "injection_scale_V_per_m": chain.sensitivity,
        "injection_description": str(ds.attrs.get("injection", ds["injection"].attrs.get("description", "{}"))),
        "injection_equation": ("V = injection_scale_V_per_m * d, d [m] added to the sensed displacement of this "
                               "axis at the controller's input: e = s + d"),
    }


def _keyphasor_properties(chain: SensorChain) -> dict:
    return {
        "emulated": "keyphasor (once per revolution)",
        "keyphasor_low_V": chain.keyphasor_low,
        "keyphasor_high_V": chain.keyphasor_high,
        "keyphasor_width_deg": _clean_number(math.degrees(chain.keyphasor_width)),
        "keyphasor_rise_deg": _clean_number(math.degrees(chain.keyphasor_rise)),
        "keyphasor_noise_V_rms": chain.keyphasor_noise,
        "electrical_noise_V_rms": chain.electrical_noise,
        "keyphasor_equation": ("trapezoid in shaft angle: middle of the rising edge at rotor_angle = 0 mod 2*pi, "
                               "middle of the falling edge keyphasor_width later, linear edges keyphasor_rise wide"),
    }


def _file_properties(chain, seed, drift_rpm_per_s, rpm, duration, fs, start_time, planes) -> dict:
    from amb_validate import __version__

    rpm = float(rpm)
    drift = float(drift_rpm_per_s)
    duration, fs = float(duration), float(fs)
    figures = noise_figures(chain)
    return {
        "name": "AMB rig emulator recording",
        "synthetic": (f"yes: made by amb_validate rig emulator {__version__} (simulated or constructed shaft "
                      "motion + emulated probes, keyphasor and NI-9215 board; not a measurement)"),
        "description": ("Synthetic recording: this file was not measured on a rig. The shaft motion comes from "
                        "a simulation (or a constructed test signal) and the amb_validate rig emulator added "
                        "the probe chain, noise, keyphasor and 16-bit quantisation described in its properties."),
        "amb_validate_version": __version__,
        "emulator_chain": chain.to_json(),
        "emulator_seed": int(seed),
        "emulator_rng": ("numpy.random.default_rng(seed); draws: probe noise per probe channel (channel order), keyphasor "
                         "noise, then board (electrical) noise per channel; a zero level draws nothing"),
        "emulator_planes": json.dumps(list(planes)),
        "sign_convention": ("probe output V = zero_gap_voltage + sign*sensitivity*(u . r), u = (cos angle, sin angle) "
                            "in the rotor frame, r = (x, y) shaft displacement; sign = +1: V rises as the shaft "
                            "moves along u (paper eq. 1: v_s = 2.5 V + G_S*x1)"),
        "adc": (f"NI-9215 emulation: +-{chain.input_range:g} V, {chain.adc_bits} bit, code = round(V/slope) clipped "
                f"to [{chain.code_limits[0]}, {chain.code_limits[1]}], slope = {chain.input_range:g}/"
                f"{chain.code_limits[1]} V per code; stored as int16 codes with NI linear scaling"),
        "noise_figures": json.dumps(figures, sort_keys=True),
        "speed_rpm": rpm,
        "drift_rpm_per_s": drift,
        "drift_method": ("none" if drift == 0 else
                         "quasi-static time warp of the constant-speed simulation: speed w(t) = w0 + a*(t - T/2), "
                         "signals read at tau(t) = t + a*(t^2 - T*t)/(2*w0) (cubic spline); an approximation: "
                         "unbalance force and AMB stiffness stay those of w0, non-synchronous frequencies scale"),
        "speed_start_rpm": rpm - 0.5 * drift * duration,
        "speed_end_rpm": rpm + 0.5 * drift * duration,
        "sample_rate_Hz": fs,
        "start_time_note": f"wf_start_time is a fixed nominal {start_time} so that identical inputs give identical files",
    }


def _version() -> str:
    from amb_validate import __version__

    return __version__


def _load_params(params, model_options: dict):
    from amb_validate.model.params import Params, load_params

    if params is None or isinstance(params, (str, Path)):
        return load_params(params, options=model_options)
    if isinstance(params, Params):
        return params.replace(options=params.options.replace(**model_options))
    raise InputError(f"emulate: params must be a Params, a parameter file path or None, got {type(params).__name__}")


#: simulator attrs that change from run to run (wall-clock time) or name this machine's paths: left out so
#: that the same command writes the same bytes
_VOLATILE_SIM_ATTRS = {"solver_wall_time", "solver_stats", "source_file", "params_file"}


def _display_path(path: str) -> str:
    """A parameter file inside this project as a project-relative path (machine-independent), else as given."""
    root = Path(__file__).resolve().parents[1]
    try:
        return Path(path).resolve().relative_to(root).as_posix()
    except ValueError:
        return str(path)


def _simulation_provenance(p, sim: xr.Dataset, rpm, blocks, settle, sim_rate, model_options) -> dict:
    sim_attrs = {k: (v if isinstance(v, (str, int, float)) else str(v)) for k, v in sim.attrs.items()
                 if k not in _VOLATILE_SIM_ATTRS}
    return {
        "params_file": _display_path(str(p.source_file)),
        "params_sha256": str(p.source_sha256),
        "model_options": json.dumps(dataclasses.asdict(p.options), sort_keys=True),
        "model_options_requested": json.dumps(model_options, sort_keys=True),
        "simulated_speed_rpm": float(rpm),
        "blocks": "yes" if blocks else "no",
        "settle_s": settle,
        "settle_note": (f"the first {settle:g} s of the simulation (run-in from the initial state) were discarded; "
                        "record time 0 is simulated time settle_s; rotor_angle continues from the simulation"),
        "simulation_sample_rate_Hz": float(sim_rate),
        "simulation_impacts_total": int(sim.sizes.get("impact", 0)),
        "simulation_impacts_in_record": int(np.count_nonzero(
            (sim["impact_time"].values >= settle)) if "impact_time" in sim else 0),
        "simulation_attrs": json.dumps(sim_attrs, sort_keys=True),
    }


# --- rig file --------------------------------------------------------------------------------------


def rig_file_text(chain: SensorChain = SensorChain(), *, name: str = "amb_validate rig emulator",
                  planes=_PLANES) -> str:
    """A rig description file (``data/rigs/*.toml`` format of :mod:`amb_validate.calibration`) for the chain.

    ``to_displacement(read(recording), load_rig(<this file>))`` recovers the displacement the emulator was
    given, within the noise and quantisation of :func:`noise_figures`.
    """
    span = chain.keyphasor_high - chain.keyphasor_low
    lines = [
        "# Rig description of the amb_validate rig emulator (amb_validate.emulator.SensorChain defaults):",
        "# the channels of the synthetic recordings in data/recordings/ (see data/recordings/README.md).",
        "# Generated by amb_validate.emulator.rig_file_text(); the format is documented in data/rigs/example_rig.toml.",
        "",
        f'name = "{name}"',
        "",
        "[daq]",
        'model = "NI-9215 (emulated)"',
        f'input_range = {{ value = {chain.input_range!r}, unit = "V" }}',
        f"adc_bits = {chain.adc_bits}",
        "",
        "# rising-edge middle at rotor angle 0; threshold at the midpoint of the pulse levels",
        "[keyphasor]",
        f'channel = "{chain.keyphasor_channel}"',
        f'threshold = {{ value = {0.5 * (chain.keyphasor_low + chain.keyphasor_high)!r}, unit = "V" }}',
        f'hysteresis = {{ value = {0.1 * span!r}, unit = "V" }}',
        'edge = "rising"',
    ]
    for plane in planes:
        for slot in _SLOTS:
            lines += [
                "",
                "[[probe]]",
                f'channel = "{chain.probe_channel(plane, slot)}"',
                f'plane = "{plane}"',
                f'axis = "{slot}"',
                f'angle = {{ value = {_clean_number(math.degrees(chain.probe_angle(slot)))!r}, unit = "deg" }}',
                f'sensitivity = {{ value = {chain.sensitivity!r}, unit = "V/m" }}',
                f'zero_gap_voltage = {{ value = {chain.zero_gap_voltage!r}, unit = "V" }}',
                f"sign = {chain.sign}",
            ]
    return "\n".join(lines) + "\n"


def write_rig_file(path, chain: SensorChain = SensorChain(), *, overwrite: bool = False, **kwargs) -> Path:
    """Write :func:`rig_file_text` to ``path`` atomically (refuses to replace a file unless ``overwrite``)."""
    from amb_validate.export import atomic_output

    target = Path(path).expanduser().absolute()
    if target.exists() and not overwrite:
        raise InputError(f"{target}: file exists; choose another name or pass overwrite=True (--overwrite)")
    with atomic_output(target) as tmp:
        tmp.write_text(rig_file_text(chain, **kwargs), encoding="utf-8")
    return target


def _clean_number(x: float) -> float:
    """Round off binary noise of degree conversions (45.00000000000001 -> 45.0)."""
    return float(f"{x:.12g}")
