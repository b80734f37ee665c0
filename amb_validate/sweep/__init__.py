"""Sweeps of the reference model over a grid and/or seeded random draws, on dask.distributed or serially.

A sweep runs many *points*; each point is one parameter set simulated twice, with and without the
assault blocks, and reduced to metrics **in the worker** (only those metrics and a few (plane, axis)
arrays travel back).  Points are defined by a :class:`SweepSpec`:

* ``grid``: values per sweep variable, crossed (the dimensions of the result, in the spec's order with
  ``rpm`` first);
* ``random``: a named distribution per variable (:func:`uniform`, :func:`normal`, :func:`lognormal`),
  ``n_draws`` draws from ``numpy.random.default_rng(seed)``, plain random or a Latin hypercube
  (``sampling="lhs"``); the same draws are crossed with every grid point (common random numbers: a
  speed map's Monte-Carlo band compares like with like across speeds);
* ``fixed``: changes applied to every point;  ``options``: model options of every point.

A sweep variable is ``rpm`` (the shaft speed [r/min]) or any scalar field of the parameters by the
nested name that :meth:`amb_validate.model.params.Params.replace` accepts — ``rotor__block_half_span``
[m], ``blocks__pitch_radius`` [m], ``blocks__contact_damping`` [s/m], ``amb__kp`` [-], and model options
as ``options__holes_rotate`` or ``options__amb_force_law``.  Values are SI, as in :class:`Params`.

The draws are made in the client before anything runs, so they do not depend on the engine, the number
of workers or the task size; with the same inputs, every engine gives bit-identical numbers (each point
is the same :func:`amb_validate.sim.simulate` call, which is deterministic).

Engines: ``"dask"`` (default) — an embedded :class:`distributed.LocalCluster` with one single-threaded
worker process per core (``NUMBA_NUM_THREADS=1`` in the workers), or an existing cluster
(``scheduler="tcp://HOST:PORT"`` or ``client=``); ``"serial"`` — this process, no dask.

Results go to an incremental, resumable store (netCDF; see :class:`SweepStore`): finished points are
flushed every ``flush_seconds`` as small part files written atomically, and consolidated into one
netCDF file at the end (or on interruption).  A rerun of the same sweep with the same store computes
only the points not yet stored.  A worker that dies costs only its task in flight, which dask retries
on another worker; results already received are kept by the client.

Public API: :class:`SweepSpec`, :func:`uniform`, :func:`normal`, :func:`lognormal`, :func:`run_sweep`,
:func:`evaluate_point`, :class:`SweepResult`, :func:`open_sweep`, :class:`SweepStore`,
:func:`choose_points_per_task`, :func:`run_tasks` (any task function on the same engines).  Dataset layout: :data:`DATASET_LAYOUT` and docs/sweeps.md.

Modules
-------
``spec`` (:class:`SweepSpec`, distributions, points), ``point`` (one point in a worker), ``store``
(:class:`SweepStore`, the output checks), ``engines`` (serial, dask), ``result`` (:class:`SweepResult`,
:func:`open_sweep`), ``run`` (:func:`run_sweep`).
"""

from __future__ import annotations

from amb_validate.sweep.engines import choose_points_per_task, run_tasks
from amb_validate.sweep.point import FINAL_STATUS, REDUCTIONS, RUN_METRICS, _warm_up, evaluate_point
from amb_validate.sweep.result import SweepResult, open_sweep
from amb_validate.sweep.run import run_sweep
from amb_validate.sweep.spec import (
    SCHEMA,
    Distribution,
    ResolvedSweep,
    RunSettings,
    SweepSpec,
    lognormal,
    normal,
    parse_distribution,
    parse_values,
    uniform,
)
from amb_validate.sweep.store import DATASET_LAYOUT, SweepStore, check_output_folder

__all__ = [
    "SweepSpec",
    "Distribution",
    "uniform",
    "normal",
    "lognormal",
    "parse_distribution",
    "parse_values",
    "RunSettings",
    "ResolvedSweep",
    "evaluate_point",
    "run_sweep",
    "choose_points_per_task",
    "run_tasks",
    "check_output_folder",
    "SweepStore",
    "SweepResult",
    "open_sweep",
    "RUN_METRICS",
    "REDUCTIONS",
    "FINAL_STATUS",
    "DATASET_LAYOUT",
    "SCHEMA",
    "_warm_up",
]
