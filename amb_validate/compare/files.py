"""compare_files(): what ``amb-validate compare`` does with files -- records, matched simulations, the report folder -- so that Python gets the command's numbers.
"""

from __future__ import annotations

import json
import sys

import xarray as xr

from amb_validate.compare.alignment import DEFAULT_SETTLE
from amb_validate.compare.core import compare
from amb_validate.compare.result import Comparison
from amb_validate.errors import InputError
from amb_validate.records import model_setup, record_for


def compare_files(
    measured,
    *,
    simulate: bool = False,
    simulated=None,
    baseline=None,
    rig=None,
    params=None,
    model_options=None,
    blocks: bool | None = None,
    identified: bool = False,
    allow_outside_ranges: bool = False,
    run_in: float | None = None,
    rpm: float | None = None,
    window=None,
    settle: float = DEFAULT_SETTLE,
    tolerances=None,
    channels=None,
    csv=None,
    out=None,
    progress: bool | None = None,
    argv=None,
    validation=True,
) -> "Comparison":
    """Compare recording files with the reference model or with each other: what ``amb-validate
    compare`` does, so that Python gets the command's numbers.

    Parameters
    ----------
    measured : path or xarray.Dataset
        The recording (any file :func:`amb_validate.records.load_record` reads, or a record).
    simulate : bool
        Run the reference model matched to ``measured`` (:func:`amb_validate.sim.simulate.simulate_matched`)
        and, with ``baseline``, matched to the baseline without blocks.
    simulated : path or xarray.Dataset, optional
        Compare with this record instead (a saved simulation, a second recording); not with ``simulate``.
    baseline : path or xarray.Dataset, optional
        The same rig *without* assault blocks: reductions ``1 - with / without``.
    rig : Rig or path, optional
        For raw recordings; default: beside the file, in its properties, or its channel names
        (:func:`amb_validate.records.find_rig`).
    params : Params or path, optional
        Model parameters (default: the rig file's ``[model] params``, else the bundled ``paper.toml``); a
        :class:`Params` object is simulated as it is (e.g. identified parameters), with ``model_options`` on top.
    model_options : dict, optional
        Overrides of the model options.  Defaults: the rig file's ``[model.options]``, then those the
        recording says it was made with (``amb-validate synth`` records them), then the parameter file's.
    blocks : bool, optional
        Simulate ``measured`` with assault blocks (None: the rig file's ``[model] blocks``, else what the
        recording says it had, else True).  With ``baseline``, ``measured`` is the run with blocks.
        Every setting's source is in a note and in the provenance (:func:`amb_validate.records.model_setup`).
    allow_outside_ranges : bool
        Run a parameter file with values outside their physical limits (recorded in the provenance).
    identified : bool
        With ``simulate``: first identify ``measured``'s unbalance (:func:`amb_validate.ident.identify`,
        the Kalman filter of ``amb-validate identify``; the static and the couple unbalance with probes in both
        planes) and simulate with it (``Params.with_identified``); a note gives the estimate.
    run_in : float, optional
        Simulated time [s] before the record, discarded (default
        :data:`amb_validate.sim.simulate.DEFAULT_RUN_IN`, 1 s).
    rpm : float, optional
        Shaft speed [r/min] of recordings without a keyphasor.
    window, settle, tolerances, channels
        As in :func:`compare`.
    csv : dict, optional
        ``{"sample_rate": HZ, "channels": [...]}`` for header-less CSV files.
    out : path, optional
        Write the report folder here (:meth:`Comparison.save`); checked before anything is computed.
    progress : bool, optional
        tqdm bar of the steps on stderr (default: when stderr is a terminal).
    argv : list of str, optional
        The command line recorded in the provenance (default ``sys.argv``).
    validation : bool, dict or :class:`amb_validate.vv.files.ValidationOptions`
        With ``simulate``: the ASME V&V 20 validation budget of the comparison (:mod:`amb_validate.vv`;
        default on: 32 members, k = 2, this process); False skips it (``--no-validation``).

    Returns
    -------
    Comparison
        With ``provenance`` filled and ``options["notes"]``: which rig each record used and where the
        simulation settings came from (also printed in :meth:`Comparison.table`); ``validation`` the
        budget (:class:`amb_validate.vv.ValidationBudget`) or None.
    """
    from tqdm import tqdm

    from amb_validate.report.provenance import collect

    _check_arguments(simulate=simulate, simulated=simulated, tolerances=tolerances, model_options=model_options,
                     blocks=blocks, identified=identified, baseline=baseline, run_in=run_in)
    from amb_validate.vv.files import validation_options

    vopts = validation_options(validation if simulate else False)
    if vopts.unbalance_from and identified:
        raise InputError("--unbalance-from and --identified exclude each other (the unbalance from another "
                         "recording, or fitted to this one)")
    steps = 2 + (baseline is not None) + simulate * (1 + (baseline is not None) + bool(identified)) + (out is not None)
    steps += vopts.enabled
    with tqdm(total=steps, desc="compare", unit="step", file=sys.stderr, leave=False,
              disable=None if progress is None else not progress) as bar:
        def step(what):
            bar.set_postfix_str(what)
            bar.update(0)

        step("reading")
        notes = []
        meas = record_for(measured, rig, role="measured", notes=notes, rpm=rpm, csv=csv)
        _note_keyphasor_timing(meas, "measured", notes)
        bar.update(1)
        base = sim = base_sim = None
        if baseline is not None:
            step("reading baseline")
            base = record_for(baseline, rig, role="baseline_measured", notes=notes, rpm=rpm, csv=csv)
            bar.update(1)
        if simulated is not None:
            sim = record_for(simulated, rig, role="simulated", notes=notes, rpm=rpm, csv=csv)
        # one model for the simulation and the clearance C_min: flags, the rig file's [model], the recording
        setup = model_setup(meas, params=params, model_options=model_options, blocks=blocks, baseline=base,
                            allow_outside_ranges=allow_outside_ranges)
        model, used_options = None, None
        if simulate:
            model, blocks, used_options = setup.params, setup.blocks, setup.options
            notes += setup.notes
        if out is not None:
            from amb_validate._report_folder import check_report_folder
            from amb_validate.report.html import REPORT_COMMAND

            check_report_folder(out, _input_files(meas, base, sim, model)
                                + [vopts.unbalance_from] * bool(vopts.unbalance_from),
                                command=REPORT_COMMAND)  # before the simulation
        if simulate and identified:
            from amb_validate.ident import identified_params
            from amb_validate.ident.couple import estimate_for

            step("identifying the unbalance")
            # the static and couple unbalance where the probes allow it (a couple would otherwise go unexplained)
            model, ident = identified_params(meas, model, blocks=blocks, window=window, estimate=estimate_for(meas))
            notes.append(f"--identified: simulating with the unbalance the Kalman filter found: {ident!r}")
            bar.update(1)
        known_unbalance = ()
        if simulate and vopts.enabled and vopts.unbalance_from:
            from amb_validate.vv.files import unbalance_elsewhere

            step("identifying the unbalance on --unbalance-from")
            model, known_unbalance = unbalance_elsewhere(vopts.unbalance_from, model, rig=rig, blocks=blocks, notes=notes)
        if simulate:
            sim, base_sim, run_in = _simulate_sides(meas, base, model, blocks=blocks, window=window, rpm=rpm,
                                                    run_in=run_in, step=step, done=bar.update)
        step("comparing")
        c_min, c_min_source = touchdown_clearance(meas, setup.params)
        cmp = compare(meas, sim, baseline_measured=base, baseline_simulated=base_sim, window=window,
                      settle=settle, tolerances=tolerances or None, channels=list(channels or []) or None,
                      c_min=c_min, c_min_source=c_min_source)
        bar.update(1)
        if simulate and vopts.enabled:
            from amb_validate.vv.files import compare_validation

            step("validation budget")
            cmp.validation = compare_validation(cmp, meas, model, blocks=blocks, window=window, rpm=rpm, run_in=run_in,
                                                identified=bool(identified), options=vopts, extra=known_unbalance)
            bar.update(1)
        cmp.options["notes"] = notes
        options = {"sim": bool(simulate), "identified": bool(identified), "run_in_s": run_in if simulate else None,
                   "model_options": dict(model_options or {}),
                   "model_options_used": used_options,
                   "model_settings": setup.sources if simulate else None,
                   "blocks": blocks if simulate else None, "window": window, "settle": settle, "rpm": rpm,
                   "tolerances": dict(tolerances or {}), "channels": list(channels or []),
                   "alignment": {k: v for k, v in cmp.options.items() if k != "notes"}, "notes": notes}
        rig_file = next((r.attrs.get("rig_file") for r in (meas, base, sim) if r is not None and r.attrs.get("rig_file")),
                        None)
        # the Params object, not only its file: the provenance then records values outside their ranges
        cmp.provenance = collect({"measured": _path_of(measured), "baseline_measured": _path_of(baseline),
                                  "simulated": _path_of(simulated)},
                                 params=model, rig=rig_file, options=options, argv=argv)
        if cmp.validation is not None:
            from amb_validate.vv.files import attach_provenance

            attach_provenance(cmp.provenance, cmp.validation)
        if out is not None:
            step("writing report")
            cmp.save(out, provenance=cmp.provenance)
            bar.update(1)
    return cmp


