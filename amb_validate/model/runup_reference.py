"""References for variable speed, without blocks: critical speeds from the eigenvalues, and the linear
time-varying model of a run-up integrated by scipy (independent of the numba kernels).

Critical speeds (closed form)
-----------------------------
A critical speed is a shaft speed Ω at which a natural frequency of the closed loop equals Ω (the
synchronous unbalance excitation meets a mode).  With eq. 5 the bearing coefficients K(Ω), C(Ω) and the
gyroscopic matrix G(Ω) depend on the speed, so the eigenvalues λ(Ω) of
:func:`amb_validate.model.frequency_response.state_matrix` are taken at each speed and the crossings
|λ_k(Ω)| = Ω (undamped natural frequency ω_n = |λ|, the API 684 undamped critical speed of that mode)
are found.  There the damping ratio is ζ = −Re λ/|λ| and, for light damping, the amplification factor
of the half-power method is AF ≈ 1/(2ζ) (a 1-DOF oscillator: AF = Q = 1/(2ζ) up to O(ζ²)).

Linear time-varying run-up
--------------------------
With the blocks off every law except ``pid_nonlinear`` is linear.  With a speed profile ω(t)
(:class:`amb_validate.model.speed_profile.SpeedProfile`) the model of docs/model_equations.md is

    M q̈ + G(ω) q̇ + G(ω̇) q = A F_a + F_unb(t) + m_r g
    F_unb = m_r e_r [ω² cos(φ+β) + ω̇ sin(φ+β),  ω² sin(φ+β) − ω̇ cos(φ+β),  0,  0],   φ = ∫ ω dt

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
from scipy.optimize import brentq

from amb_validate.errors import ParameterError, SolverError
from amb_validate.model import amb as amb_eq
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
from amb_validate.model.speed_profile import RPM, SpeedProfile

__all__ = ["ModeCrossing", "critical_speeds", "linear_runup_rhs", "linear_runup", "LinearRunup"]

LINEAR_LAWS = ("stiffness_damping", "dynamic_stiffness", "pid")


# ---------------------------------------------------------------------------------------------------
# Critical speeds from the eigenvalues
# ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ModeCrossing:
    """A speed where a mode's undamped natural frequency |λ| equals the shaft speed.

    Attributes
    ----------
    speed_rpm : critical speed [r/min];  damped_rpm : damped natural frequency |Im λ| there [r/min]
    damping_ratio : ζ = −Re λ/|λ| [-];  amplification_estimate : 1/(2ζ) [-] (light-damping estimate)
    mode : index of the mode in order of increasing |λ| [-];  whirl : "forward", "backward" or
        "both" (a pair the gyroscopic terms do not split, e.g. the translational mode of a symmetric rotor)
    """

    speed_rpm: float
    damped_rpm: float
    damping_ratio: float
    amplification_estimate: float
    mode: int
    whirl: str

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def _modes(params: Params, omega: float):
    """Oscillatory modes at speed ω: (|λ| ascending, λ, whirl) for eigenvalues with Im λ > 0."""
    from amb_validate.model.frequency_response import state_matrix

    a = state_matrix(params, omega)
    lam, vec = np.linalg.eig(a)
    keep = lam.imag > 1e-9 * np.abs(lam)
    lam, vec = lam[keep], vec[:, keep]
    order = np.argsort(np.abs(lam), kind="stable")
    lam, vec = lam[order], vec[:, order]
    t_c = planes_from_centre(params.rotor.sensor_half_span)
    whirl = []
    for i in range(lam.size):
        x = t_c @ vec[:4, i]
        fwd = np.abs(x[0::2] + 1j * x[1::2]).sum()  # circular components of the sensor-plane motion
        bwd = np.abs(np.conj(x[0::2]) + 1j * np.conj(x[1::2])).sum()
        whirl.append("forward" if fwd > 1.01 * bwd else ("backward" if bwd > 1.01 * fwd else "both"))
    return np.abs(lam), lam, whirl


def critical_speeds(params: Params, rpm_min: float = 500.0, rpm_max: float = 30000.0, *,
                    n_grid: int = 300) -> list[ModeCrossing]:
    """Speeds in [rpm_min, rpm_max] [r/min] where a closed-loop mode's |λ(Ω)| equals Ω (blocks off).

    Modes are followed in order of increasing |λ| on a grid of ``n_grid`` speeds; each sign change of
    |λ_k(Ω)| − Ω is refined with Brent's method.  A degenerate pair (no gyroscopic split) is reported once,
    as whirl "both".
    """
    if not (0 < rpm_min < rpm_max and math.isfinite(rpm_max)):
        raise ParameterError(f"critical_speeds: need 0 < rpm_min < rpm_max, got {rpm_min!r}, {rpm_max!r}")
    grid = np.linspace(rpm_min, rpm_max, int(n_grid)) * RPM
    table = [_modes(params, w)[0] for w in grid]
    n_modes = min(len(r) for r in table)
    out = []
    for k in range(n_modes):
        f = np.array([r[k] for r in table]) - grid
        for i in np.flatnonzero(np.sign(f[:-1]) != np.sign(f[1:])):
            w = brentq(lambda om: _modes(params, om)[0][k] - om, grid[i], grid[i + 1], xtol=1e-9, rtol=1e-12)
            mag, lam, whirl = _modes(params, w)
            zeta = float(-lam[k].real / mag[k])
            crossing = ModeCrossing(speed_rpm=float(w / RPM), damped_rpm=float(abs(lam[k].imag) / RPM),
                                    damping_ratio=zeta, amplification_estimate=1.0 / (2.0 * zeta) if zeta > 0 else math.inf,
                                    mode=k, whirl=whirl[k])
            if out and abs(out[-1].speed_rpm - crossing.speed_rpm) < 1e-6 * crossing.speed_rpm:
                out[-1] = ModeCrossing(**{**out[-1].to_dict(), "whirl": "both"})  # the twin of a degenerate pair
                continue
            out.append(crossing)
    out.sort(key=lambda c: c.speed_rpm)
    return out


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

