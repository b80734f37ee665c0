"""What the commands do with a budget: the options (:class:`ValidationOptions`, ``--members``,
``--scheduler``, ``--coverage``, ``--no-validation``, ``--unbalance-from``), the unbalance identified on
another recording, and the budgets of compare, runup and sensitivity with their provenance."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from amb_validate.errors import InputError
from amb_validate.vv.budget import DEFAULT_K
from amb_validate.vv.ensemble import DEFAULT_MEMBERS, DEFAULT_SEED, check_members


@dataclass(frozen=True)
class ValidationOptions:
    """How a command computes its validation budget.

    Attributes
    ----------
    enabled : compute it (``--no-validation``: not, for a quick look)
    members : Latin-hypercube members (``--members``, default 32);  seed : their seed
    k : coverage factor (``--coverage``, default 2)
    scheduler : ``tcp://HOST:PORT`` of a dask scheduler for the members (``--scheduler``); default this process
    workers : an embedded dask cluster of this many processes instead (Python only)
    unbalance_from : a recording of the same rotor to identify the unbalance on (``--unbalance-from``): the
        unbalance is then known, with the identification's interval, and the quantities that depend on it
        are validated
    """

    enabled: bool = True
    members: int = DEFAULT_MEMBERS
    seed: int = DEFAULT_SEED
    k: float = DEFAULT_K
    scheduler: str | None = None
    workers: int | None = None
    unbalance_from: str | None = None

    @property
    def engine(self) -> str:
        return "dask" if (self.scheduler or self.workers) else "serial"


def validation_options(value=True) -> ValidationOptions:
    """:class:`ValidationOptions` from True/False/None, a dict of its fields or itself; checked before any
    work (the ensemble size within its limit, k > 0)."""
    if isinstance(value, ValidationOptions):
        opts = value
    elif value is None or value is True:
        opts = ValidationOptions()
    elif value is False:
        opts = ValidationOptions(enabled=False)
    elif isinstance(value, dict):
        unknown = sorted(set(value) - set(ValidationOptions.__dataclass_fields__))
        if unknown:
            raise InputError(f"validation options: unknown key(s) {', '.join(unknown)}; known: "
                             f"{', '.join(ValidationOptions.__dataclass_fields__)}")
        opts = ValidationOptions(**value)
    else:
        raise InputError(f"validation must be True, False, a dict or ValidationOptions, got {value!r}")
    if opts.enabled:
        opts = replace(opts, members=check_members(opts.members))
        try:
            k = float(opts.k)
        except (TypeError, ValueError):
            k = math.nan
        if not (math.isfinite(k) and k > 0):
            raise InputError(f"--coverage {opts.k!r}: the coverage factor k must be a number > 0 (V&V 20: 2)")
        if opts.scheduler is not None and not str(opts.scheduler).strip():
            raise InputError("--scheduler: give the dask scheduler's address, e.g. tcp://127.0.0.1:8786")
        opts = replace(opts, k=k)
    return opts


def unbalance_elsewhere(path, model, *, rig=None, blocks=None, notes=None):
    """The unbalance identified on *another* recording ``path`` of the same rotor (the Kalman filter of
    ``amb-validate identify``, with the recording's own model settings over ``model``): ``(model with it,
    its uncertainty entries)``; a note says what was found."""
    from amb_validate.ident import identified_params
    from amb_validate.records import load_record, matched_model
    from amb_validate.vv.uncertainty import identified_unbalance

    record = load_record(path, rig)
    m, use_blocks, _ = matched_model(record, model, None, blocks, None, purpose="identification")
    _ided, ident = identified_params(record, m, blocks=use_blocks)
    e_r, beta = ident.estimates["unbalance_eccentricity"], ident.estimates["unbalance_phase"]
    if not e_r.identifiable or beta.value is None:
        raise InputError(f"{path}: --unbalance-from: the unbalance is not identifiable on this recording "
                         f"({e_r.note or beta.note or 'no keyphasor'}); give a steady recording with a keyphasor")
    new = model.replace(rotor__unbalance_eccentricity=float(e_r.value), rotor__unbalance_phase=float(beta.value))
    if notes is not None:
        notes.append(f"--unbalance-from {path}: simulating with the unbalance identified there, e_r "
                     f"{e_r.value * 1e6:.4g} um (std {e_r.std * 1e6:.2g}) at {math.degrees(beta.value):.1f} deg; the "
                     "quantities that depend on the unbalance are validated with its interval")
    return new, identified_unbalance(ident, f"identified on {path}")


def attach_provenance(provenance: dict, budget) -> None:
    """Record the budget's inputs (every [uncertainty] entry with its source), settings and notes in a
    result's provenance (``provenance["validation"]``)."""
    doc = budget.to_dict()
    doc.pop("entries", None)
    provenance["validation"] = doc


