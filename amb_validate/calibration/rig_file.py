"""Rig description files: :class:`Probe`, :class:`Keyphasor`, :class:`Daq`, :class:`Rig` and their TOML reader (:func:`load_rig`, :func:`rig_from_toml`), which refuses anything ambiguous with one line naming the file and the key.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from amb_validate.errors import ParameterError, RigError
from amb_validate.units import quantity_to_si, to_si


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
class RigModel:
    """What a rig file's optional ``[model]`` section says about the machine (docs/rigs.md), SI units;
    every field None when the file does not say.  :func:`amb_validate.records.model_setup` applies it
    under the command-line flags and over the recording's own properties.

    Attributes
    ----------
    params : str or None  the parameter file, absolute (the file writes it relative to the rig file)
    blocks : bool or None  assault blocks fitted
    options : tuple of (name, value)  model options (``[model.options]``: amb_force_law, ...)
    touchdown_clearance : float or None  radial clearance of the touchdown bearings [m]
    running_speed : float or None  the machine's running speed [rad/s]
    """

    params: str | None = None
    blocks: bool | None = None
    options: tuple = ()
    touchdown_clearance: float | None = None
    running_speed: float | None = None

    @property
    def options_dict(self) -> dict:
        return dict(self.options)

    @property
    def running_rpm(self) -> float | None:
        """The running speed [r/min] (None if not given)."""
        return None if self.running_speed is None else self.running_speed * 30.0 / math.pi

    def to_dict(self) -> dict:
        return {"params": self.params, "blocks": self.blocks, "options": self.options_dict,
                "touchdown_clearance_m": self.touchdown_clearance, "running_speed_rpm": self.running_rpm}


@dataclass(frozen=True)
class Rig:
    """A rig description: probes, keyphasor, DAQ (SI units), and optionally the machine (``model``); see
    :func:`load_rig`."""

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
    #: radial clearance of the touchdown (backup) bearings [m]: C_min of ISO 14839-2 (None: the model
    #: parameters' ``rotor.backup_clearance``, 0.125 mm for the paper's rig)
    touchdown_clearance: float | None = None
    #: where the rig came from, for the user: a rig file, the recording's properties, channel names
    source: str = ""
    #: the machine, from the file's ``[model]`` section (None: the file says nothing about it)
    model: RigModel | None = None
    #: the rig file's ``[uncertainty]`` (:func:`amb_validate.model.uncertainty.parse_uncertainty`): keep the
    #: documented defaults, and the entries (the probes' calibration, model inputs) of the validation budget
    uncertainty: tuple = (True, ())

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
            "touchdown_clearance_m": self.touchdown_clearance,
            "daq": dataclasses.asdict(self.daq),
            "probes": probes,
            "keyphasor": dataclasses.asdict(self.keyphasor) if self.keyphasor else None,
            "model": self.model.to_dict() if self.model is not None else None,
            **({"uncertainty": {"defaults": self.uncertainty[0], "entries": [e.to_dict() for e in self.uncertainty[1]]}}
               if self.uncertainty[1] or not self.uncertainty[0] else {}),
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


_TOP_KEYS = {"name", "description", "daq", "keyphasor", "probe", "max_non_orthogonality", "air_gap", "draft",
             "touchdown_clearance", "model", "uncertainty"}
_MODEL_KEYS = {"params", "blocks", "options", "touchdown_clearance", "running_speed", "note"}


#: sensitivities [V/m] a displacement probe can have: eddy-current probes are 0.1 to 20 mV/um (100 to
#: 20 000 V/m), capacitive ones up to ~100 V/um; outside this a p-p of 1e305 um or 0 came out silently
PLAUSIBLE_SENSITIVITY = (1.0, 1e9)
_PROBE_KEYS = {"channel", "plane", "axis", "angle", "sensitivity", "zero_gap_voltage", "sign", "linear_range", "note",
               "zero_offset", "unit"}


_DAQ_KEYS = {"model", "input_range", "adc_bits", "flat_run_samples", "note"}


_KEYPHASOR_KEYS = {"channel", "threshold", "hysteresis", "edge", "min_interval", "note"}


class _RigReader:
    """Reads one rig file; every error names the file and the key (e.g. ``probe[2].sensitivity``).
    ``base_dir``: the folder a ``[model]`` params path is relative to (default the rig file's)."""

    def __init__(self, path: Path, where: str | None = None, base_dir: Path | None = None):
        self.path = path
        self.where = str(path) if where is None else where
        self.base_dir = Path(base_dir) if base_dir is not None else path.parent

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
            lo, hi = PLAUSIBLE_SENSITIVITY
            if not lo <= sensitivity <= hi:
                self.fail(f"{key}.sensitivity", f"{sensitivity:g} V/m is outside the plausible range of displacement "
                          f"probes, {lo:g} to {hi:g} V/m (1 mV/mm to 1000 V/um): a unit typo?")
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

    def model(self, table) -> RigModel:
        """The ``[model]`` section: the machine the rig belongs to (docs/rigs.md)."""
        self.check_keys(table, _MODEL_KEYS, "model")
        params = None
        if "params" in table:
            text = self.string(table, "params", "model", required=True)
            path = Path(text).expanduser()
            params = str((path if path.is_absolute() else self.base_dir / path).resolve())
        blocks = table.get("blocks")
        if blocks is not None and not isinstance(blocks, bool):
            self.fail("model.blocks", f"must be true (assault blocks fitted) or false, got {blocks!r}")
        options = table.get("options", {})
        if not isinstance(options, dict):
            self.fail("model.options", f"expected a table of model options ([model.options]), got {options!r}")
        from amb_validate.model.params import ModelOptions

        try:
            ModelOptions().replace(**options)
        except (ParameterError, TypeError) as exc:
            self.fail("model.options", " ".join(str(exc).split()))
        touchdown = self.quantity(table, "touchdown_clearance", "length", "model", required=False)
        if touchdown is not None and not touchdown > 0:
            self.fail("model.touchdown_clearance", f"must be > 0, got {touchdown!r} m")
        speed = self.quantity(table, "running_speed", "angular_velocity", "model", required=False)
        if speed is not None and not (math.isfinite(speed) and speed > 0):
            self.fail("model.running_speed", f"must be a positive speed, got {speed!r} rad/s")
        return RigModel(params=params, blocks=blocks, options=tuple(sorted(options.items())),
                        touchdown_clearance=touchdown, running_speed=speed)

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
        from amb_validate.limits import limit

        try:
            if self.path.is_file() and self.path.stat().st_size > limit("toml_bytes"):
                return self.parse(b" " * (limit("toml_bytes") + 1))  # the size error, without reading the file
            raw_bytes = self.path.read_bytes()
        except FileNotFoundError:
            raise RigError(f"{self.where}: rig file not found") from None
        except IsADirectoryError:
            raise RigError(f"{self.where}: is a directory, expected a rig file (TOML)") from None
        except OSError as exc:
            raise RigError(f"{self.where}: cannot read rig file: {exc.strerror}") from None
        return self.parse(raw_bytes)

    def parse(self, raw_bytes: bytes) -> Rig:
        from amb_validate.limits import env_name, limit
        from amb_validate.units import parse_toml

        if len(raw_bytes) > limit("toml_bytes"):
            raise RigError(f"{self.where}: {len(raw_bytes)} bytes is too large for a rig file (limit "
                           f"{limit('toml_bytes')}; set {env_name('toml_bytes')} to raise it)")
        doc = parse_toml(raw_bytes, source=self.where, error=RigError, what="TOML file")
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
        lo, hi = AIR_GAP_RANGE
        if air_gap is not None and not lo <= air_gap <= hi:
            self.fail("air_gap", f"{air_gap:g} m is outside the range of AMB air gaps [{1e3 * lo:g}, {1e3 * hi:g}] mm")
        touchdown = self.quantity(doc, "touchdown_clearance", "length", "", required=False)
        model = self.model(doc["model"]) if "model" in doc else None
        if model is not None and model.touchdown_clearance is not None:
            if touchdown is not None and not math.isclose(touchdown, model.touchdown_clearance, rel_tol=1e-9):
                self.fail("model.touchdown_clearance", f"{model.touchdown_clearance * 1e3:g} mm contradicts the "
                          f"top-level touchdown_clearance {touchdown * 1e3:g} mm (give it once)")
            touchdown = model.touchdown_clearance  # one clearance: the model's touchdown bearing and ISO's C_min
        if touchdown is not None:  # 1e-300 m printed a 300-digit ratio; 1 m, or more than the air gap, passed
            gap, which = (air_gap, "this rig's air_gap") if air_gap is not None else (hi, "the largest AMB air gap")
            if not TOUCHDOWN_CLEARANCE_MIN <= touchdown < gap:
                self.fail("touchdown_clearance", f"{touchdown:g} m must lie in [{1e3 * TOUCHDOWN_CLEARANCE_MIN:g} mm, "
                          f"{which} {1e3 * gap:g} mm) (ISO 14839-2's C_min: the touchdown bearing catches the rotor "
                          "before it reaches the magnet poles)")
        uncertainty = (True, ())
        if "uncertainty" in doc:
            from amb_validate.model.uncertainty import parse_uncertainty

            uncertainty = parse_uncertainty(doc["uncertainty"], self.where, error=RigError)
        return Rig(
            probes=tuple(probes),
            daq=self.daq(doc.get("daq", {})),
            keyphasor=keyphasor,
            name=name,
            path=str(self.path),
            sha256=hashlib.sha256(raw_bytes).hexdigest(),
            max_non_orthogonality=max_non_orth,
            air_gap=air_gap,
            touchdown_clearance=touchdown,
            source=self.where,
            model=model,
            uncertainty=uncertainty,
        )


#: the air gaps a rig file may give [m]: paper.toml's range of AMB air gaps (0.05 to 3 mm)
AIR_GAP_RANGE = (0.05e-3, 3e-3)
#: the smallest touchdown clearance [m]: touchdown bearings leave tens to hundreds of µm; below 5 µm the
#: clearance is smaller than the probes' noise (a unit typo)
TOUCHDOWN_CLEARANCE_MIN = 5e-6


def _is_voltage(unit) -> bool:
    return _dimension(unit) == "voltage"


def _dimension(unit) -> str | None:
    """Dimension name of a unit string (``"length"``, ``"voltage"``, ...), None if unknown."""
    from amb_validate.units import dimension_of

    try:
        return dimension_of(unit)
    except ParameterError:
        return None


def rig_from_toml(text: str, *, where: str, base_dir=None) -> Rig:
    """A rig from the text of a rig file (e.g. a recording's ``rig_toml`` property); errors name ``where``;
    a ``[model]`` params path is relative to ``base_dir`` (default the current folder)."""
    reader = _RigReader(Path(where), where=where, base_dir=Path(base_dir) if base_dir is not None else Path.cwd())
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
