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
