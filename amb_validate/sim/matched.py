"""A run matched to a measurement: :func:`simulate_matched` simulates at the record's speed (its mean, or
the per-revolution speed of its keyphasor, :func:`measured_speed_profile`, when it varies), at exactly its
sample times, after a run-in of simulated time (:data:`DEFAULT_RUN_IN`) that the result's ``time_offset``
keeps.
"""

from __future__ import annotations

import math

import numpy as np

from amb_validate.errors import InputError, ParameterError
from amb_validate.model.params import Params
from amb_validate.model.speed_profile import SpeedProfile
from amb_validate.sim.result import SimulationResult
from amb_validate.sim.single import simulate

#: simulated time before a matched record's first sample [s] (:func:`simulate_matched`, ``compare --sim``)
DEFAULT_RUN_IN = 1.0
#: longest run-in [s]: the slowest transient (the PID integral) decays with ~0.14 s, so 10 s is some 70
#: time constants; a longer one would spend minutes (about 3e5 steps per simulated second) for nothing
MAX_RUN_IN = 10.0


def measured_speed_rpm(measured_ds) -> float:
    """Mean speed of a measurement [r/min]: attrs ``speed_rpm`` or the slope of ``rotor_angle``."""
    rpm = measured_ds.attrs.get("speed_rpm")
    if rpm is not None and np.isfinite(float(rpm)) and float(rpm) > 0:
        return float(rpm)
    if "rotor_angle" in measured_ds:
        t = np.asarray(measured_ds["time"].values, dtype=float)
        phi = np.asarray(measured_ds["rotor_angle"].values, dtype=float)
        good = np.isfinite(phi)
        if good.sum() >= 2:
            slope = np.polyfit(t[good], phi[good], 1)[0]
            if slope > 0:
                return float(slope * 60.0 / (2.0 * math.pi))
    src = measured_ds.attrs.get("source_file", "measurement")
    raise InputError(f"{src}: no shaft speed known (no speed_rpm attribute and no keyphasor: rotor_angle); "
                     "give it with --rpm N (rpm= in Python), or name the keyphasor channel in the rig file "
                     "([keyphasor] channel = ..., docs/rigs.md)")


#: relative spread (max − min)/mean of a record's per-revolution speed above which ``simulate_matched``
#: follows the measured speed by default: 0.1 %, ten times below compare()'s 1 % speed tolerance and far
#: above the keyphasor jitter of a constant-speed recording (the bundled ones: < 1e-5)
SPEED_FOLLOW_TOLERANCE = 1e-3


def measured_speed_profile(measured_ds) -> SpeedProfile:
    """The speed of a record as a :class:`SpeedProfile`: its per-revolution speeds (from ``rotor_angle``,
    i.e. the keyphasor events), one knot per revolution at its mid-time (:meth:`SpeedProfile.from_rotor_angle`).

    Raises
    ------
    InputError  no ``rotor_angle`` (no keyphasor), or no whole revolution
    """
    src = measured_ds.attrs.get("source_file", "measurement")
    if "rotor_angle" not in measured_ds:
        raise InputError(f"{src}: no rotor_angle (keyphasor): the speed profile is unknown")
    t = np.asarray(measured_ds["time"].values, dtype=float)
    phi = np.asarray(measured_ds["rotor_angle"].values, dtype=float)
    try:
        return SpeedProfile.from_rotor_angle(t, phi)
    except ParameterError as exc:
        raise InputError(f"{src}: {exc}") from None


