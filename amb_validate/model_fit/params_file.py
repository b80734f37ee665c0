"""The calibrated parameter file: the input parameter file with the fitted values replaced (in the file's
own units), under a header naming the recordings (with their sha256) and the fit.

The text of the input is kept (comments, order, the paper's notes): only the ``value`` of each fitted
quantity (``[table1]``, ``[table2]``, ``[text]``, ``[assumed.<name>]``) and the fitted ``[options]`` lines
change.  Where a file writes a fitted quantity in a form this edit does not recognise (a multi-line table),
the whole document is written out again from its parsed form (the comments are then lost; the header says
so).  Either way the result is read back and every fitted value checked before it is returned.
"""

from __future__ import annotations

import math
import re
import tomllib

from amb_validate.errors import ParameterError
from amb_validate.units import quantity_to_si

#: where a fitted name lives in a parameter file: (section, key, dimension for the unit check)
LOCATIONS = {
    "kp": ("table1", "kp", "dimensionless"), "ki": ("table1", "ki", "inverse_time"), "kd": ("table1", "kd", "time"),
    "tau_d": ("table1", "tau_d", "time"), "amplifier_gain": ("text", "amplifier_gain", "transconductance"),
    "rotor_mass": ("table2", "rotor_mass", "mass"),
    "transverse_moment": ("table2", "transverse_moment", "moment_of_inertia"),
    "polar_moment": ("table2", "polar_moment", "moment_of_inertia"),
    "unbalance_eccentricity": ("table2", "unbalance_eccentricity", "length"),
    "unbalance_phase": ("assumed.unbalance_phase", None, "angle"),
}
OPTION_NAMES = ("controller_delay", "amplifier_bandwidth", "antialias_bandwidth")


def _number(x: float) -> str:
    return repr(float(x)) if math.isfinite(x) else "0.0"


def _section_span(text: str, section: str) -> tuple[int, int] | None:
    """(start, end) character offsets of ``[section]``'s body (to the next table header), or None."""
    head = re.search(rf"^\[{re.escape(section)}\][ \t]*(#.*)?$", text, flags=re.M)
    if head is None:
        return None
    nxt = re.search(r"^\[", text[head.end():], flags=re.M)
    return head.end(), head.end() + (nxt.start() if nxt else len(text) - head.end())


def _replace_in_section(text: str, section: str, pattern: str, repl) -> tuple[str, bool]:
    span = _section_span(text, section)
    if span is None:
        return text, False
    body = text[span[0]:span[1]]
    new, n = re.subn(pattern, repl, body, count=1, flags=re.M)
    if n == 0:
        return text, False
    return text[:span[0]] + new + text[span[1]:], True


def _unit_of(doc: dict, section: str, key: str | None) -> str:
    table = doc
    for part in section.split("."):
        table = table.get(part, {})
    entry = table if key is None else table.get(key, {})
    return str(entry.get("unit", "")) if isinstance(entry, dict) else ""


def _file_value(si: float, unit: str, dimension: str, where: str) -> float:
    factor = quantity_to_si({"value": 1.0, "unit": unit}, dimension, key=where)
    return si / factor


def _edit(text: str, doc: dict, values: dict) -> tuple[str, list]:
    """The text with ``values`` ({name: SI value}) written in; returns (text, names not found)."""
    missing = []
    for name, si in values.items():
        if name in OPTION_NAMES:
            literal = _number(si)
            text, ok = _replace_in_section(text, "options", rf"^(\s*{name}\s*=\s*)([^#\n]*?)(\s*(#.*)?)$",
                                           lambda m: f"{m.group(1)}{literal}{m.group(3)}")
            if not ok:  # not in the file yet: the first line of [options] (a new section at the end)
                span = _section_span(text, "options")
                if span is None:
                    text = text.rstrip("\n") + f"\n\n[options]\n{name} = {literal}\n"
                else:
                    text = text[:span[0]] + f"\n{name} = {literal}" + text[span[0]:]
            continue
        section, key, dimension = LOCATIONS[name]
        if name == "unbalance_phase" and _section_span(text, section) is None:  # an optional assumption
            degrees = math.degrees(si)
            text = (text.rstrip("\n") + f"\n\n[{section}]\nvalue = {_number(degrees)}\nunit = \"deg\"\n"
                    "range = [-180.0, 180.0]\nreason = \"the unbalance angle from the keyphasor mark, fitted by "
                    "amb-validate calibrate (the header names the recordings)\"\n")
            continue
        unit = _unit_of(doc, section, key)
        literal = _number(_file_value(si, unit, dimension, f"{section}.{key or ''}"))
        if key is None:  # an [assumed.<name>] table: its value line
            text, ok = _replace_in_section(text, section, r"^(\s*value\s*=\s*)([^#\n]*?)(\s*(#.*)?)$",
                                           lambda m: f"{m.group(1)}{literal}{m.group(3)}")
        else:  # key = { value = X, ... } on one line
            text, ok = _replace_in_section(text, section, rf"^(\s*{key}\s*=\s*\{{\s*value\s*=\s*)([^,}}]+)",
                                           lambda m: f"{m.group(1)}{literal}")
        if not ok:
            missing.append(name)
    return text, missing


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise ParameterError(f"cannot write {v!r} to TOML")


