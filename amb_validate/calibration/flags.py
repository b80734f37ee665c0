"""Channel quality flags (nan, clipped, saturated, constant, outside_linear_range; see the package docstring) and the NI linear scaling they read the converter's limits from.
"""

from __future__ import annotations

import functools
import math
import warnings

import numpy as np
import xarray as xr

from amb_validate.calibration.channels import _channel_rig, _check_channels, _named, _numeric_channels
from amb_validate.calibration.rig_file import (
    AXES,
    DEFAULT_ADC_BITS,
    DEFAULT_FLAT_RUN_SAMPLES,
    DEFAULT_INPUT_RANGE,
    Daq,
    Rig,
)
from amb_validate.errors import ChannelError, DataQualityWarning


def _flag_entry(mask: np.ndarray | None, n: int, count: int | None = None) -> dict:
    """Count, fraction and first/last index of the True samples of ``mask`` (vectorised)."""
    if mask is None:
        return {"count": 0, "fraction": 0.0, "first": None, "last": None}
    count = int(np.count_nonzero(mask)) if count is None else count
    if count == 0:
        return {"count": 0, "fraction": 0.0, "first": None, "last": None}
    first = int(np.argmax(mask))
    last = int(n - 1 - np.argmax(mask[::-1]))
    return {"count": count, "fraction": count / n, "first": first, "last": last}


