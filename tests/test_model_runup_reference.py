"""Critical speeds from the eigenvalues, and the linear time-varying run-up model, against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from amb_validate.errors import ParameterError
from amb_validate.model import frequency_response as fr
from amb_validate.model.params import load_params
from amb_validate.model.runup_reference import critical_speeds, linear_runup
from amb_validate.model.speed_profile import RPM, SpeedProfile
from amb_validate.runup import read_critical_speeds

PAPER = load_params()
LIGHT = PAPER.replace(amb__kd=PAPER.amb.kd * 0.1)  # lightly damped variant (see test_sim_verification)


def test_paper_translational_critical_is_heavily_damped():
    """Eq. 5 at the paper's gains: the translational mode meets the shaft speed at 11 434 r/min with
    ζ = 0.575, so AF ≈ 1/(2ζ) = 0.87 < 2.5: critically damped in the API 684 sense; the steady 1X
    response has no resonance peak there, only the 90° phase lag (closed forms, stored here as found)."""
    first = critical_speeds(PAPER, 2000, 30000)[0]
    assert first.speed_rpm == pytest.approx(11434, abs=5) and first.whirl == "both"
    assert first.damping_ratio == pytest.approx(0.575, abs=0.002)
    assert first.amplification_estimate < 2.5
    # the crossing is where the steady unbalance response lags the unbalance by 90° (1 % of the speed)
    rpm = np.linspace(4000, 20000, 1601)
    x = fr.unbalance_response(PAPER, rpm * RPM)[:, 0]
    lag = np.degrees(np.unwrap(-np.angle(x)))
    assert np.interp(90.0, lag, rpm) == pytest.approx(first.speed_rpm, rel=0.01)
    assert np.all(np.diff(np.abs(x)) > 0)  # no peak: the amplitude only rises towards the mass line


def test_half_power_af_of_the_steady_response_is_one_over_two_zeta():
    """Two closed forms agree for light damping: API 684's half-power AF read from the steady unbalance
    response (unbalance_response over speed) and 1/(2ζ) from the eigenvalue at the crossing (within 3 %;
    the ω² of the unbalance force shifts the peak by O(ζ²))."""
    first = critical_speeds(LIGHT, 2600, 30000)[0]
    rpm = np.linspace(8000, 14000, 6001)
    x = fr.unbalance_response(LIGHT, rpm * RPM)[:, 0]
    (peak,) = read_critical_speeds(rpm, x)
    assert first.damping_ratio == pytest.approx(0.0573, abs=5e-4)
    assert peak["amplification_factor"] == pytest.approx(first.amplification_estimate, rel=0.03)
    assert peak["speed_peak_rpm"] == pytest.approx(first.speed_rpm, rel=0.005)
    assert peak["speed_phase_rpm"] == pytest.approx(first.speed_rpm, rel=0.005)
    assert peak["phase_change_deg"] == pytest.approx(90.0, abs=3.0)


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
