"""Names shared by compare and report (amb_validate/roles.py)."""

from __future__ import annotations

import pytest

from amb_validate.roles import channel_key


@pytest.mark.parametrize("name, key", [("left.x", "left.x"), ("left_x", "left.x"), ("Left X", "left.x"),
                                       ("L-X", "left.x"), ("right/y", "right.y"), (" RIGHT_Y ", "right.y"),
                                       ("r.y", "right.y")])
def test_every_spelling_of_a_probe_reads_as_plane_dot_axis(name, key):
    """Reference: the channel-name convention of docs/rigs.md (plane left|right|l|r, axis x|y, separated by
    nothing, a space, _, -, . or /, case-insensitive)."""
    assert channel_key(name) == key


@pytest.mark.parametrize("name", ["front_x", "left_z", "leftx_2", "x"])
def test_other_names_are_left_for_the_caller_to_refuse(name):
    assert channel_key(name) == name
