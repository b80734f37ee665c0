"""The couple unbalance beside the static one (issue 25): which records can tell them apart, the least-squares
1X answer with four unknowns, and the estimates the Kalman filter's couple states give.

A static unbalance S moves the rotor in its cylindrical mode, a couple C in its conical one; with probes in
both sensor planes the two are separate in the 1X vectors (the planes move together in one, against each other
in the other), so (S, C) is four real unknowns in 2m real equations.  With probes in one plane only, an
isotropic rotor's synchronous orbit there is one complex number (x and y are a forward circle): S and C cannot
be told apart, and identification falls back to the static unbalance alone, saying so.

The least-squares route is the influence-coefficient method with four columns: X_i = Σ_k G_ik v_k with
v = (Re S, Im S, Re C, Im C) and the model's influence coefficients G (closed form for the linear laws without
blocks, :func:`amb_validate.model.frequency_response.influence_coefficients`; otherwise five simulations of the
full model started on the linear steady state, as :func:`amb_validate.ident.baseline.influence_simulated`).
"""

from __future__ import annotations

import math

import numpy as np

from amb_validate.ident.baseline import LeastSquaresUnbalance, measured_phasors, solve_weighted, steady_1x_batch
from amb_validate.ident.result import Z95, Estimate
from amb_validate.model import frequency_response as fr
from amb_validate.model.params import Params
from amb_validate.model.unbalance import Unbalance

#: what the fallback note says (identify prints it; tests look for it)
FALLBACK = "static unbalance only"


def couple_possible(channels) -> tuple[bool, str]:
    """(True, "") when probes in both sensor planes let the couple be told from the static unbalance, else
    (False, why).  ``channels``: "plane.axis" names."""
    planes = sorted({str(c).split(".")[0] for c in channels})
    if "left" in planes and "right" in planes:
        return True, ""
    return False, (f"the probes are in one plane only ({', '.join(planes)}): a static and a couple unbalance move "
                   f"it alike (one forward orbit), so they cannot be told apart; {FALLBACK} is estimated")


def estimate_for(record) -> str:
    """``"unbalance,couple"`` for a record with probes in both planes (its displacement's ``plane`` coordinate),
    else ``"unbalance"``: what a matched run with the identified unbalance should estimate (``compare --sim
    --identified``), so that a record with a couple is explained rather than refused."""
    try:
        planes = {str(p) for p in record["displacement"]["plane"].values}
    except (KeyError, TypeError, AttributeError):
        return "unbalance"
    return "unbalance,couple" if {"left", "right"} <= planes else "unbalance"


def influence_static_couple(params: Params, omega: float, channel_index, *, blocks: bool, method: str = "auto",
                            scale: tuple[float, float] | None = None) -> tuple[np.ndarray, str]:
    """((m, 4) complex influence coefficients [m per kg m, m per kg m²] of (Re S, Im S, Re C, Im C), method)."""
    linear = params.options.amb_force_law in ("stiffness_damping", "dynamic_stiffness", "pid")
    if method == "auto":
        method = "closed form" if (linear and not blocks) else "simulation"
    if method == "closed form":
        return fr.influence_coefficients(params, omega)[np.asarray(channel_index)], method
    ue = params.rotor.mass * params.rotor.unbalance_eccentricity
    s_scale, c_scale = scale or (ue, 2.0 * params.rotor.bearing_half_span * ue)
    return _influence_simulated(params, omega, channel_index, blocks=blocks, s_scale=s_scale, c_scale=c_scale), method


def _influence_simulated(params: Params, omega: float, channel_index, *, blocks: bool, s_scale: float,
                         c_scale: float, sample_rate: float = 50_000.0) -> np.ndarray:
    """Five simulations of the full model in one batch (none, Re S, Im S, Re C, Im C), each started on its linear
    steady state and fitted over whole revolutions; the differences from the first are the coefficients."""
    probes = [Unbalance(), Unbalance(s_scale + 0j), Unbalance(1j * s_scale), Unbalance(0j, c_scale + 0j),
              Unbalance(0j, 1j * c_scale)]
    runs = [unb.applied_to(params, allow_outside_ranges=True) for unb in probes]  # probe unbalances, not a rotor
    ph = steady_1x_batch(params, runs, omega, channel_index, blocks=blocks, sample_rate=sample_rate)
    scales = (s_scale, s_scale, c_scale, c_scale)
    return np.column_stack([(ph[k + 1] - ph[0]) / scales[k] for k in range(4)])


