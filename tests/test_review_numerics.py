"""Regression tests from the independent numerics review (each names the defect it guards against)."""

from __future__ import annotations

import numpy as np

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
