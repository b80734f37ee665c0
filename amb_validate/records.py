"""From a file to a record in the common data model: which rig applies, and :func:`load_record`.

A raw recording (TDMS, LVM, CSV) holds probe volts, or displacement already scaled by the acquisition;
what turns its channels into ``displacement(time, plane, axis)`` is a rig (:mod:`amb_validate.calibration`).
:func:`find_rig` looks for one in this order, and the record says which it used (``attrs["rig_source"]``):

1. the rig given by the caller (``--rig FILE``, a :class:`~amb_validate.calibration.Rig` or a path);
2. a rig file beside the recording, named after it: ``X.rig.toml`` for ``X.tdms`` / ``X.lvm`` / ``X.csv``
   (draft one with ``amb-validate rig init X.tdms``);
3. the recording's own properties: a file (TDMS root) property ``rig_toml`` holding the text of a rig
   file, or the ``emulator_chain`` a recording made by ``amb-validate synth`` carries;
4. the channel-name convention, for channels already in a length unit (µm, mm, m: a DAQmx custom
   scale): one channel per plane and axis named ``left_x``, ``Left X``, ``L-X``, ``x_left``, ``left/x``, ...
   (plane ``left|right|l|r`` and axis ``x|y``, in either order, separated by nothing, a space, ``_``,
   ``-``, ``.`` or ``/``, case-insensitive, after an optional prefix such as ``Displacement/``).  Each such
   channel reads the shaft position along its rotor axis (angle 0° for x, 90° for y, sign +1).  A channel
   named ``keyphasor``, ``kp``, ``key``, ``once_per_rev``, ``1xrev``, ``tacho`` or ``tach`` is the
   keyphasor (automatic threshold).

Probe volts need a sensitivity, which only a rig file or the file's properties can give; without them
:func:`load_record` says so and how to make one.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import warnings
from pathlib import Path

import xarray as xr

from amb_validate.calibration import AXES, PLANES, Keyphasor, Probe, Rig, load_rig, rig_from_toml, to_displacement
from amb_validate.errors import ChannelError, DataQualityWarning, FormatError, InputError, RigError

__all__ = [
    "load_record",
    "record_for",
    "find_rig",
    "sidecar_rig_path",
    "rig_from_properties",
    "rig_from_channel_names",
    "recorded_simulation_settings",
    "model_setup",
    "ModelSetup",
    "matched_model",
    "draft_rig_toml",
    "read_options_for",
    "NETCDF_SUFFIXES",
    "RIG_PROPERTY",
    "SIDECAR_SUFFIX",
]

NETCDF_SUFFIXES = (".nc", ".nc4", ".netcdf", ".cdf")
#: the file property holding a rig file's text (TDMS root property)
RIG_PROPERTY = "rig_toml"
#: ``X.rig.toml`` beside ``X.tdms``
SIDECAR_SUFFIX = ".rig.toml"

_SEP = r"[\s_\-./]*"
_PLANE = r"(?P<plane>left|right|l|r)"
_AXIS = r"(?P<axis>x|y)"
_START = r"(?:^|.*[\s_\-./])"
_NAME_PATTERNS = (re.compile(f"{_START}{_PLANE}{_SEP}{_AXIS}$", re.I), re.compile(f"{_START}{_AXIS}{_SEP}{_PLANE}$", re.I))
_KEYPHASOR_NAME = re.compile(r"(?:^|.*[\s_\-./])(key[\s_\-]?phasor|kp|key|once[\s_\-]?per[\s_\-]?rev|1x[\s_\-]?rev|tacho|tach)$",
                             re.I)
_PLANE_NAMES = {"left": "left", "l": "left", "right": "right", "r": "right"}


# --- where the rig comes from ----------------------------------------------------------------------


def sidecar_rig_path(path) -> Path:
    """``X.rig.toml`` beside the recording ``X.<suffix>`` (whether it exists or not)."""
    p = Path(path)
    return p.with_name(p.stem + SIDECAR_SUFFIX)


def _describe_channels(rig: Rig) -> str:
    parts = [f"{p.channel} -> {p.plane}/{p.axis}" for p in rig.probes]
    if rig.keyphasor:
        parts.append(f"{rig.keyphasor.channel} -> keyphasor")
    return ", ".join(parts)


def rig_from_properties(raw: xr.Dataset) -> Rig | None:
    """The rig a recording carries in its own properties, or None.

    A file property ``rig_toml`` (the text of a rig file), else the ``emulator_chain`` of a recording
    made by ``amb-validate synth`` (its probes, keyphasor and board exactly).  Errors in either name
    the file and the property.
    """
    source = str(raw.attrs.get("source_file", "<dataset>"))
    text = raw.attrs.get(RIG_PROPERTY)
    if text:
        where = f"{source} (property {RIG_PROPERTY})"
        base = Path(source).parent if not source.startswith("<") else None  # [model] params beside the recording
        return dataclasses.replace(rig_from_toml(str(text), where=where, base_dir=base),
                                   source=f"the recording's property {RIG_PROPERTY}")
    chain_json = raw.attrs.get("emulator_chain")
    if chain_json:
        return _rig_from_emulator_chain(raw, str(chain_json), source)
    return None


def _rig_from_emulator_chain(raw: xr.Dataset, chain_json: str, source: str) -> Rig:
    from amb_validate.emulator import SensorChain, rig_file_text

    where = f"{source} (property emulator_chain)"
    try:
        doc = json.loads(chain_json)
        if not isinstance(doc, dict):  # a list, null, a number or a string: AttributeError on .items() before
            raise ValueError(f"expected a JSON object of the sensor chain's settings, got {type(doc).__name__}")
        fields = {f.name for f in dataclasses.fields(SensorChain)}
        values = {k: (tuple(v) if k == "probe_angles" else v) for k, v in doc.items() if k in fields}
        chain = SensorChain(**values)
        planes = json.loads(str(raw.attrs.get("emulator_planes", '["left", "right"]')))
        if not (isinstance(planes, list) and planes and all(isinstance(p, str) for p in planes)):
            raise ValueError(f"property emulator_planes: expected a list of plane names, got {planes!r}")
        text = rig_file_text(chain, name="amb_validate rig emulator (from the recording's properties)", planes=planes)
    except (TypeError, ValueError, InputError) as exc:
        raise RigError(f"{where}: not a usable emulator chain ({' '.join(str(exc).split())[:200]})") from None
    rig = rig_from_toml(text, where=where)
    return dataclasses.replace(rig, source="the recording's properties (emulator_chain: made by amb-validate synth)")


def _file_names(raw: xr.Dataset) -> dict[str, str]:
    """``{channel name in the file: variable name}`` of the 1-D channels (readers keep the file's name,
    e.g. ``Displacement/left_x``, in ``attrs["original_name"]`` and name the variable netCDF-safe)."""
    from amb_validate.io.names import original_names

    return {orig: var for var, orig in original_names(raw).items() if raw[var].ndim == 1}


def rig_from_channel_names(raw: xr.Dataset) -> Rig | None:
    """A rig from the channel-name convention (module docstring) for channels in a length unit, or None.

    None unless every plane found has one x and one y channel, all in a length unit; ambiguous names
    (two channels for one slot) are a ChannelError naming them.
    """
    from amb_validate.calibration import _dimension  # the rig's own unit test

    slots: dict[tuple[str, str], list[str]] = {}
    variable = _file_names(raw)  # {name in the file: variable}: rigs name channels as the file does
    for name, var in variable.items():
        for pattern in _NAME_PATTERNS:
            m = pattern.match(name)
            if m:
                slots.setdefault((_PLANE_NAMES[m["plane"].lower()], m["axis"].lower()), []).append(name)
                break
    if not slots:
        return None
    source = str(raw.attrs.get("source_file", "<dataset>"))
    units = {n: str(raw[variable[n]].attrs.get("units", "")) for names in slots.values() for n in names}
    if not all(_dimension(u) == "length" for u in units.values()):
        return None  # probe volts (or unknown units): a sensitivity is needed, no convention gives it
    for slot, names in slots.items():
        if len(names) > 1:
            raise ChannelError(f"{source}: channels {', '.join(map(repr, names))} all name {slot[0]} {slot[1]}; "
                               "give a rig file (--rig) that says which is which")
    probes = []
    for plane in PLANES:
        present = [a for a in AXES if (plane, a) in slots]
        if not present:
            continue
        if len(present) == 1:
            return None  # a plane needs two channels
        for axis in AXES:
            probes.append(Probe(slots[plane, axis][0], plane, axis, 0.0 if axis == "x" else math.pi / 2, None, 0.0, 1))
    keyphasors = [n for n in variable if _KEYPHASOR_NAME.match(n)]
    keyphasor = Keyphasor(keyphasors[0]) if len(keyphasors) == 1 else None
    rig = Rig(probes=tuple(probes), keyphasor=keyphasor, name="channel-name convention")
    return dataclasses.replace(rig, source=f"the channel-name convention ({_describe_channels(rig)}; angle 0/90 deg, "
                                           "sign +1)")


def find_rig(raw: xr.Dataset, rig=None) -> Rig | None:
    """The rig for a raw recording, in the order of the module docstring; None if nothing applies.

    Parameters
    ----------
    raw : xarray.Dataset
        From :func:`amb_validate.io.read` (its ``source_file`` locates a rig file beside it).
    rig : Rig or path, optional
        Given by the caller: used as it is (a path is read with :func:`load_rig`).

    Returns
    -------
    Rig or None
        With ``Rig.source`` saying where it came from.
    """
    if isinstance(rig, Rig):
        return rig if rig.source else dataclasses.replace(rig, source=f"rig {rig.label}")
    if rig is not None:
        loaded = load_rig(rig)
        return dataclasses.replace(loaded, source=f"rig file {loaded.path}")
    source = raw.attrs.get("source_file")
    if source:
        sidecar = sidecar_rig_path(source)
        if sidecar.is_file():
            loaded = load_rig(sidecar)
            return dataclasses.replace(loaded, source=f"rig file {loaded.path} (beside the recording)")
    return rig_from_properties(raw) or rig_from_channel_names(raw)


# --- what the file says about how it was made ------------------------------------------------------


def recorded_simulation_settings(attrs) -> dict:
    """How a recording says it was made, as defaults for simulating it: ``{"blocks": bool,
    "model_options": dict}`` (each key only if the file says), from the properties ``blocks``
    (``yes``/``no``) and ``model_options_requested`` (JSON) that ``amb-validate synth`` writes.  {} for
    a recording that says nothing."""
    out: dict = {}
    blocks = str(attrs.get("blocks", "")).strip().lower()
    if blocks in ("yes", "no", "true", "false", "1", "0"):
        out["blocks"] = blocks in ("yes", "true", "1")
    text = attrs.get("model_options_requested")
    if text:
        try:
            options = json.loads(str(text))
        except ValueError:
            options = None
        if isinstance(options, dict) and options:
            out["model_options"] = options
    return out


def recorded_settings(record: xr.Dataset) -> dict:
    """The settings a loaded record says it was made with (``attrs["recorded_settings"]``, put there by
    :func:`load_record`), {} when it says nothing."""
    try:
        out = json.loads(record.attrs.get("recorded_settings") or "{}")
    except (TypeError, ValueError):
        return {}
    return out if isinstance(out, dict) else {}


#: how a note tells which model settings came from the recording
OVERRIDE_HINT = "override with --blocks/--no-blocks, --model-option KEY=VALUE"
#: how notes and provenance name a setting taken from the package (no flag, rig file or recording said it)
PACKAGE_DEFAULT = "package default"


@dataclasses.dataclass(frozen=True)
class ModelSetup:
    """The model a command runs, and where each of its settings came from (:func:`model_setup`).

    Attributes
    ----------
    params : Params  with the options, running speed and touchdown clearance applied
    blocks : bool  assault blocks in the model
    options : dict  model options set on top of the parameter file's ``[options]`` (flags, rig, recording)
    sources : dict  {setting: {"value": ..., "source": ...}}: ``params``, ``blocks``, ``amb_force_law``,
        every other option set, ``running_speed_rpm``, ``touchdown_clearance_m``; a source is ``"flag"``,
        ``"rig file PATH [model]"``, ``"recording"``, ``"parameter file"`` or :data:`PACKAGE_DEFAULT`
    notes : tuple of str  one line each (the commands print them as ``note: ...``)
    rig_model : RigModel or None  the rig file's ``[model]`` section, if any
    """

    params: object
    blocks: bool
    options: dict
    sources: dict
    notes: tuple
    rig_model: object = None

    @property
    def rpm(self) -> float:
        """The running speed [r/min] (``params.speed``: flag, rig file, else the parameter file's)."""
        return self.params.speed * 30.0 / math.pi

    def to_dict(self) -> dict:
        """For the provenance: every setting with its value and source, and the notes."""
        return {"settings": self.sources, "notes": list(self.notes)}


def _rig_model_of(record, rig):
    """(RigModel or None, the rig file it came from) of a rig given (Rig or path) or of a loaded record
    (its ``calibration`` attribute holds the rig's ``[model]``)."""
    from amb_validate.calibration import RigModel

    if rig is not None:
        r = rig if isinstance(rig, Rig) else load_rig(rig)
        return r.model, r.path or r.source or "<rig>"
    if record is None:
        return None, None
    try:
        cal = json.loads(record.attrs.get("calibration") or "{}")
    except (TypeError, ValueError):
        return None, None
    doc = cal.get("model") if isinstance(cal, dict) else None
    if not doc:
        return None, None
    speed = doc.get("running_speed_rpm")
    model = RigModel(params=doc.get("params"), blocks=doc.get("blocks"),
                     options=tuple(sorted((doc.get("options") or {}).items())),
                     touchdown_clearance=doc.get("touchdown_clearance_m"),
                     running_speed=None if speed is None else float(speed) * math.pi / 30.0)
    return model, cal.get("rig_file") or cal.get("rig_source") or "<rig>"


def _yes_no(value: bool) -> str:
    return "yes" if value else "no"


def model_setup(record: xr.Dataset | None = None, *, rig=None, params=None, model_options=None,
                blocks: bool | None = None, rpm: float | None = None, allow_outside_ranges: bool = False,
                default_blocks: bool | None = True, default_options: dict | None = None, with_speed: bool = False,
                baseline: xr.Dataset | None = None, purpose: str = "simulation") -> ModelSetup:
    """The one place that decides the model a command runs (compare, identify, runup, sensitivity,
    stability, simulate, synth, sweep): each setting from, in this order,

    1. the command's flags (``params``, ``model_options``, ``blocks``, ``rpm``);
    2. the rig file's ``[model]`` section (``rig``, or the rig ``record`` was calibrated with);
    3. the recording's own properties (the blocks and options ``amb-validate synth`` wrote into it);
    4. the package: the bundled ``paper.toml`` (its ``[options]``, its speed), ``default_blocks``, and the
       command's ``default_options`` (e.g. sensitivity's pid_nonlinear, which only the bundled file yields
       to: a user's parameter file states its own options).

    Every setting that came from the rig file, the recording or the package is named in a note (the
    commands print them as ``note:`` lines) and in :attr:`ModelSetup.sources` (the provenance).  With a
    ``baseline`` (the same rig without blocks), ``record`` is the run with blocks whatever it says (a
    contradiction is warned).

    Parameters
    ----------
    record : a record from :func:`load_record`, or None (commands without a recording)
    rig : Rig or rig file, or None (the rig ``record`` was calibrated with)
    params : Params (used as it is, with the options on top; e.g. identified parameters), a parameter file,
        or None (the rig file's ``[model] params``, else the bundled ``paper.toml``)
    model_options : dict of option overrides;  blocks : bool or None;  rpm : running speed [r/min] or None
    allow_outside_ranges : load a parameter file with values outside their physical limits
    default_blocks : the package's blocks setting for this command (None: the command does not use it)
    default_options : the command's package default options (under a user's parameter file)
    with_speed : the command uses the running speed (stability, simulate, synth, sweep): note its source
    purpose : the word the notes start with ("simulation", "identification", "model")

    Returns
    -------
    ModelSetup
    """
    from amb_validate.model.params import DEFAULT_PARAMS_FILE, Params, check_rpm, load_params, plausibility_notes

    notes: list[str] = []
    sources: dict = {}
    rig_model, rig_file = _rig_model_of(record, rig)
    in_rig = f"the rig file's [model] ({rig_file})"
    recorded = recorded_settings(record) if record is not None else {}
    if baseline is not None:
        _warn_baseline_contradictions(record, baseline)
        recorded.pop("blocks", None)

    # --- the parameter file -------------------------------------------------------------------------
    given = dict(model_options or {})
    rig_options = rig_model.options_dict if rig_model is not None else {}
    rec_options = recorded.get("model_options", {})
    if isinstance(params, Params):
        source, params_file = "flag", params.source_file
    elif params is not None:
        source, params_file = "flag", str(params)
    elif rig_model is not None and rig_model.params:
        source, params_file = f"rig file {rig_file} [model]", rig_model.params
        notes.append(f"{purpose}: parameters {params_file} from {in_rig}")
    else:
        source, params_file = PACKAGE_DEFAULT, str(DEFAULT_PARAMS_FILE)
        notes.append(f"{purpose}: parameters from the bundled paper.toml ({PACKAGE_DEFAULT}: the paper's rig; give "
                     "--params FILE or [model] params in the rig file)")
    sources["params"] = {"value": params_file, "source": source}
    # the bundled file's [options] and speed are the package's; a user's file states its own (and a Params
    # object is used as it is)
    bundled = bool(params_file) and Path(params_file).resolve() == DEFAULT_PARAMS_FILE.resolve()
    command_defaults = dict(default_options or {}) if bundled and not isinstance(params, Params) else {}
    used = {**command_defaults, **rec_options, **rig_options, **given}
    if isinstance(params, Params):
        model = params.replace(options=params.options.replace(**used)) if used else params
    else:
        model = load_params(params_file, options=used or None, allow_outside_ranges=allow_outside_ranges)

    # --- options: which came from where ---------------------------------------------------------------
    for key, value in used.items():
        where = ("flag" if key in given else f"rig file {rig_file} [model]" if key in rig_options else
                 "recording" if key in rec_options else PACKAGE_DEFAULT)
        sources[key] = {"value": value, "source": where}
    from_rig = [f"{k}={v}" for k, v in rig_options.items() if k not in given]
    if from_rig:
        notes.append(f"{purpose}: {', '.join(from_rig)} from {in_rig}")
    law = model.options.amb_force_law
    if "amb_force_law" not in used:
        what = "the bundled paper.toml's [options] (" + PACKAGE_DEFAULT + ")" if bundled else \
            "the parameter file's [options]"
        sources["amb_force_law"] = {"value": law, "source": PACKAGE_DEFAULT if bundled else "parameter file"}
        notes.append(f"{purpose}: force law {law} from {what}; override with --model-option amb_force_law=...")
    elif sources["amb_force_law"]["source"] == PACKAGE_DEFAULT:
        notes.append(f"{purpose}: force law {law} ({PACKAGE_DEFAULT} of this command); override with "
                     "--model-option amb_force_law=...")

    # --- blocks ---------------------------------------------------------------------------------------
    from_recording = [f"{k}={v}" for k, v in rec_options.items() if k not in given and k not in rig_options]
    if blocks is not None:
        use_blocks, where = bool(blocks), "flag"
    elif baseline is not None:
        use_blocks, where = True, "--baseline (MEASURED is the run with blocks)"
    elif rig_model is not None and rig_model.blocks is not None:
        use_blocks, where = bool(rig_model.blocks), f"rig file {rig_file} [model]"
        notes.append(f"{purpose}: blocks {_yes_no(use_blocks)} from {in_rig}; override with --blocks/--no-blocks")
    elif "blocks" in recorded:
        use_blocks, where = bool(recorded["blocks"]), "recording"
        from_recording.insert(0, f"blocks {_yes_no(use_blocks)}")
    elif default_blocks is None:  # the command does not use the setting (a sweep runs both)
        use_blocks, where = True, "not used"
    else:
        use_blocks, where = bool(default_blocks), PACKAGE_DEFAULT
        said = "nothing in the recording" if record is not None else "no recording"
        notes.append(f"{purpose}: blocks {_yes_no(use_blocks)} ({PACKAGE_DEFAULT}: no --blocks/--no-blocks, no "
                     f"[model] blocks in a rig file, {said})")
    sources["blocks"] = {"value": use_blocks, "source": where}
    if from_recording:
        notes.append(f"{purpose}: {', '.join(from_recording)} from MEASURED's properties (how it was made); "
                     f"{OVERRIDE_HINT}")

    # --- running speed and touchdown clearance ------------------------------------------------------
    changes = {}
    if rpm is not None:
        check_rpm(model, rpm)
        changes["speed"], where = float(rpm) * math.pi / 30.0, "flag"
    elif rig_model is not None and rig_model.running_speed is not None:
        check_rpm(model, rig_model.running_rpm, f"{rig_file}: model.running_speed")
        changes["speed"], where = rig_model.running_speed, f"rig file {rig_file} [model]"
        if with_speed:
            notes.append(f"{purpose}: running speed {rig_model.running_rpm:.6g} r/min from {in_rig}")
    else:
        where = PACKAGE_DEFAULT if bundled else "parameter file"
        if with_speed:
            notes.append(f"{purpose}: running speed {model.speed * 30 / math.pi:.6g} r/min from "
                         + ("the bundled paper.toml's text.speed (" + PACKAGE_DEFAULT + ")" if bundled else
                            "the parameter file's text.speed") + "; give it with --rpm or [model] running_speed")
    if rig_model is not None and rig_model.touchdown_clearance is not None:
        changes["rotor__backup_clearance"] = rig_model.touchdown_clearance
        clearance_source = f"rig file {rig_file} [model]"
    elif "backup_clearance" in getattr(model, "defaults_used", ()):
        clearance_source = PACKAGE_DEFAULT
        notes.append(f"{purpose}: touchdown clearance {model.rotor.backup_clearance * 1e3:g} mm ({PACKAGE_DEFAULT}: "
                     "the parameter file has no assumed.backup_clearance, the rig file no [model] "
                     "touchdown_clearance)")
    else:
        clearance_source = PACKAGE_DEFAULT if bundled else "parameter file"
    if changes:
        model = model.replace(**changes)
    sources["running_speed_rpm"] = {"value": model.speed * 30.0 / math.pi, "source": where}
    sources["touchdown_clearance_m"] = {"value": model.rotor.backup_clearance, "source": clearance_source}
    if not bundled and not isinstance(params, Params):
        notes += [f"{purpose}: {n}" for n in plausibility_notes(model)]
    return ModelSetup(params=model, blocks=use_blocks, options=used, sources=sources, notes=tuple(notes),
                      rig_model=rig_model)


def _warn_baseline_contradictions(record, baseline) -> None:
    for ds, expected, role in ((record, True, "MEASURED"), (baseline, False, "--baseline")):
        said = recorded_settings(ds).get("blocks")
        if said is not None and said != expected:
            source = ds.attrs.get("source_file") or f"<{role} dataset>"
            warnings.warn(f"{source}: its properties say it was made {'with' if said else 'without'} "
                          f"assault blocks, but {role} is the run {'with' if expected else 'without'} them",
                          DataQualityWarning, stacklevel=4)


def matched_model(record: xr.Dataset, params=None, model_options=None, blocks: bool | None = None, notes=None, *,
                  baseline: xr.Dataset | None = None, purpose: str = "simulation", allow_outside_ranges: bool = False):
    """The model a recording is to be run with (:func:`model_setup`, the one precedence of every command),
    as ``(Params, blocks, options used)``; its notes are appended to ``notes``."""
    setup = model_setup(record, params=params, model_options=model_options, blocks=blocks, baseline=baseline,
                        purpose=purpose, allow_outside_ranges=allow_outside_ranges)
    if notes is not None:
        notes.extend(setup.notes)
    return setup.params, setup.blocks, setup.options


# --- reading ---------------------------------------------------------------------------------------


def read_options_for(path, csv=None) -> dict:
    """Keyword arguments of :func:`amb_validate.io.read` for ``path``: ``csv`` = ``{"sample_rate": HZ,
    "channels": [names]}`` applies to CSV files only (a header-less export says neither; a header row
    can say both); given for another format it is ignored with a warning."""
    from amb_validate.io import detect_format

    csv = {k: v for k, v in (csv or {}).items() if v not in (None, [], ())}
    try:
        is_csv = detect_format(path) == "csv"
    except InputError:
        is_csv = False  # read() reports the file's problem itself
    if not is_csv:
        if csv:
            warnings.warn(f"{path}: the CSV options (sample rate, channel names) are ignored: not a CSV file",
                          DataQualityWarning, stacklevel=2)
        return {}
    # a CSV with a header row (names, units, a time column) needs neither; what a header-less one
    # lacks the reader names, with the CLI flags that give it
    out = {}
    if "sample_rate" in csv:
        out["sample_rate"] = csv["sample_rate"]
    if "channels" in csv:
        out["channels"] = list(csv["channels"])
    return out


def _load_netcdf(path: Path, rpm) -> xr.Dataset:
    try:
        ds = xr.load_dataset(path)
    except (OSError, ValueError) as exc:
        reason = " ".join(str(exc).split())  # xarray's messages span lines: keep the error one line
        raise FormatError(f"{path}: cannot be read as netCDF ({reason[:200]})") from None
    if "displacement" not in ds.variables:
        raise InputError(f"{path}: netCDF file has no 'displacement' variable (not a record in the common data model)")
    if ds.attrs.get("source_file") and ds.attrs["source_file"] != str(path):
        ds.attrs["origin_source_file"] = ds.attrs["source_file"]
    ds.attrs["source_file"] = str(path)
    if rpm is not None:
        ds.attrs["speed_rpm"] = float(rpm)
    elif ds.attrs.get("speed_rpm") is not None:  # the speed the file states, checked like a typed one
        from amb_validate.model.params import check_rpm

        check_rpm(None, ds.attrs["speed_rpm"], f"{path}: attribute speed_rpm =")
    return ds


def load_record(path, rig=None, *, rpm: float | None = None, csv=None) -> xr.Dataset:
    """A file as a record in the common data model (DESIGN.md), ready for :func:`amb_validate.compare`.

    Parameters
    ----------
    path : str or Path
        A netCDF record holding ``displacement`` (a saved simulation or record), or a raw recording
        (TDMS, LVM, CSV) calibrated through its rig (:func:`find_rig`).
    rig : Rig or path, optional
        The rig; default: found beside the file, in its properties or from its channel names.
    rpm : float, optional
        Shaft speed [r/min] of a recording without a keyphasor; refused when it contradicts the
        keyphasor by more than 1 %.
    csv : dict, optional
        ``{"sample_rate": HZ, "channels": [...]}`` for header-less CSV (:func:`read_options_for`).

    Returns
    -------
    xarray.Dataset
        As :func:`amb_validate.calibration.to_displacement`; attrs also ``rig_source`` (which rig, and
        where it came from) and ``recorded_settings`` (JSON of :func:`recorded_simulation_settings`,
        if the file says how it was made).

    Raises
    ------
    InputError
        The file's problem in one line; a raw recording with no rig (naming the ways to give one), an
        rpm that contradicts the keyphasor, a probe channel holding one constant value (dead, unplugged
        or railed: its plane's metrics would be numbers about nothing).
    """
    from amb_validate.io import read
    from amb_validate.io._files import checked_file
    from amb_validate.model.params import check_rpm

    if rpm is not None:  # the range of shaft speeds (text.speed), as simulate and sweep check theirs
        check_rpm(None, rpm, "--rpm")
    p = checked_file(path)
    if p.suffix.lower() in NETCDF_SUFFIXES:
        return _load_netcdf(p, rpm)
    raw = read(p, **read_options_for(p, csv))
    settings = recorded_simulation_settings(raw.attrs)
    made_with = str(raw.attrs.get("params_sha256") or "")  # synth: the parameter file it was made with
    try:
        if "displacement" in raw.variables:
            return raw
        found = find_rig(raw, rig)
        if found is None:
            raise InputError(
                f"{p}: a raw recording that says nothing about its probes; give its rig file (--rig FILE), put "
                f"one beside it as {sidecar_rig_path(p).name} (draft it with `amb-validate rig init {p}`), or, "
                "for channels already in µm/mm, name them left_x, left_y, right_x, right_y")
        ds = to_displacement(raw, found, speed_rpm=rpm)
    finally:
        raw.close()
    _check_rpm_against_keyphasor(ds, rpm, p)
    _refuse_dead_probes(ds, found, p)
    ds.attrs["rig_source"] = found.source
    if settings:
        ds.attrs["recorded_settings"] = json.dumps(settings, sort_keys=True)
    if made_with:  # the validation budget's "the recording's own model" (its unbalance is then known)
        ds.attrs["recorded_params_sha256"] = made_with
    return ds


def record_for(item, rig=None, *, role: str, notes: list, rpm: float | None = None, csv=None) -> xr.Dataset:
    """The record of one input of a command: a path through :func:`load_record`, or a Dataset as it is.

    Appends ``"ROLE: rig from SOURCE"`` to ``notes`` when the record went through a rig, and copies the rig
    file's path out of the calibration's JSON into ``attrs["rig_file"]`` (the provenance names it)."""
    ds = item if isinstance(item, xr.Dataset) else load_record(item, rig, rpm=rpm, csv=csv)
    if ds.attrs.get("rig_source"):
        notes.append(f"{role}: rig from {ds.attrs['rig_source']}")
    try:
        rig_file = json.loads(ds.attrs.get("calibration") or "{}").get("rig_file")
    except ValueError:
        rig_file = None
    if rig_file:
        ds.attrs["rig_file"] = rig_file
    return ds


def _refuse_dead_probes(ds, rig: Rig, path) -> None:
    """A probe channel holding one value throughout (dead, unplugged or railed) gives no displacement:
    its plane's metrics would be numbers about nothing, so the comparison stops here."""
    flags = json.loads(ds.attrs.get("quality_flags") or "{}")
    dead = [p.channel for p in rig.probes if (flags.get(p.channel, {}).get("constant") or {}).get("count")]
    if dead:
        raise ChannelError(f"{path}: probe channel(s) {', '.join(map(repr, dead))} hold one constant value "
                           "(dead, unplugged or railed probe): nothing to compare")


def _check_rpm_against_keyphasor(ds, rpm, path) -> None:
    """An rpm on a recording with a keyphasor: the shaft angle comes from the keyphasor, so a speed that
    contradicts it would compare the measurement with a simulation at another speed (refused)."""
    if rpm is None or "speed_per_revolution" not in ds.variables:
        return
    measured = float(ds["speed_per_revolution"].mean())
    if abs(float(rpm) - measured) > 0.01 * measured:
        raise InputError(f"{path}: --rpm {float(rpm):g} contradicts the keyphasor's {measured:.6g} r/min by more "
                         "than 1 %; --rpm is for recordings without a keyphasor")


# --- a rig file drafted from a recording (amb-validate rig init) -----------------------------------


def draft_rig_toml(raw: xr.Dataset) -> tuple[str, bool]:
    """The text of a rig file for a recording, and whether it is a draft.

    A recording that carries its rig (:func:`rig_from_properties`) gives that rig, complete.  Otherwise
    every channel whose name follows the convention (module docstring) becomes a probe in its slot,
    the others are listed as comments, and every value the file cannot tell (sensitivity,
    zero-gap voltage, angle, sign) is a placeholder marked ``EDIT``; the file starts with
    ``draft = true``, which :func:`~amb_validate.calibration.load_rig` refuses until the user has
    checked the values and deleted it.
    """
    from amb_validate.calibration import _dimension

    source = str(raw.attrs.get("source_file", "<dataset>"))
    own = rig_from_properties(raw)
    if own is not None:
        return _rig_toml(own, header=[f"# Rig of {source}, from {own.source}."]) + MODEL_SECTION_TEMPLATE, False
    names = list(_file_names(raw))
    slots: dict[tuple[str, str], str] = {}
    for name in names:
        for pattern in _NAME_PATTERNS:
            m = pattern.match(name)
            if m:
                slots.setdefault((_PLANE_NAMES[m["plane"].lower()], m["axis"].lower()), name)
                break
    keyphasors = [n for n in names if _KEYPHASOR_NAME.match(n)]
    lines = [
        f"# DRAFT rig file for {source}, made by `amb-validate rig init`.",
        "# Check every value marked EDIT against your rig, then delete the line `draft = true`.",
        "# Format: docs/rigs.md (a probe reads d = sign*(V - zero_gap_voltage)/sensitivity along",
        "# (cos angle, sin angle) in the rotor frame; channels already in µm/mm take no sensitivity).",
        "",
        "draft = true",
        'name = "EDIT: your rig"',
        "",
        "[daq]",
        'model = "NI-9215"  # EDIT: the board',
        'input_range = { value = 10.4, unit = "V" }  # EDIT: its input range',
        "adc_bits = 16  # EDIT: its resolution",
    ]
    if keyphasors:
        lines += ["", "[keyphasor]", f'channel = "{keyphasors[0]}"',
                  "# threshold = { value = 2.5, unit = \"V\" }  # optional (automatic if absent)", 'edge = "rising"']
    unused = [n for n in names if n not in slots.values() and n not in keyphasors[:1]]
    for plane in PLANES:
        for axis in AXES:
            channel = slots.get((plane, axis))
            if channel is None:
                continue
            unit = str(raw[_file_names(raw)[channel]].attrs.get("units", ""))
            lines += ["", "[[probe]]", f'channel = "{channel}"', f'plane = "{plane}"', f'axis = "{axis}"',
                      f'angle = {{ value = {0.0 if axis == "x" else 90.0}, unit = "deg" }}  # EDIT: the probe\'s '
                      "direction from the rotor +x axis towards +y"]
            if _dimension(unit) == "length":
                lines += [f"# the channel is in {unit}: a displacement channel, no sensitivity",
                          "sign = 1  # EDIT: +1 if the reading rises as the shaft moves along the probe direction"]
            else:
                lines += ['sensitivity = { value = 20.0, unit = "mV/µm" }  # EDIT: the probe\'s calibration',
                          'zero_gap_voltage = { value = 2.5, unit = "V" }  # EDIT: output with the shaft centred',
                          "sign = 1  # EDIT: +1 if the voltage rises as the shaft moves along the probe direction"]
    if not slots:
        lines += ["", "# No channel name says its plane and axis (left_x, Left X, L-X, ...): add one [[probe]]",
                  "# per probe, e.g.", "# [[probe]]", '# channel = "Group/channel"', '# plane = "left"',
                  '# axis = "x"', '# angle = { value = 45.0, unit = "deg" }',
                  '# sensitivity = { value = 20.0, unit = "mV/µm" }', '# zero_gap_voltage = { value = 2.5, unit = "V" }',
                  "# sign = 1"]
    if unused:
        lines += ["", "# Other channels of the file (not used above):"] + [f"#   {n}" for n in unused]
    return "\n".join(lines) + "\n" + MODEL_SECTION_TEMPLATE, True


#: the commented [model] section ``rig init`` appends (docs/rigs.md): the machine, for every command that
#: models the rig
MODEL_SECTION_TEMPLATE = """
# ---- The machine (optional) ------------------------------------------------------------------------
# Uncomment and edit to describe the machine once: compare --sim, identify, runup, sensitivity --model,
# stability, simulate, synth and sweep then model it without more flags.  A flag on the command line
# overrides a value here; a value here overrides what a recording says it was made with; what is left
# out comes from the package (the paper's rig), and every command says so in a `note:` line.
# Check it with `amb-validate rig check THIS_FILE`.
# [model]
# params = "my_rotor.toml"   # parameter file, relative to this rig file (copy amb_validate/model/paper.toml)
# blocks = false             # assault blocks fitted (true / false)
# touchdown_clearance = { value = 0.125, unit = "mm" }   # radial clearance of the touchdown bearings
# running_speed = { value = 5400, unit = "r/min" }       # the machine's running speed
# [model.options]            # model options (docs/model_equations.md)
# amb_force_law = "pid_nonlinear"   # the controller's law: pid, pid_nonlinear, stiffness_damping (eq. 5), ...
"""


def _toml_string(text: str) -> str:
    return json.dumps(text, ensure_ascii=False)  # a JSON string is a valid TOML basic string


def _rig_toml(rig: Rig, header=()) -> str:
    """A rig file's text for a :class:`Rig` (SI units written out)."""
    lines = [*header, "", f"name = {_toml_string(rig.name or 'rig')}"]
    if rig.air_gap is not None:
        lines.append(f'air_gap = {{ value = {rig.air_gap!r}, unit = "m" }}')
    lines.append(f'max_non_orthogonality = {{ value = {math.degrees(rig.max_non_orthogonality)!r}, unit = "deg" }}')
    d = rig.daq
    lines += ["", "[daq]", f"model = {_toml_string(d.model)}", f'input_range = {{ value = {d.input_range!r}, unit = "V" }}',
              f"adc_bits = {d.adc_bits}", f"flat_run_samples = {d.flat_run_samples}"]
    kp = rig.keyphasor
    if kp is not None:
        lines += ["", "[keyphasor]", f"channel = {_toml_string(kp.channel)}", f"edge = {_toml_string(kp.edge)}"]
        for key, unit in (("threshold", "V"), ("hysteresis", "V"), ("min_interval", "s")):
            value = getattr(kp, key)
            if value is not None:
                lines.append(f'{key} = {{ value = {value!r}, unit = "{unit}" }}')
    for p in rig.probes:
        lines += ["", "[[probe]]", f"channel = {_toml_string(p.channel)}", f'plane = "{p.plane}"', f'axis = "{p.axis}"',
                  f'angle = {{ value = {float(f"{math.degrees(p.angle):.12g}")!r}, unit = "deg" }}']
        if p.is_displacement:
            lines.append(f'zero_offset = {{ value = {p.zero_offset!r}, unit = "m" }}')
        else:
            lines += [f'sensitivity = {{ value = {p.sensitivity!r}, unit = "V/m" }}',
                      f'zero_gap_voltage = {{ value = {p.zero_gap_voltage!r}, unit = "V" }}']
        lines.append(f"sign = {p.sign}")
        if p.unit:
            lines.append(f"unit = {_toml_string(p.unit)}")
        if p.linear_range:
            lo, hi, unit = (*p.linear_range, "V")
            if p.is_displacement:  # stored as the channel's reading [m]; the file gives displacement along u
                lo, hi = sorted(p.sign * (r - p.zero_offset) for r in p.linear_range)
                unit = "m"
            lines.append(f'linear_range = {{ min = {lo!r}, max = {hi!r}, unit = "{unit}" }}')
    return "\n".join(lines) + "\n"
