"""Volts to shaft displacement: rig description files, probe rotation and channel quality flags.

Rig file
--------
A TOML file (see ``data/rigs/example_rig.toml``, fully commented) maps the recording's channels to
displacement probes and names the keyphasor channel and the DAQ's input range.  :func:`load_rig` reads it
into a frozen :class:`Rig` (SI units inside) and refuses anything ambiguous with a one-line
:class:`~amb_validate.errors.RigError` naming the file and the key.

Sign convention
---------------
Every probe has a direction ``u = (cos θ, sin θ)`` in the rotor frame, ``θ`` measured from the rotor
+x axis towards +y.  Its reading is the projection of the shaft displacement ``r = (x, y)`` on ``u``::

    d = sign * (V - V_zero_gap) / sensitivity = u · r          [m]

``sign = +1`` means the probe voltage *rises* when the shaft moves along ``+u``.  An eddy-current probe's
output rises with the gap, so a probe mounted on the +x side of the shaft (the gap closes as the shaft
moves to +x) is either ``θ = 0°, sign = -1`` or, equivalently, ``θ = 180°, sign = +1``.

Rotation into the rotor frame
-----------------------------
Each plane carries two probes (slots ``x`` and ``y``) at angles ``θ1``, ``θ2``.  Stacking the two
projections gives ``U r = d`` with ``U = [[cos θ1, sin θ1], [cos θ2, sin θ2]]``; the shaft position is
``r = U⁻¹ d``, exact for any non-parallel pair (``det U = sin(θ2 - θ1)``), orthogonal or not.  Probes at
±45° (the paper's sensors sit at 45° to gravity) or at 45°/135° are both handled.  Because a pair that is
far from orthogonal amplifies noise (by ``1/|sin(θ2-θ1)|``) and is more often a typo than a design, the rig
file must opt in to it with ``max_non_orthogonality``.

Quality flags
-------------
Per channel (see :func:`channel_flags`): ``nan``; ``clipped`` (at/beyond the DAQ input range, or at the
extreme int16 codes when the channel's NI linear scaling is known or raw codes are given); ``saturated``
(flat runs at the channel's own extremes, e.g. a probe driver hitting its rail); ``constant`` (a dead
channel); ``outside_linear_range``
(probe output outside the probe's linear range).  They are stored as JSON in
``Dataset.attrs["quality_flags"]`` and each non-zero flag is warned with a one-line
:class:`~amb_validate.errors.DataQualityWarning`.  NaNs stay NaN in the output.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import tomllib
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from amb_validate import speed as _speed
from amb_validate.errors import ChannelError, DataQualityWarning, InputError, ParameterError, RigError
from amb_validate.units import quantity_to_si, to_si

__all__ = [
    "Probe",
    "Keyphasor",
    "Daq",
    "Rig",
    "load_rig",
    "to_displacement",
    "read_displacement",
    "quality_flags",
    "channel_flags",
    "speed_from_metadata",
    "file_info",
    "PLANES",
    "AXES",
]

PLANES = ("left", "right")
AXES = ("x", "y")

#: NI-9215: ±10.4 V input range, 16-bit converter
DEFAULT_INPUT_RANGE = 10.4
DEFAULT_ADC_BITS = 16
#: a run of at least this many identical samples at a channel's own max or min counts as saturation.
#: A clean quantised sine sits in its top code for about N_rev/π·sqrt(2/A) samples (N_rev samples per
#: revolution, A amplitude in codes): ~4 samples at 500 samples/rev and 1 V on the NI-9215, so 20 leaves
#: a wide margin for real signals while a railed driver stays flat for thousands of samples.
DEFAULT_FLAT_RUN_SAMPLES = 20
#: default bound on |90° - angle between the two probes of a plane|
DEFAULT_MAX_NON_ORTHOGONALITY_DEG = 1.0
#: below this |sin(θ2 - θ1)| the pair is parallel and the plane cannot be resolved
_PARALLEL_SIN = 1e-6


# --- rig description -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Probe:
    """One displacement probe (SI units).

    Attributes
    ----------
    channel : str
        Raw channel name, e.g. ``"Displacement/left_x"``.
    plane, axis : str
        Slot: plane ``"left"|"right"``, axis ``"x"|"y"`` (which probe of the pair).
    angle : float
        Direction θ of the probe from the rotor +x axis towards +y [rad].
    sensitivity : float or None
        [V/m] (20 mV/µm = 2e4 V/m); None for a *displacement channel*: one the acquisition already
        scaled to a length (a DAQmx custom scale logging µm or mm), which needs no sensitivity.
    zero_gap_voltage : float
        Probe output with the shaft centred [V] (0 and unused for a displacement channel).
    sign : int
        +1 if the reading rises as the shaft moves along the probe direction, -1 otherwise.
    linear_range : tuple of float or None
        Reading window ``(low, high)`` inside which the probe is linear: probe output [V], or for a
        displacement channel its reading [m].
    zero_offset : float
        Displacement channels only: the reading with the shaft centred [m] (e.g. the gap a custom scale
        logs), 0 by default.
    unit : str
        The unit of the channel's values when the file does not say ("" = as the file says).
    """

    channel: str
    plane: str
    axis: str
    angle: float
    sensitivity: float | None
    zero_gap_voltage: float
    sign: int
    linear_range: tuple[float, float] | None = None
    zero_offset: float = 0.0
    unit: str = ""

    @property
    def direction(self) -> tuple[float, float]:
        """Unit vector u = (cos θ, sin θ) of the probe in the rotor frame."""
        return (math.cos(self.angle), math.sin(self.angle))

    @property
    def is_displacement(self) -> bool:
        """True for a channel already in a length unit (no sensitivity)."""
        return self.sensitivity is None

    def to_metres(self, volts: np.ndarray) -> np.ndarray:
        """Displacement along the probe direction [m] from probe output ``volts`` [V] (volts probes), or
        from the reading [m] of a displacement channel."""
        if self.is_displacement:
            return self.sign * (np.asarray(volts, dtype=float) - self.zero_offset)
        return (self.sign / self.sensitivity) * (np.asarray(volts, dtype=float) - self.zero_gap_voltage)


@dataclass(frozen=True)
class Keyphasor:
    """Once-per-revolution channel and its trigger settings (``None`` = automatic)."""

    channel: str
    threshold: float | None = None  # [V]
    hysteresis: float | None = None  # [V]
    edge: str = "rising"
    min_interval: float | None = None  # [s]


@dataclass(frozen=True)
class Daq:
    """Acquisition board: symmetric input range ±``input_range`` [V], converter resolution."""

    model: str = "NI-9215"
    input_range: float = DEFAULT_INPUT_RANGE
    adc_bits: int = DEFAULT_ADC_BITS
    flat_run_samples: int = DEFAULT_FLAT_RUN_SAMPLES

    @property
    def lsb(self) -> float:
        """One converter step [V]."""
        return 2.0 * self.input_range / 2.0**self.adc_bits


@dataclass(frozen=True)
class Rig:
    """A rig description: probes, keyphasor, DAQ (SI units); see :func:`load_rig`."""

    probes: tuple[Probe, ...]
    daq: Daq = Daq()
    keyphasor: Keyphasor | None = None
    name: str = ""
    path: str = ""
    sha256: str = ""
    max_non_orthogonality: float = math.radians(DEFAULT_MAX_NON_ORTHOGONALITY_DEG)  # [rad]
    #: radial air gap of the bearings [m], for the ``beyond_air_gap`` plausibility flag (None: the
    #: bundled model's, :func:`default_air_gap`)
    air_gap: float | None = None
    #: where the rig came from, for the user: a rig file, the recording's properties, channel names
    source: str = ""

    def __post_init__(self):
        # load_rig checks all of this with file/key names; a Rig built in code gets the essentials
        where = self.path or "<rig>"
        slots = [(p.plane, p.axis) for p in self.probes]
        if not self.probes or len(set(slots)) != len(slots):
            raise RigError(f"{where}: a rig needs probes in distinct (plane, axis) slots, got {slots}")
        for plane in {p.plane for p in self.probes}:
            if plane not in PLANES or {(plane, "x"), (plane, "y")} - set(slots):
                raise RigError(f"{where}: plane {plane!r} needs one 'x' and one 'y' probe (planes: {', '.join(PLANES)})")
            if abs(math.sin(self.probe(plane, "y").angle - self.probe(plane, "x").angle)) < _PARALLEL_SIN:
                raise RigError(f"{where}: plane {plane!r}: the two probes are parallel")

    @property
    def label(self) -> str:
        """How error messages name the rig: its file, or where it came from."""
        return self.path or self.source or "<rig>"

    @property
    def planes(self) -> tuple[str, ...]:
        """Planes carrying probes, in the order of :data:`PLANES`."""
        present = {p.plane for p in self.probes}
        return tuple(p for p in PLANES if p in present)

    def probe(self, plane: str, axis: str) -> Probe:
        """The probe in slot (plane, axis)."""
        for p in self.probes:
            if p.plane == plane and p.axis == axis:
                return p
        raise KeyError((plane, axis))

    def inverse_projection(self, plane: str) -> np.ndarray:
        """2×2 matrix M with (x, y) = M @ (d_x_probe, d_y_probe) for ``plane`` (see module docstring)."""
        return _inverse_projection(self.probe(plane, "x").angle, self.probe(plane, "y").angle)

    @property
    def channels(self) -> tuple[str, ...]:
        """Every channel the rig names (probes, then keyphasor)."""
        names = tuple(p.channel for p in self.probes)
        return names + ((self.keyphasor.channel,) if self.keyphasor else ())

    def to_json(self) -> str:
        """Calibration provenance as a JSON string (rig file path, sha256, per-probe constants in SI)."""
        probes = [
            {
                "channel": p.channel,
                "plane": p.plane,
                "axis": p.axis,
                "angle_rad": p.angle,
                "angle_deg": math.degrees(p.angle),
                "sensitivity_V_per_m": p.sensitivity,
                "zero_gap_voltage_V": p.zero_gap_voltage,
                "sign": p.sign,
                ("linear_range_m" if p.is_displacement else "linear_range_V"):
                    list(p.linear_range) if p.linear_range else None,
                **({"displacement_channel": True, "zero_offset_m": p.zero_offset} if p.is_displacement else {}),
                **({"unit": p.unit} if p.unit else {}),
            }
            for p in self.probes
        ]
        doc = {
            "rig_file": self.path,
            "rig_sha256": self.sha256,
            "rig_name": self.name,
            "rig_source": self.source or self.path,
            "air_gap_m": self.air_gap,
            "daq": dataclasses.asdict(self.daq),
            "probes": probes,
            "keyphasor": dataclasses.asdict(self.keyphasor) if self.keyphasor else None,
            "convention": ("d = sign*(V - zero_gap_voltage)/sensitivity = (cos angle, sin angle).(x, y); "
                           "displacement channels: d = sign*(reading - zero_offset)"),
        }
        return json.dumps(doc, sort_keys=True)


def _inverse_projection(theta_x: float, theta_y: float) -> np.ndarray:
    """Inverse of U = [[cos θx, sin θx], [cos θy, sin θy]]; entries at round-off level set to exactly 0.

    The snapping keeps a NaN in one probe from leaking into the other axis when the probes lie on the
    rotor axes (cos 90° is 6e-17, not 0, in floating point).
    """
    det = math.sin(theta_y - theta_x)
    inv = np.array(
        [[math.sin(theta_y), -math.sin(theta_x)], [-math.cos(theta_y), math.cos(theta_x)]]
    ) / det
    inv[np.abs(inv) < 1e-14 * np.abs(inv).max()] = 0.0
    return inv


_TOP_KEYS = {"name", "description", "daq", "keyphasor", "probe", "max_non_orthogonality", "air_gap", "draft"}
_PROBE_KEYS = {"channel", "plane", "axis", "angle", "sensitivity", "zero_gap_voltage", "sign", "linear_range", "note",
               "zero_offset", "unit"}
_DAQ_KEYS = {"model", "input_range", "adc_bits", "flat_run_samples", "note"}
_KEYPHASOR_KEYS = {"channel", "threshold", "hysteresis", "edge", "min_interval", "note"}


class _RigReader:
    """Reads one rig file; every error names the file and the key (e.g. ``probe[2].sensitivity``)."""

    def __init__(self, path: Path, where: str | None = None):
        self.path = path
        self.where = str(path) if where is None else where

    def fail(self, key: str, problem: str):
        raise RigError(f"{self.where}: {key}: {problem}")

    def check_keys(self, table, allowed: set[str], key: str):
        if not isinstance(table, dict):
            self.fail(key, f"expected a table, got {table!r}")
        unknown = sorted(set(table) - allowed)
        if unknown:
            self.fail(key, f"unknown key(s) {', '.join(unknown)}; allowed: {', '.join(sorted(allowed))}")

    def quantity(self, table, name: str, dimension: str, key: str, *, required: bool, default=None):
        if name not in table:
            if required:
                self.fail(f"{key}.{name}" if key else name, "missing (required)")
            return default
        try:
            return quantity_to_si(table[name], dimension, key=f"{key}.{name}" if key else name, source=self.where)
        except ParameterError as exc:  # units.py speaks of parameters; here it is the rig file
            raise RigError(str(exc)) from None

    def string(self, table, name: str, key: str, *, required: bool, default=None):
        if name not in table:
            if required:
                self.fail(f"{key}.{name}", "missing (required)")
            return default
        value = table[name]
        if not isinstance(value, str) or not value:
            self.fail(f"{key}.{name}", f"expected a non-empty string, got {value!r}")
        return value

    def integer(self, table, name: str, key: str, *, default: int, minimum: int, maximum: int | None = None):
        value = table.get(name, default)
        if (isinstance(value, bool) or not isinstance(value, int) or value < minimum
                or (maximum is not None and value > maximum)):
            allowed = f">= {minimum}" if maximum is None else f"in {minimum}..{maximum}"
            self.fail(f"{key}.{name}" if key else name, f"expected an integer {allowed}, got {value!r}")
        return value

    # --- sections ---

    def daq(self, table) -> Daq:
        self.check_keys(table, _DAQ_KEYS, "daq")
        input_range = self.quantity(table, "input_range", "voltage", "daq", required=False, default=DEFAULT_INPUT_RANGE)
        if input_range <= 0:
            self.fail("daq.input_range", f"must be > 0 (the symmetric range ±value), got {input_range!r} V")
        return Daq(
            model=self.string(table, "model", "daq", required=False, default="NI-9215"),
            input_range=input_range,
            # DAQmx stores codes as at most 32-bit integers; 2.0**bits overflows long before 1024
            adc_bits=self.integer(table, "adc_bits", "daq", default=DEFAULT_ADC_BITS, minimum=2, maximum=32),
            flat_run_samples=self.integer(table, "flat_run_samples", "daq", default=DEFAULT_FLAT_RUN_SAMPLES, minimum=2),
        )

    def keyphasor(self, table) -> Keyphasor:
        self.check_keys(table, _KEYPHASOR_KEYS, "keyphasor")
        edge = self.string(table, "edge", "keyphasor", required=False, default="rising")
        if edge not in ("rising", "falling"):
            self.fail("keyphasor.edge", f"must be 'rising' or 'falling', got {edge!r}")
        hysteresis = self.quantity(table, "hysteresis", "voltage", "keyphasor", required=False)
        if hysteresis is not None and hysteresis < 0:
            self.fail("keyphasor.hysteresis", f"must be >= 0, got {hysteresis!r} V")
        min_interval = self.quantity(table, "min_interval", "time", "keyphasor", required=False)
        if min_interval is not None and min_interval < 0:
            self.fail("keyphasor.min_interval", f"must be >= 0, got {min_interval!r} s")
        return Keyphasor(
            channel=self.string(table, "channel", "keyphasor", required=True),
            threshold=self.quantity(table, "threshold", "voltage", "keyphasor", required=False),
            hysteresis=hysteresis,
            edge=edge,
            min_interval=min_interval,
        )

    def probe(self, table, index: int) -> Probe:
        key = f"probe[{index}]"
        self.check_keys(table, _PROBE_KEYS, key)
        channel = self.string(table, "channel", key, required=True)
        plane = self.string(table, "plane", key, required=True)
        if plane not in PLANES:
            self.fail(f"{key}.plane", f"unknown plane {plane!r}; expected one of {', '.join(PLANES)}")
        axis = self.string(table, "axis", key, required=True)
        if axis not in AXES:
            self.fail(f"{key}.axis", f"unknown axis {axis!r}; expected one of {', '.join(AXES)}")
        default_angle = 0.0 if axis == "x" else math.pi / 2
        angle = self.quantity(table, "angle", "angle", key, required=False, default=default_angle)
        unit = self.string(table, "unit", key, required=False, default="")
        unit_dimension = _dimension(unit) if unit else None
        if unit and unit_dimension not in ("voltage", "length"):
            self.fail(f"{key}.unit", f"must be a voltage (V, mV) or a length (um, mm, m), got {unit!r}")
        if "sensitivity" in table or unit_dimension == "voltage":
            sensitivity = self.quantity(table, "sensitivity", "sensitivity", key, required=True)
            if sensitivity <= 0:
                self.fail(f"{key}.sensitivity", f"must be > 0 (use sign for the direction), got {sensitivity!r} V/m")
            if unit_dimension == "length":
                self.fail(f"{key}.unit", f"{unit!r} is a length: a displacement channel takes no sensitivity")
            if "zero_offset" in table:
                self.fail(f"{key}.zero_offset", "is for displacement channels (no sensitivity); a volts probe "
                          "takes zero_gap_voltage")
            zero_gap = self.quantity(table, "zero_gap_voltage", "voltage", key, required=True)
            zero_offset = 0.0
        else:  # a displacement channel (already scaled to a length by the acquisition)
            if "zero_gap_voltage" in table:
                self.fail(f"{key}.zero_gap_voltage", "a probe without sensitivity is a displacement channel "
                          "(already in a length unit); give its centred reading as zero_offset, or add the "
                          "sensitivity if the channel is in volts")
            sensitivity, zero_gap = None, 0.0
            zero_offset = self.quantity(table, "zero_offset", "length", key, required=False, default=0.0)
        if "sign" not in table:
            self.fail(f"{key}.sign", "missing (required): +1 if the reading rises as the shaft moves along the probe direction, else -1")
        sign = table["sign"]
        if isinstance(sign, bool) or not isinstance(sign, int) or sign not in (1, -1):  # 1.0: a typo, not a sign
            self.fail(f"{key}.sign", f"must be +1 or -1, got {sign!r}")
        probe = Probe(channel, plane, axis, angle, sensitivity, zero_gap, int(sign), zero_offset=zero_offset,
                      unit=unit)
        if "linear_range" in table:
            probe = dataclasses.replace(probe, linear_range=self.linear_range(table["linear_range"], probe, key))
        return probe

    def linear_range(self, table, probe: Probe, key: str) -> tuple[float, float]:
        """``{ min = ..., max = ..., unit = "V" }`` (probe output) or a length unit (displacement along u)."""
        key = f"{key}.linear_range"
        if not isinstance(table, dict) or set(table) != {"min", "max", "unit"}:
            self.fail(key, f'expected {{ min = ..., max = ..., unit = "um" or "V" }}, got {table!r}')
        unit = table["unit"]
        try:
            dimension = "voltage" if _is_voltage(unit) else "length"
            lo = to_si(table["min"], unit, dimension, key=f"{key}.min", source=self.where)
            hi = to_si(table["max"], unit, dimension, key=f"{key}.max", source=self.where)
        except ParameterError as exc:
            raise RigError(str(exc)) from None
        if not lo < hi:
            self.fail(key, f"min must be < max, got min={table['min']!r}, max={table['max']!r}")
        if probe.is_displacement:  # displacement along u -> the channel's reading [m]
            if dimension == "voltage":
                self.fail(key, "a displacement channel (no sensitivity) takes its linear range in a length unit")
            lo, hi = sorted((probe.zero_offset + probe.sign * d) for d in (lo, hi))
        elif dimension == "length":  # displacement window -> probe output window
            v = sorted((probe.zero_gap_voltage + probe.sign * probe.sensitivity * d) for d in (lo, hi))
            lo, hi = v
        return (float(lo), float(hi))

    def planes(self, probes: list[Probe], max_non_orth: float) -> None:
        seen: dict[tuple[str, str], int] = {}
        channels: dict[str, int] = {}
        for i, p in enumerate(probes):
            if (p.plane, p.axis) in seen:
                self.fail(f"probe[{i}]", f"plane {p.plane!r} axis {p.axis!r} is already taken by probe[{seen[p.plane, p.axis]}]")
            if p.channel in channels:
                self.fail(f"probe[{i}].channel", f"channel {p.channel!r} is already used by probe[{channels[p.channel]}]")
            seen[p.plane, p.axis] = i
            channels[p.channel] = i
        for plane in PLANES:
            slots = [a for a in AXES if (plane, a) in seen]
            if not slots:
                continue
            if len(slots) == 1:
                self.fail(f"probe[{seen[plane, slots[0]]}]", f"plane {plane!r} has only a {slots[0]!r} probe; a plane needs two probes (x and y)")
            ix, iy = seen[plane, "x"], seen[plane, "y"]
            delta = probes[iy].angle - probes[ix].angle
            if abs(math.sin(delta)) < _PARALLEL_SIN:
                self.fail(f"probe[{iy}].angle", f"plane {plane!r}: probes {probes[ix].channel!r} and {probes[iy].channel!r} are parallel ({math.degrees(probes[ix].angle):g}° and {math.degrees(probes[iy].angle):g}°)")
            off = math.asin(min(1.0, abs(math.cos(delta))))
            if off > max_non_orth:
                self.fail(
                    f"probe[{iy}].angle",
                    f"plane {plane!r}: probes at {math.degrees(probes[ix].angle):g}° and {math.degrees(probes[iy].angle):g}° "
                    f"are {math.degrees(off):.3g}° from orthogonal (allowed {math.degrees(max_non_orth):.3g}°; "
                    "set max_non_orthogonality if the rig is built that way)",
                )

    def read(self) -> Rig:
        try:
            raw_bytes = self.path.read_bytes()
        except FileNotFoundError:
            raise RigError(f"{self.where}: rig file not found") from None
        except IsADirectoryError:
            raise RigError(f"{self.where}: is a directory, expected a rig file (TOML)") from None
        except OSError as exc:
            raise RigError(f"{self.where}: cannot read rig file: {exc.strerror}") from None
        return self.parse(raw_bytes)

    def parse(self, raw_bytes: bytes) -> Rig:
        try:
            doc = tomllib.loads(raw_bytes.decode("utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise RigError(f"{self.where}: not a valid TOML file: {' '.join(str(exc).split())}") from None
        self.check_keys(doc, _TOP_KEYS, "(top level)")
        if doc.get("draft", False) is not False:
            self.fail("draft", "this rig file is a draft (made by `amb-validate rig init`): check every value "
                      "marked EDIT against your rig, then delete the line `draft = true`")
        max_non_orth = self.quantity(doc, "max_non_orthogonality", "angle", "", required=False,
                                     default=math.radians(DEFAULT_MAX_NON_ORTHOGONALITY_DEG))
        if not 0 <= max_non_orth < math.pi / 2:
            self.fail("max_non_orthogonality", "must be in [0°, 90°)")
        probe_tables = doc.get("probe")
        if not probe_tables:
            self.fail("probe", "missing (required): at least one [[probe]] pair")
        if not isinstance(probe_tables, list):
            self.fail("probe", "write the probes as an array of tables: [[probe]]")
        probes = [self.probe(t, i) for i, t in enumerate(probe_tables)]
        self.planes(probes, max_non_orth)
        keyphasor = self.keyphasor(doc["keyphasor"]) if "keyphasor" in doc else None
        if keyphasor and keyphasor.channel in {p.channel for p in probes}:
            self.fail("keyphasor.channel", f"channel {keyphasor.channel!r} is also a probe channel")
        name = doc.get("name", "")
        if not isinstance(name, str):
            self.fail("name", f"expected a string, got {name!r}")
        air_gap = self.quantity(doc, "air_gap", "length", "", required=False)
        if air_gap is not None and not air_gap > 0:
            self.fail("air_gap", f"must be > 0, got {air_gap!r} m")
        return Rig(
            probes=tuple(probes),
            daq=self.daq(doc.get("daq", {})),
            keyphasor=keyphasor,
            name=name,
            path=str(self.path),
            sha256=hashlib.sha256(raw_bytes).hexdigest(),
            max_non_orthogonality=max_non_orth,
            air_gap=air_gap,
            source=self.where,
        )


def _is_voltage(unit) -> bool:
    return _dimension(unit) == "voltage"


def _dimension(unit) -> str | None:
    """Dimension name of a unit string (``"length"``, ``"voltage"``, ...), None if unknown."""
    from amb_validate.units import dimension_of

    try:
        return dimension_of(unit)
    except ParameterError:
        return None


def rig_from_toml(text: str, *, where: str) -> Rig:
    """A rig from the text of a rig file (e.g. a recording's ``rig_toml`` property); errors name ``where``."""
    reader = _RigReader(Path(where), where=where)
    rig = reader.parse(text.encode("utf-8"))
    return dataclasses.replace(rig, path="")


def load_rig(path) -> Rig:
    """Read a rig description file (TOML).

    Parameters
    ----------
    path : str or Path
        The rig file (see ``data/rigs/example_rig.toml`` for every key).

    Returns
    -------
    Rig
        Frozen, SI units inside; ``Rig.path`` is the absolute path and ``Rig.sha256`` the file's hash.

    Raises
    ------
    RigError
        One line naming the file and the key: missing keys, wrong units, unknown plane/axis, two probes
        in one slot, a plane with one probe, a parallel or (beyond ``max_non_orthogonality``)
        non-orthogonal pair, bad sign, bad linear range, unknown keys.
    """
    return _RigReader(Path(path).expanduser().resolve()).read()


def _named(raw: xr.Dataset, rig: Rig | None, extra=()) -> xr.Dataset:
    """``raw`` under the names the rig file gives its channels, the other channels under their names in
    the file (``"Displacement/left_x"``, not the netCDF-safe ``"Displacement.left_x"``): a view, no copy.
    A rig may name a channel either way (:func:`amb_validate.io.find_channel`)."""
    from amb_validate.io.names import with_original_names

    return with_original_names(raw, tuple(rig.channels if rig else ()) + tuple(extra))


# --- quality flags ---------------------------------------------------------------------------------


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


def _numeric_channels(raw: xr.Dataset) -> list[str]:
    return [n for n in raw.data_vars if np.issubdtype(raw[n].dtype, np.number) and raw[n].ndim == 1]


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


# --- speed from metadata ---------------------------------------------------------------------------

_SPEED_KEYS = ("speed_rpm", "rpm")


def speed_from_metadata(raw: xr.Dataset) -> float | None:
    """Shaft speed [r/min] from a ``speed_rpm`` or ``rpm`` property of the file (file or group level).

    Returns None if there is none; warns (DataQualityWarning) and returns None if it is not a positive
    number.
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
                return rpm
            warnings.warn(f"{source}: property {key!r} = {value!r} is not a positive speed [r/min]; ignored",
                          DataQualityWarning, stacklevel=2)
    return None


# --- to_displacement -------------------------------------------------------------------------------


def _check_channels(raw: xr.Dataset, rig: Rig, source: str) -> None:
    missing = [c for c in rig.channels if c not in raw.data_vars]
    status = str(raw.attrs.get("file_status", ""))
    if missing and status.startswith("truncated"):
        # the reader names the channels a truncated file lost: say so instead of "absent"
        lost = [m for m in missing if repr(m) in status]
        if lost:
            raise ChannelError(f"{source}: the file is truncated and channel(s) {', '.join(map(repr, lost))} "
                               f"of rig {rig.label} lost all their samples; nothing to calibrate")
    if missing:
        present = ", ".join(repr(n) for n in raw.data_vars) or "none"
        raise ChannelError(
            f"{source}: rig {rig.label} names channel(s) absent from the file: "
            f"{', '.join(repr(m) for m in missing)}; the file has: {present}"
        )


def _channel_unit(raw: xr.Dataset, probe: Probe, rig: Rig, source: str) -> tuple[str, str, float]:
    """(unit, dimension, factor) of a probe's channel: ``"voltage"`` with V per channel unit, or
    ``"length"`` (a displacement channel, e.g. a DAQmx custom scale in µm) with m per channel unit.

    The unit is the file's (``units`` attr), else the rig's ``unit`` for the probe, else volts for a
    probe with a sensitivity.  A file and a rig that disagree, a unit that is neither, a volts channel
    without a sensitivity and a length channel with one are refused (a silently wrong displacement
    otherwise).
    """
    from amb_validate.units import normalise_unit, to_si

    name = probe.channel
    file_unit = str(raw[name].attrs.get("units", ""))
    if file_unit == "counts":
        file_unit = str(raw[name].attrs.get("scaled_units", ""))
    if file_unit and probe.unit and normalise_unit(file_unit) != normalise_unit(probe.unit):
        raise ChannelError(f"{source}: channel {name!r} is in {file_unit!r}, but rig {rig.label} says {probe.unit!r}")
    unit = file_unit or probe.unit
    if not unit:
        if probe.is_displacement:
            raise ChannelError(f"{source}: channel {name!r} has no unit and rig {rig.label} gives no sensitivity "
                               "for it (a displacement channel): say its unit in the rig, e.g. unit = \"um\"")
        return "V", "voltage", 1.0  # no unit: the volts the probe's sensitivity converts
    dimension = _dimension(unit)
    if dimension == "voltage" and probe.is_displacement:
        raise ChannelError(f"{source}: channel {name!r} is in {unit!r}, but rig {rig.label} gives no sensitivity "
                           "for it (a displacement channel): add the probe's sensitivity and zero_gap_voltage")
    if dimension == "length" and not probe.is_displacement:
        raise ChannelError(f"{source}: channel {name!r} is already in {unit!r} (a displacement channel), but rig "
                           f"{rig.label} converts it as probe volts: remove sensitivity and zero_gap_voltage from "
                           "its probe (a displacement channel needs channel, plane, axis, angle and sign only)")
    if dimension not in ("voltage", "length"):
        raise ChannelError(f"{source}: channel {name!r} is in {unit!r}, neither volts nor a length: not a "
                           f"displacement probe (rig {rig.label})")
    return normalise_unit(unit), dimension, to_si(1.0, unit, dimension)


def _channel_rig(raw: xr.Dataset, rig: Rig, source: str) -> Rig:
    """The rig with every probe expressed in its channel's own unit (:func:`_channel_unit`):
    ``sensitivity`` in channel units per metre, ``zero_gap_voltage`` and ``linear_range`` in channel
    units, ``unit`` the channel's unit, so that the volts arithmetic (:func:`_rotate`, the flags) serves
    mV and µm channels unchanged.  The keyphasor's threshold is in V: its channel must be in volts when
    a threshold or hysteresis is given."""
    probes = []
    for p in rig.probes:
        unit, dimension, factor = _channel_unit(raw, p, rig, source)
        if dimension == "voltage":
            sensitivity, zero = p.sensitivity * factor, p.zero_gap_voltage / factor
        else:
            sensitivity, zero = 1.0 / factor, p.zero_offset / factor
        scale = 1.0 / factor
        linear = (p.linear_range[0] * scale, p.linear_range[1] * scale) if p.linear_range else None
        probes.append(dataclasses.replace(p, sensitivity=sensitivity, zero_gap_voltage=zero, linear_range=linear,
                                          zero_offset=0.0, unit=unit))
    kp = rig.keyphasor
    if kp is not None and (kp.threshold is not None or kp.hysteresis is not None):
        units = str(raw[kp.channel].attrs.get("units", ""))
        if units not in ("V", "", "counts"):
            raise ChannelError(f"{source}: keyphasor channel {kp.channel!r} is in {units!r}, but rig {rig.label} "
                               "gives its threshold in V; record it in V or drop threshold/hysteresis (automatic)")
    return dataclasses.replace(rig, probes=tuple(probes))


def _common_time(raw: xr.Dataset, names, rig: Rig, source: str) -> tuple[str, np.ndarray]:
    """The shared time dimension of ``names``; RigError if they sit on different time bases."""
    dims = {}
    for n in names:
        var = raw[n]
        if var.ndim != 1:
            raise ChannelError(f"{source}: channel {n!r} has dims {var.dims}, expected one time dimension")
        dims[n] = (var.dims[0], var.size)
    if len(set(dims.values())) > 1:
        listing = "; ".join(f"{n!r}: {d} ({size} samples)" for n, (d, size) in dims.items())
        raise RigError(f"{source}: rig {rig.label}: channels are on different time bases: {listing}")
    dim = next(iter(dims.values()))[0]
    if dim in raw.coords:
        time = np.asarray(raw[dim].values, dtype=float)
    else:  # no coordinate: fall back to sample_rate
        rate = _attr_rate(raw[names[0]])
        if rate is None:
            raise ChannelError(f"{source}: channel {names[0]!r} has neither a time coordinate nor a sample_rate")
        time = np.arange(raw[names[0]].size) / rate
    return dim, time


def _sample_rate(raw: xr.Dataset, name: str, time: np.ndarray) -> float:
    rate = raw[name].attrs.get("sample_rate")
    try:
        rate = float(rate)
    except (TypeError, ValueError):
        rate = math.nan
    if math.isfinite(rate) and rate > 0:
        return rate
    if time.size >= 2 and time[-1] > time[0]:
        mean_rate = (time.size - 1) / (time[-1] - time[0])
        steps = np.diff(time)
        # measured, non-uniform times (an irregular LVM X column) have no sample rate: NaN, not their mean
        if np.max(np.abs(steps * mean_rate - 1.0)) <= 1e-6:
            return mean_rate
    return math.nan


#: samples per block in _rotate: a block's temporaries (2 x 256 KiB) stay in the CPU cache
_ROTATE_BLOCK = 1 << 15


def _rotate_term(k: float, channel, zero_gap: float) -> tuple:
    """``(coefficient, samples, offset)`` with ``k * (V - zero_gap) = coefficient * (samples - offset)``.

    ``channel`` is the probe's volts, or ``(codes, (slope, intercept))`` for raw converter codes with
    ``V = slope * code + intercept``: then ``k * (V - V0) = k * slope * (code - (V0 - intercept) / slope)``,
    so each block converts its int codes to float in cache and no volts array is ever made.
    """
    if isinstance(channel, tuple):
        codes, (slope, intercept) = channel
        return k * slope, codes, (zero_gap - intercept) / slope
    return k, channel, zero_gap


def _rotate(rig: Rig, volts: dict, n: int) -> np.ndarray:
    """displacement[time, plane, axis] [m] from the probe voltages (vectorised, NaN stays NaN).

    ``volts[channel]`` is an array [V] or ``(int codes, (slope, intercept))`` (see :func:`_rotate_term`).

    Each output series is ``sum_j c_j * (V_j - V0_j)`` with ``c_j = M[axis, j] * sign_j / S_j`` (M from
    :meth:`Rig.inverse_projection`); a zero coefficient drops its term, so a NaN in the other probe does
    not leak across.  Work goes block by block over time (a Python loop over ~n/32768 blocks, numpy
    inside) so that the temporaries stay in cache: memory traffic is one read of every channel and one
    write of the output.  The array is filled plane-major (each series contiguous) and returned as a
    (time, plane, axis) view.
    """
    planes = rig.planes
    out = np.empty((len(planes), 2, n), dtype=float)
    series = []  # (row, [(coefficient, volts, zero-gap voltage), ...])
    for ip, plane in enumerate(planes):
        pair = (rig.probe(plane, "x"), rig.probe(plane, "y"))
        m = rig.inverse_projection(plane)
        for ia in range(2):
            terms = [_rotate_term(c * p.sign / p.sensitivity, volts[p.channel], p.zero_gap_voltage)
                     for c, p in zip(m[ia], pair) if c != 0.0]
            series.append((out[ip, ia], terms))
    scratch = np.empty(min(n, _ROTATE_BLOCK), dtype=float)
    for start in range(0, n, _ROTATE_BLOCK):
        stop = min(n, start + _ROTATE_BLOCK)
        tmp = scratch[: stop - start]
        for row, terms in series:
            part = row[start:stop]
            (k0, v0, z0), rest = terms[0], terms[1:]
            np.subtract(v0[start:stop], z0, out=part)
            part *= k0
            for k1, v1, z1 in rest:
                np.subtract(v1[start:stop], z1, out=tmp)
                tmp *= k1
                part += tmp
    return out.transpose(2, 0, 1)


def to_displacement(raw: xr.Dataset, rig: Rig, *, speed_rpm: float | None = None, warn: bool = True) -> xr.Dataset:
    """Convert a raw recording to the common data model (DESIGN.md).

    Parameters
    ----------
    raw : xarray.Dataset
        Raw channels [V] from :func:`amb_validate.io.read`.
    rig : Rig
        From :func:`load_rig`.
    speed_rpm : float, optional
        Shaft speed [r/min] given by the user; overrides the keyphasor and the file's metadata for the
        ``speed_rpm`` attr (the keyphasor still gives ``rotor_angle``).
    warn : bool
        Emit :class:`DataQualityWarning` for non-zero quality flags.

    Returns
    -------
    xarray.Dataset
        ``displacement(time, plane, axis)`` [m] in the rotor frame; ``keyphasor(time)`` [V],
        ``rotor_angle(time)`` [rad] and ``speed_per_revolution`` [r/min] when the rig names a keyphasor;
        attrs ``kind="measured"``, ``sample_rate`` [Hz], ``speed_rpm`` (if known), ``speed_source``,
        ``source_file``, ``file_status``, ``channels`` (JSON), ``calibration`` (JSON, :meth:`Rig.to_json`),
        ``quality_flags`` (JSON, :func:`quality_flags`).

    Raises
    ------
    ChannelError
        The rig names channels absent from the file (lists the missing and the present ones), a rig
        channel is declared in units other than V, or the keyphasor gives fewer than 2 events.
    RigError
        The rig's channels are on different time bases / have different lengths.
    """
    return _to_displacement(raw, rig, speed_rpm, warn, from_codes=False, stacklevel=3)


def _to_displacement(raw: xr.Dataset, rig: Rig, speed_rpm, warn: bool, *, from_codes: bool,
                     stacklevel: int) -> xr.Dataset:
    """:func:`to_displacement`; ``from_codes``: every rig channel holds raw codes with a linear NI scale
    chain (:func:`_plain_code_scale`) and the probes are calibrated from the codes.  ``stacklevel`` of
    the warnings is that of the public caller (which calls this directly)."""
    source = str(raw.attrs.get("source_file", "<dataset>"))
    raw = _named(raw, rig)
    _check_channels(raw, rig, source)
    probe_names = [p.channel for p in rig.probes]
    dim, time = _common_time(raw, list(rig.channels), rig, source)
    n = time.size

    channel_rig = _channel_rig(raw, rig, source)
    if from_codes:
        volts, flags = _load_codes(raw, channel_rig)
    else:
        loaded = {name: _channel_volts(raw, name, source) for name in rig.channels}  # each read once (lazy files)
        volts = {name: item[0] for name, item in loaded.items()}
        flags = {name: _flags_of(raw, name, item, channel_rig) for name, item in loaded.items()}

    displacement = _rotate(channel_rig, volts, n)
    _add_air_gap_flags(flags, displacement, rig)
    if warn:
        _warn_flags(source, flags, stacklevel=stacklevel + 1)
    data_vars = {
        "displacement": (("time", "plane", "axis"), displacement, {"units": "m", "long_name": "shaft displacement, rotor frame"}),
    }
    attrs = {
        "kind": "measured",
        "source_file": source,
        "format": str(raw.attrs.get("format", "")),
        "file_status": str(raw.attrs.get("file_status", "")),
        "sample_rate": _sample_rate(raw, probe_names[0], time),
        "channels": json.dumps({f"{p.plane}/{p.axis}": p.channel for p in rig.probes}
                               | ({"keyphasor": rig.keyphasor.channel} if rig.keyphasor else {})),
        "calibration": rig.to_json(),
        "quality_flags": json.dumps(flags),
    }
    if "start_time" in raw.attrs:
        attrs["start_time"] = str(raw.attrs["start_time"])
    if "synthetic" in raw.attrs:  # netCDF has no booleans: keep the truth value as 0/1
        synthetic = raw.attrs["synthetic"]
        attrs["synthetic"] = int(synthetic) if isinstance(synthetic, (bool, np.bool_)) else synthetic

    speed_source, rpm = None, None
    if rig.keyphasor:
        kp = rig.keyphasor
        signal = volts[kp.channel]
        try:  # speed.py works on signals: the file and the channel are named here
            events = _speed.keyphasor_events(signal, time, kp.threshold, kp.edge,
                                             hysteresis=kp.hysteresis, min_interval=kp.min_interval)
            if events.size < 2:
                raise ChannelError(f"keyphasor: {events.size} event(s) found, at least 2 are needed (check threshold/edge)")
            angle = _speed.rotor_angle_from_events(events, time)
        except ChannelError as exc:
            problem = str(exc).removeprefix("keyphasor: ")
            raise ChannelError(f"{source}: keyphasor channel {kp.channel!r}: {problem} (rig {rig.path or '<rig>'})") from None
        data_vars["keyphasor"] = ("time", signal, {"units": "V", "channel": kp.channel})
        data_vars["rotor_angle"] = ("time", angle,
                                    {"units": "rad", "long_name": "unwrapped shaft angle, 0 mod 2π at the keyphasor event"})
        data_vars["keyphasor_event_time"] = ("keyphasor_event", events, {"units": "s"})
        data_vars["speed_per_revolution"] = ("revolution", _speed.speed_from_events(events), {"units": "r/min"})
        rpm, speed_source = _speed.mean_speed_rpm(events), "keyphasor"
    if speed_rpm is not None:
        try:
            given = float(speed_rpm)
        except (TypeError, ValueError):
            given = math.nan
        if not (math.isfinite(given) and given > 0):
            raise InputError(f"{source}: speed_rpm must be a positive number of r/min, got {speed_rpm!r}")
        if rpm is not None and abs(given - rpm) > 0.01 * rpm:
            warnings.warn(f"{source}: the given speed {given:g} r/min differs from the keyphasor's {rpm:.6g} r/min by more than 1 %",
                          DataQualityWarning, stacklevel=stacklevel)
        rpm, speed_source = given, "argument"
    if rpm is None:
        rpm = speed_from_metadata(raw)
        speed_source = "metadata" if rpm is not None else None
    if rpm is not None:
        attrs["speed_rpm"] = float(rpm)
        attrs["speed_source"] = speed_source

    # reuse the raw file's time index when there is one: building a new pandas index copies 6e6 floats
    time_coord = raw.indexes[dim].rename("time") if dim in raw.indexes else ("time", time)
    coords = {"time": time_coord, "plane": list(rig.planes), "axis": list(AXES)}
    ds = xr.Dataset(data_vars, coords=coords, attrs=attrs)
    ds["time"].attrs["units"] = "s"
    return ds


# --- calibration straight from raw converter codes -------------------------------------------------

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


def read_displacement(path, rig, *, speed_rpm: float | None = None, warn: bool = True, **read_kwargs) -> xr.Dataset:
    """Read a recording and convert it to the common data model: :func:`amb_validate.io.read` +
    :func:`to_displacement`, with the same result, faster for int16 TDMS files.

    A TDMS file is read as raw codes (``raw=True``); when every rig channel holds integer codes with an
    NI scaling to V made of linear steps only, the probes are calibrated straight from the codes (no float volts
    array: less memory and about half the time); otherwise the file is read again, scaled, and goes
    the usual way.  Other formats are read scaled.

    Parameters
    ----------
    path : str or os.PathLike
        The recording.
    rig : Rig or str or os.PathLike
        A :class:`Rig`, or a rig file for :func:`load_rig`.
    speed_rpm : float, optional
        As in :func:`to_displacement` [r/min].
    warn : bool
        As in :func:`to_displacement`.
    **read_kwargs
        Passed to :func:`amb_validate.io.read` (not ``raw``: chosen here).

    Returns
    -------
    xarray.Dataset
        As :func:`to_displacement`.

    Raises
    ------
    InputError
        What :func:`amb_validate.io.read`, :func:`load_rig` and :func:`to_displacement` raise, and
        ``raw`` given in ``read_kwargs``.
    """
    from amb_validate.io import detect_format, read

    if "raw" in read_kwargs:
        raise InputError(f"{path}: read_displacement chooses raw itself; read the file with "
                         "amb_validate.io.read(path, raw=...) and call to_displacement instead")
    if not isinstance(rig, Rig):
        rig = load_rig(rig)
    if detect_format(path) == "tdms":
        with warnings.catch_warnings(record=True) as caught:  # re-emitted below only if this read is kept
            warnings.simplefilter("always")
            raw = read(path, raw=True, **read_kwargs)
        if _codes_usable(raw, rig):
            for w in caught:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)
            try:
                return _to_displacement(raw, rig, speed_rpm, warn, from_codes=True, stacklevel=3)
            finally:
                raw.close()
        raw.close()
    raw = read(path, **read_kwargs)
    try:
        return _to_displacement(raw, rig, speed_rpm, warn, from_codes=False, stacklevel=3)
    finally:
        raw.close()


# --- file summary (amb-validate info) --------------------------------------------------------------

INFO_SCHEMA = "amb-validate-info/1"


def _finite_or_none(value) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def _attr_rate(var) -> float | None:
    """The variable's ``sample_rate`` attr [Hz] if it is a positive finite number."""
    try:
        rate = float(var.attrs.get("sample_rate"))
    except (TypeError, ValueError):
        return None
    return rate if math.isfinite(rate) and rate > 0 else None


def _time_base(raw: xr.Dataset, dim: str, first_channel: str) -> dict:
    n = int(raw.sizes[dim])
    rate = None
    if dim in raw.coords:
        rate = _finite_or_none(_sample_rate(raw, first_channel, np.asarray(raw[dim].values, dtype=float)))
    else:
        rate = _attr_rate(raw[first_channel])
    duration = n / rate if rate else None
    if rate is None and dim in raw.coords and n >= 2:  # non-uniform measured times: their span
        t = np.asarray(raw[dim].values, dtype=float)
        duration = _finite_or_none(t[-1] - t[0])
    return {"dim": dim, "samples": n, "sample_rate": rate, "duration": duration}


def _roles(rig: Rig | None) -> dict[str, str]:
    if rig is None:
        return {}
    roles = {p.channel: f"{p.plane}/{p.axis}" for p in rig.probes}
    if rig.keyphasor:
        roles[rig.keyphasor.channel] = "keyphasor"
    return roles


def file_info(raw: xr.Dataset, rig: Rig | None = None) -> dict:
    """Summary of a raw recording (what ``amb-validate info`` prints); JSON-ready (no NaN, only
    str/int/float/bool/None/lists/dicts).  Keys are documented in ``docs/info_json.md``.

    Parameters
    ----------
    raw : xarray.Dataset
        From :func:`amb_validate.io.read`.
    rig : Rig, optional
        Channels must exist (ChannelError otherwise); gives channel roles, the DAQ range, the probes'
        linear ranges for the flags, and the speed from the keyphasor.

    Returns
    -------
    dict
        See ``docs/info_json.md``.
    """
    source = str(raw.attrs.get("source_file", "<dataset>"))
    channel_rig = None
    variables = list(raw.data_vars)
    raw = _named(raw, rig)
    variable_of = dict(zip(raw.data_vars, variables))  # a rename keeps the order of the variables
    if rig is not None:
        _check_channels(raw, rig, source)
        channel_rig = _channel_rig(raw, rig, source)
    names = _numeric_channels(raw)
    roles = _roles(rig)
    channels, flags, bases = [], {}, {}
    keyphasor_volts = None
    probe_volts = {}
    for name in names:
        var = raw[name]
        loaded = _channel_volts(raw, name, source)  # loads a lazy channel once for min/max and flags
        volts = loaded[0]
        finite = volts[np.isfinite(volts)] if not np.isfinite(volts).all() else volts
        dim = var.dims[0]
        if dim not in bases:
            bases[dim] = _time_base(raw, dim, name)
        rate = _attr_rate(var) or bases[dim]["sample_rate"]
        channels.append({
            "name": name,
            "variable": variable_of.get(name, name),
            "units": str(var.attrs.get("units", "")),
            "role": roles.get(name),
            "time_dim": dim,
            "samples": int(var.size),
            "sample_rate": rate,
            "min": float(finite.min()) if finite.size else None,
            "max": float(finite.max()) if finite.size else None,
        })
        flags[name] = _flags_of(raw, name, loaded, channel_rig)
        if rig is not None and rig.keyphasor and name == rig.keyphasor.channel:
            keyphasor_volts = (volts, dim)
        if rig is not None and name in {p.channel for p in rig.probes}:
            probe_volts[name] = (volts, dim)
    if rig is not None and len({(v.size, dim) for v, dim in probe_volts.values()}) == 1:
        # the shaft position itself: beyond the air gap it cannot be (a unit typo in the rig)
        n = next(iter(probe_volts.values()))[0].size
        _add_air_gap_flags(flags, _rotate(channel_rig, {k: v for k, (v, _) in probe_volts.items()}, n), rig)
        _warn_flags(source, {name: {"samples": entry["samples"], "beyond_air_gap": entry["beyond_air_gap"]}
                             for name, entry in flags.items() if "beyond_air_gap" in entry}, stacklevel=2)

    main = bases.get("time") or (max(bases.values(), key=lambda b: b["samples"]) if bases else
                                 {"samples": 0, "sample_rate": None, "duration": None})
    speed_rpm, speed_source, revolutions = None, None, None
    if keyphasor_volts is not None:
        kp = rig.keyphasor
        volts, dim = keyphasor_volts
        if dim in raw.coords:
            time = np.asarray(raw[dim].values, dtype=float)
        elif main["sample_rate"]:
            time = np.arange(volts.size) / main["sample_rate"]
        else:
            time = None
        events = (np.zeros(0) if time is None else
                  _speed.keyphasor_events(volts, time, kp.threshold, kp.edge,
                                          hysteresis=kp.hysteresis, min_interval=kp.min_interval))
        irregular = None
        if events.size >= 2:
            try:
                _speed.check_revolution_periods(events)
            except ChannelError as exc:
                irregular = str(exc)
        if time is None:
            warnings.warn(f"{source}: keyphasor channel {kp.channel!r}: the file gives no time base "
                          "(no wf_increment), so no speed", DataQualityWarning, stacklevel=2)
        elif irregular:
            warnings.warn(f"{source}: {irregular}; no speed from the keyphasor", DataQualityWarning, stacklevel=2)
        elif events.size >= 2:
            speed_rpm, speed_source, revolutions = _speed.mean_speed_rpm(events), "keyphasor", int(events.size - 1)
        else:
            warnings.warn(f"{source}: keyphasor channel {kp.channel!r}: {events.size} event(s) found, no speed "
                          "(check threshold/edge in the rig file)", DataQualityWarning, stacklevel=2)
    if speed_rpm is None:
        speed_rpm = speed_from_metadata(raw)
        speed_source = "metadata" if speed_rpm is not None else None

    synthetic = raw.attrs.get("synthetic")
    return {
        "schema": INFO_SCHEMA,
        "file": source,
        "format": str(raw.attrs.get("format", "")) or None,
        "file_status": str(raw.attrs.get("file_status", "")) or None,
        "start_time": str(raw.attrs["start_time"]) if raw.attrs.get("start_time") else None,
        "synthetic": None if synthetic is None else str(synthetic),
        "samples": main["samples"],
        "sample_rate": main["sample_rate"],
        "duration": main["duration"],
        "units": sorted({c["units"] for c in channels}),
        "time_bases": list(bases.values()),
        "channels": channels,
        "quality_flags": flags,
        "speed_rpm": speed_rpm,
        "speed_source": speed_source,
        "revolutions": revolutions,
        "rig": None if rig is None else {"file": rig.path or None, "sha256": rig.sha256 or None, "name": rig.name,
                                         "source": rig.source or None},
    }
