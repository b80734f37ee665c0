"""The rigid rotor: eqs. 7–20 of the paper (see docs/model_equations.md).

Generalised coordinates q = [x_o, y_o, θx, θy] (eq. 9).  The rotor axis at axial position z is
x(z) = x_o + z·θy, y(z) = y_o − z·θx (small angles; left planes at z = −L, right at z = +L).
"Plane vectors" are ordered [left x, left y, right x, right y].

    M q̈ + G(ω) q̇ = A F_a + S F_s + F_ext
"""

from __future__ import annotations

import numpy as np

from amb_validate.model.params import Params, RotorParams


def mass_matrix(rotor: RotorParams) -> np.ndarray:
    """M = diag(m_r, m_r, J, J) of eq. 8 [kg, kg, kg·m², kg·m²]."""
    m, j = rotor.mass, rotor.transverse_moment
    return np.diag([m, m, j, j])


def gyroscopic_matrix(rotor: RotorParams, omega: float) -> np.ndarray:
    """G(ω) of eq. 10: J θ̈x + ω J_z θ̇y = M_x,  J θ̈y − ω J_z θ̇x = M_y (spin ω about +z) [kg·m²/s]."""
    g = np.zeros((4, 4))
    g[2, 3] = omega * rotor.polar_moment
    g[3, 2] = -omega * rotor.polar_moment
    return g


def force_matrix(half_span: float) -> np.ndarray:
    """A (eq. 11, L = L_a) or S (eq. 12, L = L_s): generalised forces from forces in the planes z = ∓L.

    A force (F_x, F_y) at z gives the moments M_x = −z·F_y, M_y = z·F_x.  This matrix is the transpose
    of :func:`planes_from_centre` (virtual work), which is why eqs. 11 and 17 are consistent.
    """
    L = half_span
    return np.array(
        [
            [1.0, 0.0, 1.0, 0.0],
            [0.0, 1.0, 0.0, 1.0],
            [0.0, L, 0.0, -L],
            [-L, 0.0, L, 0.0],
        ]
    )


def centre_from_planes(half_span: float) -> np.ndarray:
    """D(L) of eqs. 17/19: q = D·[x(−L), y(−L), x(+L), y(+L)] [-, -, 1/m, 1/m]."""
    L = half_span
    return (
        np.array(
            [
                [L, 0.0, L, 0.0],
                [0.0, L, 0.0, L],
                [0.0, 1.0, 0.0, -1.0],
                [-1.0, 0.0, 1.0, 0.0],
            ]
        )
        / (2.0 * L)
    )


def planes_from_centre(half_span: float) -> np.ndarray:
    """T(L) = D(L)⁻¹: the plane vector [x(−L), y(−L), x(+L), y(+L)] = T·q [-, -, m, m]."""
    L = half_span
    return np.array(
        [
            [1.0, 0.0, 0.0, -L],
            [0.0, 1.0, L, 0.0],
            [1.0, 0.0, 0.0, L],
            [0.0, 1.0, -L, 0.0],
        ]
    )


def axis_displacement(q, z):
    """Displacement (x(z), y(z)) of the rotor axis at axial positions z [m].

    Parameters
    ----------
    q : array (4,)  [x_o, y_o, θx, θy] (or their time derivatives, giving velocities)
    z : float or array  axial positions [m]

    Returns
    -------
    x, y : arrays shaped like z [m]
    """
    z = np.asarray(z, dtype=float)
    return q[0] + z * q[3], q[1] - z * q[2]


def sensing_half_span(params: Params) -> float:
    """Half span of the planes whose displacement the bearing controller uses (option ``amb_sensing``) [m]."""
    rotor = params.rotor
    return rotor.sensor_half_span if params.options.amb_sensing == "sensor" else rotor.bearing_half_span


def unbalance_force(rotor: RotorParams, omega: float, t):
    """Generalised unbalance force m_r·e_r·ω²·[cos(ωt+β), sin(ωt+β), 0, 0] + |C|·ω²·[0, 0, −sin(ωt+γ), cos(ωt+γ)]
    [N, N, N m, N m].

    Eq. 15 with the unbalance at angle β = ``rotor.unbalance_phase`` from the keyphasor mark (eq. 15: β = 0),
    plus the moment of the couple unbalance |C| e^{jγ} (``rotor.unbalance_couple``, ``unbalance_couple_phase``;
    :mod:`amb_validate.model.unbalance`), zero by default.

    ``t`` may be an array; the result then has shape (4,) + t.shape.
    """
    t = np.asarray(t, dtype=float)
    amplitude = rotor.mass * rotor.unbalance_eccentricity * omega**2
    phi = omega * t + rotor.unbalance_phase
    zero = np.zeros_like(phi)
    if not rotor.unbalance_couple:
        return np.array([amplitude * np.cos(phi), amplitude * np.sin(phi), zero, zero])
    moment = rotor.unbalance_couple * omega**2
    gamma = omega * t + rotor.unbalance_couple_phase
    return np.array([amplitude * np.cos(phi), amplitude * np.sin(phi), -moment * np.sin(gamma), moment * np.cos(gamma)])


def gravity_force(rotor: RotorParams) -> np.ndarray:
    """Generalised gravity force [m_r g_x, m_r g_y, 0, 0] (g signed: towards −x and −y) [N]."""
    return np.array([rotor.mass * rotor.gravity[0], rotor.mass * rotor.gravity[1], 0.0, 0.0])


def external_force(rotor: RotorParams, omega: float, t):
    """F_ext = unbalance + gravity (eq. 15 with the directions of MODEL_NOTES item 4) [N]."""
    f = unbalance_force(rotor, omega, t)
    g = gravity_force(rotor).reshape((4,) + (1,) * (f.ndim - 1))
    return f + g


def initial_coordinates(rotor: RotorParams) -> np.ndarray:
    """q(0) = D(L_c)·X_c(0) from ``initial_displacement`` at the sensor planes [m, m, rad, rad]."""
    return centre_from_planes(rotor.sensor_half_span) @ np.asarray(rotor.initial_displacement, dtype=float)


__all__ = [
    "mass_matrix",
    "gyroscopic_matrix",
    "force_matrix",
    "centre_from_planes",
    "planes_from_centre",
    "axis_displacement",
    "sensing_half_span",
    "unbalance_force",
    "gravity_force",
    "external_force",
    "initial_coordinates",
]
