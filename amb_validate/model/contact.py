"""Assault blocks in their holes: eqs. 21–24 of the paper, vectorised over blocks; the state layout.

Blocks 0..n−1 of the left plane (z = −L_s) come first, then the right plane (z = +L_s).  Positions
and velocities are inertial, (x, y) in the block's plane, shape (n_blocks, 2).  See
docs/model_equations.md for the equations and options this module implements.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from amb_validate.model.params import BlockParams, Params
from amb_validate.model.rotor import axis_displacement, initial_coordinates, planes_from_centre, sensing_half_span

#: the Hertz exponent of eq. 21
HERTZ_EXPONENT = 10.0 / 9.0

PID_LAWS = ("pid", "pid_nonlinear")


# ---------------------------------------------------------------------------------------------
# Geometry of the holes
# ---------------------------------------------------------------------------------------------


def block_planes(params: Params) -> np.ndarray:
    """Axial position z_k of each block's plane: −L_s for the left blocks, +L_s for the right [m]."""
    n = params.blocks.blocks_per_end
    ls = params.rotor.block_half_span
    return np.concatenate([np.full(n, -ls), np.full(n, ls)])


def hole_angles(blocks: BlockParams) -> np.ndarray:
    """Hole angles α_k at t = 0, left holes then right holes [rad]."""
    return np.array(blocks.hole_angles_left + blocks.hole_angles_right, dtype=float)


def hole_phase(params: Params, omega: float, t: float) -> tuple[float, float]:
    """Angle φ_h and rate φ̇_h of the holes: (ω t, ω) if option ``holes_rotate`` else (0, 0) [rad, rad/s]."""
    if params.options.holes_rotate:
        return omega * t, omega
    return 0.0, 0.0


def hole_centres(params: Params, q, qdot, t: float, omega: float):
    """Centres c_k and velocities ċ_k of the holes (inertial frame).

    c_k = (x(z_k), y(z_k)) + r_p (cos ψ_k, sin ψ_k),  ċ_k = (ẋ(z_k), ẏ(z_k)) + r_p φ̇_h (−sin ψ_k, cos ψ_k),
    ψ_k = α_k + φ_h.

    Returns
    -------
    centres, velocities : arrays (n_blocks, 2) [m, m/s]
    """
    z = block_planes(params)
    phi_h, rate = hole_phase(params, omega, t)
    psi = hole_angles(params.blocks) + phi_h
    rp = params.blocks.pitch_radius
    cos, sin = np.cos(psi), np.sin(psi)
    ax, ay = axis_displacement(np.asarray(q, dtype=float), z)
    vx, vy = axis_displacement(np.asarray(qdot, dtype=float), z)
    centres = np.column_stack([ax + rp * cos, ay + rp * sin])
    velocities = np.column_stack([vx - rp * rate * sin, vy + rp * rate * cos])
    return centres, velocities


@dataclass(frozen=True)
class Penetration:
    """Contact kinematics per block: δ [m], δ̇ [m/s], unit normal n (hole centre → block) (n_blocks, 2)."""

    delta: np.ndarray
    delta_dot: np.ndarray
    normal: np.ndarray


def penetration(params: Params, q, qdot, block_pos, block_vel, t: float, omega: float) -> Penetration:
    """Penetration δ = |p − c| − (R_h − R_s) and its rate δ̇ = n·(v − ċ) for every block (eq. 21)."""
    centres, centre_vel = hole_centres(params, q, qdot, t, omega)
    d = np.asarray(block_pos, dtype=float) - centres
    r = np.hypot(d[:, 0], d[:, 1])
    # a block exactly at its hole centre (r = 0) has no normal; it is then far from contact anyway
    safe_r = np.where(r > 0.0, r, 1.0)
    normal = np.where((r > 0.0)[:, None], d / safe_r[:, None], 0.0)
    delta = r - params.blocks.clearance
    delta_dot = np.einsum("ij,ij->i", normal, np.asarray(block_vel, dtype=float) - centre_vel)
    return Penetration(delta=delta, delta_dot=delta_dot, normal=normal)


def hertz_force(blocks: BlockParams, delta, delta_dot):
    """Normal contact force F_n = max(0, K_s δ^(10/9) (1 + c_s δ̇)) for δ > 0, else 0 (eq. 21) [N].

    Never pulling: the damping term cannot make the force negative on the way out.
    """
    delta = np.asarray(delta, dtype=float)
    delta_dot = np.asarray(delta_dot, dtype=float)
    depth = np.maximum(delta, 0.0)
    force = blocks.contact_stiffness * depth**HERTZ_EXPONENT * (1.0 + blocks.contact_damping * delta_dot)
    return np.where(delta > 0.0, np.maximum(force, 0.0), 0.0)


