"""Atomic output files and the input/output checks, the one implementation every writer and command uses.

A file is written to a temporary file in the target folder, then moved into place with
:func:`os.replace`, so that a reader never sees half a file and an interrupted run leaves neither a
partial output nor a temporary file behind.  A folder of outputs (a report) is written into a
temporary folder beside it and renamed as a whole (:func:`atomic_folder`), so that a killed run never
leaves a mix of old and new files.

:func:`check_outputs` is what every command calls *before* it computes anything: every path resolved
(symlinks, ``..``), every output checked against every input (the default parameter file and rig
files included) and against the other outputs.  Only regular files are ever replaced (never a
device, a FIFO, a directory or a symbolic link), no output is ever named ``*.tdms_index`` (npTDMS reads
``X.tdms_index`` as the index of ``X.tdms``), and a stale index beside a TDMS output is refused, or removed
with ``--overwrite``.  Each output and report folder is claimed (:func:`claim`: a lock file beside it), so
that two runs never write one output at the same time.
"""

from __future__ import annotations

import atexit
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
    given = {name: Path(os.fspath(p)).expanduser().absolute() for name, p in (outputs or {}).items() if p is not None}
    for name, path in given.items():
        _refuse_unwritable_name(name, path, symlink=False)
    for name, path in {**(folders or {}), **(into or {})}.items():
        if path is not None:
            _refuse_unwritable_name(name, Path(os.fspath(path)).expanduser().absolute(), folder=True)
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
        if given[name].is_symlink():  # the name as given: a symlink is refused, never followed
            _refuse_unwritable_name(name, given[name])
        if out.is_dir():
            raise InputError(f"{out}: {name} is a directory; give an output file name")
        if not out.parent.is_dir() and out.parent not in receiving.values():
            raise InputError(f"{out}: {name}: output folder {out.parent} does not exist")
        if out.exists() and not overwrite:
            raise InputError(f"{out}: {name}: file exists; choose another name or pass --overwrite")
        _refuse_non_regular(name, out)
        index = tdms_index_of(out)
        if index is not None and os.path.lexists(index) and not overwrite:
            raise InputError(f"{out}: {name}: an index file {index.name} lies beside it, which npTDMS would read "
                             "as the new file's index; remove it or pass --overwrite (which removes it)")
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
    for name, path in {**outs, **dirs}.items():  # every check passed: take the outputs for this run
        claim(path, what=name)
    return {**outs, **dirs, **receiving}


#: how an output's name may not end: npTDMS reads ``X.tdms_index`` beside ``X.tdms`` as its index
TDMS_INDEX_SUFFIX = ".tdms_index"


def tdms_index_of(path) -> Path | None:
    """The index file npTDMS would read with TDMS file ``path`` (``X.tdms`` -> ``X.tdms_index``; npTDMS
    appends ``_index`` to the name as given), None for a file that is not named ``*.tdms``."""
    path = Path(os.fspath(path))
    return path.with_name(path.name + "_index") if path.name.lower().endswith(".tdms") else None


def shown(path) -> str:
    """``path`` as a message can print it on one line: control characters escaped, bytes that are not
    UTF-8 (a name made by another encoding) written as ``\\xNN``."""
    try:
        text = os.fsencode(os.fspath(path)).decode("utf-8", "backslashreplace")
    except TypeError:  # not a path (an OSError's filename can be a descriptor number)
        text = str(path)
    return repr(text) if any(not c.isprintable() for c in text) else text


def _refuse_unwritable_name(name: str, path: Path, *, folder: bool = False, symlink: bool = True) -> None:
    """Names no output may have: not UTF-8 (it could not be printed nor stored in a netCDF attribute),
    a control character (a newline would split the one-line messages), a TDMS index name, a symlink."""
    text = str(path)
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        raise InputError(f"{shown(path)}: {name}: the name is not valid UTF-8 text; choose a name in UTF-8") from None
    if any(ord(c) < 32 or ord(c) == 127 for c in text):
        raise InputError(f"{shown(path)}: {name}: the name holds a control character (a newline, a tab, ...); "
                         "choose a plain name")
    if not folder and path.name.lower().endswith(TDMS_INDEX_SUFFIX):
        raise InputError(f"{shown(path)}: {name}: npTDMS reads a file named *{TDMS_INDEX_SUFFIX} as the index of the "
                         "TDMS file beside it (and would misread that file); choose another name")
    if symlink and not folder and path.is_symlink():
        raise InputError(f"{shown(path)}: {name} is a symbolic link (to {shown(os.readlink(path))}); outputs replace "
                         "regular files only: give the link's target or another name")


def _refuse_non_regular(name: str, path: Path) -> None:
    """Only regular files are replaced: never a device (``--out /dev/null --overwrite`` run as root
    replaced the machine's /dev/null with a file), a FIFO or a socket."""
    if os.path.lexists(path) and not path.is_symlink() and not path.is_file():
        raise InputError(f"{shown(path)}: {name} exists and is not a regular file (a device, a FIFO or a socket); "
                         "outputs replace regular files only: choose another name")


# --- claims: one run per output at a time ----------------------------------------------------------
# Two runs into one --out both exited 0 and one report silently replaced the other.  Every output file
# and report folder a run will write is claimed once its checks pass: an exclusive lock (flock) on a
# hidden lock file beside it, ``.NAME.lock``, which the operating system releases when the process ends,
# however it ends; the file is removed when the run lets go.  A second run is refused in one line.
try:  # POSIX; elsewhere outputs are not claimed
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None

