"""The V&V 20 combination (amb_validate/vv/budget.py) against known answers.

References: arithmetic with exact answers (the Pythagorean quadruple 3² + 4² + 12² = 13², so u_val is
13 exactly and k·u_val = 26 a sharp boundary), ASME V&V 20's definitions (E = S − D; consistent when
|E| ≤ k u_val; the excess |E| − k u_val of a model error), and the phase convention of docs/phase.md
(a difference of phases lies in (−π, π]).
"""

from __future__ import annotations

import json
import math

import pytest

from amb_validate.vv.budget import (
    ValidationBudget,
    ValidationEntry,
    comparison_error,
    validation_uncertainty,
    verdict,
)


def test_u_val_is_the_root_sum_of_squares_of_the_three_terms():
    assert validation_uncertainty(3.0, 4.0, 12.0) == 13.0
    assert validation_uncertainty(0.0, 0.0, 0.0) == 0.0
    assert validation_uncertainty(12.0, 3.0, 4.0) == 13.0  # symmetric in the terms
    assert validation_uncertainty(None, 4.0, 12.0) is None  # a term unknown: no u_val
    assert validation_uncertainty(3.0, math.nan, 12.0) is None


def test_e_is_simulated_minus_measured():
    assert comparison_error(5.0, 7.0) == -2.0
    assert comparison_error(7.0, 5.0) == 2.0
    assert comparison_error(None, 5.0) is None and comparison_error(5.0, math.nan) is None


def test_an_absolute_phase_error_is_wrapped_to_minus_pi_pi():
    assert comparison_error(0.1, 2 * math.pi - 0.1, angle=True) == pytest.approx(0.2)
    assert comparison_error(math.pi, 0.0, angle=True) == pytest.approx(math.pi)  # +π, not −π
    assert comparison_error(0.0, math.pi, angle=True) == pytest.approx(math.pi)
    assert comparison_error(3.0, -3.0, angle=True) == pytest.approx(6.0 - 2 * math.pi)


@pytest.mark.parametrize("e, word, excess", [
    (26.0, "consistent", None),          # |E| = k u_val: consistent (≤)
    (-26.0, "consistent", None),
    (0.0, "consistent", None),
    (26.5, "model error", 0.5),
    (-39.0, "model error", 13.0),
])
def test_the_verdict_and_its_excess_at_k_2(e, word, excess):
    got, ex = verdict(e, 13.0, 2.0)
    assert got == word
    assert (ex is None) if excess is None else ex == pytest.approx(excess)


def test_k_scales_the_bound():
    assert verdict(30.0, 13.0, 2.0)[0] == "model error"
    assert verdict(30.0, 13.0, 3.0)[0] == "consistent"
    assert verdict(40.0, 13.0, 3.0) == ("model error", pytest.approx(1.0))


def test_a_side_that_lacks_the_quantity_is_not_comparable():
    assert verdict(None, 13.0) == ("not comparable", None)
    entry = ValidationEntry.build("critical_speed_peak", "left.x", "rad/s", math.nan, 1500.0, u_num=1.0, u_input=2.0,
                                  u_d=3.0)
    assert entry.verdict == "not comparable" and entry.E is None and "simulation lacks" in entry.note
    entry = ValidationEntry.build("critical_speed_peak", "left.x", "rad/s", 1500.0, None, u_num=1.0, u_input=2.0, u_d=3.0)
    assert "recording lacks" in entry.note


def test_an_entry_combines_its_terms():
    e = ValidationEntry.build("mean_position", "left.x", "m", 10e-6, 36e-6, u_num=3e-6, u_input=4e-6, u_d=12e-6)
    assert e.E == pytest.approx(-26e-6) and e.u_val == pytest.approx(13e-6)
    assert e.verdict == "consistent" and e.normalised == pytest.approx(-2.0)
    e = ValidationEntry.build("mean_position", "left.x", "m", 10e-6, 40e-6, u_num=3e-6, u_input=4e-6, u_d=12e-6)
    assert e.verdict == "model error" and e.excess == pytest.approx(4e-6)


def test_the_budget_round_trips_through_json_and_counts():
    entries = [ValidationEntry.build("mean_position", "left.x", "m", 1e-6, 1e-6, u_num=0.0, u_input=1e-7, u_d=1e-7),
               ValidationEntry.build("ellipse_ratio", "left", "1", 0.5, 0.9, u_num=0.0, u_input=0.01, u_d=0.01),
               ValidationEntry.build("ptp", "left.x", "m", None, 1e-5, u_num=0.0, u_input=0.0, u_d=0.0)]
    b = ValidationBudget(entries, inputs=[{"name": "table1.kp"}], settings={"k": 2.0, "members": 4}, notes=["n"])
    assert b.counts() == {"consistent": 1, "model error": 1, "not comparable": 1}
    doc = json.loads(b.to_json())
    assert [d["verdict"] for d in doc["entries"]] == ["consistent", "model error", "not comparable"]
    for key in ("quantity", "channel", "E", "u_num", "u_input", "u_D", "u_val", "k", "verdict"):
        assert key in doc["entries"][0]
    back = ValidationBudget.from_dict(doc)
    assert [e.to_dict() for e in back.entries] == doc["entries"]
    text = b.table()
    assert "model error" in text and "1 consistent, 1 model error, 1 not comparable" in text
    assert b.to_dataset().sizes["entry"] == 3