def _flat_runs_at(values: np.ndarray, level: float, min_run: int) -> np.ndarray | None:
    """Mask of samples in runs of >= ``min_run`` consecutive samples equal to ``level`` (None if none)."""
    # any run of min_run consecutive samples contains exactly one index that is a multiple of min_run,
    # so a strided look (1/min_run of the work) rules out runs in the usual case
    if not np.any(values[::min_run] == level):
        return None
    at = values == level
    if np.count_nonzero(at) < min_run:
        return None
    edges = np.diff(np.concatenate(([0], at.view(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)
    long = (stops - starts) >= min_run
    if not long.any():
        return None
    marks = np.zeros(values.size + 1, dtype=np.int32)
    np.add.at(marks, starts[long], 1)
    np.add.at(marks, stops[long], -1)
    return np.cumsum(marks[:-1]) > 0


def _ni_linear_scale(attrs) -> tuple[float, float] | None:
    """(slope, intercept) of the channel's NI scaling raw code -> V, if it is one linear step.

    DAQmx files describe a chain of scales ``NI_Scale[i]``; the last one (index
    ``NI_Number_Of_Scales - 1``) gives the stored values.  Only a last scale that is linear (or a
    first-order polynomial) and reads the raw codes directly is used; any other chain gives None, so
    that no code limit is guessed for, e.g., a thermocouple scale.
    """
    n_scales = attrs.get("NI_Number_Of_Scales")
    if isinstance(n_scales, (int, np.integer)) and n_scales >= 1:
        last = int(n_scales) - 1
    else:
        present = [i for i in range(8) if f"NI_Scale[{i}]_Scale_Type" in attrs]
        if not present:
            return None
        last = present[-1]
    kind = attrs.get(f"NI_Scale[{last}]_Scale_Type")
    if kind == "Linear":
        slope = attrs.get(f"NI_Scale[{last}]_Linear_Slope")
        intercept = attrs.get(f"NI_Scale[{last}]_Linear_Y_Intercept", 0.0)
        source = attrs.get(f"NI_Scale[{last}]_Linear_Input_Source", 0)
    elif kind == "Polynomial" and attrs.get(f"NI_Scale[{last}]_Polynomial_Coefficients_Size") == 2:
        intercept = attrs.get(f"NI_Scale[{last}]_Polynomial_Coefficients[0]")
        slope = attrs.get(f"NI_Scale[{last}]_Polynomial_Coefficients[1]")
        source = attrs.get(f"NI_Scale[{last}]_Polynomial_Input_Source", 0)
    else:
        return None
    # the input must be the raw codes: source 0 with no scale of its own defined at index 0
    if source != 0 or (last != 0 and "NI_Scale[0]_Scale_Type" in attrs):
        return None
    try:
        slope, intercept = float(slope), float(intercept)
    except (TypeError, ValueError):
        return None
    if slope != 0 and math.isfinite(slope) and math.isfinite(intercept):
        return slope, intercept
    return None


def _code_limits(bits: int) -> tuple[int, int]:
    return -(2 ** (bits - 1)), 2 ** (bits - 1) - 1


#: converter widths tried, smallest first, when the resolution is not known (NI-9215: 16, NI-9234: 24)
_STANDARD_BITS = (16, 24, 32)


def _resolution_bits(code_min: int, code_max: int, adc_bits: int | None = None) -> int | None:
    """The converter resolution of a channel whose codes span ``[code_min, code_max]``: ``adc_bits``
    (the rig's board) when the codes fit in it, else the smallest of 16, 24, 32 bits that holds them
    (a 24-bit board's int32 codes reach far beyond the 16-bit extremes: they are not clipped there).
    None when no width holds them (no extreme-code check)."""
    for bits in ((adc_bits,) if adc_bits else ()) + _STANDARD_BITS:
        lo, hi = _code_limits(bits)
        if lo <= code_min and code_max <= hi:
            return bits
    return None


def _implied_codes(vmin: float, vmax: float, scale) -> tuple[int, int]:
    """(lowest, highest) converter code of values in [vmin, vmax] under ``scale`` = (slope, intercept)."""
    slope, intercept = scale
    a, b = (vmin - intercept) / slope, (vmax - intercept) / slope
    return int(round(min(a, b))), int(round(max(a, b)))


def _union(a, b):
    """Union of two optional boolean masks (None: no sample flagged)."""
    return b if a is None else a if b is None else a | b


def _clip_edge(input_range: float, adc_bits: int) -> float:
    """Volts beyond which a sample counts as clipped: within one converter step of the input range."""
    return input_range - 2.0 * input_range / 2.0**adc_bits


def _extreme_code_window(scale, adc_bits: int) -> tuple[float, float]:
    """(low, high) volts of the extreme converter codes, half a step inwards, under an NI linear scale."""
    lo_code, hi_code = _code_limits(adc_bits)
    slope, intercept = scale
    v_a, v_b = slope * (lo_code + 0.5) + intercept, slope * (hi_code - 0.5) + intercept
    return min(v_a, v_b), max(v_a, v_b)


def channel_flags(
    values: np.ndarray,
    *,
    input_range: float | None = DEFAULT_INPUT_RANGE,
    adc_bits: int | None = DEFAULT_ADC_BITS,
    linear_range: tuple[float, float] | None = None,
    flat_run_samples: int | None = DEFAULT_FLAT_RUN_SAMPLES,
    scale: tuple[float, float] | None = None,
    raw_codes: np.ndarray | None = None,
) -> dict:
    """Quality flags of one channel.

    Parameters
    ----------
    values : ndarray
        Channel samples [V].
    input_range : float or None
        DAQ input range ±value [V]; samples within one converter step of it (or beyond) are ``clipped``.
        Give it only for channels known to be volts on a known board (None: not checked).
    adc_bits : int or None
        Converter resolution (NI-9215: 16), for the step size and the extreme codes; used when the
        channel's codes fit in it, otherwise (and for None) the smallest of 16, 24 and 32 bits that holds
        them (:func:`_resolution_bits`).
    linear_range : (float, float) or None
        Probe output window [V]; samples outside are ``outside_linear_range``.
    flat_run_samples : int or None
        Minimum length of a flat run at the channel's own max/min counted as ``saturated``; None: skip
        (pulse trains such as the keyphasor are flat by nature).
    scale : (slope, intercept) or None
        NI linear scaling code -> V: samples that correspond to the extreme codes are ``clipped``.
    raw_codes : ndarray or None
        Raw integer codes, if the reader returned them: extreme codes are ``clipped``.

    Returns
    -------
    dict
        ``{"samples": n, "<flag>": {"count", "fraction", "first", "last"}, ...}`` for the flags
        ``nan``, ``clipped``, ``saturated``, ``constant`` (every finite sample has the same value: a dead
        or railed channel; only checked where ``saturated`` is), ``outside_linear_range`` (first/last are
        sample indices or None).
    """
    v = np.asarray(values, dtype=float)
    n = int(v.size)
    out: dict = {"samples": n}
    # the extremes decide most flags without a per-sample mask (large files: one pass for min and max)
    vmin, vmax = (float(v.min()), float(v.max())) if n else (math.nan, math.nan)
    nan = None
    if math.isnan(vmin) or math.isnan(vmax):  # min/max propagate NaN
        nan = np.isnan(v)
        finite = ~nan
        vmin, vmax = (float(v[finite].min()), float(v[finite].max())) if finite.any() else (math.nan, math.nan)
    out["nan"] = _flag_entry(nan, n)
    finite_count = n - out["nan"]["count"]

    def outside(lo: float, hi: float, inclusive: bool) -> np.ndarray | None:
        """Mask of samples <= lo or >= hi (inclusive) / < lo or > hi; None when the extremes rule it out."""
        if inclusive:
            if not (vmin <= lo or vmax >= hi):
                return None
            return (v <= lo) | (v >= hi)
        if not (vmin < lo or vmax > hi):
            return None
        return (v < lo) | (v > hi)

    union = _union
    clipped = None
    if input_range is not None:  # within one converter step of the range, or beyond it
        edge = _clip_edge(input_range, adc_bits or DEFAULT_ADC_BITS)
        clipped = outside(-edge, edge, inclusive=True)  # NaN compares False
    if raw_codes is not None and n:
        codes = np.asarray(raw_codes)
        cmin, cmax = int(codes.min()), int(codes.max())
        bits = _resolution_bits(cmin, cmax, adc_bits)
        if bits is not None:
            lo_code, hi_code = _code_limits(bits)
            if cmin <= lo_code or cmax >= hi_code:
                clipped = union(clipped, (codes <= lo_code) | (codes >= hi_code))
    elif scale is not None and finite_count:  # the volts of the extreme codes, half a step inwards
        bits = _resolution_bits(*_implied_codes(vmin, vmax, scale), adc_bits)
        if bits is not None:
            clipped = union(clipped, outside(*_extreme_code_window(scale, bits), inclusive=True))
    out["clipped"] = _flag_entry(clipped, n)

    saturated = None
    constant = False
    if flat_run_samples is not None and finite_count >= flat_run_samples:
        constant = vmin == vmax  # a dead or railed channel: reported as such, not as flat runs
        for level in () if constant else (vmin, vmax):
            saturated = union(saturated, _flat_runs_at(v, level, flat_run_samples))
    out["saturated"] = _flag_entry(saturated, n)
    finite_mask = (~nan if nan is not None else np.ones(n, bool)) if constant else None
    out["constant"] = _flag_entry(finite_mask, n, finite_count if constant else None)

    out_of_range = None
    if linear_range is not None:
        out_of_range = outside(linear_range[0], linear_range[1], inclusive=False)
    out["outside_linear_range"] = _flag_entry(out_of_range, n)
    return out


_FLAG_TEXT = {
    "nan": "NaN samples (kept as NaN)",
    "clipped": "samples at/beyond the DAQ input range or at the extreme converter codes",
    "saturated": "samples in flat runs at the channel's extremes (saturation)",
    "constant": "samples, all of the same value (dead or railed channel?)",
    "outside_linear_range": "samples outside the probe's linear range",
    "beyond_air_gap": "samples with the shaft beyond the bearing air gap, which it cannot reach",
}


def _warn_flags(source: str, flags: dict, stacklevel: int) -> None:
    for channel, entry in flags.items():
        for flag, text in _FLAG_TEXT.items():
            item = entry.get(flag)
            if item and item["count"]:
                extra = ""
                if flag == "beyond_air_gap":
                    extra = (f"; air gap {item['air_gap_m'] * 1e3:.4g} mm, shaft up to {item['max_m'] * 1e3:.4g} mm "
                             "from the centre: check the probe sensitivity and its unit in the rig file")
                warnings.warn(
                    f"{source}: channel {channel!r}: {flag}: {item['count']} of {entry['samples']} {text} "
                    f"({100 * item['fraction']:.3g} %, first at sample {item['first']}{extra})",
                    DataQualityWarning,
                    stacklevel=stacklevel,
                )


@functools.lru_cache(maxsize=1)
def default_air_gap() -> float:
    """The radial air gap [m] of the bundled model (Table 1, 0.25 mm): the bound of the
    ``beyond_air_gap`` flag for a rig that does not give its own ``air_gap``."""
    from amb_validate.model.params import load_params

    return float(load_params().amb.air_gap)


def _add_air_gap_flags(flags: dict, displacement: np.ndarray, rig: Rig) -> None:
    """``beyond_air_gap`` on both probe channels of each plane: samples whose radial displacement
    ``|(x, y)|`` [m] exceeds the air gap (``rig.air_gap`` or :func:`default_air_gap`).  A shaft cannot
    be there (it would sit in the magnet); a rig unit typo (20 V/m for 20 mV/µm) puts it there."""
    gap = rig.air_gap if rig.air_gap is not None else default_air_gap()
    for ip, plane in enumerate(rig.planes):
        radius = np.hypot(displacement[:, ip, 0], displacement[:, ip, 1])
        peak = float(np.nanmax(radius)) if radius.size and not np.isnan(radius).all() else 0.0
        mask = radius > gap if peak > gap else None
        entry = _flag_entry(mask, int(radius.size))
        entry.update(air_gap_m=gap, max_m=round(peak, 12))  # to 1 pm: the codes and volts paths agree
        for axis in AXES:
            flags[rig.probe(plane, axis).channel]["beyond_air_gap"] = dict(entry)


def _channel_volts(raw: xr.Dataset, name: str, source: str) -> tuple[np.ndarray, np.ndarray | None, tuple | None]:
    """(volts, raw integer codes or None, NI scale or None) of a raw channel."""
    var = raw[name]
    data = var.values
    attrs = var.attrs
    scale = _ni_linear_scale(attrs)
    if np.issubdtype(data.dtype, np.integer):
        if scale is None:
            raise ChannelError(f"{source}: channel {name!r} holds raw converter codes without a linear NI scaling; read it scaled")
        slope, intercept = scale
        return slope * data.astype(float) + intercept, data, scale
    if not np.issubdtype(data.dtype, np.floating):
        raise ChannelError(f"{source}: channel {name!r} is not numeric (dtype {data.dtype})")
    return data.astype(float, copy=False), None, scale


def quality_flags(raw: xr.Dataset, rig: Rig | None = None, channels=None, *, warn: bool = False,
                  _stacklevel: int = 3) -> dict:
    """Quality flags of raw channels (see :func:`channel_flags`).

    Parameters
    ----------
    raw : xarray.Dataset
        A raw Dataset as returned by :func:`amb_validate.io.read`.
    rig : Rig, optional
        Gives the DAQ range, converter resolution, the probes' linear ranges and which channel is the
        keyphasor (no saturation check on a pulse train). Without it: NI-9215 defaults, no linear range.
    channels : iterable of str, optional
        Channels to check (default: the rig's channels if a rig is given, else every numeric channel).
    warn : bool
        Emit one :class:`DataQualityWarning` per channel and non-zero flag.

    Returns
    -------
    dict
        ``{channel: channel_flags(...)}``.
    """
    source = str(raw.attrs.get("source_file", "<dataset>"))
    raw = _named(raw, rig, () if channels is None else ([channels] if isinstance(channels, str) else channels))
    if channels is None:
        channels = rig.channels if rig else _numeric_channels(raw)
    if rig is not None:
        _check_channels(raw, rig, source)
        rig = _channel_rig(raw, rig, source)  # linear ranges in each channel's own unit
    flags = {}
    for name in channels:
        flags[name] = _flags_of(raw, name, _channel_volts(raw, name, source), rig)
    if warn:
        _warn_flags(source, flags, _stacklevel)
    return flags


def _input_range(raw: xr.Dataset, name: str, rig: Rig | None) -> float | None:
    """The DAQ input range [V] a channel is judged against for clipping, or None.

    Only channels known to be volts on a known board: a channel the rig names (its ``[daq]`` is the
    board), in V, or without a unit in the file when the rig reads it as volts (a probe with a
    sensitivity, the keyphasor).  Channels in other units (mT, degrees, a displacement channel), or
    without a rig (the board is unknown: mains voltages are volts too, on a ±300 V module), are not;
    their clipping shows as extreme converter codes (from the file's scaling) or flat runs.
    """
    if rig is None or name not in rig.channels:
        return None
    units = str(raw[name].attrs.get("units", ""))
    if units == "counts":  # raw codes: the unit of the values they scale to
        units = str(raw[name].attrs.get("scaled_units", ""))
    probe = next((p for p in rig.probes if p.channel == name), None)
    if probe is not None and probe.unit:  # an effective probe (see _channel_rig) knows its channel's unit
        units = probe.unit if units in ("", probe.unit) else units
    volts = units == "V" or (units == "" and (probe is None or not probe.is_displacement))
    return rig.daq.input_range if volts else None


def _flags_of(raw: xr.Dataset, name: str, loaded: tuple, rig: Rig | None) -> dict:
    """channel_flags of one loaded channel ``(volts, codes, scale)`` with the rig's settings.

    The DAQ range is checked only for channels known to be volts on a known board
    (:func:`_input_range`); the converter resolution is the rig's for its channels, else inferred
    from the codes (:func:`_resolution_bits`).
    """
    volts, codes, scale = loaded
    known = rig is not None and name in rig.channels
    daq = rig.daq if rig else Daq()
    probe = next((p for p in rig.probes if p.channel == name), None) if rig else None
    is_pulse = bool(rig and rig.keyphasor and rig.keyphasor.channel == name)
    return channel_flags(
        volts,
        input_range=_input_range(raw, name, rig),
        adc_bits=daq.adc_bits if known else None,
        linear_range=probe.linear_range if probe else None,
        flat_run_samples=None if is_pulse else daq.flat_run_samples,
        scale=scale,
        raw_codes=codes,
    )
