"""The least-squares 1X answer that identify returns when its Kalman filter diverges (amb_validate/ident/fallback.py).

Reference: the normal distribution's two-sided 95 % quantile z = Φ⁻¹(0.975) (scipy.stats.norm, independent of
the code's constant): a magnitude is resolved from zero when it lies more than z σ from it, its interval is
|u| ± z σ, and e_r = |u|/m with its standard deviation σ/m (a change of unit by the rotor mass m).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.stats import norm

from amb_validate.ident.fallback import FALLBACK_METHOD, least_squares_identification

Z = float(norm.ppf(0.975))
MASS = 2.14


def ls_answer(magnitude, std, phase=1.0):
    u = magnitude * np.array([math.cos(phase), math.sin(phase)])
    return SimpleNamespace(magnitude=magnitude, magnitude_std=std, mass=MASS, phase_known=True, phase=phase,
                           phase_std=std / magnitude, phase_parts=None, u=u, cov=np.eye(2) * std**2,
                           method="closed form")


DATA = SimpleNamespace(channels=("left.x", "left.y", "right.x", "right.y"), n=10, time=np.linspace(0.0, 0.1, 10))


@pytest.mark.parametrize("sigmas, resolved", [(2.5, True), (1.5, False)])
def test_a_magnitude_is_resolved_beyond_the_95_percent_quantile_of_zero(sigmas, resolved):
    std = 1e-8
    r = least_squares_identification(ls_answer(sigmas * std, std), DATA, reason="test: diverged")
    e_r = r.estimates["unbalance_eccentricity"]
    assert r.info["method"] == FALLBACK_METHOD and "diverged" in r.info["fallback"]
    assert e_r.identifiable is resolved and r.estimates["unbalance_phase"].identifiable is resolved
    if resolved:
        assert e_r.value == pytest.approx(sigmas * std / MASS, rel=1e-12)
        assert e_r.std == pytest.approx(std / MASS, rel=1e-12)
        assert e_r.interval == pytest.approx(((sigmas - Z) * std / MASS, (sigmas + Z) * std / MASS), rel=1e-9)
        u = r.estimates["unbalance"]
        assert (u.value, u.std) == (pytest.approx(sigmas * std), pytest.approx(std))
    else:
        assert e_r.value is None and "within 1.96 sigma" in e_r.note
