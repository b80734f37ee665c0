"""Validators of input files shared across layers (issue 16): the scenario file's keys, sizes and band.

The parameter set has its one validator in :func:`amb_validate.model.params.check_params`; sizes are
bounded in :mod:`amb_validate.limits`; outputs are checked against inputs in
:func:`amb_validate._atomic.check_outputs`.  This module holds what the study's scenario loader calls
(``study/reproduce.py``), so that a scenario file is refused like a parameter or rig file: unknown
tables and keys, unknown assumption names, a size beyond the limit, a seed outside 0..2^63 - 1, a band
that is not two numbers.
"""

from __future__ import annotations

import math

from amb_validate.errors import ParameterError
from amb_validate.limits import check_seed, check_size

#: the keys of every table of a scenario file (``study`` holds the study's numbers: free keys)
SCENARIO_KEYS = {
    "scenario": {"name", "title", "reading", "start", "start_reason", "window", "rpm", "touchdown", "block_model"},
    "ensemble": {"geometry", "placement", "design_reason", "assumptions_varied", "size", "check_members", "seed",
                 "rtol", "atol"},
    "band": {"reduction", "source"},
    "finding": {"text"},
    "study": None,
    "loose": {"solver", "tolerance_scaling", "rtol", "atol"},  # a mechanism scenario (docs/reproduction.md)
    "guard": {"min_growth_without", "max_converged_reduction"},
}


def check_scenario_doc(doc: dict, path, *, known_assumptions) -> None:
    """Refuse a scenario document with unknown tables or keys, unknown names in
    ``ensemble.assumptions_varied``, an ensemble larger than the ``members`` limit, or a ``band.reduction``
    that is not ``[low, high]`` (two finite numbers, low < high).  One ParameterError naming the file."""
    unknown = sorted(set(doc) - set(SCENARIO_KEYS))
    if unknown:
        raise ParameterError(f"{path}: unknown table(s) {', '.join(f'[{u}]' for u in unknown)}; a scenario has "
                             f"{', '.join(f'[{k}]' for k in SCENARIO_KEYS)}")
    for table, keys in SCENARIO_KEYS.items():
        entry = doc.get(table, {})
        if not isinstance(entry, dict):
            raise ParameterError(f"{path}: [{table}] must be a table")
        if keys is None:
            continue
        extra = sorted(set(entry) - keys)
        if extra:  # a misspelt key would otherwise be ignored silently
            raise ParameterError(f"{path}: unknown key(s) {', '.join(f'{table}.{k}' for k in extra)}; "
                                 f"[{table}] has {', '.join(sorted(keys))}")
    ensemble = doc.get("ensemble", {})
    varied = ensemble.get("assumptions_varied", [])
    if not (isinstance(varied, list) and all(isinstance(v, str) for v in varied)):
        raise ParameterError(f"{path}: ensemble.assumptions_varied must be a list of assumption names, got {varied!r}")
    wrong = sorted(set(varied) - set(known_assumptions))
    if wrong:
        raise ParameterError(f"{path}: ensemble.assumptions_varied: unknown assumption(s) {', '.join(wrong)}; "
                             f"known: {', '.join(sorted(known_assumptions))}")
    for key in ("size", "check_members"):
        if key in ensemble:
            value = ensemble[key]
            if isinstance(value, bool) or not isinstance(value, int):
                raise ParameterError(f"{path}: ensemble.{key} must be a whole number, got {value!r}")
            check_size("members", value, f"{path}: ensemble.{key} = {value}")
    if "seed" in ensemble:  # numpy refuses a negative seed with a traceback, a huge one overflows int64
        check_seed(ensemble["seed"], f"{path}: ensemble.seed = {ensemble['seed']!r}")
    band = doc.get("band", {})
    if "reduction" in band:
        rng = band["reduction"]
        if not (isinstance(rng, list) and len(rng) == 2
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in rng)
                and rng[0] < rng[1]):
            raise ParameterError(f"{path}: band.reduction must be [low, high], two numbers with low < high, "
                                 f"got {rng!r}")


__all__ = ["SCENARIO_KEYS", "check_scenario_doc"]