_claims: dict = {}  # lock file -> (fd, folders created for it, the output it guards)


def lock_file(path) -> Path:
    """The lock file of output ``path``: ``.NAME.lock`` beside it."""
    path = resolved(path)
    return path.parent / f".{path.name or 'root'}.lock"


def claim(path, *, what: str = "the output") -> None:
    """Take output ``path`` (a file or a report folder) for this run, or refuse it with one line when
    another run holds it.  Idempotent within a process (a command checks, then its library call checks
    again); missing parent folders are created and removed again on :func:`release` if still empty."""
    if fcntl is None:  # pragma: no cover
        return
    lock = lock_file(path)
    if lock in _claims:
        return
    created = _make_folders(lock.parent, what)
    try:
        fd = _locked(lock, path, what)
    except BaseException:
        _remove_empty(created)
        raise
    _claims[lock] = (fd, created, resolved(path))


def _make_folders(folder: Path, what: str) -> list:
    created = []
    for parent in reversed([folder, *folder.parents]):
        if not parent.exists():
            try:
                parent.mkdir()
            except FileExistsError:
                continue
            except OSError as exc:
                _remove_empty(created)
                raise InputError(f"{shown(folder)}: {what}: cannot create the folder ({exc.strerror})") from None
            created.append(parent)
    return created


def _locked(lock: Path, path, what: str) -> int:
    """An open descriptor of ``lock`` holding its exclusive flock."""
    flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    for _attempt in range(20):
        try:
            fd = os.open(lock, flags, 0o666 & ~_umask())
        except OSError as exc:
            raise InputError(f"{shown(path)}: {what}: cannot create its lock file {lock.name} in {shown(lock.parent)} "
                             f"({exc.strerror})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = _holder(fd)
            os.close(fd)
            raise InputError(f"{shown(path)}: {what} is being written by another amb-validate run{holder}; wait "
                             "for it to finish or choose another output") from None
        try:  # the holder may have removed the file between our open and our lock: lock the one that is there
            same = os.stat(lock, follow_symlinks=False).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            return fd
        os.close(fd)
    raise InputError(f"{shown(path)}: {what}: its lock file {lock.name} keeps changing; another run is using it")


def _holder(fd: int) -> str:
    try:
        pid = int(os.pread(fd, 32, 0).split()[0])
    except (OSError, ValueError, IndexError):
        return ""
    return f" (process {pid})"


def release(path) -> None:
    """Let go of output ``path`` (see :func:`claim`); nothing if this process does not hold it."""
    entry = _claims.pop(lock_file(path), None)
    if entry is None:
        return
    fd, created, _target = entry
    try:
        os.unlink(lock_file(path))  # while still locked: a waiting run then locks a file of its own
    except OSError:
        pass
    os.close(fd)
    _remove_empty(created)


def release_claims() -> None:
    """Let go of every output this process holds (the end of a command; also at exit)."""
    created = [folder for _fd, folders, _target in _claims.values() for folder in folders]
    for _lock, (_fd, _created, target) in list(_claims.items()):
        release(target)
    _remove_empty(sorted(set(created), key=lambda f: len(f.parts)))  # one claim's folder held another's lock


def _remove_empty(folders) -> None:
    """Remove the folders a claim created (deepest first) that are still empty: a refused or failed run
    leaves no empty --out folder behind."""
    for folder in reversed(list(folders)):
        try:
            folder.rmdir()
        except OSError:
            break


atexit.register(release_claims)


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


def interrupt_in(exc) -> BaseException | None:
    """The KeyboardInterrupt (Ctrl-C, or SIGTERM as the CLI raises it) in ``exc``'s chain of causes and
    contexts, or None.  An interrupt that lands inside a numba kernel call comes back as ``SystemError:
    ... returned a result with an exception set``, one inside an extension module's import as
    ``ImportError: initialization failed``: each keeps the interrupt as its cause, and is the interrupt."""
    seen, todo = set(), [exc]
    while todo:
        exc = todo.pop()
        if exc is None or id(exc) in seen:
            continue
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        todo += [exc.__context__, exc.__cause__]
    return None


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
    _refuse_unwritable_name("the output", target.absolute())
    _refuse_non_regular("the output", target)
    index = tdms_index_of(target)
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
            if index is not None and os.path.lexists(index):  # stale: it describes the file being replaced
                _refuse_non_regular("the stale TDMS index", index)
                index.unlink()  # first: a reader in between sees the old file without an index, never a mix
            os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()
        index = tmp.with_name(tmp.name + "_index")  # a TDMS writer's index file, if one was made
        if index.exists():
            index.unlink()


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
def atomic_folder(target, *, replaceable=("*",), check=None):
    """Yield a temporary folder beside ``target``; on success it replaces ``target`` as a whole.

    A missing ``target`` is created (with its parents); an existing one must pass ``check(target)``
    (a callable raising InputError: report folders use the marker of
    :func:`amb_validate._report_folder.check_replaceable`), or, without ``check``, hold only files matching
    ``replaceable`` (glob patterns), so that no file of the user is lost.  The old folder is moved aside, the new one renamed into place, then the old one removed:
    a kill at any moment leaves either the old or the new report complete (plus, at worst, a hidden
    ``.NAME.*.tmp`` or ``.NAME.*.old`` folder beside it), never a mix.  On any error or interrupt the
    temporary folder is removed and ``target`` is left as it was.
    """
    target = Path(os.fspath(target)).expanduser().absolute()
    if check is not None:
        check(target)
    else:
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
        if check is not None:
            check(target)  # again: a file put into the folder while the run computed is never lost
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
