"""Strict JSON for every output: a value that is not a finite number is ``null``.

``json.dumps`` writes NaN and infinities as the bare words ``NaN``/``Infinity``, which strict JSON parsers
(JavaScript's ``JSON.parse``, ``jq``, most non-Python readers) refuse; ``stability --json`` did so for a
gain margin that does not exist.  Every command's JSON goes through :func:`strict_json`.
"""

from __future__ import annotations

import json
import math

import numpy as np


def json_safe(obj):
    """``obj`` with NumPy scalars and arrays made plain, tuples as lists, non-finite floats as None, complex
    numbers as ``{"real": …, "imag": …}``."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, complex):  # a phasor: its parts (JSON has no complex numbers)
        return {"real": json_safe(obj.real), "imag": json_safe(obj.imag)}
    return obj


def strict_json(obj, **kwargs) -> str:
    """``json.dumps`` of :func:`json_safe` ``(obj)`` with ``allow_nan=False`` (so nothing non-standard can
    slip through); ``kwargs`` as for ``json.dumps`` (``indent``, ``sort_keys``)."""
    return json.dumps(json_safe(obj), allow_nan=False, **kwargs)


__all__ = ["json_safe", "strict_json"]
