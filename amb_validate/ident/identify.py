"""``identify``: joint state and parameter estimation on a displacement record."""

from __future__ import annotations

import dataclasses
import math
import sys
import time as _time
import warnings
from pathlib import Path

import numpy as np

from amb_validate.errors import AmbValidateWarning, ParameterError
from amb_validate.ident import consistency as cons
from amb_validate.ident._data import filter_data, noise_floor
from amb_validate.synthetic import synthetic_text
from amb_validate.ident._model import (
    DEFAULT_LOG_STIFFNESS_STD,
    DEFAULT_OFFSET_STD,
    FilterModel,
    Settings,
    default_couple_std,
    default_unbalance_std,
    prior,
)
from amb_validate.ident.baseline import least_squares_unbalance
from amb_validate.ident.couple import couple_estimates, couple_possible, least_squares_static_couple, not_estimated
from amb_validate.ident.fallback import divergence_reason, least_squares_identification
from amb_validate.ident.filters import (
    FilterDivergenceError,
    KernelPropagator,
    KernelUKF,
    LinearKF,
    PythonPropagator,
    linear_model_applies,
    linearisable,
    numba_threads,
)
from amb_validate.ident.result import Z95, Estimate, Identification
from amb_validate.model.params import ModelOptions, Params

#: identified when the posterior std is at most this fraction of the prior std (data information at
#: least 3x the prior's; see :class:`~amb_validate.ident.result.Identification`)
IDENTIFIABLE_RATIO = 0.5
#: ``info["noise_source"]`` of a noise level read from the record's own high-frequency floor
FLOOR_SOURCE = "high-frequency floor of the record"
#: default white force noise on the rotor [N/√Hz]: a model-error allowance whose displacement response
#: (≈ 5 nm RMS with this rotor) is a few percent of a 0.2 µm probe noise
DEFAULT_FORCE_NOISE = 1e-3
#: default random walk of each parameter per √s, as a fraction of its prior std (slow: over 0.1 s the
#: unbalance may wander by 3e-6 of its prior std; the memory this leaves the filter is several seconds)
DEFAULT_PARAMETER_DRIFT = 1e-5
#: Merwe α for unbalance-only filters (α = 1: no negative weight) and with the contact stiffness (the
#: sigma points of ln K_s must stay within about one prior std of the mean: the contact law is strongly
#: nonlinear in K_s over a decade)
ALPHA_UNBALANCE = 1.0
ALPHA_CONTACT = 0.15


_CHOLESKY_FIRST = False


class NotIdentifiableWarning(AmbValidateWarning):
    """A parameter asked for is not identifiable from these data with this model: no value is given."""


class InconsistentFilterWarning(AmbValidateWarning):
    """The innovations are outside their χ² band: the intervals are too narrow (or too wide)."""


class FilterDivergedWarning(AmbValidateWarning):
    """The Kalman filter diverged: the result is the least-squares 1X answer, labelled as such."""


