"""Atomic output files: written to a temporary file in the target folder, then ``os.replace``d, so a
reader never sees half a file and an interrupted run leaves no partial output (nor a temp file)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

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


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _publish(tmp: str, path: Path) -> None:
    """Give the temp file the permissions a plain ``open(path, "w")`` would (mkstemp makes it 0600),
    then move it into place."""
    os.chmod(tmp, 0o666 & ~_umask())
    os.replace(tmp, path)


def write_atomic(path, data, *, protected=()) -> Path:
    """Write ``data`` (bytes or str, UTF-8) to ``path`` atomically.

    ``protected`` is a collection of resolved paths (the inputs) that must never be overwritten.
    """
    path = Path(path)
    if path.resolve() in set(protected):
        raise InputError(f"{path}: refusing to overwrite an input file; choose another output directory")
    if isinstance(data, str):
        data = data.encode("utf-8")
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        _publish(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def write_netcdf_atomic(ds, path, *, protected=()) -> Path:
    """``ds.to_netcdf`` to a temporary file in the target folder, then ``os.replace``."""
    path = Path(path)
    if path.resolve() in set(protected):
        raise InputError(f"{path}: refusing to overwrite an input file; choose another output directory")
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        ds.to_netcdf(tmp)
        _publish(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path
