"""The budget of one comparison, whatever it compares: u_num from the variants of the simulation, u_input
from the ensemble, u_D from the measurement's terms, combined per quantity and channel into entries
(:func:`assemble`)."""

from __future__ import annotations

import math
import time as _time

import numpy as np

from amb_validate.model.uncertainty import replace_changes
from amb_validate.vv.budget import CALIBRATED, DEFAULT_K, VALIDATED, ValidationBudget, ValidationEntry
from amb_validate.vv.ensemble import (
    DEFAULT_MEMBERS,
    DEFAULT_SEED,
    first_order_indices,
    latin_hypercube,
    member_values,
    run_members,
    standardised,
)
from amb_validate.vv.measurement import combine
from amb_validate.vv.quantities import QUANTITIES


def numerical_terms(nominal: dict, variants: dict) -> dict:
    """{term: {key: |S_variant − S|}}: the observed change of every quantity under each variant of the
    simulation (a tighter tolerance, a longer run-in, a finer grid)."""
    out = {}
    for name, values in variants.items():
        out[name] = {key: abs(values.get(key, math.nan) - s) if math.isfinite(s) else math.nan
                     for key, s in nominal.items()}
    return out


def ensemble(settings, params, inputs, *, members: int = DEFAULT_MEMBERS, seed: int = DEFAULT_SEED,
             engine: str = "serial", scheduler=None, workers=None, client=None) -> dict:
    """The members of the Latin hypercube over the inputs that vary: ``values`` {key: (N,)}, ``z`` (N, d)
    standardised draws, ``inputs`` (the varied ones), ``failures`` [(member, error)]."""
    varied = [e for e in inputs.model if e.standard_uncertainty(inputs.nominal[e.name]) > 0]
    if not varied:
        return {"values": {}, "z": np.zeros((0, 0)), "inputs": [], "failures": [], "members": 0}
    u = latin_hypercube(len(varied), members, seed)
    values = member_values(varied, inputs.nominal, u)
    changes = [replace_changes(params, v) for v in values]
    results = run_members(settings, params, changes, engine=engine, scheduler=scheduler, workers=workers,
                          client=client)
    failures = [(i, r["error"]) for i, r in enumerate(results) if "error" in r]
    keys = set().union(*(r["values"].keys() for r in results if "values" in r)) if len(failures) < len(results) else set()
    table = {key: np.array([r["values"].get(key, math.nan) if "values" in r else math.nan for r in results])
             for key in keys}
    return {"values": table, "z": standardised(varied, u), "inputs": varied, "failures": failures,
            "members": members}


def assemble(kind: str, S: dict, D: dict, *, num_terms: dict, ens: dict, d_terms: dict, k: float = DEFAULT_K,
             calibrated=(), at=None, notes=None) -> list:
    """The entries of a budget, in the registry's order of quantities, then channel."""
    registry = QUANTITIES[kind]
    u_d = combine(d_terms)
    num = combine(num_terms)
    entries = []
    keys = sorted(set(S) | set(D), key=lambda kc: (list(registry).index(kc[0]), kc[1]))
    names = [e.name for e in ens["inputs"]]
    for key in keys:
        q = registry[key[0]]
        ys = ens["values"].get(key)
        if ens["inputs"]:
            finite = ys[np.isfinite(ys)] if ys is not None else np.zeros(0)
            u_input = float(np.std(finite, ddof=1)) if finite.size >= 2 else math.nan
        else:
            u_input = 0.0  # nothing stated uncertain
        indices, dominant = {}, None
        if ens["inputs"] and ys is not None:
            fit = first_order_indices(ens["z"], ys)
            if fit["indices"] is not None:
                indices = {n: float(v) for n, v in zip(names, fit["indices"])}
                indices["_r2"] = float(fit["r2"])
                dominant = max(names, key=lambda n: indices[n])
        u_num, num_parts = num.get(key, (math.nan, {}))
        if any(v is None for v in num_parts.values()):  # a variant failed or lost the quantity: u_num unknown
            u_num = math.nan
        ud, d_parts = u_d.get(key, (0.0, {}))
        note = ""
        if ys is not None and ens["inputs"] and np.count_nonzero(~np.isfinite(ys)) and math.isfinite(S.get(key, math.nan)):
            note = f"{np.count_nonzero(~np.isfinite(ys))} of {ys.size} members lack it"
        entry = ValidationEntry.build(
            key[0], key[1], q.unit, S.get(key, math.nan), D.get(key, math.nan), u_num=u_num, u_input=u_input,
            u_d=ud, k=k, angle=q.angle, status=CALIBRATED if key[0] in calibrated else VALIDATED,
            at=(at or {}).get(key, ""), parts={"u_num": num_parts, "u_D": d_parts}, indices=indices,
            dominant_input=dominant, note=note)
        entries.append(entry)
    return entries


