"""Size limits: every size a user can type or a file can declare, bounded in one place.

A sweep of 10^12 points, an ensemble of 10^12 members, a waterfall of 10^8 lines or the 10^9-th shaft
order cannot be computed (they ask for terabytes, or for years); before this module they ran out of
memory with a traceback or never ended.  Each is now refused at once with one line naming the value,
the limit and how to raise it: an environment variable ``AMB_VALIDATE_MAX_<NAME>`` (docs/limits.md),
e.g. ``AMB_VALIDATE_MAX_SWEEP_POINTS=5000000 amb-validate sweep ...``.

The defaults are far above what the project's own studies use (a 40-speed map, 64-member ensembles,
60 waterfall lines, orders 1 and 2), and far below what would exhaust a workstation.
"""

from __future__ import annotations

import math
import os

from amb_validate.errors import InputError

#: name -> (default, what it bounds); the environment variable is AMB_VALIDATE_MAX_<NAME upper-case>
LIMITS: dict[str, tuple[int, str]] = {
    "sweep_points": (100_000, "points of a sweep (grid points x draws)"),
    "grid_values": (100_000, "values of one sweep grid variable"),
    "members": (100_000, "members of an ensemble (a scenario's size, --members, EnsembleDesign(size=...))"),
    "orders": (32, "shaft orders tracked at once"),
    "order": (200, "for the highest shaft order tracked"),
    "waterfall_lines": (10_000, "spectra of a waterfall"),
    "toml_bytes": (10_000_000, "bytes of a TOML file (parameters, rig, sweep spec, scenario)"),
    "toml_depth": (32, "nesting depth of a TOML file's tables and arrays"),
    "lvm_columns": (10_000, "cells of an LVM line"),
    "lvm_bytes": (1_000_000_000, "bytes of an LVM file (the text is parsed in memory)"),
    "lvm_line_bytes": (10_000_000, "bytes of one LVM line"),
    "campbell_speeds": (10_000, "speeds of a Campbell diagram (stability --rpm START:STOP:N)"),
    "injection_components": (10_000, "sine components of an injected test signal (multisine lines, chirp "
                                     "repeats, stepped-sine tones, summed over the axes)"),
    "balance_speeds": (100, "speeds a balancing run takes the 1X at (--speeds)"),
    "correction_positions": (3600, "equally spaced positions a correction is split onto (--holes)"),
    "controller_delay_samples": (1000, "whole sample periods of a sampled controller's delay line"),
}

#: the largest seed a generator takes from the user: a 64-bit signed integer, what TDMS and netCDF
#: attributes store (a larger one made `synth --seed 999999999999999999999999` end in struct.error)
MAX_SEED = 2**63 - 1


def env_name(name: str) -> str:
    """The environment variable that raises limit ``name``."""
    return f"AMB_VALIDATE_MAX_{name.upper()}"


def limit(name: str) -> int:
    """The current value of limit ``name`` (its environment variable, else the default)."""
    default, _ = LIMITS[name]
    text = os.environ.get(env_name(name))
    if text is None or not text.strip():
        return default
    value = _whole_number(text.strip().replace("_", ""))
    if value is None:  # inf, nan, 1e400 (inf as a float), 2.5, words: never an OverflowError
        raise InputError(f"{env_name(name)}={text!r}: expected a whole number, e.g. {default}")
    if value < 1:
        raise InputError(f"{env_name(name)}={text!r}: must be at least 1")
    return value


def _whole_number(text: str) -> int | None:
    """``text`` as an int if it writes a finite whole number (``"5000000"``, ``"5e6"``), else None."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        number = float(text)
    except ValueError:
        return None
    if not number.is_integer():  # False for inf and nan too
        return None
    return int(number)


def check_seed(value, what: str) -> int:
    """``value`` as an int if it is a whole number in [0, :data:`MAX_SEED`] (a seed of numpy's
    generators, stored in the outputs as a 64-bit integer); else one clear InputError naming ``what``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (
            isinstance(value, float) and not (math.isfinite(value) and value.is_integer())):
        raise InputError(f"{what}: a seed must be a whole number, got {value!r}")
    if not 0 <= value <= MAX_SEED:
        raise InputError(f"{what}: a seed must lie in 0..{MAX_SEED} (2^63 - 1), got {value!r}")
    return int(value)


def check_size(name: str, value, what: str) -> int:
    """``value`` as an int if it is a whole number within limit ``name``; else one clear InputError.

    Parameters
    ----------
    name : str  a key of :data:`LIMITS`
    value : number  the size asked for (NaN, infinities and non-numbers are refused too)
    what : str  how the user wrote it, for the message (``"--waterfall-lines 100000000"``)
    """
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{what}: expected a whole number") from None
    if not math.isfinite(number):
        raise InputError(f"{what}: expected a whole number, got {value!r}")
    bound = limit(name)
    if number > bound:
        raise InputError(f"{what}: over the limit of {bound} {LIMITS[name][1]}; set {env_name(name)} to raise "
                         "it (docs/limits.md)")
    return int(number)


__all__ = ["LIMITS", "MAX_SEED", "check_seed", "check_size", "env_name", "limit"]
