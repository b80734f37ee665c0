"""Atomic output files, the one implementation every writer uses.

A file is written to a temporary file in the target folder, then moved into place with
:func:`os.replace`, so that a reader never sees half a file and an interrupted run leaves neither a
partial output nor a temporary file behind.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from amb_validate.errors import InputError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_output(target, *, protected=()):
    """Yield a temporary path in ``target``'s folder; on success it replaces ``target``.

    Parameters
    ----------
    target : path-like
        The file to (re)place.
    protected : collection of Path
        Resolved paths (the inputs of the run) that must never be overwritten.

    On any error the temporary file is removed and ``target`` is left untouched.
    """
    target = Path(os.fspath(target))
    folder = target.parent if str(target.parent) else Path(".")
    if target.resolve() in set(protected):
        raise InputError(f"{target}: refusing to overwrite an input file; choose another output")
    if not folder.is_dir():
        raise InputError(f"{target}: output folder {folder} does not exist")
    if target.is_dir():  # os.replace would fail at the end, naming the temporary file
        raise InputError(f"{target}: is a directory; cannot write the output file there")
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise InputError(f"{target}: cannot write in {folder} ({exc.strerror})") from None
    os.close(fd)
    tmp = Path(tmp_name)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the permissions open() would
    try:
        yield tmp
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()
        index = tmp.with_name(tmp.name + "_index")  # a TDMS writer's index file, if one was made
        if index.exists():
            index.unlink()


def write_atomic(path, data, *, protected=()) -> Path:
    """Write ``data`` (bytes, or str as UTF-8) to ``path`` atomically; returns the path."""
    if isinstance(data, str):
        data = data.encode("utf-8")
    with atomic_output(path, protected=protected) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    return Path(path)


def write_netcdf_atomic(ds, path, *, protected=()) -> Path:
    """``ds.to_netcdf`` into a temporary file in the target folder, then ``os.replace``; returns the path."""
    with atomic_output(path, protected=protected) as tmp:
        ds.to_netcdf(tmp)
    return Path(path)
