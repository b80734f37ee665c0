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
from amb_validate.model.params import ModelOptions, Params
from amb_validate.model.rotor import planes_from_centre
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
#: a closed loop counts as unstable when an eigenvalue's real part exceeds this fraction of the largest
#: |eigenvalue|: the undamped spring of eq. 6 (marginally stable, real parts 0) computes to ~1e-16 of it
STABILITY_RTOL = 1e-9
DEFAULT_MAX_STEPS = 10_000_000


class ImpactLogWarning(AmbValidateWarning):
    """The impact log buffer was full: later impacts are simulated but not logged."""


# ---------------------------------------------------------------------------------------------------
# Packing
# ---------------------------------------------------------------------------------------------------


def pack_params(params: Params, *, omega: float, blocks: bool = True) -> np.ndarray:
    """Packed float64 parameter vector for the kernels (layout: :mod:`amb_validate.sim.kernels` docstring).

    Parameters
    ----------
    params : Params
    omega : float  shaft speed [rad/s]; K(ω), C(ω), K_d(ω) are evaluated at it
    blocks : bool  include the block parameters (hole angles); without blocks the vector is shorter
    """
    amb, rotor, bl = params.amb, params.rotor, params.blocks
    nb = bl.n_blocks if blocks else 0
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


def option_codes(options: ModelOptions, *, n_blocks: int, rotor_fixed: bool = False) -> np.ndarray:
    """Integer option codes for the kernels (indices ``O_*`` of :mod:`amb_validate.sim.kernels`).

    ``rotor_fixed`` holds the rotor at its initial state (a verification configuration, not a model option).
    """
    o = np.zeros(K.N_OPTS, dtype=np.int64)
    o[K.O_LAW] = K.LAW_CODES[options.amb_force_law]
    o[K.O_SENSING] = K.SENSING_CODES[options.amb_sensing]
    o[K.O_HOLES_ROTATE] = int(options.holes_rotate)
    o[K.O_BLOCK_GRAVITY] = int(options.block_gravity)
    o[K.O_REACTION] = K.REACTION_CODES[options.reaction_sign]
    o[K.O_NBLOCKS] = n_blocks
    o[K.O_ROTOR_FIXED] = int(rotor_fixed)
    return o