def identify(measured, params: Params | str | Path | None = None, *, estimate=("unbalance",),
             blocks: bool | None = None, options=None, window=None, noise=None, method: str = "auto",
             block_model: str = "auto", start: str = "steady", unbalance_prior_std: float | None = None,
             log_stiffness_prior: tuple | None = None, offset_std: float = DEFAULT_OFFSET_STD,
             parameter_drift: float = DEFAULT_PARAMETER_DRIFT, force_noise: float = DEFAULT_FORCE_NOISE,
             alpha: float | None = None, beta: float = 2.0, kappa: float = 0.0, rtol: float = 1e-6,
             atol: float = 1e-10, baseline: bool = True, n_threads: int | None = 1, progress: bool | None = None,
             propagation: str = "kernel", stiffness_check: bool = True, history: str | int = "auto",
             keyphasor_timing: bool = True, allow_outside_ranges: bool = False) -> Identification:
    """Identify the unbalance (and the contact stiffness) of a record with a Kalman filter on the model.

    Parameters
    ----------
    measured : xarray.Dataset
        Common data model: ``displacement(time, plane, axis)`` [m]; ``rotor_angle`` [rad] (keyphasor) for
        the unbalance phase, else ``attrs["speed_rpm"]``; ``keyphasor`` and ``keyphasor_event_time`` (from
        the rig file's calibration) for the keyphasor's timing uncertainty; ``recorded_settings`` (from
        :func:`amb_validate.records.load_record`) for the defaults of ``blocks`` and ``options``.
    params : Params, parameter file, or None (the rig file's ``[model] params``, else the bundled ``paper.toml``)
        The filter's model.  Its unbalance and contact stiffness only set the scale of the priors.
    estimate : "unbalance" and optionally "couple" (the couple unbalance beside the static one: needs probes in
        both planes, else the static unbalance alone is estimated, with a NotIdentifiableWarning saying so) and
        "contact_stiffness" (sequence, or comma-separated string)
    blocks : the model has the assault blocks; None: what the recording says it was made with
        (``compare --sim`` does the same, :func:`amb_validate.records.matched_model`), else True
    options : dict or ModelOptions, overrides of the model options (e.g. ``{"amb_force_law": "pid"}``) on
        top of the recording's own
    window : (t0, t1) [s], default the whole record
    noise : measurement noise std [m], scalar or per channel; default the record's high-frequency floor
    method : "auto" (linear KF where the filter's model is exactly linear, else UKF), "ukf", "linear", or
        "linearised" (``pid_nonlinear`` only: the exact linear KF on the kernel's tangent at the law's gravity
        equilibrium, its 1X bias corrected by the describing function; fast for long records, a systematic
        residual of ~0.01 % in e_r, docs/identification.md)
    block_model : "auto" (blocks that stay pinned over the window, :func:`~amb_validate.ident.pinned.
        blocks_stay_pinned`, are added mass at their contact points — exact while pinned, and linear for the
        linear laws; otherwise their states are in the filter), "pinned" (added mass, not checked) or
        "states" (always their 32 states in the unscented filter)
    start : "steady" (state from the first revolution) or "model" (the record starts at the model's
        initial state: bearings switched on at its first sample)
    unbalance_prior_std : [kg m] per component (default 10 m_r e_r of the parameter file, scaled to the rotor
        by the least-squares answer: at least 3|u_LS|, at most 30|u_LS| + 10 σ_LS, :func:`scaled_unbalance_prior`)
    log_stiffness_prior : (mean, std) of ln K_s (default ln of the file's K_s, ln 10)
    offset_std : prior std of the probe offsets [m];  parameter_drift : random walk per √s (fraction of
        prior std);  force_noise : white force on the rotor [N/√Hz]
    alpha, beta, kappa : Merwe sigma points (α default 1, 0.15 with the contact stiffness)
    rtol, atol : integration tolerances of the propagation (as ``simulate``)
    baseline : also compute the least-squares 1X answer
    n_threads : numba threads for the propagation (1: one core; None: numba's setting)
    progress : tqdm bar on stderr, shown once the filter has run 2 s (default: when stderr is a terminal)
    propagation : "kernel" (batch kernels) or "python" (scipy on the numpy reference model, per sigma
        point: the slow baseline of the benchmark)
    stiffness_check : with the contact stiffness asked for, first compute the local information this record
        can hold on ln K_s (:func:`~amb_validate.ident.observability.record_stiffness_information`); where it
        is not identifiable, ln K_s is left out of the filter and reported as not identifiable with the reason
    history : parameter histories kept: "auto" (every step up to :data:`HISTORY_ROWS` rows, else evenly
        thinned to that many), "full", or a row count.  NIS and innovations are kept for every step.
    keyphasor_timing : include the keyphasor's edge-timing uncertainty in the phase interval
        (:mod:`amb_validate.metrics.phase`)
    allow_outside_ranges : load a parameter file with values outside their physical limits

    Returns
    -------
    Identification

    Raises
    ------
    FilterDivergenceError  the filter diverged (the mean state left the model's domain, the state became
        non-finite, or the mean NIS exceeded 4× its expected value) and the window holds no least-squares
        answer (fewer than 2 revolutions).  With one, the result is the least-squares 1X answer with its
        intervals, labelled (``info["method"] == "least squares (1X)"``, ``info["fallback"]`` saying why,
        :mod:`amb_validate.ident.fallback`), and a FilterDivergedWarning says so.
    InputError, ParameterError  bad record, window, options or settings

    Warns
    -----
    NotIdentifiableWarning, UndefinedPhaseWarning (no keyphasor), InconsistentFilterWarning
    """
    notes: list[str] = []  # what was warned (also in Identification.warnings)
    info_notes: list[str] = []  # what the run decided and why (Identification.info["notes"], printed by summary)
    params, blocks, setup = _resolve_model(measured, params, options, blocks, info_notes, allow_outside_ranges)
    estimate = _estimates(estimate)
    if start not in ("steady", "model"):
        raise ParameterError(f"start {start!r}: choose steady or model")
    if method not in ("auto", "ukf", "linear", "linearised"):
        raise ParameterError(f"method {method!r}: choose auto, ukf, linear or linearised")
    if block_model not in ("auto", "pinned", "states"):
        raise ParameterError(f"block_model {block_model!r}: choose auto, pinned or states")
    if propagation not in ("kernel", "python"):
        raise ParameterError(f"propagation {propagation!r}: choose kernel or python")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", AmbValidateWarning)
        # a steady start is fitted on the first revolution; a known (model) start needs no whole revolution
        data = filter_data(measured, window, min_revolutions=2.0 if start == "steady" else 0.0)
    for w in caught:
        notes.append(str(w.message))
        warnings.warn(w.message, w.category, stacklevel=2)
    source = data.source
    sigma, noise_source = _noise(noise, data)
    estimate, couple_why = _couple_request(estimate, data, notes, source)
    wanted = tuple(estimate)
    stiffness_note = None
    if "contact_stiffness" in estimate and not blocks:
        estimate = tuple(e for e in estimate if e != "contact_stiffness")
        stiffness_note = "the model has no blocks (blocks=False): there is no contact whose stiffness the data could show"
    pinned = blocks and params.options.holes_rotate and (start == "steady" or params.options.initial_blocks == "pinned")

    u_std = unbalance_prior_std if unbalance_prior_std is not None else default_unbalance_std(params)
    if log_stiffness_prior is None:
        log_stiffness_prior = (math.log(params.blocks.contact_stiffness), DEFAULT_LOG_STIFFNESS_STD)
    for name, value in (("unbalance_prior_std", u_std), ("offset_std", offset_std)):
        if not (math.isfinite(value) and value > 0):
            raise ParameterError(f"{name} must be positive, got {value!r}")
    for name, value in (("parameter_drift", parameter_drift), ("force_noise", force_noise)):
        if not (math.isfinite(value) and value >= 0):
            raise ParameterError(f"{name} must be >= 0, got {value!r}")
    if alpha is None:
        alpha = ALPHA_CONTACT if "contact_stiffness" in estimate else ALPHA_UNBALANCE
    settings = Settings(unbalance_prior_std=float(u_std), log_stiffness_prior=tuple(map(float, log_stiffness_prior)),
                        offset_std=float(offset_std), parameter_drift=float(parameter_drift),
                        force_noise=float(force_noise), alpha=float(alpha), beta=float(beta), kappa=float(kappa),
                        rtol=float(rtol), atol=float(atol), start=start)
    revolutions = data.omega * (data.time[-1] - data.time[0]) / (2 * math.pi)

    ls = None
    check = None
    if "contact_stiffness" in estimate and stiffness_check:
        ls = _baseline(baseline, revolutions, data, params, sigma, True, info_notes)
        if ls is not None and unbalance_prior_std is None:
            settings = dataclasses.replace(settings, unbalance_prior_std=scaled_unbalance_prior(u_std, ls))
        check = _stiffness_check(params, data, sigma, settings, ls, blocks, rtol, atol, pinned)
        if not check["observable"]:
            estimate = tuple(e for e in estimate if e != "contact_stiffness")
            stiffness_note = f"the record cannot show it: {check['reason']}"
            if settings.alpha == ALPHA_CONTACT and alpha == ALPHA_CONTACT:
                settings = dataclasses.replace(settings, alpha=ALPHA_UNBALANCE)

    # the filter's model: the blocks as added mass where they stay pinned, else their states
    filter_params, filter_blocks, blocks_note = params, blocks, None
    if blocks and "contact_stiffness" not in estimate and block_model != "states" and propagation == "kernel":
        from amb_validate.ident.pinned import blocks_stay_pinned, pinned_model

        ok, why = (True, "the blocks are taken as pinned (block_model='pinned')") if block_model == "pinned" else \
            blocks_stay_pinned(params, data, start)
        if ok:
            filter_params, filter_blocks = pinned_model(params), False
            blocks_note = (f"blocks: {why}; the filter's model is the rotor with the blocks as added mass at their "
                           "contact points (exact while they stay pinned)")
        else:
            blocks_note = f"blocks: {why}; their states are in the unscented filter"
        info_notes.append(blocks_note)
    model = FilterModel(filter_params, omega=data.omega, blocks=filter_blocks, estimate=estimate,
                        channel_index=data.channel_index, rtol=rtol, atol=atol, pinned_blocks=pinned,
                        unbalance_mass=params.rotor.mass)
    linear_ok = linear_model_applies(model)
    if method == "linear" and not linear_ok:
        raise ParameterError("method='linear' needs a model linear in state and unbalance (stiffness_damping, "
                             "dynamic_stiffness or pid; no blocks, or blocks that stay pinned; no contact stiffness)")
    if method == "linearised" and not linearisable(model):
        raise ParameterError("method='linearised' is the tangent of pid_nonlinear (no blocks, or blocks that stay "
                             "pinned; no contact stiffness)")
    use_linear = (linear_ok if method == "auto" else method in ("linear", "linearised")) and propagation == "kernel"
    tangent = use_linear and method == "linearised"

    if ls is None and not ("contact_stiffness" in wanted and stiffness_check and blocks):
        ls = _baseline(baseline, revolutions, data, filter_params, sigma, filter_blocks, info_notes)
        if ls is not None:
            ls.mass = params.rotor.mass
        if ls is not None and unbalance_prior_std is None:
            settings = dataclasses.replace(settings, unbalance_prior_std=scaled_unbalance_prior(u_std, ls))
    if model.i_couple is not None:
        ls, settings = _couple_setup(baseline, revolutions, data, filter_params, sigma, filter_blocks, ls, settings,
                                     params.rotor.mass, unbalance_prior_std is not None)

    x0, p0 = prior(model, data, sigma, settings)
    dt = 1.0 / data.sample_rate
    qc = _continuous_noise(model, p0, settings)
    r = np.diag(sigma**2)
    keep = _history_rows(data.n, history)

    fallback = _Fallback(ls, data, wanted, baseline, revolutions, filter_params, sigma, filter_blocks, params,
                         info_notes, notes, measured, keyphasor_timing)
    try:
        with numba_threads(n_threads):
            run = _run_linear(model, data, x0, p0, qc, r, dt, progress, keep, tangent) if use_linear else \
                _run_ukf(model, data, x0, p0, qc * dt, r, settings, progress, propagation, keep)
    except FilterDivergenceError as exc:  # the state left the model's domain or became non-finite
        return fallback(str(exc), None, None, None, _info_without_run(model, data, settings, sigma, noise_source,
                                                                        use_linear, params))
    correction = None
    if tangent:
        correction = _harmonic_correction(run, data, filter_params, sigma, ls)
        info_notes.append(correction["note"])
    if run["filter"].get("projected_blocks"):
        info_notes.append(f"the update pushed a block of the filter's mean through its wall {run['filter']['projected_blocks']} "
                          f"times (first at t = {run['filter']['first_projection_s']:.6g} s): projected back onto "
                          "the wall (constrained estimate)")
    if run["filter"].get("clipped_sigma_points"):
        t_clip, why = run["filter"]["first_clip"]
        info_notes.append(f"{run['filter']['clipped_sigma_points']} sigma points left the model's domain and were moved "
                     f"towards the mean (first at t = {t_clip - data.t_offset:.6g} s: {why}); the filter linearised "
                     "there")

    nis = run["nis"]
    m = len(data.channels)
    floor = None
    if noise_source == FLOOR_SOURCE:  # the band must hold the floor's own scatter (consistency.py)
        from amb_validate.ident._data import noise_floor_moments

        def floor(n_tail):
            return noise_floor_moments(data.z.shape[0], data.sample_rate, shaft_hz=data.omega / (2 * math.pi),
                                       tail=n_tail)
    stat = cons.nis_statistics(nis, m, noise_floor=floor)
    white = cons.whiteness(run["white"])
    if stat["diverged"]:
        why = divergence_reason(run, data)
        message = (f"{source}: the filter diverged: mean NIS {stat['mean']:.4g} over the second half of the window is "
                   f"{stat['ratio']:.3g} times its expected {m} (95 % band {stat['band'][0]:.4g}–{stat['band'][1]:.4g})"
                   + (f"; {why}" if why else ""))
        return fallback(message, run, stat, white, _info(model, data, settings, sigma, noise_source, run, use_linear,
                                                         propagation, params))
    if not stat["inside"]:
        nis_mean, nis_band = cons.format_nis(stat)
        msg = (f"mean NIS {nis_mean} is outside its 95 % band {nis_band} "
               f"(expected {m}): the filter is inconsistent with the record; intervals are "
               f"{'too narrow by about ' + format(math.sqrt(stat['ratio']), '.3g') + 'x' if stat['ratio'] > 1 else 'conservative'}")
        notes.append(msg)
        warnings.warn(f"{source}: {msg}", InconsistentFilterWarning, stacklevel=2)

    timing = _timing(measured, data) if keyphasor_timing and data.phase_known else None
    prior_std = np.sqrt(np.diag(p0)[model.parameter_index])
    estimates = _estimates_from(model, run["mean_final"], run["cov_final"], prior_std, data, wanted, stiffness_note,
                                notes, source, timing)
    estimates.update(_couple_estimates_of(model, run, p0, data, timing, couple_why, notes, source))
    if ls is not None:
        ls.phase_parts = _phase_parts(ls.phase, ls.phase_std, timing, data.omega) if ls.phase_known else None
        if ls.couple is not None and ls.phase_known:
            ls.couple_phase_parts = _phase_parts(ls.couple_phase, ls.couple_phase_std, timing, data.omega)
    info = _info(model, data, settings, sigma, noise_source, run, use_linear, propagation, params)
    info["synthetic"] = synthetic_text(measured)  # how a synthetic recording was made, else None
    info["stiffness_check"] = check
    info["blocks_model"] = blocks_note
    info["model_settings"] = setup.sources
    info["blocks_in_record"] = bool(blocks)
    info["keyphasor_timing"] = timing.to_dict() if timing is not None else None
    info["notes"] = _unique(info_notes)
    info["harmonic_correction"] = {k: v for k, v in correction.items() if k != "note"} if correction else None
    return Identification(estimates=estimates, parameter_names=model.parameter_names,
                          parameter_mean=run["mean_final"], parameter_cov=run["cov_final"], time=data.time[run["rows"]],
                          history_mean=run["mean"], history_cov=run["cov"], innovations=run["innov"],
                          innovation_cov=run["s"], nis=nis, channels=data.channels, consistency=stat,
                          whiteness=white, baseline=ls, info=info, warnings=_unique(notes),
                          sample_time=data.time)