def _serialise(doc: dict) -> str:
    """A parsed parameter document written out again (tables as [name] / [name.sub], values inline)."""
    lines = []
    for section, table in doc.items():
        if not isinstance(table, dict):
            lines.append(f"{section} = {_toml_value(table)}")
            continue
        plain = {k: v for k, v in table.items() if not (isinstance(v, dict) and section in ("assumed", "ranges"))}
        nested = {k: v for k, v in table.items() if k not in plain}
        lines += ["", f"[{section}]"] + [f"{k} = {_toml_value(v)}" for k, v in plain.items()]
        for sub, entry in nested.items():
            lines += ["", f"[{section}.{sub}]"] + [f"{k} = {_toml_value(v)}" for k, v in entry.items()]
    return "\n".join(lines).lstrip("\n") + "\n"


def _set_in_doc(doc: dict, values: dict) -> None:
    for name, si in values.items():
        if name in OPTION_NAMES:
            doc.setdefault("options", {})[name] = float(si)
            continue
        section, key, dimension = LOCATIONS[name]
        table = doc
        for part in section.split("."):
            table = table.setdefault(part, {})
        entry = table if key is None else table[key]
        if name == "unbalance_phase" and "unit" not in entry:
            entry.update(unit="deg", range=[-180.0, 180.0], reason="fitted by amb-validate calibrate")
        entry["value"] = _file_value(si, str(entry.get("unit", "")), dimension, f"{section}.{key or ''}")


def calibrated_text(source_text: str, values: dict, header: list[str], *, source: str = "") -> str:
    """The calibrated parameter file (module docstring).

    Parameters
    ----------
    source_text : the input parameter file's text
    values : {fitted name: value [SI]} (``amplifier_bandwidth`` in Hz, as the option)
    header : comment lines (without ``#``) put at the top
    source : the input's name, for messages
    """
    doc = tomllib.loads(source_text)
    text, missing = _edit(source_text, doc, values)
    note = []
    if missing:  # a form the edit does not know: write the document out again
        doc = tomllib.loads(source_text)
        _set_in_doc(doc, values)
        text = _serialise(doc)
        note = [f"(written out again from the parsed {source or 'input'}: {', '.join(missing)} not in the one-line "
                "form; the input's comments are not kept)"]
    out = "".join(f"# {line}\n" if line else "#\n" for line in header + note) + "\n" + text
    _check_written(out, values, source)
    return out


def _check_written(text: str, values: dict, source: str) -> None:
    """Every fitted value reads back from ``text`` (to 1e-12 relative)."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{source}: the calibrated parameter file does not parse ({exc}); nothing written") from None
    for name, si in values.items():
        if name in OPTION_NAMES:
            got = float(doc.get("options", {}).get(name, math.nan))
        else:
            section, key, dimension = LOCATIONS[name]
            table = doc
            for part in section.split("."):
                table = table.get(part, {})
            entry = table if key is None else table.get(key, {})
            got = quantity_to_si({"value": entry.get("value"), "unit": entry.get("unit")}, dimension, key=name)
        if not math.isclose(got, si, rel_tol=1e-12, abs_tol=1e-300):
            raise ParameterError(f"{source}: the calibrated file would hold {name} = {got!r}, not {si!r}; nothing written")


__all__ = ["calibrated_text", "LOCATIONS", "OPTION_NAMES"]
