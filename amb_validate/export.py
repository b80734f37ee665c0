"""Writers: raw recordings as TDMS (the way DAQmx logs them) or LabVIEW Measurement (LVM) text files.

The ``io/`` layer only reads; this module is its mirror image.  Its input is a *raw* Dataset in the layout
the readers return (DESIGN.md, "Raw data"): one float64 variable per channel named ``"<group>/<channel>"``
[V], a shared ``time`` coordinate [s], channel properties in the variable attrs, file properties in the
Dataset attrs (group properties prefixed ``group.<name>.``).  :func:`amb_validate.emulator.emulate` makes such
Datasets; a Dataset read from a file can be written back as well.  Channels are written under their file
names (``attrs["original_name"]``, ``tdms_group``/``tdms_channel``), not the netCDF-safe variable names.

TDMS
----
A channel whose attrs carry an NI linear scaling (``NI_Scale[n]_Linear_Slope`` / ``_Y_Intercept`` with
``NI_Scaling_Status = "unscaled"``) is stored as **int16 converter codes**, ``code = (V - b) / slope``,
exactly as DAQmx logs an NI-9215: the values must lie on that code grid (they do when they were quantised
with the same scale), otherwise :class:`~amb_validate.errors.InputError` is raised rather than rounding
silently.  npTDMS applies the scaling on reading, so ``TdmsFile.read(path)[g][c][:]`` gives volts again.
Channels without a scaling are written as float64.  Waveform properties ``wf_increment``,
``wf_start_offset``, ``wf_samples`` and ``wf_start_time`` (a TDMS timestamp) are written for every channel.

LVM
---
LVM 2.0 text (NI's "Specification for the LabVIEW Measurement File"): the file header
(``LabVIEW Measurement``, Writer_Version, Reader_Version, Separator Tab, Decimal_Separator ``.``,
Multi_Headings, X_Columns ``One``, Time_Pref, Operator, Description, Date, Time, ``***End_of_Header***``),
one segment header (Notes, Channels, Samples, Date, Time, Y_Unit_Label, X_Dimension, X0, Delta_X,
``***End_of_Header***``), the column headings ``X_Value <channels…> Comment`` and one row per sample.
Values are written with :data:`LVM_DIGITS` decimals (LabVIEW's default is 6; 1 µV is far below the
NI-9215's 317 µV step); the X column gets 9 decimals.  The file's ``description`` property goes to the
``Description`` tag; every other file property is written as an extra tagged line ``<name><Tab><value>``
of the file header (the specification asks readers to tolerate tags they do not know, and our reader
turns them into Dataset attrs, so ``synthetic`` survives the round trip); the channel properties go to the
segment's ``Notes`` as one JSON object (one line, no tabs).

Both writers are atomic (a temporary file in the target folder, then :func:`os.replace`) and refuse to
write over the Dataset's own source file or, unless ``overwrite=True``, over any existing file.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
from pathlib import Path

import numpy as np
import xarray as xr

from amb_validate._atomic import atomic_output
from amb_validate.errors import InputError

__all__ = ["write_recording", "write_tdms", "write_lvm", "atomic_output", "output_format", "FORMATS", "LVM_DIGITS"]

FORMATS = ("tdms", "lvm")
#: decimals of the values in LVM files (LabVIEW's default)
LVM_DIGITS = 6
#: decimals of the X (time) column in LVM files [s]
LVM_TIME_DIGITS = 9

#: Dataset attrs the readers add themselves: not file properties, never written back
_READER_FILE_KEYS = {"source_file", "format", "file_status", "scaling", "loading", "sample_rate", "start_time"}
#: variable attrs the readers add themselves
_READER_CHANNEL_KEYS = {"units", "start_time", "tdms_group", "tdms_channel", "scaling", "sample_rate",
                        "scaled_units", "original_name"}
#: largest distance of a value from the code grid (in codes) still accepted as "on the grid"
_GRID_TOLERANCE = 1e-3


# --- public API ------------------------------------------------------------------------------------


def write_recording(ds: xr.Dataset, path, format: str | None = None, *, overwrite: bool = False) -> Path:
    """Write a raw recording Dataset to a TDMS or LVM file, atomically.

    Parameters
    ----------
    ds : xarray.Dataset
        Raw channels [V] on one ``time`` coordinate [s] (uniformly sampled), e.g. from
        :func:`amb_validate.emulator.emulate`.
    path : str or Path
        Output file.
    format : {"tdms", "lvm"}, optional
        Default: from the suffix of ``path``.
    overwrite : bool
        Replace an existing file (never the Dataset's own ``source_file``).

    Returns
    -------
    Path
        The absolute path written.

    Raises
    ------
    InputError
        Unknown format, an existing output without ``overwrite``, the output is the input, channels not on
        one uniform time base, scaled values off their code grid.
    """
    target = Path(os.fspath(path)).expanduser().absolute()
    fmt = output_format(target, format)
    _check_target(ds, target, overwrite)
    if fmt == "tdms":
        return write_tdms(ds, target, overwrite=overwrite)
    return write_lvm(ds, target, overwrite=overwrite)


def write_tdms(ds: xr.Dataset, path, *, overwrite: bool = False) -> Path:
    """Write ``ds`` as a TDMS file (int16 codes for NI-scaled channels); see the module docstring."""
    from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

    target = Path(os.fspath(path)).expanduser().absolute()
    _check_target(ds, target, overwrite)
    time, increment = _uniform_time(ds, target)
    file_props, group_props = _split_file_properties(ds.attrs)
    groups: dict[str, list] = {}
    for name in _channel_names(ds, target):
        group, channel = _split_name(ds, name)
        data = _tdms_data(ds[name], name, target)
        props = _tdms_channel_properties(ds[name].attrs, ds.attrs, increment, time, data.size)
        groups.setdefault(group, []).append(ChannelObject(group, channel, data, properties=props))
    with atomic_output(target) as tmp:
        with TdmsWriter(str(tmp)) as writer:
            objects = [RootObject(properties=_tdms_properties(file_props))]
            for group, channels in groups.items():
                objects.append(GroupObject(group, properties=_tdms_properties(group_props.get(group, {}))))
                objects.extend(channels)
            writer.write_segment(objects)
    return target


def write_lvm(ds: xr.Dataset, path, *, overwrite: bool = False, operator: str = "amb_validate") -> Path:
    """Write ``ds`` as an LVM 2.0 text file (one X column, tab separated); see the module docstring."""
    target = Path(os.fspath(path)).expanduser().absolute()
    _check_target(ds, target, overwrite)
    time, increment = _uniform_time(ds, target)
    names = _channel_names(ds, target)
    values = np.column_stack([np.asarray(ds[n].values, dtype=float) for n in names])
    start = _start_datetime(ds, names)
    file_props, _ = _split_file_properties(ds.attrs)
    description = str(file_props.pop("description", ""))
    notes = {"channel_properties": {str(ds[n].attrs.get("original_name", n)): _plain_channel_properties(ds[n].attrs)
                                    for n in names}}
    header = _lvm_header(names, ds, time, increment, start, description, file_props, notes, operator)
    with atomic_output(target) as tmp:
        with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(header)
            _write_lvm_rows(fh, time, values)
    return target


# --- checks ----------------------------------------------------------------------------------------


def output_format(target: Path, format: str | None) -> str:
    """``"tdms"`` or ``"lvm"``: ``format`` if given, else from the suffix of ``target`` (InputError otherwise)."""
    if format is None:
        suffix = target.suffix.lower().lstrip(".")
        if suffix not in FORMATS:
            raise InputError(f"{target}: cannot tell the format from the suffix {target.suffix!r}; "
                             "name it .tdms or .lvm, or choose the format (format='tdms' or 'lvm'; "
                             "on the command line --format tdms|lvm)")
        return suffix
    fmt = str(format).lower()
    if fmt not in FORMATS:
        raise InputError(f"{target}: unknown output format {format!r}; expected one of {', '.join(FORMATS)}")
    return fmt


def _check_target(ds: xr.Dataset, target: Path, overwrite: bool) -> None:
    source = ds.attrs.get("source_file")
    if source and Path(str(source)).expanduser().absolute() == target:
        raise InputError(f"{target}: refusing to overwrite the recording's own input file")
    if target.is_dir():
        raise InputError(f"{target}: is a directory, expected an output file name")
    if target.exists() and not overwrite:
        raise InputError(f"{target}: file exists; choose another name or allow replacing it (overwrite=True; "
                         "on the command line --overwrite)")


def _channel_names(ds: xr.Dataset, target: Path) -> list[str]:
    names = [n for n in ds.data_vars if ds[n].dims == ("time",) and np.issubdtype(ds[n].dtype, np.number)]
    if not names:
        raise InputError(f"{target}: the Dataset has no numeric channel on the 'time' dimension to write")
    others = [n for n in ds.data_vars if n not in names]
    if others:
        raise InputError(f"{target}: channels not on the shared 'time' dimension cannot be written: "
                         f"{', '.join(map(repr, others))}")
    return names


def _uniform_time(ds: xr.Dataset, target: Path) -> tuple[np.ndarray, float]:
    if "time" not in ds.coords or ds["time"].size < 2:
        raise InputError(f"{target}: the Dataset needs a 'time' coordinate with at least 2 samples")
    time = np.asarray(ds["time"].values, dtype=float)
    steps = np.diff(time)
    increment = (time[-1] - time[0]) / (time.size - 1)
    if increment <= 0 or np.max(np.abs(steps - increment)) > 1e-6 * increment:
        raise InputError(f"{target}: the 'time' coordinate is not uniformly sampled; TDMS/LVM waveforms need "
                         "a constant increment")
    return time, float(increment)


def _split_name(ds: xr.Dataset, name: str) -> tuple[str, str]:
    """(group, channel) of a variable: the TDMS names a reader recorded, else its file name
    (``original_name``, ``"group/channel"``) split at the first ``/``."""
    attrs = ds[name].attrs
    if attrs.get("tdms_group") and attrs.get("tdms_channel"):
        return str(attrs["tdms_group"]), str(attrs["tdms_channel"])
    group, sep, channel = str(attrs.get("original_name", name)).partition("/")
    if not sep or not group or not channel:
        return "Untitled", name  # a channel without a group (e.g. from an LVM file)
    return group, channel


# --- properties ------------------------------------------------------------------------------------


def _split_file_properties(attrs) -> tuple[dict, dict]:
    """(file properties, {group: properties}) from Dataset attrs, dropping the readers' own keys."""
    file_props, group_props = {}, {}
    for key, value in attrs.items():
        if key in _READER_FILE_KEYS:
            continue
        if key.startswith("group."):
            group, sep, prop = key[len("group."):].partition(".")
            if sep:
                group_props.setdefault(group, {})[prop] = value
                continue
        file_props[key] = value
    return file_props, group_props


def _plain_channel_properties(attrs) -> dict:
    return {k: _jsonable(v) for k, v in attrs.items() if k not in _READER_CHANNEL_KEYS}


def _jsonable(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


def _tdms_properties(props: dict) -> dict:
    out = {}
    for key, value in props.items():
        if key == "wf_start_time" or (isinstance(value, str) and key.endswith("_time") and _looks_iso(value)):
            out[key] = _to_datetime64(value)
        elif isinstance(value, (list, tuple, np.ndarray)):
            out[key] = json.dumps(_jsonable(np.asarray(value)) if isinstance(value, np.ndarray) else list(value))
        elif isinstance(value, np.generic):
            out[key] = value.item()
        else:
            out[key] = value
    return out


def _tdms_channel_properties(attrs, file_attrs, increment: float, time: np.ndarray, n: int) -> dict:
    props = {k: v for k, v in attrs.items() if k not in _READER_CHANNEL_KEYS}
    unit = attrs.get("units")
    if unit and "unit_string" not in props:
        props["unit_string"] = str(unit)
    start = attrs.get("start_time") or props.get("wf_start_time") or file_attrs.get("start_time")
    props["wf_increment"] = increment
    props["wf_start_offset"] = float(time[0])
    props["wf_samples"] = int(n)
    if start:
        props["wf_start_time"] = start
    return _tdms_properties(props)


def _looks_iso(text: str) -> bool:
    try:
        _to_datetime64(text)
    except (ValueError, TypeError):
        return False
    return True


def _to_datetime64(value) -> np.datetime64:
    if isinstance(value, np.datetime64):
        return value.astype("datetime64[us]")
    text = str(value).strip()
    if text.endswith("Z"):
        text = text[:-1]
    return np.datetime64(text, "us")


def _start_datetime(ds: xr.Dataset, names) -> _dt.datetime:
    candidates = [ds.attrs.get("start_time")] + [ds[n].attrs.get("wf_start_time") for n in names]
    start = next((c for c in candidates if c), None)
    if start:
        try:
            return _to_datetime64(start).astype(_dt.datetime)
        except (ValueError, TypeError):
            pass
    return _dt.datetime(2000, 1, 1)


# --- TDMS data -------------------------------------------------------------------------------------


def _linear_scale(attrs) -> tuple[float, float] | None:
    """(slope, intercept) of the channel's last NI linear scale, if its values are stored unscaled."""
    if str(attrs.get("NI_Scaling_Status", "unscaled")) == "scaled":
        return None
    n = attrs.get("NI_Number_Of_Scales")
    if n is None:
        return None
    slope, intercept = 1.0, 0.0
    for i in range(int(n)):  # chained linear scales compose (scale i takes scale i-1 as input)
        if attrs.get(f"NI_Scale[{i}]_Scale_Type") != "Linear":
            return None
        a = float(attrs.get(f"NI_Scale[{i}]_Linear_Slope"))
        b = float(attrs.get(f"NI_Scale[{i}]_Linear_Y_Intercept", 0.0))
        slope, intercept = a * slope, a * intercept + b
    if not (math.isfinite(slope) and slope != 0 and math.isfinite(intercept)):
        return None
    return slope, intercept


def _tdms_data(var: xr.DataArray, name: str, target: Path) -> np.ndarray:
    values = np.asarray(var.values)
    scale = _linear_scale(var.attrs)
    if scale is None:
        return values.astype(np.float64)
    if np.issubdtype(values.dtype, np.integer):  # already raw codes
        codes = values.astype(np.int64)
    else:
        slope, intercept = scale
        exact = (values.astype(float) - intercept) / slope
        if not np.all(np.isfinite(exact)):
            raise InputError(f"{target}: channel {name!r} has non-finite values; int16 codes cannot hold them")
        codes = np.rint(exact)
        off = float(np.max(np.abs(exact - codes))) if exact.size else 0.0
        if off > _GRID_TOLERANCE:
            raise InputError(f"{target}: channel {name!r}: values are not on the grid of its NI scaling "
                             f"(slope {slope:g} V/code, off by up to {off:.3g} codes); quantise them first")
    info = np.iinfo(np.int16)
    if codes.size and (codes.min() < info.min or codes.max() > info.max):
        raise InputError(f"{target}: channel {name!r}: codes outside the int16 range")
    return codes.astype(np.int16)


# --- LVM -------------------------------------------------------------------------------------------


def _lvm_header(names, ds, time, increment, start: _dt.datetime, description, extra, notes, operator) -> str:
    date = start.strftime("%Y/%m/%d")
    clock = start.strftime("%H:%M:%S.%f")
    n_ch = len(names)

    def row(tag, values):
        return tag + "\t" + "\t".join(str(v) for v in values) + "\n"

    units = [_lvm_unit(ds[n].attrs.get("units", "")) for n in names]
    file_header = (
        "LabVIEW Measurement\t\n"
        "Writer_Version\t2\n"
        "Reader_Version\t2\n"
        "Separator\tTab\n"
        "Decimal_Separator\t.\n"
        "Multi_Headings\tNo\n"
        "X_Columns\tOne\n"
        "Time_Pref\tRelative\n"
        f"Operator\t{_one_line(operator)}\n"
        f"Description\t{_one_line(description)}\n"
        f"Date\t{date}\n"
        f"Time\t{clock}\n"
        + "".join(f"{_tag(key)}\t{_one_line(_property_text(value))}\n" for key, value in extra.items() if _tag(key))
        + "***End_of_Header***\t\n"
        "\t\n"
    )
    segment = (
        f"Notes\t{_one_line(json.dumps(notes, sort_keys=True))}\n"
        + row("Channels", [n_ch])
        + row("Samples", [time.size] * n_ch)
        + row("Date", [date] * n_ch)
        + row("Time", [clock] * n_ch)
        + row("Y_Unit_Label", units)
        + row("X_Dimension", ["Time"] * n_ch)
        + row("X0", [f"{time[0]:.16E}"] * n_ch)
        + row("Delta_X", [f"{increment:.16E}"] * n_ch)
        + "***End_of_Header***\t\n"
        + "X_Value\t" + "\t".join(_one_line(str(ds[n].attrs.get("original_name", n))) for n in names) + "\tComment\n"
    )
    return file_header + segment


_LVM_FILE_TAGS = {"LabVIEW Measurement", "Writer_Version", "Reader_Version", "Separator", "Decimal_Separator",
                  "Multi_Headings", "X_Columns", "Time_Pref", "Operator", "Description", "Date", "Time",
                  "Project"}


def _tag(key) -> str:
    """A file property as an extra LVM header tag ('' for names that would clash with the format's tags)."""
    tag = _one_line(key).strip()
    if not tag or tag in _LVM_FILE_TAGS or tag.startswith("***") or tag in ("Channels", "Notes"):
        return ""
    return tag


def _property_text(value) -> str:
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, (list, tuple, np.ndarray)):
        return json.dumps(_jsonable(np.asarray(value)))
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _lvm_unit(unit: str) -> str:
    return {"V": "Volts", "m": "Meters", "s": "Seconds"}.get(str(unit), str(unit))


def _one_line(text) -> str:
    """A header value without tabs or line breaks (they would split the tagged field)."""
    return " ".join(str(text).replace("\t", " ").splitlines())


def _write_lvm_rows(fh, time: np.ndarray, values: np.ndarray) -> None:
    # the X column gets 9 decimals so that any sample rate's times stay uniform to 1 ns
    fmt = "\t".join([f"%.{LVM_TIME_DIGITS}f"] + [f"%.{LVM_DIGITS}f"] * values.shape[1])
    block = 4096  # rows per write: bounded memory, few calls
    for start in range(0, time.size, block):
        chunk = np.column_stack([time[start:start + block], values[start:start + block]])
        np.savetxt(fh, chunk, fmt=fmt, delimiter="\t", newline="\n")