#: parameter-history rows kept by default (evenly thinned beyond): the memory does not grow with the record
HISTORY_ROWS = 20_000
#: the unbalance prior is at most this many times the least-squares magnitude (plus ten of its std): a
#: parameter file's guess far above this rotor's unbalance would start sigma points far outside its orbit
PRIOR_LS_CEILING = 30.0


def scaled_unbalance_prior(u_std: float, ls) -> float:
    """The unbalance prior std [kg m] scaled to the rotor from the least-squares answer ``ls``: at least 3|u_LS|
    (the answer well inside the prior), at most 30|u_LS| + 10 σ_LS (a parameter file's guess for another
    rotor, e.g. the paper's e_r on a 200 kg rotor, does not set it); ``u_std`` (10 m_r e_r of the file) in
    between."""
    return float(min(max(u_std, 3.0 * ls.magnitude), PRIOR_LS_CEILING * ls.magnitude + 10.0 * ls.magnitude_std))


class _Fallback:
    """What ``identify`` returns when the filter diverged: the least-squares 1X answer, labelled, or (without
    one: fewer than 2 revolutions) the FilterDivergenceError with the reason."""

    def __init__(self, ls, data, wanted, baseline, revolutions, params, sigma, blocks, rotor_params, info_notes,
                 notes, measured, keyphasor_timing):
        self.__dict__.update(ls=ls, data=data, wanted=wanted, baseline=baseline, revolutions=revolutions,
                             params=params, sigma=sigma, blocks=blocks, rotor_params=rotor_params,
                             info_notes=info_notes, notes=notes, measured=measured, timing=keyphasor_timing)

    def __call__(self, reason, run, stat, white, info):
        ls = self.ls
        if ls is None and self.revolutions >= 2.0:  # asked for without one (baseline=False): made now
            ls = least_squares_unbalance(self.data, self.params, self.sigma, blocks=self.blocks)
            ls.mass = self.rotor_params.rotor.mass
        if ls is None:
            raise FilterDivergenceError(f"{reason}; no estimate is returned (no least-squares answer either: the "
                                        f"window holds {self.revolutions:.2g} revolutions, it needs 2)")
        timing = _timing(self.measured, self.data) if self.timing and self.data.phase_known else None
        ls.phase_parts = _phase_parts(ls.phase, ls.phase_std, timing, self.data.omega) if ls.phase_known else None
        warnings.warn(f"{reason}; returning the least-squares 1X answer instead", FilterDivergedWarning, stacklevel=3)
        info = dict(info)
        info["notes"] = _unique(self.info_notes)
        info["keyphasor_timing"] = timing.to_dict() if timing is not None else None
        return least_squares_identification(ls, self.data, reason=reason, run=run, stat=stat, white=white, info=info,
                                            wanted=self.wanted, notes=_unique(self.notes))


