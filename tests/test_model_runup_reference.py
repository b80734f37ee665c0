"""The linear time-varying run-up model against closed forms (its critical speeds: test_model_critical_speeds.py)."""

from __future__ import annotations

import numpy as np
import pytest

from amb_validate.errors import ParameterError
from amb_validate.model import frequency_response as fr
from amb_validate.model.params import load_params
from amb_validate.model import critical_speeds as cs
from amb_validate.model import runup_reference
from amb_validate.model.runup_reference import linear_runup
from amb_validate.model.speed_profile import RPM, SpeedProfile

PAPER = load_params()


def test_linear_runup_at_constant_speed_stays_in_the_steady_state():
    """A constant profile from the periodic steady state stays on it: x(t) = sag + Re(X̂ e^{jωt}) (closed form)."""
    w = 12000 * RPM
    t = np.linspace(0.0, 0.01, 501)
    sol = linear_runup(PAPER, SpeedProfile.constant(12000), t)
    expected = fr.static_sag(PAPER, w)[None, :] + np.real(fr.unbalance_response(PAPER, w)[None, :] * np.exp(1j * w * t)[:, None])
    np.testing.assert_allclose(sol.displacement.reshape(-1, 4), expected, rtol=0, atol=1e-6 * np.abs(expected).max())


def test_linear_runup_refuses_the_nonlinear_law():
    with pytest.raises(ParameterError, match="not linear"):
        linear_runup(load_params(options={"amb_force_law": "pid_nonlinear"}), SpeedProfile.constant(9000), [0, 1e-3])


def test_the_critical_speeds_it_exports_are_the_one_implementation():
    """``runup_reference.critical_speeds`` / ``ModeCrossing`` are kept for existing code: they are
    ``model.critical_speeds.mode_crossings`` / ``ModeCrossing`` themselves, not a second implementation."""
    assert runup_reference.critical_speeds is cs.mode_crossings
    assert runup_reference.ModeCrossing is cs.ModeCrossing
