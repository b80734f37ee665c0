"""What a run refuses, and why: the speed and speed profile resolved (:func:`_resolve`,
:func:`_resolve_profile`), the sample times (:func:`sample_times`, :func:`check_sample_count`), the
closed loop's stability at the run's speeds (:func:`check_stability`, :func:`check_stability_packed`:
:class:`~amb_validate.errors.UnstableModelError` before integrating), the start inside the
touchdown-bearing clearance (:func:`check_start_inside_clearance`), and a kernel's status code turned into
a :class:`~amb_validate.errors.SolverError` saying when and where (:func:`raise_for_status`).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from amb_validate.errors import (
    BlockPenetrationError,
    ParameterError,
    SolverError,
    TouchdownError,
    UnstableModelError,
)
from amb_validate.model.contact import state_layout
from amb_validate.model.params import ModelOptions, Params
from amb_validate.model.speed_profile import SpeedProfile
from amb_validate.sim import kernels as K
from amb_validate.sim.kernel_args import AXIS_NAMES, PLANES, option_codes, pack_params

DEFAULT_SAMPLE_RATE = 50_000.0  # [Hz]
#: most output samples one run may ask for (t_end x sample_rate): beyond it the output arrays alone
#: would take gigabytes (and the run hours), so a typo in --t-end or --sample-rate is refused up front
MAX_OUTPUT_SAMPLES = 20_000_000
#: a closed loop counts as unstable when an eigenvalue's real part exceeds this fraction of the largest
#: |eigenvalue|: the undamped spring of eq. 6 (marginally stable, real parts 0) computes to ~1e-16 of it
STABILITY_RTOL = 1e-9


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
        for part, label in (("antialias", "anti-alias filter"), ("amplifier", "amplifier current"),
                            ("ctrl_held", "held command")):
            if getattr(layout, part).stop > getattr(layout, part).start:
                names += [f"{label} {a}" for a in AXIS_NAMES]
        line = layout.ctrl_line
        names += [f"delay line {k // 4} {AXIS_NAMES[k % 4]}" for k in range(line.stop - line.start)]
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
    from amb_validate.model.frequency_response import PID_LAWS, closed_loop_eigenvalues, state_matrix

    omega = params.speed if omega is None else float(omega)
    sampled = params.options.amb_force_law in PID_LAWS and params.options.controller_sample_rate > 0
    with np.errstate(all="ignore"):  # an overflowing coefficient is reported below, by name
        packed = pack_params(params, omega=omega)
        if sampled:  # the exact discrete closed loop: its eigenvalues ln(z)/T_s (model.controller)
            lam = closed_loop_eigenvalues(params, omega) if np.all(np.isfinite(packed[:K.P_ALPHA])) else packed
            a = np.asarray(lam)
        else:
            a = state_matrix(params, omega)
    _refuse_non_finite(a, packed, params, omega)
    if not sampled:
        lam = np.linalg.eigvals(a)
    _raise_if_unstable(lam[np.argsort(-lam.real, kind="stable")], params, omega, _law_hint(params, omega))


def check_time_domain_controller(params: Params, solver: str = "dopri5") -> None:
    """Refuse what the time-domain simulator cannot integrate honestly with the controller chain: a PID
    law with a delay but no sample rate (a delay differential equation), and a sampled controller with a
    stepper that has no controller instants (RK4, RKF45).  ParameterError naming the options."""
    opts = params.options
    if opts.amb_force_law not in ("pid", "pid_nonlinear"):
        return  # eqs. 5/6: the chain is in K(ω), C(ω), K_d(ω)
    if opts.controller_delay > 0 and not opts.controller_sample_rate > 0:
        option_codes(opts, n_blocks=0)  # its one-line refusal
    if opts.controller_sample_rate > 0 and solver != "dopri5":
        raise ParameterError(f"{_source(params)}: the sampled controller (controller_sample_rate "
                             f"{opts.controller_sample_rate:g} Hz) updates at its sample instants, which only "
                             f"the DOPRI5 stepper makes step ends; solver={solver!r} has none (use dopri5)")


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
    from amb_validate.model.controller import chain_of, eq5_coefficients

    law = params.options.amb_force_law
    amb = params.amb
    if law in ("stiffness_damping", "dynamic_stiffness"):
        k, c, kdyn = (float(v) for v in eq5_coefficients(amb, chain_of(params), omega))
        if law == "dynamic_stiffness":
            return f"eq. 6 at this speed: K_d = {kdyn:.4g} N/m"
        return (f"eq. 5 at this speed: K = {k:.4g} N/m, C = {c:.4g} N s/m (restoring and damping need K < 0 "
                "and C < 0); check table1 kp, ki, kd, or the speed")
    text = f"PID linearised at the centre; check table1 kp = {amb.kp:g}, ki = {amb.ki:g}, kd = {amb.kd:g}, tau_d = {amb.tau_d:g}"
    if not params.options.controller_is_ideal:
        text += f" and the controller ({chain_of(params).describe()})"
    return text


def check_stability_packed(packed: np.ndarray, base: Params) -> None:
    """:func:`check_stability` of every row of packed parameter vectors (n_batch, n_par), with the law
    and sensing planes of ``base.options`` and each row's own speed and bearing coefficients."""
    from amb_validate.model.frequency_response import closed_loop_matrix

    from amb_validate.model.controller import ControllerChain
    from amb_validate.model.frequency_response import chain_eigenvalues, rotor_plant

    law = base.options.amb_force_law
    chain = ControllerChain.from_options(base.options)
    for i, p in enumerate(np.atleast_2d(packed)):
        sensing = p[K.P_LC] if base.options.amb_sensing == "sensor" else p[K.P_LA]
        common = dict(omega=p[K.P_OMEGA], mass=p[K.P_MR], transverse_moment=p[K.P_J], polar_moment=p[K.P_JZ],
                      bearing_half_span=p[K.P_LA], sensing_half_span=sensing)
        if law in ("pid", "pid_nonlinear") and not chain.is_ideal:
            # the PID with the controller chain of the options, the gains of this row
            gains = SimpleNamespace(kp=p[K.P_KP], ki=p[K.P_KI], kd=p[K.P_KDG], tau_d=p[K.P_TAUD])
            with np.errstate(all="ignore"):
                a_r, b_r, c_s = rotor_plant(displacement_stiffness=np.full(4, p[K.P_KXX]),
                                            current_stiffness=p[K.P_KIX], **common)
                finite = np.all(np.isfinite(a_r)) and np.all(np.isfinite(b_r))
                lam = chain_eigenvalues(a_r, b_r, c_s, gains, chain, p[K.P_GAGS]) if finite else np.array([np.nan])
            hint = f"PID kp = {p[K.P_KP]:g}, ki = {p[K.P_KI]:g}, kd = {p[K.P_KDG]:g}, {chain.describe()}"
            _refuse_non_finite(lam, p, base, float(p[K.P_OMEGA]), prefix=f"batch run {i}: ")
            _raise_if_unstable(lam, base, float(p[K.P_OMEGA]), hint, prefix=f"batch run {i}: ")
            continue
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
