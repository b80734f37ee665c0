"""Run-up and coast-down analysis (measured and simulated records alike): order tracking from the
keyphasor, slow-roll compensation, critical speeds with the API 684 amplification factor, the
waterfall and the shaft centreline.

Order tracking
--------------
Every point of the track is one whole revolution (or ``revolutions_per_point`` consecutive ones),
from one keyphasor mark (``rotor_angle`` = 0 mod 2π) to the next, as :func:`amb_validate.metrics.revolutions`
defines them.  Its order vectors come from a least-squares fit of ``mean + Σ_k Re(X_k e^{jkφ})`` over
its samples with the shaft angle φ itself as the variable (:func:`amb_validate.runup.tracking.track_orders`):
over a whole revolution the basis is orthogonal, so this is the DFT of that revolution in the angle
domain (synchronous sampling), and it stays exact while the speed changes within the revolution.
Phase convention of the package: ``x = A cos(kφ − θ)``, θ the lag [rad] behind the keyphasor mark.
The angle is the one smoothed through the keyphasor events, and each vector is the one at its point's
middle, the leak of the vectors' change within the point removed (:mod:`amb_validate.runup.tracking`:
the estimator ``calibrate`` uses too).  The speed of a point is its angle span over its time span.  The
``mean`` term of each point is the shaft centreline position.

Slow-roll compensation
----------------------
At a slow roll the dynamic response is negligible and the 1X (2X) vector is runout: mechanical and
electrical probe-track errors that turn with the shaft.  With ``slow_roll_rpm`` the vector of the
``slow_roll_revolutions`` points nearest that speed (their mean) is subtracted from every point,
order by order and probe by probe (``compensated_*`` variables).

Critical speeds (API 684)
-------------------------
Read per probe from the 1X curve sorted by speed (the compensated one when a slow roll is given):

* a resonance is a local maximum of the 1X amplitude, prominent by at least 10 % of the curve's
  largest amplitude (so that noise on a flat top does not make extra peaks); its speed is N_c;
* N_1 < N_c < N_2 are the speeds where the amplitude crosses 0.707 × peak on either side (linear
  interpolation between points); the amplification factor is **AF = N_c / (N_2 − N_1)** (API 684,
  half-power method).  When a half-power point lies outside the tracked range, AF is not reported;
* the phase gives a second reading of the critical speed: the speed where the 1X lag reaches the
  midpoint of its values at N_1 and N_2 (close to 90° past the in-phase lag in a one-mode response,
  where those are about 45° and 135°; within 1 % of ω_n for ζ ≤ 0.1), or, when the in-phase lag is
  known (see below), where the lag is exactly 90° past it; and the phase change across the band;
* without any 1X peak (a critically damped mode: the amplitude only rises towards the mass line) the
  phase is the only reading: the speed where the lag has grown by 90° past its "in phase with the
  unbalance" value.  That value is the lag at the lowest tracked speed by default (biased when the
  response there already lags, as with heavy damping), or, when the unbalance angle β from the
  keyphasor mark is known (``unbalance_angle_deg``; the simulator's ``unbalance_phase``, 0 by
  default), the exact one: −β for the x probes and 90° − β for the y probes (the unbalance force is
  ∝ (cos(φ+β), sin(φ+β))).  API 684 treats a mode with AF < 2.5 as critically damped.

The closed-form counterpart (eigenvalues: ζ, AF ≈ 1/(2ζ)) is
:func:`amb_validate.model.critical_speeds.mode_crossings`.

Waterfall
---------
Amplitude spectra (Hann, peak scaling of :func:`amb_validate.metrics.amplitude_spectrum`) of
``waterfall_lines`` segments of ``nperseg`` samples evenly spread over the record, each labelled with
its mean speed, up to ``max_order`` (default 5) × the top speed.

Modules
-------
``tracking`` (order tracking, slow roll), ``critical`` (critical speeds, API 684, the closed form),
``cascade`` (waterfalls, full-spectrum cascades), ``analysis`` (:func:`runup`, :class:`RunupResult`),
``files`` (:func:`runup_files`, :class:`RunupReport`, :func:`simulate_runup`).
"""

from __future__ import annotations

from amb_validate.report.runup import OUTPUT_FILES, REPORT_FILES
from amb_validate.runup.analysis import SCHEMA, RunupResult, runup
from amb_validate.runup.cascade import full_spectrum_cascade, waterfall
from amb_validate.runup.critical import (
    HALF_POWER,
    MIN_PROMINENCE,
    PHASE_MIN_FRACTION,
    closed_form_crossings,
    low_speed_lag,
    read_critical_speeds,
)
from amb_validate.runup.files import REPORT_SCHEMA, RunupReport, runup_files, simulate_runup, write_outputs
from amb_validate.runup.tracking import order_track, slow_roll_compensate, track_orders

__all__ = [
    "runup",
    "simulate_runup",
    "write_outputs",
    "runup_files",
    "closed_form_crossings",
    "RunupReport",
    "order_track",
    "track_orders",
    "slow_roll_compensate",
    "read_critical_speeds",
    "low_speed_lag",
    "waterfall",
    "full_spectrum_cascade",
    "RunupResult",
    "HALF_POWER",
    "MIN_PROMINENCE",
    "PHASE_MIN_FRACTION",
    "SCHEMA",
    "REPORT_SCHEMA",
    "REPORT_FILES",
    "OUTPUT_FILES",
]
