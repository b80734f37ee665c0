"""The linear control loop of the rotor on its magnetic bearings: loop gain, sensitivity, closed loop.

One loop per control axis, in the order of DESIGN.md: [left x, left y, right x, right y].  The loop is
broken at the controller's summing point, where ISO 14839-3 injects its test signal d::

    e = s + d              controller input: the sensed displacement s (sensor planes, or bearing planes
                           with ``amb_sensing = "bearing"``) plus the injection
    u = C(s)·e             controller (and amplifier) output
    F = K_m·b + K_u·u      bearing force; b = displacement at the bearing planes (the magnet's negative
                           stiffness acts where the magnet is: non-collocated sensing as the model has it)
    M q̈ + G(ω) q̇ = A F     rigid rotor (eqs. 7–11), s = T_s q, b = T_a q

so that s = P(s)·C(s)·e with the plant P(s) = T_s (M s² + G s − A K_m T_a)⁻¹ A K_u, and e = d − L e with
the loop gain L(s) = −P(s)·C(s) (4×4).  The sensitivity is S(s) = (I + L(s))⁻¹: the transfer from the
injection d to the controller input e, which is what ISO 14839-3 measures.  The per-loop sensitivity of
loop i (all other loops closed) is the diagonal element S_ii; the per-loop gain L_i = 1/S_ii − 1 is the
loop gain of loop i broken at its summing point with the other loops closed, so S_ii = 1/(1 + L_i).

Each force law with a linearisation fills in K_m, K_u, C(s):

===================  ======================  =====  ==========================================
law                  K_m (per axis) [N/m]    K_u    C(s) = u/e
===================  ======================  =====  ==========================================
pid                  K_xx                    K_ix   −G_A G_S G_PID(s)   [A/m]
pid_nonlinear        K_xx (1 + (i_0/I0)²)    K_ix   −G_A G_S G_PID(s), at the operating point
stiffness_damping    0 (in K(ω))             1 N    K(ω) + C(ω) s       [N/m]  (eq. 5, < 0)
dynamic_stiffness    0 (in K_d(ω))           1 N    −K_d(ω)             [N/m]  (eq. 6)
===================  ======================  =====  ==========================================

The controller as the rig has it (:mod:`amb_validate.model.controller`; options ``controller_delay``,
``controller_sample_rate``, ``amplifier_bandwidth``, ``antialias_bandwidth``): for the PID laws C(s) is the
chain's response, exact for a continuous controller (e^{−sT}, the amplifier's and the filter's lags), and a
sampled controller's loop is the exact discrete one at its summing point (where a DSP injects and
measures): L(e^{sT_s}) of the plant discretised with its fractional delay and the discretised PID
(:class:`~amb_validate.model.controller.SampledLoop`), so S is meaningful below the Nyquist frequency.
Eigenvalues: the continuous loop with the amplifier and filter states and a delay as Padé sections, or the
discrete loop's ln(z)/T_s.  The eq. 5/6 laws take the chain in K(ω), C(ω), K_d(ω) at the running speed.

``pid_nonlinear`` is linearised at its gravity-loaded operating point: the integral action holds the
sensed displacement at zero (rigid rotor: q = 0, so b = 0), and each axis carries its share of the weight
with a static control current i_0 = F_0/K_ix (at b = 0 the differential force is exactly K_ix·i).  There
∂F/∂i = K_ix and ∂F/∂b = K_xx·(1 + (i_0/I0)²).  Pinned blocks are added mass (``blocks="pinned"``,
:func:`amb_validate.study.mechanism.pinned_equivalent`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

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

#: force laws that have a linearisation (every law the model has, today)
LINEARISED_LAWS = ("stiffness_damping", "dynamic_stiffness", "pid", "pid_nonlinear")
#: the four control loops, in the order of DESIGN.md
LOOPS = ("left x", "left y", "right x", "right y")
LOOP_KEYS = ("left_x", "left_y", "right_x", "right_y")
BLOCK_READINGS = ("none", "pinned")
RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)


def check_linearisable(params: Params) -> None:
    """ParameterError naming the laws that have a linearisation if ``params``' law has none."""
    law = params.options.amb_force_law
    if law not in LINEARISED_LAWS:
        raise ParameterError(f"amb_force_law = {law!r} has no linearisation; the stability analysis needs one of "
                             f"{', '.join(LINEARISED_LAWS)}")