def _info_without_run(model, data, settings, sigma, noise_source, use_linear, params) -> dict:
    """:func:`_info` of a run that stopped before its end (no final state, no timing)."""
    dummy = {"filter": {"name": "linear KF" if use_linear else "UKF"}, "timing": {},
             "final_state": np.full(model.n, np.nan)}
    return _info(model, data, settings, sigma, noise_source, dummy, use_linear, "kernel", params)


def _unique(items) -> list:
    seen, out = set(), []
    for s in items:
        if s not in seen:
            seen.add(s)
            out.append(s)
    return out


def _history_rows(n: int, history) -> np.ndarray:
    if history == "full":
        return np.arange(n)
    rows = HISTORY_ROWS if history == "auto" else int(history)
    if isinstance(history, str) and history != "auto":
        raise ParameterError(f"history {history!r}: choose auto, full or a row count")
    if rows < 2:
        raise ParameterError(f"history {history!r}: keep at least 2 rows")
    if n <= rows:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, rows)).astype(np.int64))


def _harmonic_correction(run, data, params, sigma, ls) -> dict:
    """Move the tangent filter's unbalance to the nonlinear law's 1X response (a describing-function
    correction), in place.

    The tangent filter's 1X influence coefficients are those of the magnet law's tangent; the nonlinear
    law at the record's own vibration amplitude has slightly different ones (the third-order terms of the
    magnet force: ~0.1 % of stiffness at 10 µm in a 250 µm gap).  Both are applied to the same measured 1X
    vectors by weighted least squares (:mod:`amb_validate.ident.baseline`: the nonlinear ones from
    simulations of the full model at the estimated size, as a balancer's trial weight); their difference
    δu = u_nonlinear − u_tangent is the tangent's bias and is added to the filter's estimate (its history
    too).  δu is deterministic given the model: the covariance is the filter's."""
    from amb_validate.ident.baseline import _solve, influence_of_matrix, measured_phasors

    if ls is None or ls.method != "simulation":
        ls = least_squares_unbalance(data, params, sigma, blocks=False, method="simulation")
    x, comp_std = measured_phasors(data, sigma)
    c_tan = influence_of_matrix(run["state_matrix"], params, data.omega, data.channel_index)
    u_tan = _solve(x, comp_std, c_tan)[0]
    delta = np.asarray(ls.u, dtype=float) - u_tan
    run["mean_final"][:2] += delta
    run["mean"][:, :2] += delta
    rel = float(np.hypot(*delta) / max(np.hypot(*run["mean_final"][:2]), 1e-300))
    return {"delta_u_kg_m": delta.tolist(), "relative": rel,
            "note": (f"the tangent filter's unbalance was moved to the nonlinear law's 1X response (describing-function "
                     f"correction from simulated influence coefficients): |δu| = {100 * rel:.3g} % of |u|")}


