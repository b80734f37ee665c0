"""The shaft speed a recording states in its properties (the keyphasor channel itself is read by :mod:`amb_validate.speed`, called from :func:`amb_validate.calibration.probes.to_displacement`).
"""

from __future__ import annotations

import math
import warnings

import xarray as xr

from amb_validate.errors import DataQualityWarning


_SPEED_KEYS = ("speed_rpm", "rpm")


def speed_from_metadata(raw: xr.Dataset) -> float | None:
    """Shaft speed [r/min] from a ``speed_rpm`` or ``rpm`` property of the file (file or group level).

    Returns None if there is none; warns (DataQualityWarning) and returns None if it is not a positive
    number.
    """
    source = str(raw.attrs.get("source_file", "<dataset>"))
    for key in sorted(raw.attrs, key=lambda k: (k.count("."), k)):
        last = key.rsplit(".", 1)[-1].strip().lower()
        if last in _SPEED_KEYS:
            value = raw.attrs[key]
            try:
                rpm = float(value)
            except (TypeError, ValueError):
                rpm = math.nan
            if math.isfinite(rpm) and rpm > 0:
                return rpm
            warnings.warn(f"{source}: property {key!r} = {value!r} is not a positive speed [r/min]; ignored",
                          DataQualityWarning, stacklevel=2)
    return None
