"""Units at the edges: quantities written in TOML files as ``{ value = ..., unit = "..." }``.

Everything inside the library is SI.  Files written by people use the units of the paper or of a
data sheet (mm, g, kg·mm², mV/µm, r/min, ...); :func:`to_si` converts such a quantity to SI and refuses
a unit of the wrong dimension, naming the key so that the user finds the line.
"""

from __future__ import annotations

import math

from amb_validate.errors import ParameterError

# unit string -> (factor to SI, dimension name).  Spellings people actually type are accepted:
# "um" and "µm", "kg*mm^2" and "kg·mm²".
_UNITS: dict[str, tuple[float, str]] = {
    "1": (1.0, "dimensionless"),
    "": (1.0, "dimensionless"),
    "m": (1.0, "length"),
    "mm": (1e-3, "length"),
    "um": (1e-6, "length"),
    "m^2": (1.0, "area"),
    "mm^2": (1e-6, "area"),
    "kg": (1.0, "mass"),
    "g": (1e-3, "mass"),
    "kg*m^2": (1.0, "moment_of_inertia"),
    "kg*mm^2": (1e-6, "moment_of_inertia"),
    "s": (1.0, "time"),
    "ms": (1e-3, "time"),
    "us": (1e-6, "time"),
    "Hz": (1.0, "frequency"),
    "kHz": (1e3, "frequency"),
    "rad/s": (1.0, "angular_velocity"),
    "r/min": (2.0 * math.pi / 60.0, "angular_velocity"),
    "rpm": (2.0 * math.pi / 60.0, "angular_velocity"),
    "rad": (1.0, "angle"),
    "deg": (math.pi / 180.0, "angle"),
    "A": (1.0, "current"),
    "V": (1.0, "voltage"),
    "mV": (1e-3, "voltage"),
    "V/m": (1.0, "sensitivity"),
    "mV/um": (1e3, "sensitivity"),
    "V/mm": (1e3, "sensitivity"),
    "A/V": (1.0, "transconductance"),
    "N": (1.0, "force"),
    "N/m": (1.0, "stiffness"),
    "N*s/m": (1.0, "damping"),
    "s/m": (1.0, "inverse_velocity"),
    "m/s^2": (1.0, "acceleration"),
    "V*s/(A*m)": (1.0, "permeability"),
    "H/m": (1.0, "permeability"),
    # PID gains of eq. 4 act on volts: kp [V/V], ki [V/(V*s)] = [1/s], kd [V*s/V] = [s]
    "1/s": (1.0, "inverse_time"),
    # Hertz contact constant of eq. 21: F = Ks * delta**(10/9)
    "N/m^(10/9)": (1.0, "hertz_stiffness"),
}

_SPELLINGS = {"µ": "u", "μ": "u", "·": "*", "²": "^2", " ": "", "rev/min": "r/min"}


def normalise_unit(unit: str) -> str:
    """Return the canonical spelling of ``unit`` (``"kg·mm²"`` -> ``"kg*mm^2"``)."""
    text = str(unit)
    for old, new in _SPELLINGS.items():
        text = text.replace(old, new)
    return text


def dimension_of(unit: str) -> str:
    """Dimension name of a unit string; raises ParameterError for an unknown unit."""
    canonical = normalise_unit(unit)
    if canonical not in _UNITS:
        raise ParameterError(f"unknown unit {unit!r}; known units: {', '.join(sorted(k for k in _UNITS if k))}")
    return _UNITS[canonical][1]


def to_si(value: float, unit: str, dimension: str, *, key: str = "value", source: str = "") -> float:
    """Convert ``value`` given in ``unit`` to SI, checking that the unit measures ``dimension``.

    Parameters
    ----------
    value : float
        The number as written.
    unit : str
        Its unit, e.g. ``"mm"``, ``"mV/um"``, ``"kg*mm^2"``.
    dimension : str
        What the quantity must measure (``"length"``, ``"mass"``, ...).
    key, source : str
        The key and file the value came from, for the error message.

    Returns
    -------
    float
        The value in SI units.
    """
    where = f"{source}: " if source else ""
    canonical = normalise_unit(unit)
    if canonical not in _UNITS:
        raise ParameterError(f"{where}{key}: unknown unit {unit!r}; a {dimension} takes {_units_of(dimension)}")
    factor, dim = _UNITS[canonical]
    if dim != dimension:
        raise ParameterError(f"{where}{key}: unit {unit!r} measures {dim}, expected {dimension}")
    # a number as TOML writes one: `true` (float(True) = 1) and "2.14" (a string) are typos, not numbers
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{where}{key}: {value!r} is not a number (write it without quotes, e.g. value = 2.14)")
    number = float(value)
    if not math.isfinite(number):
        raise ParameterError(f"{where}{key}: {value!r} is not finite")
    return number * factor


def _units_of(dimension: str) -> str:
    """The accepted spellings of one dimension, for error messages (e.g. ``V/m, V/mm, mV/um``)."""
    return ", ".join(k for k, (_, dim) in _UNITS.items() if dim == dimension and k) or "no unit"


#: keys a quantity table may carry besides value and unit: where the number comes from, a remark
QUANTITY_TEXT_KEYS = ("paper", "note")


