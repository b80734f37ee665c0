"""Mechanisms behind the with/without difference, with closed forms where they exist (issue 7, part 2).

1. **Pinned blocks are added mass.**  A block pressed on its hole wall by the centrifugal load moves with
   the hole; the four holes of an end are 90° apart, so their centripetal terms cancel and what is left
   is a point mass m_s on the rotor axis at its block plane.  With Newton's third law the rotor carries
   +8 m_s and +8 m_s L_s²; with eq. 24 as printed (the rotor feels the force ON the block) it carries
   −8 m_s and −8 m_s L_s² (and the blocks' weight, if any, with the same sign).
   :func:`pinned_equivalent` builds that linear rotor, :func:`linear_time_response` solves it in closed
   form (matrix exponential + the synchronous and static particular solutions).
2. **Free versus forced vibration.**  With eq. 6 (a spring, no damping) the start-up transient never
   decays without blocks; whatever the blocks dissipate comes out of it.  :func:`free_forced_split`
   subtracts the closed-form forced response and measures the free part's envelope per revolution;
   :func:`energy_balance` books the energy of rotor, blocks and contacts against the work of the
   unbalance, which leaves the energy the contact damping dissipated.
3. **What momentum exchange can do.**  :func:`ideal_damper_decay` is a best case: a 1-D oscillator with
   the rotor's free frequency and an ideal impact damper of the blocks' whole mass (all eight acting
   as one, instantaneous impacts, any restitution and clearance), free of every other constraint;
   :func:`ptp_reduction_bound` turns its largest free-vibration decay into the largest p-p reduction
   of the paper's window that it allows.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from amb_validate.model.contact import HERTZ_EXPONENT, initial_state, penetration, state_layout
from amb_validate.model.frequency_response import eigenvalues, linear_steady_state, state_matrix
from amb_validate.model.params import Params
from amb_validate.model.rotor import force_matrix, planes_from_centre

# ---------------------------------------------------------------------------------------------------
# 1. Added mass
# ---------------------------------------------------------------------------------------------------


def pinned_equivalent(params: Params) -> Params:
    """The linear rotor that pinned, co-rotating blocks make: mass and transverse moment changed by
    ±n·m_s and ±n·m_s·L_s² (sign + for ``reaction_sign = "physical"``, − for ``"as_printed"``), the
    unbalance force m_r e_r ω² and, without block gravity, the rotor's weight unchanged."""
    rotor, bl = params.rotor, params.blocks
    sign = 1.0 if params.options.reaction_sign == "physical" else -1.0
    dm = sign * bl.n_blocks * bl.mass
    mass = rotor.mass + dm
    gravity = rotor.gravity
    if not params.options.block_gravity:  # the weight stays m_r g: scale g by m_r / (m_r ± n m_s)
        gravity = tuple(g * rotor.mass / mass for g in rotor.gravity)
    return params.replace(
        rotor__mass=mass,
        rotor__transverse_moment=rotor.transverse_moment + dm * rotor.block_half_span**2,
        rotor__unbalance_eccentricity=rotor.unbalance_eccentricity * rotor.mass / mass,
        rotor__gravity=gravity,
    )


def linear_time_response(params: Params, t, *, omega: float | None = None) -> np.ndarray:
    """Sensor-plane displacement (n, 4) [m] of the linear model without blocks, from its initial state,
    in closed form: y(t) = y_s + Re(ŷ e^{jωt}) + e^{A t} (y(0) − y_s − Re ŷ) (``state_matrix``).

    Valid for the linear laws (eq. 5, eq. 6, pid); ``t`` must be uniformly spaced from 0.
    """
    omega = params.speed if omega is None else float(omega)
    t = np.asarray(t, dtype=float)
    a = state_matrix(params, omega)
    y_s, y_hat = linear_steady_state(params, omega)
    y0 = initial_state(params, omega=omega, blocks=False)
    free0 = y0 - y_s - y_hat.real
    dt = t[1] - t[0] if t.size > 1 else 0.0
    step = expm(a * dt)
    free = np.empty((t.size, a.shape[0]))
    free[0] = expm(a * t[0]) @ free0
    for i in range(1, t.size):
        free[i] = step @ free[i - 1]
    y = y_s + (y_hat[None, :] * np.exp(1j * omega * t)[:, None]).real + free
    return y[:, :4] @ planes_from_centre(params.rotor.sensor_half_span).T


