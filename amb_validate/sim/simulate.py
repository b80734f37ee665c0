"""Simulation API: ``simulate``, ``simulate_matched``, ``simulate_batch`` and :class:`SimulationResult`.

The wrapper turns :class:`~amb_validate.model.params.Params` into the kernels' packed parameter
vector (:func:`pack_params`, layout documented once in :mod:`amb_validate.sim.kernels`) and option
codes (:func:`option_codes`), precomputes the bearing coefficients K(ω), C(ω), K_d(ω) with
``amb_validate.model.amb``, takes the initial state from ``amb_validate.model.contact.initial_state``,
runs the numba kernels in chunks of simulated time (a progress bar between chunks, never Python per
step) and raises :class:`~amb_validate.errors.SolverError` on failures.

Impossible physics is never returned as a result: before integrating, :func:`check_stability` refuses a
closed loop whose linearisation at the run's speed is unstable (:class:`~amb_validate.errors.UnstableModelError`),
and the kernels stop a run whose rotor leaves the touchdown-bearing clearance
(:class:`~amb_validate.errors.TouchdownError`) or whose block goes through its hole wall
(:class:`~amb_validate.errors.BlockPenetrationError`).
"""

from __future__ import annotations

import json
import math
import time as _time
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from amb_validate._atomic import write_netcdf_atomic
from amb_validate.errors import (
    AmbValidateWarning,
    BlockPenetrationError,
    InputError,
    ParameterError,
    SolverError,
    TouchdownError,
    UnstableModelError,
)
from amb_validate.model import amb as amb_eq
from amb_validate.model.contact import initial_state, pinned_offset, state_layout
from amb_validate.model.params import ModelOptions, Params, outside_ranges
from amb_validate.model.rotor import planes_from_centre
from amb_validate.model.speed_profile import RPM, SpeedProfile
from amb_validate.sim import kernels as K

DEFAULT_SAMPLE_RATE = 50_000.0  # [Hz]
DEFAULT_RTOL = 1e-6
DEFAULT_ATOL = 1e-10  # [m]; scaled per state component by :func:`tolerance_vectors`
OUTPUTS = ("displacement", "rotor_angle", "block_position", "contact_force", "amb_force", "impacts")
DEFAULT_OUTPUTS = ("displacement", "rotor_angle", "impacts")
AXIS_NAMES = ("left x", "left y", "right x", "right y")
PLANES = ["left", "right"]
AXES = ["x", "y"]
#: simulated seconds per kernel call when a progress bar is shown
CHUNK_SECONDS = 0.005
#: most output samples one run may ask for (t_end x sample_rate): beyond it the output arrays alone
#: would take gigabytes (and the run hours), so a typo in --t-end or --sample-rate is refused up front
MAX_OUTPUT_SAMPLES = 20_000_000
#: simulated time before a matched record's first sample [s] (:func:`simulate_matched`, ``compare --sim``)
DEFAULT_RUN_IN = 1.0
#: longest run-in [s]: the slowest transient (the PID integral) decays with ~0.14 s, so 10 s is some 70
#: time constants; a longer one would spend minutes (about 3e5 steps per simulated second) for nothing
MAX_RUN_IN = 10.0
#: a closed loop counts as unstable when an eigenvalue's real part exceeds this fraction of the largest
#: |eigenvalue|: the undamped spring of eq. 6 (marginally stable, real parts 0) computes to ~1e-16 of it
STABILITY_RTOL = 1e-9
DEFAULT_MAX_STEPS = 10_000_000


class ImpactLogWarning(AmbValidateWarning):
    """The impact log buffer was full: later impacts are simulated but not logged."""


class BlockModelFallbackWarning(AmbValidateWarning):
    """``block_model = "hybrid"`` cannot pin the blocks of this configuration: the run uses the Hertz model."""


#: the hybrid model pins a block only if the centrifugal load of its hole exceeds gravity by this factor
#: at the run's lowest speed (below it the block leaves the wall every revolution: nothing to pin)
PIN_LOAD_MARGIN = 1.0
#: the as-printed reaction subtracts the pinned blocks' mass: refused when the bound on the added-mass
#: ratio, n m_s (1/m_r + L_s²/J) in M^(-1/2) units, comes closer to 1 than this (singular or indefinite)
ADDED_MASS_LIMIT = 0.5


def effective_block_model(params: Params, *, blocks: bool, solver: "SolverSettings",
                          omega_min: float) -> tuple[str, str]:
    """The block model a run integrates, and why when it is not ``params.options.block_model``.

    ``"hybrid"`` needs the DOPRI5 stepper with event location (RK4 and RKF45, the numerical study's
    steppers, and DOPRI5 with ``events=False`` integrate the Hertz model: said in the result's attrs,
    no warning) and a configuration whose blocks can be pinned: with rotating holes and block gravity
    the centrifugal load m_s ω² (r_p + cl) must exceed the block's weight at the lowest speed ``omega_min``
    [rad/s]; with ``reaction_sign = "as_printed"`` the rotor's mass matrix minus the pinned blocks' must
    stay positive definite.  Those two fall back to Hertz with a :class:`BlockModelFallbackWarning`.

    Returns
    -------
    (model, note) : model "hybrid" or "hertz"; note "" or the reason for the Hertz model
    """
    model = params.options.block_model
    if model == "hertz" or not blocks or params.blocks.n_blocks == 0:
        return "hertz" if model == "hertz" else model, ""
    if solver.method != "dopri5":
        return "hertz", f"solver={solver.method} integrates the Hertz block model (the hybrid model is DOPRI5's)"
    if not solver.events:
        return "hertz", "events=False integrates the Hertz block model (the hybrid model needs event location)"
    opts, bl, rotor = params.options, params.blocks, params.rotor
    gravity = math.hypot(*rotor.gravity)
    if opts.holes_rotate and opts.block_gravity:
        load = omega_min**2 * (bl.pitch_radius + bl.clearance)
        if not load > PIN_LOAD_MARGIN * gravity:
            return "hertz", (f"block_model=hybrid falls back to hertz: the centrifugal load {load:.3g} m/s^2 at "
                             f"{omega_min * 60 / (2 * math.pi):.4g} r/min does not exceed gravity {gravity:.3g} "
                             "m/s^2, so the blocks cannot be pinned")
    if opts.reaction_sign == "as_printed":
        ratio = bl.n_blocks * bl.mass * (1.0 / rotor.mass + rotor.block_half_span**2 / rotor.transverse_moment)
        if not ratio < ADDED_MASS_LIMIT:
            return "hertz", (f"block_model=hybrid falls back to hertz: with reaction_sign=as_printed the pinned "
                             f"blocks' negative added mass (ratio bound {ratio:.3g}) can make the rotor's mass "
                             "matrix singular")
    return "hybrid", ""


def _block_model_or_warn(params: Params, *, blocks: bool, solver, omega_min: float, stacklevel: int = 3):
    model, note = effective_block_model(params, blocks=blocks, solver=solver, omega_min=omega_min)
    if note and solver.method == "dopri5" and solver.events:
        warnings.warn(f"{_source(params)}: {note}", BlockModelFallbackWarning, stacklevel=stacklevel)
    return model, note


# ---------------------------------------------------------------------------------------------------
# Packing
# ---------------------------------------------------------------------------------------------------


def pack_params(params: Params, *, omega: float, blocks: bool = True,
                speed_profile: SpeedProfile | None = None, injection=None) -> np.ndarray:
    """Packed float64 parameter vector for the kernels (layout: :mod:`amb_validate.sim.kernels` docstring).

    Parameters
    ----------
    params : Params
    omega : float  shaft speed [rad/s]; K(ω), C(ω), K_d(ω) are evaluated at it (with a profile: ω(0))
    blocks : bool  include the block parameters (hole angles); without blocks the vector is shorter
    speed_profile : SpeedProfile, optional  a varying speed: its knots are appended after the hole
        angles (a constant profile appends nothing: the vector is the constant-speed one)
    injection : Injection, optional  a signal at the controller's summing point (PID laws): appended
        after the speed-profile block (written with 0 knots at constant speed)
    """
    if injection is not None:
        base = pack_params(params, omega=omega, blocks=blocks, speed_profile=speed_profile)
        if base.size == K.n_params(params.blocks.n_blocks if blocks else 0):
            base = np.concatenate([base, [0.0]])  # an empty speed-profile block: constant speed
        return np.concatenate([base, injection.packed()])
    amb, rotor, bl = params.amb, params.rotor, params.blocks
    nb = bl.n_blocks if blocks else 0
    if speed_profile is not None and not speed_profile.is_constant:
        base = pack_params(params, omega=omega, blocks=blocks)
        return np.concatenate([base, speed_profile.packed()])
    p = np.zeros(K.n_params(nb))
    p[K.P_OMEGA] = omega
    p[K.P_MR] = rotor.mass
    p[K.P_J] = rotor.transverse_moment
    p[K.P_JZ] = rotor.polar_moment
    p[K.P_ER] = rotor.unbalance_eccentricity
    p[K.P_GX], p[K.P_GY] = rotor.gravity
    p[K.P_LA] = rotor.bearing_half_span
    p[K.P_LC] = rotor.sensor_half_span
    p[K.P_LS] = rotor.block_half_span
    if omega > 0:  # K(ω), C(ω) are undefined at ω = 0 (the integral term); laws using them need ω > 0
        p[K.P_K] = amb_eq.stiffness(amb, omega)
        p[K.P_C] = amb_eq.damping(amb, omega)
        p[K.P_KDYN] = amb_eq.dynamic_stiffness(amb, omega)
    p[K.P_KXX] = amb_eq.displacement_stiffness(amb)
    p[K.P_KIX] = amb_eq.current_stiffness(amb)
    p[K.P_GAGS] = amb_eq.control_gain(amb)
    p[K.P_KP], p[K.P_KI], p[K.P_KDG], p[K.P_TAUD] = amb.kp, amb.ki, amb.kd, amb.tau_d
    p[K.P_X0] = amb.air_gap
    p[K.P_ILIM] = amb.current_limit
    p[K.P_MAG] = amb.mu0 * amb.pole_area * amb.coil_turns**2 / 4.0
    p[K.P_I0] = amb.bias_current
    p[K.P_MS] = bl.mass
    p[K.P_KS] = bl.contact_stiffness
    p[K.P_CS] = bl.contact_damping
    p[K.P_CL] = bl.clearance
    p[K.P_RP] = bl.pitch_radius
    p[K.P_UPHASE] = rotor.unbalance_phase
    p[K.P_BACKUP] = rotor.backup_clearance
    if nb:
        p[K.P_ALPHA:] = np.array(bl.hole_angles_left + bl.hole_angles_right, dtype=float)
    return p


