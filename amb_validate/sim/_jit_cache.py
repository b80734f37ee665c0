"""numba's on-disk cache of the simulator kernels, keyed on the content of every kernel source file.

Why a locator of our own: numba's ``cache=True`` keys a compiled kernel on the source of *its own* file
only.  ``integrate_core`` (``_stepping.py``) inlines the right-hand side of ``_rhs.py``; edit the bearing
force there and numba still loads the stepper compiled with the old force, silently (issue 26: the p-p
1.4731e-05 m of the old force against 1.3812e-05 m from an empty cache).  :class:`KernelCacheLocator`
puts every kernel of this package in one cache folder named by a hash of *all* the ``amb_validate/sim``
sources, numba's and llvmlite's versions: any edit, ``git pull`` or upgrade gives a new folder (the
kernels compile once again), so a stale kernel can never be loaded.  The folder lies under the user's
cache (``$XDG_CACHE_HOME`` or ``~/.cache``)``/amb_validate/numba/<key>``, or ``$NUMBA_CACHE_DIR/
amb_validate-<key>`` when the user sets ``NUMBA_CACHE_DIR``; when neither is writable, a temporary folder
of this process (compiled every run, never stale).  The eight most recently used keys are kept, older
ones removed.

The locator is registered ahead of numba's own (``CacheImpl._locator_classes``, numba's documented list of
locators, also what ``NUMBA_CACHE_LOCATOR_CLASSES`` overrides) when this module is imported, which the
kernel modules do before they define a kernel (they take ``njit`` from here).  For any file outside
``amb_validate/sim`` it answers None, so other packages' caches are untouched.

``cache_is_cold`` looks for numba's cache index of the kernels a simulation calls in the folder of this
source's key: it answers for the same key.  Anything unexpected answers "not cold", so the worst case is a
missing hint.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import tempfile
from pathlib import Path

import numba
from numba import njit as _numba_njit
from numba.core import caching as _caching

#: the folder whose sources key the cache: every kernel and everything a kernel can inline lives here
SIM_DIR = Path(__file__).resolve().parent
#: cache folders (keys) kept besides the current one; older ones are removed
KEEP_KEYS = 8


def source_key(sim_dir: Path = SIM_DIR) -> str:
    """The cache key [hex]: sha256 over numba's and llvmlite's versions and the bytes of every ``*.py``
    in ``sim_dir``, sorted by name (a file's name is part of its hash, so a rename changes it too)."""
    import llvmlite

    h = hashlib.sha256()
    h.update(f"numba {numba.__version__} llvmlite {llvmlite.__version__} {sys.version}".encode())
    for path in sorted(sim_dir.glob("*.py")):
        h.update(path.name.encode() + b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:20]


def _user_cache_root() -> Path:
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "amb_validate" / "numba"


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except OSError:
        return False
    return True


def _prune(root: Path, keep: str) -> None:
    """Remove cache folders of other keys beyond the ``KEEP_KEYS`` most recently used (best effort)."""
    try:
        others = [p for p in root.iterdir() if p.is_dir() and p.name != keep]
        others.sort(key=lambda p: p.stat().st_mtime, reverse=True)
        for old in others[KEEP_KEYS:]:
            shutil.rmtree(old, ignore_errors=True)
    except OSError:
        pass


def _resolve_cache_dir(key: str) -> Path:
    """The folder for ``key``: under ``$NUMBA_CACHE_DIR`` (the user's choice) or the user cache, or a
    temporary folder of this process when neither is writable."""
    user_dir = os.environ.get("NUMBA_CACHE_DIR")
    if user_dir:
        path = Path(user_dir) / f"amb_validate-{key}"
    else:
        root = _user_cache_root()
        path = root / key
        if _writable(path):
            _prune(root, key)
    if not _writable(path):
        path = Path(tempfile.mkdtemp(prefix=f"amb_validate-numba-{key}-"))
    try:
        os.utime(path)  # most recently used: kept by _prune
    except OSError:
        pass
    return path


_KEY: str | None = None
_DIR: Path | None = None


def cache_dir() -> Path:
    """The folder this process loads and stores the kernels in (computed once per process)."""
    global _KEY, _DIR
    if _DIR is None:
        _KEY = source_key()
        _DIR = _resolve_cache_dir(_KEY)
    return _DIR


class KernelCacheLocator(_caching._CacheLocator):
    """numba cache locator for the kernels of ``amb_validate/sim``: one folder per content key, and the
    key as the source stamp (so even a folder shared by hand never serves another source)."""

    def __init__(self, py_func, py_file):
        self._lineno = py_func.__code__.co_firstlineno
        self._path = str(cache_dir())

    def ensure_cache_path(self):
        os.makedirs(self._path, exist_ok=True)

    def get_cache_path(self):
        return self._path

    def get_source_stamp(self):
        cache_dir()
        return _KEY

    def get_disambiguator(self):
        return str(self._lineno)

    @classmethod
    def from_function(cls, py_func, py_file):
        try:
            inside = Path(py_file).resolve().parent == SIM_DIR
        except (OSError, TypeError):
            return None
        return cls(py_func, py_file) if inside else None


def install() -> None:
    """Register :class:`KernelCacheLocator` ahead of numba's locators (idempotent)."""
    classes = _caching.CacheImpl._locator_classes
    if KernelCacheLocator not in classes:
        classes.insert(0, KernelCacheLocator)


install()
#: the decorator of every kernel module: numba's njit, imported from here so that the locator is
#: registered before the first kernel is defined
njit = _numba_njit

#: the kernels every simulation calls (their callees are compiled and cached with them)
_ENTRY_POINTS = ("integrate_core",)


def cache_is_cold() -> bool:
    """True when the compiled kernels are not in this source's cache folder (a fresh environment, or any
    file of ``amb_validate/sim`` changed): the next simulation compiles them first.

    The folder is this source's own (:func:`cache_dir`, named by the content key, which is also the
    entries' source stamp), so an index file of an entry point there is an index numba will load; the
    kernel modules are not imported for the answer (this module is imported by them: no import circle)."""
    try:
        if numba.config.DISABLE_JIT:
            return False
        kernels = sys.modules.get("amb_validate.sim.kernels")
        for name in _ENTRY_POINTS:
            if getattr(getattr(kernels, name, None), "overloads", None):  # compiled in this process already
                return False
            if not any(cache_dir().glob(f"*.{name}-*.nbi")):  # numba's index: <module>.<name>-<line>.py3X.nbi
                return True
    except Exception:  # noqa: BLE001 - a hint only: never fail a run over it
        return False
    return False


def compiled_signatures() -> dict[str, int]:
    """How many specialisations each simulator kernel holds in this process (compiled or loaded from the
    cache), by kernel name; kernels never called are left out.

    Looks at every numba dispatcher defined in the loaded ``amb_validate.sim`` modules (so it follows the
    kernels wherever they live).  Loaded from a warm cache, only the kernels called from Python appear
    (their callees come inside their cached code); compiled in this process, the callees appear too.  One
    call path should need one specialisation per kernel: a count above 1 is a caller passing other
    dtypes, layouts or literal types (benchmarks/bench_sim.py reports it; tests/test_startup.py guards it).
    """
    import sys

    counts = {}
    for mod_name, module in list(sys.modules.items()):
        if module is None or not (mod_name == "amb_validate.sim" or mod_name.startswith("amb_validate.sim.")):
            continue
        for name, obj in vars(module).items():
            py_func = getattr(obj, "py_func", None)
            if py_func is None or getattr(py_func, "__module__", None) != mod_name:
                continue  # not a dispatcher, or one imported from another module (counted there)
            n = len(getattr(obj, "signatures", ()))
            if n:
                counts[name] = n
    return counts
