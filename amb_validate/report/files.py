"""Atomic output files: written to a temporary file in the target folder, then ``os.replace``d, so a
reader never sees half a file and an interrupted run leaves no partial output (nor a temp file)."""

from __future__ import annotations

import os
from pathlib import Path

from amb_validate._atomic import write_atomic, write_netcdf_atomic  # noqa: F401  (the one implementation)
from amb_validate.errors import InputError


def output_dir(directory) -> Path:
    """The output folder, created (with parents) if missing; InputError if it is a file or not writable."""
    d = Path(os.fspath(directory)).expanduser()
    if d.exists() and not d.is_dir():
        raise InputError(f"{d}: output path exists and is not a directory")
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{d}: cannot create the output directory ({exc.strerror})") from None
    if not os.access(d, os.W_OK):
        raise InputError(f"{d}: output directory is not writable")
    return d


__all__ = ["output_dir", "write_atomic", "write_netcdf_atomic"]
