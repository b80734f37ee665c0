"""The controller chain in the kernels (amb_validate.sim._controller, the chain in sim._rhs): the sampled
PID with its zero-order hold and delay line, the amplifier and the anti-alias filter in the time domain.

References: the exact discretisation of the closed loop by matrix exponentials
(:func:`amb_validate.model.controller.sampled_loop`, scipy's expm: a second implementation, not the kernel's
integration); the matrix exponential of the continuous chain's closed-loop matrix; the frequency-domain
sensitivity at the summing point (stability's loop: a route independent of the time-domain simulator), to
the 0.5 % the continuous PID's routes agree to today (tests/test_sensitivity.py); the eq. 5 closed form with
the chain; bit-identity of a run in chunks with one call (the kernels' contract).
"""

import math

import numpy as np
import pytest
from scipy.linalg import expm

from amb_validate.errors import ParameterError
from amb_validate.model import amb as amb_eq
from amb_validate.model import controller as ctrl
from amb_validate.model import frequency_response as fr
from amb_validate.model.contact import state_layout
from amb_validate.model.injection import Injection
from amb_validate.model.params import load_params
from amb_validate.sim import kernels as K
from amb_validate.sim.simulate import simulate

W12K = 12000 * math.pi / 30


def _quiet(law="pid", **options):
    """Parameters without gravity and unbalance: the free response of the linear loop only."""
    p = load_params(options={"amb_force_law": law, **options})
    return p.replace(rotor__gravity=(0.0, 0.0), rotor__unbalance_eccentricity=0.0)


def _start(p):
    lay = state_layout(p, blocks=False)
    y0 = np.zeros(lay.n_state)
    y0[0:3] = [10e-6, -5e-6, 1e-5]
    return y0


@pytest.mark.parametrize("options", [
    {"controller_sample_rate": 20000.0, "controller_delay": 5e-5},  # one whole period: hold at the samples
    {"controller_sample_rate": 20000.0, "controller_delay": 3e-5, "amplifier_bandwidth": 2000.0},
    {"controller_sample_rate": 10000.0, "controller_delay": 1.37e-4, "amplifier_bandwidth": 3000.0,
     "antialias_bandwidth": 8000.0},  # 1 period + 37 us, every part of the chain
    {"controller_sample_rate": 50000.0, "controller_delay": 6.3e-5, "antialias_bandwidth": 20000.0},
])
def test_sampled_kernel_equals_the_exact_discrete_closed_loop(options):
    """The rotor at the sample instants, from an offset start: the kernel (DOPRI5 between the instants,
    the PID's ZOH step at them) against Φ_cl^k x0 of the discretised loop, to 1e-8 relative."""
    p = _quiet(**options)
    y0 = _start(p)
    a_r, b_r, c_s = fr.pid_rotor_plant(p, W12K)
    loop = ctrl.sampled_loop(a_r, b_r, c_s, p.amb, ctrl.chain_of(p), amb_eq.control_gain(p.amb))
    t = np.arange(60) / options["controller_sample_rate"]
    run = simulate(p, rpm=12000, t_out=t, y0=y0, blocks=False, rtol=1e-11, atol=1e-15)
    phi = loop.closed_loop_matrix()
    x = np.zeros(phi.shape[0])
    x[:8] = y0[:8]  # the chain's states, the PID's and the delay line start at 0 in both
    xs = [x]
    for _ in range(len(t) - 1):
        xs.append(phi @ xs[-1])
    q = np.array(xs)[:, :4]
    assert np.max(np.abs(run.states[:, :4] - q)) < 1e-8 * np.max(np.abs(q))


def test_continuous_chain_equals_the_matrix_exponential_of_its_state_matrix():
    """Amplifier and filter as states (continuous PID): the kernel's state against expm(A t) y0 of
    frequency_response.state_matrix, whose order is the simulator's [q, q̇, I, w, s_f, i]."""
    p = _quiet(amplifier_bandwidth=2500.0, antialias_bandwidth=6000.0)
    y0 = _start(p)
    y0[state_layout(p, blocks=False).antialias] = 3e-6
    a = fr.state_matrix(p, W12K)
    assert a.shape == (24, 24)
    t = np.linspace(0.0, 0.01, 11)
    run = simulate(p, rpm=12000, t_out=t, y0=y0, blocks=False, rtol=1e-11, atol=1e-15)
    want = np.array([expm(a * ti) @ y0 for ti in t])
    np.testing.assert_allclose(run.states[:, :4], want[:, :4], atol=1e-9 * np.max(np.abs(want[:, :4])))
    lay = state_layout(p, blocks=False)
    np.testing.assert_allclose(run.states[:, lay.amplifier], want[:, lay.amplifier],
                               atol=1e-8 * np.max(np.abs(want[:, lay.amplifier])))