def least_squares_static_couple(data, params: Params, sigma, *, blocks: bool, method: str = "auto",
                                mass: float | None = None) -> LeastSquaresUnbalance:
    """Weighted least-squares static and couple unbalance from the window's 1X vectors (module docstring).

    Returns a :class:`~amb_validate.ident.baseline.LeastSquaresUnbalance` whose ``u``/``cov`` are the static
    part and ``couple``/``full_cov`` the couple and the joint 4x4 covariance."""
    x, comp_std = measured_phasors(data, sigma)
    g, used = influence_static_couple(params, data.omega, data.channel_index, blocks=blocks, method=method)
    v = solve_weighted(x, comp_std, g)[0]
    if used == "simulation" and np.any(v):
        # the full model is not exactly linear: influence coefficients at the size found by the first pass
        scale = (max(math.hypot(v[0], v[1]), 1e-12), max(math.hypot(v[2], v[3]), 1e-14))
        g, used = influence_static_couple(params, data.omega, data.channel_index, blocks=blocks, method=used,
                                          scale=scale)
    v, cov, r, chi2 = solve_weighted(x, comp_std, g)
    m = x.shape[0]
    return LeastSquaresUnbalance(u=v[:2], cov=cov[:2, :2], phasors=x, influence=g, residual=r[:m] + 1j * r[m:],
                                 chi2_dof=chi2, method=used, mass=float(params.rotor.mass if mass is None else mass),
                                 phase_known=data.phase_known, channels=data.channels, couple=v[2:4], full_cov=cov)


def couple_estimates(mean, cov, prior_std, data, timing, identifiable_ratio: float, phase_parts) -> dict:
    """The Kalman filter's couple states as :class:`~amb_validate.ident.result.Estimate` entries
    ``couple_unbalance`` (|C| [kg m²]) and ``couple_phase`` (γ [rad], from the keyphasor mark in the direction of
    rotation, [0, 2π)).  ``mean``/``cov``/``prior_std``: of the couple pair (2,), (2, 2), (2,)."""
    from amb_validate.metrics.phase import wrap_positive

    c = np.asarray(mean, dtype=float)
    post = np.sqrt(np.maximum(np.diag(cov), 0.0))
    ok = bool(np.all(post / prior_std <= identifiable_ratio))
    mag = float(math.hypot(*c))
    g = c / max(mag, 1e-300)
    mag_std = float(math.sqrt(max(g @ cov @ g, 0.0)))
    c_prior, c_post = float(prior_std[0]), float(np.max(post))
    out = {}
    if ok:
        out["couple_unbalance"] = Estimate("couple_unbalance", "kg m^2", mag, mag_std,
                                           (max(mag - Z95 * mag_std, 0.0), mag + Z95 * mag_std), True, c_prior, c_post)
    else:
        note = (f"posterior std {c_post:.3g} kg m^2 is {c_post / c_prior:.3g} of the prior {c_prior:.3g} kg m^2 "
                f"(identified needs <= {identifiable_ratio:g})")
        out["couple_unbalance"] = Estimate("couple_unbalance", "kg m^2", None, None, None, False, c_prior, c_post, note)
    gp = np.array([-c[1], c[0]]) / max(mag**2, 1e-300)
    ph_std = float(math.sqrt(max(gp @ cov @ gp, 0.0)))
    if not data.phase_known:
        why = data.phase_note or "the record has no keyphasor (no rotor_angle)"
        out["couple_phase"] = Estimate("couple_phase", "rad", None, None, None, False, math.nan, ph_std, f"undefined: {why}")
    elif not ok or mag < 3.0 * mag_std:
        out["couple_phase"] = Estimate("couple_phase", "rad", None, None, None, False, math.nan, ph_std,
                                       "undefined: the couple is not resolved from zero")
    else:
        gamma = wrap_positive(math.atan2(c[1], c[0]))
        parts = phase_parts(gamma, ph_std, timing, data.omega)
        out["couple_phase"] = Estimate("couple_phase", "rad", gamma, ph_std, (parts["low"], parts["high"]), True,
                                       math.nan, ph_std, parts=parts)
    return out


def not_estimated(why: str) -> dict:
    """The couple entries of an identification that fell back to the static unbalance (``why``)."""
    return {name: Estimate(name, unit, None, None, None, False, math.nan, math.nan, why)
            for name, unit in (("couple_unbalance", "kg m^2"), ("couple_phase", "rad"))}


__all__ = ["estimate_for", "couple_possible", "influence_static_couple", "least_squares_static_couple", "couple_estimates",
           "not_estimated", "solve_weighted", "FALLBACK"]