def effective_params(params: Params, blocks: str = "none") -> Params:
    """The rotor the linear loop sees: as given (``"none"``), or with pinned blocks as added mass."""
    if blocks not in BLOCK_READINGS:
        raise ParameterError(f"blocks must be one of {', '.join(BLOCK_READINGS)}, got {blocks!r}")
    if blocks == "pinned":
        from amb_validate.study.mechanism import pinned_equivalent

        return pinned_equivalent(params)
    return params


def static_bearing_forces(params: Params) -> np.ndarray:
    """Bearing forces that hold the rotor's weight at the centred position, per axis [N]: A F_0 = −m g."""
    rotor = params.rotor
    return np.linalg.solve(force_matrix(rotor.bearing_half_span), -gravity_force(rotor))


def operating_point(params: Params) -> dict:
    """The operating point of the time-domain PID laws under gravity.

    Returns
    -------
    dict with ``current`` (4,) static control currents i_0 [A], ``force`` (4,) static bearing forces [N],
    ``displacement_stiffness`` (4,) ∂F/∂b there [N/m], ``current_stiffness`` ∂F/∂i [N/A].

    Raises
    ------
    ParameterError  (``pid_nonlinear``) the weight needs more than the current limit.
    """
    amb = params.amb
    kxx, kix = amb_eq.displacement_stiffness(amb), amb_eq.current_stiffness(amb)
    force = static_bearing_forces(params)
    current = force / kix
    if params.options.amb_force_law == "pid_nonlinear":
        if np.any(np.abs(current) >= amb.current_limit):
            raise ParameterError(f"pid_nonlinear: holding the weight needs {np.max(np.abs(current)):.4g} A, at or "
                                 f"beyond the current limit {amb.current_limit:g} A: no operating point")
        stiff = kxx * (1.0 + (current / amb.bias_current) ** 2)
    else:  # the linear law of eq. 2: the same K_xx at every current
        stiff = np.full(4, kxx)
    return {"current": current, "force": force, "displacement_stiffness": stiff, "current_stiffness": kix}


