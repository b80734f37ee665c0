"""References for variable speed, without blocks: the linear time-varying model of a run-up integrated by
scipy (independent of the numba kernels), and the critical speeds from the eigenvalues (re-exported).

Critical speeds (closed form)
-----------------------------
``critical_speeds`` and ``ModeCrossing`` are re-exported from their one home,
:mod:`amb_validate.model.critical_speeds` (``critical_speeds`` here is its :func:`mode_crossings`: the
crossings |λ_k(Ω)| = Ω with whirl, ζ and AF ≈ 1/(2ζ)), for code that imports them from this module.

Linear time-varying run-up
--------------------------
With the blocks off every law except ``pid_nonlinear`` is linear.  With a speed profile ω(t)
(:class:`amb_validate.model.speed_profile.SpeedProfile`) the model of docs/model_equations.md is

    M q̈ + G(ω) q̇ + G(ω̇) q = A F_a + F_unb(t) + m_r g
    F_unb = m_r e_r [ω² cos(φ+β) + ω̇ sin(φ+β),  ω² sin(φ+β) − ω̇ cos(φ+β),  0,  0],   φ = ∫ ω dt
            + |C| [0,  0,  ω̇ cos(φ+γ) − ω² sin(φ+γ),  ω² cos(φ+γ) + ω̇ sin(φ+γ)]   (couple unbalance C = |C| e^{jγ})

(G(ω̇) q = J_z ω̇ (0, 0, θy, −θx) is the rate of change of the spin angular momentum's tilt), with
F_a of the law evaluated at the instantaneous speed: K(ω(t)), C(ω(t)) of eq. 5 (the quasi-static
reading), K_d(ω(t)) of eq. 6, or the PID states.  :func:`linear_runup` integrates it with
``scipy.integrate.solve_ivp`` (DOP853) using only :mod:`amb_validate.model` functions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from amb_validate.errors import ParameterError, SolverError
from amb_validate.model import amb as amb_eq
from amb_validate.model.critical_speeds import ModeCrossing
from amb_validate.model.critical_speeds import mode_crossings as critical_speeds
from amb_validate.model.frequency_response import linear_steady_state
from amb_validate.model.params import Params
from amb_validate.model.rotor import (
    force_matrix,
    gravity_force,
    gyroscopic_matrix,
    mass_matrix,
    planes_from_centre,
    sensing_half_span,
)
from amb_validate.model.speed_profile import SpeedProfile

__all__ = ["ModeCrossing", "critical_speeds", "linear_runup_rhs", "linear_runup", "LinearRunup"]

LINEAR_LAWS = ("stiffness_damping", "dynamic_stiffness", "pid")


# ---------------------------------------------------------------------------------------------------
# The linear time-varying model of a run-up
# ---------------------------------------------------------------------------------------------------


def linear_runup_rhs(params: Params, profile: SpeedProfile):
    """dy/dt(t, y) of the linear model at varying speed (module docstring), state [q, q̇] or, for the PID
    law, [q, q̇, I, w] (the simulator's layout without blocks)."""
    law = params.options.amb_force_law
    if law not in LINEAR_LAWS:
        raise ParameterError(f"linear_runup: amb_force_law {law!r} is not linear (use one of {', '.join(LINEAR_LAWS)})")
    rotor, amb = params.rotor, params.amb
    m_inv = np.linalg.inv(mass_matrix(rotor))
    a_mat = force_matrix(rotor.bearing_half_span)
    t_s = planes_from_centre(sensing_half_span(params))
    t_a = planes_from_centre(rotor.bearing_half_span)
    g_unit = gyroscopic_matrix(rotor, 1.0)
    f_grav = gravity_force(rotor)
    me = rotor.mass * rotor.unbalance_eccentricity
    beta = rotor.unbalance_phase
    couple, gamma = rotor.unbalance_couple, rotor.unbalance_couple_phase

    def rhs(t, y):
        w = float(profile.speed(t))
        wdot = float(profile.acceleration(t))
        phi = float(profile.angle(t)) + beta
        q, qd = y[0:4], y[4:8]
        s, sd = t_s @ q, t_s @ qd
        dy = np.empty_like(y)
        if law == "stiffness_damping":
            f_a = amb_eq.stiffness(amb, w) * s + amb_eq.damping(amb, w) * sd
        elif law == "dynamic_stiffness":
            f_a = -amb_eq.dynamic_stiffness(amb, w) * s
        else:
            integral, filt = y[8:12], y[12:16]
            f_a = amb_eq.linearised_force(amb, t_a @ q, amb_eq.pid_current(amb, s, integral, filt))
            dy[8:12], dy[12:16] = amb_eq.pid_state_derivatives(amb, s, filt)
        c, sn = math.cos(phi), math.sin(phi)
        f_unb = me * np.array([w * w * c + wdot * sn, w * w * sn - wdot * c, 0.0, 0.0])
        if couple:  # the couple's moments, the same law in the planes z_i (M_y = Σ z F_x, M_x = −Σ z F_y)
            psi = float(profile.angle(t)) + gamma
            cc, cs = math.cos(psi), math.sin(psi)
            f_unb = f_unb + couple * np.array([0.0, 0.0, wdot * cc - w * w * cs, w * w * cc + wdot * cs])
        gen = a_mat @ f_a + f_unb + f_grav - w * (g_unit @ qd) - wdot * (g_unit @ q)
        dy[0:4] = qd
        dy[4:8] = m_inv @ gen
        return dy

    return rhs


@dataclass(frozen=True)
class LinearRunup:
    """Solution of :func:`linear_runup`: ``time`` (n,) [s], sensor displacements ``displacement``
    (n, 2 planes, 2 axes) [m], shaft angle ``rotor_angle`` (n,) [rad], full states ``y`` (n, n_state)."""

    time: np.ndarray
    displacement: np.ndarray
    rotor_angle: np.ndarray
    y: np.ndarray
    n_rhs: int

    def to_dataset(self):
        """The common data model (``kind = "linear reference"``)."""
        import xarray as xr

        ds = xr.Dataset(
            {"displacement": (("time", "plane", "axis"), self.displacement, {"units": "m"}),
             "rotor_angle": ("time", self.rotor_angle, {"units": "rad"})},
            coords={"time": ("time", self.time, {"units": "s"}), "plane": ["left", "right"], "axis": ["x", "y"]})
        ds.attrs.update(kind="linear reference", sample_rate=float((self.time.size - 1) / (self.time[-1] - self.time[0])))
        return ds


def linear_runup(params: Params, profile: SpeedProfile, t_eval, *, y0=None, rtol: float = 1e-9,
                 atol: float = 1e-13) -> LinearRunup:
    """Integrate the linear varying-speed model (module docstring) with scipy's DOP853 from t_eval[0].

    Parameters
    ----------
    profile : SpeedProfile  the speed ω(t)
    t_eval : (n,) increasing output times [s]
    y0 : initial state, optional; default the periodic steady state at the speed ω(t_eval[0]) (gravity
        equilibrium + synchronous unbalance response, :func:`linear_steady_state`) at φ = φ(t_eval[0])
    rtol : relative tolerance;  atol : absolute tolerance on displacements [m] (scaled for the other states)
    """
    t_eval = np.asarray(t_eval, dtype=float)
    w0 = float(profile.speed(t_eval[0]))
    if y0 is None:
        if not w0 > 0:
            raise ParameterError("linear_runup: the default initial state needs a speed > 0 at the start")
        y_static, y_hat = linear_steady_state(params, w0)
        # the steady state for φ = ω t; here φ(t0) may differ from ω t0: turn the phasor to φ(t0)
        y0 = y_static + np.real(y_hat * np.exp(1j * float(profile.angle(t_eval[0]))))
    y0 = np.asarray(y0, dtype=float)
    n = y0.size
    w_ref = max(float(np.max(profile.omega)), 2 * math.pi * 10.0)
    lc = params.rotor.sensor_half_span
    scale = np.full(n, atol)
    scale[2:4] = atol / lc
    scale[4:6] = atol * w_ref
    scale[6:8] = atol * w_ref / lc
    if n > 8:
        scale[8:12] = atol / w_ref
    sol = solve_ivp(linear_runup_rhs(params, profile), (t_eval[0], t_eval[-1]), y0, method="DOP853",
                    t_eval=t_eval, rtol=rtol, atol=scale)
    if not sol.success:
        raise SolverError(f"linear_runup: DOP853 failed at t = {sol.t[-1]:.6g} s: {sol.message}")
    y = sol.y.T
    xc = y[:, 0:4] @ planes_from_centre(lc).T
    return LinearRunup(time=sol.t, displacement=xc.reshape(-1, 2, 2), rotor_angle=profile.angle(sol.t), y=y,
                       n_rhs=int(sol.nfev))