@dataclass(frozen=True)
class BlockForces:
    """Contact forces of one instant.

    Attributes
    ----------
    normal_force : (n_blocks,)  F_n ≥ 0 [N]
    on_blocks : (n_blocks, 2)  contact force on each block, −F_n·n (eq. 22) [N]
    on_rotor_planes : (4,)  F_s = [Σ_left F_x, Σ_left F_y, Σ_right F_x, Σ_right F_y] on the rotor (eq. 24,
        sign per option ``reaction_sign``) [N]
    penetration : Penetration
    """

    normal_force: np.ndarray
    on_blocks: np.ndarray
    on_rotor_planes: np.ndarray
    penetration: Penetration


def block_forces(params: Params, q, qdot, block_pos, block_vel, t: float, omega: float) -> BlockForces:
    """Contact forces on the blocks (eq. 22) and their resultant on the rotor planes F_s (eq. 24).

    ``reaction_sign = "physical"``: the rotor feels +F_n·n (Newton's third law); ``"as_printed"``: the
    rotor feels eq. 22's block force −F_n·n, as eq. 24 with eq. 7 (+S·F_s) literally say.
    """
    pen = penetration(params, q, qdot, block_pos, block_vel, t, omega)
    fn = hertz_force(params.blocks, pen.delta, pen.delta_dot)
    on_blocks = -fn[:, None] * pen.normal
    on_rotor = -on_blocks if params.options.reaction_sign == "physical" else on_blocks
    n = params.blocks.blocks_per_end
    f_s = np.concatenate([on_rotor[:n].sum(axis=0), on_rotor[n:].sum(axis=0)])
    return BlockForces(normal_force=fn, on_blocks=on_blocks, on_rotor_planes=f_s, penetration=pen)


def block_gravity_force(params: Params) -> np.ndarray:
    """Gravity on one block, m_s·g, if option ``block_gravity`` else zero (eq. 23 omits it) [N]."""
    if not params.options.block_gravity:
        return np.zeros(2)
    return params.blocks.mass * np.asarray(params.rotor.gravity, dtype=float)


def pinned_offset(blocks: BlockParams, omega: float) -> float:
    """Static penetration δ₀ of a block pressed on the outer wall of a hole turning at ``omega`` [m].

    K_s δ₀^(10/9) = m_s ω² (r_p + R_h − R_s) (docs/model_equations.md; the δ₀ in the radius is left out:
    it changes δ₀ by about 1e-5 relative at the paper's speed).  Zero for ω = 0.

    Parameters
    ----------
    omega : float  angular rate of the holes [rad/s]
    """
    load = blocks.mass * omega**2 * (blocks.pitch_radius + blocks.clearance)
    return (load / blocks.contact_stiffness) ** (1.0 / HERTZ_EXPONENT)


# ---------------------------------------------------------------------------------------------
# State vector
# ---------------------------------------------------------------------------------------------


def _empty_slice() -> slice:
    return slice(0, 0)


@dataclass(frozen=True)
class StateLayout:
    """Where each part of the state vector lives (one layout for reference, kernels, filters).

    Absent parts (blocks off, a non-PID law) are empty slices, so ``y[layout.pid_int]`` is simply empty.
    Block positions/velocities are interleaved x_0, y_0, x_1, y_1, … : ``y[layout.block_pos].reshape(-1, 2)``.
    """

    q: slice
    qdot: slice
    block_pos: slice
    block_vel: slice
    pid_int: slice
    pid_filt: slice
    n_state: int
    n_blocks: int
    has_pid: bool
    #: the controller chain's states (PID laws, each only with its option; docs/model_equations.md): the
    #: anti-alias filter s_f [m], the amplifier current [A], a sampled controller's held command [A] and its
    #: delay line of m + 1 commands [A] (command k of axis j at ctrl_line.start + 4 k + j)
    antialias: slice = field(default_factory=_empty_slice)
    amplifier: slice = field(default_factory=_empty_slice)
    ctrl_held: slice = field(default_factory=_empty_slice)
    ctrl_line: slice = field(default_factory=_empty_slice)

    @property
    def has_blocks(self) -> bool:
        return self.n_blocks > 0

    def as_dict(self) -> dict:
        return {name: getattr(self, name) for name in ("q", "qdot", "block_pos", "block_vel", "pid_int", "pid_filt",
                                                       "antialias", "amplifier", "ctrl_held", "ctrl_line", "n_state")}