def _injection_route(p, inj, fs, settle, period, n_per):
    """Lines of d and e = s_f + d over whole periods after the run-in; s_f is what the controller senses:
    the anti-alias filter's state when there is one (the summing point is behind the filter)."""
    result = simulate(p, rpm=12000, t_end=settle + (n_per + 1) * period, sample_rate=fs, blocks=False,
                      injection=inj.shifted(settle))
    run = result.to_dataset()
    k0, n = int(round(settle * fs)) + int(round(period * fs)), int(round(period * fs))
    sensed = run["displacement"].values.reshape(-1, 4)
    lay = state_layout(p, blocks=False)
    if lay.antialias.stop > lay.antialias.start:
        sensed = result.states[:, lay.antialias]
    d = run["injection"].values[k0:k0 + n_per * n].reshape(n_per, n, 4)
    e = d + sensed[k0:k0 + n_per * n].reshape(n_per, n, 4)
    f = np.fft.rfftfreq(n, 1 / fs)
    return f, np.fft.rfft(d, axis=1).mean(0), np.fft.rfft(e, axis=1).mean(0)


@pytest.mark.slow
def test_time_domain_injection_equals_the_frequency_domain_loop_with_the_chain():
    """ISO 14839-3 at the summing point, two routes: the simulator with a periodic multisine injected
    (sampled at the controller's own instants, recorded at its rate) against the exact discrete S(e^{jωT_s})
    of stability's loop, with a 50 us delay (one period) and with 30 us (a fractional hold), to the 0.5 %
    the continuous PID's routes agree to; and the continuous PID with amplifier and filter states against
    the continuous S with their lags."""
    from amb_validate.stability import linear_loop

    fs, period, settle, n_per = 20000.0, 0.05, 1.0, 4
    orders = [k * 200.0 for k in range(1, 11)]
    inj = Injection.multisine(2e-6, 20, 5000, period, exclude_hz=orders)
    for options in ({"controller_sample_rate": fs, "controller_delay": 5e-5},
                    {"controller_sample_rate": fs, "controller_delay": 3e-5, "amplifier_bandwidth": 3000.0},
                    {"amplifier_bandwidth": 3000.0, "antialias_bandwidth": 8000.0}):
        p = load_params(options={"amb_force_law": "pid", **options})
        f, dd, ee = _injection_route(p, inj, fs, settle, period, n_per)
        s_model = linear_loop(p, W12K).sensitivity(2j * np.pi * np.where(f > 0, f, 1.0))
        for j in range(4):
            lines = np.abs(dd[:, j]) > 1e-3 * np.abs(dd[:, j]).max()
            assert lines.sum() > 40
            ratio = (ee[lines, j] / dd[lines, j]) / s_model[lines, j, j]
            assert np.max(np.abs(ratio - 1)) < 0.005, (options, j, np.max(np.abs(ratio - 1)))


def test_a_run_in_chunks_is_one_run_and_a_batch_member_the_single_run():
    """The controller's instants taken at the start of the step from there: the kernel over [0, t1] with
    chunk boundaries off the sample grid and the wrapper's chunked calls give the same bits."""
    from amb_validate.sim.kernel_args import option_codes, pack_params, tolerance_vectors
    from amb_validate.sim.simulate import simulate_batch

    p = load_params(options={"amb_force_law": "pid_nonlinear", "controller_sample_rate": 20000.0,
                             "controller_delay": 3.3e-5, "amplifier_bandwidth": 2000.0})
    lay = state_layout(p, blocks=False)
    y0 = _start(p)
    t = np.linspace(0.0, 0.004, 81)
    packed = pack_params(p, omega=W12K, blocks=False)
    opts = option_codes(p.options, n_blocks=0)
    rv, av = tolerance_vectors(p, omega=W12K, blocks=False, rtol=1e-8, atol=1e-12)
    idx = np.arange(lay.n_state, dtype=np.int64)

    def run(bounds):
        y = y0.copy()
        out = np.zeros((t.size, lay.n_state))
        out[0] = y
        stats = np.zeros(K.N_STATS)
        for ta, tb in zip(bounds[:-1], bounds[1:]):
            a, b = np.searchsorted(t, ta, side="right"), np.searchsorted(t, tb, side="right")
            y_end = np.zeros(lay.n_state)
            st = K.integrate_core(y, packed, opts, ta, tb, 0.0, np.ascontiguousarray(t[a:b]), rv, av, 0.0, 0.004,
                                  10**7, idx, out[a:b], np.zeros(8), np.zeros(8, np.int64), np.zeros(8),
                                  -np.ones(0, np.int64), stats, y_end)
            assert st == K.OK
            y = y_end
        return out, y

    whole, y_whole = run(np.array([0.0, 0.004]))
    chunks, y_chunks = run(np.array([0.0, 0.0011, 0.002, 0.00255, 0.004]))  # 0.002 is a sample instant
    assert np.array_equal(whole[:, :4], chunks[:, :4]) and np.array_equal(y_whole, y_chunks)
    single = simulate(p, rpm=12000, t_out=t, y0=y0, blocks=False, rtol=1e-8, atol=1e-12)
    batch = simulate_batch([p, p], rpm=12000, t_out=t, y0=np.stack([y0, y0]), blocks=False, rtol=1e-8, atol=1e-12)
    np.testing.assert_array_equal(batch.displacement[1], single.to_dataset()["displacement"].values)


