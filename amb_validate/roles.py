"""The roles a record plays in a comparison: names shared by :mod:`amb_validate.compare` and
:mod:`amb_validate.report` (a lower home for both, so that neither imports the other for them)."""

from __future__ import annotations

import re

#: measured side, simulated side and their baselines without assault blocks, in display order
ROLES = ("measured", "simulated", "baseline_measured", "baseline_simulated")

#: a probe named by its plane and axis: ``left.x`` (the package's), ``left_x`` (the README's and the
#: rig files' channel names), ``Left X``, ``left-x``, ``L/X``; case-insensitive
_CHANNEL = re.compile(r"^\s*(?P<plane>left|right|l|r)\s*[._\-/ ]?\s*(?P<axis>x|y)\s*$", re.IGNORECASE)
_PLANES = {"l": "left", "r": "right", "left": "left", "right": "right"}


def channel_key(name) -> str:
    """The ``plane.axis`` key of a probe named in any of the spellings users type (``left_x``,
    ``left.x``, ``Left X``, ``L-X``); a name that is none of them comes back unchanged (the caller
    names it in its error)."""
    m = _CHANNEL.match(str(name))
    if m is None:
        return str(name)
    return f"{_PLANES[m['plane'].lower()]}.{m['axis'].lower()}"


__all__ = ["ROLES", "channel_key"]
