"""Consistency of a Kalman filter from its innovations: NIS against its χ² band, and whiteness.

For a filter whose model and noise levels are right, the innovation ν_k = z_k − H x_k⁻ is zero-mean
Gaussian with the covariance S_k the filter computes, and independent from step to step (Bar-Shalom,
Li & Kirubarajan, *Estimation with Applications to Tracking and Navigation*, §5.4):

* NIS_k = ν_kᵀ S_k⁻¹ ν_k ~ χ²(m); the mean of N of them, N·NIS̄ ~ χ²(N m), gives a 95 % band for NIS̄;
* the whitened innovations e_k = L_k⁻¹ ν_k (S_k = L_k L_kᵀ) have sample autocorrelations ρ(τ) ~ N(0, 1/N)
  for every lag τ ≥ 1 (95 % of them inside ±1.96/√N), and the Ljung–Box statistic
  Q = N(N+2) Σ_{τ=1..L} ρ(τ)²/(N−τ) ~ χ²(L) per channel (summed over the m independent channels: χ²(mL)).

Divergence rule (justified): the filter is declared diverged when the mean NIS over the second half of
the record exceeds :data:`DIVERGENCE_RATIO` = 4 times its expected value m.  Then the innovations are on
average more than twice (√4) as large as the filter believes: every interval it reports is too narrow by
more than a factor of two and its gain is wrong by as much, i.e. it no longer tracks the state.  (For a
consistent filter a mean NIS of 4 m over even 100 steps has a probability far below 1e-100.)  Between
the 95 % band and that ratio the filter is *inconsistent*: the estimate is returned with a warning that
its intervals are too narrow by about √(NIS̄/m).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

#: mean NIS / its expected value above which the filter is declared diverged (see module docstring)
DIVERGENCE_RATIO = 4.0
#: probability content of the reported bands
LEVEL = 0.95


def nis_band(dim: int, n: int, level: float = LEVEL) -> tuple[float, float]:
    """Two-sided ``level`` band of the mean of ``n`` independent χ²(dim) values: χ²(n·dim) quantiles / n."""
    a = 0.5 * (1.0 - level)
    return float(stats.chi2.ppf(a, n * dim) / n), float(stats.chi2.ppf(1.0 - a, n * dim) / n)


def whitened(innovations: np.ndarray, s: np.ndarray) -> np.ndarray:
    """e_k = L_k⁻¹ ν_k with S_k = L_k L_kᵀ: (n, m) innovations, (n, m, m) covariances -> (n, m)."""
    chol = np.linalg.cholesky(s)
    return np.linalg.solve(chol, innovations[..., None])[..., 0]


def nis_values(innovations: np.ndarray, s: np.ndarray) -> np.ndarray:
    """NIS_k = ν_kᵀ S_k⁻¹ ν_k for every step."""
    e = whitened(innovations, s)
    return np.einsum("ij,ij->i", e, e)


def nis_band_estimated_noise(dim: int, n: int, floor: dict, level: float = LEVEL) -> tuple[float, float]:
    """``level`` band of the mean of ``n`` NIS values when the measurement noise variance R is not known
    but estimated from the same record (:func:`amb_validate.ident._data.noise_floor_moments` gives
    ``floor``: the relative variance of the estimate and its covariance with the mean square over those
    ``n`` samples).

    Each channel's share of the mean NIS is then s²/σ̂² (the innovations being the noise, S ≈ R): with
    σ̂² known only to ±√var_rel it scatters by var(s²/σ̂²) ≈ 2/n + var_rel − 2 cov_rel (delta method,
    relative moments) about 1 + var_rel − cov_rel, per channel, the m channels independent; the band is
    that normal one.  Known noise (var_rel = cov_rel = 0) gives back the χ²(n·dim)/n band's mean and
    width.  The bundled 12 000 r/min recording: the floor holds σ² to ±2.6 % (3 040 degrees of
    freedom); with its correlation to the tail, a mean NIS of 4 over 4 000 steps scatters by ±0.051, not
    χ²'s ±0.045, and the χ² band alone holds 90 % of such means, not 95 % (tests/test_ident_consistency.py).
    """
    var_rel, cov_rel = float(floor["var_rel"]), float(floor["cov_rel"])
    centre = dim * (1.0 + var_rel - cov_rel)
    half = stats.norm.ppf(0.5 + 0.5 * level) * math.sqrt(dim * max(2.0 / n + var_rel - 2.0 * cov_rel, 0.0))
    return float(centre - half), float(centre + half)


def nis_statistics(nis: np.ndarray, dim: int, *, level: float = LEVEL, noise_floor=None) -> dict:
    """NIS over the second half of the record (the first half is the prior being forgotten).

    ``noise_floor``: when the measurement noise was estimated from the record, a callable giving
    :func:`amb_validate.ident._data.noise_floor_moments` for the number of tail steps; the band then
    includes that estimate's scatter (:func:`nis_band_estimated_noise`), else it is χ²'s (known noise).

    Returns ``mean``, ``band`` (its ``level`` band), ``band_known_noise`` (the χ² band alone),
    ``noise_floor_dof`` (None for known noise), ``inside``, ``ratio`` (mean/dim), ``diverged``
    (ratio > DIVERGENCE_RATIO), ``steps`` used, ``fraction_outside`` (per-step NIS outside the per-step
    ``level`` band of χ²(dim); ``1 - level`` expected), ``max_block_ratio`` (largest mean/dim over blocks
    of 100 steps, the worst stretch) and the same mean over all steps (``mean_all``).
    """
    nis = np.asarray(nis, dtype=float)
    tail = nis[nis.shape[0] // 2:]
    n = int(tail.shape[0])
    mean = float(tail.mean())
    known = nis_band(dim, n, level)
    floor = noise_floor(n) if noise_floor is not None else None
    lo, hi = nis_band_estimated_noise(dim, n, floor, level) if floor is not None else known
    a = 0.5 * (1.0 - level)
    step_lo, step_hi = stats.chi2.ppf(a, dim), stats.chi2.ppf(1.0 - a, dim)
    block = 100
    blocks = [tail[i:i + block].mean() for i in range(0, n - block + 1, block)] or [mean]
    ratio = mean / dim
    return {
        "mean": mean,
        "mean_all": float(nis.mean()),
        "expected": float(dim),
        "band": [lo, hi],
        "band_known_noise": list(known),
        "noise_floor_dof": None if floor is None else float(floor["dof"]),
        "inside": bool(lo <= mean <= hi),
        "ratio": ratio,
        "diverged": bool(ratio > DIVERGENCE_RATIO),
        "steps": n,
        "fraction_outside": float(np.mean((tail < step_lo) | (tail > step_hi))),
        "max_block_ratio": float(max(blocks) / dim),
        "level": level,
    }


def whiteness(e: np.ndarray, *, max_lag: int | None = None, level: float = LEVEL) -> dict:
    """Autocorrelation test of whitened innovations e (n, m), second half of the record.

    Returns ``max_lag``, ``autocorrelation`` (max_lag, m), ``bound`` (±z/√N), ``fraction_outside``
    (of all lags and channels; 1 − level expected), ``ljung_box`` (Q summed over channels), ``dof``
    (m·L), ``p_value`` and ``white`` (p_value ≥ 1 − level).
    """
    e = np.asarray(e, dtype=float)
    tail = e[e.shape[0] // 2:]
    n, m = tail.shape
    lag = int(max_lag) if max_lag is not None else int(max(1, min(20, n // 10)))
    x = tail - tail.mean(axis=0)
    denom = np.sum(x * x, axis=0)
    rho = np.array([np.sum(x[k:] * x[:-k], axis=0) / denom for k in range(1, lag + 1)])  # (lag, m)
    bound = stats.norm.ppf(0.5 + 0.5 * level) / math.sqrt(n)
    q = n * (n + 2) * np.sum(rho**2 / (n - np.arange(1, lag + 1))[:, None])
    dof = m * lag
    p = float(stats.chi2.sf(q, dof))
    return {
        "max_lag": lag,
        "autocorrelation": rho,
        "bound": float(bound),
        "fraction_outside": float(np.mean(np.abs(rho) > bound)),
        "ljung_box": float(q),
        "dof": int(dof),
        "p_value": p,
        "white": bool(p >= 1.0 - level),
        "steps": int(n),
    }


def format_nis(stat: dict) -> tuple[str, str]:
    """(mean, "low–high") of :func:`nis_statistics` as text, with as many significant digits (3 to 9) as it
    takes for a mean outside its band to read outside it ("3.91 outside 3.91–4.09" tells nothing)."""
    lo, hi = stat["band"]
    mean = stat["mean"]
    for digits in range(3, 10):
        f = f".{digits}g"
        m, a, b = format(mean, f), format(lo, f), format(hi, f)
        if lo <= mean <= hi or (m != a and m != b and (float(m) < float(a) or float(m) > float(b))):
            return m, f"{a}–{b}"
    return format(mean, ".10g"), f"{lo:.10g}–{hi:.10g}"
