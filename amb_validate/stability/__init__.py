"""Stability and sensitivity of the linear rotor-bearing loop: ISO 14839-3 sensitivity and zones,
Campbell diagram, damping and log-dec against speed, API separation margins, mode shapes (issue 18).

``loop`` the linear loop (L, S, state space), ``modes`` eigenvalues against speed and mode shapes,
``zones`` the ISO 14839-2/-3 and API limits (package data ``iso14839.toml``), ``analysis`` the
:func:`stability` entry point and its result, ``forced`` the synchronous response to a static and couple
unbalance (the model's influence coefficients of balancing), ``measured`` the sensitivity measured on an
injection recording (H1/H2, coherence, bounds): the model's and the rig's sensitivity in one package.
"""

from amb_validate.stability.analysis import (
    DEFAULT_FREQUENCIES,
    StabilityResult,
    loop_margins,
    loop_responses,
    sensitivity_peaks,
    stability,
    stability_files,
)
from amb_validate.stability.forced import forced_response, influence_matrix
from amb_validate.stability.loop import LINEARISED_LAWS, LOOP_KEYS, LOOPS, LinearLoop, linear_loop
from amb_validate.stability.measured import (
    SensitivityEstimate,
    estimate_sensitivity,
    sensitivity_files,
    sensitivity_with_model,
)
from amb_validate.stability.zones import clearance_zone, sensitivity_zone

__all__ = ["stability", "stability_files", "StabilityResult", "loop_responses", "sensitivity_peaks", "loop_margins",
           "DEFAULT_FREQUENCIES", "LinearLoop", "linear_loop", "LINEARISED_LAWS", "LOOPS", "LOOP_KEYS",
           "sensitivity_zone", "clearance_zone", "forced_response", "influence_matrix", "SensitivityEstimate",
           "estimate_sensitivity", "sensitivity_files", "sensitivity_with_model"]