def option_codes(options: ModelOptions, *, n_blocks: int, rotor_fixed: bool = False, events: bool = True,
                 error_norm: str = "rms", block_model: str | None = None) -> np.ndarray:
    """Integer option codes for the kernels (indices ``O_*`` of :mod:`amb_validate.sim.kernels`).

    ``rotor_fixed`` holds the rotor at its initial state (a verification configuration, not a model option).
    ``events`` (contact-event location of the DOPRI5 stepper) and ``error_norm`` ("rms" or "max", the
    norm of its error test) are solver switches; the defaults are the project's stepper.
    ``block_model`` overrides ``options.block_model`` (what :func:`effective_block_model` decided).
    """
    o = np.zeros(K.N_OPTS, dtype=np.int64)
    o[K.O_LAW] = K.LAW_CODES[options.amb_force_law]
    o[K.O_SENSING] = K.SENSING_CODES[options.amb_sensing]
    o[K.O_HOLES_ROTATE] = int(options.holes_rotate)
    o[K.O_BLOCK_GRAVITY] = int(options.block_gravity)
    o[K.O_REACTION] = K.REACTION_CODES[options.reaction_sign]
    o[K.O_NBLOCKS] = n_blocks
    o[K.O_ROTOR_FIXED] = int(rotor_fixed)
    o[K.O_EVENTS] = K.EVENTS_ON if events else K.EVENTS_OFF
    o[K.O_ERROR_NORM] = {"rms": K.NORM_RMS, "max": K.NORM_MAX}[error_norm]
    o[K.O_BLOCK_MODEL] = K.BLOCK_MODEL_CODES[options.block_model if block_model is None else block_model]
    return o


SOLVERS = ("dopri5", "rk4", "rkf45")
TOLERANCE_SCALINGS = ("scaled", "uniform", "ode45")


@dataclass(frozen=True)
class SolverSettings:
    """How a run is integrated (checked by :func:`solver_settings`).

    method : "dopri5" (variable step, error control), "rk4" (classic Runge–Kutta, constant ``step``) or
        "rkf45" (Fehlberg 4(5) advancing the 4th-order solution, variable step, no event location)
    step : the RK4 step [s] (None otherwise)
    tolerance_scaling : DOPRI5 and RKF45 — "scaled" (the project's per-component tolerances,
        :func:`tolerance_vectors`), "uniform" (the same rtol and atol for every state component in its SI
        unit, RMS error norm as in Hairer's DOPRI5 and scipy's RK45) or "ode45" (uniform, with MATLAB
        ode45's test |err_i| <= max(atol, rtol·|y_i|) for every component, i.e. the max norm)
    events : DOPRI5 only — locate contact onsets and separations (False: step over the contact kinks;
        always False for rk4 and rkf45)
    """

    method: str = "dopri5"
    step: float | None = None
    tolerance_scaling: str = "scaled"
    events: bool = True

    @property
    def error_norm(self) -> str:
        return "max" if self.tolerance_scaling == "ode45" else "rms"

    def describe(self) -> str:
        if self.method == "rk4":
            return f"classic Runge-Kutta 4, fixed step {self.step:.6g} s, cubic Hermite output (amb_validate.sim.kernels)"
        if self.method == "rkf45":
            text = "Runge-Kutta-Fehlberg 4(5) advancing the 4th-order solution, cubic Hermite output"
            if self.tolerance_scaling != "scaled":
                text += f", {self.tolerance_scaling} tolerances"
            return text + " (amb_validate.sim.kernels)"
        text = "Dormand-Prince 5(4), dense output"
        text += ", contact event location" if self.events else ", no contact event location"
        if self.tolerance_scaling != "scaled":
            text += f", {self.tolerance_scaling} tolerances"
        return text + " (amb_validate.sim.kernels)"


def solver_settings(solver: str = "dopri5", *, step=None, tolerance_scaling: str = "scaled", events=None,
                    span: float | None = None, max_steps: int | None = None) -> SolverSettings:
    """Check a combination of solver arguments and return it as :class:`SolverSettings`.

    ``span`` [s] (the simulated time) and ``max_steps`` bound the RK4 step count up front.

    Raises
    ------
    ParameterError  unknown solver or scaling, a step without ``solver="rk4"`` (or rk4 without one), a
        step that is not a positive finite time, tolerance options or events with rk4
    """
    if solver not in SOLVERS:
        raise ParameterError(f"unknown solver {solver!r}; choose from {', '.join(SOLVERS)}")
    if tolerance_scaling not in TOLERANCE_SCALINGS:
        raise ParameterError(f"unknown tolerance_scaling {tolerance_scaling!r}; choose from {', '.join(TOLERANCE_SCALINGS)}")
    if solver in ("dopri5", "rkf45"):
        if step is not None:
            raise ParameterError(f"step= is the fixed step of solver='rk4'; {solver} chooses its own steps from rtol, atol")
        if solver == "rkf45":
            if events:
                raise ParameterError("solver='rkf45' has no contact-event location (impacts are seen between step "
                                     "ends); leave events unset")
            return SolverSettings("rkf45", None, tolerance_scaling, False)
        return SolverSettings("dopri5", None, tolerance_scaling, True if events is None else bool(events))
    if step is None:
        raise ParameterError("solver='rk4' needs step= (the fixed step [s], e.g. 1e-6)")
    if tolerance_scaling != "scaled":
        raise ParameterError("tolerance_scaling applies to solver='dopri5' or 'rkf45'; rk4 has a fixed step and no tolerances")
    if events:
        raise ParameterError("solver='rk4' has no contact-event location (impacts are seen between step ends); "
                             "leave events unset")
    try:
        h = float(step)
    except (TypeError, ValueError):
        raise ParameterError(f"step must be a time [s], got {step!r}") from None
    if not (math.isfinite(h) and h > 0.0):
        raise ParameterError(f"step must be a positive time [s], got {step!r}")
    if span is not None:
        if h > span:
            raise ParameterError(f"step {h:g} s is longer than the simulated time {span:g} s")
        if max_steps is not None and span / h > max_steps:
            raise ParameterError(f"step {h:g} s needs {span / h:.3g} steps over {span:g} s, more than "
                                 f"max_steps = {max_steps}; use a longer step or raise max_steps")
    return SolverSettings("rk4", h, "scaled", False)


def tolerance_vectors(params: Params, *, omega: float, blocks: bool, rtol: float, atol: float,
                      scaling: str = "scaled"):
    """Per-component (rtol, atol) vectors of the step-size control.

    ``scaling="uniform"`` (or ``"ode45"``): every component gets the same ``rtol`` and ``atol``, atol in
    the component's own SI unit (m, rad, m/s, rad/s, m s) — what a plain ``AbsTol`` means in MATLAB or
    scipy.  ``scaling="scaled"`` (the default) scales them per component as follows.

    ``atol`` is a length [m].  Rotor: angles get atol/L_c [rad], velocities atol·ω_ref [m/s] (ω_ref =
    max(ω, 2π·10 Hz)), PID integrals atol/ω_ref [m s]; all with the relative part rtol.  Blocks: their
    positions and velocities are inertial (≈ pitch radius, ≈ ω·r_p when the holes turn) but what matters
    is the contact, a penetration of ~0.2 µm: no relative part; positions get atol_b = atol + rtol·clearance
    [m] and velocities atol_b·ω_b [m/s], with ω_b the faster of ω_ref and the linearised contact frequency
    sqrt((10/9) K_s δ₀^(1/9) / m_s) under the centrifugal preload δ₀ (≈ 70 kHz at 12 000 r/min) —
    weighing velocity errors like position errors of the fastest block motion.
    """
    check_tolerances(rtol, atol)
    layout = state_layout(params, blocks=blocks)
    if scaling in ("uniform", "ode45"):
        return np.full(layout.n_state, float(rtol)), np.full(layout.n_state, float(atol))
    if scaling != "scaled":
        raise ParameterError(f"unknown tolerance scaling {scaling!r}; choose from {', '.join(TOLERANCE_SCALINGS)}")
    w_ref = max(omega, 2 * math.pi * 10.0)  # with a speed profile: its largest speed (see simulate)
    lc = params.rotor.sensor_half_span
    a = np.empty(layout.n_state)
    r = np.full(layout.n_state, float(rtol))
    a[0:2] = atol
    a[2:4] = atol / lc
    a[4:6] = atol * w_ref
    a[6:8] = atol * w_ref / lc
    bl = params.blocks
    atol_b = atol + rtol * bl.clearance
    delta0 = pinned_offset(bl, omega) if params.options.holes_rotate else 0.0
    w_contact = math.sqrt(K.HERTZ_EXPONENT * bl.contact_stiffness * delta0 ** (1.0 / 9.0) / bl.mass)
    a[layout.block_pos] = atol_b
    r[layout.block_pos] = 0.0
    a[layout.block_vel] = atol_b * max(w_ref, w_contact)
    r[layout.block_vel] = 0.0
    a[layout.pid_int] = atol / w_ref
    a[layout.pid_filt] = atol
    return r, a


