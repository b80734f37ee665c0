"""Atomic output files and the input/output checks, the one implementation every writer and command uses.

A file is written to a temporary file in the target folder, then moved into place with
:func:`os.replace`, so that a reader never sees half a file and an interrupted run leaves neither a
partial output nor a temporary file behind.  A folder of outputs (a report) is written into a
temporary folder beside it and renamed as a whole (:func:`atomic_folder`), so that a killed run never
leaves a mix of old and new files.

:func:`check_outputs` is what every command calls *before* it computes anything: every path resolved
(symlinks, ``..``), every output checked against every input (the default parameter file and rig
files included) and against the other outputs.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import tempfile
import threading
from pathlib import Path

from amb_validate.errors import InputError


def resolved(path) -> Path:
    """``path`` with ``~`` expanded, made absolute, every symlink and ``..`` resolved (need not exist)."""
    return Path(os.fspath(path)).expanduser().resolve()


def _same(a: Path, b: Path) -> bool:
    """Resolved paths equal, or both exist and are the same file (a hard link)."""
    if a == b:
        return True
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


#: the installed package (its modules and package data: paper.toml, the scenario files); no output ever
#: goes into it or replaces a folder holding it, whatever --overwrite says
PACKAGE_ROOT = Path(__file__).resolve().parent


def _in_package(path: Path) -> bool:
    return path == PACKAGE_ROOT or path.is_relative_to(PACKAGE_ROOT)


def _named(name: str, path: Path) -> str:
    return f"{name} {path}" if name.startswith("an ") else f"the input {name} ({path})"


#: how commands name their parameter-file input (check_outputs' messages then say what it is)
PARAMS_INPUT = "parameter file --params"


def check_outputs(outputs, inputs=None, *, overwrite: bool = False, folders=None, into=None) -> dict:
    """Refuse, before any work is done, outputs that would overwrite an input or each other.

    Parameters
    ----------
    outputs : mapping of str to path-like
        Output *files* by the name the user knows them under (``{"--out": "run.nc"}``); None values
        are skipped.
    inputs : mapping of str to path-like, or iterable of path-like, optional
        Every file the run reads (``{"--params": ..., "rig file": ...}``), including defaults such as
        the bundled parameter file; None values are skipped.  Unnamed paths are called "an input".
    overwrite : bool
        Allow replacing existing output files (never inputs).
    folders : mapping of str to path-like, optional
        Output *folders* that are written as a whole (:func:`atomic_folder`): refused when they hold
        an input (at any depth), when they are an input or a file, or when they hold files that are
        not outputs of a previous run (``replaceable`` names, see :func:`atomic_folder`).
    into : mapping of str to path-like, optional
        Output folders that *receive* some of the ``outputs`` (``identify --out DIR``, ``sweep --out``;
        created if missing, not replaced as a whole): refused when an input lies directly in them (an
        output never goes next to an input), or when they are a file.

    Every output, folder and ``into`` folder is also refused when it lies in the installed package
    (:data:`PACKAGE_ROOT`: its modules and package data such as ``model/paper.toml``), or, for folders,
    holds it.  ``overwrite`` never applies to inputs or package data.

    Returns
    -------
    dict
        ``{name: resolved Path}`` of the outputs and folders.

    Raises
    ------
    InputError
        One line naming the output and the input (or other output) it would overwrite, a missing
        output folder, an existing file without ``overwrite``, an output that is a directory.
    """
    pairs = (inputs or {}).items() if hasattr(inputs or {}, "items") else (("an input", p) for p in inputs)
    ins = [(name, resolved(p)) for name, p in pairs if p is not None]
    outs = {name: resolved(p) for name, p in (outputs or {}).items() if p is not None}
    dirs = {name: resolved(p) for name, p in (folders or {}).items() if p is not None}
    receiving = {name: resolved(p) for name, p in (into or {}).items() if p is not None}
    seen: dict = {}
    for name, out in outs.items():
        for in_name, inp in ins:
            if _same(out, inp):
                raise InputError(f"{out}: {name} would overwrite {_named(in_name, inp)}; choose another output")
        for other, path in seen.items():
            if _same(out, path):
                raise InputError(f"{out}: {name} and {other} name the same file; give them different names")
        seen[name] = out
        _refuse_package(name, out)
        if out.is_dir():
            raise InputError(f"{out}: {name} is a directory; give an output file name")
        if not out.parent.is_dir() and out.parent not in receiving.values():
            raise InputError(f"{out}: {name}: output folder {out.parent} does not exist")
        if out.exists() and not overwrite:
            raise InputError(f"{out}: {name}: file exists; choose another name or pass --overwrite")
    for name, folder in {**dirs, **receiving}.items():
        if folder.exists() and not folder.is_dir():
            raise InputError(f"{folder}: {name}: output path exists and is not a directory")
        _refuse_package(name, folder)
        if PACKAGE_ROOT.is_relative_to(folder):
            raise InputError(f"{folder}: {name} holds the installed package amb_validate ({PACKAGE_ROOT}); "
                             "choose another output folder")
    for name, folder in receiving.items():
        for in_name, inp in ins:
            if _same(folder, inp) or inp.parent == folder:
                raise InputError(f"{folder}: {name} holds {_named(in_name, inp)}; outputs never go next to "
                                 "an input: choose another output folder")
    for name, folder in dirs.items():
        for in_name, inp in ins:
            if _same(folder, inp) or inp.is_relative_to(folder):
                raise InputError(f"{folder}: {name} holds {_named(in_name, inp)}; the report folder is "
                                 "replaced as a whole, so it must not hold inputs: choose another output folder")
        for out_name, out in outs.items():
            if out.is_relative_to(folder):
                raise InputError(f"{folder}: {name} would hold the output {out_name} ({out}); choose another folder")
    return {**outs, **dirs, **receiving}


def _refuse_package(name: str, path: Path) -> None:
    if _in_package(path):
        raise InputError(f"{path}: {name} lies in the installed package amb_validate ({PACKAGE_ROOT}), whose "
                         "files (paper.toml, the scenarios) are inputs of every run; choose an output outside it")


# --- signals held during the few steps that must not be cut in half ---------------------------------
# A KeyboardInterrupt (Ctrl-C, or SIGTERM as the CLI raises it) that lands inside a netCDF/HDF5 write can
# leave a library lock taken (the cleanup then waits on it for ever) or be swallowed by a finaliser.  The
# CLI's handlers ask :func:`signals_held` and, inside such a step, only note the signal; it is raised
# again as soon as the step ends, so the ``finally`` clauses here still remove every temporary file.
_held = {"depth": 0, "pending": None}


def signals_held() -> bool:
    """True while the main thread is inside :func:`hold_signals` (a signal handler then calls
    :func:`hold_signal` instead of raising)."""
    return _held["depth"] > 0


def hold_signal(signum: int) -> None:
    """Note ``signum`` for re-delivery when the outermost :func:`hold_signals` block ends."""
    _held["pending"] = signum


@contextlib.contextmanager
def hold_signals():
    """Run the block with signals held (see :func:`signals_held`); a signal that arrived meanwhile is
    re-raised (:func:`signal.raise_signal`) when the block ends.  Only the main thread holds signals."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _held["depth"] += 1
    try:
        yield
    finally:
        _held["depth"] -= 1
        if _held["depth"] == 0 and _held["pending"] is not None:
            signum, _held["pending"] = _held["pending"], None
            signal.raise_signal(signum)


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
    if any(_same(target.resolve(), Path(p)) for p in protected):  # hard links too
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
        with hold_signals():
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
    with atomic_output(path, protected=protected) as tmp, hold_signals():
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    return Path(path)


