"""The kernels' arguments from a :class:`~amb_validate.model.params.Params`: the packed parameter vector
(:func:`pack_params`, layout documented once in :mod:`amb_validate.sim.kernels`), the integer option codes
(:func:`option_codes`), the solver settings (:class:`SolverSettings`, :func:`solver_settings`), the
per-component tolerances (:func:`tolerance_vectors`), the arrays in the one dtype and layout the kernels are
compiled for (:func:`_kernel_array`) and their statistics read back (:func:`_stats_dict`).

Lowest module of the simulation API: it imports the model and the kernels, nothing of ``sim`` above them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from amb_validate.errors import ParameterError
from amb_validate.model import amb as amb_eq
from amb_validate.model.contact import delay_periods, pinned_offset, state_layout
from amb_validate.model.controller import ControllerChain, eq5_coefficients
from amb_validate.model.params import ModelOptions, Params
from amb_validate.model.speed_profile import SpeedProfile
from amb_validate.sim import kernels as K

DEFAULT_RTOL = 1e-6
DEFAULT_ATOL = 1e-10  # [m]; scaled per state component by :func:`tolerance_vectors`
AXIS_NAMES = ("left x", "left y", "right x", "right y")
PLANES = ["left", "right"]
AXES = ["x", "y"]
#: simulated seconds per kernel call when a progress bar is shown
CHUNK_SECONDS = 0.005
DEFAULT_MAX_STEPS = 10_000_000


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
    chain = ControllerChain.from_options(params.options)
    if omega > 0:  # K(ω), C(ω) are undefined at ω = 0 (the integral term); laws using them need ω > 0
        if chain.is_ideal:
            p[K.P_K] = amb_eq.stiffness(amb, omega)
            p[K.P_C] = amb_eq.damping(amb, omega)
            p[K.P_KDYN] = amb_eq.dynamic_stiffness(amb, omega)
        else:  # eqs. 5/6 read the controller chain at the shaft frequency
            p[K.P_K], p[K.P_C], p[K.P_KDYN] = (float(v) for v in eq5_coefficients(amb, chain, omega))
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
    p[K.P_CTRL_PERIOD] = chain.sample_period
    p[K.P_CTRL_DELAY] = chain.delay
    p[K.P_AMP_TAU] = chain.amplifier_tau
    p[K.P_AA_TAU] = chain.antialias_tau
    p[K.P_UCX], p[K.P_UCY] = rotor.couple_vector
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
    if options.amb_force_law in ("pid", "pid_nonlinear"):  # the controller chain's states (PID laws only)
        if options.controller_sample_rate > 0:
            o[K.O_CONTROLLER] = K.CONTROLLER_SAMPLED
            o[K.O_DELAY_PERIODS] = delay_periods(options)
        elif options.controller_delay > 0:
            raise ParameterError(
                f"controller_delay {options.controller_delay:g} s with a continuous controller "
                "(controller_sample_rate = 0) is a delay differential equation the time-domain simulator does "
                "not integrate: give the rig's controller_sample_rate (the delay then acts on the sampled "
                "controller's output), or use stability / the model's sensitivity, which take the continuous "
                "delay exactly (docs/model_equations.md)")
        o[K.O_AMPLIFIER] = int(options.amplifier_bandwidth > 0)
        o[K.O_ANTIALIAS] = int(options.antialias_bandwidth > 0)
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
    # the controller chain: the filter a displacement [m]; currents [A] weighed as the current atol of
    # displacement makes through the proportional gain (G_A G_S kp atol); the sampled controller's held
    # command and delay line do not move between instants (their error estimate is 0)
    a[layout.antialias] = atol
    current = atol * params.amb.amplifier_gain * params.amb.sensor_gain * params.amb.kp
    a[layout.amplifier] = current
    a[layout.ctrl_held] = current
    a[layout.ctrl_line] = current
    return r, a


def check_max_steps(max_steps) -> int:
    """The step budget as a positive int (ParameterError otherwise)."""
    if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
        raise ParameterError(f"max_steps (--max-steps) must be a positive whole number, got {max_steps!r}")
    return int(max_steps)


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