def _baseline(baseline, revolutions, data, params, sigma, blocks, notes):
    if not baseline:
        return None
    if revolutions < 2.0:
        notes.append(f"no least-squares baseline: the window holds {revolutions:.2g} revolutions (it needs 2)")
        return None
    return least_squares_unbalance(data, params, sigma, blocks=blocks)


def _timing(measured, data):
    """The keyphasor's timing over the window (None without the keyphasor's events in the record)."""
    from amb_validate.metrics.phase import record_timing, window_timing

    timing = record_timing(measured)
    if timing is None:
        return None
    events = np.asarray(measured["keyphasor_event_time"].values, dtype=float)
    return window_timing(timing, float(data.time[0]), float(data.time[-1]), events)


def _phase_parts(value, std, timing, omega) -> dict:
    from amb_validate.metrics.phase import phase_interval

    return phase_interval(value, std, timing, omega)


def _resolve_model(measured, params, options, blocks, notes, allow_outside_ranges=False):
    """(Params, blocks, ModelSetup): the caller's settings over the rig file's ``[model]`` over the recording's
    own (:func:`amb_validate.records.model_setup`, the one precedence of every command)."""
    from amb_validate.model.params import load_params
    from amb_validate.records import model_setup

    if params is not None and not isinstance(params, (str, Path, Params)):
        raise ParameterError(f"params must be a Params, a parameter file or None, got {type(params).__name__}")
    if isinstance(options, ModelOptions):
        if not isinstance(params, Params):
            params = load_params(params, allow_outside_ranges=allow_outside_ranges)
        params, options = params.replace(options=options), None
    setup = model_setup(measured, params=params, model_options=dict(options or {}), blocks=blocks,
                        purpose="identification", allow_outside_ranges=allow_outside_ranges)
    notes.extend(setup.notes)
    return setup.params, setup.blocks, setup


# ---------------------------------------------------------------------------------------------------


def _estimates(estimate) -> tuple:
    if isinstance(estimate, str):
        estimate = [e.strip() for e in estimate.split(",") if e.strip()]
    return tuple(estimate)


def _noise(noise, data):
    m = len(data.channels)
    if noise is None:
        return noise_floor(data.z, data.sample_rate, shaft_hz=data.omega / (2 * math.pi), source=data.source), \
            FLOOR_SOURCE
    sigma = np.broadcast_to(np.asarray(noise, dtype=float), (m,)).astype(float)
    if not np.all(np.isfinite(sigma) & (sigma > 0)):
        raise ParameterError(f"noise must be positive [m], got {noise!r}")
    return sigma, "given"


def _continuous_noise(model, p0, settings: Settings) -> np.ndarray:
    """Process-noise intensity Q_c (per second): parameter random walks and the rotor force noise."""
    qc = np.zeros((model.n, model.n))
    for i in model.parameter_index:
        qc[i, i] = (settings.parameter_drift * math.sqrt(p0[i, i])) ** 2
    # one-sided amplitude density A [N/√Hz] -> two-sided intensity A²/2 [N² s], on ẋ_o and ẏ_o
    q_force = 0.5 * settings.force_noise**2 / model.params.rotor.mass**2
    qc[4, 4] = qc[5, 5] = q_force
    return qc


