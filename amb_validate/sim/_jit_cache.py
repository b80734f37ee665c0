"""Is numba's on-disk cache of the simulator kernels cold?  (Then the first run compiles them, ~10 s.)

Looks at the cache index of the kernels a simulation calls, through numba's own cache objects
(``Dispatcher._cache``, private but stable since numba 0.49); anything unexpected answers "not cold",
so the worst case is a missing hint, never an error.
"""

from __future__ import annotations

#: the kernels every simulation calls (their callees are compiled and cached with them)
_ENTRY_POINTS = ("integrate_core",)


def cache_is_cold() -> bool:
    """True when the compiled kernels are not in numba's cache for this machine and source (a fresh
    environment, or kernels.py changed): the next simulation compiles them first."""
    try:
        from amb_validate.sim import kernels

        for name in _ENTRY_POINTS:
            dispatcher = getattr(kernels, name)
            cache = getattr(dispatcher, "_cache", None)
            if cache is None or dispatcher.overloads:  # JIT disabled, or compiled in this process already
                return False
            if not cache._cache_file._load_index():  # no index, or stale (source changed): compile
                return True
    except Exception:  # noqa: BLE001 - a hint only: never fail a run over it
        return False
    return False
