"""The ensemble behind u_input (amb_validate/vv/ensemble.py, vv/core.py).

References: the definition of a Latin hypercube (each input's N draws fall one in each of its N equal
strata), the seeded generator (same seed, same draws), and a model linear in independent inputs,
y = Σ a_i x_i, whose standard deviation √Σ a_i² σ_i² and first-order indices a_i² σ_i² / Σ_j a_j² σ_j² are
closed forms.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from amb_validate.errors import InputError
from amb_validate.model.uncertainty import UncertainInput
from amb_validate.vv.ensemble import (
    check_members,
    first_order_indices,
    latin_hypercube,
    member_values,
    run_members,
    standardised,
)


def test_every_stratum_holds_one_draw_and_the_seed_fixes_them():
    u = latin_hypercube(5, 32, seed=3)
    assert u.shape == (32, 5)
    for j in range(5):
        assert sorted(np.floor(u[:, j] * 32).astype(int)) == list(range(32))
    np.testing.assert_array_equal(u, latin_hypercube(5, 32, seed=3))
    assert not np.array_equal(u, latin_hypercube(5, 32, seed=4))


def test_a_linear_model_gets_its_closed_form_spread_and_indices():
    inputs = [UncertainInput("table1.kp", "normal", 0.1), UncertainInput("table1.ki", "uniform", 0.3),
              UncertainInput("table1.kd", "normal", 0.05)]
    a = np.array([3.0, -2.0, 1.0])
    sigma = np.array([0.1, 0.3 / math.sqrt(3), 0.05])
    u = latin_hypercube(3, 256, seed=1)
    values = member_values(inputs, {"table1.kp": 1.0, "table1.ki": 2.0, "table1.kd": 3.0}, u)
    x = np.array([[v["table1.kp"], v["table1.ki"], v["table1.kd"]] for v in values])
    y = x @ a
    expected = np.sqrt(np.sum(a ** 2 * sigma ** 2))
    assert np.std(y, ddof=1) == pytest.approx(expected, rel=0.03)
    fit = first_order_indices(standardised(inputs, u), y)
    share = a ** 2 * sigma ** 2 / np.sum(a ** 2 * sigma ** 2)
    np.testing.assert_allclose(fit["indices"], share, atol=0.01)
    assert fit["r2"] == pytest.approx(1.0)
    assert int(np.argmax(fit["indices"])) == 1  # the uniform one dominates: a² σ² = 4 × 0.03


def test_indices_need_spread_and_enough_members():
    z = standardised([UncertainInput("table1.kp", "normal", 0.1)], latin_hypercube(1, 8, seed=0))
    assert first_order_indices(z, np.ones(8))["indices"] is None  # y does not vary
    z = standardised([UncertainInput("table1.kp", "normal", 0.1)] * 8, latin_hypercube(8, 8, seed=0))
    assert first_order_indices(z, np.arange(8.0))["indices"] is None  # 8 members cannot fit 8 slopes


@pytest.mark.parametrize("n", [0, 3, 2.5, "x", math.nan, 1e9])
def test_the_ensemble_size_is_checked(n):
    with pytest.raises(InputError, match="--members"):
        check_members(n)


class _Linear:
    """A member that reads kp off its parameters (no simulation), or fails for kp above a limit."""

    def __init__(self, limit=math.inf):
        self.limit = limit

    def evaluate(self, params):
        if params.amb.kp > self.limit:
            raise RuntimeError("refused")
        return {("q", "c"): 2.0 * params.amb.kp}


def test_members_run_in_order_and_a_failure_is_recorded_not_raised():
    from amb_validate.model.params import load_params

    p = load_params()
    changes = [{"amb__kp": 2.0 + 0.1 * i} for i in range(5)]
    out = run_members(_Linear(limit=2.25), p, changes)
    assert [r.get("values", {}).get(("q", "c")) for r in out[:3]] == [pytest.approx(4.0), pytest.approx(4.2),
                                                                       pytest.approx(4.4)]
    assert "refused" in out[3]["error"] and "error" in out[4]