def _resolve(params: Params, options, rpm):
    if options is not None:
        new = options if isinstance(options, ModelOptions) else params.options.replace(**dict(options))
        params = params.replace(options=new)  # also switches amb.air_gap with the air_gap reading
    if rpm is None:
        omega = params.speed
        if not (math.isfinite(omega) and omega > 0):
            raise ParameterError(f"{_source(params)}: text.speed must be positive, got "
                                 f"{omega * 60.0 / (2.0 * math.pi):g} r/min")
        return params, omega
    try:
        omega = float(rpm) * 2.0 * math.pi / 60.0
    except (TypeError, ValueError):
        raise ParameterError(f"speed must be a number of r/min (rpm, --rpm), got {rpm!r}") from None
    if not (math.isfinite(omega) and omega > 0):
        raise ParameterError(f"speed must be positive (rpm, --rpm), got {rpm!r} r/min")
    return params, omega


#: force laws whose coefficients K(ω), C(ω) (eq. 5) or K_d(ω) (eq. 6) are functions of the shaft speed
SPEED_DEPENDENT_LAWS = ("stiffness_damping", "dynamic_stiffness")


def _resolve_profile(params: Params, speed_profile, rpm, t_end: float):
    """(ω(0), profile or None) of a run; a constant profile becomes the plain constant speed."""
    if speed_profile is None:
        return None
    if rpm is not None:
        raise ParameterError("give either rpm or speed_profile, not both")
    if not isinstance(speed_profile, SpeedProfile):
        raise ParameterError(f"speed_profile must be a SpeedProfile (SpeedProfile.constant/ramp/from_samples), "
                             f"got {type(speed_profile).__name__}")
    lo, hi = speed_profile.range_rpm(0.0, t_end)
    if not hi > 0:
        raise ParameterError("speed profile: the shaft does not turn during the run (0 r/min throughout)")
    if lo <= 0 and params.options.amb_force_law in SPEED_DEPENDENT_LAWS:
        raise ParameterError(f"speed profile reaches {lo:g} r/min: amb_force_law = {params.options.amb_force_law} "
                             "(eq. 5/6) has K(ω), C(ω) undefined at standstill (the integral term ki/ω); "
                             "start from a slow roll > 0 or use a PID law")
    return speed_profile


def _source(params: Params) -> str:
    """The parameter file, for error messages (``parameters`` for a Params built in code)."""
    return params.source_file or "parameters"


def _state_names(params: Params, blocks: bool) -> list[str]:
    layout = state_layout(params, blocks=blocks)
    names = ["x_o", "y_o", "theta_x", "theta_y", "dx_o", "dy_o", "dtheta_x", "dtheta_y"]
    for k in range(layout.n_blocks):
        names += [f"block {k} x", f"block {k} y"]
    for k in range(layout.n_blocks):
        names += [f"block {k} vx", f"block {k} vy"]
    if layout.has_pid:
        names += [f"PID integral {a}" for a in AXIS_NAMES] + [f"PID filter {a}" for a in AXIS_NAMES]
    return names


def raise_for_status(status: int, stats, params: Params, blocks: bool, *, prefix: str = "",
                     omega: float | None = None) -> None:
    """Turn a kernel status code into a :class:`SolverError` (or subclass) saying when and where, naming
    the parameter file and, where one helps, the option (Python keyword and CLI flag) to change."""
    if status == K.OK:
        return
    t = stats[K.S_TFAIL]
    where = int(stats[K.S_WHERE])
    names = _state_names(params, blocks)
    src = _source(params)
    kind = SolverError
    if status == K.STEP_UNDERFLOW:
        msg = (f"step size underflow at t = {t:.9g} s (the model is singular or far too stiff there; "
               "check the parameters, or loosen rtol/atol: --rtol, --atol)")
    elif status == K.TOO_MANY_STEPS:
        msg = (f"too many steps ({int(stats[K.S_STEPS])}) before t = {t:.9g} s; raise max_steps "
               "(--max-steps) or loosen rtol (--rtol)")
    elif status == K.NONFINITE:
        what = names[where] if 0 <= where < len(names) else f"component {where}"
        msg = f"non-finite state at t = {t:.9g} s in {what}"
    elif status == K.MAGNET_CONTACT:
        msg = (f"rotor touches the magnet at t = {t:.9g} s on axis {AXIS_NAMES[where]} "
               f"(|x| >= x0 = {params.amb.air_gap:g} m, amb_force_law = pid_nonlinear)")
    elif status == K.TOUCHDOWN:
        kind = TouchdownError
        plane = PLANES[where] if where in (0, 1) else f"plane {where}"
        msg = (f"the rotor left the touchdown-bearing clearance at t = {t:.6g} s in the {plane} bearing plane "
               f"(radius > {1e3 * params.rotor.backup_clearance:g} mm, assumed.backup_clearance); the model has no "
               f"touchdown-bearing contact, so the run stops here{_touchdown_hint(params, omega)}")
    elif status == K.BLOCK_PENETRATION:
        kind = BlockPenetrationError
        msg = (f"block {where} went through its hole wall at t = {t:.6g} s: its penetration exceeds the whole "
               f"radial clearance R_h - R_s = {1e3 * params.blocks.clearance:g} mm (check text.contact_stiffness, "
               "table2.block_mass, table2.hole_radius and the speed)")
    else:
        msg = f"solver status {status} at t = {t:.9g} s"
    raise kind(f"{prefix}{src}: {msg}")


def _touchdown_hint(params: Params, omega: float | None) -> str:
    """Why the rotor touched down: the linear steady state (no blocks) already reaches the clearance, or a
    transient did.  Empty when it cannot be computed (e.g. an unstable linearisation)."""
    from amb_validate.model.frequency_response import linear_steady_state
    from amb_validate.model.rotor import planes_from_centre

    if omega is None:
        return ""
    try:
        y_static, y_hat = linear_steady_state(params, omega)
    except (np.linalg.LinAlgError, ValueError, ZeroDivisionError):
        return ""
    phases = np.exp(1j * np.linspace(0.0, 2.0 * math.pi, 73))
    q = y_static[:4, None] + (y_hat[:4, None] * phases[None, :]).real
    planes = planes_from_centre(params.rotor.bearing_half_span) @ q
    radius = float(np.max(np.hypot(planes[[0, 2]], planes[[1, 3]])))
    rotor = params.rotor
    if radius > rotor.backup_clearance:
        force = rotor.mass * rotor.unbalance_eccentricity * omega**2
        return (f"; the linear steady state without blocks already reaches {1e3 * radius:.4g} mm at the bearings "
                f"(unbalance force m_r e_r w^2 = {force:.4g} N at {omega * 60 / (2 * math.pi):g} r/min): check "
                "table2.unbalance_eccentricity and the speed")
    return (f"; the linear steady state without blocks stays within {1e3 * radius:.4g} mm at the bearings, so a "
            "transient reached the clearance (start state, impacts)")


def check_stability(params: Params, omega: float | None = None) -> None:
    """Refuse a closed loop whose linearisation (blocks off) at the shaft speed is unstable.

    Every force law is checked at the run's speed ``omega`` [rad/s] (default ``params.speed``): eqs. 5/6
    evaluate the controller at the shaft speed, so their K(ω), C(ω), K_d(ω) change with it (below
    ~850 r/min C(ω) > 0 for Table 1: negative damping); the PID laws are linearised at the centre.
    A marginally stable loop (eq. 6's undamped spring) passes.

    Raises
    ------
    UnstableModelError  naming the parameter file, the law, the speed and the eigenvalue
    """
    from amb_validate.model.frequency_response import state_matrix

    omega = params.speed if omega is None else float(omega)
    with np.errstate(all="ignore"):  # an overflowing coefficient is reported below, by name
        a = state_matrix(params, omega)
        packed = pack_params(params, omega=omega)
    _refuse_non_finite(a, packed, params, omega)
    lam = np.linalg.eigvals(a)
    _raise_if_unstable(lam[np.argsort(-lam.real, kind="stable")], params, omega, _law_hint(params, omega))


