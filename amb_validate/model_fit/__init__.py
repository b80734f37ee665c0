"""Model calibration: fit the model's parameters to recordings of the rig (``amb-validate calibrate``).

Not :mod:`amb_validate.calibration`, which turns probe volts into metres (the sensor chain); this package
fits the *model* — PID gains, amplifier gain, the controller's delay and amplifier bandwidth, rotor mass
and inertias — to the 1X Bode of a run-up or coast-down, steady 1X responses and measured sensitivities,
by weighted least squares, with 95 % intervals, the correlation matrix and an identifiability verdict, and
writes the calibrated parameter file.  ``model_fit`` says what it does (fitting the model), and keeps clear
of ``tuning`` (designing a controller) and of the probe calibration.

By concept, lowest first: ``parameters`` (what can be fitted, its scale), ``data`` (recordings → points
with uncertainties), ``forward`` (the model's values, from the stability module's linear loop), ``fit``
(least squares, covariance, identifiability), ``params_file`` (the calibrated TOML), ``result``
(:class:`Calibration`), ``calibrate`` (:func:`calibrate`, :func:`calibrate_files`).  docs/calibration.md.
"""

from amb_validate.model_fit.calibrate import calibrate, calibrate_files
from amb_validate.model_fit.data import Observation, load_observation
from amb_validate.model_fit.parameters import FITTABLE, parse_fit
from amb_validate.model_fit.result import Calibration

__all__ = ["calibrate", "calibrate_files", "Calibration", "Observation", "load_observation", "FITTABLE", "parse_fit"]
