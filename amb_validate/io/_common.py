"""Helpers shared by the readers: netCDF-safe attributes, unit names, time bases, dimension names."""

from __future__ import annotations

import datetime as _dt
import math
import numbers
from collections.abc import Mapping, Sequence

import numpy as np

#: Long unit names that NI software writes, mapped to the short symbol we store in ``units``.
_UNIT_ALIASES = {
    "volt": "V",
    "volts": "V",
    "v": "V",
    "millivolts": "mV",
    "mv": "mV",
    "amps": "A",
    "ampere": "A",
    "amperes": "A",
    "a": "A",
    "newton": "N",
    "newtons": "N",
    "n": "N",
    "meter": "m",
    "meters": "m",
    "metre": "m",
    "metres": "m",
    "m": "m",
    "micrometers": "um",
    "micrometres": "um",
    "µm": "um",
    "μm": "um",
    "um": "um",
    "millimeters": "mm",
    "mm": "mm",
    "seconds": "s",
    "s": "s",
    "degrees celsius": "degC",
    "deg c": "degC",
    "°c": "degC",
    "degc": "degC",
    "hz": "Hz",
    "hertz": "Hz",
    "g": "g",
    "m/s^2": "m/s^2",
    "pascal": "Pa",
    "pa": "Pa",
}


def normalise_unit(label) -> str:
    """Return the short unit symbol for a unit label from a file (``"Volts"`` → ``"V"``).

    Unknown labels are returned stripped but otherwise unchanged, so no information is lost; an empty
    or missing label gives ``""`` (unknown unit).
    """
    if label is None:
        return ""
    text = str(label).strip()
    return _UNIT_ALIASES.get(text.lower(), text)


def iso_utc(value) -> str:
    """ISO-8601 string with a ``Z`` suffix for a UTC ``numpy.datetime64`` or ``datetime``."""
    if isinstance(value, np.datetime64):
        return np.datetime_as_string(value.astype("datetime64[us]"), unit="us", timezone="UTC")
    if isinstance(value, _dt.datetime):
        if value.tzinfo is not None:
            value = value.astimezone(_dt.timezone.utc).replace(tzinfo=None)
        return value.isoformat(timespec="microseconds") + "Z"
    return str(value)


def netcdf_safe(value):
    """Turn a property value into something a netCDF attribute can hold.

    str, int, float and 1-d lists of numbers pass; bools become 0/1 (netCDF has no boolean);
    datetimes become ISO-8601 strings; anything else becomes ``str(value)``.
    """
    if isinstance(value, (bool, np.bool_)):
        return int(value)
    if isinstance(value, str):
        return value
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        return float(value)
    if isinstance(value, (np.datetime64, _dt.datetime)):
        return iso_utc(value)
    if isinstance(value, bytes):
        return value.decode("utf-8", errors="replace")
    if isinstance(value, np.ndarray) and value.ndim == 1 and value.dtype.kind in "iuf":
        return [netcdf_safe(v) for v in value.tolist()]
    if isinstance(value, Sequence) and value and all(
        isinstance(v, numbers.Real) and not isinstance(v, bool) for v in value
    ):
        return [netcdf_safe(v) for v in value]
    return str(value)


def safe_attr_name(name: str) -> str:
    """An attribute name netCDF accepts: no ``/`` and no leading underscore (reserved)."""
    name = str(name).replace("/", "_")
    return name.lstrip("_") or "property"


def safe_attrs(properties: Mapping, prefix: str = "") -> dict:
    """Properties as netCDF-safe attributes, names optionally prefixed."""
    return {safe_attr_name(prefix + str(k)): netcdf_safe(v) for k, v in properties.items()}


def make_unique(names: Sequence[str]) -> list[str]:
    """Make names unique by appending ``_1``, ``_2``, ... to repeats (first occurrence unchanged)."""
    seen: set[str] = set()
    out = []
    for name in names:
        candidate, k = name, 1
        while candidate in seen:
            candidate = f"{name}_{k}"
            k += 1
        seen.add(candidate)
        out.append(candidate)
    return out


def time_axis(n: int, increment: float, offset: float = 0.0) -> np.ndarray:
    """Sample times ``offset + i * increment`` [s] for ``i = 0 .. n-1`` (float64)."""
    t = np.arange(n, dtype=np.float64)
    t *= increment  # in place: no second n-sized temporary for long records
    if offset:
        t += offset
    return t


def sample_rate_of(increment: float) -> float:
    """Sample rate [Hz] from a sample interval [s] (``nan`` when the interval is unusable)."""
    if increment is None or not math.isfinite(increment) or increment <= 0:
        return float("nan")
    return 1.0 / increment


class TimeBases:
    """Hand out dimension names per time base: the first one is ``time``, then ``time_1``, ``time_2``...

    A time base is identified by a hashable key (interval, start offset, length); channels with the
    same key share a dimension.
    """

    def __init__(self):
        self._dims: dict = {}
        self.coords: dict[str, np.ndarray] = {}

    def dim_for(self, key, make_coordinate) -> str:
        """Dimension name for ``key``; ``make_coordinate()`` builds the coordinate the first time."""
        if key not in self._dims:
            name = "time" if not self._dims else f"time_{len(self._dims)}"
            self._dims[key] = name
            self.coords[name] = make_coordinate()
        return self._dims[key]


def describe_exception(exc: BaseException, limit: int = 160) -> str:
    """``"ValueError: message"`` on one printable line, cut to ``limit`` characters.

    Library messages from a corrupt file can quote raw bytes (newlines, control characters); the
    project's errors are one readable line.
    """
    return one_line(f"{type(exc).__name__}: {exc}", limit)


def one_line(text: str, limit: int = 160) -> str:
    """``text`` with non-printable characters replaced by ``?``, cut to ``limit`` characters."""
    text = "".join(ch if ch.isprintable() else "?" for ch in str(text))
    return text if len(text) <= limit else text[: limit - 3] + "..."


def time_coordinates(axes: Mapping[str, np.ndarray]):
    """xarray coordinates (with their pandas indexes) for time axes [s], without copying them.

    xarray's default index creation copies every dimension coordinate (pandas copy-on-write);
    for a 6e6-sample record that is 48 MB and a tenth of a second, so the index is built here
    on the array itself.
    """
    import pandas as pd
    import xarray as xr
    from xarray.indexes import PandasIndex

    variables, indexes = {}, {}
    for name, values in axes.items():
        index = PandasIndex(pd.Index(values, copy=False), name)
        variable = xr.Variable((name,), values, attrs={"units": "s", "long_name": "time from the start of the record"})
        variables.update(index.create_variables({name: variable}))
        indexes[name] = index
    return xr.Coordinates(variables, indexes=indexes)


def warn(message: str, category) -> None:
    """Issue a warning attributed to the caller's code (the first frame outside ``amb_validate.io``)."""
    import os
    import sys
    import warnings

    package = os.path.dirname(os.path.abspath(__file__))
    level, frame = 1, sys._getframe(1)
    while frame is not None and os.path.dirname(os.path.abspath(frame.f_code.co_filename)) == package:
        frame, level = frame.f_back, level + 1
    warnings.warn(message, category, stacklevel=level + 1)