def state_layout(params: Params, *, blocks: bool = True) -> StateLayout:
    """The state layout of docs/model_equations.md for these parameters (law decides the PID states)."""
    n_blocks = params.blocks.n_blocks if blocks else 0
    has_pid = params.options.amb_force_law in PID_LAWS
    k = 8
    block_pos = slice(k, k + 2 * n_blocks)
    k += 2 * n_blocks
    block_vel = slice(k, k + 2 * n_blocks)
    k += 2 * n_blocks
    n_pid = 4 if has_pid else 0
    pid_int = slice(k, k + n_pid)
    k += n_pid
    pid_filt = slice(k, k + n_pid)
    k += n_pid
    parts = {}
    opts = params.options
    sampled = has_pid and opts.controller_sample_rate > 0
    for name, size in (("antialias", 4 if has_pid and opts.antialias_bandwidth > 0 else 0),
                       ("amplifier", 4 if has_pid and opts.amplifier_bandwidth > 0 else 0),
                       ("ctrl_held", 4 if sampled else 0),
                       ("ctrl_line", 4 * (delay_periods(opts) + 1) if sampled else 0)):
        parts[name] = slice(k, k + size)
        k += size
    return StateLayout(q=slice(0, 4), qdot=slice(4, 8), block_pos=block_pos, block_vel=block_vel,
                       pid_int=pid_int, pid_filt=pid_filt, n_state=k, n_blocks=n_blocks, has_pid=has_pid, **parts)


def delay_periods(options) -> int:
    """m: the whole sample periods in ``controller_delay`` of a sampled controller (0 when continuous);
    the rule of :meth:`amb_validate.model.controller.ControllerChain.delay_split`."""
    if not options.controller_sample_rate > 0:
        return 0
    from amb_validate.model.controller import ControllerChain

    return ControllerChain.from_options(options).delay_split()[0]


def initial_blocks(params: Params, q, qdot, omega: float, t: float = 0.0):
    """Initial block positions and velocities (n_blocks, 2) per option ``initial_blocks``.

    ``pinned``: on the outer wall of the hole, at (R_h − R_s + δ₀) from its centre along (cos ψ_k, sin ψ_k),
    co-moving: v_k = ċ_k + φ̇_h ẑ × (p_k − c_k).  ``centred``: at the hole centre, at rest (inertial).
    ``t`` [s] is the time of the state (the holes' angle ψ_k = α_k + φ_h(t)); 0 for a run's start.
    """
    centres, centre_vel = hole_centres(params, q, qdot, t, omega)
    if params.options.initial_blocks == "centred":
        return centres.copy(), np.zeros_like(centres)
    phi_h, rate = hole_phase(params, omega, t)
    psi = hole_angles(params.blocks) + phi_h
    radius = params.blocks.clearance + pinned_offset(params.blocks, rate)
    offset = radius * np.column_stack([np.cos(psi), np.sin(psi)])
    positions = centres + offset
    velocities = centre_vel + rate * np.column_stack([-offset[:, 1], offset[:, 0]])
    return positions, velocities


