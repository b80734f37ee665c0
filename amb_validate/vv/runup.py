"""The budget of ``runup --sim``: a run-up (or coast-down) against the model driven through its measured
speed profile.

S and D are read off the two tracked 1X curves at the same speeds (a plan fixed from the recording:
:func:`amb_validate.vv.quantities.runup_plan`); u_num is the change of S when the simulation through the
profile is repeated at a 10× tighter tolerance and with a 1.5× longer run-in at the first speed; u_input
the spread of S over the ensemble, each member a run-up of its own; u_D the recording's terms (noise,
keyphasor, probes, the scatter of its points, the tracking's speed resolution).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import xarray as xr

from amb_validate.vv.budget import DEFAULT_K
from amb_validate.vv.compare import record_template
from amb_validate.vv.core import (Stopwatch, assemble, budget_settings, ensemble, make_budget, numerical_terms,
                                  numerical_variants, RUN_IN_FACTOR, TOLERANCE_FACTOR)
from amb_validate.vv.ensemble import DEFAULT_MEMBERS, DEFAULT_SEED
from amb_validate.vv.measurement import runup_terms
from amb_validate.vv.quantities import QUANTITIES, RunupSide, evaluate, quantities_of, runup_plan


@dataclass
class RunupMember:
    """One member's work: the model through ``template``'s speed profile, tracked as the recording was,
    read with the recording's plan."""

    template: xr.Dataset
    blocks: bool
    run_in: float
    analysis: dict
    plan: object
    names: tuple
    rtol: float
    atol: float
    #: ``simulate(template, params, blocks=, run_in=, rtol=, atol=, progress=)`` -> Dataset and
    #: ``analyse(ds, orders=, waterfall_lines=, **analysis)`` -> RunupResult: the run-up's own functions
    #: (:func:`amb_validate.runup.simulate_runup`, :func:`amb_validate.runup.runup`), handed down by
    #: ``runup_files`` so that the budget (a lower layer) repeats exactly what the command computed
    simulate: object = None
    analyse: object = None

    def side(self, params, *, rtol=None, atol=None, run_in=None) -> RunupSide:
        ds = self.simulate(self.template, params, blocks=self.blocks,
                           run_in=self.run_in if run_in is None else run_in,
                           rtol=self.rtol if rtol is None else rtol, atol=self.atol if atol is None else atol,
                           progress=False)
        return RunupSide.from_result(self.analyse(ds, orders=(1,), waterfall_lines=0, **self.analysis), ds,
                                     self.analysis.get("window"))

    def evaluate(self, params, **kw) -> dict:
        return evaluate("runup", self.side(params, **kw), self.plan, self.names)


#: the analysis settings of :func:`amb_validate.runup.runup` a member repeats
ANALYSIS_KEYS = ("window", "slow_roll_rpm", "revolutions_per_point")


