"""Tolerances and the verdict: which keys exist, how a user's limits are checked against the differences.
"""

from __future__ import annotations

import math

from amb_validate.compare.alignment import _name
from amb_validate.compare.result import Comparison
from amb_validate.errors import InputError


# metric name -> how its tolerance is checked: (difference variable, scale to the tolerance's unit,
# description).  A list of variables means the check takes the worst of them.
TOLERANCE_KEYS = {
    "ptp_rel": (["ptp_rel"], 1.0, "relative S(p-p) error over the window, |sim/meas - 1| [-]"),
    "ptp_rev_rel": (["ptp_rev_mean_rel"], 1.0, "relative error of the mean per-revolution p-p [-]"),
    "smax_rel": (["smax_rel"], 1.0, "relative ISO S_max error per plane [-]"),
    "amp_1x_rel": (["amplitude_1x_rel"], 1.0, "relative 1X amplitude error [-]"),
    "phase_deg": (["phase_1x_error_rad"], 180.0 / math.pi, "1X phase error, wrapped to +-180 [deg]"),
    "semi_axes_rel": (["semi_major_rel", "semi_minor_rel"], 1.0, "relative error of the 1X ellipse semi-axes [-]"),
    "tilt_deg": (["tilt_error_rad"], 180.0 / math.pi, "1X ellipse tilt error, wrapped to +-90 [deg]"),
    "mean_offset_m": (["mean_position_difference_m"], 1.0, "difference of the mean (static) positions [m]"),
    "lsd_db": (["lsd_db"], 1.0, "log-spectral distance of the PSDs over the band [dB]"),
    "reduction_abs": (["reduction_ptp_difference"], 1.0,
                      "difference of the p-p reductions, |r_sim - r_meas| (needs both baselines) [-]"),
}


def _check_tolerances(tolerances, records) -> dict | None:
    if not tolerances:
        return None
    out = {}
    for key, value in dict(tolerances).items():
        if key not in TOLERANCE_KEYS:
            raise InputError(f"unknown tolerance {key!r}; known: {', '.join(TOLERANCE_KEYS)}")
        try:
            limit = float(value)
        except (TypeError, ValueError):
            raise InputError(f"tolerance {key} = {value!r} is not a number") from None
        if not (math.isfinite(limit) and limit >= 0):
            raise InputError(f"tolerance {key} = {value!r} must be a finite number >= 0")
        out[key] = limit
    if "reduction_abs" in out and not {"baseline_measured", "baseline_simulated"} <= set(records):
        raise InputError("tolerance reduction_abs needs both baselines (a measured and a simulated "
                         "record without blocks)")
    if "phase_deg" in out:
        for role in ("measured", "simulated"):
            if role in records and "rotor_angle" not in records[role].variables:
                raise InputError(f"{_name(records[role], role)}: tolerance phase_deg needs a 1X phase "
                                 f"reference, but the {role} record has no rotor_angle (keyphasor)")
    return out


def _values_at(nested, chans):
    """(channel, value) for the selected ``plane.axis`` channels of a nested per-probe dict; a per-plane
    dict gives (plane, value) once per plane."""
    seen = set()
    for c in chans:
        plane, axis = c.split(".", 1)
        v = nested.get(plane)
        if isinstance(v, dict):
            yield c, v.get(axis)
        elif plane not in seen:
            seen.add(plane)
            yield plane, v


def _verdict(cmp: Comparison, tol: dict, chans: list) -> dict:
    checks = []
    for key, limit in tol.items():
        names, scale, description = TOLERANCE_KEYS[key]
        worst_value, worst_channel, missing = -1.0, None, []
        for name in names:
            for chan, v in _values_at(cmp.differences[name], chans):
                if v is None or not math.isfinite(v):
                    missing.append(chan)
                    continue
                if abs(v) * scale > worst_value:
                    worst_value, worst_channel = abs(v) * scale, chan
        # undefined values (e.g. the tilt of a round orbit) are listed, not counted; a check with no
        # defined value at all cannot pass
        ok = worst_channel is not None and worst_value <= limit
        checks.append({
            "key": key, "limit": limit, "value": None if worst_channel is None else worst_value,
            "channel": worst_channel, "passed": bool(ok), "description": description,
            "not_available": sorted(set(missing)),
        })
    return {"passed": all(c["passed"] for c in checks), "checks": checks}