def forced_response(params: Params, t, *, omega: float | None = None) -> np.ndarray:
    """The periodic (static + synchronous) part of :func:`linear_time_response`, (n, 4) [m]."""
    omega = params.speed if omega is None else float(omega)
    t = np.asarray(t, dtype=float)
    y_s, y_hat = linear_steady_state(params, omega)
    y = y_s + (y_hat[None, :] * np.exp(1j * omega * t)[:, None]).real
    return y[:, :4] @ planes_from_centre(params.rotor.sensor_half_span).T


# ---------------------------------------------------------------------------------------------------
# 2. Free vs forced, energy
# ---------------------------------------------------------------------------------------------------


def free_forced_split(params: Params, time, displacement, *, omega: float | None = None) -> dict:
    """Split a left-x trace into the closed-form forced part of the linear model (no blocks) and the
    free rest; envelope of the free part per revolution (RMS·√2) and the equivalent damping ratio of
    its decay, ζ_eq = −d ln(envelope)/dt / ω_f, with ω_f the slowest free frequency [-].

    Parameters
    ----------
    time : (n,) [s];  displacement : (n, 2, 2) or (n, 4) sensor displacements [m]
    """
    omega = params.speed if omega is None else float(omega)
    t = np.asarray(time, dtype=float)
    x = np.asarray(displacement, dtype=float).reshape(t.size, 4)[:, 0]
    forced = forced_response(params, t, omega=omega)[:, 0]
    free = x - forced
    period = 2.0 * math.pi / omega
    n_rev = int(t[-1] // period)
    centres, env = [], []
    for k in range(n_rev):
        sel = (t >= k * period) & (t < (k + 1) * period)
        if sel.sum() > 4:
            centres.append((k + 0.5) * period)
            env.append(math.sqrt(2.0) * float(np.sqrt(np.mean(free[sel] ** 2))))
    centres, env = np.array(centres), np.array(env)
    lam = eigenvalues(params, omega)
    w_f = float(np.min(np.abs(lam.imag[np.abs(lam.imag) > 1.0]))) if np.any(np.abs(lam.imag) > 1.0) else math.nan
    good = env > 0
    zeta = math.nan
    if good.sum() >= 3:
        slope = np.polyfit(centres[good], np.log(env[good]), 1)[0]
        zeta = -slope / w_f
    return {"time": t, "forced": forced, "free": free, "envelope_time": centres, "envelope": env,
            "free_frequency": w_f, "zeta_eq": zeta,
            "ptp": float(np.ptp(x)), "ptp_forced": float(np.ptp(forced)), "ptp_free": float(np.ptp(free))}


def energy_balance(result) -> dict:
    """Energy book of a simulated run with ``amb_force_law = "dynamic_stiffness"`` and Newton's third law.

    E = ½ q̇ᵀMq̇ + ½ qᵀK_q q − F_gᵀq  (rotor: K_q = K_d A T(L_c), symmetric; the gyroscopic term does no
    work) + Σ_k [½ m_s |v_k|² − m_s g·p_k] (blocks, if they feel gravity) + Σ_k K_s δ_k^(19/9)/(19/9)
    (contacts).  dE/dt = P_unbalance − P_damping, so the energy the contact damping dissipated up to t
    is W_d(t) = ∫ P_unbalance dt − (E(t) − E(0)); with c_s = 0 it must stay ~0 (a check of the books).
    Needs the full states (``SimulationResult.states``) on a fine enough time grid for ∫ P_u dt.

    Returns
    -------
    dict of arrays over time [J]: rotor, blocks, contact, total, work_unbalance, dissipated
    """
    params = result.params
    opts = params.options
    if opts.amb_force_law != "dynamic_stiffness" or opts.reaction_sign != "physical":
        raise ValueError("energy_balance needs amb_force_law = dynamic_stiffness and reaction_sign = physical "
                         "(other laws or eq. 24 as printed are not conservative)")
    from amb_validate.model import amb as amb_eq
    from amb_validate.model.rotor import gravity_force, mass_matrix, unbalance_force

    rotor = params.rotor
    t, y, omega = result.time, result.states, result.omega
    q, qd = y[:, 0:4], y[:, 4:8]
    m = mass_matrix(rotor)
    k_q = amb_eq.dynamic_stiffness(params.amb, omega) * force_matrix(rotor.bearing_half_span) @ planes_from_centre(rotor.sensor_half_span)
    e_rotor = 0.5 * np.einsum("ni,ij,nj->n", qd, m, qd) + 0.5 * np.einsum("ni,ij,nj->n", q, k_q, q) - q @ gravity_force(rotor)
    e_blocks = np.zeros_like(t)
    e_contact = np.zeros_like(t)
    if result.blocks:
        layout = state_layout(params, blocks=True)
        bl = params.blocks
        pos = y[:, layout.block_pos].reshape(t.size, -1, 2)
        vel = y[:, layout.block_vel].reshape(t.size, -1, 2)
        e_blocks = 0.5 * bl.mass * np.sum(vel**2, axis=(1, 2))
        if opts.block_gravity:
            e_blocks -= bl.mass * np.sum(pos @ np.asarray(rotor.gravity), axis=1)
        for i in range(t.size):
            pen = penetration(params, q[i], qd[i], pos[i], vel[i], t[i], omega)
            d = np.clip(pen.delta, 0.0, None)
            e_contact[i] = np.sum(bl.contact_stiffness * d ** (HERTZ_EXPONENT + 1.0) / (HERTZ_EXPONENT + 1.0))
    total = e_rotor + e_blocks + e_contact
    f_u = unbalance_force(rotor, omega, t)  # (4, n)
    p_u = np.sum(f_u.T * qd, axis=1)
    w_u = np.concatenate([[0.0], np.cumsum(0.5 * (p_u[1:] + p_u[:-1]) * np.diff(t))])
    return {"time": t, "rotor": e_rotor, "blocks": e_blocks, "contact": e_contact, "total": total,
            "work_unbalance": w_u, "dissipated": w_u - (total - total[0])}


def free_vibration_energy(params: Params, *, omega: float | None = None) -> float:
    """Energy [J] of the free (homogeneous) part of the no-blocks linear response at t = 0 (eq. 6 law):
    ½ q̇ᵀMq̇ + ½ qᵀK_q q of y(0) − y_s − Re ŷ."""
    from amb_validate.model import amb as amb_eq
    from amb_validate.model.rotor import mass_matrix

    omega = params.speed if omega is None else float(omega)
    rotor = params.rotor
    y_s, y_hat = linear_steady_state(params, omega)
    y0 = initial_state(params, omega=omega, blocks=False)
    free0 = y0 - y_s - y_hat.real
    k_q = amb_eq.dynamic_stiffness(params.amb, omega) * force_matrix(rotor.bearing_half_span) @ planes_from_centre(rotor.sensor_half_span)
    q, qd = free0[0:4], free0[4:8]
    return float(0.5 * qd @ mass_matrix(rotor) @ qd + 0.5 * q @ k_q @ q)


# ---------------------------------------------------------------------------------------------------
# 3. The mass-ratio bound
# ---------------------------------------------------------------------------------------------------


def ideal_damper_decay(mass_ratio: float, omega_f: float, t_eval, *, restitutions=(0.0, 0.25, 0.5, 0.75, 1.0),
                       clearances=None, amplitude: float = 1.0, dt_per_period: int = 400) -> dict:
    """Best case of momentum exchange: the free-vibration amplitude left at ``t_eval`` by an ideal impact
    damper, minimised over restitution and clearance.

    A 1-D oscillator (mass 1, frequency ω_f, starting at its amplitude at rest) carries a slot of free
    play ±g/2 in which a point mass μ moves freely; impacts are instantaneous with restitution e and
    conserve momentum.  The block starts at rest at the slot's centre.  All eight blocks acting as one
    in one direction is more than the real 2-D rattling of round blocks in round holes can achieve,
    so the smallest amplitude found is a lower bound on what the real blocks can leave.

    Parameters
    ----------
    mass_ratio : μ = total block mass / rotor mass [-];  omega_f : free frequency [rad/s]
    t_eval : times [s] at which the remaining amplitude is wanted (sorted)
    clearances : slot widths g [in units of ``amplitude``]; default 0.05 … 20 amplitudes (log-spaced)

    Returns
    -------
    dict: ``t`` (t_eval), ``best`` (n_t,) smallest amplitude ratio A(t)/A(0) over the grid, and the
    restitution and clearance that reached it at the last time
    """
    t_eval = np.asarray(t_eval, dtype=float)
    if clearances is None:
        clearances = np.geomspace(0.05, 20.0, 40) * amplitude
    e_grid, g_grid = np.meshgrid(np.asarray(restitutions, dtype=float), np.asarray(clearances, dtype=float),
                                 indexing="ij")
    e, g = e_grid.ravel(), g_grid.ravel()
    n = e.size
    mu = float(mass_ratio)
    dt = 2.0 * math.pi / omega_f / dt_per_period
    x = np.full(n, amplitude)  # oscillator
    v = np.zeros(n)
    xb = x.copy()  # block at the slot centre, at rest
    vb = np.zeros(n)
    w2 = omega_f**2
    amp_at = np.empty((t_eval.size, n))
    t = 0.0
    k_eval = 0
    steps = int(math.ceil(t_eval[-1] / dt)) + 1
    for _ in range(steps):
        while k_eval < t_eval.size and t >= t_eval[k_eval] - 0.5 * dt:
            amp_at[k_eval] = np.sqrt(x**2 + (v / omega_f) ** 2) / amplitude
            k_eval += 1
        if k_eval >= t_eval.size:
            break
        # velocity Verlet for the oscillator, free flight for the block
        v += -0.5 * dt * w2 * x
        x += dt * v
        v += -0.5 * dt * w2 * x
        xb += dt * vb
        rel = xb - x
        hit = ((rel > 0.5 * g) & (vb - v > 0)) | ((rel < -0.5 * g) & (vb - v < 0))
        if hit.any():
            u_rel = vb[hit] - v[hit]
            # momentum conserved, relative velocity reversed and scaled by e
            v_cm = (v[hit] + mu * vb[hit]) / (1.0 + mu)
            vb[hit] = v_cm - e[hit] * u_rel / (1.0 + mu)
            v[hit] = v_cm + e[hit] * mu * u_rel / (1.0 + mu)
            xb[hit] = x[hit] + np.clip(rel[hit], -0.5 * g[hit], 0.5 * g[hit])
        t += dt
    best_idx = np.argmin(amp_at, axis=1)
    last = best_idx[-1]
    return {"t": t_eval, "best": amp_at[np.arange(t_eval.size), best_idx], "restitution": float(e[last]),
            "clearance": float(g[last]), "mass_ratio": mu, "omega_f": omega_f}


def ptp_reduction_with_free_decay(params: Params, t, decay, window, *, omega: float | None = None) -> float:
    """p-p reduction of left x over ``window`` if the free part of the no-blocks linear response were
    multiplied by ``decay(t)`` (forced part unchanged) [-]."""
    t = np.asarray(t, dtype=float)
    full = linear_time_response(params, t, omega=omega)[:, 0]
    forced = forced_response(params, t, omega=omega)[:, 0]
    damped = forced + (full - forced) * decay
    sel = (t >= window[0]) & (t <= window[1])
    return float(1.0 - np.ptp(damped[sel]) / np.ptp(full[sel]))


def required_zeta(params: Params, target: float, window, *, omega: float | None = None,
                  sample_rate: float = 50_000.0) -> float:
    """Modal damping ratio ζ that the free vibration would need (decay e^{−ζ ω_f t}) for the p-p of left x
    over ``window`` to drop by ``target`` (e.g. 0.35); NaN if even ζ → ∞ does not reach it [-]."""
    from scipy.optimize import brentq

    omega = params.speed if omega is None else float(omega)
    t = np.arange(int(round(window[1] * sample_rate)) + 1) / sample_rate
    lam = eigenvalues(params, omega)
    w_f = float(np.min(np.abs(lam.imag[np.abs(lam.imag) > 1.0])))

    def gap(zeta):
        return ptp_reduction_with_free_decay(params, t, np.exp(-zeta * w_f * t), window, omega=omega) - target

    if gap(50.0) < 0:
        return math.nan
    return float(brentq(gap, 0.0, 50.0, xtol=1e-6))


def free_frequency(params: Params, omega: float | None = None) -> float:
    """Slowest free (damped) frequency of the no-blocks linear model at the speed [rad/s]."""
    lam = eigenvalues(params, omega)
    return float(np.min(np.abs(lam.imag[np.abs(lam.imag) > 1.0])))


def ptp_reduction_bound(params: Params, window, *, restitutions=(0.0, 0.25, 0.5, 0.75, 1.0),
                        omega: float | None = None, sample_rate: float = 50_000.0) -> dict:
    """Largest p-p reduction of left x over ``window`` that momentum exchange with blocks of the
    paper's mass ratio allows: the free part of the no-blocks linear response decays as the best ideal
    impact damper (:func:`ideal_damper_decay`, envelope over its restitution × clearance grid at each
    time), the forced part stays as it is [-].  Also returns the damping ratio that the same reduction
    would need, for comparison."""
    omega = params.speed if omega is None else float(omega)
    t = np.arange(int(round(window[1] * sample_rate)) + 1) / sample_rate
    w_f = free_frequency(params, omega)
    knots = np.linspace(0.0, window[1], 41)[1:]
    ideal = ideal_damper_decay(block_mass_ratio(params), w_f, knots, restitutions=restitutions)
    decay = np.interp(t, np.concatenate([[0.0], knots]), np.concatenate([[1.0], ideal["best"]]))
    bound = ptp_reduction_with_free_decay(params, t, decay, window, omega=omega)
    return {"bound": bound, "free_frequency": w_f, "ideal_decay_at_end": float(ideal["best"][-1]),
            "zeta_ideal_at_end": float(-math.log(ideal["best"][-1]) / (w_f * knots[-1])),
            "mass_ratio": block_mass_ratio(params)}


def tuned_absorber_caveat(params: Params, window=(0.0, 0.1), *, pitch_radii=None,
                          sample_rate: float = 50_000.0) -> dict:
    """What a *tuned* absorber of the blocks' mass could do, and why the blocks cannot be one.

    The mass-ratio bound (:func:`ptp_reduction_bound`) covers impact damping.  A tuned vibration
    absorber of mass ratio μ, tuned to the rotor's free mode, damps that mode by up to ζ ≈ √μ/2
    (Den Hartog's optimum gives an equivalent ζ between √(μ/8) and √μ/2 depending on the measure);
    ``reduction_tuned`` is the p-p reduction over ``window`` with the free part decaying as
    e^{−ζ ω_f t} at ζ = √μ/2.  A tuned absorber needs a soft mode of the blocks near the rotor's free
    frequency ω_f.  The blocks' only soft mode is the pendulum along their wall: in a turning hole the
    centrifugal field ω²·r_p acts as gravity on a pendulum of length c (the clearance), so
    ω_pend = ω·√(r_p/c); in a fixed hole under gravity, √(g/c).  Returns the ratios to ω of the
    pendulum (over ``pitch_radii``, default the documented range of the hole pitch radius and its
    nominal value), of √(g/c) and of ω_f.
    """
    omega = params.speed
    mu = block_mass_ratio(params)
    w_f = free_frequency(params, omega)
    zeta = math.sqrt(mu) / 2.0
    t = np.arange(int(round(window[1] * sample_rate)) + 1) / sample_rate
    red = ptp_reduction_with_free_decay(params, t, np.exp(-zeta * w_f * t), window, omega=omega)
    if pitch_radii is None:
        from amb_validate.study.ensemble import assumption_ranges

        rng = assumption_ranges(params)["hole_pitch_radius"]
        pitch_radii = (rng.low, params.blocks.pitch_radius, rng.high)
    cl = params.blocks.clearance
    g = float(np.hypot(*params.rotor.gravity))
    return {"mass_ratio": mu, "zeta_tuned": zeta, "zeta_tuned_den_hartog_low": math.sqrt(mu / 8.0),
            "reduction_tuned": red, "window": list(window), "free_frequency_over_omega": w_f / omega,
            "pendulum_over_omega": [math.sqrt(r / cl) for r in pitch_radii], "pitch_radii_m": list(pitch_radii),
            "gravity_pendulum_over_omega": math.sqrt(g / cl) / omega, "clearance_m": cl}


def critical_speeds(params: Params, rpm_low: float = 1000.0, rpm_high: float = 32000.0, step: float = 10.0) -> list:
    """Rigid-body critical speeds of the no-blocks linear model: speeds Ω at which a damped natural
    frequency Im λ(Ω) equals Ω (the laws' K(ω), C(ω) and the gyroscopic terms follow the speed), as the
    study's summary lists them.

    Returns a list of dicts ``rpm`` [r/min], ``zeta`` (that mode's damping ratio there) [-]: the damped
    reading of :func:`amb_validate.model.critical_speeds.mode_crossings` over ``rpm_low``..``rpm_high``,
    bracketed on a grid of ``step`` [r/min] and refined by Brent's method; a mode pair that is
    degenerate (x and y alike) counts once.
    """
    from amb_validate.model.critical_speeds import mode_crossings

    n_grid = int(round((rpm_high - rpm_low) / step)) + 1
    return [{"rpm": c.speed_rpm, "zeta": c.damping_ratio}
            for c in mode_crossings(params, rpm_low, rpm_high, reading="damped", n_grid=n_grid)]


def block_mass_ratio(params: Params) -> float:
    """μ = n·m_s / m_r [-] (20 g on 2.14 kg in the paper: 0.93 %)."""
    return params.blocks.n_blocks * params.blocks.mass / params.rotor.mass


__all__ = ["pinned_equivalent", "linear_time_response", "forced_response", "free_forced_split", "energy_balance",
           "free_vibration_energy", "ideal_damper_decay", "ptp_reduction_with_free_decay", "required_zeta",
           "block_mass_ratio", "free_frequency", "ptp_reduction_bound", "critical_speeds"]
