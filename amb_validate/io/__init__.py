"""Readers for rig recordings: TDMS, LabVIEW LVM and header-less CSV (layout: DESIGN.md, "Raw data").

:func:`read` picks the reader by the file's content (``TDSm`` magic → TDMS, ``LabVIEW Measurement``
header → LVM), falling back on the suffix only for CSV/text exports, which carry no signature.
"""

from __future__ import annotations

import inspect

from amb_validate.errors import FormatError, InputError
from amb_validate.io._files import checked_file, head, reject_non_recordings, sniff_format
from amb_validate.io.names import ORIGINAL_NAME, find_channel, variable_name, with_original_names
from amb_validate.io.errors import (
    EmptyFileError,
    LfsPointerError,
    MissingFileError,
    NotAFileError,
    TdmsIndexFileError,
    UnknownFormatError,
)

_CSV_SUFFIXES = {".csv", ".txt", ".tsv", ".dat"}


def detect_format(path) -> str:
    """``"tdms"``, ``"lvm"`` or ``"csv"`` for a recording; an InputError subclass for anything else."""
    path = checked_file(path)
    start = head(path)
    reject_non_recordings(path, start)
    found = sniff_format(start)
    if found is not None:
        return found
    suffix = path.suffix.lower()
    if suffix in (".tdms", ".lvm"):
        expected = "b'TDSm'" if suffix == ".tdms" else "'LabVIEW Measurement'"
        raise FormatError(
            f"{path}: corrupt {suffix[1:].upper()} file: starts with {start[:20]!r} instead of {expected}"
        )
    if suffix in _CSV_SUFFIXES:
        return "csv"
    raise UnknownFormatError(
        f"{path}: unknown file format (not TDMS, LVM or CSV; starts with {start[:20]!r})"
    )


def read(path, **kwargs):
    """Read a recording into an :class:`xarray.Dataset`, choosing the reader by content.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.tdms``, ``.lvm`` or CSV/text file.
    **kwargs
        Passed to :func:`read_tdms`, :func:`read_lvm` or :func:`read_csv`. A CSV file without a header row
        needs ``sample_rate`` [Hz] and ``channels``.

    Variables are named netCDF-safe after the file's channel names (``"Displacement/left_x"`` becomes
    ``"Displacement.left_x"``, the file's name is in ``attrs["original_name"]``): see
    :mod:`amb_validate.io.names`, and :func:`find_channel` to look a channel up by either name.

    Raises
    ------
    InputError
        (subclasses) missing file, directory, empty file, Git-LFS pointer, ``.tdms_index`` file,
        unknown or corrupt format, and whatever the chosen reader raises.
    """
    kind = detect_format(path)
    if kind == "tdms":
        from amb_validate.io.tdms import read_tdms as reader
    elif kind == "lvm":
        from amb_validate.io.lvm import read_lvm as reader
    else:
        from amb_validate.io.csv import read_csv as reader
    _check_options(path, kind, reader, kwargs)
    return reader(path, **kwargs)


def _check_options(path, kind: str, reader, kwargs) -> None:
    """Options the chosen reader does not take are a clear InputError, not a TypeError."""
    accepted = set(inspect.signature(reader).parameters) - {"path"}
    unknown = sorted(set(kwargs) - accepted)
    if unknown:
        raise InputError(
            f"{checked_file(path)}: option(s) {', '.join(unknown)} do not apply to {kind.upper()} files "
            f"(accepted: {', '.join(sorted(accepted))})"
        )


def __getattr__(name):
    # Readers load lazily so `import amb_validate.io` stays cheap (npTDMS/xarray import on first use).
    if name == "read_tdms":
        from amb_validate.io.tdms import read_tdms

        return read_tdms
    if name == "read_lvm":
        from amb_validate.io.lvm import read_lvm

        return read_lvm
    if name == "read_csv":
        from amb_validate.io.csv import read_csv

        return read_csv
    raise AttributeError(f"module 'amb_validate.io' has no attribute {name!r}")


__all__ = [
    "read",
    "read_tdms",
    "read_lvm",
    "read_csv",
    "detect_format",
    "find_channel",
    "variable_name",
    "with_original_names",
    "ORIGINAL_NAME",
    "MissingFileError",
    "NotAFileError",
    "EmptyFileError",
    "LfsPointerError",
    "TdmsIndexFileError",
    "UnknownFormatError",
]
