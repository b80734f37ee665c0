""":func:`runup_files`: what ``amb-validate runup`` does with a file -- the record, the model it was made with, the matched simulation, the closed form, the report folder (:class:`RunupReport`).
"""

from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass, field

import numpy as np
import xarray as xr

from amb_validate.compare import _json_safe  # the one NaN -> null JSON helper
from amb_validate.errors import InputError
from amb_validate.metrics._orders import check_orders
from amb_validate.runup.analysis import _fmt, runup, RunupResult
from amb_validate.runup.critical import closed_form_crossings, _closed_form_lines


def simulate_runup(record, params, *, blocks: bool = True, run_in: float = 0.0, **kwargs) -> xr.Dataset:
    """The model through a record's measured speed, at its sample times: a simulated twin of a run-up.

    The speed profile is the record's per-revolution speed
    (:func:`amb_validate.sim.simulate.measured_speed_profile`); ``run_in`` [s] of simulated time at the
    first revolution's speed come first and are discarded (a rig runs before it records; the PID laws'
    integral settles with ~0.14 s).  ``run_in = 0`` is ``simulate_matched(record, params,
    follow_speed=True)``.  Other keywords go to :func:`amb_validate.sim.simulate.simulate`.

    Returns
    -------
    xarray.Dataset  the simulation in the common data model on the record's ``time``; attrs ``run_in_s``
        and ``speed_profile`` (in record time)
    """
    from amb_validate.sim.simulate import check_sample_count, measured_speed_profile, simulate

    profile = measured_speed_profile(record)
    t = np.asarray(record["time"].values, dtype=float)
    try:
        run_in = float(run_in)
    except (TypeError, ValueError):
        run_in = math.nan
    if not (math.isfinite(run_in) and run_in >= 0):
        raise InputError(f"run_in must be a time >= 0 [s], got {run_in!r}")
    fs = (t.size - 1) / (t[-1] - t[0])
    n_run = int(round(run_in * fs))
    check_sample_count(n_run + t.size, f"run-in {run_in:g} s + the record at {fs:g} Hz")
    t_out = np.concatenate([np.arange(n_run) / fs, n_run / fs + (t - t[0])])
    shifted = profile.shifted(n_run / fs - t[0])
    ds = simulate(params, speed_profile=shifted, t_out=t_out, blocks=blocks, **kwargs).to_dataset()
    ds = ds.isel(time=slice(n_run, None)).assign_coords(time=("time", t, {"units": "s"}))
    ds.attrs.update(run_in_s=n_run / fs, speed_profile=profile.to_json(),
                    source_file=f"<simulation following {record.attrs.get('source_file', 'the record')}>")
    return ds


#: schema of the run-up report document (:meth:`RunupReport.to_dict`, ``runup.json``, ``--json``)
REPORT_SCHEMA = "amb_validate.runup_report/1"


def write_outputs(directory, measured: "RunupResult", simulated: "RunupResult | None" = None, *,
                  document: dict | None = None, protected=(), markers=(), extra_figures=None) -> dict:
    """Write a run-up analysis into the folder ``directory`` as a whole
    (:func:`amb_validate.report.runup.save_runup`): ``runup.json`` (``document``, default the measured
    result's dict), ``runup.txt`` (the tables), ``runup.nc`` (and ``runup_sim.nc``), the PNGs ``bode.png``,
    ``polar.png``, ``centreline.png`` (simulation overlaid, dashed), ``waterfall.png`` (and
    ``waterfall_sim.png``) and the self-contained ``report.html`` holding all of it.

    The files are written into a temporary folder beside ``directory``, which then replaces it
    (:func:`amb_validate._atomic.atomic_folder`): an interrupted run leaves the previous folder complete,
    never a mix.  ``directory`` must not hold any of the ``protected`` input paths, and must be missing,
    empty or a previous run-up report (its marker: :mod:`amb_validate._report_folder`).  Returns
    ``{name: path}`` (the final paths).
    """
    from amb_validate.report.runup import save_runup

    doc = _json_safe(document if document is not None else measured.to_dict())
    return save_runup(directory, measured, simulated, document=doc, protected=protected,
                      figures={**_all_figures(measured, simulated, markers), **(extra_figures or {})})