def write_netcdf_atomic(ds, path, *, protected=()) -> Path:
    """``ds.to_netcdf`` into a temporary file in the target folder, then ``os.replace``; returns the path."""
    with atomic_output(path, protected=protected) as tmp, hold_signals():  # no interrupt inside HDF5's locks
        ds.to_netcdf(tmp)
    return Path(path)


def _is_replaceable(folder: Path, replaceable) -> tuple[bool, list]:
    """(True, []) if ``folder`` holds only names matched by ``replaceable`` (glob patterns), else
    (False, the first foreign names)."""
    import fnmatch

    foreign = [p.name for p in folder.iterdir()
               if p.is_dir() or not any(fnmatch.fnmatch(p.name, pat) for pat in replaceable)]
    return not foreign, sorted(foreign)[:3]


def check_folder_replaceable(folder, replaceable) -> None:
    """InputError unless ``folder`` is missing, empty or holds only names matching ``replaceable``."""
    folder = resolved(folder)
    if not folder.is_dir():
        return
    ok, foreign = _is_replaceable(folder, replaceable)
    if not ok:
        raise InputError(f"{folder}: output folder holds other files ({', '.join(foreign)}); the report folder "
                         "is replaced as a whole: choose a new or empty folder")


@contextlib.contextmanager
def atomic_folder(target, *, replaceable=("*",)):
    """Yield a temporary folder beside ``target``; on success it replaces ``target`` as a whole.

    A missing ``target`` is created (with its parents); an existing one must hold only files matching
    ``replaceable`` (glob patterns: the names a previous run wrote), so that no file of the user is
    lost.  The old folder is moved aside, the new one renamed into place, then the old one removed:
    a kill at any moment leaves either the old or the new report complete (plus, at worst, a hidden
    ``.NAME.*.tmp`` or ``.NAME.*.old`` folder beside it), never a mix.  On any error or interrupt the
    temporary folder is removed and ``target`` is left as it was.
    """
    target = Path(os.fspath(target)).expanduser().absolute()
    check_folder_replaceable(target, replaceable)
    parent = target.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{target}: cannot create the output folder {parent} ({exc.strerror})") from None
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=parent))
    except OSError as exc:
        raise InputError(f"{target}: cannot write in {parent} ({exc.strerror})") from None
    os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes 0700; give the folder the permissions mkdir would
    old = None
    try:
        yield tmp
        with hold_signals():
            if target.exists():
                old = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=parent))
                os.replace(target, old / target.name)
            os.replace(tmp, target)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
        if old is not None:
            if not target.exists() and (old / target.name).exists():  # the swap failed: put the old one back
                os.replace(old / target.name, target)
            shutil.rmtree(old, ignore_errors=True)
