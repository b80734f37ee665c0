"""Critical speeds of a run-up: the reading of a 1X curve (API 684: peak, half-power band, amplification factor;
or the phase alone) and the in-phase reference lag live in :mod:`amb_validate.metrics.critical` (re-exported
here); this module adds the closed-form crossings of the linear model.
"""

from __future__ import annotations

from amb_validate.metrics.critical import (  # noqa: F401 (re-exported: the run-up's critical-speed reading)
    HALF_POWER,
    MIN_PROMINENCE,
    PHASE_MIN_FRACTION,
    low_speed_lag,
    read_critical_speeds,
)


def closed_form_crossings(params, speed_min_rpm: float, speed_max_rpm: float) -> dict:
    """The model's closed-form critical speeds over a run-up's tracked speeds (−20 % / +20 %): the
    undamped crossings |λ(Ω)| = Ω of its linear law (``pid_nonlinear`` linearised as ``pid``), with ζ,
    AF ≈ 1/(2ζ) and whirl (:func:`amb_validate.model.critical_speeds.mode_crossings`).

    Returns
    -------
    dict  ``law`` (the law used, in words), ``range_rpm`` [r/min], ``crossings`` (list of
        :meth:`ModeCrossing.to_dict`)
    """
    from amb_validate.model.critical_speeds import mode_crossings

    law = params.options.amb_force_law
    linear = params if law != "pid_nonlinear" else params.replace(options=params.options.replace(amb_force_law="pid"))
    lo, hi = max(0.8 * speed_min_rpm, 1.0), 1.2 * speed_max_rpm
    return {"law": linear.options.amb_force_law + (" (linearised pid_nonlinear)" if law == "pid_nonlinear" else ""),
            "range_rpm": [lo, hi],
            "crossings": [c.to_dict() for c in mode_crossings(linear, lo, hi)]}


def _closed_form_lines(closed: dict) -> list:
    lines = [f"closed form ({closed['law']}, eigenvalues, {closed['range_rpm'][0]:.0f}-{closed['range_rpm'][1]:.0f} r/min):"]
    if not closed["crossings"]:
        lines.append("  no mode meets the shaft speed in this range")
    for c in closed["crossings"]:
        lines.append(f"  {c['speed_rpm']:8.0f} r/min  {c['whirl']:<8} zeta {c['damping_ratio']:.3f}  "
                     f"AF ~ 1/(2 zeta) = {c['amplification_estimate']:.2f}"
                     + ("  (< 2.5: critically damped, API 684)" if c["amplification_estimate"] < 2.5 else ""))
    return lines