def _all_figures(measured: "RunupResult", simulated: "RunupResult | None", markers=()) -> dict:
    """Every figure of a run-up report: the recording's with the simulation overlaid, and the simulation's
    own waterfall."""
    figs = measured.figures(overlay=simulated, markers=markers)
    if simulated is not None and simulated.waterfall is not None:
        figs["waterfall_sim"] = simulated.plot("waterfall")
    return figs


#: the unbalance angles a user types [deg]: one turn either way (1e300 deg is no angle: nothing of it is left
#: modulo a turn in floating point)
UNBALANCE_ANGLE_RANGE_DEG = (-360.0, 360.0)


def _check_settings(simulate, model_options, blocks, run_in, waterfall_lines, unbalance_angle_deg=None,
                    slow_roll_rpm=None) -> float:
    """Refuse, before any work, settings that do not go together or lie outside their range; returns the
    run-in [s]."""
    from amb_validate.sim.simulate import DEFAULT_RUN_IN

    if (model_options or blocks is not None) and not simulate:
        raise InputError("--model-option and --blocks/--no-blocks need --sim (they change the model that is run)")
    run_in = DEFAULT_RUN_IN if run_in is None else run_in
    try:
        run_in = float(run_in)
    except (TypeError, ValueError):
        run_in = math.nan
    if not (run_in >= 0 and math.isfinite(run_in)):
        raise InputError(f"--run-in {run_in:g}: must be a finite time >= 0 [s]")
    from amb_validate.limits import check_size

    if not int(waterfall_lines) >= 0:
        raise InputError(f"--waterfall-lines {waterfall_lines}: must be >= 0 (0: no waterfall)")
    check_size("waterfall_lines", waterfall_lines, f"--waterfall-lines {waterfall_lines}")
    if unbalance_angle_deg is not None:
        lo, hi = UNBALANCE_ANGLE_RANGE_DEG
        if not (math.isfinite(float(unbalance_angle_deg)) and lo <= float(unbalance_angle_deg) <= hi):
            raise InputError(f"--unbalance-angle {unbalance_angle_deg}: must be an angle in [{lo:g}, {hi:g}] deg "
                             "from the keyphasor mark")
    if slow_roll_rpm is not None:
        from amb_validate.model.params import check_rpm

        check_rpm(None, slow_roll_rpm, "--slow-roll")
    return run_in


