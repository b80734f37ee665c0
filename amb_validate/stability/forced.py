"""The forced (synchronous unbalance) response of the linear loop: static plus couple unbalance, every law the
loop linearises (``pid_nonlinear`` at its gravity-loaded operating point), pinned blocks as added mass.

    ẋ = A_cl x + B_u F̂ e^{jωt},  x̂ = (jω I − A_cl)⁻¹ B_u F̂,  X̂_c = T(L_c) q̂

with A_cl the closed loop of :class:`~amb_validate.stability.loop.LinearLoop`, F̂ = ω² [S, −jS, jC, C]
(:mod:`amb_validate.model.unbalance`) entering the rotor's accelerations through M⁻¹.  For the linear laws
without blocks this is :func:`amb_validate.model.frequency_response.unbalance_response` (tests compare the two).
Balancing uses it for the model's influence coefficients: the response per unit unbalance in a plane.
"""

from __future__ import annotations

import numpy as np

from amb_validate.model.params import Params
from amb_validate.model.rotor import mass_matrix, planes_from_centre
from amb_validate.model.unbalance import Unbalance
from amb_validate.stability.loop import linear_loop


def forced_response(params: Params, omega: float | None = None, *, unbalance: Unbalance | None = None,
                    blocks: str = "none") -> np.ndarray:
    """Synchronous response X̂_c at the sensors [left x, left y, right x, right y] [m], x = Re(X̂ e^{jωt}).

    Parameters
    ----------
    params : Params  the model (its law, sensing, rotor)
    omega : float, optional  shaft speed [rad/s]; default ``params.speed``
    unbalance : Unbalance, optional  static S [kg m] and couple C [kg m²]; default the parameter file's
    blocks : "none" or "pinned" (blocks pinned to their hole walls as added mass)
    """
    loop = linear_loop(params, omega, blocks=blocks)
    return _response(loop, Unbalance.of(params.rotor) if unbalance is None else unbalance)


def influence_matrix(params: Params, omega: float | None = None, *, blocks: str = "none") -> np.ndarray:
    """(4, 4) complex: the sensor response [m] per unit of (S real, S imaginary, C real, C imaginary)
    [kg m, kg m, kg m², kg m²] — the model's influence coefficients of a static and a couple unbalance.
    The response of an unbalance U [kg m] in the plane z [m] is column S·U + column C·(z U) (complex
    linear: the columns of the imaginary parts are j times those of the real parts)."""
    loop = linear_loop(params, omega, blocks=blocks)
    cols = [_response(loop, Unbalance(1.0 + 0j, 0j)), _response(loop, Unbalance(1j, 0j)),
            _response(loop, Unbalance(0j, 1.0 + 0j)), _response(loop, Unbalance(0j, 1j))]
    return np.column_stack(cols)


def _response(loop, unbalance: Unbalance) -> np.ndarray:
    a_cl = loop.closed_loop_matrix()
    n = a_cl.shape[0]
    rotor = loop.params.rotor
    b = np.zeros(n, dtype=complex)
    b[4:8] = np.linalg.solve(mass_matrix(rotor), unbalance.force_phasor(loop.omega))
    x_hat = np.linalg.solve(1j * loop.omega * np.eye(n) - a_cl, b)
    return planes_from_centre(rotor.sensor_half_span) @ x_hat[:4]


__all__ = ["forced_response", "influence_matrix"]
