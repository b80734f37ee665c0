"""One run: :func:`simulate` checks its arguments (:mod:`amb_validate.sim.checks`), takes the initial state
from ``amb_validate.model.contact.initial_state``, runs the numba kernels in chunks of simulated time
(:func:`_run_single`: a progress bar between chunks, never Python per step) and returns a
:class:`~amb_validate.sim.result.SimulationResult`; failures raise :class:`~amb_validate.errors.SolverError`.
"""

from __future__ import annotations

import math
import time as _time
import warnings

import numpy as np

from amb_validate.errors import AmbValidateWarning, ParameterError
from amb_validate.model.contact import initial_state, state_layout
from amb_validate.model.params import Params
from amb_validate.model.speed_profile import RPM, SpeedProfile
from amb_validate.sim import kernels as K
from amb_validate.sim.block_model import _block_model_or_warn
from amb_validate.sim.checks import (
    DEFAULT_SAMPLE_RATE,
    _resolve,
    _resolve_profile,
    check_sample_count,
    check_stability,
    check_start_inside_clearance,
    check_time_domain_controller,
    raise_for_status,
    sample_times,
)
from amb_validate.sim.kernel_args import (
    CHUNK_SECONDS,
    DEFAULT_ATOL,
    DEFAULT_MAX_STEPS,
    DEFAULT_RTOL,
    SolverSettings,
    _kernel_array,
    _stats_dict,
    check_max_steps,
    option_codes,
    pack_params,
    solver_settings,
    tolerance_vectors,
)
from amb_validate.sim.result import DEFAULT_OUTPUTS, OUTPUTS, SimulationResult


class ImpactLogWarning(AmbValidateWarning):
    """The impact log buffer was full: later impacts are simulated but not logged."""


def _run_single(params, omega, blocks, t_out, y0, *, rtol, atol, max_steps, max_impacts, progress,
                t_start=None, rotor_fixed=False, chunk_seconds=CHUNK_SECONDS, speed_profile=None,
                solver: SolverSettings | None = None, touchdown: bool = True, injection=None,
                block_model: str | None = None):
    solver = SolverSettings() if solver is None else solver
    layout = state_layout(params, blocks=blocks)
    p = pack_params(params, omega=omega, blocks=blocks, speed_profile=speed_profile, injection=injection)
    if not touchdown:
        p[K.P_BACKUP] = 0.0  # the kernels' touchdown check off (see simulate)
    opts = option_codes(params.options, n_blocks=layout.n_blocks, rotor_fixed=rotor_fixed, events=solver.events,
                        error_norm=solver.error_norm, block_model=block_model)
    omega_tol = omega
    if speed_profile is not None:  # tolerances scaled for the fastest speed of the run
        omega_tol = speed_profile.range_rpm(float(t_out[0] if t_start is None else t_start), float(t_out[-1]))[1] * RPM
    rv, av = tolerance_vectors(params, omega=omega_tol, blocks=blocks, rtol=rtol, atol=atol,
                               scaling=solver.tolerance_scaling)
    n = layout.n_state
    store_idx = np.arange(n, dtype=np.int64)
    states = np.zeros((len(t_out), n))
    imp_time = np.zeros(max_impacts)
    imp_block = np.zeros(max_impacts, dtype=np.int64)
    imp_peak = np.zeros(max_impacts)
    # open impact records, then the hybrid model's block modes (-1: from the state), carried across chunks
    open_imp = -np.ones(2 * layout.n_blocks, dtype=np.int64)
    stats = np.zeros(K.N_STATS)
    y = np.array(y0, dtype=float)
    y_end = np.zeros(n)
    t0 = float(t_out[0]) if t_start is None else float(t_start)
    t1 = float(t_out[-1])
    h_max = t1 - t0
    # chunks of simulated time [t0 + k·c, t0 + (k+1)·c]: the kernel ends steps there (so a single
    # batch call with the same chunk length takes exactly the same steps); the bar updates in between
    n_chunks = max(1, int(math.ceil((t1 - t0) / chunk_seconds - 1e-9)))
    bounds = t0 + np.arange(n_chunks + 1) * chunk_seconds
    bounds[-1] = t1
    if solver.method == "rk4":
        # chunks of whole steps on the run's grid t0 + i·h (bit-identical to one call over the run)
        h = solver.step
        n_rk4 = int(K.rk4_step_count(t0, t1, h))
        per_chunk = max(1, int(round(chunk_seconds / h)))
        steps = np.append(np.arange(0, n_rk4, per_chunk), n_rk4)
        bounds = np.where(steps < n_rk4, t0 + steps * h, t1)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=round(t1 - t0, 9), unit="s", desc="simulate", leave=False, delay=2.0,
                   bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.3f}/{total:.3f} s simulated [{elapsed}<{remaining}]")
    start = _time.perf_counter()
    if t_out[0] == t0:
        states[0] = y
    try:
        for c, (ta, tb) in enumerate(zip(bounds[:-1], bounds[1:])):
            a = int(np.searchsorted(t_out, ta, side="right"))
            b = int(np.searchsorted(t_out, tb, side="right"))
            seg = _kernel_array(t_out[a:b])
            if solver.method == "rk4":
                status = K.integrate_rk4(y, p, opts, t0, t1, solver.step, int(steps[c]), int(steps[c + 1]), seg,
                                         store_idx, states[a:b], imp_time, imp_block, imp_peak, open_imp, stats,
                                         y_end)
            else:
                core = K.integrate_rkf45 if solver.method == "rkf45" else K.integrate_core
                status = core(y, p, opts, float(ta), float(tb), 0.0, seg, rv, av, 0.0, h_max, max_steps, store_idx,
                              states[a:b], imp_time, imp_block, imp_peak, open_imp, stats, y_end)
            raise_for_status(status, stats, params, blocks, omega=omega)
            y = y_end.copy()
            if bar is not None:
                bar.update(float(tb - ta))
    finally:
        if bar is not None:
            bar.close()
    wall = _time.perf_counter() - start
    nimp = int(stats[K.S_NIMPACTS])
    if stats[K.S_DROPPED] > 0:
        warnings.warn(f"impact log full: {int(stats[K.S_DROPPED])} impacts after the first {max_impacts} not logged "
                      "(raise max_impacts)", ImpactLogWarning, stacklevel=3)
    return states, stats, wall, imp_time[:nimp].copy(), imp_block[:nimp].copy(), imp_peak[:nimp].copy()