def budget_settings(*, kind, members, seed, k, engine, scheduler, ens, inputs, extra=None) -> dict:
    """The settings a budget records (and the provenance's ``validation``)."""
    return {"kind": kind, "members": members if ens["inputs"] else 0, "seed": seed, "k": k, "engine": engine,
            "scheduler": scheduler, "sampling": "Latin hypercube, scipy.stats.qmc.LatinHypercube(seed)",
            "indices": "first order, regression on standardised inputs (S_i = R^2 beta_i^2 / sum beta_j^2)",
            "varied_inputs": [e.name for e in ens["inputs"]],
            "failed_members": [{"member": i, "error": e} for i, e in ens["failures"]],
            "unbalance_known": sorted(inputs.known), **(extra or {})}


class Stopwatch:
    """Wall time of the budget's parts [s]."""

    def __init__(self):
        self.costs: dict = {}
        self._t0 = _time.perf_counter()
        self._last = self._t0

    def lap(self, name: str) -> None:
        now = _time.perf_counter()
        self.costs[name] = now - self._last
        self._last = now

    def done(self) -> dict:
        self.costs["total"] = _time.perf_counter() - self._t0
        return self.costs


def make_budget(entries, inputs, settings, notes, costs=None) -> ValidationBudget:
    """The budget; ``costs`` (wall times of its parts [s]) kept on it for the table, not in its documents
    (two runs of one budget give one document)."""
    return ValidationBudget(entries=entries, inputs=inputs.to_list(), settings=settings, notes=list(notes),
                            costs=dict(costs or {}))


def variant(evaluate, notes: list, what: str) -> dict:
    """One numerical variant's quantities, or {} with a note when it fails (those entries' u_num is then
    unknown and their verdict "not comparable", rather than the comparison lost)."""
    try:
        return evaluate()
    except Exception as exc:  # noqa: BLE001  a tighter tolerance may exceed the step limit: say so
        notes.append(f"u_num: the {what} failed ({type(exc).__name__}: {exc}); u_num unknown")
        return {}



#: u_num's numerical variants: tolerances divided by this, run-in multiplied by that
TOLERANCE_FACTOR = 10.0
RUN_IN_FACTOR = 1.5


def numerical_variants(settings, model, *, rtol: float, atol: float, run_in: float, notes: list, what: str) -> dict:
    """The variants u_num is taken from for a simulated comparison (``what``: "run", "run-up"): the member's
    evaluation at TOLERANCE_FACTOR tighter tolerances and, with a run-in, at a RUN_IN_FACTOR longer one (at
    most the simulator's MAX_RUN_IN) [s]; each as :func:`variant`."""
    from amb_validate.sim.simulate import MAX_RUN_IN

    out = {"tolerance": variant(lambda: settings.evaluate(model, rtol=rtol / TOLERANCE_FACTOR,
                                                          atol=atol / TOLERANCE_FACTOR), notes,
                                f"{what} at a 10x tighter tolerance")}
    if run_in > 0:
        out["run_in"] = variant(lambda: settings.evaluate(model, run_in=min(MAX_RUN_IN, RUN_IN_FACTOR * run_in)),
                                notes, f"{what} with a longer run-in")
    return out

__all__ = ["numerical_terms", "ensemble", "assemble", "budget_settings", "Stopwatch", "make_budget", "variant",
           "numerical_variants", "TOLERANCE_FACTOR", "RUN_IN_FACTOR"]
