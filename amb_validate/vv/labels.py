"""The vocabulary of a validation budget: verdicts, statuses, the default coverage factor and how units are
shown.  A module of its own, below :mod:`amb_validate.vv.budget` (which re-exports it), so that the
budget's views (``report/validation.py``) name them without importing the budget (no import circle).
"""

from __future__ import annotations

import math

#: the default coverage factor k (V&V 20: k = 2 for about 95 % with a normal u_val)
DEFAULT_K = 2.0
VERDICTS = ("consistent", "model error", "not comparable")
#: what an entry's ``status`` says: validated, or calibrated on the same record (identified unbalance)
VALIDATED = "validated"
CALIBRATED = "calibrated, not validated"

#: how the table and figure show a unit: (factor from SI, label)
DISPLAY = {"m": (1e6, "µm"), "rad": (180.0 / math.pi, "deg"), "rad/s": (30.0 / math.pi, "r/min"), "Hz": (1.0, "Hz"),
           "1": (1.0, "")}
