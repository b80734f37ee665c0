"""What the filter takes from a record: noise floor, kernel time offset, channel subsets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amb_validate.ident import identify
from amb_validate.ident._data import filter_data, noise_floor
from amb_validate.model.params import load_params
from ident_records import TRUE_PHASE, recording, truth_params


def test_noise_floor_of_white_noise_on_a_synchronous_response():
    rng = np.random.default_rng(7)
    fs, n = 20000.0, 4000
    t = np.arange(n) / fs
    z = 10e-6 * np.cos(2 * np.pi * 200 * t)[:, None] + rng.normal(0.0, 0.2e-6, (n, 4))
    sigma = noise_floor(z, fs, shaft_hz=200.0)
    np.testing.assert_allclose(sigma, 0.2e-6, rtol=0.05)


def test_kernel_time_puts_the_model_shaft_angle_on_the_keyphasor_angle():
    ds = recording(seed=0, settle=0.3)  # record time 0 is simulated time 0.3 s: true angle ω (0.3 s + t)
    d = filter_data(ds)
    omega = 12000 * math.pi / 30
    wrapped = np.angle(np.exp(1j * (d.shaft_angle - omega * (0.3 + d.time))))
    assert np.max(np.abs(wrapped)) < 2e-4  # the keyphasor's event jitter is averaged by the constant-speed fit
    assert d.phase_known and 0 <= d.t_offset < 2 * math.pi / d.omega and d.phase_residual < 1e-3


def test_one_plane_is_enough():
    ds = recording(seed=2).sel(plane=["left"])
    r = identify(ds, load_params(options={"amb_force_law": "pid_nonlinear"}), blocks=False)
    assert r.channels == ("left.x", "left.y")
    e_true = truth_params().rotor.unbalance_eccentricity
    assert abs(r.value("unbalance_eccentricity") / e_true - 1) < 2e-3
    assert abs(math.degrees(r.value("unbalance_phase") - TRUE_PHASE)) < 0.2


def test_a_record_without_channels_the_model_measures():
    ds = recording(seed=0).assign_coords(plane=["front", "back"])
    with pytest.raises(Exception, match="none of the channels"):
        filter_data(ds)


def test_the_noise_floor_knows_its_own_scatter_exactly():
    """The floor σ̂² is a quadratic form of the samples; ``noise_floor_moments`` gives its relative
    variance and its covariance with the mean square of the last N samples in closed form.  Reference:
    a seeded Monte Carlo of ``noise_floor`` itself on 2 000 white records (n = 8 001 at 20 kHz, the
    bundled recording's): the sample moments agree within their own sampling error (±3 %, ±10 %)."""
    from amb_validate.ident._data import noise_floor_moments

    n, fs, tail = 8001, 20000.0, 4000
    mom = noise_floor_moments(n, fs, shaft_hz=200.0, tail=tail)
    rng = np.random.default_rng(11)
    est, mean_square = [], []
    for _ in range(50):
        z = rng.normal(0.0, 1.0, (n, 40))
        est.append(noise_floor(z, fs, shaft_hz=200.0) ** 2)
        mean_square.append((z[-tail:] ** 2).mean(axis=0))
    est, mean_square = np.concatenate(est), np.concatenate(mean_square)
    assert est.mean() == pytest.approx(1.0, abs=3 * math.sqrt(mom["var_rel"] / est.size))  # unbiased
    assert est.var() == pytest.approx(mom["var_rel"], rel=0.1)
    assert np.cov(est, mean_square)[0, 1] == pytest.approx(mom["cov_rel"], rel=0.2)
    assert mom["dof"] == pytest.approx(2 / mom["var_rel"]) and 2000 < mom["dof"] < 4000
    assert noise_floor_moments(n, fs, shaft_hz=200.0)["cov_rel"] == 0.0  # no tail asked for
