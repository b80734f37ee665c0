"""ISO 14839 zones A–D and the API 617/684 separation margin, from the package data file ``iso14839.toml``.

The limits live in that file together with their source and what could not be confirmed (the
standards are not available offline; the values are the commonly cited ones).  Zone rule, both parts:
a value below the A/B boundary is zone A, a value on or above a boundary belongs to the higher zone.
"""

from __future__ import annotations

import importlib.resources
import math
import tomllib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from amb_validate.errors import InputError, ParameterError

#: the zone data file (package data: a wheel carries it)
ZONES_FILE = Path(str(importlib.resources.files("amb_validate.stability").joinpath("iso14839.toml")))
ZONES = ("A", "B", "C", "D")


@dataclass(frozen=True)
class ZoneLimits:
    """Boundaries A/B, B/C, C/D of one standard, and where they come from."""

    name: str
    title: str
    boundaries: tuple[float, float, float]
    unit: str
    status: str
    source: str

    def zone(self, value: float) -> str:
        """Zone of ``value`` (NaN → "?"): A below A/B, on or above a boundary the higher zone."""
        value = float(value)
        if math.isnan(value):
            return "?"
        return ZONES[int(np.searchsorted(np.asarray(self.boundaries), value, side="right"))]

    def to_dict(self) -> dict:
        return {"standard": self.name, "title": self.title, "boundaries": list(self.boundaries),
                "unit": self.unit, "status": self.status, "source": self.source}


@lru_cache(maxsize=None)
def _document(path: str) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"{path}: cannot read the ISO 14839 zone file: {exc}") from None


def _limits(key: str, name: str) -> ZoneLimits:
    doc = _document(str(ZONES_FILE)).get(key)
    if doc is None:
        raise InputError(f"{ZONES_FILE}: no [{key}] table")
    bounds = tuple(float(doc[k]) for k in ("A_B", "B_C", "C_D"))
    if not (0 < bounds[0] < bounds[1] < bounds[2]):
        raise InputError(f"{ZONES_FILE}: [{key}] boundaries must increase, got {bounds}")
    return ZoneLimits(name=name, title=doc["title"], boundaries=bounds, unit=doc["unit"], status=doc["status"],
                      source=doc["source"])


def sensitivity_limits() -> ZoneLimits:
    """ISO 14839-3: peak sensitivity |S| of a loop (ratio; 3 / 4 / 5 as commonly cited)."""
    return _limits("iso14839_3", "ISO 14839-3")


def clearance_limits() -> ZoneLimits:
    """ISO 14839-2: displacement as a fraction of C_min (0.3 / 0.4 / 0.5 as commonly cited)."""
    return _limits("iso14839_2", "ISO 14839-2")


def sensitivity_zone(peak: float) -> str:
    """ISO 14839-3 zone of a peak sensitivity |S|_max [-] (a ratio, not dB)."""
    return sensitivity_limits().zone(peak)


def clearance_zone(displacement: float, c_min: float) -> str:
    """ISO 14839-2 zone of a displacement [m] against the minimum clearance C_min [m].

    Raises
    ------
    ParameterError  no usable clearance (ISO 14839-2 needs one)
    """
    if c_min is None or not (math.isfinite(float(c_min)) and float(c_min) > 0):
        raise ParameterError(f"ISO 14839-2 needs the touchdown clearance C_min > 0 [m]; got {c_min!r} "
                             "(rig file [touchdown] clearance, or the model's rotor.backup_clearance)")
    return clearance_limits().zone(float(displacement) / float(c_min))


#: readings of "the displacement" ISO 14839-2 compares with C_min (docs/stability.md)
CLEARANCE_READINGS = ("centre", "mean")


