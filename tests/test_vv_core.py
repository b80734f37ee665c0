"""Assembling a budget (amb_validate/vv/core.py) from its terms, against known answers.

References: the sample standard deviation (ddof = 1) of known numbers, the observed change |S' − S| of a
variant as V&V 20's u_num estimate, and the rules of the budget (an unknown u_num makes the verdict "not
comparable"; the unbalance's quantities are "calibrated, not validated" when it was fitted to the record).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from amb_validate.model.uncertainty import UncertainInput
from amb_validate.vv.core import assemble, numerical_terms, variant


def ens(values, inputs=("table1.kp",)):
    z = np.linspace(-1.0, 1.0, len(next(iter(values.values()))))[:, None]
    return {"values": {k: np.asarray(v, float) for k, v in values.items()}, "z": z,
            "inputs": [UncertainInput(n, "normal", 0.1) for n in inputs], "failures": []}


KEY = ("amplitude_1x", "left.x")


def test_u_input_u_num_and_u_d_combine_per_entry():
    S, D = {KEY: 10.0}, {KEY: 4.0}
    num = numerical_terms(S, {"tolerance": {KEY: 10.3}, "run_in": {KEY: 9.6}})
    assert num["tolerance"][KEY] == pytest.approx(0.3) and num["run_in"][KEY] == pytest.approx(0.4)
    e = assemble("compare", S, D, num_terms=num, ens=ens({KEY: [1.0, 2.0, 3.0, 4.0]}),
                 d_terms={"noise": {KEY: 1.2}, "probe": {KEY: 0.5}}, k=2.0)[0]
    assert e.u_num == pytest.approx(0.5)  # √(0.3² + 0.4²)
    assert e.u_input == pytest.approx(np.std([1, 2, 3, 4], ddof=1))  # 1.2910
    assert e.u_D == pytest.approx(1.3)  # √(1.2² + 0.5²)
    assert e.u_val == pytest.approx(math.sqrt(0.25 + 5 / 3 + 1.69))
    assert e.E == 6.0 and e.verdict == "model error"
    assert e.dominant_input == "table1.kp" and e.indices["table1.kp"] == pytest.approx(1.0)


def test_nothing_uncertain_gives_a_zero_u_input_not_an_unknown_one():
    nothing = {"values": {}, "z": np.zeros((0, 0)), "inputs": [], "failures": []}
    num = numerical_terms({KEY: 1.0}, {"tolerance": {KEY: 1.0}})
    e = assemble("compare", {KEY: 1.0}, {KEY: 1.0}, num_terms=num, ens=nothing, d_terms={"noise": {KEY: 0.1}})[0]
    assert e.u_input == 0.0 and e.u_val == pytest.approx(0.1) and e.verdict == "consistent"


def test_a_failed_variant_makes_u_num_unknown_and_the_entry_not_comparable():
    notes = []

    def boom():
        raise RuntimeError("too many steps")

    failed = variant(boom, notes, "tight run")
    assert failed == {} and "tight run failed" in notes[0]
    num = numerical_terms({KEY: 1.0}, {"tolerance": failed, "run_in": {KEY: 1.1}})
    e = assemble("compare", {KEY: 1.0}, {KEY: 1.0}, num_terms=num, ens=ens({KEY: [1.0, 1.1, 1.2]}),
                 d_terms={"noise": {KEY: 0.1}})[0]
    assert e.u_num is None and e.verdict == "not comparable"


def test_quantities_of_an_unbalance_fitted_to_the_record_are_calibrated():
    keys = {KEY: 1.0, ("mean_position", "left.x"): 0.0}
    entries = assemble("compare", keys, keys, num_terms=numerical_terms(keys, {"t": keys}),
                       ens=ens({k: [0.0, 0.1, 0.2] for k in keys}), d_terms={}, calibrated={"amplitude_1x"})
    status = {e.quantity: e.status for e in entries}
    assert status == {"mean_position": "validated", "amplitude_1x": "calibrated, not validated"}
    assert [e.quantity for e in entries] == ["mean_position", "amplitude_1x"]  # the registry's order


def test_the_dominant_input_is_the_one_with_the_largest_first_order_index():
    """Two inputs, the quantity linear in them, y = 3 z_kp + 0.5 z_ki on an orthogonal design (the standardised
    draws of a 2x2 factorial, repeated): the regression is exact (R² = 1), the indices are β_i²/Σβ² =
    9/9.25 and 0.25/9.25 (Saltelli 2008, sec. 1.2.5, for a linear model), and kp dominates."""
    z = np.array([[-1.0, -1.0], [-1.0, 1.0], [1.0, -1.0], [1.0, 1.0]] * 2)
    y = 3.0 * z[:, 0] + 0.5 * z[:, 1]
    ens2 = {"values": {KEY: y}, "z": z, "failures": [],
            "inputs": [UncertainInput("table1.kp", "normal", 0.1), UncertainInput("table1.ki", "normal", 0.1)]}
    e = assemble("compare", {KEY: 1.0}, {KEY: 1.0}, num_terms={}, ens=ens2, d_terms={})[0]
    assert e.dominant_input == "table1.kp"
    assert e.indices["table1.kp"] == pytest.approx(9.0 / 9.25) and e.indices["table1.ki"] == pytest.approx(0.25 / 9.25)
    assert e.indices["_r2"] == pytest.approx(1.0)
