"""The shaft speed a recording states in its properties (the keyphasor channel itself is read by :mod:`amb_validate.speed`, called from :func:`amb_validate.calibration.probes.to_displacement`).

Every speed a recording states, in a property or through its keyphasor, is range-checked like a typed one
(:func:`amb_validate.model.params.check_rpm`, the ``text.speed`` range of paper.toml): a keyphasor high
every second sample read as 600 000 r/min and gave a 1X of 4.1e9 µm, a 1e-9 s time step criticals at
5.4e8 r/min, a property of 1e30 r/min a traceback.
"""

from __future__ import annotations

import math
import warnings

import xarray as xr

from amb_validate.errors import ChannelError, DataQualityWarning, ParameterError


_SPEED_KEYS = ("speed_rpm", "rpm")


def speed_from_metadata(raw: xr.Dataset) -> float | None:
    """Shaft speed [r/min] from a ``speed_rpm`` or ``rpm`` property of the file (file or group level).

    Returns None if there is none; warns (DataQualityWarning) and returns None if it is not a positive
    number inside the range of shaft speeds (:func:`speed_outside_range`).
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
                problem = speed_outside_range(rpm, f"property {key!r} =")
                if problem is None:
                    return rpm
                warnings.warn(f"{source}: {problem}; ignored", DataQualityWarning, stacklevel=2)
                continue
            warnings.warn(f"{source}: property {key!r} = {value!r} is not a positive speed [r/min]; ignored",
                          DataQualityWarning, stacklevel=2)
    return None


def speed_outside_range(rpm, what: str) -> str | None:
    """Why shaft speed ``rpm`` [r/min] is no speed a rotor runs at (outside the bundled ``text.speed``
    range, :func:`amb_validate.model.params.check_rpm`), or None."""
    from amb_validate.model.params import check_rpm

    try:
        check_rpm(None, rpm, what)
    except ParameterError as exc:
        return str(exc)
    return None


def check_keyphasor_speed(source: str, channel: str, mean_rpm: float, revolution_rpm) -> None:
    """ChannelError when the keyphasor's speeds (the mean and the fastest revolution [r/min]) leave the
    range of shaft speeds: such a keyphasor is not one pulse per revolution (a threshold inside the
    noise, a wrong channel) or the file's time base is wrong (a wf_increment of 1e-9 s)."""
    fastest = max((float(v) for v in revolution_rpm if math.isfinite(float(v))), default=mean_rpm)
    for value, what in ((mean_rpm, "mean speed"), (fastest, "fastest revolution")):
        problem = speed_outside_range(value, f"the keyphasor's {what}")
        if problem is not None:
            raise ChannelError(f"{source}: keyphasor channel {channel!r}: {problem}: check the rig's keyphasor "
                               "threshold, edge and min_interval, and the file's time base")


#: relative difference between the keyphasor's mean speed and the file's own speed property that warns
SPEED_CONTRADICTION_RTOL = 0.01


def warn_speed_contradiction(raw: xr.Dataset, keyphasor_rpm: float, *, revolution_rpm=None,
                             stacklevel: int = 2) -> None:
    """DataQualityWarning when the keyphasor's mean speed contradicts the file's own ``speed_rpm``/``rpm``
    property by more than 1 %: a keyphasor ``min_interval`` that skips pulses (9 ms gives 6 000 r/min in
    a 12 000 r/min record), a wrong threshold, or a corrupt file that still reads (an interleaved-data bit
    flipped in a TDMS ToC reads as 60 000 r/min: the format cannot tell, the contradiction can).

    ``revolution_rpm``: the per-revolution speeds [r/min].  In a run-up the property is a nominal speed (a
    ramp's mid speed, say) that the mean over the whole revolutions need not match to 1 %: the property
    contradicts the keyphasor only when it lies outside the range the revolutions span (± 1 %)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataQualityWarning)  # a bad property is reported where it is read
        said = speed_from_metadata(raw)
    if said is None or not (keyphasor_rpm and math.isfinite(keyphasor_rpm)):
        return
    lo = hi = keyphasor_rpm
    if revolution_rpm is not None and len(revolution_rpm):
        speeds = [float(v) for v in revolution_rpm if math.isfinite(float(v))]
        if speeds:
            lo, hi = min(lo, min(speeds)), max(hi, max(speeds))
    if said < lo * (1.0 - SPEED_CONTRADICTION_RTOL) or said > hi * (1.0 + SPEED_CONTRADICTION_RTOL):
        source = str(raw.attrs.get("source_file", "<dataset>"))
        warnings.warn(f"{source}: the keyphasor gives {keyphasor_rpm:.6g} r/min but the file's own speed property "
                      f"says {said:.6g} r/min: check the rig's keyphasor threshold and min_interval, or the file "
                      "(a corrupt file can still read); the keyphasor's speed is used", DataQualityWarning,
                      stacklevel=stacklevel + 1)