def _progress_bar(total, progress):
    """The filter's bar on stderr (the project's tqdm style, as ``simulate``): shown once the run has taken
    2 s; ``progress`` None: only when stderr is a terminal."""
    from tqdm import tqdm

    disable = None if progress is None else (not progress)
    return tqdm(total=total, desc="identify", unit="step", file=sys.stderr, disable=disable, leave=False,
                mininterval=0.5, delay=2.0)


class _Recorder:
    """What a run keeps: parameter mean and covariance at the rows ``keep``; innovations, their std,
    NIS and whitened innovations at every step (m numbers each: the memory is bounded by the window)."""

    def __init__(self, n, keep, idx, m):
        self.keep = keep
        self.slot = np.full(n, -1, dtype=np.int64)
        self.slot[keep] = np.arange(keep.size)
        self.idx = idx
        p = idx.size
        self.mean, self.cov = np.zeros((keep.size, p)), np.zeros((keep.size, p, p))
        self.innov, self.s_diag = np.zeros((n, m)), np.zeros((n, m))
        self.nis, self.white = np.zeros(n), np.zeros((n, m))

    def store(self, k, x, pk, y, s, source, t, white=None):
        """Step k: x, pk the state and covariance (only read at kept rows when ``white`` is given), y and s
        the innovation and its covariance, ``white`` the whitened innovation if the filter has it."""
        e = white
        if e is None:
            try:
                e = np.linalg.solve(np.linalg.cholesky(s), y)
            except np.linalg.LinAlgError:
                e = np.full(y.shape, np.nan)
        nis = float(e @ e)
        if not math.isfinite(nis) or (white is None and not np.all(np.isfinite(x))):
            raise FilterDivergenceError(f"{source}: the filter's state became non-finite (or its innovation covariance "
                                        f"lost positive definiteness) at sample {k} (t = {t:.6g} s); no estimate "
                                        "is returned")
        self.innov[k], self.s_diag[k] = y, np.diagonal(s)
        self.white[k], self.nis[k] = e, nis
        j = self.slot[k]
        if j >= 0:
            self.mean[j], self.cov[j] = x[self.idx], pk[self.idx][:, self.idx]

    def result(self, x, pk):
        return {"mean": self.mean, "cov": self.cov, "innov": self.innov, "s": self.s_diag, "nis": self.nis,
                "white": self.white, "rows": self.keep, "mean_final": x[self.idx].copy(),
                "cov_final": pk[np.ix_(self.idx, self.idx)].copy()}


def _run_ukf(model, data, x0, p0, q, r, settings, progress, propagation, keep):
    prop = KernelPropagator(model) if propagation == "kernel" else PythonPropagator(model)
    scale = np.sqrt(np.diag(p0))
    f = KernelUKF(model.n, model.H, scale, prop, alpha=settings.alpha, beta=settings.beta, kappa=settings.kappa,
                  cholesky_first=_CHOLESKY_FIRST)
    f.set_state(x0, p0, q)
    rec = _Recorder(data.n, keep, model.parameter_index, len(data.channels))
    tk = data.kernel_time
    projected, first_projection = 0, None
    start = _time.perf_counter()
    with _progress_bar(data.n, progress) as bar:
        for k in range(data.n):
            try:
                if k == 0:
                    y, s = f.measure(data.z[0], r)
                else:
                    y, s = f.step(float(tk[k - 1]), float(tk[k]), data.z[k], r)
            except FilterDivergenceError as exc:
                raise FilterDivergenceError(f"{data.source}: at sample {k} (t = {data.time[k]:.6g} s): {exc}") from None
            if model.blocks:
                x_new, n_proj = model.project_blocks(f.mean, float(tk[k]))
                if n_proj:
                    f.x = x_new / f.scale
                    projected += n_proj
                    first_projection = first_projection if first_projection is not None else float(data.time[k])
            kept = rec.slot[k] >= 0
            rec.store(k, f.mean if kept else f.x, f.covariance if kept else None, y, s, data.source,
                      float(data.time[k]), white=f.white)
            if k % 50 == 0:
                bar.update(min(50, data.n - bar.n))
        bar.update(data.n - bar.n)
    out = rec.result(f.mean, f.covariance)
    out["wall"] = _time.perf_counter() - start
    out["final_state"] = f.mean
    out["filter"] = {"name": f"UKF (filterpy UnscentedKalmanFilter, Merwe α={settings.alpha:g} β={settings.beta:g} "
                             f"κ={settings.kappa:g}, {2 * model.n + 1} sigma points)",
                     "sigma_points": 2 * model.n + 1, "clipped_eigenvalues": f.sqrt.clipped,
                     "sigma_points_carried": f.skipped,
                     "clipped_sigma_points": getattr(prop, "clipped", 0),
                     "projected_blocks": projected, "first_projection_s": first_projection,
                     "first_clip": getattr(prop, "first_clip", None),
                     "propagation": propagation}
    out["timing"] = {"steps": data.n - 1, "propagations": prop.propagations, "kernel_calls": prop.calls,
                     "integrator_steps": prop.integrator_steps, "wall_time": out["wall"]}
    return out