def _check_arguments(*, simulate, simulated, tolerances, model_options, blocks, identified, baseline, run_in) -> None:
    """The combinations of :func:`compare_files`' arguments that mean nothing, refused before any work."""
    if simulate and simulated is not None:
        raise InputError("--sim and --simulated exclude each other (run the model, or compare with a file)")
    if tolerances and not (simulate or simulated is not None):
        raise InputError("--tolerance needs something to compare with: add --sim or --simulated FILE")
    if not simulate:
        for given, what in ((model_options, "--model-option needs --sim (it changes the model that is run)"),
                            (blocks is not None, "--blocks/--no-blocks need --sim (they say what to simulate)"),
                            (identified, "--identified needs --sim (it changes the model that is run)")):
            if given:
                raise InputError(what)
    if blocks is False and baseline is not None:
        raise InputError("--no-blocks needs --sim and no --baseline (with --baseline, MEASURED is the run with blocks)")
    if simulate and run_in is not None:
        from amb_validate.sim.simulate import MAX_RUN_IN

        if not 0 <= float(run_in) <= MAX_RUN_IN:
            raise InputError(f"--run-in {run_in:g}: must be a time from 0 to {MAX_RUN_IN:g} s (the PID transient "
                             "it lets settle decays with ~0.14 s)")