def compare_validation(cmp, measured, model, *, blocks, window, rpm, run_in, identified: bool, options,
                       extra=()):
    """The budget of ``compare_files``' comparison (:func:`amb_validate.vv.compare.compare_budget`)."""
    from amb_validate.vv.compare import compare_budget
    from amb_validate.vv.uncertainty import own_model_unbalance, resolve_inputs

    if identified:  # fitted to this record: known as the filter found it, its quantities calibrated, not validated
        extra = _identified_here()
    elif not extra:  # not from another recording: known if the recording was made with this very model
        extra = own_model_unbalance(measured, model)
    inputs = resolve_inputs(model, measured, extra=tuple(extra))
    return compare_budget(cmp, measured, model, blocks=blocks, window=window, rpm=rpm, run_in=run_in,
                          inputs=inputs, calibrated=identified, members=options.members, seed=options.seed,
                          k=options.k, engine=options.engine, scheduler=options.scheduler, workers=options.workers)


def _identified_here() -> tuple:
    """Exact entries for an unbalance identified on the compared record itself: known for the budget, but the
    quantities are marked calibrated, not validated (the comparison cannot test what was fitted to it)."""
    from amb_validate.model.uncertainty import UncertainInput

    src = "identified on this record (--identified)"
    return (UncertainInput("table2.unbalance_eccentricity", "normal", 0.0, source=src, reason="fitted to this record"),
            UncertainInput("assumed.unbalance_phase", "normal", 0.0, source=src, reason="fitted to this record"))


def runup_validation(report, record, simulated, model, *, blocks, run_in, analysis, options, extra=(),
                     simulate=None, analyse=None):
    """The budget of ``runup_files``' report (:func:`amb_validate.vv.runup.runup_budget`; ``simulate`` and
    ``analyse`` the run-up's own functions, handed down by ``runup_files``)."""
    from amb_validate.vv.runup import runup_budget
    from amb_validate.vv.uncertainty import own_model_unbalance, resolve_inputs

    inputs = resolve_inputs(model, record, extra=tuple(extra) or own_model_unbalance(record, model))
    return runup_budget(report, record, simulated, model, blocks=blocks, run_in=run_in, analysis=analysis,
                        inputs=inputs, members=options.members, seed=options.seed, k=options.k, engine=options.engine,
                        scheduler=options.scheduler, workers=options.workers, simulate=simulate, analyse=analyse)


def sensitivity_validation(estimate, params, *, rpm, blocks: str, options):
    """The budget of a measured sensitivity against the linear model ``params``
    (:func:`amb_validate.vv.sensitivity.sensitivity_budget`), kept on the estimate (``estimate.validation``)."""
    from amb_validate.vv.sensitivity import sensitivity_budget

    budget = sensitivity_budget(estimate, params, rpm=rpm, blocks=blocks, record_attrs=estimate.record_attrs,
                                members=options.members, seed=options.seed, k=options.k, engine=options.engine,
                                scheduler=options.scheduler, workers=options.workers)
    estimate.validation = budget
    doc = budget.to_dict()
    doc.pop("entries", None)
    estimate.settings["validation"] = doc  # its provenance: the inputs, settings and notes
    return budget


__all__ = ["ValidationOptions", "validation_options", "unbalance_elsewhere", "attach_provenance",
           "compare_validation", "runup_validation", "sensitivity_validation"]
