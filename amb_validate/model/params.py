"""Model parameters: the paper's Table 1 and Table 2, the values in its text, and every assumption.

Parameters are read from a TOML file (default: ``paper.toml``, shipped in this package beside this
module, :data:`DEFAULT_PARAMS_FILE`) into frozen dataclasses in
SI units.  Loading checks each key's unit against what it must measure and every value against its
physical limits (``[ranges]``: AMB rigs in general, from a 0.1 kg spindle to a multi-tonne compressor
rotor), and names the offending key and file on error.  The plausible range of an unprinted assumption
(``[assumed.X].range``: the paper's guess for its own rig) is not a limit: a value outside it is used and
named by :func:`plausibility_notes`.

The readings of the paper's ambiguous equations are :class:`ModelOptions`; see that class for what
every option means.  ``Params.replace(...)`` and ``ModelOptions.replace(...)`` give modified copies.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib.resources
import math
from dataclasses import dataclass, field
from pathlib import Path

from amb_validate.errors import ParameterError
from amb_validate.model.options import (  # noqa: F401 (re-exported: the options are part of the parameters)
    AIR_GAP_READINGS,
    AMB_FORCE_LAWS,
    AMB_SENSING,
    BLOCK_MODELS,
    INITIAL_BLOCKS,
    REACTION_SIGNS,
    ModelOptions,
    _check_choice,
    _check_fields,
)
from amb_validate.model.param_names import (  # noqa: F401 (re-exported: the names of a parameter file)
    _ASSUMED,
    _ASSUMED_FIELDS,
    _ASSUMED_LISTS,
    _ASSUMED_OPTIONAL,
    _DIMENSION_OF,
    _RANGE_FIELDS,
    _TABLE1,
    _TABLE2,
    _TEXT,
)
from amb_validate.units import quantity_to_si, read_toml

#: the parameter file that ships with the package (package data: installed with a wheel too)
DEFAULT_PARAMS_FILE = Path(str(importlib.resources.files("amb_validate.model").joinpath("paper.toml")))

@dataclass(frozen=True)
class AMBParams:
    """Magnetic bearing and its control loop (Table 1 and Section 2), SI units.

    Attributes
    ----------
    pole_area : float  A [m²]
    bias_current : float  I0 [A]
    coil_turns : float  N [-]
    kp : float  proportional gain [-]
    ki : float  integral gain [1/s]
    kd : float  derivative gain [s]
    tau_d : float  derivative filter time constant [s]
    mu0 : float  permeability of air [V·s/(A·m)]
    air_gap : float  x0 at the balanced position, as chosen by ``ModelOptions.air_gap`` [m]
    amplifier_gain : float  G_A [A/V]
    sensor_gain : float  G_S [V/m]
    sensor_centre_voltage : float  sensor output at the centred rotor [V]
    current_limit : float  max |control current| for ``pid_nonlinear`` [A]
    """

    pole_area: float
    bias_current: float
    coil_turns: float
    kp: float
    ki: float
    kd: float
    tau_d: float
    mu0: float
    air_gap: float
    amplifier_gain: float
    sensor_gain: float
    sensor_centre_voltage: float
    current_limit: float


@dataclass(frozen=True)
class RotorParams:
    """Rigid rotor (Table 2 and assumed geometry), SI units.

    Attributes
    ----------
    mass : float  m_r [kg]
    transverse_moment : float  J [kg·m²]
    polar_moment : float  J_z [kg·m²]
    unbalance_eccentricity : float  e_r [m]
    gravity : tuple[float, float]  gravitational acceleration vector in the rotor x/y frame [m/s²];
        the paper's g_x = g_y = 6.93 m/s² pull towards −x and −y (down-and-left at 45°)
    journal_radius : float  R_r [m]
    bearing_half_span : float  L_a, bearing planes at z = ∓L_a (left, right) [m]
    sensor_half_span : float  L_c, sensor planes at z = ∓L_c [m]
    block_half_span : float  L_s, block planes at z = ∓L_s [m]
    initial_displacement : tuple  x_c1, y_c1, x_c2, y_c2 at t = 0 at the sensor planes [m]
    unbalance_phase : float  angle β of the unbalance from the keyphasor mark (φ = 0), in the direction
        of rotation [rad]; eq. 15 has β = 0.  The unbalance force is m_r e_r ω² (cos(φ+β), sin(φ+β)).
    backup_clearance : float  radial clearance of the touchdown (backup) bearings at the bearing planes [m]:
        the rotor rests there before the AMBs lift it, and cannot move further out
    unbalance_couple : float  magnitude |C| of the couple unbalance [kg·m²]: C = Σ z_i U_i e^{jβ_i} over unbalances
        U_i [kg m] in axial planes z_i [m] (z from the centre of mass, + towards the right bearing), e.g. a pair
        ±U at z = ±d/2 gives |C| = U d.  It exerts the rotating moment ω² C about the centre of mass (generalised
        forces M_y = ω² Re(C e^{jφ}), M_x = −ω² Im(C e^{jφ})) and drives the conical mode.  Eq. 15 has none (0).
    unbalance_couple_phase : float  angle γ of C from the keyphasor mark, in the direction of rotation [rad]: the
        angle of the unbalance in the planes z > 0 (:mod:`amb_validate.model.unbalance` converts to and from
        one unbalance in each of two planes)
    """

    mass: float
    transverse_moment: float
    polar_moment: float
    unbalance_eccentricity: float
    gravity: tuple[float, float]
    journal_radius: float
    bearing_half_span: float
    sensor_half_span: float
    block_half_span: float
    initial_displacement: tuple[float, float, float, float]
    unbalance_phase: float = 0.0
    backup_clearance: float = 1.25e-4
    unbalance_couple: float = 0.0
    unbalance_couple_phase: float = 0.0

    @property
    def unbalance_vector(self) -> tuple[float, float]:
        """(e_r cos β, e_r sin β): the unbalance eccentricity as a vector in the shaft frame [m]."""
        return (self.unbalance_eccentricity * math.cos(self.unbalance_phase),
                self.unbalance_eccentricity * math.sin(self.unbalance_phase))

    @property
    def couple_vector(self) -> tuple[float, float]:
        """(|C| cos γ, |C| sin γ): the couple unbalance as a vector in the shaft frame [kg·m²] ((0, 0) when
        there is none: the exact zeros the kernels test for)."""
        if self.unbalance_couple == 0.0:
            return (0.0, 0.0)
        return (self.unbalance_couple * math.cos(self.unbalance_couple_phase),
                self.unbalance_couple * math.sin(self.unbalance_couple_phase))


@dataclass(frozen=True)
class BlockParams:
    """Assault blocks and their holes (Table 2, eq. 21, assumed layout), SI units.

    Attributes
    ----------
    blocks_per_end : int  number of blocks in each block plane [-]
    mass : float  m_s [kg]
    radius : float  R_s [m]
    hole_radius : float  R_h [m]
    contact_stiffness : float  K_s of eq. 21 [N/m^(10/9)]
    contact_damping : float  the 0.12 of eq. 21 [s/m]
    pitch_radius : float  distance of the hole centres from the rotor axis [m]
    hole_angles_left, hole_angles_right : tuple[float, ...]  hole angles at t = 0 from +x [rad]
    """

    blocks_per_end: int
    mass: float
    radius: float
    hole_radius: float
    contact_stiffness: float
    contact_damping: float
    pitch_radius: float
    hole_angles_left: tuple[float, ...]
    hole_angles_right: tuple[float, ...]

    @property
    def clearance(self) -> float:
        """Radial clearance R_h − R_s [m]."""
        return self.hole_radius - self.radius

    @property
    def n_blocks(self) -> int:
        """Total number of blocks (both ends) [-]."""
        return 2 * self.blocks_per_end


@dataclass(frozen=True)
class Params:
    """Everything the reference model needs, in SI units, plus where it came from."""

    amb: AMBParams
    rotor: RotorParams
    blocks: BlockParams
    options: ModelOptions = field(default_factory=ModelOptions)
    speed: float = 12000.0 * 2.0 * math.pi / 60.0  # paper scenario [rad/s]
    duration: float = 0.1  # paper scenario [s]
    source_file: str = ""
    source_sha256: str = ""
    #: x0 under each ``ModelOptions.air_gap`` reading [m], so that changing the option changes x0
    air_gap_readings: tuple[tuple[str, float], ...] = ()
    #: accept values outside their physical limits (:func:`outside_ranges` lists them; outputs
    #: record that list in their provenance); physically impossible sets are refused all the same
    allow_outside_ranges: bool = False
    #: optional assumptions the file left out, whose package default was used (e.g. ``("backup_clearance",)``):
    #: named in a note by the commands (:func:`amb_validate.records.model_setup`)
    defaults_used: tuple[str, ...] = ()

    def __post_init__(self):
        check_params(self)

    def replace(self, **changes) -> "Params":
        """A copy with top-level fields changed, e.g. ``p.replace(options=p.options.replace(...))``.

        Nested shortcuts are accepted too: ``p.replace(rotor__mass=2.0, options__holes_rotate=False)``.
        """
        nested: dict[str, dict] = {}
        flat = {}
        for key, value in changes.items():
            if "__" in key:
                head, tail = key.split("__", 1)
                nested.setdefault(head, {})[tail] = value
            else:
                flat[key] = value
        _check_fields(self, {**flat, **{k: None for k in nested}})
        for head, sub in nested.items():
            part = flat.get(head, getattr(self, head))
            _check_fields(part, sub)
            flat[head] = dataclasses.replace(part, **sub)
        new = dataclasses.replace(self, **flat)
        readings = dict(new.air_gap_readings)
        explicit_gap = "amb" in changes or "air_gap" in nested.get("amb", {})
        if new.options.air_gap != self.options.air_gap and readings and not explicit_gap:
            # the option selects which printed x0 is used: keep amb.air_gap consistent with it
            new = dataclasses.replace(new, amb=dataclasses.replace(new.amb, air_gap=readings[new.options.air_gap]))
        return new

    def with_identified(self, identification) -> "Params":
        """A copy with the values an identification found (:class:`amb_validate.ident.Identification`):
        the unbalance e_r and its phase β, and the contact stiffness when it was identified."""
        return self.replace(**identification.parameter_changes())


# ---------------------------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------------------------

#: the top-level tables a parameter file may have
_SECTIONS = {"source", "table1", "table2", "text", "assumed", "options", "ranges", "uncertainty"}
_POSITIVE = {"pole_area", "bias_current", "coil_turns", "air_gap", "tau_d", "mu0", "polar_moment",
             "transverse_moment", "rotor_mass", "block_mass", "block_radius", "hole_radius",
             "amplifier_gain", "sensor_gain", "contact_stiffness", "blocks_per_end", "duration",
             "journal_radius", "kp", "speed"}
#: values that may be zero but not negative (a negative gain or eccentricity is a sign typo: the
#: direction of the unbalance is assumed.unbalance_phase)
_NON_NEGATIVE = {"ki", "kd", "unbalance_eccentricity", "contact_damping"}
#: the keys of an [assumed.<name>] table (``range``, the plausible range, is optional: a value measured on
#: one's own rig needs no guess; without it the bundled paper.toml's range names what the paper assumed)
_ASSUMPTION_KEYS = ("value", "unit", "range", "reason")
_ASSUMPTION_REQUIRED = ("value", "unit", "reason")


def load_params(path: str | Path | None = None, *, options: dict | ModelOptions | None = None,
                allow_outside_ranges: bool = False) -> Params:
    """Load model parameters from a TOML file.

    Parameters
    ----------
    path : str or Path, optional
        Parameter file; default :data:`DEFAULT_PARAMS_FILE` (``amb_validate/model/paper.toml``, the
        paper's values, shipped with the package).
    options : dict or ModelOptions, optional
        Overrides of the file's ``[options]`` (e.g. ``{"amb_force_law": "pid"}``).
    allow_outside_ranges : bool
        Accept values outside their range (``[ranges]``, the ``[assumed]`` ranges); the CLI's
        ``--allow-outside-ranges``.  :func:`outside_ranges` lists them for the provenance.

    Returns
    -------
    Params
        Frozen parameters in SI units.

    Raises
    ------
    ParameterError
        Missing file or key, wrong unit, a value out of its stated range (names file and key).
    """
    file = Path(path) if path is not None else DEFAULT_PARAMS_FILE
    if not file.exists() and not file.is_dir():
        raise ParameterError(f"{file}: parameter file not found")
    doc, raw_bytes = read_toml(file, what="parameter TOML file")
    src = str(file)
    unknown = sorted(set(doc) - _SECTIONS)
    if unknown:  # a misspelt [options] would otherwise silently run the default model
        raise ParameterError(f"{src}: unknown section(s) {', '.join(f'[{u}]' for u in unknown)}; "
                             f"allowed: {', '.join(f'[{k}]' for k in sorted(_SECTIONS))}")

    if "uncertainty" in doc:  # what is known of each input (model/uncertainty.py): checked here, used by vv/
        from amb_validate.model.uncertainty import parse_uncertainty

        parse_uncertainty(doc["uncertainty"], src)
    t1 = _section_quantities(doc, "table1", _TABLE1, src)
    t2 = _section_quantities(doc, "table2", _TABLE2, src)
    tx = _section_quantities(doc, "text", _TEXT, src)
    assumed, assumed_ranges = _assumed_quantities(doc, src)
    sha = hashlib.sha256(raw_bytes).hexdigest()
    _FILE_RANGES[(src, sha)] = (*_file_ranges(doc, src), *assumed_ranges)

    file_options = doc.get("options", {})
    if not isinstance(file_options, dict):
        raise ParameterError(f"{src}: [options] must be a table")
    try:
        _check_fields(ModelOptions(), file_options)
        opts = ModelOptions(**file_options)
    except ParameterError as exc:
        raise ParameterError(f"{src}: [options]: {exc}") from None
    if isinstance(options, ModelOptions):
        opts = options
    elif options:
        opts = opts.replace(**options)

    air_gap = t1["air_gap"] if opts.air_gap == "table1" else tx["air_gap"]
    amb = AMBParams(
        pole_area=t1["pole_area"], bias_current=t1["bias_current"], coil_turns=t1["coil_turns"],
        kp=t1["kp"], ki=t1["ki"], kd=t1["kd"], tau_d=t1["tau_d"], mu0=t1["mu0"], air_gap=air_gap,
        amplifier_gain=tx["amplifier_gain"], sensor_gain=tx["sensor_gain"],
        sensor_centre_voltage=tx["sensor_centre_voltage"], current_limit=assumed["current_limit"],
    )
    init = tuple(assumed["initial_rotor_displacement"])
    if len(init) != 4:
        raise ParameterError(f"{src}: assumed.initial_rotor_displacement must have 4 values (x_c1, y_c1, x_c2, y_c2)")
    rotor = RotorParams(
        mass=t2["rotor_mass"], transverse_moment=t2["transverse_moment"], polar_moment=t2["polar_moment"],
        unbalance_eccentricity=t2["unbalance_eccentricity"],
        # the paper prints magnitudes; gravity pulls down-and-left at 45 deg, i.e. towards -x and -y
        gravity=(-t2["gravity_x"], -t2["gravity_y"]),
        journal_radius=t2["journal_radius"], bearing_half_span=assumed["bearing_half_span"],
        sensor_half_span=assumed["sensor_half_span"], block_half_span=assumed["block_half_span"],
        initial_displacement=init, unbalance_phase=assumed["unbalance_phase"],
        backup_clearance=assumed["backup_clearance"], unbalance_couple=assumed["unbalance_couple"],
        unbalance_couple_phase=assumed["unbalance_couple_phase"],
    )
    n_per_end = int(round(tx["blocks_per_end"]))
    if n_per_end != tx["blocks_per_end"]:
        raise ParameterError(f"{src}: text.blocks_per_end must be a whole number")
    left, right = tuple(assumed["hole_angles_left"]), tuple(assumed["hole_angles_right"])
    for name, angles in (("hole_angles_left", left), ("hole_angles_right", right)):
        if len(angles) != n_per_end:
            raise ParameterError(f"{src}: assumed.{name} has {len(angles)} angles, blocks_per_end is {n_per_end}")
    blocks = BlockParams(
        blocks_per_end=n_per_end, mass=t2["block_mass"], radius=t2["block_radius"],
        hole_radius=t2["hole_radius"], contact_stiffness=tx["contact_stiffness"],
        contact_damping=tx["contact_damping"], pitch_radius=assumed["hole_pitch_radius"],
        hole_angles_left=left, hole_angles_right=right,
    )
    if blocks.hole_radius <= blocks.radius:
        raise ParameterError(f"{src}: table2.hole_radius must exceed table2.block_radius (no clearance)")
    result = Params(
        amb=amb, rotor=rotor, blocks=blocks, options=opts, speed=tx["speed"], duration=tx["duration"],
        source_file=src, source_sha256=sha,
        air_gap_readings=(("table1", t1["air_gap"]), ("text", tx["air_gap"])),
        allow_outside_ranges=allow_outside_ranges,
        defaults_used=tuple(k for k in _ASSUMED_OPTIONAL if k not in doc.get("assumed", {})),
    )
    _check_geometry(rotor, src)
    _check_holes(blocks, src)
    return result


def _section_quantities(doc, section, spec, src):
    table = doc.get(section)
    if not isinstance(table, dict):
        raise ParameterError(f"{src}: missing section [{section}]")
    unknown = sorted(set(table) - set(spec))
    if unknown:  # a misspelt or invented key would otherwise be ignored silently
        raise ParameterError(f"{src}: unknown key(s) {', '.join(f'{section}.{k}' for k in unknown)}; "
                             f"[{section}] has {', '.join(spec)}")
    values = {}
    for key, dimension in spec.items():
        if key not in table:
            raise ParameterError(f"{src}: missing key {section}.{key}")
        value = quantity_to_si(table[key], dimension, key=f"{section}.{key}", source=src)
        _check_sign(src, f"{section}.{key}", key, value, table[key]["value"])
        values[key] = value
    return values


def _check_sign(src, where, key, value, written):
    if key in _POSITIVE and not value > 0:
        raise ParameterError(f"{src}: {where} must be positive, got {written!r}")
    if key in _NON_NEGATIVE and value < 0:
        raise ParameterError(f"{src}: {where} must not be negative, got {written!r}")


def _assumed_quantities(doc, src):
    table = doc.get("assumed")
    if not isinstance(table, dict):
        raise ParameterError(f"{src}: missing section [assumed]")
    known = set(_ASSUMED) | set(_ASSUMED_OPTIONAL)
    unknown = sorted(set(table) - known)
    if unknown:  # a misspelt optional assumption would otherwise silently keep its default
        raise ParameterError(f"{src}: unknown assumption(s) {', '.join(f'[assumed.{k}]' for k in unknown)}; "
                             f"known: {', '.join(sorted(known))}")
    values = {}
    ranges = []
    spec = dict(_ASSUMED)
    for key, (dimension, default) in _ASSUMED_OPTIONAL.items():
        if key in table:
            spec[key] = dimension
        else:
            values[key] = default
            ranges += [r for r in _bundled_ranges() if r.key == f"assumed.{key}" and r.plausible]
    for key, dimension in spec.items():
        entry = table.get(key)
        where = f"assumed.{key}"
        if not isinstance(entry, dict):
            raise ParameterError(f"{src}: missing table [{where}]")
        for required in _ASSUMPTION_REQUIRED:
            if required not in entry:
                raise ParameterError(f"{src}: [{where}] needs a '{required}' (every assumption states its value, "
                                     "unit and reason)")
        extra = sorted(set(entry) - set(_ASSUMPTION_KEYS) - {"note"})
        if extra:
            raise ParameterError(f"{src}: [{where}] has unknown key(s) {', '.join(extra)}; an assumption has "
                                 f"{', '.join(_ASSUMPTION_KEYS)} (and note)")
        rng = entry.get("range")
        if rng is not None and not (isinstance(rng, list) and len(rng) == 2 and all(_is_number(v) for v in rng)
                                    and rng[0] <= rng[1]):
            raise ParameterError(f"{src}: {where}.range must be [low, high] (two numbers, low <= high), got {rng!r}")
        raw = entry["value"]
        if key in _ASSUMED_LISTS and not isinstance(raw, list):
            size = _ASSUMED_LISTS[key]
            raise ParameterError(f"{src}: {where} must be a list of {size or 'blocks_per_end'} numbers "
                                 f"[a, b, ...], got {raw!r}")
        if key not in _ASSUMED_LISTS and isinstance(raw, list):
            raise ParameterError(f"{src}: {where} must be one number, got the list {raw!r}")
        items = raw if isinstance(raw, list) else [raw]
        for item in items:
            if not _is_number(item):
                raise ParameterError(f"{src}: {where} = {item!r} is not a number")
        converted = [quantity_to_si({"value": v, "unit": entry["unit"]}, dimension, key=where, source=src) for v in items]
        values[key] = converted if isinstance(raw, list) else converted[0]
        if rng is None:  # the value is the file's own (e.g. measured): the paper's range only names what it assumed
            ranges += [r for r in _bundled_ranges() if r.key == where and r.plausible]
            continue
        factor = quantity_to_si({"value": 1.0, "unit": entry["unit"]}, dimension, key=where, source=src)
        ranges.append(ParamRange(where, _ASSUMED_FIELDS[key], rng[0] * factor, rng[1] * factor, factor, entry["unit"],
                                 str(entry["reason"]), dimension == "angle", plausible=True))
    return values, ranges


def _is_number(value) -> bool:
    """A finite int or float from TOML (booleans are not numbers here)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _check_geometry(rotor: RotorParams, src: str) -> None:
    if not rotor.polar_moment < 2 * rotor.transverse_moment:
        raise ParameterError(f"{src}: polar moment must be below twice the transverse moment for a rigid body")


#: relative tolerance of the hole-overlap check (angles written in degrees round to ~1e-16)
_HOLE_OVERLAP_RTOL = 1e-9


def _check_holes(blocks: BlockParams, src: str) -> None:
    """The holes of one end must not overlap: centres 2 r_p sin(Δα/2) apart, at least 2 R_h (walls may touch).

    Four holes at one angle would put four blocks in one hole, each blind to the others (the model has no
    block-block contact).
    """
    for side, angles in (("left", blocks.hole_angles_left), ("right", blocks.hole_angles_right)):
        for i in range(len(angles)):
            for j in range(i + 1, len(angles)):
                distance = 2.0 * blocks.pitch_radius * abs(math.sin(0.5 * (angles[j] - angles[i])))
                if distance < 2.0 * blocks.hole_radius * (1.0 - _HOLE_OVERLAP_RTOL):
                    raise ParameterError(
                        f"{src}: assumed.hole_angles_{side}: holes {i + 1} and {j + 1} "
                        f"({math.degrees(angles[i]):g} and {math.degrees(angles[j]):g} deg) overlap: their centres are "
                        f"{1e3 * distance:.4g} mm apart at pitch radius {1e3 * blocks.pitch_radius:g} mm, less than "
                        f"two hole radii ({2e3 * blocks.hole_radius:g} mm)")


# ---------------------------------------------------------------------------------------------
# Physical ranges: one validator for a parameter set, wherever it comes from
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ParamRange:
    """The range of one parameter: ``key`` as the file names it, ``field`` the Params path it checks
    (``"amb.air_gap"``; ``"-rotor.gravity[0]"`` a component), ``low``/``high`` [SI], the unit and factor
    the file writes it in, the reason, whether it is an angle (compared modulo a turn), and whether it is a
    *plausible* range (an [assumed] entry's guess: outside it is a note, :func:`plausibility_notes`) rather
    than a physical limit ([ranges]: outside it is refused, :func:`outside_ranges`)."""

    key: str
    field: str
    low: float
    high: float
    factor: float
    unit: str
    reason: str
    angle: bool = False
    plausible: bool = False


#: ranges of the files loaded so far, by (file, sha256): a file's [ranges] and [assumed] ranges
_FILE_RANGES: dict[tuple[str, str], tuple[ParamRange, ...]] = {}


def _file_ranges(doc, src, *, fallback=True) -> list[ParamRange]:
    """The [ranges] of a parameter document; entries it leaves out come from the bundled paper.toml."""
    table = doc.get("ranges", {})
    if not isinstance(table, dict):
        raise ParameterError(f"{src}: [ranges] must be a table of [ranges.table1], [ranges.table2], [ranges.text], "
                             "[ranges.assumed]")
    unknown = sorted(set(table) - set(_RANGE_FIELDS))
    if unknown:
        raise ParameterError(f"{src}: unknown table(s) {', '.join(f'[ranges.{u}]' for u in unknown)}; "
                             f"[ranges] has {', '.join(_RANGE_FIELDS)}")
    out = []
    defaults = {r.key: r for r in _bundled_ranges()} if fallback else {}
    for section, fields in _RANGE_FIELDS.items():
        entries = table.get(section, {})
        if not isinstance(entries, dict):
            raise ParameterError(f"{src}: [ranges.{section}] must be a table")
        extra = sorted(set(entries) - set(fields))
        if extra:
            raise ParameterError(f"{src}: unknown key(s) {', '.join(f'ranges.{section}.{k}' for k in extra)}")
        for key, path in fields.items():
            where = f"{section}.{key}"
            if key not in entries:
                if where in defaults:
                    out.append(defaults[where])
                    continue
                raise ParameterError(f"{src}: missing ranges.{where} (every printed value has a range and a reason)")
            out.append(_range_entry(entries[key], where, path, _DIMENSION_OF[section][key], src))
    return out


def _range_entry(entry, where, path, dimension, src) -> ParamRange:
    if not isinstance(entry, dict) or set(entry) != {"range", "unit", "reason"}:
        raise ParameterError(f"{src}: ranges.{where} must be {{ range = [low, high], unit = \"...\", reason = \"...\" }}")
    rng = entry["range"]
    if not (isinstance(rng, list) and len(rng) == 2 and all(_is_number(v) for v in rng) and rng[0] <= rng[1]):
        raise ParameterError(f"{src}: ranges.{where}.range must be [low, high] (two numbers, low <= high), got {rng!r}")
    if not isinstance(entry["reason"], str) or not entry["reason"].strip():
        raise ParameterError(f"{src}: ranges.{where}.reason must say why the range is what it is")
    factor = quantity_to_si({"value": 1.0, "unit": entry["unit"]}, dimension, key=f"ranges.{where}", source=src)
    return ParamRange(where, path, rng[0] * factor, rng[1] * factor, factor, entry["unit"], entry["reason"])


_BUNDLED: list = []


def _bundled_ranges() -> tuple[ParamRange, ...]:
    """The ranges of the bundled paper.toml ([ranges] and [assumed]), read once."""
    if not _BUNDLED:
        doc, _ = read_toml(DEFAULT_PARAMS_FILE, what="parameter TOML file")
        src = str(DEFAULT_PARAMS_FILE)
        out = _file_ranges(doc, src, fallback=False)
        for key, entry in doc["assumed"].items():
            dimension = {**_ASSUMED, **{k: d for k, (d, _) in _ASSUMED_OPTIONAL.items()}}[key]
            factor = quantity_to_si({"value": 1.0, "unit": entry["unit"]}, dimension, key=key, source=src)
            lo, hi = entry["range"]
            out.append(ParamRange(f"assumed.{key}", _ASSUMED_FIELDS[key], lo * factor, hi * factor, factor,
                                  entry["unit"], entry["reason"], dimension == "angle", plausible=True))
        _BUNDLED.append(tuple(out))
    return _BUNDLED[0]


def _field_values(params: "Params", path: str) -> list[float]:
    return _accessor(path)(params)


@functools.lru_cache(maxsize=None)
def _accessor(path: str):
    """A function Params -> the values [SI] the range ``path`` checks (built once per path: every
    ``Params.replace`` runs the check)."""
    sign = -1.0 if path.startswith("-") else 1.0
    path = path.lstrip("-")
    if path.startswith("air_gap_readings."):
        name = path.split(".", 1)[1]

        def reading(params):
            if name == params.options.air_gap:
                return [params.amb.air_gap]
            return [v for k, v in params.air_gap_readings if k == name]
        return reading
    index = None
    if path.endswith("]"):
        path, index = path[:-1].split("[")
        index = int(index)
    parts = path.split(".")

    def values(params):
        obj = params
        for part in parts:
            obj = getattr(obj, part)
        if index is not None:
            obj = obj[index]
        if isinstance(obj, (tuple, list)):
            return [sign * float(v) for v in obj]
        return [sign * float(obj)]
    return values


def _ranges_of(params: "Params") -> tuple[ParamRange, ...]:
    return _FILE_RANGES.get((params.source_file, params.source_sha256)) or _bundled_ranges()


def _outside(rng: ParamRange, value: float) -> bool:
    if rng.angle:  # any angle is physical: compare the angle brought into the range's first turn
        turns = math.floor((value - rng.low) / (2.0 * math.pi))
        value -= turns * 2.0 * math.pi
    return not rng.low <= value <= rng.high * (1 + 1e-12) + 1e-300


def _first_outside(params: "Params", rng: ParamRange):
    """The first value of ``params`` outside ``rng`` [SI], or None."""
    for value in _field_values(params, rng.field):
        if rng.field == "rotor.backup_clearance" and value == 0:
            continue  # the documented switch: no touchdown check
        if _outside(rng, value):
            return value
    return None


def _unit_text(rng: ParamRange) -> str:
    return "" if rng.unit in ("1", "") else f" {rng.unit}"


def outside_ranges(params: "Params") -> list[str]:
    """Every value of ``params`` outside its physical limits (``[ranges]``), as ``"table1.air_gap = 250 mm
    is outside its physical limits [0.05, 3] mm (reason)"`` lines (empty for a set inside every limit).
    Outputs record this in their provenance.  Plausible ranges of assumptions: :func:`plausibility_notes`."""
    lines = []
    for rng in _ranges_of(params):
        value = None if rng.plausible else _first_outside(params, rng)
        if value is not None:
            unit = _unit_text(rng)
            lines.append(f"{rng.key} = {value / rng.factor:.6g}{unit} is outside its physical limits "
                         f"[{rng.low / rng.factor:g}, {rng.high / rng.factor:g}]{unit} ({rng.reason})")
    return lines


def _first_sentence(text: str) -> str:
    """The reason's first sentence (``eq. 11``, ``Fig. 3`` do not end one: a sentence ends before a capital)."""
    import re

    head = re.split(r"(?<=\.)\s+(?=[A-Z])", text.strip(), maxsplit=1)[0]
    return head.rstrip(".")


def plausibility_notes(params: "Params") -> list[str]:
    """Every assumption of ``params`` outside its *plausible* range (an [assumed] entry's ``range``: what the
    paper guessed for a value it does not print), as one note each; empty when all lie inside.  Such a value
    is used as given (a rig's own span is no guess); only the physical limits refuse (:func:`outside_ranges`).
    """
    bundled = {r.key: r for r in _bundled_ranges() if r.plausible}
    notes = []
    for rng in _ranges_of(params):
        value = _first_outside(params, rng) if rng.plausible else None
        if value is None:
            continue
        paper = bundled.get(rng.key)
        whose = ("the paper's plausible range" if paper is not None and (paper.low, paper.high) == (rng.low, rng.high)
                 else "the plausible range its file states")
        unit = _unit_text(rng)
        notes.append(f"{rng.key} = {value / rng.factor:.6g}{unit} is outside {whose} "
                     f"[{rng.low / rng.factor:g}, {rng.high / rng.factor:g}]{unit} ({_first_sentence(rng.reason)}); "
                     "used as given: a value of this rig, inside the physical limits")
    return notes


def check_params(params: "Params") -> None:
    """The one validator of a parameter set (files, sweep grids, ``Params.replace``, Python).

    Refuses physically impossible sets always (non-finite numbers, masses, gaps, moments or gains of
    the wrong sign, a hole no larger than its block, a touchdown clearance not inside the air gap,
    blocks together heavier than the rotor) and values outside their physical limits
    (:func:`outside_ranges`) unless ``params.allow_outside_ranges``.  An assumption outside its plausible
    range is no error (:func:`plausibility_notes` names it).  Raises ParameterError naming the parameter
    (and file).
    """
    src = f"{params.source_file}: " if params.source_file else ""
    a, r, b = params.amb, params.rotor, params.blocks
    numbers = {**{f"amb.{k}": v for k, v in vars(a).items()}, **{f"rotor.{k}": v for k, v in vars(r).items()},
               **{f"blocks.{k}": v for k, v in vars(b).items()}, "speed": params.speed, "duration": params.duration}
    for name, value in numbers.items():
        for v in (value if isinstance(value, (tuple, list)) else (value,)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ParameterError(f"{src}{name} = {v!r} is not a finite number")
    # what the equations divide by or take a power of: the model means nothing without it (gains of the
    # wrong sign are only implausible: their ranges say so, and the closed loop is then refused as unstable)
    positive = {"amb.pole_area": a.pole_area, "amb.bias_current": a.bias_current, "amb.coil_turns": a.coil_turns,
                "amb.tau_d": a.tau_d, "amb.mu0": a.mu0, "amb.air_gap": a.air_gap, "amb.sensor_gain": a.sensor_gain,
                "rotor.mass": r.mass, "rotor.transverse_moment": r.transverse_moment,
                "rotor.journal_radius": r.journal_radius, "blocks.mass": b.mass, "blocks.radius": b.radius,
                "blocks.hole_radius": b.hole_radius, "blocks.blocks_per_end": b.blocks_per_end,
                "duration": params.duration}
    for name, value in positive.items():
        if not value > 0:
            raise ParameterError(f"{src}{name} = {value!r} must be positive")
    for name, value in {"rotor.polar_moment": r.polar_moment, "rotor.unbalance_eccentricity": r.unbalance_eccentricity,
                        "rotor.unbalance_couple": r.unbalance_couple,
                        "blocks.contact_stiffness": b.contact_stiffness, "blocks.contact_damping": b.contact_damping,
                        "rotor.backup_clearance (0: no touchdown check)": r.backup_clearance}.items():
        if value < 0:
            raise ParameterError(f"{src}{name} = {value!r} must not be negative")
    if not b.hole_radius > b.radius:
        raise ParameterError(f"{src}blocks.hole_radius {b.hole_radius:g} m must exceed blocks.radius {b.radius:g} m")
    if r.backup_clearance > a.air_gap * (1 + 1e-12):
        raise ParameterError(f"{src}rotor.backup_clearance {1e3 * r.backup_clearance:g} mm must not exceed the "
                             f"air gap {1e3 * a.air_gap:g} mm (the rotor would hit the magnet poles before the "
                             "touchdown bearing)")
    if not b.n_blocks * b.mass < r.mass:
        raise ParameterError(f"{src}{b.n_blocks} blocks of {1e3 * b.mass:g} g weigh more than the {r.mass:g} kg rotor "
                             "whose holes hold them")
    if params.allow_outside_ranges:
        return
    outside = outside_ranges(params)
    if outside:
        more = f" (and {len(outside) - 1} more)" if len(outside) > 1 else ""
        raise ParameterError(f"{src}{outside[0]}{more}; pass --allow-outside-ranges (allow_outside_ranges=True) "
                             "to run it anyway")


def check_rpm(params: "Params | None", rpm, what: str = "--rpm") -> float:
    """A shaft speed [r/min] checked like the parameter file's ``text.speed`` (positive, finite, inside its
    range unless ``params.allow_outside_ranges``): ``simulate --rpm 1e9`` and a sweep's grid speed 1e9 are
    refused alike.  ``params`` None: the bundled paper.toml's range (for the speeds a recording states,
    which are read before any parameter file, and typed speeds of commands that run no model).  Returns
    the speed [r/min]; ParameterError naming ``what``."""
    try:
        value = float(rpm)
    except (TypeError, ValueError):
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise ParameterError(f"{what} {rpm!r}: a shaft speed must be a positive number of r/min")
    omega = value * 2.0 * math.pi / 60.0
    if params is None:
        rng = speed_range()
        if _outside(rng, omega):
            raise ParameterError(f"{what} {value:g} r/min is outside the plausible range of shaft speeds "
                                 f"[{rng.low / rng.factor:g}, {rng.high / rng.factor:g}] r/min ({rng.reason})")
        return value
    try:
        params.replace(speed=omega)
    except ParameterError as exc:
        raise ParameterError(f"{what} {value:g}: {exc}") from None
    return value


def speed_range(params: "Params | None" = None) -> ParamRange:
    """The ``text.speed`` range [rad/s] of ``params``' file (default: the bundled paper.toml's)."""
    ranges = _bundled_ranges() if params is None else _ranges_of(params)
    return next(r for r in ranges if r.key == "text.speed")