def test_options_at_zero_are_the_continuous_model_bit_for_bit():
    """The four options written explicitly as 0 run the same bits as none written (the golden tests hold
    the default's output unchanged across the kernel change)."""
    a = simulate(load_params(options={"amb_force_law": "pid_nonlinear"}), rpm=12000, t_end=0.005, blocks=False)
    b = simulate(load_params(options={"amb_force_law": "pid_nonlinear", "controller_delay": 0,
                                      "controller_sample_rate": 0.0, "amplifier_bandwidth": 0,
                                      "antialias_bandwidth": 0.0}), rpm=12000, t_end=0.005, blocks=False)
    assert np.array_equal(a.states, b.states)


def test_eq5_law_in_the_time_domain_reads_the_chain_at_the_shaft_speed():
    """stiffness_damping with a delay and an amplifier: the simulated 1X (blocks off, steady state) is the
    closed form with K(ω), C(ω) from the chain's response (frequency_response.unbalance_response)."""
    p = load_params(options={"controller_delay": 6e-5, "amplifier_bandwidth": 2000.0}).replace(
        rotor__gravity=(0.0, 0.0))
    y_s, y_hat = fr.linear_steady_state(p, W12K)
    t = np.arange(0, 0.02, 1 / 20000.0)
    run = simulate(p, rpm=12000, t_out=t, y0=y_s + y_hat.real, blocks=False, rtol=1e-10, atol=1e-14)
    x_hat = fr.unbalance_response(p, W12K)
    want = np.real(x_hat[None, :] * np.exp(1j * W12K * t)[:, None])
    got = run.to_dataset()["displacement"].values.reshape(-1, 4)
    assert np.max(np.abs(got - want)) < 1e-6 * np.max(np.abs(want))
    ideal = fr.unbalance_response(load_params(), W12K)
    assert np.max(np.abs(x_hat / ideal - 1)) > 0.01  # the chain matters


def test_what_the_time_domain_refuses():
    with pytest.raises(ParameterError, match="delay differential equation"):
        simulate(load_params(options={"amb_force_law": "pid", "controller_delay": 5e-5}), rpm=12000, t_end=0.01,
                 blocks=False)
    with pytest.raises(ParameterError, match="only the DOPRI5 stepper"):
        simulate(load_params(options={"amb_force_law": "pid", "controller_sample_rate": 20000.0}), rpm=12000,
                 t_end=0.01, blocks=False, solver="rk4", step=1e-6)
    # eqs. 5/6 carry the delay in their coefficients: a continuous delay is fine there
    simulate(load_params(options={"controller_delay": 5e-5}), rpm=12000, t_end=0.002, blocks=False)


def test_kernel_controller_response_equals_numpy():
    """controller_response (numba) against model.controller.controller_transfer (numpy), every part on."""
    from amb_validate.sim.kernel_args import pack_params

    for options in ({"controller_sample_rate": 20000.0, "controller_delay": 3e-5, "amplifier_bandwidth": 2000.0,
                     "antialias_bandwidth": 9000.0}, {"controller_delay": 1e-4, "amplifier_bandwidth": 500.0}):
        p = load_params(options=options)
        packed = pack_params(p, omega=W12K, blocks=False)
        for w in (30.0, 1256.6, 9000.0):
            got = K.controller_response(w, packed)
            want = complex(ctrl.controller_transfer(p.amb, ctrl.chain_of(p), 1j * w))
            assert got == pytest.approx(want, rel=1e-12)


def test_sampled_run_with_blocks_tends_to_the_continuous_run():
    """The full model (hybrid blocks, pid_nonlinear, gravity, unbalance) with the PID sampled at 0.2 and
    1 MHz: the displacement tends to the continuous controller's, first order in T_s (the hold's T_s/2 lag)."""
    p = load_params(options={"amb_force_law": "pid_nonlinear"})
    ref = simulate(p, rpm=12000, t_end=0.03, blocks=True).to_dataset()["displacement"].values
    errs = []
    for fs in (2e5, 1e6):
        q = p.replace(options=p.options.replace(controller_sample_rate=fs))
        got = simulate(q, rpm=12000, t_end=0.03, blocks=True).to_dataset()["displacement"].values
        errs.append(np.max(np.abs(got - ref)) / np.max(np.abs(ref)))
    assert errs[1] < 0.006 and 3.5 < errs[0] / errs[1] < 6.5, errs
