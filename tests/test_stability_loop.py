"""stability/loop.py's operating point against statics: the bearings hold the weight (Newton: the
bearing forces sum to −m g, no moment about the centre), the magnets' own force law (model.amb.magnet_force)
gives those forces at the static currents, and a weight beyond the current limit has no operating point."""

from __future__ import annotations

import numpy as np
import pytest

from amb_validate.errors import ParameterError
from amb_validate.model import amb as amb_eq
from amb_validate.model.params import load_params
from amb_validate.stability import linear_loop
from amb_validate.stability.loop import operating_point, static_bearing_forces


@pytest.mark.parametrize("law", ["pid", "pid_nonlinear"])
def test_static_bearing_forces_hold_the_weight(law):
    """Statics of the rigid rotor, worked by hand: per axis the two bearings (at z = ∓L_a) carry
    F_left + F_right = −m g and no moment, L_a (F_right − F_left) = 0, so each carries −m g/2: with gravity
    towards −x and −y the bearings pull towards +x and +y.  The magnets' force law at the static currents
    (b = 0) gives exactly those forces.  Fails with the static force's sign flipped."""
    p = load_params(options={"amb_force_law": law})
    rotor = p.rotor
    weight = rotor.mass * np.asarray(rotor.gravity)  # (x, y) [N], negative components
    f = static_bearing_forces(p)
    left, right = f[[0, 1]], f[[2, 3]]
    np.testing.assert_allclose(left + right, -weight, rtol=1e-12)
    np.testing.assert_allclose(rotor.bearing_half_span * (right - left), 0.0, atol=1e-12 * abs(weight).max())
    assert np.all(f > 0)
    op = operating_point(p)
    magnets = amb_eq.magnet_force(p.amb, 0.0, op["current"])
    np.testing.assert_allclose(magnets, -np.tile(weight, 2) / 2, rtol=1e-12)
    np.testing.assert_allclose(linear_loop(p, 1000.0).operating_current, op["current"], rtol=1e-12)


def test_weight_beyond_the_current_limit_has_no_operating_point():
    """The static current i_0 = m g/(2 K_ix) per axis (0.0557 A for the paper's rotor, by hand): a current
    limit of 0.05 A cannot hold the weight (the coil current I0 ± i would saturate): ParameterError.  The
    linear law of eq. 2 has no limit.  Fails with the check removed."""
    p = load_params(options={"amb_force_law": "pid_nonlinear"})
    i0 = p.rotor.mass * abs(p.rotor.gravity[0]) / (2 * amb_eq.current_stiffness(p.amb))
    assert i0 == pytest.approx(0.0557, abs=1e-4)
    low = p.replace(allow_outside_ranges=True).replace(amb__current_limit=0.05)
    with pytest.raises(ParameterError, match="current limit"):
        operating_point(low)
    with pytest.raises(ParameterError, match="current limit"):
        linear_loop(low, 1000.0)
    linear = low.replace(options=low.options.replace(amb_force_law="pid"))
    assert operating_point(linear)["current"] == pytest.approx(np.full(4, i0), rel=1e-9)