#: names of the packed parameters, for messages
_PACKED_NAMES = {value: name for name, value in vars(K).items() if name.startswith("P_") and isinstance(value, int)}


def _refuse_non_finite(a: np.ndarray, packed: np.ndarray, params: Params, omega: float, prefix: str = "") -> None:
    """ParameterError when the linearised model's matrix is not finite: a parameter so far out of range
    (e.g. a pole area of 1e308 m^2) that a bearing coefficient overflows; names the packed coefficients."""
    if np.all(np.isfinite(a)):
        return
    with np.errstate(all="ignore"):
        bad = [_PACKED_NAMES.get(i, f"entry {i}") for i in np.flatnonzero(~np.isfinite(packed)) if i < K.P_ALPHA]
    what = f" ({', '.join(bad)} not finite)" if bad else ""
    raise ParameterError(f"{prefix}{_source(params)}: the linearised model at {omega * 60 / (2 * math.pi):g} r/min has "
                         f"non-finite coefficients{what}: a parameter is beyond any physical value")


def _raise_if_unstable(lam: np.ndarray, params: Params, omega: float, hint: str, prefix: str = "") -> None:
    worst = lam[int(np.argmax(lam.real))]
    if worst.real > STABILITY_RTOL * float(np.max(np.abs(lam))):
        law = params.options.amb_force_law
        raise UnstableModelError(
            f"{prefix}{_source(params)}: the closed loop (amb_force_law = {law}) is unstable at "
            f"{omega * 60 / (2 * math.pi):g} r/min: eigenvalue {worst.real:.4g} {worst.imag:+.4g}j 1/s "
            f"(amplitude x e every {1.0 / worst.real:.3g} s, {abs(worst.imag) / (2 * math.pi):.4g} Hz); {hint}; "
            "nothing simulated")


def _law_hint(params: Params, omega: float) -> str:
    """The coefficients behind the law's stability, for the error message."""
    law = params.options.amb_force_law
    amb = params.amb
    if law == "stiffness_damping":
        k, c = float(amb_eq.stiffness(amb, omega)), float(amb_eq.damping(amb, omega))
        return (f"eq. 5 at this speed: K = {k:.4g} N/m, C = {c:.4g} N s/m (restoring and damping need K < 0 "
                "and C < 0); check table1 kp, ki, kd, or the speed")
    if law == "dynamic_stiffness":
        return f"eq. 6 at this speed: K_d = {float(amb_eq.dynamic_stiffness(amb, omega)):.4g} N/m"
    return f"PID linearised at the centre; check table1 kp = {amb.kp:g}, ki = {amb.ki:g}, kd = {amb.kd:g}, tau_d = {amb.tau_d:g}"


def check_stability_packed(packed: np.ndarray, base: Params) -> None:
    """:func:`check_stability` of every row of packed parameter vectors (n_batch, n_par), with the law
    and sensing planes of ``base.options`` and each row's own speed and bearing coefficients."""
    from amb_validate.model.frequency_response import closed_loop_matrix

    law = base.options.amb_force_law
    for i, p in enumerate(np.atleast_2d(packed)):
        sensing = p[K.P_LC] if base.options.amb_sensing == "sensor" else p[K.P_LA]
        common = dict(omega=p[K.P_OMEGA], mass=p[K.P_MR], transverse_moment=p[K.P_J], polar_moment=p[K.P_JZ],
                      bearing_half_span=p[K.P_LA], sensing_half_span=sensing)
        if law == "stiffness_damping":
            a = closed_loop_matrix(law, stiffness=p[K.P_K], damping=p[K.P_C], **common)
            hint = f"eq. 5: K = {p[K.P_K]:.4g} N/m, C = {p[K.P_C]:.4g} N s/m"
        elif law == "dynamic_stiffness":
            a = closed_loop_matrix(law, dynamic_stiffness=p[K.P_KDYN], **common)
            hint = f"eq. 6: K_d = {p[K.P_KDYN]:.4g} N/m"
        else:
            a = closed_loop_matrix(law, displacement_stiffness=p[K.P_KXX], current_stiffness=p[K.P_KIX],
                                   control_gain=p[K.P_GAGS], pid_gains=(p[K.P_KP], p[K.P_KI], p[K.P_KDG], p[K.P_TAUD]),
                                   **common)
            hint = f"PID kp = {p[K.P_KP]:g}, ki = {p[K.P_KI]:g}, kd = {p[K.P_KDG]:g}"
        _refuse_non_finite(a, p, base, float(p[K.P_OMEGA]), prefix=f"batch run {i}: ")
        _raise_if_unstable(np.linalg.eigvals(a), base, float(p[K.P_OMEGA]), hint, prefix=f"batch run {i}: ")


def check_start_inside_clearance(params: Params, y0: np.ndarray, *, from_params: bool) -> None:
    """ParameterError if the initial rotor position lies beyond the touchdown-bearing clearance at a
    bearing plane (a rotor resting on the clearance circle, the lifted start, is inside: the kernels'
    margin ``TOUCHDOWN_MARGIN`` applies)."""
    from amb_validate.model.rotor import planes_from_centre

    c = params.rotor.backup_clearance
    if not c > 0:
        raise ParameterError(f"{_source(params)}: assumed.backup_clearance must be positive, got {c!r} m")
    planes = planes_from_centre(params.rotor.bearing_half_span) @ np.asarray(y0[:4], dtype=float)
    radius = np.hypot(planes[[0, 2]], planes[[1, 3]])
    side = int(np.argmax(radius))
    if radius[side] > c * (1.0 + K.TOUCHDOWN_MARGIN):
        what = "assumed.initial_rotor_displacement puts" if from_params else "the initial state y0 puts"
        raise ParameterError(f"{_source(params)}: {what} the rotor {1e3 * radius[side]:.4g} mm from the centre at "
                             f"the {PLANES[side]} bearing plane, beyond the touchdown-bearing clearance "
                             f"{1e3 * c:g} mm (assumed.backup_clearance)")


def check_max_steps(max_steps) -> int:
    """The step budget as a positive int (ParameterError otherwise)."""
    if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
        raise ParameterError(f"max_steps (--max-steps) must be a positive whole number, got {max_steps!r}")
    return int(max_steps)


# ---------------------------------------------------------------------------------------------------
# Result
# ---------------------------------------------------------------------------------------------------


