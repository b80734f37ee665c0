"""int16 DAQmx codes to volts: the NI linear scaling chain, code-level quality flags, and whether a record's codes can be calibrated directly (used by :func:`amb_validate.calibration.read_displacement`).
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from amb_validate.calibration.channels import _named
from amb_validate.calibration.flags import (
    _clip_edge,
    _extreme_code_window,
    _flag_entry,
    _flags_of,
    _flat_runs_at,
    _implied_codes,
    _input_range,
    _ni_linear_scale,
    _resolution_bits,
    _union,
)
from amb_validate.calibration.rig_file import DEFAULT_ADC_BITS, Rig


#: widest code span [min, max] whose volts are tabulated for the flags (int16: at most 65536, 0.5 MiB)
_CODE_TABLE_MAX = 1 << 17


#: npTDMS's input source number for "the raw data" (nptdms.scaling.RAW_DATA_INPUT_SOURCE)
_NI_RAW_INPUT = 0xFFFFFFFF


def _linear_chain(attrs) -> tuple[tuple[float, float], ...] | None:
    """The linear steps ``(slope, intercept)``, first applied first, by which npTDMS turns the channel's
    raw codes into its scaled values; None unless the chain is made of linear steps only.

    As npTDMS does: the channel's own ``NI_Scale[i]`` chain (npTDMS takes it before the group's or
    file's) unless ``NI_Scaling_Status`` is ``"scaled"``; the last scale is the output; a step's input is
    the raw data (no ``Input_Source`` key, or 0xFFFFFFFF) or an earlier scale's output; an input scale
    without a type is a DAQmx raw scaler, taken as the raw codes when it is scaler 0 (``raw=True``
    reads accept one scaler only).
    """
    n_scales = attrs.get("NI_Number_Of_Scales")
    if isinstance(n_scales, bool) or not isinstance(n_scales, (int, np.integer)) or n_scales < 1:
        return None
    if attrs.get("NI_Scaling_Status", "unscaled") == "scaled":
        return None
    steps, index = [], int(n_scales) - 1
    while True:
        kind = attrs.get(f"NI_Scale[{index}]_Scale_Type")
        if kind is None and index == 0 and steps:  # DAQmx scaler 0: the raw codes
            break
        if kind != "Linear":
            return None
        try:
            slope = float(attrs[f"NI_Scale[{index}]_Linear_Slope"])
            intercept = float(attrs[f"NI_Scale[{index}]_Linear_Y_Intercept"])
            source = int(attrs.get(f"NI_Scale[{index}]_Linear_Input_Source", _NI_RAW_INPUT))
        except (KeyError, TypeError, ValueError, OverflowError):
            return None
        if not (math.isfinite(slope) and math.isfinite(intercept) and slope != 0):
            return None
        steps.append((slope, intercept))
        if source == _NI_RAW_INPUT:
            break
        if not 0 <= source < index:  # no loops
            return None
        index = source
    return tuple(reversed(steps))


def _plain_code_scale(var) -> tuple[tuple[float, float], ...] | None:
    """The linear chain (:func:`_linear_chain`) of ``var`` when it holds raw integer codes (a
    ``raw=True`` read) and the scaled values are in V; else None."""
    attrs = var.attrs
    if not np.issubdtype(var.dtype, np.integer) or attrs.get("units") != "counts":
        return None
    if str(attrs.get("scaled_units", "")) not in ("V", ""):
        return None
    return _linear_chain(attrs)


def _codes_to_volts(codes: np.ndarray, chain) -> np.ndarray:
    """Volts [V] of raw codes with npTDMS's own arithmetic (``data * slope + intercept`` per step), so
    that the values are bit for bit those of a scaled read."""
    values = codes
    for slope, intercept in chain:
        values = values * slope + intercept
    return np.asarray(values, dtype=float)


def _folded(chain) -> tuple[float, float]:
    """(slope, intercept) of the chain as one linear map (rounding aside)."""
    slope, intercept = 1.0, 0.0
    for s, b in chain:
        slope, intercept = slope * s, intercept * s + b
    return slope, intercept


def _code_flags(codes: np.ndarray, chain, scale: tuple[float, float] | None, *, input_range, adc_bits: int | None,
                linear_range, flat_run_samples) -> dict | None:
    """:func:`channel_flags` of the volts of ``codes`` (``chain``: :func:`_linear_chain`) as a scaled
    read gives them (with ``scale`` = :func:`_ni_linear_scale` of the channel and without
    ``raw_codes``), computed on the codes without making the volts array.

    ``code -> V`` is monotonic in floating point too (rounding is), so the volts extremes are those of
    the code extremes (min/max of int16 codes: a quarter of the memory traffic).  A threshold test on the
    volts is translated exactly into a code range through a table of the volts of every code between the
    extremes.  Returns None (the caller then uses the volts) when that table would be large or two codes
    share one volts value (then a volts level is not one code).
    """
    n = int(codes.size)
    if n == 0:
        return None
    cmin, cmax = int(codes.min()), int(codes.max())
    if cmax - cmin + 1 > _CODE_TABLE_MAX:
        return None
    table = _codes_to_volts(np.arange(cmin, cmax + 1), chain)  # volts of code cmin + i
    if not np.isfinite(table).all() or np.any(table[1:] == table[:-1]):
        return None
    vmin, vmax = float(min(table[0], table[-1])), float(max(table[0], table[-1]))
    code_of = {float(table[0]): cmin, float(table[-1]): cmax}  # the code of each volts extreme

    def codes_in(selected: np.ndarray) -> np.ndarray | None:
        """Mask of the samples whose code is selected in the table (a code interval: monotonic)."""
        idx = np.flatnonzero(selected)
        if idx.size == 0:
            return None
        lo, hi = cmin + int(idx[0]), cmin + int(idx[-1])
        if lo == cmin:
            return codes <= hi
        if hi == cmax:
            return codes >= lo
        return (codes >= lo) & (codes <= hi)

    def outside(lo: float, hi: float, inclusive: bool) -> np.ndarray | None:
        """As in channel_flags: samples <= lo or >= hi (inclusive) / < lo or > hi; None if ruled out."""
        if inclusive:
            if not (vmin <= lo or vmax >= hi):
                return None
            parts = (codes_in(table <= lo), codes_in(table >= hi))
        else:
            if not (vmin < lo or vmax > hi):
                return None
            parts = (codes_in(table < lo), codes_in(table > hi))
        return union(*parts)

    union = _union
    out: dict = {"samples": n, "nan": _flag_entry(None, n)}  # finite scale: no NaN
    clipped = None
    if input_range is not None:
        edge = _clip_edge(input_range, adc_bits or DEFAULT_ADC_BITS)
        clipped = outside(-edge, edge, inclusive=True)
    if scale is not None:  # as channel_flags: the volts of the extreme codes, half a step inwards
        bits = _resolution_bits(*_implied_codes(vmin, vmax, scale), adc_bits)
        if bits is not None:
            clipped = union(clipped, outside(*_extreme_code_window(scale, bits), inclusive=True))
    out["clipped"] = _flag_entry(clipped, n)

    saturated = None
    constant = False
    if flat_run_samples is not None and n >= flat_run_samples:
        constant = vmin == vmax
        for level in () if constant else (vmin, vmax):
            saturated = union(saturated, _flat_runs_at(codes, code_of[level], flat_run_samples))
    out["saturated"] = _flag_entry(saturated, n)
    out["constant"] = _flag_entry(np.ones(n, bool) if constant else None, n, n if constant else None)

    out_of_range = None
    if linear_range is not None:
        out_of_range = outside(linear_range[0], linear_range[1], inclusive=False)
    out["outside_linear_range"] = _flag_entry(out_of_range, n)
    return out


def _load_codes(raw: xr.Dataset, rig: Rig) -> tuple[dict, dict]:
    """(channels for :func:`_rotate`, flags) of a ``raw=True`` Dataset whose rig channels all have a
    linear code chain (:func:`_plain_code_scale`): probes stay codes; the keyphasor (one channel) is
    made volts.  The flags are those a scaled read gives (same ``scale`` for the code limits)."""
    volts, flags = {}, {}
    daq = rig.daq
    for name in rig.channels:
        codes = raw[name].values
        chain = _plain_code_scale(raw[name])
        scale = _ni_linear_scale(raw[name].attrs)  # what _channel_volts gives the flags of a scaled read
        probe = next((p for p in rig.probes if p.channel == name), None)
        entry = None
        if probe is not None:
            volts[name] = (codes, _folded(chain))
            entry = _code_flags(codes, chain, scale, input_range=_input_range(raw, name, rig),
                                adc_bits=daq.adc_bits, linear_range=probe.linear_range,
                                flat_run_samples=daq.flat_run_samples)
        if entry is None:  # the keyphasor, or codes too wide/degenerate for the code table
            channel_volts = _codes_to_volts(codes, chain)
            if probe is None:
                volts[name] = channel_volts
            entry = _flags_of(raw, name, (channel_volts, None, scale), rig)
        flags[name] = entry
    return volts, flags


def _codes_usable(raw: xr.Dataset, rig: Rig) -> bool:
    raw = _named(raw, rig)
    return all(name in raw.data_vars and _plain_code_scale(raw[name]) is not None for name in rig.channels)
