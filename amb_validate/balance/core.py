""":func:`balance`: the corrections of a reference run, by measured influence coefficients (trial runs) and/or by
the model (the identified unbalance and the model's influence coefficients), with ISO 21940-11."""

from __future__ import annotations

import math
import warnings

import numpy as np

from amb_validate.balance import iso21940
from amb_validate.balance.influence import TRIAL_EFFECT_MIN, WeakTrialWarning, fit_influence
from amb_validate.balance.result import BalanceResult, correction_rows
from amb_validate.balance.vectors import STEADY_TOLERANCE, one_x
from amb_validate.balance.weights import PLANE_TOLERANCE, Weight, plane_label
from amb_validate.errors import InputError
from amb_validate.model.unbalance import Unbalance


def balance(reference, trials=(), *, model: bool = False, params=None, model_options=None, blocks: bool | None = None,
            planes=None, correction_radius: float | None = None, speeds_rpm=None, window=None,
            grade: float | None = None, holes: tuple[int, float] | None = None, identify_options=None,
            notes: list | None = None) -> BalanceResult:
    """Balance a rotor from a reference run (and trial runs).

    Parameters
    ----------
    reference : xarray.Dataset  the reference run (common data model, with ``rotor_angle`` from a keyphasor)
    trials : sequence of (Dataset, Weight)  each trial run with the one trial weight it carried (the others removed)
    model : bool  also (or, without trials, only) the model-based route
    params : Params, parameter file or None  the model (its rotor mass and bearing planes also serve ISO 21940-11)
    model_options : dict  option overrides;  blocks : the rig had assault blocks (None: what the recording says)
    planes : correction planes z [m] of the model route (default: the trial planes, else the centre of mass)
    correction_radius : radius of the correction masses [m] (default: the trial weights' radius)
    speeds_rpm : speeds [r/min] to take the 1X at (run-ups; default one steady run per record)
    window : (t0, t1) [s] of every record;  grade : an ISO 21940-11 grade to check [mm/s]
    holes : (N, first angle [rad]): split each correction onto two of N equally spaced positions
    identify_options : keyword arguments of :func:`amb_validate.ident.identify` (the model route)

    Returns
    -------
    BalanceResult

    Raises
    ------
    InputError  runs at different speeds without ``speeds_rpm``, a run without a keyphasor, a singular design, a
        trial weight count that does not match, nothing to do
    """
    from amb_validate.records import matched_model

    notes = notes if notes is not None else []
    warns: list[str] = []
    trials = list(trials)
    if not trials and not model:
        raise InputError("nothing to balance with: give trial runs (--trial TRIAL --trial-weight G:MM:DEG[:PLANE]) "
                         "or use the model (--model)")
    for k, (_, w) in enumerate(trials):
        if not isinstance(w, Weight):
            raise InputError(f"trial run {k + 1}: its trial weight must be a Weight, got {type(w).__name__}")
    params, blocks, _used = matched_model(reference, params, model_options, blocks, notes, purpose="model")
    ref = one_x(reference, speeds_rpm=speeds_rpm, window=window, role="REFERENCE")
    runs = [one_x(ds, speeds_rpm=speeds_rpm, window=window, role=f"--trial {k + 1}") for k, (ds, _) in enumerate(trials)]
    _check_same_setup(ref, runs, speeds_rpm)
    weights = [w for _, w in trials]
    radius = _radius(correction_radius, weights)

    routes, fit, mfit = {}, None, None
    if trials:
        fit = fit_influence(ref.flat, ref.full_cov(), np.array([r.flat for r in runs]),
                            [r.full_cov() for r in runs], weights)
        for k, effect in enumerate(fit.trial_effect):
            if effect < TRIAL_EFFECT_MIN:
                msg = (f"--trial {k + 1} ({runs[k].source}): the trial weight {weights[k]} changed the 1X response by "
                       f"only {effect:.2g} times its noise: its influence coefficients, and the correction, are mostly "
                       f"noise (use a trial weight that changes the 1X by at least {TRIAL_EFFECT_MIN:g} times it)")
                warns.append(msg)
                warnings.warn(msg, WeakTrialWarning, stacklevel=2)
        routes["influence"] = correction_rows(fit.planes, fit.correction, fit.correction_cov, radius, "influence",
                                              holes=holes)
    if model:
        mfit = _model_route(reference, ref, params, blocks, planes, fit, identify_options, window, notes)
        routes["model"] = correction_rows(mfit.planes, mfit.correction, mfit.correction_cov, radius, "model",
                                          kp_std=mfit.kp_std, kp_bound=mfit.kp_bound, holes=holes)
        if abs(mfit.remaining.static) > 0.1 * abs(mfit.unbalance.static) or \
                (mfit.couple_estimated and abs(mfit.remaining.couple) > 0.1 * abs(mfit.unbalance.couple)
                 and abs(mfit.unbalance.couple) > 3 * math.sqrt(mfit.unbalance_cov[2, 2] + mfit.unbalance_cov[3, 3])):
            notes.append(f"model route: the correction planes ({', '.join(plane_label(z) for z in mfit.planes)}) cannot "
                         f"remove all of the identified unbalance: {abs(mfit.remaining.static) * 1e6:.4g} g mm static and "
                         f"{abs(mfit.remaining.couple) * 1e9:.4g} g mm² couple remain (a couple needs two planes: "
                         "--planes z1,z2)")
    if mfit is not None:
        notes.append(_trial_suggestion(mfit, ref, radius))
    primary = "influence" if fit is not None else "model"
    comparison = None
    if fit is not None and mfit is not None:
        from amb_validate.balance.model_route import compare_influence, plane_influence

        a_model = plane_influence(mfit.unit_response, fit.planes)
        comparison = compare_influence(a_model, fit.influence, fit.influence_std, ref.labels(), fit.planes)
        comparison["note"] = ("the model's influence coefficients at the trial planes against the measured ones: a "
                              "validation of the model that does not depend on the unknown unbalance")
    iso = _quality(primary, fit, mfit, params, ref, grade, blocks)
    result = BalanceResult(corrections=routes[primary], routes=routes, reference=ref, trials=list(zip(runs, weights)),
                           influence=fit, model=mfit, iso21940=iso, comparison=comparison, radius=radius,
                           rotor_mass=params.rotor.mass, notes=notes, warnings=warns,
                           options={"speeds_rpm": None if speeds_rpm is None else [float(s) for s in speeds_rpm],
                                    "window": window, "blocks": blocks, "model": bool(model),
                                    "planes": None if planes is None else [float(z) for z in planes],
                                    "correction_radius_m": radius, "grade": grade,
                                    "holes": None if holes is None else [int(holes[0]), math.degrees(holes[1])],
                                    "amb_force_law": params.options.amb_force_law,
                                    "params_file": params.source_file})
    return result


