"""A matched simulation's shaft angle continues from its run-in (issue 16 E: ``time_offset`` ignored by
``rotor_angle`` survived, as no test used a non-zero offset).

References: at constant speed ω the angle at record time t is ω (t − t0 + run_in) (the run starts at φ = 0
``run_in`` seconds before the record's first sample t0: the definition of simulate_matched's run-in); on a
followed run-up the angle advances between two samples by exactly what the record's own angle does
(the profile is the record's, shifted by the offset).
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from amb_validate.model.params import load_params
from amb_validate.sim import simulate_matched

FS = 20_000.0


def _record(t, phi):
    disp = np.zeros((t.size, 2, 2))
    return xr.Dataset({"displacement": (("time", "plane", "axis"), disp, {"units": "m"}),
                       "rotor_angle": ("time", phi, {"units": "rad"})},
                      coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                      attrs={"sample_rate": FS, "kind": "measured"})


def test_constant_speed_angle_continues_from_the_run_in():
    t = 0.3 + np.arange(400) / FS  # a record that starts at 0.3 s
    omega = 12000 * 2 * math.pi / 60
    run_in = 0.0513  # not a whole number of revolutions: an offset ignored would show
    res = simulate_matched(_record(t, omega * t), load_params(), blocks=False, run_in=run_in)
    np.testing.assert_allclose(res.time, t)
    np.testing.assert_allclose(res.rotor_angle, omega * (t - t[0] + run_in), rtol=1e-12)
    ds = res.to_dataset()
    np.testing.assert_allclose(ds["rotor_angle"].values, omega * (t - t[0] + run_in), rtol=1e-12)


def test_followed_run_up_angle_advances_as_the_records_own():
    t = np.arange(int(0.05 * FS)) / FS
    rpm0, rpm1 = 6000.0, 9000.0
    w0, a = rpm0 * 2 * math.pi / 60, (rpm1 - rpm0) * 2 * math.pi / 60 / 0.05
    phi = w0 * t + 0.5 * a * t**2  # a linear run-up
    res = simulate_matched(_record(t, phi), load_params(), blocks=False, run_in=0.0313, follow_speed=True)
    inside = slice(int(0.01 * FS), int(0.04 * FS))  # away from the first and last revolution (held speeds)
    got = res.rotor_angle[inside] - res.rotor_angle[inside][0]
    np.testing.assert_allclose(got, phi[inside] - phi[inside][0], rtol=2e-3)
