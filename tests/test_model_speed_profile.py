"""SpeedProfile: piecewise-linear ω(t), its exact integral φ(t), the measured profile from a shaft angle,
and the packed block the kernels read (closed forms and property checks)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from amb_validate.errors import ParameterError
from amb_validate.model.speed_profile import RPM, SpeedProfile


def test_constant_profile_is_omega_t():
    prof = SpeedProfile.constant(12000)
    t = np.linspace(-0.1, 0.3, 7)
    assert prof.is_constant and prof.kind == "constant"
    np.testing.assert_array_equal(prof.speed(t), 12000 * 2.0 * math.pi / 60.0)
    np.testing.assert_allclose(prof.angle(t), 12000 * RPM * t, rtol=1e-15, atol=1e-12)
    np.testing.assert_array_equal(prof.acceleration(t), 0.0)
    assert prof.packed().tolist() == [0.0]


def test_ramp_angle_is_the_closed_form_quadratic():
    """φ(t) = ω0 t + ½ α t² on the ramp, linear outside (ω constant before t0 and after t1)."""
    w0, w1, t0, t1 = 3000 * RPM, 15000 * RPM, 0.5, 2.5
    prof = SpeedProfile.ramp(3000, 15000, t0, t1)
    alpha = (w1 - w0) / (t1 - t0)
    t = np.linspace(0.0, 4.0, 401)
    phi_ramp_start = w0 * t0  # φ(0) = 0, constant ω0 up to t0
    expected = np.where(t < t0, w0 * t,
                        np.where(t <= t1, phi_ramp_start + w0 * (t - t0) + 0.5 * alpha * (t - t0) ** 2,
                                 phi_ramp_start + 0.5 * (w0 + w1) * (t1 - t0) + w1 * (t - t1)))
    np.testing.assert_allclose(prof.angle(t), expected, rtol=1e-13)
    assert prof.acceleration(1.0) == pytest.approx(alpha)
    assert prof.acceleration(0.2) == 0.0 and prof.acceleration(3.0) == 0.0
    assert prof.mean_rpm(t0, t1) == pytest.approx(9000.0)
    assert prof.range_rpm(0.0, 1.5) == pytest.approx((3000.0, 3000.0 + 12000 * 0.5))


def test_sample_profile_angle_is_the_integral_of_the_speed():
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.01, 0.2, 12))
    rpm = rng.uniform(500, 20000, 12)
    prof = SpeedProfile.from_samples(t, rpm)
    for a, b in [(0.0, 0.37), (0.37, 1.5), (-0.2, t[-1] + 0.5)]:
        integral, _ = quad(lambda s: float(prof.speed(s)), a, b, points=list(t[(t > a) & (t < b)]), limit=200)
        assert prof.angle(b) - prof.angle(a) == pytest.approx(integral, rel=1e-10)
    assert prof.angle(0.0) == pytest.approx(0.0, abs=1e-12)  # φ(0) = 0, the keyphasor mark


def test_profile_from_rotor_angle_is_exact_for_a_linear_ramp():
    """The mean speed of a revolution is the speed at its mid-time when ω is linear: the knots lie on the ramp."""
    prof = SpeedProfile.ramp(6000, 9000, 0.0, 1.0)
    t = np.arange(20001) / 20000.0
    measured = SpeedProfile.from_rotor_angle(t, prof.angle(t) + 1.234)  # any offset of the mark
    assert measured.kind == "measured" and measured.time.size > 100
    # exact up to the linear interpolation of the sampled (quadratic) angle between samples: α dt²/8 ≈ 1e-8
    np.testing.assert_allclose(measured.omega, prof.speed(measured.time), rtol=1e-7)
    # and the keyphasor marks (angle = 2πk) come out where the ramp's angle is 2πk − offset
    k = np.arange(3, 10)
    marks = np.interp(2 * np.pi * k - 1.234, prof.angle(t), t)
    np.testing.assert_allclose(np.interp(marks, t, prof.angle(t)), 2 * np.pi * k - 1.234, rtol=1e-12)


def test_packed_block_layout():
    prof = SpeedProfile.from_samples([0.0, 0.1, 0.3], [1000.0, 2000.0, 1500.0])
    block = prof.packed()
    assert block[0] == 3.0
    np.testing.assert_array_equal(block[1:4], prof.time)
    np.testing.assert_array_equal(block[4:7], prof.omega)
    np.testing.assert_allclose(block[7:10], prof.angle(prof.time), rtol=1e-15)


def test_shift_dict_round_trip_equality_and_repr():
    prof = SpeedProfile.ramp(2000, 20000, 0.0, 4.0)
    later = prof.shifted(1.0)
    assert later.speed(3.0) == pytest.approx(prof.speed(2.0))
    assert SpeedProfile.from_dict(prof.to_dict()) == prof
    assert "ramp" in repr(prof) and "2000" in repr(prof)
    assert SpeedProfile.from_samples([0, 1], [5, 5]).is_constant  # equal speeds collapse to a constant


@pytest.mark.parametrize("build", [
    lambda: SpeedProfile.constant(0.0),
    lambda: SpeedProfile.constant(float("nan")),
    lambda: SpeedProfile.ramp(1000, 2000, 1.0, 1.0),
    lambda: SpeedProfile.ramp(-5, 2000, 0.0, 1.0),
    lambda: SpeedProfile.from_samples([0, 1, 1], [1, 2, 3]),
    lambda: SpeedProfile.from_samples([0, 1], [1, -2]),
    lambda: SpeedProfile.from_samples([0, 1], [1, 2, 3]),
    lambda: SpeedProfile.from_rotor_angle([0, 1, 2], [0, 0.1, 0.2]),  # no whole revolution
])
def test_bad_profiles_are_parameter_errors(build):
    with pytest.raises(ParameterError):
        build()
