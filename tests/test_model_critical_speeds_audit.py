"""Critical speeds' damping ratio against the eigenvalues themselves (issue 16 E: ζ taken from the wrong
mode, or from the damped reading's list, survived a test that only asked 0.3 < ζ < 1).

Reference: at each undamped critical speed Ω the test solves the closed loop's eigenvalues itself
(numpy on ``frequency_response.state_matrix``), picks the one whose natural frequency |λ| equals Ω, and
takes ζ = −Re λ/|λ| — the definition, with its own choice of mode.  With eq. 5's law K(Ω), C(Ω) change
with speed, so the damped reading's crossings (at other speeds) have other ζ (0.586, 0.721, 0.720 against
0.575, 0.691, 0.687 for paper.toml), and the modes at one speed differ (0.559 and 0.691 at 14 269 r/min).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from amb_validate.model.critical_speeds import critical_speeds, mode_crossings
from amb_validate.model.frequency_response import state_matrix
from amb_validate.model.params import load_params


def _zeta_of_the_mode_at(params, rpm):
    omega = rpm * 2 * math.pi / 60
    lam = np.linalg.eigvals(state_matrix(params, omega))
    lam = lam[lam.imag > 0]
    k = int(np.argmin(np.abs(np.abs(lam) - omega)))
    assert abs(abs(lam[k]) - omega) < 1e-6 * omega  # it is a crossing
    return float(-lam[k].real / abs(lam[k]))


@pytest.mark.parametrize("law", ["stiffness_damping", "pid"])
def test_each_critical_speed_carries_the_damping_of_its_own_mode(law):
    params = load_params(options={"amb_force_law": law})
    summary = critical_speeds(params, 2000, 30000)
    assert len(summary["undamped_rpm"]) == len(summary["damping_ratio"]) == 3
    for rpm, zeta in zip(summary["undamped_rpm"], summary["damping_ratio"]):
        assert zeta == pytest.approx(_zeta_of_the_mode_at(params, rpm), rel=1e-7), rpm
    for c in mode_crossings(params, 2000, 30000):
        assert c.damping_ratio == pytest.approx(_zeta_of_the_mode_at(params, c.speed_rpm), rel=1e-7)
        assert c.amplification_estimate == pytest.approx(1 / (2 * c.damping_ratio), rel=1e-12)


def test_the_damped_reading_has_its_own_damping_ratios():
    """The damped crossings lie at other speeds (Im λ = Ω), where eq. 5's loop has other damping: their ζ
    are those of the eigenvalue with Im λ = Ω there."""
    params = load_params()
    for c in mode_crossings(params, 2000, 30000, reading="damped"):
        omega = c.speed_rpm * 2 * math.pi / 60
        lam = np.linalg.eigvals(state_matrix(params, omega))
        lam = lam[lam.imag > 0]
        k = int(np.argmin(np.abs(lam.imag - omega)))
        assert c.damping_ratio == pytest.approx(float(-lam[k].real / abs(lam[k])), rel=1e-7)
    undamped = critical_speeds(params, 2000, 30000)["damping_ratio"]
    damped = [c.damping_ratio for c in mode_crossings(params, 2000, 30000, reading="damped")]
    assert all(abs(a - b) > 0.005 for a, b in zip(undamped, damped))  # the two lists are not interchangeable
