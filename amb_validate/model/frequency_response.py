"""Closed-form linear solutions of the model without blocks: unbalance response, gravity sag, eigenvalues.

With the blocks off every AMB law except ``pid_nonlinear`` is linear, so the steady state is the sum of
the synchronous unbalance response x(t) = Re(X̂ e^{jωt}) and the static gravity sag.

- ``stiffness_damping``: (−ω²M + jω(G − A C T_s) − A K T_s) q̂ = F̂
- ``dynamic_stiffness``: (−ω²M + jωG + A K_d T_s) q̂ = F̂
- ``pid`` (and ``pid_nonlinear`` linearised at the centre, unclipped):
  (−ω²M + jωG − A (K_xx T_a − G_A G_S K_ix G_PID(jω) T_s)) q̂ = F̂, the controller states eliminated.

F̂ = m_r e_r ω² e^{jβ} [1, −j, 0, 0] + ω² C [0, 0, j, 1] (C the couple unbalance, :func:`unbalance_phasor`), T_s = T(sensing plane), T_a = T(L_a); sensor output X̂_c = T(L_c) q̂.
K(ω), C(ω), K_d(ω) are evaluated at the shaft speed ω (the paper's reading of eq. 5).

The controller as the rig has it (:mod:`amb_validate.model.controller`): G_PID(jω) becomes the chain's
response (delay, amplifier, anti-alias filter; a sampled PID's describing response, aliases neglected)
and eqs. 5/6 take K, C, K_d from it.  The closed loop's eigenvalues (:func:`closed_loop_eigenvalues`) are
those of the augmented continuous loop (amplifier and filter states; a continuous delay as Padé sections)
or of the exact discrete loop of a sampled controller.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from amb_validate.errors import ParameterError
from amb_validate.model import amb as amb_eq
from amb_validate.model import controller as ctrl
from amb_validate.model.params import Params
from amb_validate.model.rotor import (
    force_matrix,
    gravity_force,
    gyroscopic_matrix,
    mass_matrix,
    planes_from_centre,
    sensing_half_span,
)

PID_LAWS = ("pid", "pid_nonlinear")


def _speed(params: Params, omega):
    return params.speed if omega is None else float(omega)


def _bearing_matrices(params: Params, omega: float):
    """(A, T_s, T_a): bearing force matrix, sensing-plane and bearing-plane kinematics."""
    rotor = params.rotor
    return (force_matrix(rotor.bearing_half_span), planes_from_centre(sensing_half_span(params)),
            planes_from_centre(rotor.bearing_half_span))


def bearing_transfer(params: Params, omega: float, s) -> np.ndarray:
    """H(s) with A·F̂_a = H(s)·q̂ for the linear laws (4×4, complex) [N/m, N].

    For ``stiffness_damping`` and ``dynamic_stiffness`` K, C, K_d are the constants at the shaft speed
    ``omega``; for the PID laws H(s) = A (K_xx T_a − G_A G_S K_ix G_PID(s) T_s).
    """
    amb = params.amb
    a, t_s, t_a = _bearing_matrices(params, omega)
    law = params.options.amb_force_law
    chain = ctrl.chain_of(params)
    if law == "stiffness_damping":
        k, c, _kd = ctrl.eq5_coefficients(amb, chain, omega)
        return a @ ((k + s * c) * t_s)
    if law == "dynamic_stiffness":
        return a @ (-ctrl.eq5_coefficients(amb, chain, omega)[2] * t_s) + 0j
    g_pid = ctrl.controller_transfer(amb, chain, s)
    gain = amb_eq.control_gain(amb) * amb_eq.current_stiffness(amb)
    return a @ (amb_eq.displacement_stiffness(amb) * t_a - gain * g_pid * t_s)


def unbalance_phasor(rotor, omega: float) -> np.ndarray:
    """F̂ (4,) complex: the generalised unbalance force of ``rotor`` at ``omega`` [rad/s], x = Re(F̂ e^{jωt})
    [N, N, N m, N m]: m_r e_r ω² e^{jβ} [1, −j, 0, 0] plus, with a couple unbalance C = |C| e^{jγ}, ω² C [0, 0, j, 1]
    (:mod:`amb_validate.model.unbalance`)."""
    force = rotor.mass * rotor.unbalance_eccentricity * omega**2 * np.exp(1j * rotor.unbalance_phase) * np.array([1.0, -1j, 0.0, 0.0])
    if rotor.unbalance_couple:
        force = force + rotor.unbalance_couple * omega**2 * np.exp(1j * rotor.unbalance_couple_phase) * np.array([0.0, 0.0, 1j, 1.0])
    return force


def unbalance_response(params: Params, omega=None) -> np.ndarray:
    """Complex synchronous amplitudes X̂_c at the sensors [left x, left y, right x, right y] [m].

    x(t) = Re(X̂ e^{jωt}); the unbalance force is m_r e_r ω² (cos(ωt+β), sin(ωt+β)), with the couple
    unbalance's moment (:func:`unbalance_phasor`).  Gyroscopics included.

    Parameters
    ----------
    omega : float or array, optional  shaft speed(s) [rad/s]; default ``params.speed``.  For an array the
        result has shape omega.shape + (4,) (a run-up curve: the law's K(ω), C(ω) follow the speed).
    """
    if omega is not None and np.ndim(omega) > 0:
        speeds = np.asarray(omega, dtype=float)
        flat = [unbalance_response(params, float(w)) for w in speeds.ravel()]
        return np.array(flat).reshape(speeds.shape + (4,))
    omega = _speed(params, omega)
    rotor = params.rotor
    force = unbalance_phasor(rotor, omega)
    s = 1j * omega
    impedance = s**2 * mass_matrix(rotor) + s * gyroscopic_matrix(rotor, omega) - bearing_transfer(params, omega, s)
    q_hat = np.linalg.solve(impedance, force)
    return planes_from_centre(rotor.sensor_half_span) @ q_hat


def influence_coefficients(params: Params, omega=None) -> np.ndarray:
    """(4, 4) complex: the sensor response X̂_c [m] per unit of (Re S, Im S, Re C, Im C) — a static unbalance S
    [kg m] and a couple C [kg m²] (:mod:`amb_validate.model.unbalance`) — of the linear model without blocks.
    An unbalance U in the plane z responds as column 0·Re U + column 1·Im U + z (column 2·Re U + column 3·Im U)."""
    omega = _speed(params, omega)
    rotor = params.rotor
    s = 1j * omega
    impedance = s**2 * mass_matrix(rotor) + s * gyroscopic_matrix(rotor, omega) - bearing_transfer(params, omega, s)
    unit = omega**2 * np.array([[1.0, 1j, 0.0, 0.0], [-1j, 1.0, 0.0, 0.0], [0.0, 0.0, 1j, -1.0], [0.0, 0.0, 1.0, 1j]])
    return planes_from_centre(rotor.sensor_half_span) @ np.linalg.solve(impedance, unit)


def static_sag(params: Params, omega: float | None = None) -> np.ndarray:
    """Static gravity displacement at the sensors [left x, left y, right x, right y] [m].

    Solves −A K T_s q = m g (``dynamic_stiffness``: A K_d T_s q = m g).  With the PID laws the integral
    action drives the sensed displacement to zero in the steady state, so the sag at the sensors is
    zero (exactly, with sensing at the sensors; with ``amb_sensing = "bearing"`` the sensed bearing planes
    are at zero and, the rotor being rigid, so are the sensors).
    """
    omega = _speed(params, omega)
    if params.options.amb_force_law in PID_LAWS:
        return np.zeros(4)
    h0 = bearing_transfer(params, omega, 0.0).real  # stiffness part only: A K T_s (or −A K_d T_s)
    q = np.linalg.solve(-h0, gravity_force(params.rotor))
    return planes_from_centre(params.rotor.sensor_half_span) @ q


def state_matrix(params: Params, omega: float | None = None) -> np.ndarray:
    """First-order matrix A_ss of the linear closed loop without blocks, state [q, q̇] (8) or, for the
    PID laws, [q, q̇, I, w] (16, the layout of the simulator without blocks) [SI].

    With the controller chain (PID laws): [q, q̇, I, w, s_f, i] (the filter and amplifier states, as the
    simulator has them) and, for a continuous delay, its Padé states after them.  A sampled controller
    has no continuous state matrix (ParameterError; :func:`closed_loop_eigenvalues` has its eigenvalues).
    """
    omega = _speed(params, omega)
    amb, rotor = params.amb, params.rotor
    law = params.options.amb_force_law
    chain = ctrl.chain_of(params)
    coefficients = {}
    if law == "stiffness_damping":
        k, c, _kd = ctrl.eq5_coefficients(amb, chain, omega)
        coefficients = {"stiffness": k, "damping": c}
    elif law == "dynamic_stiffness":
        coefficients = {"dynamic_stiffness": ctrl.eq5_coefficients(amb, chain, omega)[2]}
    elif not chain.is_ideal:
        if chain.sampled:
            raise ParameterError(f"{params.source_file or 'parameters'}: the sampled controller "
                                 f"(controller_sample_rate {chain.sample_rate:g} Hz) has no continuous state "
                                 "matrix; its closed loop is discrete (closed_loop_eigenvalues)")
        a_r, b_r, c_s = pid_rotor_plant(params, omega)
        return ctrl.continuous_closed_loop(a_r, b_r, c_s, amb, chain, amb_eq.control_gain(amb))
    else:
        coefficients = {"displacement_stiffness": amb_eq.displacement_stiffness(amb),
                        "current_stiffness": amb_eq.current_stiffness(amb),
                        "control_gain": amb_eq.control_gain(amb),
                        "pid_gains": (amb.kp, amb.ki, amb.kd, amb.tau_d)}
    return closed_loop_matrix(law, omega=omega, mass=rotor.mass, transverse_moment=rotor.transverse_moment,
                              polar_moment=rotor.polar_moment, bearing_half_span=rotor.bearing_half_span,
                              sensing_half_span=sensing_half_span(params), **coefficients)


def closed_loop_matrix(law: str, *, omega, mass, transverse_moment, polar_moment, bearing_half_span,
                       sensing_half_span, stiffness=None, damping=None, dynamic_stiffness=None,
                       displacement_stiffness=None, current_stiffness=None, control_gain=None,
                       pid_gains=None) -> np.ndarray:
    """:func:`state_matrix` from the bearing coefficients themselves (the numbers the simulator's packed
    parameter vector holds), so that a packed vector can be checked without a :class:`Params`.

    Parameters
    ----------
    law : str  ``ModelOptions.amb_force_law``
    omega : float  shaft speed [rad/s];  mass [kg], transverse_moment, polar_moment [kg m²]
    bearing_half_span, sensing_half_span : float  L_a and the sensing planes' half span [m]
    stiffness, damping : K(ω) [N/m], C(ω) [N s/m] of eq. 5 (``stiffness_damping``)
    dynamic_stiffness : K_d(ω) [N/m] of eq. 6 (``dynamic_stiffness``)
    displacement_stiffness, current_stiffness, control_gain : K_xx [N/m], K_ix [N/A], G_A G_S [A/m] (PID laws)
    pid_gains : (kp [-], ki [1/s], kd [s], τd [s]) (PID laws)
    """
    inertia = SimpleNamespace(mass=mass, transverse_moment=transverse_moment, polar_moment=polar_moment)
    m_inv = np.linalg.inv(mass_matrix(inertia))
    gyro = gyroscopic_matrix(inertia, omega)
    a, t_s, t_a = force_matrix(bearing_half_span), planes_from_centre(sensing_half_span), planes_from_centre(bearing_half_span)
    eye, zero = np.eye(4), np.zeros((4, 4))
    if law == "stiffness_damping":
        k_q = a @ (stiffness * t_s)
        c_q = a @ (damping * t_s)
        return np.block([[zero, eye], [m_inv @ k_q, m_inv @ (c_q - gyro)]])
    if law == "dynamic_stiffness":
        k_q = a @ (-dynamic_stiffness * t_s)
        return np.block([[zero, eye], [m_inv @ k_q, -m_inv @ gyro]])
    # PID: i = −g (kp s + ki I + kd (s − w)/τd), s = T_s q;  F = K_xx T_a q + K_ix i
    g, kxx, kix = control_gain, displacement_stiffness, current_stiffness
    kp, ki, kd, tau_d = pid_gains
    di_dq = -g * (kp + kd / tau_d) * t_s
    di_dint = -g * ki * eye
    di_dw = g * kd / tau_d * eye
    acc_q = m_inv @ a @ (kxx * t_a + kix * di_dq)
    acc_int = m_inv @ a @ (kix * di_dint)
    acc_w = m_inv @ a @ (kix * di_dw)
    return np.block([
        [zero, eye, zero, zero],
        [acc_q, -m_inv @ gyro, acc_int, acc_w],
        [t_s, zero, zero, zero],
        [t_s / tau_d, zero, zero, -eye / tau_d],
    ])


def pid_rotor_plant(params: Params, omega: float):
    """(A_r, B_r, C_s) of the rotor on the linearised magnets of the PID laws, without blocks: state
    [q, q̇], input the coil currents [A], output the sensed displacement [m] (what the controller chain
    of :mod:`amb_validate.model.controller` closes)."""
    amb, rotor = params.amb, params.rotor
    return rotor_plant(mass=rotor.mass, transverse_moment=rotor.transverse_moment, polar_moment=rotor.polar_moment,
                       omega=omega, bearing_half_span=rotor.bearing_half_span,
                       sensing_half_span=sensing_half_span(params),
                       displacement_stiffness=np.full(4, amb_eq.displacement_stiffness(amb)),
                       current_stiffness=amb_eq.current_stiffness(amb))


def rotor_plant(*, mass, transverse_moment, polar_moment, omega, bearing_half_span, sensing_half_span,
                displacement_stiffness, current_stiffness):
    """(A_r, B_r, C_s) of M q̈ + G(ω) q̇ = A (K_m T_a q + K_u i), s = T_s q (state [q, q̇]): the plant of
    :func:`pid_rotor_plant` from numbers (a packed parameter vector's).

    ``displacement_stiffness`` K_m (4,) [N/m] per axis, ``current_stiffness`` K_u [N/A]."""
    inertia = SimpleNamespace(mass=mass, transverse_moment=transverse_moment, polar_moment=polar_moment)
    m_inv = np.linalg.inv(mass_matrix(inertia))
    a, t_s, t_a = force_matrix(bearing_half_span), planes_from_centre(sensing_half_span), planes_from_centre(bearing_half_span)
    zero, eye = np.zeros((4, 4)), np.eye(4)
    k_m = np.asarray(displacement_stiffness, dtype=float)
    a_r = np.block([[zero, eye], [m_inv @ a @ (k_m[:, None] * t_a), -m_inv @ gyroscopic_matrix(inertia, omega)]])
    b_r = np.vstack([zero, m_inv @ a * current_stiffness])
    c_s = np.hstack([t_s, zero])
    return a_r, b_r, c_s


def chain_eigenvalues(a_r, b_r, c_s, amb, chain, gain) -> np.ndarray:
    """Eigenvalues [1/s] of a PID law's closed loop around the plant (A_r, B_r, C_s) with the controller
    chain: the continuous loop's (Padé sections for a delay) or ln(z)/T_s of the sampled loop's."""
    if chain.sampled:
        lam, _vec = ctrl.sampled_loop(a_r, b_r, c_s, amb, chain, gain).eigen()
        return lam
    return np.linalg.eigvals(ctrl.continuous_closed_loop(a_r, b_r, c_s, amb, chain, gain))


def closed_loop_eigenvalues(params: Params, omega: float | None = None) -> np.ndarray:
    """Eigenvalues of the linear closed loop without blocks [1/s], any controller chain (module docstring)."""
    omega = _speed(params, omega)
    chain = ctrl.chain_of(params)
    if params.options.amb_force_law in PID_LAWS and chain.sampled:
        a_r, b_r, c_s = pid_rotor_plant(params, omega)
        return chain_eigenvalues(a_r, b_r, c_s, params.amb, chain, amb_eq.control_gain(params.amb))
    return np.linalg.eigvals(state_matrix(params, omega))


def linear_steady_state(params: Params, omega: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The periodic steady state of the linear closed loop without blocks, in the documented state layout.

    y(t) = y_static + Re(ŷ e^{jωt}): the gravity equilibrium (for the PID laws the integral states hold
    the weight and q = 0) plus the synchronous unbalance response, controller states included.  Starting
    a simulation at y_static + Re(ŷ) skips the transients.  (``pid_nonlinear``: the linearisation.)

    Returns
    -------
    y_static : (n,) float,  y_hat : (n,) complex   with n = 8, or 16 for the PID laws
    """
    omega = _speed(params, omega)
    rotor = params.rotor
    chain = ctrl.chain_of(params)
    if params.options.amb_force_law in PID_LAWS and (chain.sampled or chain.delay > 0):
        raise ParameterError(f"{params.source_file or 'parameters'}: the linear steady state is a phasor of the "
                             "continuous loop without delay; this controller is "
                             f"{chain.describe()} (simulate it, or take its 1X from unbalance_response)")
    a_ss = state_matrix(params, omega)
    n = a_ss.shape[0]
    m_inv = np.linalg.inv(mass_matrix(rotor))
    b_gravity = np.zeros(n)
    b_gravity[4:8] = m_inv @ gravity_force(rotor)
    b_unbalance = np.zeros(n, dtype=complex)
    b_unbalance[4:8] = m_inv @ unbalance_phasor(rotor, omega)
    y_static = np.linalg.solve(a_ss, -b_gravity)
    y_hat = np.linalg.solve(1j * omega * np.eye(n) - a_ss, b_unbalance)
    return y_static, y_hat


def eigenvalues(params: Params, omega: float | None = None) -> np.ndarray:
    """Eigenvalues of the linear closed loop (blocks off), sorted by real part, largest first [1/s]."""
    lam = closed_loop_eigenvalues(params, omega)
    return lam[np.argsort(-lam.real, kind="stable")]


def is_stable(params: Params, omega: float | None = None, *, margin: float = 0.0) -> bool:
    """Asymptotic stability of the linear closed loop: every eigenvalue has real part < −margin [1/s].

    ``dynamic_stiffness`` (a spring without damping) is only marginally stable: real parts 0 → False.
    """
    lam = eigenvalues(params, omega)
    scale = np.max(np.abs(lam))
    return bool(np.all(lam.real < -margin - 1e-9 * scale))


def steady_state_amplitude_phase(params: Params, omega: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Synchronous amplitude [m] and phase [rad] per sensor coordinate, x = amp·cos(φ − phase), φ = ωt.

    phase ∈ (−π, π] is the lag of each coordinate behind the unbalance direction.
    """
    x_hat = unbalance_response(params, omega)
    return np.abs(x_hat), np.angle(np.conj(x_hat))


__all__ = [
    "unbalance_phasor",
    "bearing_transfer",
    "unbalance_response",
    "influence_coefficients",
    "static_sag",
    "state_matrix",
    "closed_loop_matrix",
    "closed_loop_eigenvalues",
    "chain_eigenvalues",
    "pid_rotor_plant",
    "rotor_plant",
    "linear_steady_state",
    "eigenvalues",
    "is_stable",
    "steady_state_amplitude_phase",
]
