"""Measured versus simulated: align two records, compute every metric on both, their differences, the
reduction with assault blocks, and a verdict against user tolerances.

Alignment (what :func:`compare` does before any metric)
------------------------------------------------------
1. **Common sample rate.**  When the records' sample rates differ (by more than 1e-9 relative), the
   faster one is resampled to the slower rate: ``scipy.signal.resample_poly`` (anti-aliased polyphase
   filter, ``padtype="line"``) when the ratio is a fraction with a denominator <= 1000, else an
   8th-order Butterworth low-pass at 0.4 x the new rate (zero phase, ``sosfiltfilt``) followed by
   linear interpolation.  ``rotor_angle`` is interpolated linearly (it is smooth).  Comparing a 1 MHz
   simulation with a 25 kHz measurement on the simulation's own grid would credit the simulation
   with peaks the DAQ cannot see.
2. **Steady-state window.**  The same time window ``(t0, t1)`` [s] is applied to every record's own
   time coordinate; by default ``t0 = settle`` (0.02 s) and ``t1`` = the end of the record.  0.02 s
   is enough only for the frequency-domain force laws (slowest closed-loop time constant 1.5 ms with
   ``stiffness_damping``); the PID laws' integral mode decays with ~0.14 s, so a simulation with
   ``pid``/``pid_nonlinear`` started from rest needs a run-in (:func:`simulate_matched` and
   :func:`compare_files` simulate 1 s first, ``run_in``) or a later window.
3. **Whole revolutions, 1X phase reference.**  Each record is cut to whole revolutions, from one
   keyphasor mark (``rotor_angle`` = 0 mod 2 pi, the shaft angle for a simulation) to a later one, and
   all records keep the same number of revolutions (the smallest available), so that window
   peak-to-peak values (which grow with the number of revolutions when amplitudes vary from cycle to
   cycle) are compared like for like and the traces overlay in phase when plotted from the window
   start.  Without ``rotor_angle`` revolutions are blocks of ``fs / f`` samples from the first sample
   in the window (``f`` from ``speed_rpm``), and 1X phases are not comparable (reported as NaN).

Differences (always *simulated relative to measured*)
-----------------------------------------------------
``ptp_rel``            S(p-p) over the window: ``sim / meas - 1`` per probe [-]
``ptp_rev_mean_rel``   mean of the per-revolution p-p: ``sim / meas - 1`` [-]
``smax_rel``           ISO 7919-1 S_max per plane: ``sim / meas - 1`` [-]
``amplitude_1x_rel``   1X amplitude (zero-to-peak): ``sim / meas - 1`` [-]
``phase_1x_error_rad`` 1X phase lag ``sim - meas`` wrapped to (-pi, pi] [rad]
``semi_major_rel``     1X ellipse semi-major axis per plane ``sim / meas - 1`` [-]
``semi_minor_rel``     1X ellipse semi-minor axis per plane ``sim / meas - 1`` [-]
``tilt_error_rad``     ellipse tilt ``sim - meas`` wrapped to (-pi/2, pi/2] (a tilt is an axis) [rad];
                       NaN (not compared) when either orbit has ``1 - b/a < 0.05`` (nearly round)
``mean_position_difference_m``
                       mean (static) position ``sim - meas`` [m]
``amplitude_2x_rel``   2X amplitude ``sim / meas - 1`` [-]
``broadband_rms_rel``  non-synchronous RMS (Welch PSD with every order line removed,
                       :func:`amb_validate.metrics.spectra.broadband_rms`) ``sim / meas - 1`` [-]: the
                       content impacts add between the orders (a noise-free simulation without impacts
                       reads about -100 %)
``lsd_db``             log-spectral distance [dB] between the Welch PSDs (both with the measured
                       record's default segment length, Hann, 50 % overlap):
                       ``sqrt(mean_f (10 log10(P_sim(f) / P_meas(f)))^2)`` over the band
                       ``[0.25 X, min(10 X, fs/2)]``, each PSD floored at ``-80 dB`` below the
                       larger of the two PSD maxima in the band (so bins where both spectra are at the
                       noise floor of a double-precision simulation do not dominate).  0 dB for identical
                       spectra; a uniform amplitude ratio ``a`` over bins above the floor gives
                       ``|20 log10 a|``.

Reductions (with two records per side)
--------------------------------------
With ``baseline_measured`` (and/or ``baseline_simulated``) = the record *without* assault blocks, the
reduction of a metric is ``1 - with / without`` per side, as in the paper, whose values for the
left-journal x-direction peak-to-peak are shown alongside (:data:`PAPER_PTP_REDUCTION`, quoted, never
adjusted).

Tolerances and verdict
----------------------
``tolerances`` maps keys of :data:`TOLERANCE_KEYS` to limits, e.g. ``{"ptp_rel": 0.1,
"phase_deg": 10}``.  Each check takes the largest absolute value over the selected channels and
passes when it is <= the limit; undefined values (the tilt of a round orbit) are listed as
``not_available`` and not counted, and a check with no defined value fails.  No tolerances: no
verdict (``Comparison.verdict is None``).
"""

from __future__ import annotations

import sys
import types

from amb_validate.compare.alignment import DEFAULT_SETTLE, SPEED_MISMATCH, SPEED_PROFILE_MISMATCH, resample
from amb_validate.compare.core import compare, reduction
from amb_validate.compare.differences import (LSD_BAND_ORDERS, LSD_FLOOR_DB, PAPER_PTP_REDUCTION, SPECTRUM_MAX_ORDER,
                                              TILT_MIN_ELLIPTICITY)
from amb_validate.compare.files import compare_files
from amb_validate.compare.result import SCHEMA, Comparison, _json_safe
from amb_validate.compare.verdict import TOLERANCE_KEYS

# The package is laid out by concept: ``alignment`` (layout checks, common rate, whole-revolution window,
# speed warnings), ``differences`` (metrics of each side, differences, LSD, reductions), ``verdict``
# (tolerance keys and checks), ``result`` (Comparison and its JSON/netCDF round trip), ``core``
# (compare()), ``files`` (compare_files(): what the command does with files).

__all__ = [
    "compare",
    "compare_files",
    "Comparison",
    "reduction",
    "resample",
    "TOLERANCE_KEYS",
    "PAPER_PTP_REDUCTION",
    "DEFAULT_SETTLE",
    "SCHEMA",
    "LSD_BAND_ORDERS",
    "LSD_FLOOR_DB",
    "SPECTRUM_MAX_ORDER",
    "TILT_MIN_ELLIPTICITY",
    "SPEED_MISMATCH",
    "SPEED_PROFILE_MISMATCH",
    "_json_safe",
]


class _CallableModule(types.ModuleType):
    """``amb_validate.compare`` names both this package and its function :func:`compare`: once the package is
    imported, Python binds the package attribute to the module, so ``amb_validate.compare(meas, sim)`` (the
    README's API) would fail the second time.  Calling the package calls the function."""

    def __call__(self, *args, **kwargs):
        return compare(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
