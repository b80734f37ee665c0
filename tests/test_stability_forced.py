"""The forced response of the linear loop to a static and a couple unbalance (stability/forced.py), the model's
influence coefficients of balancing.

References: two independent implementations — ``frequency_response`` (the 4x4 impedance of the linear laws) and,
for ``pid_nonlinear``, the numerical Jacobian of the compiled kernel at its own gravity equilibrium
(:func:`amb_validate.ident.filters.nonlinear_tangent`), against the loop's analytic operating point.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from amb_validate.model import frequency_response as fr
from amb_validate.model.params import load_params
from amb_validate.model.rotor import mass_matrix, planes_from_centre
from amb_validate.model.unbalance import Unbalance
from amb_validate.stability import forced_response, influence_matrix

OMEGA = 9000 * math.pi / 30
UNB = Unbalance(18.19e-6 * np.exp(2.1j), 2.5e-6 * np.exp(0.7j))


@pytest.mark.parametrize("law", ["stiffness_damping", "dynamic_stiffness", "pid"])
def test_the_loop_is_the_impedance_of_frequency_response(law):
    """Two implementations: the loop's closed-loop state matrix against frequency_response's 4x4 impedance, static and couple together."""
    p = UNB.applied_to(load_params(options={"amb_force_law": law}))
    np.testing.assert_allclose(forced_response(p, OMEGA), fr.unbalance_response(p, OMEGA), rtol=1e-9)
    a = influence_matrix(p, OMEGA)
    np.testing.assert_allclose(a, fr.influence_coefficients(p, OMEGA), rtol=1e-9)
    np.testing.assert_allclose(a[:, 1], 1j * a[:, 0], rtol=1e-12)  # complex linear in S
    np.testing.assert_allclose(a[:, 3], 1j * a[:, 2], rtol=1e-12)  # and in C
    np.testing.assert_allclose(a @ UNB.vector, fr.unbalance_response(p, OMEGA), rtol=1e-9)


def test_pid_nonlinear_at_its_operating_point_is_the_kernel_tangent():
    """The loop linearised analytically (K_xx (1 + (i0/I0)^2) at the gravity-loaded currents) against the compiled
    kernel's numerical Jacobian at its own equilibrium: the couple's and the static part's responses within 1e-4."""
    from amb_validate.ident._model import FilterModel
    from amb_validate.ident.filters import nonlinear_tangent

    p = load_params(options={"amb_force_law": "pid_nonlinear"})
    model = FilterModel(p, omega=OMEGA, blocks=False, estimate=("unbalance",), channel_index=[0, 1, 2, 3],
                        rtol=1e-6, atol=1e-10)
    a_ss, _ = nonlinear_tangent(model)
    n = a_ss.shape[0]
    b = np.zeros(n, dtype=complex)
    b[4:8] = np.linalg.solve(mass_matrix(p.rotor), UNB.force_phasor(OMEGA))
    y = np.linalg.solve(1j * OMEGA * np.eye(n) - a_ss, b)
    tangent = planes_from_centre(p.rotor.sensor_half_span) @ y[:4]
    got = forced_response(p, OMEGA, unbalance=UNB)
    np.testing.assert_allclose(got, tangent, rtol=1e-4)


def test_pinned_blocks_keep_the_unbalance_and_change_the_response():
    """Pinned blocks are added mass: the same unbalance (in kg m and kg m², not an eccentricity of the heavier rotor)
    gives a different response; the couple's moment of inertia grows by n m_s L_s²."""
    p = load_params(options={"amb_force_law": "pid"})
    none = forced_response(p, OMEGA, unbalance=UNB)
    pinned = forced_response(p, OMEGA, unbalance=UNB, blocks="pinned")
    assert np.max(np.abs(pinned - none)) > 1e-3 * np.max(np.abs(none))
    from amb_validate.study.mechanism import pinned_equivalent

    eff = pinned_equivalent(p)
    assert Unbalance.of(eff.rotor).static == pytest.approx(Unbalance.of(p.rotor).static, rel=1e-12)
