"""The stability analysis with the controller as the rig has it (controller_delay, controller_sample_rate,
amplifier_bandwidth, antialias_bandwidth in the loop's construction, amb_validate.stability.loop).

References: the independent 4-loop model quoted in issue 23 (per-loop peak |S_ii| and σ_max with a 50 µs
delay, pid_nonlinear, 12 000 r/min); the exact characteristic equation det(Z(λ) − A K_u C(λ) T_s) = 0 with
e^{−λT} (roots by the secant method: a route without the Padé approximation); the limit f_s → ∞ of the
sampled loop (the kernel's sampled free response against the discrete loop is tests/test_sim_controller.py).
"""

import math

import numpy as np
import pytest
from scipy.optimize import newton

from amb_validate.model.params import load_params
from amb_validate.model.rotor import gyroscopic_matrix, mass_matrix
from amb_validate.stability import linear_loop, stability

W12K = 12000 * math.pi / 30


def test_peak_sensitivity_with_a_50_us_delay_matches_the_independent_four_loop_model():
    """Issue 23's independent 4-loop model: per-loop peak 1.4322 at 316 Hz, σ_max 1.6592 at 228 Hz (to 1 %);
    without the delay both figures are today's (1.285 per loop)."""
    p = load_params(options={"amb_force_law": "pid_nonlinear", "controller_delay": 5e-5})
    res = stability(p, rpm=12000)
    for key in ("left_x", "left_y", "right_x", "right_y"):
        assert res.peaks[key]["peak"] == pytest.approx(1.4322, rel=0.01)
        assert res.peaks[key]["frequency_hz"] == pytest.approx(316.0, rel=0.01)
    assert res.peaks["mimo"]["peak"] == pytest.approx(1.6592, rel=0.01)
    assert res.peaks["mimo"]["frequency_hz"] == pytest.approx(228.0, rel=0.01)
    base = stability(load_params(options={"amb_force_law": "pid_nonlinear"}), rpm=12000)
    assert base.peaks["left_x"]["peak"] == pytest.approx(1.285, abs=5e-4)
    assert any("delay is exact" in n for n in res.notes)


def test_pade_poles_are_the_exact_roots_of_the_delayed_characteristic_equation():
    """The rotor modes of the Padé closed loop are roots of det(Z(λ) − A K_u C(λ) T_s), C(λ) with the exact
    e^{−λT}: each refined by the secant method moves by less than 1e-7 |λ|."""
    p = load_params(options={"amb_force_law": "pid_nonlinear", "controller_delay": 5e-5,
                             "amplifier_bandwidth": 3000.0})
    loop = linear_loop(p, W12K)
    rotor = loop.params.rotor
    stiff = loop._a @ (loop.magnet_stiffness[:, None] * loop._t_a)

    def char(lam):
        z = lam**2 * mass_matrix(rotor) + lam * gyroscopic_matrix(rotor, W12K) - stiff
        return np.linalg.det(z - loop._a @ (loop.input_gain * complex(loop.controller(lam)) * loop._t_s)) / 1e24

    lam = loop.poles()
    modes = lam[(lam.imag > 2 * np.pi * 30) & (np.abs(lam) < 2 * np.pi * 3000)]  # the rotor's modes
    assert modes.size >= 3
    for guess in modes:
        root = newton(char, guess, tol=1e-10 * abs(guess), maxiter=100)
        assert abs(root - guess) < 1e-7 * abs(guess), (guess, root)