@dataclass(frozen=True)
class LinearLoop:
    """The linear loop at one shaft speed (module docstring).  Build it with :func:`linear_loop`.

    Attributes
    ----------
    params : Params  the effective parameters (pinned blocks as added mass)
    omega : shaft speed [rad/s];  blocks : "none" or "pinned";  law : the force law
    magnet_stiffness : (4,) K_m [N/m];  input_gain : K_u [N/A, or 1 for the eq. 5/6 laws]
    operating_current : (4,) static control currents of the PID laws [A] (zeros for eqs. 5/6)
    """

    params: Params
    omega: float
    blocks: str
    law: str
    magnet_stiffness: np.ndarray
    input_gain: float
    operating_current: np.ndarray
    #: the controller as the rig has it (the options' :class:`~amb_validate.model.controller.ControllerChain`)
    chain: ctrl.ControllerChain = field(default_factory=ctrl.ControllerChain)

    # --- pieces -----------------------------------------------------------------------------------

    @property
    def _t_s(self):
        return planes_from_centre(sensing_half_span(self.params))

    @property
    def _t_a(self):
        return planes_from_centre(self.params.rotor.bearing_half_span)

    @property
    def _a(self):
        return force_matrix(self.params.rotor.bearing_half_span)

    def controller(self, s) -> np.ndarray:
        """C(s) = u/e per axis (scalar, the same on every axis), for complex s [A/m or N/m]; any shape."""
        s = np.asarray(s, dtype=complex)
        amb = self.params.amb
        if self.law in ("pid", "pid_nonlinear"):
            if self.chain.is_ideal:
                return -amb_eq.control_gain(amb) * amb_eq.pid_transfer(amb, s)
            return -amb_eq.control_gain(amb) * ctrl.controller_transfer(amb, self.chain, s)
        k, c, kdyn = self._coefficients
        if self.law == "stiffness_damping":
            return k + s * c
        return np.full(s.shape, -kdyn, dtype=complex)

    @functools.cached_property
    def _coefficients(self):
        """K, C, K_d of eqs. 5/6 at the running speed, with the controller chain."""
        k, c, kdyn = ctrl.eq5_coefficients(self.params.amb, self.chain, self.omega)
        return float(k), float(c), float(kdyn)

    @property
    def sampled(self) -> bool:
        """A PID law run by a sampled controller: the loop is discrete (module docstring)."""
        return self.law in ("pid", "pid_nonlinear") and self.chain.sampled

    @functools.cached_property
    def discrete(self) -> "ctrl.SampledLoop":
        """The exact discrete loop of a sampled controller (:class:`~amb_validate.model.controller.SampledLoop`)."""
        if not self.sampled:
            raise ParameterError("the loop's controller is continuous: no discrete loop")
        a_r, b_r, c_p, _c_v = self._rotor_plant()
        return ctrl.sampled_loop(a_r, b_r, c_p, self.params.amb, self.chain, amb_eq.control_gain(self.params.amb))

    def plant(self, s) -> np.ndarray:
        """P(s) = T_s (M s² + G s − A K_m T_a)⁻¹ A K_u: controller output → sensed displacement, (..., 4, 4)."""
        s = np.asarray(s, dtype=complex)[..., None, None]
        rotor = self.params.rotor
        stiff = self._a @ (self.magnet_stiffness[:, None] * self._t_a)
        impedance = s**2 * mass_matrix(rotor) + s * gyroscopic_matrix(rotor, self.omega) - stiff
        return self._t_s @ np.linalg.solve(impedance, np.broadcast_to(self._a * self.input_gain, impedance.shape))

    def loop_gain(self, s) -> np.ndarray:
        """L(s) = −P(s)·C(s), (..., 4, 4): e = d − L e.  A sampled controller's: L_d(e^{sT_s}), the exact
        discrete loop (meaningful on s = jω below the Nyquist frequency)."""
        if self.sampled:
            return self.discrete.loop_gain(np.exp(np.asarray(s, dtype=complex) * self.chain.sample_period))
        return -self.plant(s) * np.asarray(self.controller(s))[..., None, None]

    def sensitivity(self, s) -> np.ndarray:
        """S(s) = (I + L(s))⁻¹, (..., 4, 4): injection d → controller input e."""
        lg = self.loop_gain(s)
        return np.linalg.inv(np.eye(4) + lg)

    # --- state space ------------------------------------------------------------------------------

    def _rotor_plant(self):
        """(A_r, B_r, C_p, C_v): ẋ = A_r x + B_r u (x = [q, q̇], u the controller output), s = C_p x, ṡ = C_v x."""
        rotor = self.params.rotor
        m_inv = np.linalg.inv(mass_matrix(rotor))
        zero, eye = np.zeros((4, 4)), np.eye(4)
        t_s = self._t_s
        a_r = np.block([[zero, eye], [m_inv @ self._a @ (self.magnet_stiffness[:, None] * self._t_a),
                                      -m_inv @ gyroscopic_matrix(rotor, self.omega)]])
        b_r = np.vstack([zero, m_inv @ self._a * self.input_gain])
        return a_r, b_r, np.hstack([t_s, zero]), np.hstack([zero, t_s])

    def state_space(self):
        """A realisation (A, B, C, D) of L(s) = C (sI − A)⁻¹ B + D, input e, state [q, q̇(, I, w)].

        The states are those of the simulator without blocks (docs/model_equations.md): rotor [q, q̇],
        then for the PID laws the integrals I and filter states w of the four controllers.  The PID laws
        with a controller chain have none here (ParameterError): their closed loop is
        :meth:`closed_loop_eigen`'s.
        """
        if self.law in ("pid", "pid_nonlinear") and not self.chain.is_ideal:
            raise ParameterError(f"the loop with {self.chain.describe()} has no realisation of L here; "
                                 "closed_loop_eigen() gives its closed loop")
        zero, eye = np.zeros((4, 4)), np.eye(4)
        a_r, b_r, c_p, c_v = self._rotor_plant()
        amb = self.params.amb
        if self.law in ("pid", "pid_nonlinear"):
            g, tau = amb_eq.control_gain(amb), amb.tau_d
            # controller: İ = e, ẇ = (e − w)/τd, u = −g (kp e + ki I + kd (e − w)/τd)
            a_c = np.block([[zero, zero], [zero, -eye / tau]])
            b_c = np.vstack([eye, eye / tau])
            c_c = -g * np.hstack([amb.ki * eye, -amb.kd / tau * eye])
            d_c = -g * (amb.kp + amb.kd / tau) * eye
            a_l = np.block([[a_r, b_r @ c_c], [np.zeros((8, 8)), a_c]])
            b_l = np.vstack([b_r @ d_c, b_c])
            c_l = -np.hstack([c_p, np.zeros((4, 8))])
            return a_l, b_l, c_l, np.zeros((4, 4))
        k, c, kdyn = self._coefficients
        if self.law == "stiffness_damping":  # e → s = (K C_p + C C_v)(sI − A_r)⁻¹ B_r (C_p B_r = 0, C_p A_r = C_v)
            return a_r, b_r, -(k * c_p + c * c_v), np.zeros((4, 4))
        return a_r, b_r, kdyn * c_p, np.zeros((4, 4))

    def closed_loop_matrix(self) -> np.ndarray:
        """A_cl = A − B (I + D)⁻¹ C of the realisation: the closed loop's state matrix [1/s].  A PID law with a
        continuous controller chain: [q, q̇, I, w, s_f, i, Padé states of the delay]
        (:func:`~amb_validate.model.controller.continuous_closed_loop`); a sampled one has none
        (ParameterError: :meth:`closed_loop_eigen`)."""
        if self.law in ("pid", "pid_nonlinear") and not self.chain.is_ideal:
            if self.sampled:
                raise ParameterError("a sampled controller's closed loop is discrete: closed_loop_eigen()")
            a_r, b_r, c_p, _c_v = self._rotor_plant()
            return ctrl.continuous_closed_loop(a_r, b_r, c_p, self.params.amb, self.chain,
                                               amb_eq.control_gain(self.params.amb))
        a, b, c, d = self.state_space()
        return a - b @ np.linalg.solve(np.eye(4) + d, c)

    def closed_loop_eigen(self):
        """(λ [1/s], eigenvectors) of the closed loop, the rotor's q in the eigenvectors' first 4 rows: of
        :meth:`closed_loop_matrix`, or ln(z)/T_s of a sampled controller's discrete loop (deadbeat states
        of its delay line left out)."""
        if self.sampled:
            return self.discrete.eigen()
        return np.linalg.eig(self.closed_loop_matrix())

    def poles(self) -> np.ndarray:
        """Closed-loop poles (:meth:`closed_loop_eigen`), largest real part first [1/s]."""
        lam = self.closed_loop_eigen()[0]
        return lam[np.argsort(-lam.real, kind="stable")]


