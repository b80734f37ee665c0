"""Report folders: a folder is replaced as a whole only if amb-validate wrote it, for the same command.

A report (``compare --out DIR``, ``runup``, ``stability``, ``sensitivity``, ``reproduce``, and every
command that writes a folder of outputs) is written into a temporary folder that then replaces ``DIR`` as a
whole (:func:`amb_validate._atomic.atomic_folder`).  Replacing deletes what ``DIR`` held; before this module
a folder holding only PNG files was taken for a previous report, and ``compare --out ~/Pictures/machine``
deleted ``holiday_photo.png`` with exit 0.  Now every report folder carries a marker file,
:data:`MARKER`, naming the command that wrote it, the version and the files it wrote; a folder is
replaced only when it is missing, empty, or holds that marker of the same command and nothing but the
files the marker lists.  Anything else is refused in one line, whatever files it holds.

How a report writer uses it (the one mechanism; new commands get it by calling these two)::

    folder = check_report_folder(out, inputs, command="identify")   # before any work: one line on a bad
                                                                     # folder; claims it for this run
    ...compute...
    with report_folder(folder, command="identify") as tmp:          # write every file into tmp
        write_atomic(tmp / "identification.json", text)
    # the folder now holds the files and the marker; the claim is let go

:func:`check_report_folder` also claims the folder (:func:`amb_validate._atomic.claim`: a lock beside
it), so that a second run into the same folder is refused while the first one computes, instead of both
exiting 0 and one report silently replacing the other.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import os
from pathlib import Path

from amb_validate._atomic import atomic_folder, check_outputs, claim, release, resolved, shown, write_atomic
from amb_validate.errors import InputError

#: the marker file of a report folder (JSON: report, written_by, created_utc, files)
MARKER = ".amb-validate-report.json"
#: the largest marker read [bytes] (a few hundred in practice)
_MARKER_BYTES = 1_000_000


def read_marker(folder) -> dict | None:
    """The marker of report folder ``folder`` as a dict (keys ``report``, ``written_by``, ``files``), or
    None when it has none, or one that is not a marker amb-validate writes."""
    path = Path(os.fspath(folder)) / MARKER
    try:
        if path.is_symlink() or not path.is_file() or path.stat().st_size > _MARKER_BYTES:
            return None
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not (isinstance(doc, dict) and isinstance(doc.get("report"), str) and isinstance(doc.get("files"), list)
            and all(isinstance(f, str) for f in doc["files"])):
        return None
    return doc


def _names(paths) -> str:
    names = sorted(shown(p.name) for p in paths)
    return ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")


def check_replaceable(folder, command: str) -> None:
    """InputError unless ``folder`` is missing, empty, or a report folder of ``command`` (its marker)
    holding nothing but the files the marker lists."""
    folder = Path(os.fspath(folder))
    if not folder.is_dir():
        return
    entries = list(folder.iterdir())
    if not entries:
        return
    doc = read_marker(folder)
    if doc is None:
        raise InputError(f"{shown(folder)}: the output folder holds {_names(entries)} and is not a report folder "
                         f"written by amb-validate (it has no {MARKER}); a report folder is replaced as a whole, so "
                         "nothing in it would be kept: choose a new or empty folder")
    if doc["report"] != command:
        raise InputError(f"{shown(folder)}: the output folder holds the report of `amb-validate {doc['report']}`; "
                         f"`{command}` replaces its report folder as a whole: choose another folder")
    listed = set(doc["files"])
    foreign = [p for p in entries if p.name != MARKER and (p.name not in listed or p.is_symlink())]
    if foreign:
        raise InputError(f"{shown(folder)}: the output folder holds {_names(foreign)}, which the {command} report "
                         "did not write; a report folder is replaced as a whole: move them or choose another folder")


def check_report_folder(directory, inputs, *, command: str) -> Path:
    """The resolved report folder of ``command``, checked before any work and claimed for this run.

    :func:`amb_validate._atomic.check_outputs` (the folder holds no input, is not a file, not in the
    installed package; claimed), then :func:`check_replaceable`.  Raises InputError in one line."""
    d = Path(os.fspath(directory)).expanduser()
    if d.exists() and not d.is_dir():
        raise InputError(f"{shown(d)}: output path exists and is not a directory")
    folder = check_outputs({}, inputs, folders={"the report folder": d})["the report folder"]
    try:
        check_replaceable(folder, command)
    except InputError:
        release(folder)
        raise
    return folder


def _marker_text(command: str, files) -> str:
    from amb_validate import __version__

    return json.dumps({"report": command, "written_by": f"amb_validate {__version__}",
                       "created_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                       "files": sorted(files)}, indent=1) + "\n"


@contextlib.contextmanager
def report_folder(directory, *, command: str):
    """Yield a temporary folder; the files written into it replace ``directory`` as a whole, with the
    marker naming ``command`` (:data:`MARKER`).  The folder is checked again (:func:`check_replaceable`)
    and claimed if :func:`check_report_folder` has not done so; the claim is let go at the end.  An
    error or interrupt leaves ``directory`` as it was (:func:`amb_validate._atomic.atomic_folder`)."""
    folder = resolved(directory)
    claim(folder, what="the report folder")
    try:
        with atomic_folder(folder, check=lambda target: check_replaceable(target, command)) as tmp:
            yield tmp
            write_atomic(tmp / MARKER, _marker_text(command, [p.name for p in tmp.iterdir()]))
    finally:
        release(folder)


__all__ = ["MARKER", "check_replaceable", "check_report_folder", "read_marker", "report_folder"]