def quantity_to_si(entry, dimension: str, *, key: str, source: str = "", extra_keys=QUANTITY_TEXT_KEYS) -> float:
    """Convert a TOML quantity table ``{ value = ..., unit = "..." }`` to SI (see :func:`to_si`).

    Besides ``value`` and ``unit`` the table may hold only ``extra_keys`` (text: ``paper``, ``note``): a
    misspelt key (``unti``, ``vlaue = ...`` next to the real one) is an error, not silently ignored.
    """
    where = f"{source}: " if source else ""
    if not isinstance(entry, dict) or "value" not in entry or "unit" not in entry:
        raise ParameterError(f"{where}{key}: expected a table {{ value = ..., unit = \"...\" }}, got {entry!r}")
    unknown = sorted(set(entry) - {"value", "unit", *extra_keys})
    if unknown:
        raise ParameterError(f"{where}{key}: unknown key(s) {', '.join(unknown)} in the quantity; it takes "
                             f"{', '.join(['value', 'unit', *extra_keys])}")
    if not isinstance(entry["unit"], str):
        raise ParameterError(f"{where}{key}: unit must be a string such as \"mm\", got {entry['unit']!r}")
    return to_si(entry["value"], entry["unit"], dimension, key=key, source=source)


# --- reading TOML files safely -------------------------------------------------------------------

def read_toml(path, *, error=ParameterError, what: str = "TOML file") -> tuple[dict, bytes]:
    """Read and parse the TOML file ``path`` within the size and nesting limits; returns (document, bytes).

    Every failure is one ``error`` (default :class:`ParameterError`) naming the file: a folder, a missing
    file, more bytes than ``AMB_VALIDATE_MAX_TOML_BYTES``, bytes that are not UTF-8, a syntax error, or
    tables/arrays nested deeper than ``AMB_VALIDATE_MAX_TOML_DEPTH`` (``a = [[[[...]]]]`` 20 000 levels
    deep made tomllib raise RecursionError).  The callers give their own messages for the first two
    when they want to (this is the common guard).
    """
    import os
    from pathlib import Path

    from amb_validate.limits import env_name, limit

    p = Path(os.fspath(path))
    if p.is_dir():
        raise error(f"{p}: is a directory, expected a {what}")
    try:
        size = p.stat().st_size
    except FileNotFoundError:
        raise error(f"{p}: {what} not found") from None
    except OSError as exc:
        raise error(f"{p}: cannot read the {what} ({exc.strerror})") from None
    if size > limit("toml_bytes"):
        raise error(f"{p}: {size} bytes is too large for a {what} (limit {limit('toml_bytes')}; "
                    f"set {env_name('toml_bytes')} to raise it)")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise error(f"{p}: cannot read the {what} ({exc.strerror})") from None
    return parse_toml(raw, source=str(p), error=error, what=what), raw


def parse_toml(data, *, source: str, error=ParameterError, what: str = "TOML file") -> dict:
    """Parse TOML text or bytes within the nesting limit (see :func:`read_toml`); one ``error`` otherwise."""
    import tomllib

    from amb_validate.limits import env_name, limit

    try:
        text = data.decode("utf-8") if isinstance(data, (bytes, bytearray)) else str(data)
    except UnicodeDecodeError as exc:
        raise error(f"{source}: not a valid {what} (not UTF-8 text: {exc.reason} at byte {exc.start})") from None
    depth_limit = limit("toml_depth")
    if _bracket_depth(text) > depth_limit:  # before tomllib, which recurses once per level
        raise error(f"{source}: not a valid {what} (tables or arrays nested more than {depth_limit} levels "
                    f"deep; set {env_name('toml_depth')} to raise the limit)")
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{source}: not a valid {what} ({exc})") from None
    except RecursionError:
        raise error(f"{source}: not a valid {what} (nested too deeply to read)") from None
    if _nesting(doc) > depth_limit:  # dotted keys and [a.b.c...] headers nest without brackets
        raise error(f"{source}: not a valid {what} (tables nested more than {depth_limit} levels deep; "
                    f"set {env_name('toml_depth')} to raise the limit)")
    return doc


def _bracket_depth(text: str) -> int:
    """The deepest nesting of ``[``/``{`` outside strings and comments (an upper bound of what tomllib
    recurses into: a table header's ``[[`` counts 2).  Linear in the text, no recursion."""
    depth = deepest = 0
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif c in "]}":
            depth = max(depth - 1, 0)
        elif c == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        elif c in "\"'":
            quote = c * 3 if text.startswith(c * 3, i) else c
            j = i + len(quote)
            while j < n:
                if c == '"' and text[j] == "\\":
                    j += 2
                    continue
                if text.startswith(quote, j):
                    break
                if len(quote) == 1 and text[j] == "\n":  # an unterminated string: tomllib reports it
                    break
                j += 1
            i = j + len(quote)
            continue
        i += 1
    return deepest


def _nesting(doc) -> int:
    """Depth of a parsed document (dicts and lists), without recursion."""
    deepest, stack = 0, [(doc, 0)]
    while stack:
        obj, depth = stack.pop()
        deepest = max(deepest, depth)
        if isinstance(obj, dict):
            stack.extend((v, depth + 1) for v in obj.values())
        elif isinstance(obj, list):
            stack.extend((v, depth + 1) for v in obj)
    return deepest