def _run_linear(model, data, x0, p0, qc, r, dt, progress, keep, tangent=False):
    kf = LinearKF(model, dt, qc, linearised=tangent)
    phi = data.shaft_angle
    kf.set_state(x0, p0, float(phi[0]))
    rec = _Recorder(data.n, keep, model.parameter_index, len(data.channels))
    start = _time.perf_counter()
    with _progress_bar(data.n, progress) as bar:
        x = pk = None
        for k in range(data.n):
            y, s = kf.measure(data.z[0], r) if k == 0 else kf.step(data.z[k], r)
            if rec.slot[k] >= 0:
                x, pk = kf.physical(float(phi[k]))
            rec.store(k, x, pk, y, s, data.source, float(data.time[k]), white=kf.white)
            if k % 500 == 0:
                bar.update(min(500, data.n - bar.n))
        bar.update(data.n - bar.n)
    x, pk = kf.physical(float(phi[-1]))
    out = rec.result(x, pk)
    out["wall"] = _time.perf_counter() - start
    out["final_state"] = x
    out["state_matrix"] = kf.a_ss
    name = ("linear KF on the tangent of the nonlinear law at its equilibrium (rotating unbalance phasor)" if tangent
            else "linear KF (exact discretisation, rotating unbalance phasor)")
    out["filter"] = {"name": name, "sigma_points": 0,
                     "clipped_eigenvalues": 0, "propagation": "matrix exponential"}
    out["timing"] = {"steps": data.n - 1, "propagations": 0, "kernel_calls": 0, "integrator_steps": 0,
                     "wall_time": out["wall"]}
    return out


def _stiffness_check(params, data, sigma, settings, ls, blocks, rtol, atol, pinned) -> dict:
    """The local information on ln K_s this record can hold (run before ln K_s goes into the filter)."""
    from amb_validate.ident.observability import record_stiffness_information

    model = FilterModel(params, omega=data.omega, blocks=blocks, estimate=("unbalance",),
                        channel_index=data.channel_index, rtol=rtol, atol=atol, pinned_blocks=pinned)
    x0, _p0 = prior(model, data, sigma, dataclasses.replace(settings, alpha=ALPHA_UNBALANCE))
    if ls is not None:
        u = np.asarray(ls.u, dtype=float)
    else:
        ue = params.rotor.mass * params.rotor.unbalance_eccentricity
        u = np.array([ue * math.cos(params.rotor.unbalance_phase), ue * math.sin(params.rotor.unbalance_phase)])
    # the joint filter's sigma points reach c σ₀ in ln K_s, c = α sqrt(n + κ) with n the joint dimension
    reach = settings.alpha * math.sqrt(model.n + 1 + settings.kappa) * settings.log_stiffness_prior[1]
    with numba_threads(None):
        return record_stiffness_information(model, x0[: model.n_model], u, data.kernel_time, sigma,
                                            prior_std=settings.log_stiffness_prior[1],
                                            tolerance=(min(rtol, 1e-8), min(atol, 1e-12)), prior_extent=reach)


def _estimates_from(model, mean, cov, prior_std, data, wanted, stiffness_note, notes, source, timing=None) -> dict:
    post_std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    ratio = post_std / prior_std
    mass = model.unbalance_mass
    u = mean[:2]
    cu = cov[:2, :2]
    mag = float(math.hypot(*u))
    g_mag = u / max(mag, 1e-300)
    mag_std = float(math.sqrt(max(g_mag @ cu @ g_mag, 0.0)))
    u_ok = bool(np.all(ratio[:2] <= IDENTIFIABLE_RATIO))
    u_prior, u_post = float(prior_std[0]), float(np.max(post_std[:2]))
    out = {}
    note = "" if u_ok else (f"posterior std {u_post:.3g} kg m is {u_post / u_prior:.3g} of the prior {u_prior:.3g} "
                            f"kg m (identified needs <= {IDENTIFIABLE_RATIO:g})")
    if u_ok:
        lo, hi = max(mag - Z95 * mag_std, 0.0), mag + Z95 * mag_std
        out["unbalance"] = Estimate("unbalance", "kg m", mag, mag_std, (lo, hi), True, u_prior, u_post)
        out["unbalance_eccentricity"] = Estimate("unbalance_eccentricity", "m", mag / mass, mag_std / mass,
                                                 (lo / mass, hi / mass), True, u_prior / mass, u_post / mass)
    else:
        for name, unit, k in (("unbalance", "kg m", 1.0), ("unbalance_eccentricity", "m", 1.0 / mass)):
            out[name] = Estimate(name, unit, None, None, None, False, u_prior * k, u_post * k, note)
        notes.append(f"unbalance not identifiable: {note}")
        warnings.warn(f"{source}: unbalance not identifiable: {note}", NotIdentifiableWarning, stacklevel=3)
    # phase: defined with a keyphasor and an unbalance clearly away from zero
    g_ph = np.array([-u[1], u[0]]) / max(mag**2, 1e-300)
    ph_std = float(math.sqrt(max(g_ph @ cu @ g_ph, 0.0)))
    if not data.phase_known:
        why = data.phase_note or "the record has no keyphasor (no rotor_angle)"
        out["unbalance_phase"] = Estimate("unbalance_phase", "rad", None, None, None, False, math.nan, ph_std,
                                          f"undefined: {why}")
    elif not u_ok or mag < 3.0 * mag_std:
        out["unbalance_phase"] = Estimate("unbalance_phase", "rad", None, None, None, False, math.nan, ph_std,
                                          "undefined: the unbalance is not resolved from zero")
    else:
        from amb_validate.metrics.phase import wrap_positive

        beta = wrap_positive(math.atan2(u[1], u[0]))  # [0, 2π): the package's convention (metrics/phase.py)
        parts = _phase_parts(beta, ph_std, timing, data.omega)
        note = ""
        if timing is not None and (parts["timing_std"] > 0 or parts["timing_bound"] > 0):
            note = (f"keyphasor timing in the interval: ±{math.degrees(parts['timing_bound']):.3g}° systematic"
                    + (" (step edges: their rounding's mean over the window)" if parts["timing_bound"] else "")
                    + f", {math.degrees(parts['timing_std']):.2g}° random")
        out["unbalance_phase"] = Estimate("unbalance_phase", "rad", beta, ph_std, (parts["low"], parts["high"]), True,
                                          math.nan, ph_std, note, parts=parts)
    if "contact_stiffness" in wanted:
        out["contact_stiffness"] = _stiffness_estimate(model, mean, post_std, prior_std, ratio, stiffness_note, notes,
                                                       source)
    return out


