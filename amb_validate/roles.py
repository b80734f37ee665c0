"""The roles a record plays in a comparison: names shared by :mod:`amb_validate.compare` and
:mod:`amb_validate.report` (a lower home for both, so that neither imports the other for them)."""

from __future__ import annotations

#: measured side, simulated side and their baselines without assault blocks, in display order
ROLES = ("measured", "simulated", "baseline_measured", "baseline_simulated")

__all__ = ["ROLES"]