def runup_files(
    measured,
    *,
    rig=None,
    simulate: bool = False,
    params=None,
    model_options=None,
    blocks: bool | None = None,
    allow_outside_ranges: bool = False,
    run_in: float | None = None,
    orders=(1, 2),
    window=None,
    slow_roll_rpm: float | None = None,
    unbalance_angle_deg: float | None = None,
    revolutions_per_point: int = 1,
    waterfall_lines: int = 60,
    csv=None,
    out=None,
    progress: bool | None = None,
    argv=None,
    validation=True,
) -> "RunupReport":
    """Run-up / coast-down analysis of a recording file, and of the model through its speed: what
    ``amb-validate runup`` does, so that Python gets the command's numbers.

    Parameters
    ----------
    measured : path or xarray.Dataset
        The recording (any file :func:`amb_validate.records.load_record` reads, or a record); it needs
        its keyphasor (``rotor_angle``).
    rig : Rig or path, optional
        For raw recordings; default: beside the file, in its properties, or its channel names.
    simulate : bool
        Also run the model through the record's speed profile (:func:`simulate_runup`) and analyse it.
    params : Params or path, optional
        Model parameters (default: the rig file's ``[model] params``, else the bundled ``paper.toml``); they
        also give the clearances of the centreline plot and the closed-form critical speeds.  Every setting
        comes through :func:`amb_validate.records.model_setup` (flags > rig ``[model]`` > recording > package).
    allow_outside_ranges : bool
        Run a parameter file with values outside their physical limits.
    model_options : dict, optional
        Overrides of the model options for ``simulate``.  Defaults: those the recording says it was made
        with (``amb-validate synth`` records them), then the parameter file's.
    blocks : bool, optional
        Simulate with assault blocks (None: what the recording says it had, else True).
    run_in : float, optional
        Simulated time [s] at the first speed before the record, discarded (default
        :data:`amb_validate.sim.simulate.DEFAULT_RUN_IN`, 1 s).
    orders, window, slow_roll_rpm, unbalance_angle_deg, revolutions_per_point, waterfall_lines
        As in :func:`runup`.  Without ``unbalance_angle_deg`` the simulation is read with the model's
        own unbalance angle (``RotorParams.unbalance_phase``).
    out : path, optional
        Write the report folder here (:meth:`RunupReport.save`); checked against every input before
        anything is computed.
    csv, progress, argv
        As in :func:`amb_validate.compare.compare_files` (header-less CSV settings, the tqdm bar of the
        steps on stderr, the command line recorded in the provenance).
    validation : bool, dict or :class:`amb_validate.vv.files.ValidationOptions`
        With ``simulate``: the ASME V&V 20 validation budget (:mod:`amb_validate.vv`; default on); False
        skips it (``--no-validation``).

    Returns
    -------
    RunupReport
    """
    from amb_validate._progress import step_bar
    from amb_validate.compare.files import _input_files, _note_keyphasor_timing, _path_of, touchdown_clearance
    from amb_validate.records import record_for
    from amb_validate.records import model_setup
    from amb_validate.report.provenance import collect

    run_in = _check_settings(simulate, model_options, blocks, run_in, waterfall_lines, unbalance_angle_deg,
                             slow_roll_rpm)
    check_orders(orders, "--orders")
    from amb_validate.vv.files import validation_options

    vopts = validation_options(validation if simulate else False)
    steps = 2 + bool(simulate) * 2 + (out is not None) + vopts.enabled
    notes: list = []
    with step_bar(steps, "runup", progress) as bar:
        bar.start("reading")
        record = record_for(measured, rig, role="measured", notes=notes, csv=csv)
        _note_keyphasor_timing(record, "measured", notes)
        bar.done()
        # one model for the simulation, the closed form and the clearances, with or without --sim: the
        # recording's own settings (how it was made) under the caller's
        setup = model_setup(record, params=params, model_options=model_options, blocks=blocks,
                            allow_outside_ranges=allow_outside_ranges, purpose="simulation" if simulate else "model")
        model, use_blocks, used_options = setup.params, setup.blocks, setup.options
        if simulate:
            notes += setup.notes
        else:
            notes += [n for n in setup.notes if "blocks" not in n.split(":", 2)[1]]  # the blocks only matter to --sim
        if not simulate and used_options:
            notes.append("closed form and clearances: the model with " + ", ".join(f"{k}={v}" for k, v in used_options.items())
                         + " from MEASURED's properties (how it was made)")
        if out is not None:
            from amb_validate._report_folder import check_report_folder
            from amb_validate.report.runup import REPORT_COMMAND

            check_report_folder(out, _input_files(record, model) + [vopts.unbalance_from] * bool(vopts.unbalance_from),
                                command=REPORT_COMMAND)  # before the work
        known_unbalance = ()
        if simulate and vopts.enabled and vopts.unbalance_from:
            from amb_validate.vv.files import unbalance_elsewhere

            model, known_unbalance = unbalance_elsewhere(vopts.unbalance_from, model, rig=rig, blocks=use_blocks,
                                                         notes=notes)
        c_min, c_min_source = touchdown_clearance(record, model)  # the rig file's, else the model's
        analysis = dict(orders=orders, window=window, slow_roll_rpm=slow_roll_rpm,
                        revolutions_per_point=revolutions_per_point, waterfall_lines=waterfall_lines,
                        unbalance_angle_deg=unbalance_angle_deg, clearance=model.amb.air_gap,
                        backup_clearance=c_min, backup_clearance_source=c_min_source)
        bar.start("analysing")
        result = runup(record, **analysis)
        bar.done()
        sim_result = None
        if simulate:
            bar.start("simulating")
            sim_ds = simulate_runup(record, model, blocks=use_blocks, run_in=run_in)
            bar.done()
            bar.start("analysing the simulation")
            if unbalance_angle_deg is None:  # one reference for both: the recording's (C1 of issue 14)
                analysis["in_phase_lags"] = result.in_phase_lags
            sim_result = runup(sim_ds, **analysis)
            bar.done()
        budget = None
        if simulate and vopts.enabled:
            from amb_validate.vv.files import runup_validation

            bar.start("validation budget")
            budget = runup_validation(RunupReport(measured=result, simulated=sim_result, closed_form={}, notes=[],
                                                  provenance={}), record, sim_ds, model, blocks=use_blocks,
                                      run_in=run_in, analysis=analysis, options=vopts, extra=known_unbalance,
                                      simulate=simulate_runup, analyse=runup)
            bar.done()
        if any(c["method"] == "phase only" for c in result.critical_speeds):  # a reading to explain
            notes.append(_phase_reference_note(result, unbalance_angle_deg, simulate, model))
        closed = closed_form_crossings(model, result.info["speed_min_rpm"], result.info["speed_max_rpm"])
        options = {"sim": bool(simulate), "run_in_s": run_in if simulate else None, "model_options": used_options,
                   "model_settings": setup.sources,
                   "orders": list(orders), "window": window, "slow_roll_rpm": slow_roll_rpm,
                   "unbalance_angle_deg": unbalance_angle_deg, "revolutions_per_point": revolutions_per_point,
                   "waterfall_lines": waterfall_lines}
        result.provenance = collect({"measured": _path_of(measured)}, params=model,
                                    rig=record.attrs.get("rig_file"), options=options, argv=argv)
        if budget is not None:
            from amb_validate.vv.files import attach_provenance

            attach_provenance(result.provenance, budget)
        report = RunupReport(measured=result, simulated=sim_result, closed_form=closed, notes=notes,
                             provenance=result.provenance, validation=budget)
        if out is not None:
            bar.start("writing")
            report.save(out)
            bar.done()
    return report


