"""Least-squares unbalance from 1X vectors: closed-form against simulated influence coefficients, and an
exact recovery on a noise-free record built from the closed form."""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from amb_validate.ident._data import filter_data
from amb_validate.ident.baseline import influence_closed_form, influence_simulated, least_squares_unbalance
from amb_validate.model import frequency_response as fr
from amb_validate.model.params import load_params


def test_closed_form_and_simulated_influence_coefficients_agree_for_a_linear_law():
    p = load_params()  # stiffness_damping: linear, the closed form is exact
    idx = np.arange(4)
    c_closed = influence_closed_form(p, p.speed, idx)
    c_sim = influence_simulated(p, p.speed, idx, blocks=False, scale=2e-5)
    np.testing.assert_allclose(c_sim, c_closed, rtol=1e-3)


def test_least_squares_recovers_the_unbalance_of_a_noise_free_record():
    p = load_params().replace(rotor__unbalance_eccentricity=11e-6, rotor__unbalance_phase=math.radians(-130))
    x_hat = fr.unbalance_response(p)
    fs, w = 20000.0, p.speed
    t = np.arange(2001) / fs
    phi = w * t + 0.7
    disp = np.real(x_hat[None, :] * np.exp(1j * phi)[:, None]).reshape(-1, 2, 2) + 3e-6
    ds = xr.Dataset({"displacement": (("time", "plane", "axis"), disp, {"units": "m"}),
                     "rotor_angle": ("time", phi)},
                    coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]}, attrs={"sample_rate": fs})
    ls = least_squares_unbalance(filter_data(ds), p, np.full(4, 0.2e-6), blocks=False)
    assert ls.method == "closed form"
    assert ls.eccentricity == np.float64(ls.eccentricity) and abs(ls.eccentricity / 11e-6 - 1) < 1e-9
    assert abs(ls.phase - math.radians(360 - 130)) < 1e-9  # reported in [0, 2π): -130° is 230°