def test_discrete_loop_is_the_alias_sum_of_the_continuous_one():
    """The sampled loop (plant discretised by matrix exponentials with its fractional input delay) against an
    independent route, the sampling theorem for a zero-order hold: L_d(e^{jωT_s}) = Σ_k L_c(j(ω + k ω_s)),
    L_c the continuous loop with the hold's fundamental, the delay and the lags (the describing response).
    Agreement to 1e-12; the describing response alone (k = 0) is 2 % off at 0.45 f_s."""
    p = load_params(options={"amb_force_law": "pid", "controller_sample_rate": 10000.0, "controller_delay": 3e-5,
                             "amplifier_bandwidth": 3000.0})
    loop = linear_loop(p, 1256.6)
    f = np.array([1000.0, 3000.0, 4500.0])
    exact = loop.loop_gain(2j * np.pi * f)
    k = np.arange(-1000, 1001)
    s = 2j * np.pi * (f[:, None] + k[None, :] * 10000.0)
    terms = -loop.plant(s) * loop.controller(s)[..., None, None]
    scale = np.abs(exact).max()
    assert np.abs(terms.sum(axis=1) - exact).max() < 1e-12 * scale
    assert np.abs(terms[:, 1000] - exact).max() > 0.01 * scale


def test_sampled_poles_tend_to_the_continuous_poles_as_the_rate_grows():
    """The discrete loop's rotor modes ln(z)/T_s → the continuous loop's (the same delay as Padé sections)
    as f_s → ∞, the gap falling like T_s."""
    base = {"amb_force_law": "pid", "controller_delay": 4e-5}

    def modes(**extra):
        lam = linear_loop(load_params(options={**base, **extra}), W12K).poles()
        lam = lam[(lam.imag > 2 * np.pi * 30) & (lam.imag < 2 * np.pi * 3000)]
        return np.sort_complex(lam)

    ref = modes()
    gaps = [np.max(np.abs(modes(controller_sample_rate=fs) - ref) / np.abs(ref)) for fs in (2e5, 2e6)]
    assert gaps[1] < 0.01 and 8 < gaps[0] / gaps[1] < 12, gaps


def test_sampled_stability_stops_below_nyquist_and_campbell_has_no_overdamped_pair():
    """A sampled controller's responses stop below f_s/2; the overdamped, gyroscopically split pair of the
    sampled derivative pole (ζ ≈ 0.99997) is no mode of the Campbell table, so no crossing at ~700 r/min."""
    p = load_params(options={"amb_force_law": "pid_nonlinear", "controller_sample_rate": 20000.0,
                             "controller_delay": 5e-5})
    res = stability(p, rpm=12000)
    assert res.responses["frequency"].values.max() < 10000.0
    assert any("Nyquist" in n for n in res.notes)
    assert all(c["rpm"] > 2000 for c in res.crossings), res.crossings
    zeta = res.campbell["damping_ratio"]
    assert np.nanmax(zeta) < 0.99875


def test_eq5_law_takes_the_controller_chain_at_the_running_speed():
    """Eq. 5 read with a 60 us delay and a 2 kHz amplifier: the loop's controller is K + sC with K + jΩC =
    K_xx − G_A G_S K_ix G_PID(jΩ) e^{−jΩT}/(1 + jΩτ_a) at the running speed Ω (eq. 1's K_xx, K_ix and eq. 4's
    PID written out here by hand); the ideal chain's coefficients differ from it by far more than rounding."""
    opts = {"amb_force_law": "stiffness_damping", "controller_delay": 6e-5, "amplifier_bandwidth": 2000.0}
    p = load_params(options=opts)
    a = p.amb
    kxx = a.mu0 * a.pole_area * a.coil_turns**2 * a.bias_current**2 / a.air_gap**3
    kix = a.mu0 * a.pole_area * a.coil_turns**2 * a.bias_current / a.air_gap**2
    s = 1j * W12K
    g = (a.kp + a.ki / s + a.kd * s / (1 + a.tau_d * s)) * np.exp(-s * 6e-5) / (1 + s / (2 * math.pi * 2000.0))
    hand = kxx - a.amplifier_gain * a.sensor_gain * kix * g  # K + jΩC
    loop = linear_loop(p, W12K)
    assert complex(loop.controller(s)) == pytest.approx(hand, rel=1e-9)
    ideal = linear_loop(load_params(options={"amb_force_law": "stiffness_damping"}), W12K)
    assert abs(complex(ideal.controller(s)) - hand) > 0.05 * abs(hand)
