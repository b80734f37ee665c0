"""Provenance of a result: code version, package versions, input files and their sha256, options,
command line, time stamp.  Everything is a plain JSON-ready value."""

from __future__ import annotations

import datetime as _dt
import hashlib
import os
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path

PACKAGES = ("amb_validate", "numpy", "scipy", "xarray", "numba", "matplotlib", "nptdms", "pandas", "click")


def sha256_file(path) -> str | None:
    """Hex sha256 of a file, or None if it cannot be read."""
    try:
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        return h.hexdigest()
    except OSError:
        return None


def package_versions() -> dict:
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def git_commit() -> dict | None:
    """``{"commit": sha, "dirty": bool}`` of the source tree the package runs from, or None (not a git
    checkout, git missing)."""
    here = Path(__file__).resolve().parents[2]
    try:
        sha = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=5, check=True).stdout.strip()
        status = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=5, check=True).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": sha, "dirty": bool(status.strip())} if sha else None


def describe_file(path) -> dict | None:
    """``{"path": absolute path, "sha256": hex}`` of an input file (None for no path)."""
    if not path:
        return None
    p = Path(os.fspath(path)).expanduser()
    p = p.absolute() if not p.is_absolute() else p
    return {"path": str(p), "sha256": sha256_file(p)}


def _outside_ranges(params) -> list:
    """What ``params`` (a Params; a path says nothing) holds outside its ranges, when that was allowed."""
    if not getattr(params, "allow_outside_ranges", False):
        return []
    from amb_validate.model.params import outside_ranges

    return outside_ranges(params)


def collect(inputs=None, *, params=None, rig=None, options=None, argv=None) -> dict:
    """Provenance dict.

    Parameters
    ----------
    inputs : dict, optional
        ``{role: path}`` of the input files (missing or None paths are skipped).
    params : Params or path, optional
        The parameters (their file; with ``allow_outside_ranges`` also the values outside their ranges).
    rig : path, optional
        Rig file.
    options : dict, optional
        The options the result was computed with.
    argv : list of str, optional
        Command line (default ``sys.argv``).
    """
    return {
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "versions": package_versions(),
        "git": git_commit(),
        "platform": platform.platform(),
        "inputs": {role: describe_file(p) for role, p in (inputs or {}).items() if p},
        "params_file": describe_file(getattr(params, "source_file", params)),
        # values outside their physical range, run with --allow-outside-ranges (empty: none)
        "params_outside_ranges": _outside_ranges(params),
        "rig_file": describe_file(rig),
        "options": options or {},
        "command_line": list(sys.argv if argv is None else argv),
    }


def input_paths(provenance: dict, sources: dict | None = None) -> set:
    """Resolved paths of every input named in a provenance dict and in ``sources`` ({role: path})."""
    paths = set()
    entries = list((provenance.get("inputs") or {}).values()) + [provenance.get("params_file"),
                                                                   provenance.get("rig_file")]
    for e in entries:
        if e and e.get("path"):
            paths.add(Path(e["path"]).resolve())
    for p in (sources or {}).values():
        if p and not str(p).startswith("<"):
            paths.add(Path(p).resolve())
    return paths
