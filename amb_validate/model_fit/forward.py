"""The model's side of the fit: the synchronous unbalance response at the sensors and the sensitivity at
the controller's summing point, both from the linear loop of :mod:`amb_validate.stability.loop` (the force
law linearised at its operating point, pinned blocks as added mass, the controller chain of
:mod:`amb_validate.model.controller`), so that calibrate, stability and the model's sensitivity share one
model.

1X at shaft speed Ω (s = jΩ), blocks off or pinned:

    (s² M + s G(Ω) − A K_m T_a − A K_u C(s) T_s) q̂ = F̂,   F̂ = Ω² u [1, −j, 0, 0],   X̂ = T(L_c) q̂

with u = m_r e_r e^{jβ} [kg m] the unbalance (x = Re(X̂ e^{jφ}), φ the shaft angle from the keyphasor mark:
the package's phase convention) and C(s) the law's controller: −G_A G_S G(s) for the PID laws (the chain's
response; a sampled controller's describing response, its aliases ~(f/f_s)² neglected), K(Ω) + sC(Ω) for
eq. 5 and −K_d(Ω) for eq. 6 (the chain read at the shaft frequency).
"""

from __future__ import annotations

import numpy as np

from amb_validate.model.controller import chain_of, eq5_coefficients
from amb_validate.model.rotor import (
    force_matrix,
    gyroscopic_matrix,
    mass_matrix,
    planes_from_centre,
    sensing_half_span,
)


def _loop(params, omega: float, blocks: bool):
    from amb_validate.stability.loop import linear_loop

    return linear_loop(params, float(omega), blocks="pinned" if blocks else "none")


def unbalance_response(params, omega, unbalance: complex, *, blocks: bool) -> np.ndarray:
    """X̂ (n, 4) complex [m] at the sensors (left x, left y, right x, right y) for the shaft speeds ``omega``
    (n,) [rad/s] and the unbalance u = m_r e_r e^{jβ} [kg m] (module docstring)."""
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    loop = _loop(params, float(np.max(omega)), blocks)
    eff = loop.params
    rotor = eff.rotor
    s = 1j * omega
    a = force_matrix(rotor.bearing_half_span)
    t_a = planes_from_centre(rotor.bearing_half_span)
    t_s = planes_from_centre(sensing_half_span(eff))
    law = loop.law
    if law in ("pid", "pid_nonlinear"):
        ctrl = np.asarray(loop.controller(s), dtype=complex)
    else:
        k, c, kdyn = eq5_coefficients(eff.amb, chain_of(eff), omega)
        ctrl = k + s * c if law == "stiffness_damping" else -np.asarray(kdyn, dtype=complex)
    z = (s[:, None, None] ** 2 * mass_matrix(rotor) + (s * omega)[:, None, None] * gyroscopic_matrix(rotor, 1.0)
         - a @ (loop.magnet_stiffness[:, None] * t_a)
         - (loop.input_gain * ctrl)[:, None, None] * (a @ t_s))
    force = (omega**2 * unbalance)[:, None] * np.array([1.0, -1j, 0.0, 0.0])
    q = np.linalg.solve(z, force[..., None])[..., 0]
    return q @ planes_from_centre(rotor.sensor_half_span).T


def loop_sensitivity(params, omega: float, frequency, *, blocks: bool) -> np.ndarray:
    """S_ii (n, 4) complex [-] of the four loops at ``frequency`` (n,) [Hz], shaft speed ``omega`` [rad/s]."""
    loop = _loop(params, omega, blocks)
    full = loop.sensitivity(2j * np.pi * np.asarray(frequency, dtype=float))
    return np.diagonal(full, axis1=-2, axis2=-1)


def predict(params, obs, unbalance: complex, *, blocks: bool) -> np.ndarray:
    """The model's value of every point of an :class:`~amb_validate.model_fit.data.Observation`."""
    if obs.kind == "sensitivity":
        return loop_sensitivity(params, float(obs.omega[0]), obs.frequency, blocks=blocks)
    return unbalance_response(params, obs.omega, unbalance, blocks=blocks)


__all__ = ["unbalance_response", "loop_sensitivity", "predict"]