def simulate(params: Params, *, rpm: float | None = None, t_end: float | None = None,
             sample_rate: float = DEFAULT_SAMPLE_RATE, blocks: bool = True, options=None,
             rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL, outputs=DEFAULT_OUTPUTS,
             t_out=None, y0=None, max_steps: int = DEFAULT_MAX_STEPS, max_impacts: int = 100_000,
             progress: bool | None = None, speed_profile: SpeedProfile | None = None, solver: str = "dopri5",
             step: float | None = None, tolerance_scaling: str = "scaled",
             events: bool | None = None, touchdown: bool = True, injection=None) -> SimulationResult:
    """Simulate the rotor–AMB–block model.

    Parameters
    ----------
    params : Params  parameters (``load_params()``)
    rpm : float, optional  shaft speed [r/min]; default ``params.speed``
    speed_profile : SpeedProfile, optional  a varying speed ω(t) instead of ``rpm`` (run-up, coast-down,
        measured samples): the unbalance force (with its tangential m e ω̇ part), the gyroscopic terms,
        the hole angles and, for eqs. 5–6, K(ω), C(ω), K_d(ω) follow ω(t) (docs/model_equations.md,
        "Variable speed"); ``rotor_angle`` is φ(t) = ∫ω dt and the default initial state uses ω(0).
        A constant profile is the same run as ``rpm``.
    t_end : float, optional  duration [s]; default ``params.duration``
    sample_rate : float  output sample rate [Hz]
    blocks : bool  simulate the assault blocks
    options : dict or ModelOptions, optional  overrides of ``params.options``
    rtol : float  relative tolerance [-];  atol : float  absolute tolerance [m] (see :func:`tolerance_vectors`)
    outputs : names from ``OUTPUTS`` to put into the Dataset (displacement is always there)
    t_out : array, optional  explicit sample times ≥ 0 [s] (increasing)
    y0 : array, optional  initial state at t_out[0]; default ``model.contact.initial_state``, the state at
        t = 0 (the run then starts at 0 even if t_out[0] > 0)
    max_steps, max_impacts : step budget and impact-log capacity
    progress : bool, optional  tqdm bar between chunks of simulated time (shown once a run has taken 2 s);
        default: when stderr is a terminal.  Results do not depend on it.
    solver : "dopri5" (default: variable-step Dormand–Prince 5(4) with error control), "rk4" (classic
        4th-order Runge–Kutta at the constant ``step``; rtol and atol are then unused) or "rkf45"
        (Runge–Kutta–Fehlberg 4(5) advancing the 4th-order solution, error control, no event location)
    step : float, optional  the RK4 step [s] (required with ``solver="rk4"``, refused otherwise).  With
        the blocks pinned, explicit RK4 is stable only below ≈ 6 µs (the ~70 kHz contact).
    tolerance_scaling : DOPRI5 and RKF45: "scaled" (default, :func:`tolerance_vectors`), "uniform" (the same
        rtol and atol [SI unit of each component] for every state component, RMS error norm) or "ode45"
        (uniform, MATLAB ode45's max-norm test |err_i| <= max(atol, rtol·|y_i|)); see :class:`SolverSettings`
    events : bool, optional  DOPRI5 only: locate contact onsets/separations (default True); False steps
        over the contact kinks as a plain variable-step code does

    touchdown : bool  stop the run with :class:`~amb_validate.errors.TouchdownError` when the rotor leaves
        the touchdown-bearing clearance (default).  False integrates the paper's equations as printed,
        which have no touchdown bearing, past it (for numerical studies of the paper's model only: the
        motion beyond the clearance is not the machine's)
    injection : :class:`~amb_validate.model.injection.Injection`, optional  a test signal added to the
        sensed displacement at the controller's summing point (the ISO 14839-3 measurement; PID laws only);
        the Dataset then has ``injection(time, plane, axis)`` [m]

    Raises
    ------
    UnstableModelError  the linearised closed loop is unstable at the speed (:func:`check_stability`;
        refused at once, nothing integrated)
    TouchdownError  the rotor left the touchdown-bearing clearance (``RotorParams.backup_clearance``)
    BlockPenetrationError  a block went through its hole wall
    SolverError  step-size underflow, non-finite state, step budget exhausted, rotor touching the magnet
    ParameterError  bad speed, duration, sample rate, options, step budget, solver arguments (e.g. a step
        without rk4), or a start outside the clearance
    """
    params, omega = _resolve(params, options, rpm)
    max_steps = check_max_steps(max_steps)
    check_time_domain_controller(params, solver)
    if injection is not None and params.options.amb_force_law not in ("pid", "pid_nonlinear"):
        raise ParameterError(f"injection needs a time-domain controller (amb_force_law pid or pid_nonlinear), "
                             f"not {params.options.amb_force_law}")
    unknown = set(outputs) - set(OUTPUTS)
    if unknown:
        raise ParameterError(f"unknown simulation outputs {sorted(unknown)}; choose from {', '.join(OUTPUTS)}")
    if t_out is None:
        t_end = params.duration if t_end is None else float(t_end)
        t_out = sample_times(t_end, sample_rate)
    else:
        t_out = np.asarray(t_out, dtype=float)
        if t_out.ndim != 1 or len(t_out) < 2 or not np.all(np.diff(t_out) > 0):
            raise ParameterError("t_out must be a strictly increasing 1-D array of at least 2 times")
        check_sample_count(len(t_out), "t_out")
        sample_rate = float((len(t_out) - 1) / (t_out[-1] - t_out[0]))
    if t_out[0] < 0:
        raise ParameterError(f"sample times must not be negative, the first is {t_out[0]!r} s")
    # the default initial state is the state at t = 0 (hole angles α_k): start there, so samples after a
    # later first time follow a run-in; a given y0 is the state at t_out[0]
    t_start = 0.0 if y0 is None else float(t_out[0])
    speed_profile = _resolve_profile(params, speed_profile, rpm, float(t_out[-1]))
    if speed_profile is not None:
        omega = float(speed_profile.speed(0.0))
        if speed_profile.is_constant:  # exactly the constant-speed run
            speed_profile = None
    y0_from_params = y0 is None
    if y0 is None:
        y0 = initial_state(params, omega=omega, blocks=blocks)
    y0 = np.asarray(y0, dtype=float)
    n_state = state_layout(params, blocks=blocks).n_state
    if y0.shape != (n_state,):
        raise ParameterError(f"y0 has shape {y0.shape}, the state has {n_state} components")
    if touchdown:
        check_start_inside_clearance(params, y0, from_params=y0_from_params)
    if speed_profile is None:
        check_stability(params, omega)
    else:  # the closed loop at every speed the run passes (eqs. 5/6 change with it): the knots and ends
        for w in np.unique(np.concatenate([[float(speed_profile.speed(0.0))], speed_profile.omega,
                                           [float(speed_profile.speed(float(t_out[-1])))]])):
            if w > 0:
                check_stability(params, float(w))
    settings = solver_settings(solver, step=step, tolerance_scaling=tolerance_scaling, events=events,
                               span=float(t_out[-1] - t_start), max_steps=max_steps)
    if progress is None:
        import sys

        progress = sys.stderr.isatty()
    omega_min = omega if speed_profile is None else speed_profile.range_rpm(t_start, float(t_out[-1]))[0] * RPM
    block_model, block_note = _block_model_or_warn(params, blocks=blocks, solver=settings, omega_min=omega_min)
    states, stats, wall, it, ib, ip = _run_single(params, omega, blocks, t_out, y0, rtol=rtol, atol=atol,
                                                  max_steps=max_steps, max_impacts=max_impacts, progress=progress,
                                                  t_start=t_start, speed_profile=speed_profile, solver=settings,
                                                  touchdown=touchdown, injection=injection, block_model=block_model)
    return SimulationResult(time=t_out, states=states, params=params, omega=omega, blocks=blocks,
                            stats=_stats_dict(stats, wall), impact_time=it, impact_block=ib, impact_peak_force=ip,
                            outputs=tuple(dict.fromkeys(("displacement",) + tuple(outputs))),
                            sample_rate=float(sample_rate), tolerances={"rtol": rtol, "atol": atol},
                            speed_profile=speed_profile, solver=settings, injection=injection, block_model=block_model,
                            block_model_note=block_note)