def _phase_reference_note(result, unbalance_angle_deg, simulate: bool, model) -> str:
    """What the phase readings of a report take as "in phase with the unbalance", in words."""
    both = " for the recording and the simulation alike" if simulate else ""
    if unbalance_angle_deg is not None:
        return (f"critical from the phase: 90 deg past the in-phase lag of the unbalance angle "
                f"{float(unbalance_angle_deg):g} deg from the keyphasor mark (-beta for x, 90 deg - beta for y){both}")
    speeds = [v["speed_rpm"] for v in result.info.get("in_phase_lags", {}).values() if v.get("speed_rpm")]
    at = (f"{min(speeds):.0f} r/min" if speeds and round(min(speeds)) == round(max(speeds))
          else f"{min(speeds):.0f}-{max(speeds):.0f} r/min" if speeds else "the lowest speed")
    return (f"critical from the phase: the unbalance angle is unknown, so each probe's lag at {at} (the "
            f"recording's lowest speed with a usable 1X) is assumed in phase with the unbalance{both}; the "
            "reading is late by whatever lag the response already has there. Give --unbalance-angle DEG "
            f"(unbalance_angle_deg; the model's is {math.degrees(model.rotor.unbalance_phase):g} deg) for the exact reading")


@dataclass
class RunupReport:
    """Result of :func:`runup_files`: the run-up analysis of a recording, of the model through its speed,
    and the model's closed-form critical speeds.

    Attributes
    ----------
    measured : RunupResult  the recording's analysis;  simulated : RunupResult or None  the model's
    closed_form : dict  :func:`closed_form_crossings` over the tracked speeds
    notes : list of str  where the settings came from (the rig, the recording's own model options)
    provenance : dict  files, versions, options, command line
    files : dict  ``{name: path}`` written by :meth:`save` (empty before)
    """

    measured: RunupResult
    simulated: RunupResult | None
    closed_form: dict
    notes: list
    provenance: dict
    files: dict = field(default_factory=dict)
    #: the ASME V&V 20 validation budget (:class:`amb_validate.vv.ValidationBudget`) of ``runup --sim``
    validation: object = None

    def to_dict(self) -> dict:
        """The report document (``--json``, ``runup.json``): ``schema``, ``measured``, ``simulated``,
        ``closed_form``, ``notes``, ``provenance``, ``validation`` (the budget's entries, or None)."""
        return {"schema": REPORT_SCHEMA, "measured": self.measured.to_dict(),
                "simulated": None if self.simulated is None else self.simulated.to_dict(),
                "closed_form": copy.deepcopy(self.closed_form), "notes": list(self.notes),
                "provenance": copy.deepcopy(self.provenance),
                "validation": None if self.validation is None else self.validation.to_list()}

    def to_json(self, indent=1) -> str:
        """Strict JSON of :meth:`to_dict` (NaN as null)."""
        return json.dumps(_json_safe(self.to_dict()), indent=indent, allow_nan=False)

    def markers(self) -> list:
        """(rpm, label) of the closed-form critical speeds for the Bode plot (backward modes left out: an
        unbalance does not excite them)."""
        return [(c["speed_rpm"], f"closed form {c['speed_rpm']:.0f} ({c['whirl']})")
                for c in self.closed_form["crossings"] if c["whirl"] != "backward"]

    def text(self) -> str:
        """The tables the command prints: measured, simulated, the closed form."""
        parts = ["measured: " + self.measured.table()]
        if self.simulated is not None:
            parts.append("\nsimulated (same speed profile): " + self.simulated.table())
        parts.append("\n" + "\n".join(_closed_form_lines(self.closed_form)))
        return "\n".join(parts)

    def plot(self, kind: str = "bode", **kwargs):
        """A figure of the measured analysis with the simulation overlaid (:meth:`RunupResult.plot`); the
        Bode plot marks the closed-form critical speeds."""
        if kind == "bode":
            kwargs.setdefault("markers", self.markers())
        if kind == "waterfall":
            return self.measured.plot(kind, **kwargs)
        return self.measured.plot(kind, overlay=self.simulated, **kwargs)

    def figures(self) -> dict:
        """Every figure of the report (:class:`amb_validate.plot.Figures`, shown one by one in Jupyter):
        Bode (closed-form critical speeds marked), polar and centreline with the simulation overlaid,
        the waterfalls of the recording and of the simulation."""
        return _all_figures(self.measured, self.simulated, self.markers())

    def save(self, directory) -> dict:
        """Write the report folder (:func:`write_outputs`) as a whole, never one holding an input; returns
        ``{name: path}`` (also kept in :attr:`files`)."""
        from amb_validate.report.provenance import input_paths

        self.files = write_outputs(directory, self.measured, self.simulated, document=self.to_dict(),
                                   protected=input_paths(self.provenance), markers=self.markers(),
                                   extra_figures={} if self.validation is None else {"validation": self.validation.plot()})
        return self.files

    def __repr__(self) -> str:
        crit = ", ".join(f"{c['speed_rpm']:.0f}" for c in self.closed_form["crossings"]) or "none"
        sim = "" if self.simulated is None else f"; simulated {repr(self.simulated)[1:-1].split(' ', 1)[1]}"
        return (f"<RunupReport measured {repr(self.measured)[1:-1].split(' ', 1)[1]}{sim}; closed form "
                f"({self.closed_form['law']}) {crit} r/min>")

    def _repr_html_(self) -> str:
        import html

        rows = "".join(
            f"<tr><td>{c['speed_rpm']:.0f}</td><td>{html.escape(c['whirl'])}</td><td>{c['damping_ratio']:.3f}</td>"
            f"<td>{_fmt(c['amplification_estimate'], '.2f')}</td></tr>" for c in self.closed_form["crossings"])
        notes = "".join(f"<li>{html.escape(n)}</li>" for n in self.notes)
        sim = "" if self.simulated is None else "<p>simulated (same speed profile)</p>" + self.simulated._repr_html_()
        return (f"<div><b>{html.escape(repr(self))}</b><p>measured</p>{self.measured._repr_html_()}{sim}"
                f"<p>closed form ({html.escape(self.closed_form['law'])})</p><table><tr><th>N<sub>c</sub> "
                f"[r/min]</th><th>whirl</th><th>ζ</th><th>AF ≈ 1/(2ζ)</th></tr>{rows}</table>"
                + (f"<ul>{notes}</ul>" if notes else "") + "</div>")
