"""Uncertain inputs: the ``[uncertainty]`` section of a parameter file or a rig file (plain Python).

A validation budget (:mod:`amb_validate.vv`, ASME V&V 20) needs to know how well each input of the model
and of the measurement is known.  Each entry names one input *by the name paper.toml gives it* and says
what is known of it as a distribution, normal or uniform::

    [uncertainty]
    defaults = true                 # keep the documented defaults (amb_validate/vv/default_uncertainty.toml)

    [uncertainty.table1]
    kp = { distribution = "normal", std = { value = 1, unit = "%" }, reason = "analog PID, 1 % parts" }
    air_gap = { distribution = "uniform", half_width = { value = 10, unit = "um" } }

    [uncertainty.text]
    amplifier_gain = { distribution = "normal", std = { value = 2, unit = "%" } }

    [uncertainty.options]           # a numeric model option, by its [options] name
    some_delay = { distribution = "uniform", half_width = 1e-5 }      # a bare number is SI

    [uncertainty.measurement]
    probe_sensitivity = { distribution = "uniform", half_width = { value = 2, unit = "%" } }

Names
    ``table1.<key>``, ``table2.<key>``, ``text.<key>``, ``assumed.<key>`` (every scalar value of those
    sections; not lists, the speed, the duration or the block count), ``options.<name>`` (any numeric
    field of :class:`amb_validate.model.params.ModelOptions`, e.g. a digital controller's sample time),
    and ``measurement.probe_sensitivity`` (the probes' calibration: a relative error of every probe,
    drawn independently per probe).  Model inputs are propagated through an ensemble of simulations
    (u_input); measurement inputs enter the measurement's uncertainty (u_D).
Sizes
    ``std`` (normal: the standard deviation) or ``half_width`` (uniform: the half width; its standard
    uncertainty is half_width/√3), as a number in SI units, a quantity ``{ value, unit }`` in a unit of
    the parameter's dimension, or ``{ value, unit = "%" }`` relative to the nominal value.  Zero is
    allowed (an input stated exactly, e.g. the unbalance of a recording's own model).
``defaults = false``
    drops the documented default entries; otherwise a file's entries replace the defaults of the same
    name and add to the others.

The unbalance: naming ``table2.unbalance_eccentricity`` (and ``assumed.unbalance_phase``) states that
the rotor's unbalance is *known* (given, with its interval): only then are unbalance-dependent
quantities (1X amplitude and phase at a speed, p-p) validated.  This module parses and applies entries;
:mod:`amb_validate.vv.uncertainty` resolves which apply to a run.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from amb_validate.errors import ParameterError

#: the distributions an entry may name
DISTRIBUTIONS = ("normal", "uniform")
#: the size key each distribution takes
SIZE_KEY = {"normal": "std", "uniform": "half_width"}
#: the measurement inputs an entry may name (``measurement.<name>``), each a relative error
MEASUREMENT_INPUTS = {"probe_sensitivity": "the probes' sensitivity (calibration), per probe, relative"}
#: the sections of ``[uncertainty]``
SECTIONS = ("table1", "table2", "text", "assumed", "options", "measurement")
#: values of paper.toml that are not inputs of a matched run (what is run is set by the record or counted)
NOT_INPUTS = {"text.speed": "the speed is the record's (measured by its keyphasor)",
              "text.duration": "the duration is the record's",
              "text.blocks_per_end": "a count of blocks is not uncertain",
              "table1.mu0": "the permeability of air is a physical constant"}
_ENTRY_KEYS = {"distribution", "std", "half_width", "reason", "note"}


@dataclass(frozen=True)
class UncertainInput:
    """One uncertain input (module docstring).

    Attributes
    ----------
    name : str  ``section.key`` as paper.toml names it (``table1.kp``), or ``measurement.probe_sensitivity``
    distribution : ``"normal"`` or ``"uniform"``
    size : float  the standard deviation (normal) or half width (uniform): SI, or a fraction of the
        nominal value when ``relative``
    relative : bool  ``size`` is a fraction of the nominal value
    source : str  where the entry came from (a file, ``"default"``, an identification)
    reason : str  why the value is what it is
    """

    name: str
    distribution: str
    size: float
    relative: bool = False
    source: str = ""
    reason: str = ""

    @property
    def section(self) -> str:
        return self.name.split(".", 1)[0]

    @property
    def key(self) -> str:
        return self.name.split(".", 1)[1]

    @property
    def is_measurement(self) -> bool:
        return self.section == "measurement"

    def standard_uncertainty(self, nominal: float = 1.0) -> float:
        """The standard uncertainty [SI, or a fraction for measurement inputs]: σ (normal) or a/√3
        (uniform), times |nominal| when relative."""
        scale = abs(float(nominal)) if self.relative else 1.0
        spread = self.size if self.distribution == "normal" else self.size / math.sqrt(3.0)
        return spread * scale

    def value_at(self, u: float, nominal: float = 0.0) -> float:
        """The input at the cumulative probability ``u`` in (0, 1): ``nominal + σ Φ⁻¹(u)`` (normal) or
        ``nominal + a (2u − 1)`` (uniform), scaled by |nominal| when relative [SI]."""
        from scipy.stats import norm

        scale = abs(float(nominal)) if self.relative else 1.0
        if self.distribution == "normal":
            offset = self.size * float(norm.ppf(u))
        else:
            offset = self.size * (2.0 * float(u) - 1.0)
        return float(nominal) + offset * scale

    def describe(self) -> str:
        """One phrase: ``table1.kp normal σ = 1 %``."""
        symbol = "σ" if self.distribution == "normal" else "±"
        size = f"{100 * self.size:g} %" if self.relative else f"{self.size:g} (SI)"
        return f"{self.name} {self.distribution} {symbol} {size}"

    def to_dict(self) -> dict:
        return {"name": self.name, "distribution": self.distribution, SIZE_KEY[self.distribution]: self.size,
                "relative": self.relative, "standard_uncertainty": self.standard_uncertainty(1.0) if self.relative
                else self.standard_uncertainty(), "source": self.source, "reason": self.reason}


def parse_uncertainty(table, source: str, *, error=ParameterError) -> tuple[bool, tuple[UncertainInput, ...]]:
    """The ``[uncertainty]`` table of a file: (keep the defaults, entries).  Every problem is one line
    naming the file and the key (``error``: the file kind's error class)."""
    if not isinstance(table, dict):
        raise error(f"{source}: [uncertainty] must be a table of [uncertainty.<section>] tables")
    keep = table.get("defaults", True)
    if not isinstance(keep, bool):
        raise error(f"{source}: uncertainty.defaults must be true or false, got {keep!r}")
    unknown = sorted(set(table) - set(SECTIONS) - {"defaults"})
    if unknown:
        raise error(f"{source}: unknown key(s) {', '.join(f'uncertainty.{u}' for u in unknown)}; [uncertainty] "
                    f"has defaults and the sections {', '.join(SECTIONS)}")
    entries = []
    for section in SECTIONS:
        sub = table.get(section, {})
        if not isinstance(sub, dict):
            raise error(f"{source}: [uncertainty.{section}] must be a table of entries")
        for key, entry in sub.items():
            entries.append(parse_entry(f"{section}.{key}", entry, source, error=error))
    return keep, tuple(entries)


def parse_entry(name: str, entry, source: str, *, error=ParameterError) -> UncertainInput:
    """One entry ``{ distribution = ..., std | half_width = ..., reason = ... }`` (module docstring)."""
    where = f"{source}: uncertainty.{name}"
    dimension = input_dimension(name, where, error=error)
    if not isinstance(entry, dict):
        raise error(f"{where}: expected {{ distribution = \"normal\", std = ... }} or {{ distribution = "
                    f"\"uniform\", half_width = ... }}, got {entry!r}")
    unknown = sorted(set(entry) - _ENTRY_KEYS)
    if unknown:
        raise error(f"{where}: unknown key(s) {', '.join(unknown)}; an entry takes {', '.join(sorted(_ENTRY_KEYS))}")
    dist = entry.get("distribution")
    if dist not in DISTRIBUTIONS:
        raise error(f"{where}: distribution must be one of {', '.join(map(repr, DISTRIBUTIONS))}, got {dist!r}")
    size_key = SIZE_KEY[dist]
    other = SIZE_KEY["uniform" if dist == "normal" else "normal"]
    if other in entry:
        raise error(f"{where}: a {dist} distribution takes {size_key}, not {other}")
    if size_key not in entry:
        raise error(f"{where}: missing {size_key} (the {dist} distribution's size)")
    size, relative = _size(entry[size_key], dimension, f"{where}.{size_key}", source, error)
    if name.startswith("measurement.") and not relative:
        raise error(f"{where}.{size_key}: a measurement input is a relative error: write {{ value = ..., unit = \"%\" }}")
    for text_key in ("reason", "note"):
        if text_key in entry and not isinstance(entry[text_key], str):
            raise error(f"{where}.{text_key}: must be a string")
    return UncertainInput(name=name, distribution=dist, size=size, relative=relative, source=source,
                          reason=str(entry.get("reason") or entry.get("note") or ""))


def _size(value, dimension, where, source, error) -> tuple[float, bool]:
    """(size, relative) of a ``std``/``half_width``: a number (SI), ``{value, unit}`` or ``{value, unit = "%"}``."""
    from amb_validate.units import quantity_to_si

    if isinstance(value, dict) and str(value.get("unit", "")).strip() == "%":
        extra = sorted(set(value) - {"value", "unit"})
        if extra:
            raise error(f"{where}: unknown key(s) {', '.join(extra)} in the quantity")
        number = value.get("value")
        relative = True
        number = _number(number, where, error) / 100.0
    elif isinstance(value, dict):
        if dimension is None:
            raise error(f"{where}: give a model option's uncertainty as a number in SI units or in % of its value")
        try:
            number = quantity_to_si(value, dimension, key=where, source="")
        except ParameterError as exc:
            raise error(str(exc)) from None
        relative = False
    else:
        number, relative = _number(value, where, error), False
    if not number >= 0:
        raise error(f"{where}: must be >= 0, got {number!r}")
    return number, relative


def _number(value, where, error) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
        raise error(f"{where}: {value!r} is not a finite number")
    return float(value)


def input_dimension(name: str, where: str = "", *, error=ParameterError) -> str | None:
    """The dimension of input ``name`` (``"length"``, ...; None for model options and measurement
    inputs, whose sizes are SI numbers or relative); unknown names are an error naming the known ones."""
    from amb_validate.model import param_names as P
    from amb_validate.model.options import ModelOptions

    where = where or name
    section, _, key = name.partition(".")
    if name in NOT_INPUTS:
        raise error(f"{where}: {name} is not an uncertain input of a matched run ({NOT_INPUTS[name]})")
    if section == "measurement":
        if key not in MEASUREMENT_INPUTS:
            raise error(f"{where}: unknown measurement input {key!r}; known: {', '.join(MEASUREMENT_INPUTS)}")
        return None
    if section == "options":
        fields = {f.name: f for f in dataclasses.fields(ModelOptions)}
        if key not in fields:
            raise error(f"{where}: unknown model option {key!r}; known: {', '.join(sorted(fields))}")
        default = getattr(ModelOptions(), key)
        if isinstance(default, bool) or not isinstance(default, (int, float)):
            raise error(f"{where}: model option {key} is not a number (it takes {default!r}): only numeric options "
                        "can be uncertain")
        return None
    dims = {"table1": P._TABLE1, "table2": P._TABLE2, "text": P._TEXT,
            "assumed": {**P._ASSUMED, **{k: d for k, (d, _) in P._ASSUMED_OPTIONAL.items()}}}
    if section not in dims:
        raise error(f"{where}: unknown section {section!r}; an input is named table1.<key>, table2.<key>, text.<key>, "
                    "assumed.<key>, options.<name> or measurement.<name>")
    if key not in dims[section]:
        raise error(f"{where}: paper.toml has no {name}; [{section}] has {', '.join(dims[section])}")
    if section == "assumed" and key in P._ASSUMED_LISTS:
        raise error(f"{where}: {name} is a list, not one number (name a scalar input)")
    return dims[section][key]


def _field_path(name: str) -> str:
    """The Params path of a model input (``"amb.kp"``, ``"-rotor.gravity[0]"``, ``"air_gap_readings.table1"``,
    ``"options.<name>"``)."""
    from amb_validate.model import param_names as P

    section, _, key = name.partition(".")
    if section == "options":
        return f"options.{key}"
    if section == "assumed":
        return P._ASSUMED_FIELDS[key]
    return P._RANGE_FIELDS[section][key]


def nominal_value(params, name: str) -> float:
    """The value of model input ``name`` in ``params`` [SI] (the active air-gap reading for ``*.air_gap``)."""
    path = _field_path(name)
    if path.startswith("air_gap_readings."):
        reading = path.split(".", 1)[1]
        if params.options.air_gap == reading:
            return float(params.amb.air_gap)
        return float(dict(params.air_gap_readings).get(reading, math.nan))
    if path.startswith("options."):
        return float(getattr(params.options, path.split(".", 1)[1]))
    sign = -1.0 if path.startswith("-") else 1.0
    path = path.lstrip("-")
    index = None
    if path.endswith("]"):
        path, index = path[:-1].split("[")
        index = int(index)
    obj = params
    for part in path.split("."):
        obj = getattr(obj, part)
    return sign * float(obj if index is None else obj[index])


def is_active(params, name: str) -> bool:
    """False for an input the run does not use: the air-gap reading the ``air_gap`` option does not select."""
    path = _field_path(name)
    if path.startswith("air_gap_readings."):
        return params.options.air_gap == path.split(".", 1)[1]
    return True


def replace_changes(params, values: dict) -> dict:
    """``Params.replace`` keyword arguments that set the model inputs ``values`` (``{name: SI value}``),
    tuple components (gravity) merged; inactive readings are left out."""
    changes: dict = {}
    tuples: dict = {}
    for name, value in values.items():
        path = _field_path(name)
        if path.startswith("air_gap_readings."):
            reading = path.split(".", 1)[1]
            if params.options.air_gap == reading:
                changes["amb__air_gap"] = float(value)
                readings = dict(tuples.get("air_gap_readings", params.air_gap_readings))
                readings[reading] = float(value)
                tuples["air_gap_readings"] = tuple(readings.items())
            continue
        if path.startswith("options."):
            changes[f"options__{path.split('.', 1)[1]}"] = value
            continue
        sign = -1.0 if path.startswith("-") else 1.0
        path = path.lstrip("-")
        if path.endswith("]"):
            path, index = path[:-1].split("[")
            head, field = path.split(".")
            key = f"{head}__{field}"
            current = list(tuples.get(key, getattr(getattr(params, head), field)))
            current[int(index)] = sign * float(value)
            tuples[key] = tuple(current)
            continue
        head, _, field = path.partition(".")
        changes[f"{head}__{field}" if field else head] = float(value)
    for key, value in tuples.items():
        changes[key] = value
    return changes


__all__ = ["UncertainInput", "parse_uncertainty", "parse_entry", "input_dimension", "nominal_value",
           "replace_changes", "is_active", "DISTRIBUTIONS", "MEASUREMENT_INPUTS", "SECTIONS"]
