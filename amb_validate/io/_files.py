"""Checks every reader makes before opening a path, and content sniffing for :func:`amb_validate.io.read`."""

from __future__ import annotations

import os
from pathlib import Path

from amb_validate.io.errors import (
    EmptyFileError,
    LfsPointerError,
    MissingFileError,
    NotAFileError,
    TdmsIndexFileError,
    UnknownFormatError,
)

TDMS_MAGIC = b"TDSm"
TDMS_INDEX_MAGIC = b"TDSh"
LVM_MAGIC = b"LabVIEW Measurement"
LFS_POINTER_START = b"version https://git-lfs.github.com/spec/v1"
_UTF8_BOM = b"\xef\xbb\xbf"


def checked_file(path) -> Path:
    """Absolute path of an existing, non-empty regular file; otherwise a one-line InputError."""
    try:
        path = Path(os.fspath(path)).expanduser().absolute()
    except TypeError as exc:
        raise MissingFileError(f"{path!r}: not a file path ({exc})") from None
    if not path.exists():
        raise MissingFileError(f"{path}: no such file")
    if path.is_dir():
        raise NotAFileError(f"{path}: is a directory, not a recording file")
    if not path.is_file():
        raise NotAFileError(f"{path}: not a regular file")
    if path.stat().st_size == 0:
        raise EmptyFileError(f"{path}: file is empty (0 bytes)")
    return path


def head(path: Path, n: int = 64) -> bytes:
    """The first ``n`` bytes of a file."""
    with open(path, "rb") as f:
        return f.read(n)


#: netCDF-4 (HDF5) and netCDF-3 classic / 64-bit offset signatures
_NETCDF_MAGICS = (b"\x89HDF\r\n\x1a\n", b"CDF\x01", b"CDF\x02")


def reject_non_recordings(path: Path, start: bytes) -> None:
    """Raise the specific error for files that are clearly not a recording (LFS pointer, TDMS index)."""
    if start.startswith(LFS_POINTER_START):
        raise LfsPointerError(
            f"{path}: is a Git-LFS pointer file, not the recording; run `git lfs pull` to fetch the data"
        )
    if start.startswith(TDMS_INDEX_MAGIC):
        raise TdmsIndexFileError(
            f"{path}: is a TDMS index file (starts with TDSh); read the .tdms data file instead"
        )
    if start.startswith(_NETCDF_MAGICS):
        raise UnknownFormatError(
            f"{path}: is a netCDF file (a saved simulation or comparison?), not a raw recording; open it with "
            "xarray.open_dataset, or compare it with `amb-validate compare MEASURED --simulated FILE`"
        )


def sniff_format(start: bytes) -> str | None:
    """``"tdms"`` or ``"lvm"`` from the first bytes of a file, ``None`` if neither."""
    if start.startswith(TDMS_MAGIC):
        return "tdms"
    if start.startswith(_UTF8_BOM):
        start = start[len(_UTF8_BOM):]
    if start.lstrip(b" \t").startswith(LVM_MAGIC):
        return "lvm"
    return None