def _check_same_setup(ref, runs, speeds_rpm) -> None:
    for k, r in enumerate(runs):
        if r.channels != ref.channels:
            raise InputError(f"--trial {k + 1} ({r.source}) has the channels {', '.join(r.channels)}, REFERENCE "
                             f"({ref.source}) {', '.join(ref.channels)}: influence coefficients need the same probes")
        if speeds_rpm is None:
            a, b = float(ref.speeds_rpm[0]), float(r.speeds_rpm[0])
            if abs(a - b) > STEADY_TOLERANCE * a:
                raise InputError(f"REFERENCE ({ref.source}) runs at {a:.6g} r/min, --trial {k + 1} ({r.source}) at "
                                 f"{b:.6g} r/min: influence coefficients need the runs at one speed (within "
                                 f"{100 * STEADY_TOLERANCE:g} %); give --speeds RPM[,RPM...] to take the 1X of every "
                                 "run at the same speeds (run-ups)")


def _radius(correction_radius, weights) -> float:
    if correction_radius is not None:
        r = float(correction_radius)
        if not (math.isfinite(r) and r > 0):
            raise InputError(f"--correction-radius {1e3 * r:g} mm: must be a positive radius")
        return r
    radii = sorted({round(w.radius, 12) for w in weights})
    if len(radii) == 1:
        return radii[0]
    if not radii:
        raise InputError("the correction needs a radius: give --correction-radius MM (where the correction masses go)")
    raise InputError(f"the trial weights sit at different radii ({', '.join(f'{1e3 * r:g}' for r in radii)} mm): give "
                     "--correction-radius MM for the correction masses")