def clearance_evaluation(ds, c_min: float, *, source: str = "") -> dict:
    """ISO 14839-2 per sensor plane of a record in the common data model (``displacement(time, plane, axis)``).

    Two readings of the displacement are given, the zone of the first is the headline:

    - ``centre``: D_max = max_t |r(t)|, the largest distance of the shaft from the bearing centre (the
      probes' zero; static offset included): how close the shaft comes to the touchdown bearing;
    - ``mean``: S_max = max_t |r(t) − <r>|, the largest distance from the mean position (ISO 7919-1's
      S_max, the vibration alone).

    Parameters
    ----------
    c_min : float  the minimum (touchdown-bearing) clearance C_min [m]
    source : str  where C_min came from (rig file, model parameters), reported

    Returns
    -------
    dict with ``c_min_m``, ``c_min_source``, ``limits`` and per plane {``d_max_m``, ``d_max_fraction``,
    ``zone``, ``s_max_m``, ``s_max_fraction``, ``zone_about_mean``}

    Raises
    ------
    ParameterError  no usable C_min
    """
    if c_min is None or not (math.isfinite(float(c_min)) and float(c_min) > 0):
        clearance_zone(0.0, c_min)  # the one message for a missing clearance
    c_min = float(c_min)
    limits = clearance_limits()
    disp = ds["displacement"].transpose("time", "plane", "axis")
    planes = [str(p) for p in disp["plane"].values]
    axes = [str(a) for a in disp["axis"].values]
    ix, iy = axes.index("x"), axes.index("y")
    values = np.asarray(disp.values, dtype=float)
    out = {"c_min_m": c_min, "c_min_source": source, "limits": limits.to_dict(), "planes": {}}
    for i, plane in enumerate(planes):
        x, y = values[:, i, ix], values[:, i, iy]
        d_max = float(np.nanmax(np.hypot(x, y)))
        s_max = float(np.nanmax(np.hypot(x - np.nanmean(x), y - np.nanmean(y))))
        out["planes"][plane] = {"d_max_m": d_max, "d_max_fraction": d_max / c_min, "zone": limits.zone(d_max / c_min),
                                "s_max_m": s_max, "s_max_fraction": s_max / c_min,
                                "zone_about_mean": limits.zone(s_max / c_min)}
    return out


def to_db(ratio) -> np.ndarray:
    """20·log10 of a magnitude [dB]."""
    return 20.0 * np.log10(np.asarray(ratio, dtype=float))


def required_separation_margin(amplification_factor: float, *, above: bool) -> float:
    """API 617/684 separation margin [% of the running speed] required for a critical speed with the given
    amplification factor, below (``above=False``) or above the running speed; 0 when AF < 2.5."""
    doc = _document(str(ZONES_FILE))["api_separation_margin"]
    af = float(amplification_factor)
    if not af >= float(doc["af_threshold"]):
        return 0.0
    base = 17.0 * (1.0 - 1.0 / (af - 1.5))
    if above:
        return min(float(doc["above_cap_percent"]), 10.0 + base)
    return min(float(doc["below_cap_percent"]), base)


def separation_margin(running_rpm: float, critical_rpm: float, amplification_factor: float) -> dict:
    """Actual and required API separation margin of ``running_rpm`` from ``critical_rpm`` [r/min].

    Returns
    -------
    dict with ``critical_rpm``, ``margin_percent`` (|N_c − N|/N·100), ``required_percent``, ``ok``,
    ``position`` ("below" or "above" the running speed), ``amplification_factor``
    """
    if not (running_rpm > 0):
        raise ParameterError(f"separation margin: running speed must be > 0 r/min, got {running_rpm!r}")
    above = critical_rpm > running_rpm
    actual = abs(critical_rpm - running_rpm) / running_rpm * 100.0
    need = required_separation_margin(amplification_factor, above=above)
    return {"critical_rpm": float(critical_rpm), "position": "above" if above else "below",
            "amplification_factor": float(amplification_factor), "margin_percent": float(actual),
            "required_percent": float(need), "ok": bool(actual >= need)}


__all__ = ["CLEARANCE_READINGS", "clearance_evaluation", "ZONES_FILE", "ZONES", "ZoneLimits", "sensitivity_limits", "clearance_limits", "sensitivity_zone",
           "clearance_zone", "to_db", "required_separation_margin", "separation_margin"]
