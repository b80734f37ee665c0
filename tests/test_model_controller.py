"""The controller as the rig has it (amb_validate.model.controller) and its options.

References: python-control's ``c2d(..., 'zoh')`` and ``pade`` (an independent library), scipy's
``cont2discrete`` and ``solve_ivp`` (a second route to the discretisation with a fractional input delay),
the closed forms e^{−jωT} and K + jωC = K_xx − G_A G_S K_ix G(jω) (eq. 5), and the limit T_s → 0.
"""

import math

import numpy as np
import pytest

from amb_validate.errors import ParameterError
from amb_validate.model import amb as amb_eq
from amb_validate.model import controller as ctrl
from amb_validate.model.params import ModelOptions, load_params

P = load_params()
AMB = P.amb


def _pid_state_space():
    """Eq. 4's PID with states [I, w]: İ = e, ẇ = (e − w)/τd, G = ki I + kd (e − w)/τd + kp e."""
    control = pytest.importorskip("control")
    tau = AMB.tau_d
    return control.ss([[0.0, 0.0], [0.0, -1.0 / tau]], [[1.0], [1.0 / tau]], [[AMB.ki, -AMB.kd / tau]],
                      [[AMB.kp + AMB.kd / tau]])


@pytest.mark.parametrize("fs", [5000.0, 20000.0, 100000.0])
def test_pid_zoh_is_python_controls_c2d(fs):
    """The exact zero-order-hold discretisation of eq. 4 equals python-control's c2d(..., 'zoh')."""
    control = pytest.importorskip("control")
    ref = control.c2d(_pid_state_space(), 1.0 / fs, method="zoh")
    phi, gamma, c, d = ctrl.pid_zoh(AMB, 1.0 / fs)
    np.testing.assert_allclose(phi, ref.A, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(gamma, np.ravel(ref.B), rtol=1e-10)
    np.testing.assert_allclose(c, np.ravel(ref.C), rtol=1e-12)
    assert d == pytest.approx(float(ref.D[0, 0]), rel=1e-12)
    f = np.array([10.0, 300.0, 0.3 * fs])
    z = np.exp(2j * np.pi * f / fs)
    got = ctrl.discrete_pid_transfer(AMB, z, 1.0 / fs)
    want = np.array([complex(ref(zi)[0, 0]) if np.ndim(ref(zi)) else complex(ref(zi)) for zi in z])
    np.testing.assert_allclose(got, want, rtol=1e-9)


def test_continuous_delay_is_a_pure_phase_minus_omega_t():
    """e^{−jωT}: the delayed controller over the ideal one has modulus 1 and phase −ωT (closed form)."""
    f = np.linspace(1.0, 2.0e4, 400)
    s = 2j * np.pi * f
    for delay in (1e-5, 5e-5, 1e-4):
        ratio = ctrl.controller_transfer(AMB, ctrl.ControllerChain(delay=delay), s) / amb_eq.pid_transfer(AMB, s)
        np.testing.assert_allclose(np.abs(ratio), 1.0, rtol=1e-12)
        np.testing.assert_allclose(np.unwrap(np.angle(ratio)), -2 * np.pi * f * delay, atol=1e-9)


def test_amplifier_and_filter_are_first_order_lags_at_their_bandwidth():
    """At its bandwidth a first-order lag is 1/(1 + j): −3 dB and −45°."""
    for chain, f3 in ((ctrl.ControllerChain(amplifier_bandwidth=2000.0), 2000.0),
                      (ctrl.ControllerChain(antialias_bandwidth=7000.0), 7000.0)):
        s = 2j * np.pi * f3
        ratio = complex(ctrl.controller_transfer(AMB, chain, s) / amb_eq.pid_transfer(AMB, s))
        assert ratio == pytest.approx(1.0 / (1.0 + 1.0j), rel=1e-12)


def test_sampled_describing_response_tends_to_the_continuous_pid():
    """T_s → 0: G_d(e^{jωT_s})·ZOH(jω) → G_PID(jω), the error falling like T_s (first order)."""
    s = 2j * np.pi * np.array([50.0, 500.0])
    errs = []
    for fs in (1e5, 1e6, 1e7):
        got = ctrl.controller_transfer(AMB, ctrl.ControllerChain(sample_rate=fs), s)
        errs.append(np.max(np.abs(got / amb_eq.pid_transfer(AMB, s) - 1)))
    assert errs[2] < 1e-3 and errs[0] / errs[1] > 8 and errs[1] / errs[2] > 8, errs


def test_eq5_coefficients_ideal_bit_identical_and_the_identity_with_a_chain():
    """Ideal chain: amb_eq's K, C, K_d bit for bit; with a chain: K + jωC = K_xx − G_A G_S K_ix G(jω)."""
    w = np.array([100.0, 1256.6, 3000.0])
    k, c, kd = ctrl.eq5_coefficients(AMB, ctrl.ControllerChain(), w)
    assert np.array_equal(k, amb_eq.stiffness(AMB, w)) and np.array_equal(c, amb_eq.damping(AMB, w))
    assert np.array_equal(kd, amb_eq.dynamic_stiffness(AMB, w))
    chain = ctrl.ControllerChain(sample_rate=20000.0, delay=3e-5, amplifier_bandwidth=2500.0)
    k, c, kd = ctrl.eq5_coefficients(AMB, chain, w)
    g = amb_eq.control_gain(AMB) * amb_eq.current_stiffness(AMB)
    want = amb_eq.displacement_stiffness(AMB) - g * ctrl.controller_transfer(AMB, chain, 1j * w)
    np.testing.assert_allclose(k + 1j * w * c, want, rtol=1e-13)
    np.testing.assert_allclose(kd, np.abs(want), rtol=1e-13)


def _plant():
    from amb_validate.model.frequency_response import pid_rotor_plant

    p = load_params(options={"amb_force_law": "pid"})
    return pid_rotor_plant(p, 1000.0)


def test_zoh_discretise_equals_scipy_without_delay_and_solve_ivp_with_a_fractional_one():
    """δ = 0: scipy.signal.cont2discrete('zoh'); δ > 0: solve_ivp of ẋ = A x + B u with u_old on [0, δ)
    and u_new on [δ, T) (a second route, by integration)."""
    from scipy.integrate import solve_ivp
    from scipy.signal import cont2discrete

    a, b, c = _plant()
    ts = 5e-5
    phi, g_early, g_late = ctrl.zoh_discretise(a, b, ts, 0.0)
    ref = cont2discrete((a, b, c, np.zeros((4, 4))), ts, method="zoh")
    np.testing.assert_allclose(phi, ref[0], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(g_late, ref[1], rtol=1e-9, atol=1e-15)
    assert not np.any(g_early)
    delta = 1.7e-5
    phi, g_early, g_late = ctrl.zoh_discretise(a, b, ts, delta)
    rng = np.random.default_rng(4)
    x0, u_old, u_new = rng.normal(size=8) * 1e-5, rng.normal(size=4), rng.normal(size=4)
    sol1 = solve_ivp(lambda t, x: a @ x + b @ u_old, (0, delta), x0, rtol=1e-12, atol=1e-18, method="DOP853")
    sol2 = solve_ivp(lambda t, x: a @ x + b @ u_new, (delta, ts), sol1.y[:, -1], rtol=1e-12, atol=1e-18, method="DOP853")
    want = sol2.y[:, -1]
    got = phi @ x0 + g_early @ u_old + g_late @ u_new
    np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-12 * np.max(np.abs(want)))


def test_pade_section_is_python_controls_pade_and_the_cascade_phase_error_is_small():
    """One (2,2) section equals control.pade(T, 2); the cascade's phase error at the reference frequency
    stays below k·6.5e-5 rad (k sections, PADE_SECTION_PHASE = 0.5 rad each: the (2,2) error closed form)."""
    control = pytest.importorskip("control")
    delay = 5e-5
    a, b, c, d = ctrl.pade_delay(delay, sections=1)
    num, den = control.pade(delay, 2)
    f = np.array([100.0, 1000.0, 5000.0])
    s = 2j * np.pi * f
    ours = np.array([(c @ np.linalg.solve(si * np.eye(2) - a, b) + d)[0, 0] for si in s])
    np.testing.assert_allclose(ours, np.polyval(num, s) / np.polyval(den, s), rtol=1e-10)
    a, b, c, d = ctrl.pade_delay(delay)
    k = ctrl.pade_sections(delay)
    s = 2j * np.pi * ctrl.PADE_REFERENCE_HZ
    h = (c @ np.linalg.solve(s * np.eye(a.shape[0]) - a, b) + d)[0, 0]
    assert abs(h) == pytest.approx(1.0, abs=1e-9)
    assert abs(np.angle(h * np.exp(s * delay))) < k * 6.5e-5


def test_delay_split_whole_periods_and_remainder():
    assert ctrl.ControllerChain(sample_rate=20000.0, delay=5e-5).delay_split() == (1, 0.0)
    m, frac = ctrl.ControllerChain(sample_rate=20000.0, delay=3e-5).delay_split()
    assert m == 0 and frac == pytest.approx(3e-5, rel=1e-12)
    m, frac = ctrl.ControllerChain(sample_rate=10000.0, delay=2.5e-4).delay_split()
    assert m == 2 and frac == pytest.approx(5e-5, rel=1e-9)
    with pytest.raises(ParameterError, match="continuous"):
        ctrl.ControllerChain(delay=1e-5).delay_split()


def test_sampled_loop_tends_to_the_continuous_loop_as_the_rate_grows():
    """The exact discrete S_ii at the summing point → the continuous S_ii with the same delay as f_s → ∞,
    the error falling like T_s (the derivative filter's step-invariant form differs by O(T_s/τd))."""
    from amb_validate.stability import linear_loop

    p = load_params(options={"amb_force_law": "pid", "controller_delay": 5e-5})
    f = np.array([50.0, 300.0, 1000.0])
    ref = linear_loop(p, 1000.0).sensitivity(2j * np.pi * f)
    errs = []
    for fs in (2e5, 2e6):
        q = p.replace(options=p.options.replace(controller_sample_rate=fs))
        got = linear_loop(q, 1000.0).sensitivity(2j * np.pi * f)
        errs.append(np.max(np.abs(np.diagonal(got, axis1=1, axis2=2) / np.diagonal(ref, axis1=1, axis2=2) - 1)))
    assert errs[1] < 0.01 and 8 < errs[0] / errs[1] < 12, errs


def test_model_options_controller_values_checked():
    o = ModelOptions().replace(controller_delay="5e-05", controller_sample_rate=20000)
    assert o.controller_delay == 5e-5 and isinstance(o.controller_sample_rate, float)
    assert ModelOptions().controller_is_ideal and not o.controller_is_ideal
    with pytest.raises(ParameterError, match="must not be negative"):
        ModelOptions(controller_delay=-1e-5)
    with pytest.raises(ParameterError, match="outside .* a unit typo"):
        ModelOptions(controller_delay=50.0)  # 50 µs written as 50
    with pytest.raises(ParameterError, match="is not a number"):
        ModelOptions(amplifier_bandwidth="fast")
    with pytest.raises(ParameterError, match="finite number"):
        ModelOptions(antialias_bandwidth=math.inf)
    with pytest.raises(ParameterError, match="controller_delay_samples|over the limit"):
        ModelOptions(controller_delay=0.009, controller_sample_rate=1.0e6)  # 9000 periods of delay line