def linear_loop(params: Params, omega: float | None = None, *, blocks: str = "none") -> LinearLoop:
    """The linear loop of ``params`` (its force law, sensing plane) at shaft speed ``omega`` [rad/s].

    Parameters
    ----------
    omega : float, optional  shaft speed [rad/s]; default ``params.speed``.  The eq. 5/6 laws evaluate
        K(ω), C(ω), K_d(ω) at it (they need ω > 0); the gyroscopic terms follow it.
    blocks : "none" (the rotor alone) or "pinned" (blocks pinned to their hole walls: added mass)

    Raises
    ------
    ParameterError  a law without a linearisation, bad ``blocks``, ω ≤ 0 with an eq. 5/6 law, no
        operating point of ``pid_nonlinear``
    """
    check_linearisable(params)
    law = params.options.amb_force_law
    omega = params.speed if omega is None else float(omega)
    if not (math.isfinite(omega) and omega >= 0):
        raise ParameterError(f"shaft speed must be >= 0, got {omega!r} rad/s")
    if law in ("stiffness_damping", "dynamic_stiffness") and omega <= 0:
        raise ParameterError(f"amb_force_law = {law} is undefined at standstill (K(ω), C(ω) need ω > 0)")
    eff = effective_params(params, blocks)
    if law in ("pid", "pid_nonlinear"):
        op = operating_point(eff)
        k_m, k_u, current = op["displacement_stiffness"], op["current_stiffness"], op["current"]
    else:
        k_m, k_u, current = np.zeros(4), 1.0, np.zeros(4)
    return LinearLoop(params=eff, omega=omega, blocks=blocks, law=law, magnet_stiffness=np.asarray(k_m, float),
                      input_gain=float(k_u), operating_current=np.asarray(current, float),
                      chain=ctrl.chain_of(params))


__all__ = ["LINEARISED_LAWS", "LOOPS", "LOOP_KEYS", "BLOCK_READINGS", "LinearLoop", "linear_loop",
           "check_linearisable", "effective_params", "operating_point", "static_bearing_forces"]
