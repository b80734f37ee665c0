"""Regression tests from the independent numerics review (each names the defect it guards against)."""

from __future__ import annotations

import numpy as np
import pytest

from amb_validate.model.params import load_params
from amb_validate.sim import simulate, simulate_batch
from amb_validate.sim.simulate import CHUNK_SECONDS

PARAMS = load_params()


def test_batch_end_time_a_rounding_error_past_a_chunk_boundary():
    """t_out = arange(n)·(1/fs) with n/fs a multiple of the chunk length: 300·(1/20000) is
    0.015000000000000001 but 3·0.005 is 0.015, so the kernel's last chunk boundary sat 2e-18 s
    before t_end and the final step (below h_min) raised a spurious step-size underflow in
    simulate_batch.  The batch run must finish and take the same steps as simulate (bit-identical)."""
    dt = 1.0 / 20000.0
    t_out = np.arange(301) * dt
    chunk_stop = round(t_out[-1] / CHUNK_SECONDS) * CHUNK_SECONDS
    assert 0.0 < t_out[-1] - chunk_stop < 1e-15  # the configuration that used to fail
    single = simulate(PARAMS, t_out=t_out, blocks=False, progress=False)
    batch = simulate_batch([PARAMS], t_out=t_out, blocks=False)
    np.testing.assert_array_equal(batch.displacement[0], single.displacement)


def test_phase_and_sign_conventions_end_to_end_against_the_closed_form(tmp_path):
    """Closed form vs the whole chain: blocks off, stiffness_damping, started on the periodic steady
    state (frequency_response.linear_steady_state), simulated, passed through the rig emulator (probes at
    ±45°, 0.2 µm noise, keyphasor at φ ≡ 0, 16-bit board), calibrated back with the emulator's rig file
    and reduced by metrics.ellipse_1x.  The 1X amplitude and phase lag per probe must equal
    frequency_response.steady_state_amplitude_phase and the mean the static sag, within 5 standard
    errors of the least-squares fit under the emulated noise (1000 samples: σ_A = σ·sqrt(2/N) =
    9 nm, σ_phase = σ_A / A = 1.2 mrad, σ_mean = σ/sqrt(N) = 6 nm).  Unlike the acceptance test (the
    simulator on both sides), the reference here is independent of the simulator and of the metrics, so
    a flipped unbalance direction, keyphasor, probe sign or phase convention anywhere would fail it
    (by π in phase or ~2A in amplitude); the orbit must whirl forward (+x → +y, with the shaft)."""
    from amb_validate import metrics, rig
    from amb_validate.calibration import load_rig, to_displacement
    from amb_validate.model import frequency_response as fr

    p = PARAMS.replace(options=PARAMS.options.replace(amb_force_law="stiffness_damping"))
    y_static, y_hat = fr.linear_steady_state(p)
    fs, sigma = 20000.0, 0.2e-6
    sim = simulate(p, t_end=0.05, sample_rate=fs, blocks=False, y0=y_static + y_hat.real, progress=False)
    chain = rig.SensorChain(probe_noise=sigma)
    raw = rig.emulate_from_displacement(sim.to_dataset(), chain=chain, seed=20261214)
    rig_path = tmp_path / "rig.toml"
    rig_path.write_text(rig.rig_file_text(chain))
    measured = to_displacement(raw, load_rig(rig_path))
    e = metrics.ellipse_1x(measured)

    amp, lag = fr.steady_state_amplitude_phase(p)
    n = measured.sizes["time"]
    sigma_a = sigma * np.sqrt(2.0 / n)
    got_amp = e["amplitude_1x"].values.reshape(4)
    got_lag = e["phase_1x"].values.reshape(4)
    np.testing.assert_allclose(got_amp, amp, rtol=0, atol=5 * sigma_a)
    lag_error = np.angle(np.exp(1j * (got_lag - lag)))
    assert np.all(np.abs(lag_error) < 5 * sigma_a / amp)
    np.testing.assert_allclose(e["mean_position"].values.reshape(4), fr.static_sag(p), rtol=0,
                               atol=5 * sigma / np.sqrt(n))
    assert list(e["whirl"].values) == ["forward", "forward"]


def test_kernel_contact_time_factor_is_the_hertz_closed_form():
    """The kernel's first-step estimate uses t_c = F·δ_max/v; F must be the undamped Hertz closed form
    (2/p)·B(1/p, 1/2), p = 19/9, checked against the energy-integral quadrature of model.contact."""
    from amb_validate.model.contact import hertz_contact_time_quadrature, hertz_undamped_impact
    from amb_validate.sim.kernels import HERTZ_DURATION_FACTOR

    d_max, _ = hertz_undamped_impact(2.5e-3, 2.4e9, 0.1)
    t_quad = hertz_contact_time_quadrature(2.5e-3, 2.4e9, 0.1)
    assert HERTZ_DURATION_FACTOR * d_max / 0.1 == pytest.approx(t_quad, rel=1e-9)