def _simulate_sides(meas, base, model, *, blocks, window, rpm, run_in, step, done):
    """(simulation matched to ``meas``, to ``base`` without blocks or None, the run-in used [s])."""
    from amb_validate.sim.simulate import DEFAULT_RUN_IN, simulate_matched

    run_in = DEFAULT_RUN_IN if run_in is None else float(run_in)
    step("simulating with blocks" if blocks else "simulating without blocks")
    sim = simulate_matched(meas, model, blocks=blocks, window=window, rpm=rpm, run_in=run_in).to_dataset()
    done(1)
    base_sim = None
    if base is not None:
        step("simulating without blocks")
        base_sim = simulate_matched(base, model, blocks=False, window=window, rpm=rpm, run_in=run_in).to_dataset()
        done(1)
    return sim, base_sim, run_in


def touchdown_clearance(record, params=None, allow_outside_ranges: bool = False) -> tuple[float, str]:
    """C_min of ISO 14839-2 for a record [m] and where it came from: the rig file's
    ``touchdown_clearance`` (top level or ``[model]``), else the model parameters' ``rotor.backup_clearance``
    (``params``: Params, a parameter file or None for the bundled one)."""
    from amb_validate.model.params import Params, load_params

    try:
        rig = json.loads(record.attrs.get("calibration") or "{}")
    except ValueError:
        rig = {}
    if rig.get("touchdown_clearance_m"):
        return float(rig["touchdown_clearance_m"]), f"rig file {rig.get('rig_file') or rig.get('rig_source')}: touchdown_clearance"
    p = params if isinstance(params, Params) else load_params(params, allow_outside_ranges=allow_outside_ranges)
    return float(p.rotor.backup_clearance), f"model parameters {p.source_file}: rotor.backup_clearance (no touchdown_clearance in the rig)"


def _path_of(item):
    return None if item is None or isinstance(item, xr.Dataset) else str(item)


def _note_keyphasor_timing(record, role, notes) -> None:
    """The keyphasor's part of the record's 1X phase (metrics/phase.py), as a note."""
    from amb_validate.metrics.phase import timing_note

    text = timing_note(record, role)
    if text:
        notes.append(text)


def _input_files(*records) -> list:
    """Every file a comparison reads: the records' sources and rig files, and the parameter file."""
    files = []
    for r in records:
        if r is None:
            continue
        if isinstance(r, xr.Dataset):
            files += [r.attrs.get("source_file"), r.attrs.get("rig_file")]
        else:  # Params
            files.append(r.source_file)
    return [f for f in files if f and not str(f).startswith("<")]
