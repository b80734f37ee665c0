"""The budget of ``sensitivity --model`` (amb_validate/vv/sensitivity.py) on a measured sensitivity of known
random error.

Reference: the H1 bounds |Ĥ1| (1 ± z ε) of the estimator (stability/measured.py, z = 1.96) and Bendat &
Piersol's ε, the relative standard deviation of |Ĥ1| (Random Data, Table 9.6; checked against a Monte Carlo of
the estimator in tests/test_vv_measurement.py): the budget's noise term of a peak read on one line is ε |S|.
"""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from amb_validate.model.params import load_params
from amb_validate.stability.loop import LOOP_KEYS, linear_loop
from amb_validate.stability.measured import SensitivityEstimate
from amb_validate.vv.sensitivity import sensitivity_budget

RPM, EPS, Z = 12000.0, 0.04, 1.96


def estimate_of(params, eps=EPS):
    """The model's own S_ii on 40 lines, each loop valid on the line of its peak only, bounds |S|(1 ± z ε)."""
    f = np.linspace(20.0, 800.0, 40)
    loop = linear_loop(params, RPM * np.pi / 30.0)
    s = np.diagonal(loop.sensitivity(2j * np.pi * f), axis1=-2, axis2=-1)
    mag = np.abs(s)
    valid = np.zeros(s.shape, bool)
    valid[np.argmax(mag, axis=0), np.arange(4)] = True
    dims = ("frequency", "loop")
    data = xr.Dataset({"h1": (dims, s), "h2": (dims, s), "coherence": (dims, np.full(s.shape, 0.99)),
                       "magnitude_lower": (dims, mag * (1 - Z * eps)), "magnitude_upper": (dims, mag * (1 + Z * eps)),
                       "valid": (dims, valid)}, coords={"frequency": f, "loop": list(LOOP_KEYS)})
    settings = {"estimator": "H1", "bound_z": Z, "resolution_hz": float(f[1] - f[0])}
    return SensitivityEstimate(data=data, peaks={}, settings=settings, source="constructed"), mag.max(axis=0)


def test_the_noise_term_of_each_peak_is_the_estimate_s_random_error():
    params = load_params(options={"amb_force_law": "pid_nonlinear"})
    est, peak = estimate_of(params)
    budget = sensitivity_budget(est, params, rpm=RPM, members=4)
    for j, loop in enumerate(LOOP_KEYS):
        e = budget.entry("sensitivity_peak", loop)
        assert e.E == pytest.approx(0.0, abs=1e-12)  # the model read on its own lines
        assert e.parts["u_D"]["noise"] == pytest.approx(EPS * peak[j], rel=0.25), loop  # 64 draws: 9 % s.e.
