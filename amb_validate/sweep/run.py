""":func:`run_sweep`: a spec, its points on an engine, the store, the result; the output folder checked against the inputs first.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import time as _time
import warnings
from pathlib import Path

import numpy as np

from amb_validate.errors import DataQualityWarning, InputError, ParameterError
from amb_validate.model.params import Params
from amb_validate.sweep.engines import choose_points_per_task, _DaskEngine, _SerialEngine
from amb_validate.sweep.result import SweepResult
from amb_validate.sweep.spec import SCHEMA, _plain, ResolvedSweep, SweepSpec
from amb_validate.sweep.store import DATASET_LAYOUT, _check_not_in_input_folder, _protected_inputs, SweepStore, _Table


def run_sweep(spec: SweepSpec, params: Params | None = None, *, engine: str = "dask", workers: int | None = None,
              scheduler: str | None = None, client=None, store=None, overwrite: bool = False,
              points_per_task: int | None = None, flush_seconds: float = 10.0, progress: bool | None = None,
              callback=None, inputs=()) -> "SweepResult":
    """Run a sweep; resume it if ``store`` holds some of its points already.

    Parameters
    ----------
    spec : SweepSpec
    params : Params, optional  base parameters (default ``load_params(spec.params_file)``)
    engine : ``"dask"`` (default) or ``"serial"``
    workers : int, optional  LocalCluster worker processes (default one per core; one thread each)
    scheduler : str, optional  address of a running dask scheduler (``tcp://HOST:PORT``)
    client : distributed.Client, optional  an existing client (the cluster is left running)
    store : path, optional  netCDF store (incremental, resumable, see :class:`SweepStore`); None: in memory
    overwrite : discard a store of another (or the same) sweep instead of refusing / resuming
    points_per_task : int, optional  default :func:`choose_points_per_task`
    flush_seconds : float  finished points are written to the store at least this often [s]
    progress : bool, optional  tqdm bar on stderr (default: when stderr is a terminal)
    callback : callable(done, total), optional  called in the client after every finished task
    inputs : paths of input files (spec file, ...): the store must not be one, nor in their folders
        (the parameter file's folder is always protected)

    Returns
    -------
    SweepResult  (``stats``: points, computed, reused, failed, task_errors, engine, workers,
    points_per_task, wall_time [s], startup [s] (cluster start and warm-up), warm_up [s] (loading the
    kernels in the workers))

    A KeyboardInterrupt stops the sweep after writing what is finished to the store (rerun to resume).
    """
    if engine not in ("dask", "serial"):
        raise ParameterError(f"engine {engine!r} is not one of 'dask', 'serial'")
    t_start = _time.perf_counter()
    resolved = spec.resolve(params)
    fingerprint = resolved.fingerprint()
    table = _Table(resolved.n_points)
    attrs = _dataset_attrs(resolved, fingerprint)
    sweep_store = None
    if store is not None:
        protected = _protected_inputs(resolved.params, inputs)
        _check_not_in_input_folder(Path(store), protected)
        sweep_store = SweepStore(store, resolved, table, attrs, overwrite=overwrite, protected=protected)
    reused = int(table.done.sum())
    todo = np.flatnonzero(~table.done)
    embedded = engine == "dask" and client is None and not scheduler  # a LocalCluster of our own
    stats = {"points": resolved.n_points, "reused": reused, "computed": 0, "task_errors": 0, "engine": engine,
             "workers": 1, "points_per_task": None, "warm_up": 0.0, "startup": 0.0}
    bar = _progress_bar(progress, resolved.n_points, reused)
    last_flush = _time.perf_counter()
    try:
        if len(todo):
            t_engine = _time.perf_counter()
            eng = _started_engine(engine, resolved.params, workers=workers, scheduler=scheduler, client=client,
                                  n_tasks=len(todo) if embedded else None, embedded=embedded, stats=stats)
            with eng as eng:
                stats["startup"] = _time.perf_counter() - t_engine
                n_workers = eng.n_workers
                ppt = int(points_per_task) if points_per_task else choose_points_per_task(len(todo), n_workers)
                if ppt < 1:
                    raise ParameterError(f"points_per_task must be >= 1, got {points_per_task!r}")
                stats.update(workers=n_workers, points_per_task=ppt,
                             warm_up=float(getattr(eng, "warm_up_seconds", 0.0) or 0.0))
                tasks = [[(int(i), resolved.point(int(i))) for i in todo[a:a + ppt]] for a in range(0, len(todo), ppt)]
                last_flush = _time.perf_counter()  # the first flush comes flush_seconds after the start
                for task, result, error in eng.run(resolved.params, resolved.settings, tasks):
                    indices = [i for i, _c in task]
                    if error is None:
                        for index, record in result:
                            table.put(index, record)
                        stats["computed"] += len(result)
                    else:
                        table.put_task_error(indices, error)
                        stats["task_errors"] += len(indices)
                    if bar is not None:
                        bar.update(len(indices))
                    if sweep_store is not None:
                        sweep_store.add(indices)
                        if _time.perf_counter() - last_flush >= flush_seconds:
                            sweep_store.flush()
                            last_flush = _time.perf_counter()
                    if callback is not None:
                        callback(int(table.done.sum()), resolved.n_points)
    finally:
        if bar is not None:
            bar.close()
        if sweep_store is not None:
            sweep_store.consolidate()
    stats["wall_time"] = _time.perf_counter() - t_start
    status = table.data["status"]
    stats["failed"] = int(np.sum(table.done & np.any((status != "ok") & (status != ""), axis=1)))
    ds = table.grid_dataset(resolved, attrs)
    return SweepResult(ds, stats=stats, store=None if sweep_store is None else sweep_store.path)


#: starts of an embedded LocalCluster before the sweep falls back to this process
ENGINE_START_ATTEMPTS = 2


def _started_engine(engine, params, *, workers, scheduler, client, n_tasks, embedded, stats):
    """The engine, entered.  An embedded LocalCluster whose worker dies while it starts or warms up
    ("Nanny failed to start", CommClosedError) is started again, then replaced by the serial engine with a
    warning: the sweep runs (and stores its points) rather than ending with nothing.  A given scheduler or
    client that fails is an error (the user asked for that cluster)."""
    if engine == "serial":
        return _Entered(_SerialEngine().__enter__())
    last = None
    for _attempt in range(ENGINE_START_ATTEMPTS if embedded else 1):
        eng = _DaskEngine(params, workers=workers, scheduler=scheduler, client=client, n_tasks=n_tasks)
        try:
            return _Entered(eng.__enter__())
        except (InputError, KeyboardInterrupt):
            eng.__exit__(None, None, None)
            raise
        except Exception as exc:  # noqa: BLE001  distributed raises many kinds here (OSError, CommClosedError, ...)
            eng.__exit__(None, None, None)
            if not embedded:
                raise InputError(f"the dask cluster failed while starting ({type(exc).__name__}: {exc}); "
                                 "use --engine serial, or check the scheduler") from None
            last = exc
    warnings.warn(f"the local dask cluster failed {ENGINE_START_ATTEMPTS} times while starting "
                  f"({type(last).__name__}: {' '.join(str(last).split())[:200]}); running the sweep in this "
                  "process instead", DataQualityWarning, stacklevel=3)
    stats["engine"] = "serial (dask failed to start)"
    return _Entered(_SerialEngine().__enter__())


class _Entered(contextlib.AbstractContextManager):
    """An engine already entered: ``with`` gives it and closes it at the end."""

    def __init__(self, engine):
        self.engine = engine

    def __enter__(self):
        return self.engine

    def __exit__(self, *exc):
        return self.engine.__exit__(*exc)


def _progress_bar(progress, total, initial):
    from tqdm import tqdm

    disable = None if progress is None else not progress
    return tqdm(total=total, initial=initial, unit="pt", desc="sweep", disable=disable, smoothing=0.1)


def _dataset_attrs(resolved: ResolvedSweep, fingerprint: str) -> dict:
    from amb_validate import __version__

    attrs = {
        "schema": SCHEMA,
        "kind": "sweep",
        "spec": json.dumps(resolved.spec.to_dict(), sort_keys=True),
        "fingerprint": fingerprint,
        "params_file": resolved.params.source_file,
        "params_sha256": resolved.params.source_sha256,
        "base_options": json.dumps(dataclasses.asdict(resolved.params.options), sort_keys=True),
        "fixed": json.dumps({k: _plain(v) for k, v in resolved.fixed.items()}, sort_keys=True),
        "paper_window": list(resolved.settings.paper_window),
        "steady_window": list(resolved.settings.steady_window),
        "t_end": resolved.settings.t_end,
        "code_version": __version__,
        "dataset_layout": DATASET_LAYOUT,
    }
    if "rpm" in resolved.grid and len(resolved.grid["rpm"]) > 1:
        attrs["critical_speeds"] = json.dumps(_critical_speeds(resolved))
    return attrs


def _critical_speeds(resolved: ResolvedSweep) -> dict:
    """Closed-form rigid-body critical speeds of the base parameters (fixed changes applied) over the
    swept speed range; an error is recorded instead (e.g. a fixed change the model cannot take)."""
    from amb_validate.model.critical_speeds import critical_speeds

    rpm = np.asarray(resolved.grid["rpm"], dtype=float)
    fixed = {k: v for k, v in resolved.fixed.items() if k != "rpm"}
    try:
        p = resolved.params.replace(**fixed) if fixed else resolved.params
        return critical_speeds(p, float(rpm.min()), float(rpm.max()))
    except Exception as exc:  # noqa: BLE001  a marker on a plot must not stop the sweep
        return {"error": f"{type(exc).__name__}: {exc}"}
