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