def tolerance_vectors(params: Params, *, omega: float, blocks: bool, rtol: float, atol: float):
    """Per-component (rtol, atol) vectors of the step-size control.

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
    w_ref = max(omega, 2 * math.pi * 10.0)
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
    params : Params (options included);  omega : shaft speed [rad/s];  blocks : blocks simulated
    stats : solver statistics (steps, rejected_steps, rhs_evaluations, event_cuts, impacts, wall_time [s]);
        the first run in a process also pays for loading (or, with an empty cache, compiling) the kernels
    impact_time [s], impact_block, impact_peak_force [N] : the impact log
    outputs : names of the outputs put into :meth:`to_dataset`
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

    @property
    def displacement(self) -> np.ndarray:
        """Sensor-plane displacements (n, 2 planes, 2 axes) [m]."""
        q = self.states[:, 0:4]
        xc = q @ planes_from_centre(self.params.rotor.sensor_half_span).T
        return xc.reshape(-1, 2, 2)

    @property
    def rotor_angle(self) -> np.ndarray:
        """Shaft angle φ = ω t [rad]."""
        return self.omega * self.time

    def _forces(self):
        layout = state_layout(self.params, blocks=self.blocks)
        p = pack_params(self.params, omega=self.omega, blocks=self.blocks)
        opts = option_codes(self.params.options, n_blocks=layout.n_blocks)
        return K.outputs_from_states(self.time, np.ascontiguousarray(self.states), p, opts)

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
            data["impact_time"] = ("impact", self.impact_time, {"units": "s"})
            data["impact_block"] = ("impact", self.impact_block.astype(np.int64))
            data["impact_peak_force"] = ("impact", self.impact_peak_force, {"units": "N"})
        ds = xr.Dataset(data, coords=coords)
        ds.attrs.update(self._attrs())
        return ds

    def _attrs(self) -> dict:
        opts = asdict(self.params.options)
        return {
            "kind": "simulated",
            "speed_rpm": float(self.omega * 60.0 / (2.0 * math.pi)),
            "sample_rate": float(self.sample_rate),
            "blocks": int(self.blocks),
            "source_file": self.params.source_file,
            "params_file": self.params.source_file,
            "params_sha256": self.params.source_sha256,
            "options": json.dumps(opts, sort_keys=True),
            "solver": "Dormand-Prince 5(4), dense output, contact event location (amb_validate.sim.kernels)",
            "solver_rtol": float(self.tolerances.get("rtol", float("nan"))),
            "solver_atol": float(self.tolerances.get("atol", float("nan"))),
            "solver_steps": int(self.stats["steps"]),
            "solver_rejected_steps": int(self.stats["rejected_steps"]),
            "solver_rhs_evaluations": int(self.stats["rhs_evaluations"]),
            "solver_event_cuts": int(self.stats["event_cuts"]),
            "solver_wall_time": float(self.stats["wall_time"]),
            "solver_stats": json.dumps(self.stats, sort_keys=True),
        }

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


def _stats_dict(stats, wall) -> dict:
    return {
        "steps": int(stats[K.S_STEPS]),
        "rejected_steps": int(stats[K.S_REJECTED]),
        "rhs_evaluations": int(stats[K.S_NFEV]),
        "event_cuts": int(stats[K.S_EVENT_CUTS]),
        "guard_rejections": int(stats[K.S_GUARD]),
        "impacts": int(stats[K.S_NIMPACTS]),
        "impacts_not_logged": int(stats[K.S_DROPPED]),
        "wall_time": float(wall),
    }


def _run_single(params, omega, blocks, t_out, y0, *, rtol, atol, max_steps, max_impacts, progress,
                t_start=None, rotor_fixed=False, chunk_seconds=CHUNK_SECONDS):
    layout = state_layout(params, blocks=blocks)
    p = pack_params(params, omega=omega, blocks=blocks)
    opts = option_codes(params.options, n_blocks=layout.n_blocks, rotor_fixed=rotor_fixed)
    rv, av = tolerance_vectors(params, omega=omega, blocks=blocks, rtol=rtol, atol=atol)
    n = layout.n_state
    store_idx = np.arange(n, dtype=np.int64)
    states = np.zeros((len(t_out), n))
    imp_time = np.zeros(max_impacts)
    imp_block = np.zeros(max_impacts, dtype=np.int64)
    imp_peak = np.zeros(max_impacts)
    open_imp = -np.ones(layout.n_blocks, dtype=np.int64)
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
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=round(t1 - t0, 9), unit="s", desc="simulate", leave=False, delay=2.0,
                   bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.3f}/{total:.3f} s simulated [{elapsed}<{remaining}]")
    start = _time.perf_counter()
    if t_out[0] == t0:
        states[0] = y
    try:
        for ta, tb in zip(bounds[:-1], bounds[1:]):
            a = int(np.searchsorted(t_out, ta, side="right"))
            b = int(np.searchsorted(t_out, tb, side="right"))
            seg = np.ascontiguousarray(t_out[a:b])
            status = K.integrate_core(y, p, opts, float(ta), float(tb), 0.0, seg, rv, av, 0.0, h_max, max_steps,
                                      store_idx, states[a:b], imp_time, imp_block, imp_peak, open_imp, stats, y_end)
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
             progress: bool | None = None) -> SimulationResult:
    """Simulate the rotor–AMB–block model.

    Parameters
    ----------
    params : Params  parameters (``load_params()``)
    rpm : float, optional  shaft speed [r/min]; default ``params.speed``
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

    Raises
    ------
    UnstableModelError  the linearised closed loop is unstable at the speed (:func:`check_stability`;
        refused at once, nothing integrated)
    TouchdownError  the rotor left the touchdown-bearing clearance (``RotorParams.backup_clearance``)
    BlockPenetrationError  a block went through its hole wall
    SolverError  step-size underflow, non-finite state, step budget exhausted, rotor touching the magnet
    ParameterError  bad speed, duration, sample rate, options, step budget, or a start outside the clearance
    """
    params, omega = _resolve(params, options, rpm)
    max_steps = check_max_steps(max_steps)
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
    y0_from_params = y0 is None
    if y0 is None:
        y0 = initial_state(params, omega=omega, blocks=blocks)
    y0 = np.asarray(y0, dtype=float)
    n_state = state_layout(params, blocks=blocks).n_state
    if y0.shape != (n_state,):
        raise ParameterError(f"y0 has shape {y0.shape}, the state has {n_state} components")
    check_start_inside_clearance(params, y0, from_params=y0_from_params)
    check_stability(params, omega)
    if progress is None:
        import sys

        progress = sys.stderr.isatty()
    states, stats, wall, it, ib, ip = _run_single(params, omega, blocks, t_out, y0, rtol=rtol, atol=atol,
                                                  max_steps=max_steps, max_impacts=max_impacts, progress=progress,
                                                  t_start=t_start)
    return SimulationResult(time=t_out, states=states, params=params, omega=omega, blocks=blocks,
                            stats=_stats_dict(stats, wall), impact_time=it, impact_block=ib, impact_peak_force=ip,
                            outputs=tuple(dict.fromkeys(("displacement",) + tuple(outputs))),
                            sample_rate=float(sample_rate), tolerances={"rtol": rtol, "atol": atol})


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
    raise InputError(f"{src}: no speed known (neither attrs['speed_rpm'] nor a rotor_angle variable)")


def simulate_matched(measured_ds, params: Params, **kwargs) -> SimulationResult:
    """Simulate at a measurement's speed, over its duration, at exactly its sample times.

    The speed is ``measured_ds.attrs["speed_rpm"]`` or the mean slope of ``rotor_angle``; the run starts at
    t = 0 (the shaft angle is φ = ωt), so a record whose time starts later is preceded by a run-in.  Other keyword arguments go to :func:`simulate` (``rpm`` overrides the speed).
    """
    if "time" not in measured_ds.coords and "time" not in measured_ds:
        src = measured_ds.attrs.get("source_file", "measurement")
        raise InputError(f"{src}: no 'time' coordinate to match")
    t = np.asarray(measured_ds["time"].values, dtype=float)
    rpm = kwargs.pop("rpm", None)
    if rpm is None:
        rpm = measured_speed_rpm(measured_ds)
    return simulate(params, rpm=rpm, t_out=t, **kwargs)


@dataclass
class BatchResult:
    """Many runs on one time grid: ``displacement`` (n_batch, n_t, 2, 2) [m], ``states`` if kept, stats."""

    time: np.ndarray
    displacement: np.ndarray
    stats: list
    wall_time: float
    states: np.ndarray | None = None
    impacts: list | None = None

    def to_dataset(self):
        """Dataset with dimensions (run, time, plane, axis)."""
        import xarray as xr

        ds = xr.Dataset({"displacement": (("run", "time", "plane", "axis"), self.displacement, {"units": "m"})},
                        coords={"run": np.arange(self.displacement.shape[0]), "time": self.time,
                                "plane": PLANES, "axis": AXES})
        ds.attrs.update({"kind": "simulated", "solver_wall_time": float(self.wall_time),
                         "solver_stats": json.dumps(self.stats)})
        return ds


def simulate_batch(params_list, *, base: Params | None = None, rpm: float | None = None, t_end: float | None = None,
                   sample_rate: float = DEFAULT_SAMPLE_RATE, blocks: bool = True, options=None,
                   rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL, y0=None, t_out=None,
                   keep_states: bool = False, max_steps: int = DEFAULT_MAX_STEPS, max_impacts: int = 10_000) -> BatchResult:
    """Run many parameter sets in parallel (numba ``prange``), one call, no Python per trajectory step.

    Parameters
    ----------
    params_list : list of Params, or array (n_batch, n_par) of packed vectors (:func:`pack_params`)
        With packed vectors, ``base`` gives options, layout, tolerances scales and the default y0.
        All runs must share the options, ``blocks`` and the number of blocks.
    y0 : array (n_batch, n_state), optional  initial states (default: ``initial_state`` of each run)
    keep_states : also return the full states (n_batch, n_t, n_state)

    Raises
    ------
    UnstableModelError  a run whose linearised closed loop is unstable at its speed (checked for every
        run before integrating, from its packed vector)
    SolverError  naming the first failed run, its time and state component (TouchdownError, ...)
    """
    max_steps = check_max_steps(max_steps)
    if isinstance(params_list, np.ndarray):
        if base is None:
            raise ParameterError("simulate_batch with packed parameter vectors needs base=Params")
        base, omega = _resolve(base, options, rpm)
        packed = np.ascontiguousarray(params_list, dtype=float)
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
    t_out = np.ascontiguousarray(t_out, dtype=float)
    t_start = 0.0 if y0 is None else float(t_out[0])  # as in simulate: the default y0 is the state at t = 0
    y0_from_params = y0 is None
    if y0 is None:
        y0 = np.stack([initial_state(r, omega=float(pk[K.P_OMEGA]), blocks=blocks) for r, pk in zip(runs, packed)])
    y0 = np.ascontiguousarray(y0, dtype=float)
    if y0.shape != (packed.shape[0], layout.n_state):
        raise ParameterError(f"y0 has shape {y0.shape}, expected ({packed.shape[0]}, {layout.n_state})")
    for i, (r, row) in enumerate(zip(runs, y0)):
        try:
            check_start_inside_clearance(r, row, from_params=y0_from_params)
        except ParameterError as exc:
            raise ParameterError(f"batch run {i}: {exc}") from None
    check_stability_packed(packed, base)
    opts = option_codes(base.options, n_blocks=layout.n_blocks)
    rv, av = tolerance_vectors(base, omega=omega, blocks=blocks, rtol=rtol, atol=atol)
    store_idx = np.arange(layout.n_state if keep_states else 4, dtype=np.int64)
    start = _time.perf_counter()
    status, ys, stats, it, ib, ip = K.integrate_batch(y0, packed, opts, t_start, CHUNK_SECONDS, t_out, rv, av,
                                                       0.0, float(t_out[-1] - t_start), max_steps, store_idx,
                                                       max_impacts)
    wall = _time.perf_counter() - start
    for i, st in enumerate(status):
        raise_for_status(int(st), stats[i], runs[i], blocks, prefix=f"batch run {i}: ",
                         omega=float(packed[i, K.P_OMEGA]))
    xc = ys[:, :, 0:4] @ planes_from_centre(base.rotor.sensor_half_span).T
    impacts = []
    for i in range(len(status)):
        n = int(stats[i, K.S_NIMPACTS])
        impacts.append({"time": it[i, :n].copy(), "block": ib[i, :n].copy(), "peak_force": ip[i, :n].copy()})
    return BatchResult(time=t_out, displacement=xc.reshape(len(status), len(t_out), 2, 2),
                       stats=[_stats_dict(s, wall) for s in stats], wall_time=wall,
                       states=ys if keep_states else None, impacts=impacts)


def advance_states(y, packed, base: Params, t0: float, t1: float, *, blocks: bool = True,
                   rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL, max_steps: int = DEFAULT_MAX_STEPS):
    """Advance states y (n_batch, n_state) from t0 to t1 (Kalman predict); returns the new array.

    ``packed`` is (n_batch, n_par) or one vector shared by all rows.
    """
    y = np.array(y, dtype=float, ndmin=2, copy=True)
    packed = np.asarray(packed, dtype=float)
    if packed.ndim == 1:
        packed = np.broadcast_to(packed, (y.shape[0], packed.shape[0]))
    packed = np.ascontiguousarray(packed)
    layout = state_layout(base, blocks=blocks)
    opts = option_codes(base.options, n_blocks=layout.n_blocks)
    rv, av = tolerance_vectors(base, omega=float(packed[0, K.P_OMEGA]), blocks=blocks, rtol=rtol, atol=atol)
    status, stats = K.advance_batch(y, packed, opts, float(t0), float(t1), rv, av, 0.0, float(t1 - t0), max_steps)
    for i, st in enumerate(status):
        raise_for_status(int(st), stats[i], base, blocks, prefix=f"state {i}: ", omega=float(packed[i, K.P_OMEGA]))
    return y