@dataclass
class SimulationResult:
    """One simulated run.

    Attributes
    ----------
    time : (n,) sample times [s];  states : (n, n_state) full state at the samples (documented layout)
    params : Params (options included);  omega : shaft speed [rad/s] (with a speed profile: ω(0));
    blocks : blocks simulated;  speed_profile : the SpeedProfile followed, or None (constant ``omega``)
    stats : solver statistics (steps, rejected_steps, rhs_evaluations, event_cuts, impacts, wall_time [s]);
        the first run in a process also pays for loading (or, with an empty cache, compiling) the kernels
    impact_time [s], impact_block, impact_peak_force [N] : the impact log (simulated time)
    solver : :class:`SolverSettings` (method, RK4 step, tolerance scaling, event location)
    block_model, block_model_note : the block model integrated and why it differs from the option (or "")
    outputs : names of the outputs put into :meth:`to_dataset`
    time_offset : simulated time minus ``time`` [s] (the run-in of :func:`simulate_matched`; 0 otherwise)
    """

    time: np.ndarray
    states: np.ndarray
    params: Params
    omega: float
    blocks: bool
    stats: dict
    impact_time: np.ndarray
    impact_block: np.ndarray
    impact_peak_force: np.ndarray
    outputs: tuple = DEFAULT_OUTPUTS
    sample_rate: float = DEFAULT_SAMPLE_RATE
    tolerances: dict = field(default_factory=dict)
    time_offset: float = 0.0
    speed_profile: SpeedProfile | None = None
    solver: SolverSettings = field(default_factory=SolverSettings)
    injection: object = None
    #: the block model integrated ("hybrid" or "hertz"; :func:`effective_block_model`) and, when it is not
    #: ``params.options.block_model``, why
    block_model: str = ""
    block_model_note: str = ""

    @property
    def displacement(self) -> np.ndarray:
        """Sensor-plane displacements (n, 2 planes, 2 axes) [m]."""
        q = self.states[:, 0:4]
        xc = q @ planes_from_centre(self.params.rotor.sensor_half_span).T
        return xc.reshape(-1, 2, 2)

    @property
    def rotor_angle(self) -> np.ndarray:
        """Shaft angle φ [rad] at the simulated times ``time + time_offset``: ω t, or the integral of the
        speed profile (φ(0) = 0)."""
        tau = self.time + self.time_offset
        if self.speed_profile is not None:
            return self.speed_profile.angle(tau)
        return self.omega * tau

    @property
    def speed(self) -> np.ndarray:
        """Shaft speed ω(t) at the sample times [rad/s] (simulated times ``time + time_offset``)."""
        if self.speed_profile is not None:
            return self.speed_profile.speed(self.time + self.time_offset)
        return np.full(self.time.shape, self.omega)

    def _forces(self):
        layout = state_layout(self.params, blocks=self.blocks)
        p = pack_params(self.params, omega=self.omega, blocks=self.blocks, speed_profile=self.speed_profile,
                        injection=self.injection)
        opts = option_codes(self.params.options, n_blocks=layout.n_blocks, block_model=self.block_model or None)
        return K.outputs_from_states(self.time + self.time_offset, _kernel_array(self.states), p, opts)

    def to_dataset(self):
        """The common data model of DESIGN.md (``kind = "simulated"``) plus the requested outputs."""
        import xarray as xr

        layout = state_layout(self.params, blocks=self.blocks)
        coords = {"time": ("time", self.time, {"units": "s"}), "plane": PLANES, "axis": AXES}
        data = {}
        data["displacement"] = (("time", "plane", "axis"), self.displacement, {"units": "m", "long_name": "rotor displacement at the sensor planes"})
        if "rotor_angle" in self.outputs:
            data["rotor_angle"] = ("time", self.rotor_angle, {"units": "rad", "long_name": "shaft angle (unbalance direction)"})
        if self.blocks and "block_position" in self.outputs:
            pos = self.states[:, layout.block_pos].reshape(len(self.time), layout.n_blocks, 2)
            data["block_position"] = (("time", "block", "axis"), pos, {"units": "m", "long_name": "block centre, inertial frame"})
            coords["block"] = np.arange(layout.n_blocks)
        if {"contact_force", "amb_force"} & set(self.outputs):
            _delta, fn, fa = self._forces()
            if self.blocks and "contact_force" in self.outputs:
                data["contact_force"] = (("time", "block"), fn, {"units": "N", "long_name": "contact normal force"})
                coords["block"] = np.arange(layout.n_blocks)
            if "amb_force" in self.outputs:
                data["amb_force"] = (("time", "plane", "axis"), fa.reshape(-1, 2, 2), {"units": "N", "long_name": "bearing force"})
        if self.blocks and "impacts" in self.outputs:
            data["impact_time"] = ("impact", self.impact_time - self.time_offset,  # on the time coordinate's scale
                                   {"units": "s", "long_name": "impact time (before the first sample: in the run-in)"})
            data["impact_block"] = ("impact", self.impact_block.astype(np.int64))
            data["impact_peak_force"] = ("impact", self.impact_peak_force, {"units": "N"})
        if self.injection is not None:
            d = self.injection.signal(self.time + self.time_offset).reshape(-1, 2, 2)
            data["injection"] = (("time", "plane", "axis"), d, {
                "units": "m", "long_name": "signal injected at the controller's summing point (e = s + d)"})
        ds = xr.Dataset(data, coords=coords)
        ds.attrs.update(self._attrs())
        if self.injection is not None:
            ds.attrs["injection"] = self.injection.to_json()
        return ds

    def _attrs(self) -> dict:
        opts = asdict(self.params.options)
        return {
            "kind": "simulated",
            "speed_rpm": self._mean_rpm(),
            **self._profile_attrs(),
            "sample_rate": float(self.sample_rate),
            "blocks": int(self.blocks),
            "source_file": self.params.source_file,
            "params_file": self.params.source_file,
            "params_sha256": self.params.source_sha256,
            "params_outside_ranges": json.dumps(outside_ranges(self.params) if self.params.allow_outside_ranges else []),
            "options": json.dumps(opts, sort_keys=True),
            "solver": self.solver.describe(),
            "solver_method": self.solver.method,
            "solver_step": float(self.solver.step) if self.solver.step is not None else float("nan"),
            "solver_tolerance_scaling": self.solver.tolerance_scaling,
            "solver_events": int(self.solver.events),
            "block_model": self.block_model or self.params.options.block_model,
            "block_model_note": self.block_model_note,
            "solver_rtol": float(self.tolerances.get("rtol", float("nan"))),
            "solver_atol": float(self.tolerances.get("atol", float("nan"))),
            "solver_steps": int(self.stats["steps"]),
            "solver_rejected_steps": int(self.stats["rejected_steps"]),
            "solver_rhs_evaluations": int(self.stats["rhs_evaluations"]),
            "solver_event_cuts": int(self.stats["event_cuts"]),
            "solver_wall_time": float(self.stats["wall_time"]),
            "solver_stats": json.dumps(self.stats, sort_keys=True),
            "run_in_s": float(self.time_offset + self.time[0]) if self.time_offset else 0.0,
            "time_offset_s": float(self.time_offset),
        }

    def _summary(self) -> list[tuple[str, str]]:
        """(label, value) pairs of the short views (``repr``, notebook HTML)."""
        n = len(self.time)
        span = float(self.time[-1] - self.time[0]) if n else 0.0
        disp = self.displacement
        ptp = ", ".join(f"{plane} {axis} {1e6 * float(np.ptp(disp[:, i, j])):.3f}"
                        for i, plane in enumerate(PLANES) for j, axis in enumerate(AXES)) if n else "-"
        run_in = f", after a {self.time_offset + float(self.time[0]):.3g} s run-in" if self.time_offset and n else ""
        return [
            ("speed", self._speed_text()),
            ("blocks", "yes" if self.blocks else "no"),
            ("samples", f"{n} over {span:.4g} s at {self.sample_rate:.6g} Hz{run_in}"),
            ("amb_force_law", str(self.params.options.amb_force_law)),
            ("parameters", str(self.params.source_file or "-")),
            ("solver", f"{self.stats.get('steps', 0)} steps, {self.stats.get('impacts', 0)} impacts, "
                       f"{self.stats.get('wall_time', 0.0):.3g} s"),
            ("p-p [µm]", ptp),
        ]

    def __repr__(self) -> str:
        rows = self._summary()
        width = max(len(k) for k, _ in rows)
        return "\n".join(["<amb_validate.SimulationResult>"] + [f"  {k:<{width}}  {v}" for k, v in rows]
                         + ["  (.to_dataset(), .plot(), .save(path))"])

    def _repr_html_(self) -> str:
        import html

        cells = "".join(f"<tr><th style='text-align:left'>{html.escape(k)}</th><td style='text-align:left'>"
                        f"{html.escape(v)}</td></tr>" for k, v in self._summary())
        return f"<div><strong>amb_validate.SimulationResult</strong><table>{cells}</table></div>"

    def _mean_rpm(self) -> float:
        if self.speed_profile is None:
            return float(self.omega * 60.0 / (2.0 * math.pi))
        tau = self.time + self.time_offset
        return self.speed_profile.mean_rpm(float(tau[0]), float(tau[-1]))

    def _profile_attrs(self) -> dict:
        """What a run with a speed profile adds to the attrs (nothing at constant speed)."""
        if self.speed_profile is None:
            return {}
        tau = self.time + self.time_offset
        lo, hi = self.speed_profile.range_rpm(float(tau[0]), float(tau[-1]))
        return {
            "speed_profile": self.speed_profile.to_json(),
            "speed_start_rpm": float(self.speed_profile.rpm(tau[0])),
            "speed_end_rpm": float(self.speed_profile.rpm(tau[-1])),
            "speed_min_rpm": lo,
            "speed_max_rpm": hi,
            "speed_law_reading": ("quasi-static: K(w), C(w), K_d(w) of eqs. 5-6 follow the instantaneous speed"
                                  if self.params.options.amb_force_law in SPEED_DEPENDENT_LAWS
                                  else "time-domain PID: nothing depends on the speed"),
        }

    def _speed_text(self) -> str:
        if self.speed_profile is None:
            return f"{self._mean_rpm():.6g} r/min"
        tau = self.time + self.time_offset
        lo, hi = self.speed_profile.range_rpm(float(tau[0]), float(tau[-1]))
        return f"{lo:.6g} to {hi:.6g} r/min (speed profile)"

    def save(self, path) -> Path:
        """Write :meth:`to_dataset` as netCDF atomically (temporary file in the target folder, then rename)."""
        return write_netcdf_atomic(self.to_dataset(), path)

    def plot(self, **kwargs):
        """Trace of left x [µm] and the left orbit; see :func:`amb_validate.plot.simulation.plot_simulation`."""
        from amb_validate.plot.simulation import plot_simulation

        return plot_simulation(self.to_dataset(), **kwargs)


# ---------------------------------------------------------------------------------------------------
# Running
# ---------------------------------------------------------------------------------------------------


def _kernel_array(a) -> np.ndarray:
    """``a`` as the kernels take every array: float64, C-contiguous and writable (a copy only when needed).

    numba compiles one specialisation per dtype, layout and read-only flag: a read-only view (a broadcast
    row, a slice of a read-only array) or a strided one would compile the whole integrator a second time.
    """
    a = np.ascontiguousarray(a, dtype=float)
    return a if a.flags.writeable else a.copy()


def _stats_dict(stats, wall) -> dict:
    return {
        "steps": int(stats[K.S_STEPS]),
        "rejected_steps": int(stats[K.S_REJECTED]),
        "rhs_evaluations": int(stats[K.S_NFEV]),
        "event_cuts": int(stats[K.S_EVENT_CUTS]),
        "guard_rejections": int(stats[K.S_GUARD]),
        "impacts": int(stats[K.S_NIMPACTS]),
        "impacts_not_logged": int(stats[K.S_DROPPED]),
        "captures": int(stats[K.S_CAPTURES]),
        "releases": int(stats[K.S_RELEASES]),
        "wall_time": float(wall),
    }


