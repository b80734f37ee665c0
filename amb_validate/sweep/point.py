"""One point of a sweep, as a worker computes it: the with/without-blocks pair simulated and reduced to metrics, with the status of a failed run (:func:`evaluate_point`).
"""

from __future__ import annotations

import os
import time as _time
import warnings

import numpy as np

from amb_validate._atomic import interrupt_in
from amb_validate.errors import AmbValidateError, InputError, ParameterError, SolverError
from amb_validate.model.params import Params
from amb_validate.sweep.spec import RunSettings


#: point states: ``ok`` and the model's own failures are final; ``task_error`` (the task itself failed,
#: e.g. a worker that died too often) is recomputed on the next run
FINAL_STATUS = ("ok", "solver_error", "touchdown", "unstable", "block_penetration", "parameter_error", "error")


#: per run (dims ``blocks`` and, where given, ``plane, axis``): name -> (extra dims, dtype, units, long name)
RUN_METRICS = {
    "ptp_paper": (("plane", "axis"), "f8", "m", "S(p-p) over the paper window"),
    "ptp_steady": (("plane", "axis"), "f8", "m", "S(p-p) over the steady-state window"),
    "amplitude_1x": (("plane", "axis"), "f8", "m", "1X amplitude (0-pk) over the steady-state window"),
    "phase_1x": (("plane", "axis"), "f8", "rad", "1X phase lag behind the keyphasor, steady-state window"),
    "mean_position": (("plane", "axis"), "f8", "m", "mean position over the steady-state window"),
    "impacts": ((), "i8", "1", "number of block impacts"),
    "max_impact_force": ((), "f8", "N", "largest logged impact peak force"),
    "steps": ((), "i8", "1", "accepted solver steps"),
    "rejected_steps": ((), "i8", "1", "rejected solver steps"),
    "wall_time": ((), "f8", "s", "wall time of the simulation in the worker"),
    "status": ((), "str", "", "ok | solver_error | touchdown | unstable | block_penetration | parameter_error "
                              "| error | task_error"),
    "error": ((), "str", "", "error message of a failed run"),
    "warning": ((), "str", "", "warnings raised by the run"),
}


#: per point (dims ``plane, axis``): 1 - with / without, as in the paper
REDUCTIONS = {
    "reduction_ptp_paper": ("ptp_paper", "p-p reduction 1 - with/without, paper window"),
    "reduction_ptp_steady": ("ptp_steady", "p-p reduction 1 - with/without, steady-state window"),
    "reduction_1x": ("amplitude_1x", "1X amplitude reduction 1 - with/without, steady-state window"),
}


#: per point, no further dims
POINT_VARS = {"worker": "host:pid of the process that computed the point"}


def _empty_run() -> dict:
    out = {}
    for name, (extra, dtype, _u, _l) in RUN_METRICS.items():
        shape = (2, 2) if extra else ()
        out[name] = "" if dtype == "str" else np.full(shape, np.nan) if dtype == "f8" else np.int64(-1)
    return out


def _run_metrics(result, settings: RunSettings) -> tuple[dict, list[str]]:
    """Metrics of one simulated run, through the metrics package's checked record of a window
    (:func:`amb_validate.metrics._common.prepare`) and its order fit: the numbers of ``peak_to_peak``,
    ``mean_position`` and ``order_amplitudes`` without building their DataArrays (which cost more
    than a short simulation).  A metric that cannot be computed is NaN plus a note."""
    from amb_validate.metrics._common import prepare
    from amb_validate.metrics._orders import amplitude_phase, fit_orders

    ds = result.to_dataset()
    out, notes = {}, []
    paper = prepare(ds, settings.paper_window)
    out["ptp_paper"] = paper.as_probes(np.ptp(paper.cols, axis=1))
    steady = prepare(ds, settings.steady_window)
    out["ptp_steady"] = steady.as_probes(np.ptp(steady.cols, axis=1))
    out["mean_position"] = steady.as_probes(steady.cols.mean(axis=1))
    try:
        _mean, phasors, _b = fit_orders(steady, (1,))
        amplitude, phase = amplitude_phase(phasors[0])
        out["amplitude_1x"], out["phase_1x"] = steady.as_probes(amplitude), steady.as_probes(phase)
    except InputError as exc:  # e.g. a steady window shorter than one revolution
        notes.append(f"1X: {exc}")
    s = result.stats
    out["impacts"] = np.int64(s["impacts"])
    peaks = result.impact_peak_force
    out["max_impact_force"] = float(np.max(peaks)) if len(peaks) else (0.0 if result.blocks else np.nan)
    out["steps"] = np.int64(s["steps"])
    out["rejected_steps"] = np.int64(s["rejected_steps"])
    out["wall_time"] = float(s["wall_time"])
    return out, notes