def _model_route(record, ref, params, blocks, planes, fit, identify_options, window, notes):
    from amb_validate.balance.model_route import model_correction
    from amb_validate.ident import identify
    from amb_validate.ident.couple import couple_possible

    if ref.speeds_rpm.size != 1:
        raise InputError("--model identifies the unbalance of one steady reference run: it takes no --speeds with "
                         "more than one speed (use the influence-coefficient route for run-ups)")
    if planes is None:
        planes = list(fit.planes) if fit is not None else [0.0]
    planes = [float(z) for z in planes]
    for i in range(len(planes)):
        for j in range(i + 1, len(planes)):
            if abs(planes[i] - planes[j]) <= PLANE_TOLERANCE:
                raise InputError(f"--planes: {plane_label(planes[i])} is given twice")
    possible, why = couple_possible(ref.channels)
    estimate = "unbalance,couple" if possible else "unbalance"
    if not possible:
        notes.append(f"model route: {why}")
    kwargs = {"estimate": estimate, "blocks": blocks, "window": window or ref.windows[0], "progress": False}
    kwargs.update(identify_options or {})
    ident = identify(record, params, **kwargs)
    notes.append(f"model route: identified {ident!r}")
    return model_correction(ident, params, speeds_rpm=ref.speeds_rpm, channel_index=ref.channel_index,
                            planes=planes, reference=ref.flat, std=ref.flat_std, blocks=blocks)


#: the 1X change a trial weight should make, as a fraction of the reference's (docs/balancing.md)
TRIAL_FRACTION = 0.3


def _trial_suggestion(mfit, ref, radius) -> str:
    """The trial mass per correction plane that the model expects to change the 1X by :data:`TRIAL_FRACTION` of the
    reference's (the norm over every probe and speed): m_t = 0.3 |R_0| / (|a_p| r)."""
    r0 = float(np.linalg.norm(ref.flat))
    parts = []
    for p, z in enumerate(mfit.planes):
        a = float(np.linalg.norm(mfit.influence[:, p]))
        if a > 0:
            parts.append(f"{1e3 * TRIAL_FRACTION * r0 / (a * radius):.3g} g in {plane_label(z)}")
    return (f"trial weights: the model expects {', '.join(parts)} at {1e3 * radius:g} mm to change the 1X by "
            f"{100 * TRIAL_FRACTION:g} % (a clear change, far above the noise and far from the probes' range)")


def _quality(primary, fit, mfit, params, ref, grade, blocks) -> dict:
    """ISO 21940-11 before (the unbalance as found) and after the correction (its 95 % residual bound).  The
    rotating mass is the rotor's, with the assault blocks when the rig has them (they turn with it, pinned)."""
    rotor = params.rotor
    mass = rotor.mass + (params.blocks.n_blocks * params.blocks.mass if blocks else 0.0)
    omega = float(np.max(ref.speeds_rpm)) * math.pi / 30.0
    tol = (-rotor.bearing_half_span, rotor.bearing_half_span)
    if primary == "influence":
        found = Unbalance.from_planes(zip(fit.planes, -fit.correction))
        cov, planes = fit.correction_cov, fit.planes
        remaining = Unbalance()
        how = ("the initial unbalance as the negative of the measured correction in its planes (what they can "
               "remove; a couple that one plane cannot hold is not seen)")
    else:
        found, cov, planes = mfit.unbalance, mfit.correction_cov, mfit.planes
        remaining = mfit.remaining
        how = "the identified static and couple unbalance"
    before = iso21940.quality(found, mass=mass, omega=omega, planes=tol, grade=grade, label="as found")
    bound = iso21940.residual_bound(cov, planes)
    after = iso21940.quality(Unbalance(abs(remaining.static) + abs(bound.static), abs(remaining.couple) + abs(bound.couple)),
                             mass=mass, omega=omega, planes=tol, grade=grade,
                             label="after the correction (95 % bound of its uncertainty, plus what its planes cannot remove)")
    return {"e_omega_mm_s": before["e_omega_mm_s"], "grade_met": before["grade_met"],
            "requested_grade": before.get("requested_grade"), "grade_ok": before.get("grade_ok"),
            "before": before, "after": after, "tolerance_planes": list(tol), "service_speed_rpm": omega * 30 / math.pi,
            "rotor_mass_kg": mass, "with_blocks": bool(blocks), "unbalance_as_found": how,
            "standard": "ISO 21940-11:2016 (formerly ISO 1940-1): tolerance planes = bearing planes, lever-rule "
                        "allocation within 30-70 %"}


__all__ = ["balance"]