def simulate_matched(measured_ds, params: Params, *, run_in: float | None = DEFAULT_RUN_IN, window=None,
                     follow_speed="auto", **kwargs) -> SimulationResult:
    """Simulate at a measurement's speed, over its duration, at exactly its sample times.

    Parameters
    ----------
    measured_ds : xarray.Dataset  the record (common data model; its ``time`` coordinate [s])
    params : Params
    run_in : float or None  simulated time [s] before the record's first sample, discarded: a recording
        is in steady state, a simulation starts from the model's initial state (rotor centred, bearings
        just switched on; the PID integral settles with a time constant of about 0.14 s), so the run-in
        plays the part of the time the rig ran before the recording started.  Default
        :data:`DEFAULT_RUN_IN` (1 s, what ``amb-validate compare --sim`` uses); 0: the first sample is
        the initial state; None: the record's own time stamps are simulated times (the run starts at
        t = 0 of the record's time axis, as for a record that starts when the bearings switch on).
    window : (float, float), optional  the comparison window [s] of the record's time: only the samples
        up to its end plus two revolutions are simulated (what :func:`amb_validate.compare.compare`
        needs of that window)
    follow_speed : ``"auto"``, True or False
        ``"auto"`` (default): the measured per-revolution speed (:func:`measured_speed_profile`) when it
        varies by more than :data:`SPEED_FOLLOW_TOLERANCE` (0.1 %) of its mean — a run-up is simulated
        as a run-up —, else the constant mean speed (a steady recording gives exactly the constant-speed
        run); True: always the measured profile (needs ``rotor_angle``); False: the mean speed,
        ``measured_ds.attrs["speed_rpm"]`` or the mean slope of ``rotor_angle``.  A followed profile is
        held at the first revolution's speed during the run-in.
    **kwargs  go to :func:`simulate` (``rpm`` or ``speed_profile`` override the speed; a given
        ``speed_profile`` is on the record's time axis)

    The result's ``time`` is the record's; its ``time_offset`` is the simulated time minus the record's
    time, so the shaft angle continues from the run-in.
    """
    if "time" not in measured_ds.coords and "time" not in measured_ds:
        src = measured_ds.attrs.get("source_file", "measurement")
        raise InputError(f"{src}: no 'time' coordinate to match")
    if follow_speed not in ("auto", True, False):
        raise ParameterError(f"follow_speed must be 'auto', True or False, got {follow_speed!r}")
    if run_in is not None and not (0 <= float(run_in) <= MAX_RUN_IN):
        raise ParameterError(f"run_in {run_in!r}: must be a time from 0 to {MAX_RUN_IN:g} s (or None); the PID "
                             "transient it lets settle decays with ~0.14 s")
    t = np.asarray(measured_ds["time"].values, dtype=float)
    rpm = kwargs.pop("rpm", None)
    profile = kwargs.pop("speed_profile", None)
    if rpm is None and profile is None:
        profile = _followed_profile(measured_ds, follow_speed)
        if profile is None:
            rpm = measured_speed_rpm(measured_ds)
    if window is not None and t.size:
        local_rpm = float(rpm) if rpm is not None else float(profile.rpm(float(window[1])))
        t_stop = float(window[1]) + 2 * 60.0 / local_rpm  # a little margin past the window end
        if t_stop < t[-1]:
            t = t[: int(np.searchsorted(t, t_stop)) + 1]
    offset = 0.0 if run_in is None or not t.size else float(run_in) - float(t[0])
    if profile is not None and offset:
        profile = profile.shifted(offset)  # the record's time axis -> simulated time
    result = simulate(params, rpm=rpm, speed_profile=profile, t_out=t + offset if offset else t, **kwargs)
    if offset:
        result.time, result.time_offset = t, offset
    return result


def _followed_profile(measured_ds, follow_speed):
    """The measured profile simulate_matched follows, or None for the mean speed."""
    if follow_speed is False:
        return None
    if follow_speed is True:
        return measured_speed_profile(measured_ds)
    if "rotor_angle" not in measured_ds:
        return None
    try:
        profile = measured_speed_profile(measured_ds)
    except InputError:
        return None
    w = profile.omega
    if profile.is_constant or (w.max() - w.min()) <= SPEED_FOLLOW_TOLERANCE * w.mean():
        return None
    return profile
