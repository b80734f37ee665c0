"""amb_validate._json: every output's strict JSON.

Reference: the JSON standard (RFC 8259) has no NaN, no infinities and no complex numbers; Python's own
``json.loads`` with a hook that refuses the bare words is the parser a strict reader would be."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from amb_validate._json import json_safe, strict_json


def _strict_loads(text):
    def refuse(word):
        raise ValueError(f"non-standard JSON word {word}")

    return json.loads(text, parse_constant=refuse)


def test_numpy_values_non_finite_numbers_and_phasors_become_standard_json():
    doc = {"a": np.float64(1.5), "b": np.int64(3), "c": np.bool_(True), "d": math.nan, "e": np.array([1.0, np.inf]),
           "f": (1, 2), "z": 3e-6 - 4e-6j, "zs": np.array([1 + 2j]), 7: "key"}
    back = _strict_loads(strict_json(doc))
    assert back == {"a": 1.5, "b": 3, "c": True, "d": None, "e": [1.0, None], "f": [1, 2],
                    "z": {"real": 3e-6, "imag": -4e-6}, "zs": [{"real": 1.0, "imag": 2.0}], "7": "key"}
    assert json_safe(complex(math.nan, 1.0)) == {"real": None, "imag": 1.0}


def test_anything_else_is_refused_not_written_half_standard():
    with pytest.raises(TypeError):
        strict_json({"x": object()})