#: SolverError subclasses (by class name, so that the sweep runs on simulators with or without them)
#: that get a status of their own
_SOLVER_STATUS = {"TouchdownError": "touchdown", "UnstableModelError": "unstable",
                  "BlockPenetrationError": "block_penetration"}


def _status_of(exc: BaseException) -> str:
    if isinstance(exc, SolverError):
        return _SOLVER_STATUS.get(type(exc).__name__, "solver_error")
    if isinstance(exc, ParameterError):
        return "parameter_error"
    return "error"


def evaluate_point(params: Params, changes: dict, settings: RunSettings) -> dict:
    """Simulate one point with and without blocks and reduce it to the metrics of :data:`RUN_METRICS`
    and :data:`REDUCTIONS` (what a worker sends back).

    Parameters
    ----------
    params : Params  the base parameters (sweep options applied)
    changes : dict  ``rpm`` [r/min] and nested ``Params.replace`` names -> values
    settings : RunSettings

    Returns
    -------
    dict name -> value: run metrics with a leading axis (with, without); reductions (plane, axis).
    A failed run (:class:`SolverError`, a bad parameter value, any other exception) is recorded in
    ``status`` / ``error`` with NaN metrics; it never raises.
    """
    from amb_validate.sim.simulate import simulate

    runs = [_empty_run(), _empty_run()]
    changes = dict(changes)
    rpm = changes.pop("rpm", None)
    try:
        p = params.replace(**changes) if changes else params
        bad = None
    except (AmbValidateError, TypeError, ValueError) as exc:
        p, bad = None, exc
    for k, blocks in enumerate((True, False)):
        run = runs[k]
        if bad is not None:
            run["status"], run["error"] = "parameter_error", f"{type(bad).__name__}: {bad}"
            continue
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                result = simulate(p, rpm=rpm, t_end=settings.t_end, sample_rate=settings.sample_rate,
                                  blocks=blocks, rtol=settings.rtol, atol=settings.atol, progress=False,
                                  **settings.simulate_options)
                metrics, notes = _run_metrics(result, settings)
                run.update(metrics)
                run["status"] = "ok"
            except Exception as exc:  # noqa: BLE001  one bad point must not end a sweep of thousands
                interrupt = interrupt_in(exc)
                if interrupt is not None:  # Ctrl-C inside a kernel call comes back as a SystemError: stop
                    raise interrupt from None
                run["status"], run["error"] = _status_of(exc), f"{type(exc).__name__}: {exc}"
                notes = []
        run["warning"] = "; ".join(dict.fromkeys([str(w.message) for w in caught] + notes))
    out = {name: np.stack([np.asarray(runs[0][name]), np.asarray(runs[1][name])])
           for name, (_e, dtype, _u, _l) in RUN_METRICS.items() if dtype != "str"}
    for name, (_e, dtype, _u, _l) in RUN_METRICS.items():
        if dtype == "str":
            out[name] = [runs[0][name], runs[1][name]]
    with np.errstate(divide="ignore", invalid="ignore"):
        for name, (metric, _l) in REDUCTIONS.items():
            out[name] = 1.0 - out[metric][0] / out[metric][1]
    return out


def _run_task(params: Params, settings: RunSettings, items: list) -> list:
    """A task: ``items`` = [(flat index, changes), ...] -> [(flat index, metrics), ...]; each record
    also names the process that computed it (``worker`` = host:pid, to trace a bad node)."""
    import socket

    where = f"{socket.gethostname()}:{os.getpid()}"
    return [(index, {**evaluate_point(params, changes, settings), "worker": where}) for index, changes in items]


def _warm_up(params: Params) -> float:
    """Load (or compile) the numba kernels and import the metrics in this process: one short point
    (11 ms simulated, two revolutions at 12 000 r/min) of the sweep's own parameters (sent, never read
    from a file: a worker on another node has no data folder).  Returns the seconds it took."""
    t0 = _time.perf_counter()
    settings = RunSettings(t_end=0.011, sample_rate=50_000.0, rtol=1e-6, atol=1e-10, paper_window=(0.0, 0.011),
                           steady_window=(0.001, 0.011))
    evaluate_point(params, {"rpm": 12000.0}, settings)
    return _time.perf_counter() - t0
