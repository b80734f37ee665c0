""":func:`balance_files`: what ``amb-validate balance`` does with files — the records, the balancing, the report
folder — so that Python gets the command's numbers."""

from __future__ import annotations

import xarray as xr

from amb_validate.balance.core import balance
from amb_validate.balance.weights import Weight
from amb_validate.errors import InputError
from amb_validate.records import record_for


def balance_files(reference, trials=(), *, model: bool = False, rig=None, params=None, model_options=None,
                  blocks: bool | None = None, planes=None, correction_radius: float | None = None, speeds_rpm=None,
                  window=None, grade: float | None = None, holes=None, csv=None, out=None, argv=None):
    """Balance from recording files (``amb-validate balance``).

    Parameters
    ----------
    reference : path or Dataset  the reference run
    trials : sequence of (path or Dataset, Weight or "G:MM:DEG[:PLANE]")  the trial runs and their weights
    model, params, model_options, blocks, planes, correction_radius, speeds_rpm, window, grade, holes
        as :func:`amb_validate.balance.balance` (radius and planes [m], speeds [r/min], grade [mm/s])
    rig : Rig or path, optional  for raw recordings (default: beside each file, in its properties, ...)
    csv : dict, optional  ``{"sample_rate": HZ, "channels": [...]}`` for header-less CSV files
    out : path, optional  the report folder (checked before anything is computed; replaced as a whole)
    argv : the command line for the provenance

    Returns
    -------
    BalanceResult (with ``provenance``; saved to ``out`` when given)
    """
    from amb_validate.model.params import DEFAULT_PARAMS_FILE, Params
    from amb_validate.report.provenance import collect

    pairs = []
    for k, item in enumerate(trials):
        try:
            path, weight = item
        except (TypeError, ValueError):
            raise InputError(f"trial {k + 1}: expected (recording, weight), got {item!r}") from None
        pairs.append((path, weight if isinstance(weight, Weight) else Weight.parse(weight, f"--trial-weight {k + 1}")))
    inputs = {"reference": _path_of(reference)}
    inputs.update({f"trial_{k + 1}": _path_of(p) for k, (p, _) in enumerate(pairs)})
    params_file = params.source_file if isinstance(params, Params) else (params or DEFAULT_PARAMS_FILE)
    if out is not None:
        from amb_validate.report.balance import check_balance_folder

        check_balance_folder(out, [p for p in inputs.values() if p] + [params_file] + ([str(rig)] if rig else []))
    notes: list[str] = []
    ref = record_for(reference, rig, role="reference", notes=notes, csv=csv)
    runs = [(record_for(p, rig, role=f"trial {k + 1}", notes=notes, csv=csv), w) for k, (p, w) in enumerate(pairs)]
    if out is not None:  # the rig files the records went through are inputs too
        from amb_validate.report.balance import check_balance_folder

        check_balance_folder(out, [p for p in inputs.values() if p] + [params_file]
                             + [r.attrs.get("rig_file") for r in [ref] + [d for d, _ in runs] if r.attrs.get("rig_file")])
    result = balance(ref, runs, model=model, params=params, model_options=model_options, blocks=blocks, planes=planes,
                     correction_radius=correction_radius, speeds_rpm=speeds_rpm, window=window, grade=grade,
                     holes=holes, notes=notes)
    rig_file = next((r.attrs.get("rig_file") for r in [ref] + [d for d, _ in runs] if r.attrs.get("rig_file")), None)
    result.provenance = collect(inputs, params=params if isinstance(params, Params) else params_file, rig=rig_file,
                                options=result.options, argv=argv)
    if out is not None:
        result.save(out)
    return result


def _path_of(item):
    return None if item is None or isinstance(item, xr.Dataset) else str(item)


__all__ = ["balance_files"]
