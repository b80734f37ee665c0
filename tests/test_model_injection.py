"""Injection signals (amb_validate/model/injection.py): the loops they go into."""

from __future__ import annotations

import pytest

from amb_validate.errors import ParameterError
from amb_validate.model.injection import _axes


def test_the_loops_may_be_named_in_either_spelling():
    """Reference: the README's ``--inject-axis left_x`` and the package's ``left.x`` name one loop (AXIS_KEYS
    order left x, left y, right x, right y)."""
    assert _axes(["left_x", "right.y", "Left Y"]) == (0, 3, 1)
    assert _axes("all") == (0, 1, 2, 3)
    with pytest.raises(ParameterError, match="front_x"):
        _axes(["front_x"])
    with pytest.raises(ParameterError, match="repeat"):
        _axes(["left_x", "left.x"])
