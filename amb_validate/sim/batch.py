"""Many runs in one call: :func:`simulate_batch` (parameter sets or packed vectors on one time grid, each
run through the single-run kernel on its own thread, :func:`_run_batch`) → :class:`BatchResult`, and
:func:`advance_states` (many states from t0 to t1, the Kalman filter's predict).
"""

from __future__ import annotations

import json
import time as _time
from dataclasses import dataclass

import numpy as np

from amb_validate.errors import ParameterError, SolverError
from amb_validate.model.contact import initial_state, state_layout
from amb_validate.model.params import Params
from amb_validate.model.rotor import planes_from_centre
from amb_validate.sim import kernels as K
from amb_validate.sim.block_model import _block_model_or_warn
from amb_validate.sim.checks import (
    DEFAULT_SAMPLE_RATE,
    _resolve,
    check_stability_packed,
    check_start_inside_clearance,
    check_time_domain_controller,
    raise_for_status,
    sample_times,
)
from amb_validate.sim.kernel_args import (
    AXES,
    CHUNK_SECONDS,
    DEFAULT_ATOL,
    DEFAULT_MAX_STEPS,
    DEFAULT_RTOL,
    PLANES,
    SolverSettings,
    _kernel_array,
    _stats_dict,
    check_max_steps,
    option_codes,
    pack_params,
    solver_settings,
    tolerance_vectors,
)


@dataclass
class BatchResult:
    """Many runs on one time grid: ``displacement`` (n_batch, n_t, 2, 2) [m], ``states`` if kept, stats."""

    time: np.ndarray
    displacement: np.ndarray
    stats: list
    wall_time: float
    states: np.ndarray | None = None
    impacts: list | None = None
    #: kernel status per run (0 = OK); with ``errors="keep"`` failed runs keep NaN displacements after
    #: their failure and ``failures`` holds their messages (None for good runs)
    status: np.ndarray | None = None
    failures: list | None = None
    #: the block model integrated and why it is not the option (as :class:`SimulationResult`)
    block_model: str = ""
    block_model_note: str = ""

    def to_dataset(self):
        """Dataset with dimensions (run, time, plane, axis)."""
        import xarray as xr

        ds = xr.Dataset({"displacement": (("run", "time", "plane", "axis"), self.displacement, {"units": "m"})},
                        coords={"run": np.arange(self.displacement.shape[0]), "time": self.time,
                                "plane": PLANES, "axis": AXES})
        ds.attrs.update({"kind": "simulated", "solver_wall_time": float(self.wall_time),
                         "solver_stats": json.dumps(self.stats), "block_model": self.block_model,
                         "block_model_note": self.block_model_note})
        return ds


def _run_batch(settings: SolverSettings, y0, packed, opts, t_start: float, t_out, rv, av, max_steps: int,
               store_idx, max_impacts: int):
    """Every run of a batch through the single-run kernel, on ``numba.get_num_threads()`` threads that each
    take the next run as soon as they finish one.

    Why not the ``prange`` batch kernels: their schedule is static (run i on thread i·T/n), and the runs of
    a batch differ in cost by 10x and more (rattling blocks: steps ~ impacts), so one thread got most of
    the work (1.2-1.3x on 2 CPUs).  The single-run kernels release the GIL, so Python threads run them in
    parallel; they are also the very specialisation :func:`simulate` compiles (no second compile of the
    whole integrator inside a parallel kernel).  Each run is the call ``integrate_batch`` makes (chunk
    ``CHUNK_SECONDS``), so results are bit-identical to it and to :func:`simulate`.

    Returns (status[n], y_store[n, n_t, n_store], stats[n, N_STATS], imp_time[n, max_impacts], imp_block,
    imp_peak), as the batch kernels.
    """
    from concurrent.futures import ThreadPoolExecutor

    import numba

    nbatch, n = y0.shape
    nb = int(opts[K.O_NBLOCKS])
    t_end = float(t_out[-1])
    status = np.zeros(nbatch, dtype=np.int64)
    ys = np.zeros((nbatch, len(t_out), len(store_idx)))
    stats = np.zeros((nbatch, K.N_STATS))
    it = np.zeros((nbatch, max_impacts))
    ib = np.zeros((nbatch, max_impacts), dtype=np.int64)
    ip = np.zeros((nbatch, max_impacts))
    n_rk4 = int(K.rk4_step_count(t_start, t_end, settings.step)) if settings.method == "rk4" else 0
    core = K.integrate_rkf45 if settings.method == "rkf45" else K.integrate_core

    def run(b):
        open_imp = -np.ones(nb, dtype=np.int64)
        y_end = np.zeros(n)
        st = np.zeros(K.N_STATS)  # private: rows of ``stats`` share cache lines between threads
        if settings.method == "rk4":
            status[b] = K.integrate_rk4(y0[b], packed[b], opts, t_start, t_end, settings.step, 0, n_rk4, t_out,
                                        store_idx, ys[b], it[b], ib[b], ip[b], open_imp, st, y_end)
        else:
            status[b] = core(y0[b], packed[b], opts, t_start, t_end, CHUNK_SECONDS, t_out, rv, av, 0.0,
                             t_end - t_start, max_steps, store_idx, ys[b], it[b], ib[b], ip[b], open_imp, st,
                             y_end)
        stats[b] = st

    workers = min(nbatch, numba.get_num_threads())
    if workers <= 1:
        for b in range(nbatch):
            run(b)
    else:
        pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="simulate_batch")
        try:
            for _ in pool.map(run, range(nbatch)):  # re-raises the first exception of a run
                pass
        finally:  # Ctrl-C / SIGTERM: the runs in flight end, the queued ones are dropped
            pool.shutdown(wait=True, cancel_futures=True)
    return status, ys, stats, it, ib, ip