def _stiffness_estimate(model, mean, post_std, prior_std, ratio, stiffness_note, notes, source) -> Estimate:
    if model.i_log_stiffness is None:
        e = Estimate("contact_stiffness", "N/m^(10/9)", None, None, None, False, math.nan, math.nan,
                     stiffness_note or "not estimated")
    else:
        j = list(model.parameter_index).index(model.i_log_stiffness)
        lnk, s, s0 = float(mean[j]), float(post_std[j]), float(prior_std[j])
        if ratio[j] <= IDENTIFIABLE_RATIO:
            return Estimate("contact_stiffness", "N/m^(10/9)", math.exp(lnk), s,
                            (math.exp(lnk - Z95 * s), math.exp(lnk + Z95 * s)), True, s0, s)
        note = (f"posterior std of ln K_s {s:.3g} is {ratio[j]:.3g} of the prior {s0:.3g} (identified needs "
                f"<= {IDENTIFIABLE_RATIO:g}): the record carries too little information on it")
        e = Estimate("contact_stiffness", "N/m^(10/9)", None, None, None, False, s0, s, note)
    notes.append(f"contact stiffness not identifiable: {e.note}")
    warnings.warn(f"{source}: contact stiffness not identifiable: {e.note}", NotIdentifiableWarning, stacklevel=3)
    return e


def _info(model, data, settings, sigma, noise_source, run, use_linear, propagation, params) -> dict:
    return {
        "source": data.source,
        "filter_name": run["filter"]["name"],
        "filter": run["filter"],
        "method": "linear" if use_linear else "ukf",
        "timing": run["timing"],
        "amb_force_law": params.options.amb_force_law,
        "options": {k: getattr(params.options, k) for k in params.options.__dataclass_fields__},
        "params_file": params.source_file,
        "blocks": bool(model.blocks),
        "estimated": list(model.estimate),
        "rotor_mass": params.rotor.mass,
        "filter_rotor_mass": model.params.rotor.mass,
        "sample_rate": data.sample_rate,
        "speed_rpm": data.omega * 30.0 / math.pi,
        "phase_known": data.phase_known,
        "phase_convention": "unbalance angle from the keyphasor mark in the direction of rotation, [0, 2 pi)",
        "phase_residual_rad": data.phase_residual,
        "t_offset_s": data.t_offset,
        "window_s": [float(data.time[0]), float(data.time[-1])],
        "channels": list(data.channels),
        "noise_m": [float(s) for s in sigma],
        "noise_source": noise_source,
        "settings": {k: getattr(settings, k) for k in settings.__dataclass_fields__},
        "state_names": model.state_names(),
        "final_state": [float(v) for v in run["final_state"]],
    }


# --- the couple unbalance (issue 25), kept apart from the static path ---------------------------------


def _couple_request(estimate, data, notes, source) -> tuple[tuple, str | None]:
    """``estimate`` without "couple" where the probes cannot tell it from the static unbalance (the fallback,
    warned and noted), and why (None when the couple is not asked for or is estimated)."""
    if "couple" not in estimate:
        return estimate, None
    ok, why = couple_possible(data.channels)
    if ok:
        return estimate, None
    notes.append(f"couple unbalance not identifiable: {why}")
    warnings.warn(f"{source}: couple unbalance not identifiable: {why}", NotIdentifiableWarning, stacklevel=3)
    return tuple(e for e in estimate if e != "couple"), why


def _couple_setup(baseline, revolutions, data, params, sigma, blocks, ls, settings, mass, u_given):
    """(least-squares answer, settings) with the couple: the four-unknown least squares in place of the static
    one, and the couple prior (ten times the file's unbalance as a pair at the bearing planes, at least three times
    the least-squares couple; the static prior widened likewise unless given)."""
    c_std = default_couple_std(params)
    if baseline and revolutions >= 2.0:
        ls = least_squares_static_couple(data, params, sigma, blocks=blocks, mass=mass)
        c_std = max(c_std, 3.0 * ls.couple_magnitude)
        if not u_given:
            settings = dataclasses.replace(settings, unbalance_prior_std=max(settings.unbalance_prior_std,
                                                                             3.0 * ls.magnitude))
    return ls, dataclasses.replace(settings, couple_prior_std=float(c_std))


def _couple_estimates_of(model, run, p0, data, timing, why, notes, source) -> dict:
    """The couple's estimates: from the filter's couple states, or not identifiable with ``why`` (the fallback);
    nothing when the couple was not asked for."""
    if model.i_couple is None:
        return {} if why is None else not_estimated(why)
    idx = list(model.parameter_index)
    j = idx.index(model.i_couple.start)
    i0 = model.i_couple.start
    out = couple_estimates(run["mean_final"][j:j + 2], run["cov_final"][j:j + 2, j:j + 2],
                           np.sqrt(np.diag(p0)[[i0, i0 + 1]]), data, timing, IDENTIFIABLE_RATIO, _phase_parts)
    if not out["couple_unbalance"].identifiable:
        note = out["couple_unbalance"].note
        notes.append(f"couple unbalance not identifiable: {note}")
        warnings.warn(f"{source}: couple unbalance not identifiable: {note}", NotIdentifiableWarning, stacklevel=3)
    return out


def identified_params(measured, params: Params, **kwargs) -> tuple[Params, Identification]:
    """``params`` with the unbalance (and, if identified, the contact stiffness) that :func:`identify`
    finds in ``measured``; keyword arguments go to :func:`identify`.  What ``compare --sim --identified``
    simulates with.

    Returns
    -------
    (Params, Identification)
    """
    ident = identify(measured, params, **kwargs)
    return params.with_identified(ident), ident
