"""Is the contact stiffness K_s observable from shaft displacement?  Two model-based tests.

1. :func:`stiffness_sensitivity` — local (Fisher) information.  The sensitivity s(t) = ∂z(t)/∂ln K_s of
   the probe displacements is taken by central differences of simulations (one batch), at two step sizes
   ε and at two integration tolerances.  Where the two ε agree and the two tolerances agree, s is a
   derivative, and the Cramér–Rao bound of ln K_s from white probe noise σ over the window is
   σ_CRB = [(Sᵀ S/σ²)⁻¹]_KK, with the unbalance pair and the probe offsets as nuisance parameters (the
   filter estimates them too).  Where they disagree, the displacement is not a smooth function of K_s
   at the scale of the data — solver noise (pinned blocks: the true sensitivity is below the integration
   error) or chaotic impact sequences (rattling blocks) — and no Kalman filter can linearise around it:
   the local information is then reported as meaningless, not as a number.
2. :func:`stiffness_ensemble` — statistical distinguishability for chaotic (rattling) blocks, where a
   trajectory cannot be tracked: do the *statistics* of the non-synchronous response (its RMS, its power
   in a high band) change with K_s by more than they change between unknown initial block positions, and
   by more than the probe noise lets one measure?

Verdict rule: observable when the sensitivity is smooth and the posterior std (prior ⊕ CRB) is at most
half the prior std — the rule ``identify`` uses (:data:`amb_validate.ident.identify.IDENTIFIABLE_RATIO`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from amb_validate.model.params import Params

#: relative disagreement of two sensitivity estimates below which the sensitivity counts as a derivative
SMOOTH_TOL = 0.2
PRIOR_STD = math.log(10.0)


def _ratio_bound(norm: float, noise: float, prior_std: float) -> float:
    """Smallest posterior/prior std of ln K_s that a sensitivity of total norm ``norm`` [m] (all samples and
    channels) could give with white noise ``noise`` [m] and nothing else unknown: 1/sqrt(1 + (σ₀ norm/σ)²)."""
    return float(1.0 / math.sqrt(1.0 + (prior_std * norm / noise) ** 2))


@dataclass
class StiffnessObservability:
    """Local information on ln K_s per horizon (:func:`stiffness_sensitivity`).

    Attributes
    ----------
    label : description;  rows : one dict per horizon: ``horizon_s``, ``rms_sensitivity_m`` (RMS of
        ∂z/∂ln K_s [m]), ``eps_disagreement``, ``tol_disagreement``, ``smooth``, ``crb_std`` (of ln K_s;
        None if not smooth), ``posterior_ratio`` (posterior/prior std with the CRB), ``posterior_ratio_bound``
        (the smallest ratio the largest of the difference quotients could give, nothing else unknown: a
        bound that needs no smoothness), ``observable``
    time : (n,) [s];  sensitivity : (n, 4) ∂z/∂ln K_s at the tight tolerance [m];  impacts : contact
        onsets in the nominal run;  settings : noise, prior, ε, tolerances, sample rate, window
    """

    label: str
    rows: list
    time: np.ndarray
    sensitivity: np.ndarray
    impacts: int
    settings: dict = field(default_factory=dict)

    @property
    def observable(self) -> bool:
        """Observable over some horizon."""
        return any(r["observable"] for r in self.rows)

    def table(self) -> str:
        lines = [f"{self.label}  ({self.impacts} impacts in the run)",
                 f"  {'horizon':>9} {'rms dz/dlnK':>13} {'eps-disagr.':>12} {'tol-disagr.':>12} {'CRB std lnK':>12} "
                 f"{'post/prior':>11}  verdict"]
        for r in self.rows:
            crb = f"{r['crb_std']:.3g}" if r["crb_std"] is not None else "—"
            ratio = f"{r['posterior_ratio']:.3g}" if r["posterior_ratio"] is not None else "—"
            if r["observable"] or r["smooth"]:
                verdict = "observable" if r["observable"] else "not observable"
            elif r["posterior_ratio_bound"] > 0.5:
                verdict = f"not observable (bound: post/prior >= {r['posterior_ratio_bound']:.3g})"
            elif r["eps_disagreement"] < SMOOTH_TOL:
                verdict = "not converged in the tolerance (tighten it)"
            else:
                verdict = "not smooth in K_s (chaos or solver noise)"
            lines.append(f"  {r['horizon_s'] * 1e3:>7.3g}ms {r['rms_sensitivity_m'] * 1e9:>10.3g} nm {r['eps_disagreement']:>12.3g} "
                         f"{r['tol_disagreement']:>12.3g} {crb:>12} {ratio:>11}  {verdict}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {"label": self.label, "rows": self.rows, "impacts": self.impacts, "settings": self.settings,
                "observable": self.observable}


def _params(params, options, law):
    from amb_validate.model.params import load_params

    p = load_params() if params is None else params
    opts = dict(options or {})
    if law is not None:
        opts.setdefault("amb_force_law", law)
    return p.replace(options=p.options.replace(**opts)) if opts else p


def stiffness_sensitivity(params: Params | None = None, *, options=None, law: str | None = "pid_nonlinear",
                          rpm: float | None = None, sample_rate: float = 20_000.0, t_start: float = 0.0,
                          duration: float = 0.1, horizons=None, noise: float = 0.2e-6, prior_std: float = PRIOR_STD,
                          eps=(0.1, 0.01), tolerances=((1e-8, 1e-12), (1e-10, 1e-14)), label: str | None = None,
                          block_position_std: float | None = None) -> StiffnessObservability:
    """Local information on ln K_s from the probe displacement over [t_start, t_start + horizon].

    Parameters
    ----------
    params, options, law : the model (default the shipped file with ``amb_force_law = law``)
    rpm : speed [r/min] (default the file's);  sample_rate : [Hz];  t_start : window start [s] (the run
        starts at the model's initial state at 0; t_start > 0 is a run-in);  duration : [s]
    horizons : window lengths [s] to evaluate (default 1, 2, 5, 20, 100 ms up to ``duration``)
    noise : white probe noise [m];  prior_std : of ln K_s;  eps : (large, small) steps in ln K_s
    tolerances : (tight, tighter) (rtol, atol) pairs: the sensitivity must not depend on which
    block_position_std : if given [m], the initial position of every block (x and y) is a nuisance too,
        with this prior std: the information on ln K_s that survives not knowing where the blocks started
    """
    from amb_validate.sim import kernels as K
    from amb_validate.sim.simulate import pack_params, simulate_batch

    p = _params(params, options, law)
    omega = p.speed if rpm is None else rpm * math.pi / 30.0
    n0, n1 = int(round(t_start * sample_rate)), int(round((t_start + duration) * sample_rate))
    t_win = np.arange(n0, n1 + 1) / sample_rate
    t_out = t_win if n0 == 0 else np.concatenate([[0.0], t_win])
    base = pack_params(p, omega=omega, blocks=True)
    e_big, e_small = eps
    ue = p.rotor.mass * p.rotor.unbalance_eccentricity

    from amb_validate.model.contact import initial_state, state_layout

    y_init = initial_state(p, omega=omega, blocks=True)
    lay = state_layout(p, blocks=True)
    block_coords = list(range(lay.block_pos.start, lay.block_pos.stop)) if block_position_std else []
    db = 1e-6  # [m] step of the initial block positions

    def rows_for(with_nuisance):
        rows = []
        for e in (e_big, e_small):
            for d in (-e, e):
                r = base.copy()
                r[K.P_KS] *= math.exp(d)
                rows.append(r)
        rows.append(base.copy())
        if with_nuisance:  # unbalance pair: +1 % of m_r e_r along u_c and along u_s
            for du_c, du_s in ((0.01 * ue, 0.0), (0.0, 0.01 * ue)):
                u_c = ue * math.cos(p.rotor.unbalance_phase) + du_c
                u_s = ue * math.sin(p.rotor.unbalance_phase) + du_s
                r = base.copy()
                r[K.P_ER] = math.hypot(u_c, u_s) / p.rotor.mass
                r[K.P_UPHASE] = math.atan2(u_s, u_c)
                rows.append(r)
            rows += [base.copy() for _ in block_coords]
        return np.array(rows)

    def states_for(n_rows, with_nuisance):
        y0 = np.repeat(y_init[None, :], n_rows, axis=0)
        if with_nuisance:
            for j, i in enumerate(block_coords):
                y0[n_rows - len(block_coords) + j, i] += db
        return y0

    runs = {}
    for tol, nuisance in ((tolerances[0], False), (tolerances[1], True)):
        rows = rows_for(nuisance)
        res = simulate_batch(rows, base=p, t_out=t_out, rpm=omega * 30 / math.pi, rtol=tol[0], atol=tol[1],
                             blocks=True, y0=states_for(rows.shape[0], nuisance))
        x = res.displacement.reshape(res.displacement.shape[0], -1, 4)
        runs[tol] = (x[:, 1:] if n0 > 0 else x, res.impacts[4]["time"].size)
    x_def, _ = runs[tolerances[0]]
    x_tight, impacts = runs[tolerances[1]]
    s_big = (x_tight[1] - x_tight[0]) / (2 * e_big)
    s_small = (x_tight[3] - x_tight[2]) / (2 * e_small)
    s_def = (x_def[3] - x_def[2]) / (2 * e_small)
    s_uc = (x_tight[5] - x_tight[4]) / (0.01 * ue)
    s_us = (x_tight[6] - x_tight[4]) / (0.01 * ue)
    s_blocks = [(x_tight[7 + j] - x_tight[4]) / db for j in range(len(block_coords))]
    if horizons is None:
        horizons = [h for h in (0.001, 0.002, 0.005, 0.02, 0.1) if h <= duration + 1e-12] or [duration]
    out = []
    for h in horizons:
        m = int(round(h * sample_rate)) + 1
        ref = s_small[:m]
        norm = float(np.linalg.norm(ref))
        d_eps = float(np.linalg.norm(s_big[:m] - ref) / max(norm, 1e-300))
        d_tol = float(np.linalg.norm(s_def[:m] - ref) / max(norm, 1e-300))
        smooth = d_eps < SMOOTH_TOL and d_tol < SMOOTH_TOL
        bound = _ratio_bound(max(norm, float(np.linalg.norm(s_big[:m])), float(np.linalg.norm(s_def[:m]))), noise,
                             prior_std)
        crb = ratio = None
        if smooth:
            cols = [ref.ravel(), s_uc[:m].ravel(), s_us[:m].ravel()]
            for c in range(4):  # probe offsets
                v = np.zeros((m, 4))
                v[:, c] = 1.0
                cols.append(v.ravel())
            cols += [sb[:m].ravel() for sb in s_blocks]
            s = np.column_stack(cols) / noise
            fisher = s.T @ s
            for j in range(len(block_coords)):  # the blocks' start positions: prior std block_position_std
                fisher[7 + j, 7 + j] += 1.0 / block_position_std**2
            try:
                crb = float(math.sqrt(np.linalg.inv(fisher)[0, 0]))
            except np.linalg.LinAlgError:
                crb = float("inf")
            ratio = float(1.0 / math.sqrt(1.0 + (prior_std / crb) ** 2))
        out.append({"horizon_s": float(h), "rms_sensitivity_m": norm / math.sqrt(ref.size),
                    "eps_disagreement": d_eps, "tol_disagreement": d_tol, "smooth": bool(smooth), "crb_std": crb,
                    "posterior_ratio": ratio, "posterior_ratio_bound": bound,
                    "observable": bool(smooth and ratio is not None and ratio <= 0.5)})
    name = label or (f"{p.options.amb_force_law}, holes_rotate={p.options.holes_rotate}, initial_blocks="
                     f"{p.options.initial_blocks}, {sample_rate:g} S/s from {t_start:g} s")
    return StiffnessObservability(label=name, rows=out, time=t_win, sensitivity=s_small, impacts=int(impacts),
                                  settings={"noise_m": noise, "prior_std": prior_std, "eps": list(eps),
                                            "tolerances": [list(t) for t in tolerances], "sample_rate": sample_rate,
                                            "block_position_std": block_position_std,
                                            "t_start": t_start, "duration": duration,
                                            "options": {k: getattr(p.options, k) for k in p.options.__dataclass_fields__}})


@dataclass
class StiffnessEnsemble:
    """Statistics of the non-synchronous response per K_s factor over an ensemble of initial block
    placements (:func:`stiffness_ensemble`).

    Attributes
    ----------
    factors : K_s multipliers;  features : {name: (n_factor, n_member) array} [m]
    noise_se : standard error with which the probe noise lets each feature be measured on one record [m]
    verdict : "distinguishable" or "not distinguishable";  detail : per feature, the largest difference of
        ensemble means, its standard error, and the noise's standard error
    """

    label: str
    factors: list
    features: dict
    noise_se: dict
    detail: dict
    verdict: str
    settings: dict = field(default_factory=dict)

    def table(self) -> str:
        lines = [f"{self.label}"]
        for name, vals in self.features.items():
            means = ", ".join(f"K×{f:g}: {m * 1e9:.3g} ± {s * 1e9:.2g}" for f, m, s in
                              zip(self.factors, vals.mean(axis=1), vals.std(axis=1, ddof=1) / math.sqrt(vals.shape[1])))
            d = self.detail[name]
            lines.append(f"  {name:<28s} [nm] {means}; largest difference {d['max_difference'] * 1e9:.3g} nm "
                         f"(ensemble SE {d['difference_se'] * 1e9:.2g}, noise SE {self.noise_se[name] * 1e9:.2g})")
        lines.append(f"  verdict: {self.verdict}")
        return "\n".join(lines)


def stiffness_ensemble(params: Params | None = None, *, options=None, law: str | None = "pid_nonlinear",
                       factors=(0.25, 1.0, 4.0), members: int = 8, seed: int = 7, sample_rate: float = 20_000.0,
                       t_start: float = 0.3, duration: float = 0.1, noise: float = 0.2e-6, band=(2000.0, None),
                       label: str | None = None) -> StiffnessEnsemble:
    """Do the statistics of the response change with K_s, beyond the spread between initial block
    placements and beyond what the noise lets one measure?

    Each member starts with every block at rest at a random point of its hole (seeded), K_s × factor;
    after the run-in ``t_start`` the residual of the window after mean + 1X..5X is summarised by its RMS
    and its RMS in ``band`` [Hz] (default 2 kHz to 0.45 fs).  Distinguishable when some feature's largest
    difference of ensemble means exceeds both 2 standard errors of that difference and 2 standard errors
    with which one noisy record measures the feature.
    """
    import scipy.signal

    from amb_validate.model.contact import hole_centres, initial_state, state_layout
    from amb_validate.sim import kernels as K
    from amb_validate.sim.simulate import pack_params, simulate_batch

    p = _params(params, options, law)
    omega = p.speed
    lay = state_layout(p, blocks=True)
    rng = np.random.default_rng(seed)
    base = pack_params(p, omega=omega, blocks=True)
    rows, y0s = [], []
    for f in factors:
        for _ in range(members):
            y0 = initial_state(p, omega=omega, blocks=True)
            c, _v = hole_centres(p, y0[0:4], y0[4:8], 0.0, omega)
            r = 0.8 * p.blocks.clearance * np.sqrt(rng.uniform(size=lay.n_blocks))
            th = rng.uniform(0.0, 2 * math.pi, lay.n_blocks)
            y0[lay.block_pos] = (c + np.column_stack([r * np.cos(th), r * np.sin(th)])).ravel()
            y0[lay.block_vel] = 0.0
            y0s.append(y0)
            row = base.copy()
            row[K.P_KS] *= f
            rows.append(row)
    n0, n1 = int(round(t_start * sample_rate)), int(round((t_start + duration) * sample_rate))
    t_win = np.arange(n0, n1 + 1) / sample_rate
    res = simulate_batch(np.array(rows), base=p, t_out=np.concatenate([[0.0], t_win]), y0=np.array(y0s),
                         rtol=1e-7, atol=1e-11, blocks=True)
    x = res.displacement[:, 1:].reshape(len(rows), -1, 4)
    phi = omega * t_win
    basis = np.column_stack([np.ones_like(phi)] + [g(k * phi) for k in range(1, 6) for g in (np.cos, np.sin)])
    lo = band[0]
    hi = band[1] if band[1] is not None else 0.45 * sample_rate
    rms, band_rms = [], []
    for i in range(len(rows)):
        coef, *_ = np.linalg.lstsq(basis, x[i], rcond=None)
        resid = x[i] - basis @ coef
        rms.append(float(np.sqrt(np.mean(resid**2))))
        f, pxx = scipy.signal.welch(resid, fs=sample_rate, nperseg=256, axis=0)
        keep = (f >= lo) & (f <= hi)
        band_rms.append(float(np.sqrt(np.sum(pxx[keep].mean(axis=1)) * (f[1] - f[0]))))
    nf = len(factors)
    feats = {"non-synchronous RMS": np.array(rms).reshape(nf, members),
             f"RMS {lo / 1e3:g}-{hi / 1e3:g} kHz": np.array(band_rms).reshape(nf, members)}
    n = t_win.size
    band_frac = (hi - lo) / (0.5 * sample_rate)
    # a noisy record measures a power P = signal + noise; the noise part scatters by sqrt(2/N_eff) relative,
    # N_eff = independent samples in the band (2 × bandwidth × duration)
    noise_power = {"non-synchronous RMS": noise**2, list(feats)[1]: noise**2 * band_frac}
    n_eff = {"non-synchronous RMS": n, list(feats)[1]: max(n * band_frac, 1.0)}
    noise_se, detail, distinguishable = {}, {}, False
    for name, vals in feats.items():
        means = vals.mean(axis=1)
        ses = vals.std(axis=1, ddof=1) / math.sqrt(members)
        i, j = int(np.argmax(means)), int(np.argmin(means))
        diff = float(means[i] - means[j])
        diff_se = float(math.hypot(ses[i], ses[j]))
        level = float(means.mean())
        power_se = noise_power[name] * math.sqrt(2.0 / n_eff[name])
        nse = power_se / (2.0 * max(math.sqrt(level**2 + noise_power[name]), 1e-300))
        noise_se[name] = nse
        detail[name] = {"max_difference": diff, "difference_se": diff_se}
        if diff > 2 * diff_se and diff > 2 * nse:
            distinguishable = True
    name = label or (f"{p.options.amb_force_law}, holes_rotate={p.options.holes_rotate}, {members} random block "
                     f"placements per K_s, {sample_rate:g} S/s, {t_start:g}-{t_start + duration:g} s")
    return StiffnessEnsemble(label=name, factors=list(factors), features=feats, noise_se=noise_se, detail=detail,
                             verdict="distinguishable" if distinguishable else "not distinguishable",
                             settings={"noise_m": noise, "seed": seed, "members": members, "band_hz": [lo, hi]})


def record_stiffness_information(model, y0: np.ndarray, u: np.ndarray, t_kernel: np.ndarray, noise: np.ndarray, *,
                                 prior_std: float = PRIOR_STD, eps=(0.1, 0.01), tolerance=(1e-8, 1e-12),
                                 prior_extent: float | None = None) -> dict:
    """Local information on ln K_s that *this* record can hold: the check ``identify`` runs before it
    puts ln K_s into the filter.

    The model (``model``: a :class:`~amb_validate.ident._model.FilterModel` with blocks) is run from the
    filter's prior state ``y0`` (kernel coordinates, at ``t_kernel[0]``) with the unbalance ``u`` over the
    record's own sample times, with ln K_s ± ε (two ε) and u_c, u_s perturbed (nuisance), in one batch;
    pinned blocks start at the equilibrium of their own K_s.  ``prior_extent`` (the filter's sigma-point
    reach in ln K_s, c σ₀) adds ln K_s ± prior_extent: the filter's Gaussian linearisation is only valid if
    the response stays linear in ln K_s that far (``linear_over_prior``: the difference quotient over the
    reach within 20 % of the local one).  Returns ``rms_sensitivity_m``, ``eps_disagreement``, ``smooth``,
    ``crb_std``, ``posterior_ratio``, ``posterior_ratio_bound``, ``linear_over_prior``, ``observable``
    (smooth, posterior/prior std <= 0.5, and linear over the prior's reach) and a one-line ``reason``.
    """
    from amb_validate.sim import kernels as K
    from amb_validate.sim.simulate import simulate_batch

    p = model.params
    base = model.packed.copy()
    mr = p.rotor.mass
    base[K.P_ER] = math.hypot(*u) / mr
    base[K.P_UPHASE] = math.atan2(u[1], u[0])
    ln_k0 = math.log(p.blocks.contact_stiffness)
    e_big, e_small = eps
    ue = max(math.hypot(*u), 1e-30)
    rows, states = [], []
    shift0 = model.equilibrium_shift(np.array([ln_k0]), float(t_kernel[0]))[0]
    reach = float(prior_extent) if prior_extent else 0.0
    for d in (-e_big, e_big, -e_small, e_small, 0.0) + ((-reach, reach) if reach else ()):
        r = base.copy()
        r[K.P_KS] *= math.exp(d)
        rows.append(r)
        states.append(y0 - shift0 + model.equilibrium_shift(np.array([ln_k0 + d]), float(t_kernel[0]))[0])
    n_k = len(rows)
    for du in ((0.01 * ue, 0.0), (0.0, 0.01 * ue)):
        uc, us = u[0] + du[0], u[1] + du[1]
        r = base.copy()
        r[K.P_ER] = math.hypot(uc, us) / mr
        r[K.P_UPHASE] = math.atan2(us, uc)
        rows.append(r)
        states.append(y0.copy())
    res = simulate_batch(np.array(rows), base=p, t_out=np.asarray(t_kernel, dtype=float), y0=np.array(states),
                         rpm=model.omega * 30 / math.pi, rtol=tolerance[0], atol=tolerance[1], blocks=True)
    z = res.displacement.reshape(len(rows), -1, 4)[:, :, model.channel_index]
    s_big = (z[1] - z[0]) / (2 * e_big)
    s_small = (z[3] - z[2]) / (2 * e_small)
    s_u = [(z[n_k] - z[4]) / (0.01 * ue), (z[n_k + 1] - z[4]) / (0.01 * ue)]
    norm = float(np.linalg.norm(s_small))
    lin = None
    if reach:
        s_reach = (z[6] - z[5]) / (2 * reach)
        lin = float(np.linalg.norm(s_reach - s_small) / max(norm, 1e-300))
    d_eps = float(np.linalg.norm(s_big - s_small) / max(norm, 1e-300))
    smooth = d_eps < SMOOTH_TOL
    crb = ratio = None
    if smooth:
        m = z.shape[2]
        cols = [s_small.ravel(), s_u[0].ravel(), s_u[1].ravel()]
        for c in range(m):
            v = np.zeros_like(s_small)
            v[:, c] = 1.0
            cols.append(v.ravel())
        w = np.column_stack(cols) / np.tile(np.asarray(noise, dtype=float), s_small.shape[0])[:, None]
        try:
            crb = float(math.sqrt(np.linalg.inv(w.T @ w)[0, 0]))
        except np.linalg.LinAlgError:
            crb = float("inf")
        ratio = float(1.0 / math.sqrt(1.0 + (prior_std / crb) ** 2))
    # an upper bound that needs no smoothness: the larger of the two difference quotients, no nuisance
    bound = _ratio_bound(max(norm, float(np.linalg.norm(s_big))), float(np.mean(noise)), prior_std)
    linear = lin is None or lin < SMOOTH_TOL
    observable = bool(smooth and ratio <= 0.5 and linear)
    rms = norm / math.sqrt(s_small.size)
    if not smooth and bound > 0.5:
        reason = (f"the model's sensitivity of the probe signals to ln K_s is at most "
                  f"{max(norm, float(np.linalg.norm(s_big))) / math.sqrt(s_small.size) * 1e9:.3g} nm RMS against "
                  f"{float(np.mean(noise)) * 1e9:.3g} nm of noise: even with everything else known the posterior/prior "
                  f"std of ln K_s would be >= {bound:.3g} (identifiable needs <= 0.5)")
    elif not smooth:
        reason = (f"the displacement is not a smooth function of K_s over this record (steps of 1 % and 10 % in K_s "
                  f"give sensitivities {100 * d_eps:.0f} % apart: chaotic impacts or solver noise)")
    elif ratio <= 0.5 and not linear:
        reason = (f"the record holds information on ln K_s (Cramér–Rao std {crb:.3g}, posterior/prior {ratio:.3g}) "
                  f"but only locally: over the filter's reach of ±{reach:.3g} in ln K_s the response departs from "
                  f"linear by {100 * lin:.0f} %, so an unscented estimate would not be trustworthy (narrow "
                  "log_stiffness_prior to where it is linear)")
    else:
        reason = (f"the model's sensitivity of the probe signals to ln K_s is {rms * 1e9:.3g} nm RMS against "
                  f"{float(np.mean(noise)) * 1e9:.3g} nm of noise: Cramér–Rao std of ln K_s {crb:.3g}, posterior/prior "
                  f"{ratio:.3g} (identifiable needs <= 0.5)")
    return {"rms_sensitivity_m": rms, "eps_disagreement": d_eps, "smooth": bool(smooth), "crb_std": crb,
            "posterior_ratio": ratio, "posterior_ratio_bound": bound, "nonlinearity_over_prior": lin,
            "linear_over_prior": bool(linear), "observable": observable, "reason": reason,
            "tolerance": list(tolerance), "eps": list(eps)}
