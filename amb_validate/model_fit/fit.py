"""The least-squares fit of model parameters to recordings (:func:`fit_observations`).

Residuals: for every valid point of every recording the real and the imaginary part of (model − measured),
each divided by its standard deviation, and the keyphasor's phase error common to a point's channels taken
out by its covariance (:meth:`amb_validate.model_fit.data.Observation.whiten`); minimised by
``scipy.optimize.least_squares`` (trust-region reflective, the parameters scaled by their scales, bounded
below by their physical limits; the Jacobian by finite differences).  The unbalance u = m_r e_r e^{jβ} is a
nuisance parameter of every 1X recording (one for all of them: one rotor); it starts from the linear
least-squares answer of the starting model.

Uncertainty: the covariance (JᵀJ)⁻¹ of the weighted problem at the solution, times the reduced χ² when it
exceeds 1 (the scatter is then larger than the stated uncertainties: the model or the uncertainties are
not the data's, and the intervals widen with it); 95 % intervals ±1.96 σ; the correlation matrix from it.

Identifiability (the rule of identify): a parameter is determined when its standard deviation is at most
``IDENTIFIABLE_RATIO`` of its scale (:mod:`amb_validate.model_fit.parameters`).  Before fitting, each asked-
for parameter is checked alone (with the unbalance): if even then the data leave it undetermined the fit is
refused with one line (the recordings cannot inform it).  After fitting, parameters that are determined
only together (a correlated pair such as kp and amplifier_gain, which enter as a product) are reported with
no number and held at their starting values, and the others fitted again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from amb_validate.errors import ParameterError
from amb_validate.model_fit.forward import predict, unbalance_response
from amb_validate.model_fit.parameters import FITTABLE, IDENTIFIABLE_RATIO, UNBALANCE

Z95 = 1.959963984540054
#: singular values of the weighted Jacobian below this fraction of the largest are directions the data do
#: not determine (infinite variance)
RANK_RTOL = 1e-10
#: the residual of a parameter set the model cannot take (an impossible operating point): large, finite
PENALTY = 1e6
#: the smallest change of the model's values a parameter must make somewhere in the data when it changes
#: by its whole scale, as a fraction of those values: the linear rigid-rotor model is not a rig's to better
#: than this (its linearised magnet alone is 1.6 % off at 2 um of a 0.25 mm gap, tests/test_sensitivity.py;
#: probe linearity is specified to about 1 %), so a parameter with less effect is not informed by the data
#: whatever their noise — the integral gain seen from a run-up far above the integrator's corner
MIN_EFFECT = 0.01


@dataclass
class FitOutcome:
    """What :func:`fit_observations` found (the result object is :class:`~amb_validate.model_fit.result.Calibration`).

    Attributes
    ----------
    names : the model parameters asked for;  fitted : those fitted in the end (the determined ones)
    start, value, std : {name: [SI]} (std None when undetermined);  scale : {name: [SI]}
    identifiable : {name: bool};  notes : {name: why not}
    unbalance, unbalance_cov : u = (u_c, u_s) [kg m] and its covariance (None without 1X data)
    correlation : (k, k) over ``fitted`` (+ u_c, u_s last when present);  correlation_names
    chi2_before, chi2_after : weighted sums of squares;  n_residuals;  chi2_reduced;  nfev;  message
    params_after : the parameters with the fitted values
    """

    names: list
    fitted: list
    start: dict
    value: dict
    std: dict
    scale: dict
    identifiable: dict
    notes: dict
    unbalance: np.ndarray | None
    unbalance_cov: np.ndarray | None
    unbalance_start: np.ndarray | None
    correlation: np.ndarray
    correlation_names: list
    chi2_before: float
    chi2_after: float
    n_residuals: int
    chi2_reduced: float
    nfev: int
    message: str
    params_after: object
    extra: dict = field(default_factory=dict)


class _Problem:
    """The weighted residuals of a parameter vector (scaled model parameters, then the scaled unbalance)."""

    def __init__(self, observations, params, names, blocks: bool):
        self.observations = observations
        self.base = params.replace(allow_outside_ranges=True)  # the optimiser may step outside a plausible range
        self.names = list(names)
        self.fittables = [FITTABLE[n] for n in self.names]
        self.blocks = blocks
        self.scales = np.array([f.scale(params) for f in self.fittables], dtype=float)
        self.start = np.array([f.get(params) for f in self.fittables], dtype=float)
        self.needs_u = any(o.kind != "sensitivity" for o in observations)
        self.u_scale = 1.0

    def params_at(self, x):
        changes = {}
        for f, v in zip(self.fittables, x):
            changes.update(f.changes(float(v)))
        options = {k.split("__", 1)[1]: v for k, v in changes.items() if k.startswith("options__")}
        others = {k: v for k, v in changes.items() if not k.startswith("options__")}
        p = self.base.replace(**others) if others else self.base
        if options:
            p = p.replace(options=p.options.replace(**options))
        return p

    def split(self, z):
        k = len(self.names)
        x = z[:k] * self.scales
        u = complex(z[k] * self.u_scale, z[k + 1] * self.u_scale) if self.needs_u else 0j
        return x, u

    def residuals_of(self, params, u) -> np.ndarray:
        return np.concatenate([obs.whiten(predict(params, obs, u, blocks=self.blocks) - obs.value)
                               for obs in self.observations])

    def __call__(self, z):
        x, u = self.split(z)
        try:
            r = self.residuals_of(self.params_at(x), u)
        except ParameterError:
            return np.full(self.n_residuals, PENALTY)
        return np.where(np.isfinite(r), r, PENALTY)

    @property
    def n_residuals(self) -> int:
        return 2 * sum(o.n_points for o in self.observations)

    def linear_unbalance(self, params) -> complex:
        """The weighted least-squares unbalance of the 1X data for ``params`` (the response is linear in u)."""
        num, den = 0j, 0.0
        for obs in self.observations:
            if obs.kind == "sensitivity":
                continue
            r = unbalance_response(params, obs.omega, 1.0, blocks=self.blocks)
            w = obs.valid / obs.sigma**2
            num += np.sum(w * np.conj(r) * obs.value)
            den += float(np.sum(w * np.abs(r) ** 2))
        return num / den if den > 0 else 0j


def _covariance(jac: np.ndarray) -> np.ndarray:
    """(JᵀJ)⁻¹ by SVD; directions with singular values below RANK_RTOL of the largest get infinite variance."""
    _u, sv, vt = np.linalg.svd(jac, full_matrices=False)
    if sv.size == 0 or not sv[0] > 0:
        return np.full((jac.shape[1], jac.shape[1]), np.inf)
    good = sv > RANK_RTOL * sv[0]
    cov = (vt[good].T / sv[good] ** 2) @ vt[good]
    if not np.all(good):
        null = vt[~good]
        bad = np.any(np.abs(null) > 1e-6, axis=0)
        cov[bad, :] = np.inf
        cov[:, bad] = np.inf
    return cov


def _jacobian(problem: _Problem, z: np.ndarray, lower: np.ndarray) -> np.ndarray:
    """Central differences of the residuals in the scaled variables (steps 1e-6 of each scale); forward
    differences where the backward step would cross a lower bound (a delay of 0, an ideal amplifier)."""
    r0 = problem(z)
    jac = np.empty((r0.size, z.size))
    for i in range(z.size):
        h = 1e-6 * max(1.0, abs(z[i]))
        zp = z.copy()
        if z[i] - h < lower[i]:  # forward, with a longer step (an amplifier's τ of 1e-6 of its scale is ideal)
            h = 1e-4 * max(1.0, abs(z[i]))
            zp[i] += h
            jac[:, i] = (problem(zp) - r0) / h
            continue
        zp[i] += h
        zm = z.copy()
        zm[i] -= h
        jac[:, i] = (problem(zp) - problem(zm)) / (2 * h)
    return jac


def _lower(problem: _Problem) -> np.ndarray:
    return np.concatenate([[FITTABLE[n].lower / s for n, s in zip(problem.names, problem.scales)],
                           [-np.inf, -np.inf] if problem.needs_u else []])


def information_check(observations, params, names, *, blocks: bool) -> dict:
    """The standard deviation each parameter would have if it alone (with the unbalance) were fitted, at the
    starting values, as a fraction of its scale: {name: ratio}.  Above ``IDENTIFIABLE_RATIO`` the recordings
    cannot inform it."""
    problem = _Problem(observations, params, names, blocks)
    u0 = problem.linear_unbalance(params) if problem.needs_u else 0j
    problem.u_scale = max(abs(u0), 1e-12)
    z0 = np.concatenate([problem.start / problem.scales, [u0.real / problem.u_scale, u0.imag / problem.u_scale]
                         if problem.needs_u else []])
    jac = _jacobian(problem, z0, _lower(problem))
    k = len(names)
    ratios = {}
    for i, name in enumerate(names):
        cols = [i] + ([k, k + 1] if problem.needs_u else [])
        cov = _covariance(jac[:, cols])
        ratios[name] = float(math.sqrt(cov[0, 0])) if np.isfinite(cov[0, 0]) else math.inf
    return ratios


def model_effects(observations, params, names, *, blocks: bool) -> dict:
    """{name: the largest relative change of the model's values at the data's points (those measured
    above 3 σ) when the parameter grows by its whole scale} [-] (compare with MIN_EFFECT)."""
    problem = _Problem(observations, params, names, blocks)
    u0 = problem.linear_unbalance(params) if problem.needs_u else 0j
    base = [predict(problem.base, o, u0, blocks=blocks) for o in observations]
    out = {}
    for i, name in enumerate(names):
        x = problem.start.copy()
        x[i] += problem.scales[i]
        try:
            moved = problem.params_at(x)
            worst = 0.0
            for o, b in zip(observations, base):
                keep = o.valid & (np.abs(o.value) > 3 * o.sigma) & (np.abs(b) > 0)
                if keep.any():
                    worst = max(worst, float(np.max(np.abs(predict(moved, o, u0, blocks=blocks) - b)[keep]
                                                    / np.abs(b)[keep])))
        except ParameterError:  # the model cannot take the change: it matters
            worst = math.inf
        out[name] = worst
    return out


def fit_observations(observations, params, names, *, blocks: bool, max_nfev: int = 200) -> FitOutcome:
    """Fit the model parameters ``names`` (and the nuisance unbalance) to the observations (module docstring).

    Raises
    ------
    ParameterError  a name the data cannot inform (one line naming it and the recordings)
    """
    model_names = [n for n in names if n != UNBALANCE]
    effects = model_effects(observations, params, model_names, blocks=blocks) if model_names else {}
    for n, effect in effects.items():
        if effect < MIN_EFFECT:
            raise ParameterError(_weak_message(n, effect, observations, params))
    ratios = information_check(observations, params, model_names, blocks=blocks) if model_names else {}
    blind = [n for n, r in ratios.items() if not r <= IDENTIFIABLE_RATIO]
    if blind:
        raise ParameterError(_blind_message(blind[0], ratios[blind[0]], observations, params))
    problem0 = _Problem(observations, params, model_names, blocks)
    chi2_before = float(np.sum(problem0.residuals_of(params, problem0.linear_unbalance(params)) ** 2)) \
        if problem0.needs_u else float(np.sum(problem0.residuals_of(params, 0j) ** 2))
    fitted = list(model_names)
    notes = {}
    fixed_std = {}
    while True:
        outcome = _solve(observations, params, fitted, blocks, max_nfev)
        ratio = {n: outcome["std"][n] / outcome["scale"][n] for n in fitted}
        undetermined = [n for n in fitted if not ratio[n] <= IDENTIFIABLE_RATIO]
        if not undetermined:
            break
        # hold the worst one (the last named among equals: a redundant gain after the ones it duplicates)
        worst = max(reversed(undetermined), key=lambda n: ratio[n] if np.isfinite(ratio[n]) else np.inf)
        others = [m for m in fitted if m != worst]
        partner = _most_correlated(outcome, worst)
        notes[worst] = (f"not determined by these data together with {', '.join(others) or 'the unbalance'}: its "
                        f"std would be {ratio[worst]:.3g} of its scale (identifiable needs <= {IDENTIFIABLE_RATIO:g})"
                        + (f", correlated with {partner}" if partner else "") + "; held at the file's value")
        fixed_std[worst] = outcome["std"][worst]
        fitted = others
        if not fitted:
            outcome = _solve(observations, params, [], blocks, max_nfev)
            break
    problem = outcome["problem"]
    start = dict(zip(model_names, (FITTABLE[n].get(params) for n in model_names)))
    value = {n: outcome["value"].get(n, start[n]) for n in model_names}
    std = {n: outcome["std"].get(n) if n in fitted else None for n in model_names}
    scale = {n: FITTABLE[n].scale(params) for n in model_names}
    identifiable = {n: n in fitted for n in model_names}
    return FitOutcome(names=list(names), fitted=fitted, start=start, value=value, std=std, scale=scale,
                      identifiable=identifiable, notes=notes, unbalance=outcome["u"], unbalance_cov=outcome["u_cov"],
                      unbalance_start=outcome["u_start"], correlation=outcome["corr"],
                      correlation_names=outcome["corr_names"], chi2_before=chi2_before, chi2_after=outcome["chi2"],
                      n_residuals=problem.n_residuals, chi2_reduced=outcome["chi2_reduced"], nfev=outcome["nfev"],
                      message=outcome["message"], params_after=outcome["params"],
                      extra={"information_ratio": ratios, "undetermined_std": fixed_std})


#: a parameter that ends within this (scaled) distance of its lower bound while the fit started there is
#: started again from inside (:func:`_minimise`)
AT_BOUND = 1e-3


def _minimise(problem, z0, lower, k: int, max_nfev: int):
    """(z, nfev, message) of the bounded least squares from z0, and again from inside for parameters that
    started and ended on their lower bound (a loop delay and an amplifier's lag both start at 0, ideal:
    nearly interchangeable at low frequency, the descent can leave one on its bound for good — on a
    closed-form run-up with 60 µs and 1.5 kHz, χ² 18 789 there against 18 138 from inside); the lower χ²
    is kept."""
    upper = np.full(z0.size, np.inf)

    def run(start):
        res = least_squares(problem, start, bounds=(lower, upper), method="trf", x_scale=1.0,
                            max_nfev=max_nfev, xtol=1e-12, ftol=1e-12, gtol=1e-12)
        return res.x, int(res.nfev), str(res.message), float(np.sum(res.fun**2))

    z, nfev, message, chi2 = run(z0)
    stuck = [i for i in range(k) if z0[i] - lower[i] < AT_BOUND and z[i] - lower[i] < AT_BOUND]
    if stuck:
        inside = z.copy()
        inside[stuck] = lower[stuck] + 0.5  # half the parameter's scale from its bound
        z2, nfev2, message2, chi2_2 = run(inside)
        nfev += nfev2
        if chi2_2 < chi2:
            z, message = z2, message2 + " (started again from inside the bounds)"
    return z, nfev, message


def _solve(observations, params, names, blocks, max_nfev) -> dict:
    problem = _Problem(observations, params, names, blocks)
    u0 = problem.linear_unbalance(params) if problem.needs_u else 0j
    problem.u_scale = max(abs(u0), 1e-12)
    z0 = np.concatenate([problem.start / problem.scales,
                         [u0.real / problem.u_scale, u0.imag / problem.u_scale] if problem.needs_u else []])
    k = len(names)
    lower = _lower(problem)
    if z0.size:
        z0 = np.maximum(z0, lower + 1e-12)
        z, nfev, message = _minimise(problem, z0, lower, k, max_nfev)
    else:
        z, nfev, message = z0, 0, "nothing to fit"
    r = problem(z)
    chi2 = float(np.sum(r**2))
    dof = max(r.size - z.size, 1)
    red = chi2 / dof
    jac = _jacobian(problem, z, lower) if z.size else np.zeros((r.size, 0))
    cov_z = _covariance(jac) * max(1.0, red) if z.size else np.zeros((0, 0))
    scales = np.concatenate([problem.scales, [problem.u_scale, problem.u_scale] if problem.needs_u else []])
    cov = cov_z * np.outer(scales, scales)
    x, u = problem.split(z)
    std_all = np.sqrt(np.where(np.isfinite(np.diag(cov)), np.diag(cov), np.inf)) if z.size else np.zeros(0)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(std_all, std_all) if z.size else np.zeros((0, 0))
    corr_names = list(names) + (["unbalance_cos", "unbalance_sin"] if problem.needs_u else [])
    return {"problem": problem, "value": dict(zip(names, map(float, x))), "std": dict(zip(names, map(float, std_all[:k]))),
            "scale": dict(zip(names, map(float, problem.scales))),
            "u": np.array([u.real, u.imag]) if problem.needs_u else None,
            "u_cov": cov[k:, k:] if problem.needs_u else None,
            "u_start": np.array([u0.real, u0.imag]) if problem.needs_u else None,
            "corr": corr, "corr_names": corr_names, "chi2": chi2, "chi2_reduced": red, "nfev": nfev,
            "message": message, "params": problem.params_at(x).replace(allow_outside_ranges=params.allow_outside_ranges)
            if names else params}


def _most_correlated(outcome: dict, name: str) -> str:
    names = outcome["corr_names"]
    i = names.index(name)
    row = np.abs(np.nan_to_num(outcome["corr"][i], nan=1.0))
    row[i] = 0.0
    j = int(np.argmax(row)) if row.size else -1
    return names[j] if j >= 0 and row[j] > 0.9 and names[j] in FITTABLE else ""


def _ki_hint(params, observations) -> str:
    amb = params.amb
    corner = amb.ki / (2 * math.pi * amb.kp) if amb.kp > 0 else math.nan
    lowest = min(float(np.min(o.frequency)) for o in observations)
    return (f"; the integrator acts below its corner ki/(2 pi kp) = {corner:.3g} Hz and the data start at "
            f"{lowest:.3g} Hz")


def _weak_message(name: str, effect: float, observations, params) -> str:
    """One line: the parameter moves the model too little at these points to be informed by them."""
    from amb_validate.model_fit.parameters import FITTABLE as _F

    f = _F[name]
    files = ", ".join(o.describe() for o in observations)
    text = (f"--fit {name}: these recordings cannot inform it ({files}): changing it by its whole value "
            f"({f.reported(f.scale(params)) if not f.time_constant else f.scale(params):.3g} "
            f"{f.unit if not f.time_constant else 's of time constant'}) moves the model at their points by at most "
            f"{100 * effect:.2g} %, below the model's own fidelity ({100 * MIN_EFFECT:g} %)")
    if name == "ki":
        text += _ki_hint(params, observations)
    elif name in ("transverse_moment", "polar_moment") and all(o.kind != "sensitivity" for o in observations):
        text += ("; the model's unbalance is static, at the centre of mass, so on a rotor symmetric between its "
                 "bearings its 1X is the cylindrical whirl, without tilt (an injection recording excites the tilt)")
    return text


def _blind_message(name: str, ratio: float, observations, params) -> str:
    """One line: the recordings cannot inform ``name`` (with the physics when it is known)."""
    files = ", ".join(o.describe() for o in observations)
    if math.isinf(ratio):
        text = f"--fit {name}: these recordings cannot inform it ({files}): the model's values at their points do not depend on it"
    else:
        text = (f"--fit {name}: these recordings cannot inform it ({files}): fitted alone with the unbalance its std "
                f"would be {ratio:.3g} of its scale (identifiable needs <= {IDENTIFIABLE_RATIO:g})")
    if name in ("transverse_moment", "polar_moment") and all(o.kind != "sensitivity" for o in observations):
        text += ("; the model's unbalance is static, at the centre of mass, so on a rotor symmetric between its "
                 "bearings its 1X is the cylindrical whirl, without tilt (an injection recording excites the tilt)")
    if name == "ki":
        text += _ki_hint(params, observations)
    return text


__all__ = ["fit_observations", "information_check", "model_effects", "MIN_EFFECT", "FitOutcome", "Z95"]
