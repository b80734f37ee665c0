"""The budget of ``compare --sim``: a steady recording against its matched simulation.

S and D are the quantities of the two aligned records of the comparison; u_num the change of S when the
matched simulation is repeated at a 10× tighter tolerance and with a 1.5× longer run-in (the run-in is
the iteration towards the periodic state: what of the start remains is numerical, not physical); u_input
the spread of S over the ensemble of matched simulations; u_D the measured record's terms
(:mod:`amb_validate.vv.measurement`).  The model is sampled at the record's own sample times, so its
output rate is not a free numerical choice here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import xarray as xr

from amb_validate.vv.budget import DEFAULT_K
from amb_validate.vv.core import (Stopwatch, assemble, budget_settings, ensemble, make_budget, numerical_terms,
                                  numerical_variants, RUN_IN_FACTOR, TOLERANCE_FACTOR)
from amb_validate.vv.ensemble import DEFAULT_MEMBERS, DEFAULT_SEED
from amb_validate.vv.measurement import compare_terms
from amb_validate.vv.quantities import QUANTITIES, CompareSide, evaluate, quantities_of



def record_template(record: xr.Dataset) -> xr.Dataset:
    """What a worker needs of a record to simulate it matched: its time, shaft angle and speed attrs."""
    keep = {"rotor_angle": record["rotor_angle"]} if "rotor_angle" in record.variables else {}
    ds = xr.Dataset(keep, coords={"time": record["time"].values})
    ds.attrs.update({k: record.attrs[k] for k in ("speed_rpm", "source_file") if k in record.attrs})
    return ds


@dataclass
class CompareMember:
    """One member's work (serial or on a dask worker): the matched simulation of ``template`` and the
    compare quantities of its aligned window (the nominal simulation's: same sample times, same shaft
    angle, so the same revolutions)."""

    template: xr.Dataset
    blocks: bool
    window: tuple | None
    rpm: float | None
    run_in: float
    span: tuple  # (first, last) time of the aligned exact window [s]
    pads: tuple  # samples the padded window adds before and after
    names: tuple
    rtol: float
    atol: float

    def simulate(self, params, *, rtol=None, atol=None, run_in=None) -> xr.Dataset:
        from amb_validate.sim.simulate import simulate_matched

        return simulate_matched(self.template, params, blocks=self.blocks, window=self.window, rpm=self.rpm,
                                run_in=self.run_in if run_in is None else run_in,
                                rtol=self.rtol if rtol is None else rtol, atol=self.atol if atol is None else atol,
                                progress=False).to_dataset()

    def side(self, sim: xr.Dataset) -> CompareSide:
        t = sim["time"].values
        i0 = int(np.searchsorted(t, self.span[0] - 1e-9))
        i1 = int(np.searchsorted(t, self.span[1] + 1e-9))
        exact = sim.isel(time=slice(i0, i1))
        padded = sim.isel(time=slice(max(0, i0 - self.pads[0]), i1 + self.pads[1]))
        return CompareSide(exact, padded)

    def evaluate(self, params, **kw) -> dict:
        return evaluate("compare", self.side(self.simulate(params, **kw)), None, self.names)

    #: set by :func:`compare_budget` when the matched run has a constant speed: ``{"rpm", "offset", "times"}``,
    #: the members then run together on the batch kernels (:func:`amb_validate.sim.simulate.simulate_batch`)
    batch: dict | None = None

    def evaluate_many(self, base, params_list) -> list:
        """The members ``params_list`` in one :func:`simulate_batch` call (one thread per member, the
        tolerance scales of ``base`` for all: a member's result does not depend on the others in its call),
        each read like :meth:`evaluate`; ``[{"values": ...} or {"error": ...}]``."""
        from amb_validate.model.contact import initial_state
        from amb_validate.sim.kernel_args import pack_params
        from amb_validate.sim.simulate import simulate_batch

        rpm, offset, times = self.batch["rpm"], self.batch["offset"], np.asarray(self.batch["times"])
        omega = rpm * np.pi / 30.0
        packed = np.stack([pack_params(p, omega=omega, blocks=self.blocks) for p in params_list])
        y0 = np.stack([initial_state(p, omega=omega, blocks=self.blocks) for p in params_list])
        t_out = np.concatenate([[0.0], times + offset])  # the run starts at 0 (the run-in), from y0
        res = simulate_batch(packed, base=base, rpm=rpm, t_out=t_out, y0=y0, blocks=self.blocks, rtol=self.rtol,
                             atol=self.atol, errors="keep")
        out = []
        for i, failure in enumerate(res.failures):
            if failure is not None:
                out.append({"error": f"SolverError: {failure}"})
                continue
            ds = xr.Dataset({"displacement": (("time", "plane", "axis"), res.displacement[i, 1:], {"units": "m"}),
                             "rotor_angle": ("time", omega * (times + offset), {"units": "rad"})},
                            coords={"time": times, "plane": ["left", "right"], "axis": ["x", "y"]},
                            attrs={"kind": "simulated", "speed_rpm": rpm})
            out.append({"values": evaluate("compare", self.side(ds), None, self.names)})
        return out


def compare_budget(cmp, measured: xr.Dataset, model, *, blocks: bool, window=None, rpm=None, run_in: float = 1.0,
                   inputs=None, calibrated: bool = False, members: int = DEFAULT_MEMBERS, seed: int = DEFAULT_SEED,
                   k: float = DEFAULT_K, engine: str = "serial", scheduler=None, workers=None, client=None,
                   rtol: float | None = None, atol: float | None = None):
    """The :class:`ValidationBudget` of a comparison ``cmp`` of ``measured`` with its matched simulation of
    ``model`` (what :func:`amb_validate.compare.compare_files` ran).

    Parameters
    ----------
    inputs : InputSet, optional  the uncertain inputs (default :func:`amb_validate.vv.uncertainty.resolve_inputs`
        of ``model`` and ``measured``, with the recording's own unbalance when it says it was made with it)
    calibrated : the unbalance was identified on this very record (``--identified``): its quantities are
        "calibrated, not validated"
    members, seed : the Latin hypercube's size and seed;  k : the coverage factor
    engine, scheduler, workers, client : where the members run (:func:`amb_validate.sweep.run_tasks`)
    """
    from amb_validate.metrics.noise import noise_floor
    from amb_validate.sim.kernel_args import DEFAULT_ATOL, DEFAULT_RTOL
    from amb_validate.vv.uncertainty import own_model_unbalance, resolve_inputs

    clock = Stopwatch()
    notes = []
    if inputs is None:
        inputs = resolve_inputs(model, measured, extra=own_model_unbalance(measured, model))
    known = set(inputs.known)
    names = tuple(q.name for q in quantities_of("compare", known))
    skipped = [q.name for q in QUANTITIES["compare"].values() if q.name not in names]
    if skipped:
        notes.append(f"not validated: {', '.join(skipped)} (they depend on the unbalance, which no [uncertainty] "
                     "entry states known: name table2.unbalance_eccentricity / assumed.unbalance_phase, or identify "
                     "it on another recording)")
    meas_side = CompareSide(cmp.aligned["measured"], cmp.padded["measured"])
    sim_exact, sim_padded = cmp.aligned["simulated"], cmp.padded["simulated"]
    t = sim_padded["time"].values
    span = (float(sim_exact["time"].values[0]), float(sim_exact["time"].values[-1]))
    i0 = int(np.searchsorted(t, span[0] - 1e-9))
    pads = (i0, sim_padded.sizes["time"] - i0 - sim_exact.sizes["time"])
    rtol = DEFAULT_RTOL if rtol is None else rtol
    atol = DEFAULT_ATOL if atol is None else atol
    settings = CompareMember(template=record_template(measured), blocks=bool(blocks), window=window, rpm=rpm,
                             run_in=float(run_in), span=span, pads=pads, names=names, rtol=rtol, atol=atol)
    settings.batch = _batch_settings(measured, window, rpm, run_in)
    D = evaluate("compare", meas_side, None, names)
    S = evaluate("compare", CompareSide(sim_exact, sim_padded), None, names)
    clock.lap("S and D")
    variants = numerical_variants(settings, model, rtol=rtol, atol=atol, run_in=run_in, notes=notes, what="run")
    clock.lap("u_num")
    ens = ensemble(settings, model, inputs, members=members, seed=seed, engine=engine, scheduler=scheduler,
                   workers=workers, client=client)
    clock.lap("u_input")
    floors = noise_floor(meas_side.exact)
    d_terms = compare_terms(meas_side, names, step=floors["converter_step_m"],
                            timing_parts=_timing_parts(measured, meas_side), probe_input=inputs.probe_sensitivity(),
                            seed=seed, window_names=[q.name for q in QUANTITIES["compare"].values() if q.window_spread])
    clock.lap("u_D")
    calibrated_names = {q.name for q in QUANTITIES["compare"].values() if q.needs} if calibrated else set()
    if calibrated:
        notes.append("the unbalance was identified on this record (--identified): the quantities that depend on it "
                     "are calibrated, not validated")
    entries = assemble("compare", S, D, num_terms=numerical_terms(S, variants), ens=ens, d_terms=d_terms, k=k,
                       calibrated=calibrated_names)
    if ens["failures"]:
        notes.append(f"{len(ens['failures'])} of {members} members failed (u_input from the others): "
                     f"{ens['failures'][0][1]}")
    notes += inputs.notes
    settings_doc = budget_settings(kind="compare", members=members, seed=seed, k=k, engine=engine, scheduler=scheduler,
                                   ens=ens, inputs=inputs,
                                   extra={"u_num": {"tolerance_factor": TOLERANCE_FACTOR, "run_in_factor": RUN_IN_FACTOR,
                                                    "rtol": rtol, "atol": atol, "run_in_s": run_in},
                                          "u_D": {"draws": _draws(), "noise_floor_m": _floors(floors)}})
    return make_budget(entries, inputs, settings_doc, notes, clock.done())


def _batch_settings(record, window, rpm, run_in) -> dict | None:
    """What :meth:`CompareMember.evaluate_many` needs when :func:`simulate_matched` would run ``record`` at a
    constant speed (its rule: the keyphasor's speed varies by at most SPEED_FOLLOW_TOLERANCE), else None."""
    from amb_validate.sim.matched import SPEED_FOLLOW_TOLERANCE
    from amb_validate.sim.simulate import measured_speed_profile, measured_speed_rpm

    if rpm is None and "rotor_angle" in record.variables:
        try:
            profile = measured_speed_profile(record)
        except Exception:  # noqa: BLE001  no whole revolution: the single runs say why
            return None
        w = profile.omega
        if not (profile.is_constant or (w.max() - w.min()) <= SPEED_FOLLOW_TOLERANCE * w.mean()):
            return None
    speed = float(rpm) if rpm is not None else measured_speed_rpm(record)
    t = np.asarray(record["time"].values, dtype=float)
    if window is not None and t.size:
        t_stop = float(window[1]) + 2 * 60.0 / speed
        if t_stop < t[-1]:
            t = t[: int(np.searchsorted(t, t_stop)) + 1]
    return {"rpm": speed, "offset": float(run_in) - float(t[0]), "times": t}


def _draws() -> int:
    from amb_validate.vv.measurement import COMPARE_DRAWS

    return COMPARE_DRAWS


def _floors(floors) -> dict:
    w = floors["white_rms"]
    return {"white_rms": {f"{p}.{a}": float(w.sel(plane=p, axis=a)) for p in w["plane"].values for a in w["axis"].values},
            "converter_step": floors["converter_step_m"]}


def _timing_parts(record, side: CompareSide):
    """(random std, systematic bound) [rad] of a phase fitted over the window from the record's keyphasor."""
    from amb_validate.metrics.phase import record_timing, window_timing

    if "rotor_angle" not in side.exact.variables:
        return None
    timing = record_timing(record)
    if timing is None or not timing.n_events >= 2:
        return None
    t = side.exact["time"].values
    events = record["keyphasor_event_time"].values
    timing = window_timing(timing, float(t[0]), float(t[-1]), events)
    a = side.exact["rotor_angle"].values
    omega = float((a[-1] - a[0]) / (t[-1] - t[0]))
    rand, bound = timing.angle_parts(omega)
    return float(rand), float(bound)


__all__ = ["compare_budget", "CompareMember", "record_template", "TOLERANCE_FACTOR", "RUN_IN_FACTOR"]