def _run_single(params, omega, blocks, t_out, y0, *, rtol, atol, max_steps, max_impacts, progress,
                t_start=None, rotor_fixed=False, chunk_seconds=CHUNK_SECONDS, speed_profile=None,
                solver: SolverSettings | None = None, touchdown: bool = True, injection=None,
                block_model: str | None = None):
    solver = SolverSettings() if solver is None else solver
    layout = state_layout(params, blocks=blocks)
    p = pack_params(params, omega=omega, blocks=blocks, speed_profile=speed_profile, injection=injection)
    if not touchdown:
        p[K.P_BACKUP] = 0.0  # the kernels' touchdown check off (see simulate)
    opts = option_codes(params.options, n_blocks=layout.n_blocks, rotor_fixed=rotor_fixed, events=solver.events,
                        error_norm=solver.error_norm, block_model=block_model)
    omega_tol = omega
    if speed_profile is not None:  # tolerances scaled for the fastest speed of the run
        omega_tol = speed_profile.range_rpm(float(t_out[0] if t_start is None else t_start), float(t_out[-1]))[1] * RPM
    rv, av = tolerance_vectors(params, omega=omega_tol, blocks=blocks, rtol=rtol, atol=atol,
                               scaling=solver.tolerance_scaling)
    n = layout.n_state
    store_idx = np.arange(n, dtype=np.int64)
    states = np.zeros((len(t_out), n))
    imp_time = np.zeros(max_impacts)
    imp_block = np.zeros(max_impacts, dtype=np.int64)
    imp_peak = np.zeros(max_impacts)
    # open impact records, then the hybrid model's block modes (-1: from the state), carried across chunks
    open_imp = -np.ones(2 * layout.n_blocks, dtype=np.int64)
    stats = np.zeros(K.N_STATS)
    y = np.array(y0, dtype=float)
    y_end = np.zeros(n)
    t0 = float(t_out[0]) if t_start is None else float(t_start)
    t1 = float(t_out[-1])
    h_max = t1 - t0
    # chunks of simulated time [t0 + k·c, t0 + (k+1)·c]: the kernel ends steps there (so a single
    # batch call with the same chunk length takes exactly the same steps); the bar updates in between
    n_chunks = max(1, int(math.ceil((t1 - t0) / chunk_seconds - 1e-9)))
    bounds = t0 + np.arange(n_chunks + 1) * chunk_seconds
    bounds[-1] = t1
    if solver.method == "rk4":
        # chunks of whole steps on the run's grid t0 + i·h (bit-identical to one call over the run)
        h = solver.step
        n_rk4 = int(K.rk4_step_count(t0, t1, h))
        per_chunk = max(1, int(round(chunk_seconds / h)))
        steps = np.append(np.arange(0, n_rk4, per_chunk), n_rk4)
        bounds = np.where(steps < n_rk4, t0 + steps * h, t1)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=round(t1 - t0, 9), unit="s", desc="simulate", leave=False, delay=2.0,
                   bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.3f}/{total:.3f} s simulated [{elapsed}<{remaining}]")
    start = _time.perf_counter()
    if t_out[0] == t0:
        states[0] = y
    try:
        for c, (ta, tb) in enumerate(zip(bounds[:-1], bounds[1:])):
            a = int(np.searchsorted(t_out, ta, side="right"))
            b = int(np.searchsorted(t_out, tb, side="right"))
            seg = _kernel_array(t_out[a:b])
            if solver.method == "rk4":
                status = K.integrate_rk4(y, p, opts, t0, t1, solver.step, int(steps[c]), int(steps[c + 1]), seg,
                                         store_idx, states[a:b], imp_time, imp_block, imp_peak, open_imp, stats,
                                         y_end)
            else:
                core = K.integrate_rkf45 if solver.method == "rkf45" else K.integrate_core
                status = core(y, p, opts, float(ta), float(tb), 0.0, seg, rv, av, 0.0, h_max, max_steps, store_idx,
                              states[a:b], imp_time, imp_block, imp_peak, open_imp, stats, y_end)
            raise_for_status(status, stats, params, blocks, omega=omega)
            y = y_end.copy()
            if bar is not None:
                bar.update(float(tb - ta))
    finally:
        if bar is not None:
            bar.close()
    wall = _time.perf_counter() - start
    nimp = int(stats[K.S_NIMPACTS])
    if stats[K.S_DROPPED] > 0:
        warnings.warn(f"impact log full: {int(stats[K.S_DROPPED])} impacts after the first {max_impacts} not logged "
                      "(raise max_impacts)", ImpactLogWarning, stacklevel=3)
    return states, stats, wall, imp_time[:nimp].copy(), imp_block[:nimp].copy(), imp_peak[:nimp].copy()


def sample_times(t_end: float, sample_rate: float) -> np.ndarray:
    """Uniform sample times i/fs from 0 up to and including t_end (rounded to whole samples) [s]."""
    if not (sample_rate > 0 and math.isfinite(sample_rate)):
        raise ParameterError(f"sample rate must be positive, got {sample_rate!r} Hz")
    if not (t_end > 0 and math.isfinite(t_end)):
        raise ParameterError(f"t_end must be positive, got {t_end!r} s")
    n = int(round(t_end * sample_rate))
    check_sample_count(n + 1, f"t_end {t_end:g} s at {sample_rate:g} Hz")
    return np.arange(n + 1) / float(sample_rate)


def check_sample_count(n: int, what: str) -> None:
    """ParameterError unless ``2 <= n <= MAX_OUTPUT_SAMPLES`` output samples (``what`` says where they come from)."""
    if n < 2:
        raise ParameterError(f"{what} gives {n} output sample(s); at least 2 are needed (longer t_end or higher rate)")
    if n > MAX_OUTPUT_SAMPLES:
        raise ParameterError(f"{what} gives {n:.3g} output samples, more than the limit {MAX_OUTPUT_SAMPLES:.3g} "
                             f"(~{n * 8 * 6 / 1e9:.3g} GB of output); shorten t_end or lower the sample rate")


def check_tolerances(rtol: float, atol: float) -> None:
    """ParameterError unless 0 <= rtol < 1 and atol > 0 [m], both finite (NaN or atol <= 0 would never
    accept a step and hang, rtol < 0 or >= 1 would accept any step and give wrong numbers)."""
    try:
        r, a = float(rtol), float(atol)
    except (TypeError, ValueError):
        raise ParameterError(f"tolerances must be numbers, got rtol={rtol!r}, atol={atol!r}") from None
    if not (math.isfinite(r) and 0.0 <= r < 1.0):
        raise ParameterError(f"rtol must be a relative tolerance 0 <= rtol < 1, got {rtol!r}")
    if not (math.isfinite(a) and a > 0.0):
        raise ParameterError(f"atol must be a positive length [m], got {atol!r}")