def simulate_batch(params_list, *, base: Params | None = None, rpm: float | None = None, t_end: float | None = None,
                   sample_rate: float = DEFAULT_SAMPLE_RATE, blocks: bool = True, options=None,
                   rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL, y0=None, t_out=None,
                   keep_states: bool = False, max_steps: int = DEFAULT_MAX_STEPS, max_impacts: int = 10_000,
                   solver: str = "dopri5", step: float | None = None, tolerance_scaling: str = "scaled",
                   events: bool | None = None, errors: str = "raise", touchdown: bool = True) -> BatchResult:
    """Run many parameter sets in parallel (one compiled run per thread, no Python per trajectory step).

    Parameters
    ----------
    params_list : list of Params, or array (n_batch, n_par) of packed vectors (:func:`pack_params`)
        With packed vectors, ``base`` gives options, layout, tolerances scales and the default y0.
        All runs must share the options, ``blocks`` and the number of blocks.
    y0 : array (n_batch, n_state), optional  initial states (default: ``initial_state`` of each run)
    keep_states : also return the full states (n_batch, n_t, n_state)
    solver, step, tolerance_scaling, events : as in :func:`simulate` (all solvers run in parallel);
        each run equals the single :func:`simulate` call with the same arguments — except that the
        "scaled" tolerance vectors are the first run's (they depend on L_c, the clearance and the
        pitch radius), so members differing in those take slightly different steps
    touchdown : bool  as in :func:`simulate` (False: the paper's equations past the touchdown clearance)
    errors : "raise" (default: the first failed run raises) or "keep" (failed runs are returned with
        ``status`` ≠ 0, their message in ``failures`` and NaN displacement from the failure on; for
        ensembles in which some members are expected to diverge, e.g. RK4 above its stability limit)

    Raises
    ------
    UnstableModelError  a run whose linearised closed loop is unstable at its speed (checked for every
        run before integrating, from its packed vector)
    SolverError  naming the first failed run, its time and state component (TouchdownError, ...)
    ParameterError  bad solver arguments (see :func:`solver_settings`)
    """
    if errors not in ("raise", "keep"):
        raise ParameterError(f"errors must be 'raise' or 'keep', got {errors!r}")
    max_steps = check_max_steps(max_steps)
    if isinstance(params_list, np.ndarray):
        if base is None:
            raise ParameterError("simulate_batch with packed parameter vectors needs base=Params")
        base, omega = _resolve(base, options, rpm)
        packed = _kernel_array(params_list)
        runs = [base] * packed.shape[0]
    else:
        runs = [_resolve(pr, options, rpm)[0] for pr in params_list]
        if not runs:
            raise ParameterError("simulate_batch needs at least one parameter set")
        base = runs[0]
        omega = _resolve(base, None, rpm)[1]
        if any(r.options != base.options for r in runs):
            raise ParameterError("simulate_batch: all parameter sets must share the model options")
        packed = np.stack([pack_params(r, omega=_resolve(r, None, rpm)[1], blocks=blocks) for r in runs])
    check_time_domain_controller(base, solver)
    layout = state_layout(base, blocks=blocks)
    if packed.shape[1] != K.n_params(layout.n_blocks):
        raise ParameterError(f"packed parameters have {packed.shape[1]} entries, expected {K.n_params(layout.n_blocks)}")
    if t_out is None:
        t_out = sample_times(base.duration if t_end is None else float(t_end), sample_rate)
    t_out = _kernel_array(t_out)
    t_start = 0.0 if y0 is None else float(t_out[0])  # as in simulate: the default y0 is the state at t = 0
    y0_from_params = y0 is None
    if y0 is None:
        y0 = np.stack([initial_state(r, omega=float(pk[K.P_OMEGA]), blocks=blocks) for r, pk in zip(runs, packed)])
    y0 = _kernel_array(y0)
    if y0.shape != (packed.shape[0], layout.n_state):
        raise ParameterError(f"y0 has shape {y0.shape}, expected ({packed.shape[0]}, {layout.n_state})")
    for i, (r, row) in enumerate(zip(runs, y0)):
        try:
            if touchdown:
                check_start_inside_clearance(r, row, from_params=y0_from_params)
        except ParameterError as exc:
            raise ParameterError(f"batch run {i}: {exc}") from None
    if not touchdown:
        packed = packed.copy()
        packed[:, K.P_BACKUP] = 0.0  # the kernels' touchdown check off
    check_stability_packed(packed, base)
    settings = solver_settings(solver, step=step, tolerance_scaling=tolerance_scaling, events=events,
                               span=float(t_out[-1] - t_start), max_steps=max_steps)
    block_model, block_note = _block_model_or_warn(base, blocks=blocks, solver=settings,
                                                   omega_min=float(np.min(packed[:, K.P_OMEGA])))
    opts = option_codes(base.options, n_blocks=layout.n_blocks, events=settings.events,
                        error_norm=settings.error_norm, block_model=block_model)
    rv, av = tolerance_vectors(base, omega=omega, blocks=blocks, rtol=rtol, atol=atol,
                               scaling=settings.tolerance_scaling)
    store_idx = np.arange(layout.n_state if keep_states else 4, dtype=np.int64)
    start = _time.perf_counter()
    status, ys, stats, it, ib, ip = _run_batch(settings, y0, packed, opts, t_start, t_out, rv, av, max_steps,
                                               store_idx, max_impacts)
    wall = _time.perf_counter() - start
    failures = [None] * len(status)
    for i, st in enumerate(status):
        try:
            raise_for_status(int(st), stats[i], runs[i], blocks, prefix=f"batch run {i}: ",
                             omega=float(packed[i, K.P_OMEGA]))
        except SolverError as exc:
            if errors == "raise":
                raise
            failures[i] = str(exc)
            ys[i, t_out > stats[i, K.S_TFAIL]] = np.nan
    # each run at its own sensor planes (members may differ in L_c)
    xc = np.stack([ys[i, :, 0:4] @ planes_from_centre(float(packed[i, K.P_LC])).T for i in range(len(status))])
    impacts = []
    for i in range(len(status)):
        n = int(stats[i, K.S_NIMPACTS])
        impacts.append({"time": it[i, :n].copy(), "block": ib[i, :n].copy(), "peak_force": ip[i, :n].copy()})
    return BatchResult(time=t_out, displacement=xc.reshape(len(status), len(t_out), 2, 2),
                       stats=[_stats_dict(s, wall) for s in stats], wall_time=wall,
                       states=ys if keep_states else None, impacts=impacts, status=status, failures=failures,
                       block_model=block_model, block_model_note=block_note)