def runup_budget(report, record: xr.Dataset, simulated: xr.Dataset, model, *, blocks: bool, run_in: float = 1.0,
                 analysis=None,
                 inputs=None, members: int = DEFAULT_MEMBERS, seed: int = DEFAULT_SEED, k: float = DEFAULT_K,
                 engine: str = "serial", scheduler=None, workers=None, client=None, simulate=None, analyse=None):
    """The :class:`ValidationBudget` of a run-up report (:class:`amb_validate.runup.RunupReport` with its
    simulation) of ``record`` against ``model``; ``simulated`` the simulated record the report analysed
    (:func:`amb_validate.runup.simulate_runup`); other parameters as in
    :func:`amb_validate.vv.compare.compare_budget`; ``analysis``: the report's window, slow roll and
    revolutions per point; ``simulate`` and ``analyse``: the run-up's own simulation and analysis
    (:func:`amb_validate.runup.simulate_runup`, :func:`amb_validate.runup.runup`), which every member repeats."""
    from amb_validate.metrics.noise import noise_floor
    from amb_validate.metrics.phase import record_timing
    from amb_validate.sim.kernel_args import DEFAULT_ATOL, DEFAULT_RTOL
    from amb_validate.vv.uncertainty import own_model_unbalance, resolve_inputs

    clock = Stopwatch()
    notes = []
    if inputs is None:
        inputs = resolve_inputs(model, record, extra=own_model_unbalance(record, model))
    names = tuple(q.name for q in quantities_of("runup", set(inputs.known)))
    skipped = [q.name for q in QUANTITIES["runup"].values() if q.name not in names]
    if skipped:
        notes.append(f"not validated: {', '.join(skipped)} (they depend on the unbalance, which no [uncertainty] "
                     "entry states known)")
    analysis = {key: (analysis or {}).get(key) for key in ANALYSIS_KEYS if (analysis or {}).get(key) is not None}
    meas = RunupSide.from_result(report.measured, record, analysis.get("window"))
    plan = runup_plan(meas)
    if simulate is None or analyse is None:
        raise ValueError("runup_budget needs the run-up's simulate and analyse functions")
    settings = RunupMember(template=record_template(record), blocks=bool(blocks), run_in=float(run_in),
                           analysis=analysis, plan=plan, names=names, rtol=DEFAULT_RTOL, atol=DEFAULT_ATOL,
                           simulate=simulate, analyse=analyse)
    D = evaluate("runup", meas, plan, names)
    S = evaluate("runup", RunupSide.from_result(report.simulated, simulated, analysis.get("window")), plan, names)
    clock.lap("S and D")
    variants = numerical_variants(settings, model, rtol=DEFAULT_RTOL, atol=DEFAULT_ATOL, run_in=run_in, notes=notes,
                                  what="run-up")
    clock.lap("u_num")
    ens = ensemble(settings, model, inputs, members=members, seed=seed, engine=engine, scheduler=scheduler,
                   workers=workers, client=client)
    clock.lap("u_input")
    track = report.measured.track
    sub = record if analysis.get("window") is None else record.sel(time=slice(*analysis["window"]))
    white = noise_floor(sub)["white_rms"]
    fs = float((record.sizes["time"] - 1) / (record["time"].values[-1] - record["time"].values[0]))
    point_noise = tracked_point_noise(track, white, fs)
    omega = point_speeds(meas)
    n_run = float(sub.sizes["time"])
    mean_noise = {key: float(white.sel(plane=key.split(".")[0], axis=key.split(".")[1])) / np.sqrt(n_run)
                  for key in point_noise}
    d_terms = runup_terms(meas, plan, names, point_noise=point_noise, mean_noise=mean_noise, omega=omega,
                          timing=record_timing(record),
                          probe_input=inputs.probe_sensitivity(), seed=seed)
    clock.lap("u_D")
    at = {}
    for (name, channel) in set(S) | set(D):  # the speeds the windows stand for, as the table shows them
        if name.endswith("_critical"):
            c = plan.critical.get(channel, np.nan)
            at[(name, channel)] = f"{c:.0f} r/min" if np.isfinite(c) else ""
        elif name.endswith("_top"):
            at[(name, channel)] = f"{0.5 * (plan.top[0] + plan.top[1]):.0f} r/min"
    entries = assemble("runup", S, D, num_terms=numerical_terms(S, variants), ens=ens, d_terms=d_terms, k=k, at=at)
    if ens["failures"]:
        notes.append(f"{len(ens['failures'])} of {members} members failed (u_input from the others): "
                     f"{ens['failures'][0][1]}")
    ref = plan.reference
    notes.append(f"read at the recording's speeds: reference band {ref[0]:.0f}-{ref[1]:.0f} r/min, top band "
                 f"{plan.top[0]:.0f}-{plan.top[1]:.0f} r/min (their time windows, which the simulation passes at the "
                 "same speeds), ratios and lag changes relative to the reference band")
    notes += inputs.notes
    settings_doc = budget_settings(kind="runup", members=members, seed=seed, k=k, engine=engine, scheduler=scheduler,
                                   ens=ens, inputs=inputs,
                                   extra={"plan": plan.to_dict(), "u_num": {"tolerance_factor": TOLERANCE_FACTOR,
                                                                             "run_in_factor": RUN_IN_FACTOR,
                                                                             "run_in_s": run_in}})
    return make_budget(entries, inputs, settings_doc, notes, clock.done())


def tracked_point_noise(track, white, sample_rate: float) -> dict:
    """{probe: (n,) standard deviation per quadrature of each tracked point's 1X vector [m]}: σ √(2/n) for a
    point fitted over its n = duration × f_s samples with white noise of RMS σ (``white``, per probe), the
    least-squares variance 2σ²/n of each quadrature of a sine."""
    n_pt = np.maximum(track["duration"].values * sample_rate, 1.0)
    return {f"{p}.{a}": float(white.sel(plane=p, axis=a)) * np.sqrt(2.0 / n_pt)
            for p in track["plane"].values for a in track["axis"].values}


def point_speeds(side) -> np.ndarray:
    """The tracked points' speeds [rad/s] of a :class:`~amb_validate.vv.quantities.RunupSide` (whose are r/min)."""
    return side.speed * np.pi / 30.0


__all__ = ["runup_budget", "RunupMember", "tracked_point_noise", "point_speeds"]