def simulate(params: Params, *, rpm: float | None = None, t_end: float | None = None,
             sample_rate: float = DEFAULT_SAMPLE_RATE, blocks: bool = True, options=None,
             rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL, outputs=DEFAULT_OUTPUTS,
             t_out=None, y0=None, max_steps: int = DEFAULT_MAX_STEPS, max_impacts: int = 100_000,
             progress: bool | None = None, speed_profile: SpeedProfile | None = None, solver: str = "dopri5",
             step: float | None = None, tolerance_scaling: str = "scaled",
             events: bool | None = None, touchdown: bool = True, injection=None) -> SimulationResult:
    """Simulate the rotor–AMB–block model.

    Parameters
    ----------
    params : Params  parameters (``load_params()``)
    rpm : float, optional  shaft speed [r/min]; default ``params.speed``
    speed_profile : SpeedProfile, optional  a varying speed ω(t) instead of ``rpm`` (run-up, coast-down,
        measured samples): the unbalance force (with its tangential m e ω̇ part), the gyroscopic terms,
        the hole angles and, for eqs. 5–6, K(ω), C(ω), K_d(ω) follow ω(t) (docs/model_equations.md,
        "Variable speed"); ``rotor_angle`` is φ(t) = ∫ω dt and the default initial state uses ω(0).
        A constant profile is the same run as ``rpm``.
    t_end : float, optional  duration [s]; default ``params.duration``
    sample_rate : float  output sample rate [Hz]
    blocks : bool  simulate the assault blocks
    options : dict or ModelOptions, optional  overrides of ``params.options``
    rtol : float  relative tolerance [-];  atol : float  absolute tolerance [m] (see :func:`tolerance_vectors`)
    outputs : names from ``OUTPUTS`` to put into the Dataset (displacement is always there)
    t_out : array, optional  explicit sample times ≥ 0 [s] (increasing)
    y0 : array, optional  initial state at t_out[0]; default ``model.contact.initial_state``, the state at
        t = 0 (the run then starts at 0 even if t_out[0] > 0)
    max_steps, max_impacts : step budget and impact-log capacity
    progress : bool, optional  tqdm bar between chunks of simulated time (shown once a run has taken 2 s);
        default: when stderr is a terminal.  Results do not depend on it.
    solver : "dopri5" (default: variable-step Dormand–Prince 5(4) with error control), "rk4" (classic
        4th-order Runge–Kutta at the constant ``step``; rtol and atol are then unused) or "rkf45"
        (Runge–Kutta–Fehlberg 4(5) advancing the 4th-order solution, error control, no event location)
    step : float, optional  the RK4 step [s] (required with ``solver="rk4"``, refused otherwise).  With
        the blocks pinned, explicit RK4 is stable only below ≈ 6 µs (the ~70 kHz contact).
    tolerance_scaling : DOPRI5 and RKF45: "scaled" (default, :func:`tolerance_vectors`), "uniform" (the same
        rtol and atol [SI unit of each component] for every state component, RMS error norm) or "ode45"
        (uniform, MATLAB ode45's max-norm test |err_i| <= max(atol, rtol·|y_i|)); see :class:`SolverSettings`
    events : bool, optional  DOPRI5 only: locate contact onsets/separations (default True); False steps
        over the contact kinks as a plain variable-step code does

    touchdown : bool  stop the run with :class:`~amb_validate.errors.TouchdownError` when the rotor leaves
        the touchdown-bearing clearance (default).  False integrates the paper's equations as printed,
        which have no touchdown bearing, past it (for numerical studies of the paper's model only: the
        motion beyond the clearance is not the machine's)
    injection : :class:`~amb_validate.model.injection.Injection`, optional  a test signal added to the
        sensed displacement at the controller's summing point (the ISO 14839-3 measurement; PID laws only);
        the Dataset then has ``injection(time, plane, axis)`` [m]

    Raises
    ------
    UnstableModelError  the linearised closed loop is unstable at the speed (:func:`check_stability`;
        refused at once, nothing integrated)
    TouchdownError  the rotor left the touchdown-bearing clearance (``RotorParams.backup_clearance``)
    BlockPenetrationError  a block went through its hole wall
    SolverError  step-size underflow, non-finite state, step budget exhausted, rotor touching the magnet
    ParameterError  bad speed, duration, sample rate, options, step budget, solver arguments (e.g. a step
        without rk4), or a start outside the clearance
    """
    params, omega = _resolve(params, options, rpm)
    max_steps = check_max_steps(max_steps)
    if injection is not None and params.options.amb_force_law not in ("pid", "pid_nonlinear"):
        raise ParameterError(f"injection needs a time-domain controller (amb_force_law pid or pid_nonlinear), "
                             f"not {params.options.amb_force_law}")
    unknown = set(outputs) - set(OUTPUTS)
    if unknown:
        raise ParameterError(f"unknown simulation outputs {sorted(unknown)}; choose from {', '.join(OUTPUTS)}")
    if t_out is None:
        t_end = params.duration if t_end is None else float(t_end)
        t_out = sample_times(t_end, sample_rate)
    else:
        t_out = np.asarray(t_out, dtype=float)
        if t_out.ndim != 1 or len(t_out) < 2 or not np.all(np.diff(t_out) > 0):
            raise ParameterError("t_out must be a strictly increasing 1-D array of at least 2 times")
        check_sample_count(len(t_out), "t_out")
        sample_rate = float((len(t_out) - 1) / (t_out[-1] - t_out[0]))
    if t_out[0] < 0:
        raise ParameterError(f"sample times must not be negative, the first is {t_out[0]!r} s")
    # the default initial state is the state at t = 0 (hole angles α_k): start there, so samples after a
    # later first time follow a run-in; a given y0 is the state at t_out[0]
    t_start = 0.0 if y0 is None else float(t_out[0])
    speed_profile = _resolve_profile(params, speed_profile, rpm, float(t_out[-1]))
    if speed_profile is not None:
        omega = float(speed_profile.speed(0.0))
        if speed_profile.is_constant:  # exactly the constant-speed run
            speed_profile = None
    y0_from_params = y0 is None
    if y0 is None:
        y0 = initial_state(params, omega=omega, blocks=blocks)
    y0 = np.asarray(y0, dtype=float)
    n_state = state_layout(params, blocks=blocks).n_state
    if y0.shape != (n_state,):
        raise ParameterError(f"y0 has shape {y0.shape}, the state has {n_state} components")
    if touchdown:
        check_start_inside_clearance(params, y0, from_params=y0_from_params)
    if speed_profile is None:
        check_stability(params, omega)
    else:  # the closed loop at every speed the run passes (eqs. 5/6 change with it): the knots and ends
        for w in np.unique(np.concatenate([[float(speed_profile.speed(0.0))], speed_profile.omega,
                                           [float(speed_profile.speed(float(t_out[-1])))]])):
            if w > 0:
                check_stability(params, float(w))
    settings = solver_settings(solver, step=step, tolerance_scaling=tolerance_scaling, events=events,
                               span=float(t_out[-1] - t_start), max_steps=max_steps)
    if progress is None:
        import sys

        progress = sys.stderr.isatty()
    omega_min = omega if speed_profile is None else speed_profile.range_rpm(t_start, float(t_out[-1]))[0] * RPM
    block_model, block_note = _block_model_or_warn(params, blocks=blocks, solver=settings, omega_min=omega_min)
    states, stats, wall, it, ib, ip = _run_single(params, omega, blocks, t_out, y0, rtol=rtol, atol=atol,
                                                  max_steps=max_steps, max_impacts=max_impacts, progress=progress,
                                                  t_start=t_start, speed_profile=speed_profile, solver=settings,
                                                  touchdown=touchdown, injection=injection, block_model=block_model)
    return SimulationResult(time=t_out, states=states, params=params, omega=omega, blocks=blocks,
                            stats=_stats_dict(stats, wall), impact_time=it, impact_block=ib, impact_peak_force=ip,
                            outputs=tuple(dict.fromkeys(("displacement",) + tuple(outputs))),
                            sample_rate=float(sample_rate), tolerances={"rtol": rtol, "atol": atol},
                            speed_profile=speed_profile, solver=settings, injection=injection, block_model=block_model,
                            block_model_note=block_note)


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


@dataclass
class BatchResult:
    """Many runs on one time grid: ``displacement`` (n_batch, n_t, 2, 2) [m], ``states`` if kept, stats."""

    time: np.ndarray
    displacement: np.ndarray
    stats: list
    wall_time: float
    states: np.ndarray | None = None
    impacts: list | None = None
    #: kernel status per run (0 = OK); with ``errors="keep"`` failed runs keep NaN displacements after
    #: their failure and ``failures`` holds their messages (None for good runs)
    status: np.ndarray | None = None
    failures: list | None = None
    #: the block model integrated and why it is not the option (as :class:`SimulationResult`)
    block_model: str = ""
    block_model_note: str = ""

    def to_dataset(self):
        """Dataset with dimensions (run, time, plane, axis)."""
        import xarray as xr

        ds = xr.Dataset({"displacement": (("run", "time", "plane", "axis"), self.displacement, {"units": "m"})},
                        coords={"run": np.arange(self.displacement.shape[0]), "time": self.time,
                                "plane": PLANES, "axis": AXES})
        ds.attrs.update({"kind": "simulated", "solver_wall_time": float(self.wall_time),
                         "solver_stats": json.dumps(self.stats), "block_model": self.block_model,
                         "block_model_note": self.block_model_note})
        return ds


def _run_batch(settings: SolverSettings, y0, packed, opts, t_start: float, t_out, rv, av, max_steps: int,
               store_idx, max_impacts: int):
    """Every run of a batch through the single-run kernel, on ``numba.get_num_threads()`` threads that each
    take the next run as soon as they finish one.

    Why not the ``prange`` batch kernels: their schedule is static (run i on thread i·T/n), and the runs of
    a batch differ in cost by 10x and more (rattling blocks: steps ~ impacts), so one thread got most of
    the work (1.2-1.3x on 2 CPUs).  The single-run kernels release the GIL, so Python threads run them in
    parallel; they are also the very specialisation :func:`simulate` compiles (no second compile of the
    whole integrator inside a parallel kernel).  Each run is the call ``integrate_batch`` makes (chunk
    ``CHUNK_SECONDS``), so results are bit-identical to it and to :func:`simulate`.

    Returns (status[n], y_store[n, n_t, n_store], stats[n, N_STATS], imp_time[n, max_impacts], imp_block,
    imp_peak), as the batch kernels.
    """
    from concurrent.futures import ThreadPoolExecutor

    import numba

    nbatch, n = y0.shape
    nb = int(opts[K.O_NBLOCKS])
    t_end = float(t_out[-1])
    status = np.zeros(nbatch, dtype=np.int64)
    ys = np.zeros((nbatch, len(t_out), len(store_idx)))
    stats = np.zeros((nbatch, K.N_STATS))
    it = np.zeros((nbatch, max_impacts))
    ib = np.zeros((nbatch, max_impacts), dtype=np.int64)
    ip = np.zeros((nbatch, max_impacts))
    n_rk4 = int(K.rk4_step_count(t_start, t_end, settings.step)) if settings.method == "rk4" else 0
    core = K.integrate_rkf45 if settings.method == "rkf45" else K.integrate_core

    def run(b):
        open_imp = -np.ones(nb, dtype=np.int64)
        y_end = np.zeros(n)
        st = np.zeros(K.N_STATS)  # private: rows of ``stats`` share cache lines between threads
        if settings.method == "rk4":
            status[b] = K.integrate_rk4(y0[b], packed[b], opts, t_start, t_end, settings.step, 0, n_rk4, t_out,
                                        store_idx, ys[b], it[b], ib[b], ip[b], open_imp, st, y_end)
        else:
            status[b] = core(y0[b], packed[b], opts, t_start, t_end, CHUNK_SECONDS, t_out, rv, av, 0.0,
                             t_end - t_start, max_steps, store_idx, ys[b], it[b], ib[b], ip[b], open_imp, st,
                             y_end)
        stats[b] = st

    workers = min(nbatch, numba.get_num_threads())
    if workers <= 1:
        for b in range(nbatch):
            run(b)
    else:
        pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="simulate_batch")
        try:
            for _ in pool.map(run, range(nbatch)):  # re-raises the first exception of a run
                pass
        finally:  # Ctrl-C / SIGTERM: the runs in flight end, the queued ones are dropped
            pool.shutdown(wait=True, cancel_futures=True)
    return status, ys, stats, it, ib, ip


