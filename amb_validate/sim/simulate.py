"""Simulation API: ``simulate``, ``simulate_matched``, ``simulate_batch`` and :class:`SimulationResult`.

The wrapper turns :class:`~amb_validate.model.params.Params` into the kernels' packed parameter
vector (:func:`pack_params`, layout documented once in :mod:`amb_validate.sim.kernels`) and option
codes (:func:`option_codes`), precomputes the bearing coefficients K(ω), C(ω), K_d(ω) with
``amb_validate.model.amb``, takes the initial state from ``amb_validate.model.contact.initial_state``,
runs the numba kernels in chunks of simulated time (a progress bar between chunks, never Python per
step) and raises :class:`~amb_validate.errors.SolverError` on failures.

Impossible physics is never returned as a result: before integrating, :func:`check_stability` refuses a
closed loop whose linearisation at the run's speed is unstable (:class:`~amb_validate.errors.UnstableModelError`),
and the kernels stop a run whose rotor leaves the touchdown-bearing clearance
(:class:`~amb_validate.errors.TouchdownError`) or whose block goes through its hole wall
(:class:`~amb_validate.errors.BlockPenetrationError`).

This module is the import facade of the simulation API; the code lives by concept (each module imports
only those above it in this list):

- :mod:`amb_validate.sim.kernel_args`  packed parameters, option codes, solver settings, tolerance vectors
- :mod:`amb_validate.sim.checks`  speed and sample times resolved, stability and start checks, kernel
  status codes turned into errors
- :mod:`amb_validate.sim.block_model`  the block model a run integrates (hybrid, or the Hertz fallback)
- :mod:`amb_validate.sim.result`  :class:`SimulationResult`
- :mod:`amb_validate.sim.single`  :func:`simulate` (one run, in chunks of simulated time)
- :mod:`amb_validate.sim.matched`  :func:`simulate_matched` (a run at a measurement's speed and times)
- :mod:`amb_validate.sim.batch`  :func:`simulate_batch`, :class:`BatchResult`, :func:`advance_states`

A test that replaces a function with ``monkeypatch`` patches it in the module that calls it (e.g.
``amb_validate.sim.single._run_single``, ``amb_validate.sim.single.simulate`` as called by
``simulate_matched``): patching this facade reaches only the callers that look the name up here.
"""

from amb_validate.sim.kernel_args import (
    AXES,
    AXIS_NAMES,
    CHUNK_SECONDS,
    DEFAULT_ATOL,
    DEFAULT_MAX_STEPS,
    DEFAULT_RTOL,
    PLANES,
    SOLVERS,
    SolverSettings,
    TOLERANCE_SCALINGS,
    check_max_steps,
    check_tolerances,
    option_codes,
    pack_params,
    solver_settings,
    tolerance_vectors,
)
from amb_validate.sim.checks import (
    DEFAULT_SAMPLE_RATE,
    MAX_OUTPUT_SAMPLES,
    SPEED_DEPENDENT_LAWS,
    STABILITY_RTOL,
    check_sample_count,
    check_stability,
    check_stability_packed,
    check_start_inside_clearance,
    raise_for_status,
    sample_times,
)
from amb_validate.sim.block_model import (
    ADDED_MASS_LIMIT,
    BlockModelFallbackWarning,
    PIN_LOAD_MARGIN,
    effective_block_model,
)
from amb_validate.sim.result import (
    DEFAULT_OUTPUTS,
    OUTPUTS,
    SimulationResult,
)
from amb_validate.sim.single import (
    ImpactLogWarning,
    simulate,
)
from amb_validate.sim.matched import (
    DEFAULT_RUN_IN,
    MAX_RUN_IN,
    SPEED_FOLLOW_TOLERANCE,
    measured_speed_profile,
    measured_speed_rpm,
    simulate_matched,
)
from amb_validate.sim.batch import (
    BatchResult,
    advance_states,
    simulate_batch,
)

__all__ = [
    "AXES", "AXIS_NAMES", "CHUNK_SECONDS", "DEFAULT_ATOL", "DEFAULT_MAX_STEPS", "DEFAULT_RTOL", "PLANES",
    "SOLVERS", "SolverSettings", "TOLERANCE_SCALINGS", "check_max_steps", "check_tolerances", "option_codes",
    "pack_params", "solver_settings", "tolerance_vectors", "DEFAULT_SAMPLE_RATE", "MAX_OUTPUT_SAMPLES",
    "SPEED_DEPENDENT_LAWS", "STABILITY_RTOL", "check_sample_count", "check_stability",
    "check_stability_packed", "check_start_inside_clearance", "raise_for_status", "sample_times",
    "ADDED_MASS_LIMIT", "BlockModelFallbackWarning", "PIN_LOAD_MARGIN", "effective_block_model",
    "DEFAULT_OUTPUTS", "OUTPUTS", "SimulationResult", "ImpactLogWarning", "simulate", "DEFAULT_RUN_IN",
    "MAX_RUN_IN", "SPEED_FOLLOW_TOLERANCE", "measured_speed_profile", "measured_speed_rpm",
    "simulate_matched", "BatchResult", "advance_states", "simulate_batch",
]