def advance_states(y, packed, base: Params, t0: float, t1: float, *, blocks: bool = True,
                   rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL, max_steps: int = DEFAULT_MAX_STEPS):
    """Advance states y (n_batch, n_state) from t0 to t1 (Kalman predict); returns the new array.

    ``packed`` is (n_batch, n_par) or one vector shared by all rows.  With the hybrid block model the
    block modes of each row come from its state (capture criterion): the call is stateless in them.
    """
    y = np.array(y, dtype=float, ndmin=2, copy=True)
    packed = np.asarray(packed, dtype=float)
    if packed.ndim == 1:
        packed = np.broadcast_to(packed, (y.shape[0], packed.shape[0]))
    packed = _kernel_array(packed)
    layout = state_layout(base, blocks=blocks)
    block_model, _note = _block_model_or_warn(base, blocks=blocks, solver=SolverSettings(),
                                              omega_min=float(np.min(packed[:, K.P_OMEGA])))
    opts = option_codes(base.options, n_blocks=layout.n_blocks, block_model=block_model)
    rv, av = tolerance_vectors(base, omega=float(packed[0, K.P_OMEGA]), blocks=blocks, rtol=rtol, atol=atol)
    status, stats = K.advance_batch(y, packed, opts, float(t0), float(t1), rv, av, 0.0, float(t1 - t0), max_steps)
    for i, st in enumerate(status):
        raise_for_status(int(st), stats[i], base, blocks, prefix=f"state {i}: ", omega=float(packed[i, K.P_OMEGA]))
    return y