def simulate_batch(params_list, *, base: Params | None = None, rpm: float | None = None, t_end: float | None = None,
                   sample_rate: float = DEFAULT_SAMPLE_RATE, blocks: bool = True, options=None,
                   rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL, y0=None, t_out=None,
                   keep_states: bool = False, max_steps: int = DEFAULT_MAX_STEPS, max_impacts: int = 10_000,
                   solver: str = "dopri5", step: float | None = None, tolerance_scaling: str = "scaled",
                   events: bool | None = None, errors: str = "raise", touchdown: bool = True) -> BatchResult:
    """Run many parameter sets in parallel (one compiled run per thread, no Python per trajectory step).

    Parameters
    ----------
    params_list : list of Params, or array (n_batch, n_par) of packed vectors (:func:`pack_params`)
        With packed vectors, ``base`` gives options, layout, tolerances scales and the default y0.
        All runs must share the options, ``blocks`` and the number of blocks.
    y0 : array (n_batch, n_state), optional  initial states (default: ``initial_state`` of each run)
    keep_states : also return the full states (n_batch, n_t, n_state)
    solver, step, tolerance_scaling, events : as in :func:`simulate` (all solvers run in parallel);
        each run equals the single :func:`simulate` call with the same arguments — except that the
        "scaled" tolerance vectors are the first run's (they depend on L_c, the clearance and the
        pitch radius), so members differing in those take slightly different steps
    touchdown : bool  as in :func:`simulate` (False: the paper's equations past the touchdown clearance)
    errors : "raise" (default: the first failed run raises) or "keep" (failed runs are returned with
        ``status`` ≠ 0, their message in ``failures`` and NaN displacement from the failure on; for
        ensembles in which some members are expected to diverge, e.g. RK4 above its stability limit)

    Raises
    ------
    UnstableModelError  a run whose linearised closed loop is unstable at its speed (checked for every
        run before integrating, from its packed vector)
    SolverError  naming the first failed run, its time and state component (TouchdownError, ...)
    ParameterError  bad solver arguments (see :func:`solver_settings`)
    """
    if errors not in ("raise", "keep"):
        raise ParameterError(f"errors must be 'raise' or 'keep', got {errors!r}")
    max_steps = check_max_steps(max_steps)
    if isinstance(params_list, np.ndarray):
        if base is None:
            raise ParameterError("simulate_batch with packed parameter vectors needs base=Params")
        base, omega = _resolve(base, options, rpm)
        packed = _kernel_array(params_list)
        runs = [base] * packed.shape[0]
    else:
        runs = [_resolve(pr, options, rpm)[0] for pr in params_list]
        if not runs:
            raise ParameterError("simulate_batch needs at least one parameter set")
        base = runs[0]
        omega = _resolve(base, None, rpm)[1]
        if any(r.options != base.options for r in runs):
            raise ParameterError("simulate_batch: all parameter sets must share the model options")
        packed = np.stack([pack_params(r, omega=_resolve(r, None, rpm)[1], blocks=blocks) for r in runs])
    layout = state_layout(base, blocks=blocks)
    if packed.shape[1] != K.n_params(layout.n_blocks):
        raise ParameterError(f"packed parameters have {packed.shape[1]} entries, expected {K.n_params(layout.n_blocks)}")
    if t_out is None:
        t_out = sample_times(base.duration if t_end is None else float(t_end), sample_rate)
    t_out = _kernel_array(t_out)
    t_start = 0.0 if y0 is None else float(t_out[0])  # as in simulate: the default y0 is the state at t = 0
    y0_from_params = y0 is None
    if y0 is None:
        y0 = np.stack([initial_state(r, omega=float(pk[K.P_OMEGA]), blocks=blocks) for r, pk in zip(runs, packed)])
    y0 = _kernel_array(y0)
    if y0.shape != (packed.shape[0], layout.n_state):
        raise ParameterError(f"y0 has shape {y0.shape}, expected ({packed.shape[0]}, {layout.n_state})")
    for i, (r, row) in enumerate(zip(runs, y0)):
        try:
            if touchdown:
                check_start_inside_clearance(r, row, from_params=y0_from_params)
        except ParameterError as exc:
            raise ParameterError(f"batch run {i}: {exc}") from None
    if not touchdown:
        packed = packed.copy()
        packed[:, K.P_BACKUP] = 0.0  # the kernels' touchdown check off
    check_stability_packed(packed, base)
    settings = solver_settings(solver, step=step, tolerance_scaling=tolerance_scaling, events=events,
                               span=float(t_out[-1] - t_start), max_steps=max_steps)
    block_model, block_note = _block_model_or_warn(base, blocks=blocks, solver=settings,
                                                   omega_min=float(np.min(packed[:, K.P_OMEGA])))
    opts = option_codes(base.options, n_blocks=layout.n_blocks, events=settings.events,
                        error_norm=settings.error_norm, block_model=block_model)
    rv, av = tolerance_vectors(base, omega=omega, blocks=blocks, rtol=rtol, atol=atol,
                               scaling=settings.tolerance_scaling)
    store_idx = np.arange(layout.n_state if keep_states else 4, dtype=np.int64)
    start = _time.perf_counter()
    status, ys, stats, it, ib, ip = _run_batch(settings, y0, packed, opts, t_start, t_out, rv, av, max_steps,
                                               store_idx, max_impacts)
    wall = _time.perf_counter() - start
    failures = [None] * len(status)
    for i, st in enumerate(status):
        try:
            raise_for_status(int(st), stats[i], runs[i], blocks, prefix=f"batch run {i}: ",
                             omega=float(packed[i, K.P_OMEGA]))
        except SolverError as exc:
            if errors == "raise":
                raise
            failures[i] = str(exc)
            ys[i, t_out > stats[i, K.S_TFAIL]] = np.nan
    # each run at its own sensor planes (members may differ in L_c)
    xc = np.stack([ys[i, :, 0:4] @ planes_from_centre(float(packed[i, K.P_LC])).T for i in range(len(status))])
    impacts = []
    for i in range(len(status)):
        n = int(stats[i, K.S_NIMPACTS])
        impacts.append({"time": it[i, :n].copy(), "block": ib[i, :n].copy(), "peak_force": ip[i, :n].copy()})
    return BatchResult(time=t_out, displacement=xc.reshape(len(status), len(t_out), 2, 2),
                       stats=[_stats_dict(s, wall) for s in stats], wall_time=wall,
                       states=ys if keep_states else None, impacts=impacts, status=status, failures=failures,
                       block_model=block_model, block_model_note=block_note)


def advance_states(y, packed, base: Params, t0: float, t1: float, *, blocks: bool = True,
                   rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL, max_steps: int = DEFAULT_MAX_STEPS):
    """Advance states y (n_batch, n_state) from t0 to t1 (Kalman predict); returns the new array.

    ``packed`` is (n_batch, n_par) or one vector shared by all rows.  With the hybrid block model the
    block modes of each row come from its state (capture criterion): the call is stateless in them.
    """
    y = np.array(y, dtype=float, ndmin=2, copy=True)
    packed = np.asarray(packed, dtype=float)
    if packed.ndim == 1:
        packed = np.broadcast_to(packed, (y.shape[0], packed.shape[0]))
    packed = _kernel_array(packed)
    layout = state_layout(base, blocks=blocks)
    block_model, _note = _block_model_or_warn(base, blocks=blocks, solver=SolverSettings(),
                                              omega_min=float(np.min(packed[:, K.P_OMEGA])))
    opts = option_codes(base.options, n_blocks=layout.n_blocks, block_model=block_model)
    rv, av = tolerance_vectors(base, omega=float(packed[0, K.P_OMEGA]), blocks=blocks, rtol=rtol, atol=atol)
    status, stats = K.advance_batch(y, packed, opts, float(t0), float(t1), rv, av, 0.0, float(t1 - t0), max_steps)
    for i, st in enumerate(status):
        raise_for_status(int(st), stats[i], base, blocks, prefix=f"state {i}: ", omega=float(packed[i, K.P_OMEGA]))
    return y