def initial_state(params: Params, *, omega: float, blocks: bool = True) -> np.ndarray:
    """The initial state vector y0 in the documented layout.

    q(0) from ``RotorParams.initial_displacement`` (sensor planes, via D(L_c)), q̇(0) = 0; blocks per
    option ``initial_blocks``; PID integral I = 0 and filter w = s_a(0) (the derivative starts at zero).

    Parameters
    ----------
    omega : float  shaft speed [rad/s]
    blocks : bool  include the assault blocks
    """
    layout = state_layout(params, blocks=blocks)
    y0 = np.zeros(layout.n_state)
    q0 = initial_coordinates(params.rotor)
    y0[layout.q] = q0
    if blocks:
        pos, vel = initial_blocks(params, q0, np.zeros(4), omega)
        y0[layout.block_pos] = pos.ravel()
        y0[layout.block_vel] = vel.ravel()
    if layout.has_pid:
        s0 = planes_from_centre(sensing_half_span(params)) @ q0
        y0[layout.pid_filt] = s0
        # the controller chain at rest at the start: the filter at s(0), the command of the PID's states
        # there (−G_A G_S kp s(0)) held, in the delay line and in the amplifier
        command = -params.amb.amplifier_gain * params.amb.sensor_gain * params.amb.kp * s0
        if params.options.amb_force_law == "pid_nonlinear":
            command = np.clip(command, -params.amb.current_limit, params.amb.current_limit)
        for part, value in (("antialias", s0), ("amplifier", command), ("ctrl_held", command), ("ctrl_line", command)):
            sl = getattr(layout, part)
            y0[sl] = np.tile(value, (sl.stop - sl.start) // 4)
    return y0


# ---------------------------------------------------------------------------------------------
# One-DOF impact: an independent reference for the contact law
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ImpactResult:
    """One impact of a mass on a Hertz contact: restitution [-], duration [s], peak force [N], max depth [m]."""

    restitution: float
    duration: float
    peak_force: float
    max_penetration: float


def single_impact(mass: float, contact_stiffness: float, contact_damping: float, v_in: float, *,
                  exponent: float = HERTZ_EXPONENT, rtol: float = 1e-10) -> ImpactResult:
    """Integrate m δ̈ = −max(0, K_s δ^n (1 + c δ̇)) from δ = 0, δ̇ = v_in until δ returns to 0.

    Parameters
    ----------
    mass : float  [kg]
    contact_stiffness : float  K_s [N/m^n]
    contact_damping : float  c [s/m]
    v_in : float  approach speed, > 0 [m/s]
    exponent : float  n (10/9 in eq. 21)

    Returns
    -------
    ImpactResult  (restitution = −δ̇_out/v_in)
    """
    if not v_in > 0:
        raise ValueError("single_impact needs an approach speed v_in > 0")
    d_max, t_c = hertz_undamped_impact(mass, contact_stiffness, v_in, exponent=exponent)

    def force(delta, delta_dot):
        return max(0.0, contact_stiffness * max(delta, 0.0) ** exponent * (1.0 + contact_damping * delta_dot))

    def rhs(_t, y):
        return [y[1], -force(y[0], y[1]) / mass]

    def leaves(_t, y):
        return y[0]

    leaves.terminal = True
    leaves.direction = -1.0
    from scipy.integrate import solve_ivp  # scipy at call time: simulate does not need it (start-up time)

    sol = solve_ivp(rhs, (0.0, 4.0 * t_c), [0.0, v_in], method="DOP853", rtol=rtol,
                    atol=[1e-6 * rtol * d_max, 1e-6 * rtol * v_in], events=leaves, dense_output=True,
                    max_step=t_c / 50.0)
    if sol.status != 1 or len(sol.t_events[0]) == 0:
        raise RuntimeError("single_impact: the mass did not leave the contact within 4 undamped contact times")
    t_out = float(sol.t_events[0][0])
    v_out = float(sol.y_events[0][0][1])
    tt = np.linspace(0.0, t_out, 4001)
    yy = sol.sol(tt)
    forces = np.array([force(a, b) for a, b in zip(yy[0], yy[1])])
    return ImpactResult(restitution=-v_out / v_in, duration=t_out, peak_force=float(forces.max()),
                        max_penetration=float(yy[0].max()))


def hertz_undamped_impact(mass: float, contact_stiffness: float, v_in: float, *,
                          exponent: float = HERTZ_EXPONENT) -> tuple[float, float]:
    """Closed form for F = K δ^n without damping: maximum depth and contact duration [m, s].

    Energy: ½ m v² = K δ_max^(n+1)/(n+1);  t_c = 2 ∫₀^δmax dδ / sqrt(v² − 2K δ^(n+1)/((n+1) m))
    = 2 δ_max/(v p) · B(1/p, 1/2) with p = n + 1.
    """
    from scipy.special import beta as beta_function

    p = exponent + 1.0
    d_max = (p * mass * v_in**2 / (2.0 * contact_stiffness)) ** (1.0 / p)
    return d_max, 2.0 * d_max / (v_in * p) * beta_function(1.0 / p, 0.5)


def hertz_contact_time_quadrature(mass: float, contact_stiffness: float, v_in: float, *,
                                  exponent: float = HERTZ_EXPONENT) -> float:
    """The undamped contact duration by numerical quadrature of the energy integral (a second route) [s]."""
    p = exponent + 1.0
    d_max = (p * mass * v_in**2 / (2.0 * contact_stiffness)) ** (1.0 / p)
    # u = δ/δ_max; the integrand 1/sqrt(1 − u^p) has an integrable end singularity: quad's 'alg' weight
    def smooth_part(u):  # sqrt((1 − u)/(1 − u^p)) → sqrt(1/p) as u → 1
        return math.sqrt((1.0 - u) / (1.0 - u**p)) if u < 1.0 else math.sqrt(1.0 / p)

    from scipy.integrate import quad

    value, _ = quad(smooth_part, 0.0, 1.0, weight="alg", wvar=(0.0, -0.5), epsabs=0.0, epsrel=1e-12)
    return 2.0 * d_max / v_in * value


__all__ = [
    "HERTZ_EXPONENT",
    "block_planes",
    "hole_angles",
    "hole_phase",
    "hole_centres",
    "Penetration",
    "penetration",
    "hertz_force",
    "BlockForces",
    "block_forces",
    "block_gravity_force",
    "pinned_offset",
    "StateLayout",
    "state_layout",
    "initial_blocks",
    "initial_state",
    "ImpactResult",
    "single_impact",
    "hertz_undamped_impact",
    "hertz_contact_time_quadrature",
]
