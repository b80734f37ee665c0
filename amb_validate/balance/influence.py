"""The influence-coefficient method: trial weights, measured influence coefficients, the least-squares correction
and its uncertainty (plain numpy: complex vectors in, complex vectors out).

Notation (docs/balancing.md).  R_0 (n,) the reference run's 1X vectors over every probe and speed, R_k the run
with trial weight T_k (unbalance [kg m]) in plane p_k, every other trial weight removed.  With P planes, the
trial design is the P×K matrix 𝐓 (𝐓[p_k, k] = T_k), the measured changes D = [R_1 − R_0, …, R_K − R_0] (n×K):

    influence coefficients   A = D 𝐓⁺          (n×P; with one trial per plane A[:, p] = (R_k − R_0)/T_k)
    correction               W = −(Aᴴ A)⁻¹ Aᴴ R_0      (P, unbalance per plane [kg m])
    predicted residual       R_0 + A W

(the least squares over all probes and speeds, Goodman 1964: it minimises the predicted residual vibration, every
probe and speed alike — a weighting by the probes' noise would let the noise decide what is balanced where the
planes cannot cancel everything; the noise enters the intervals and the χ²).  The condition number of A is that of
A over the reference's noise (whether the planes can be told apart within the noise).  The correction's covariance
is propagated to first order from every run's 1X covariance (the Jacobian of W with respect to all real components,
by central differences; within a run the keyphasor's phase error is common to its probes, between runs independent).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from amb_validate.errors import AmbValidateWarning, InputError

#: a trial run whose 1X change is below this many times its noise is warned about
TRIAL_EFFECT_MIN = 3.0
#: influence matrices whose columns are this close to parallel (condition number, weighted) are refused
MAX_CONDITION = 1e6


class WeakTrialWarning(AmbValidateWarning):
    """A trial weight changed the 1X response by less than :data:`TRIAL_EFFECT_MIN` times its noise: its
    influence coefficients, and the correction, are mostly noise (use a larger trial weight)."""


@dataclass
class InfluenceFit:
    """Measured influence coefficients and the correction they give.

    Attributes
    ----------
    planes : (P,) plane positions z [m];  design : (P, K) the trial design 𝐓 [kg m]
    influence : (n, P) complex A [m per kg m];  influence_std : (n, P) isotropic std of each coefficient's
        components [m per kg m]
    correction : (P,) complex W [kg m];  correction_cov : (2P, 2P) covariance of (Re W_1, Im W_1, ...) [kg² m²]
    residual : (n,) complex R_0 + A W [m] (predicted after correction);  reference : (n,) complex R_0 [m]
    trial_effect : (K,) |R_k − R_0| over its noise [-];  condition : of the weighted A [-]
    chi2_dof : weighted residual sum of squares per degree of freedom
    """

    planes: np.ndarray
    design: np.ndarray
    influence: np.ndarray
    influence_std: np.ndarray
    correction: np.ndarray
    correction_cov: np.ndarray
    residual: np.ndarray
    reference: np.ndarray
    trial_effect: np.ndarray
    condition: float
    chi2_dof: float


def trial_design(weights, *, tol: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """(planes z (P,) [m], design 𝐓 (P, K) complex [kg m]) of trial weights (``Weight``), planes in order of z."""
    planes: list[float] = []
    for w in weights:
        if not any(abs(w.plane - z) <= tol for z in planes):
            planes.append(w.plane)
    planes.sort()
    t = np.zeros((len(planes), len(weights)), dtype=complex)
    for k, w in enumerate(weights):
        p = next(i for i, z in enumerate(planes) if abs(w.plane - z) <= tol)
        t[p, k] = w.unbalance
    return np.array(planes), t


def check_design(weights, *, tol: float = 1e-6, angle_tol: float = math.radians(0.5)) -> None:
    """InputError for trial weights that measure one direction twice (same plane, same angle): the influence
    matrix would be singular (two planes meant, both weights in one) or the second run adds nothing."""
    for i in range(len(weights)):
        for j in range(i + 1, len(weights)):
            a, b = weights[i], weights[j]
            d_angle = abs((a.angle - b.angle + math.pi) % (2 * math.pi) - math.pi)
            if abs(a.plane - b.plane) <= tol and d_angle <= angle_tol:
                from amb_validate.balance.weights import plane_label

                raise InputError(f"trial runs {i + 1} and {j + 1} put their weights in the same plane ({plane_label(a.plane)}) "
                                 f"at the same angle ({math.degrees(a.angle) % 360:g} deg): the second measures no new "
                                 "direction and the influence matrix is singular; give each trial its plane "
                                 "(G:MM:DEG:PLANE, plane z in mm) or another angle")


def influence_from_runs(r0: np.ndarray, runs: np.ndarray, design: np.ndarray) -> np.ndarray:
    """A = D 𝐓⁺ (module docstring): ``r0`` (n,), ``runs`` (K, n), ``design`` (P, K) -> (n, P)."""
    d = (runs - r0[None, :]).T  # (n, K)
    return d @ np.linalg.pinv(design)


def weighted_correction(a: np.ndarray, r: np.ndarray, std: np.ndarray) -> np.ndarray:
    """W = argmin Σ |r + A W|² / σ² (complex weighted least squares) [kg m]."""
    w = 1.0 / std
    sol, *_ = np.linalg.lstsq(a * w[:, None], -r * w, rcond=None)
    return sol


def weighted_condition(a: np.ndarray, std: np.ndarray) -> float:
    s = np.linalg.svd(a / std[:, None], compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else math.inf


def fit_influence(r0: np.ndarray, cov0: np.ndarray, runs: np.ndarray, covs: np.ndarray, weights) -> InfluenceFit:
    """The influence coefficients, correction and uncertainties of a reference and K trial runs.

    Parameters
    ----------
    r0 : (n,) complex reference 1X [m];  cov0 : (n, 2, 2) their covariances [m²], or the (2n, 2n) covariance of
        all their (Re, Im) components (with a phase error common to a run's probes: OneX.full_cov)
    runs : (K, n) complex trial runs' 1X [m];  covs : (K, n, 2, 2) or (K, 2n, 2n)
    weights : K trial weights (``Weight``), one per run

    Raises
    ------
    InputError  a singular design or influence matrix (planes the probes cannot tell apart)
    """
    check_design(weights)
    planes, design = trial_design(weights)
    if np.linalg.matrix_rank(design) < design.shape[0]:
        raise InputError("the trial weights do not span their planes (a singular trial design)")
    cov0 = _as_full(cov0)
    covs = [_as_full(c) for c in covs]
    d0 = np.diag(cov0)
    std0 = np.sqrt(0.5 * (d0[0::2] + d0[1::2]))
    a = influence_from_runs(r0, runs, design)
    cond = weighted_condition(a, std0)
    if not cond < MAX_CONDITION:
        raise InputError(f"the influence coefficients of the {len(planes)} planes are (nearly) parallel (condition "
                         f"number {cond:.3g}): the probes cannot tell the planes apart, the influence matrix is "
                         "singular; use fewer planes or planes farther apart")
    equal = np.ones_like(std0)
    w = weighted_correction(a, r0, equal)
    res = r0 + a @ w
    n, p = a.shape
    dof = max(2 * n - 2 * p, 1)
    chi2 = float(np.sum(np.abs(res / std0) ** 2) / dof)
    # first-order propagation: W and A as functions of every real input component
    x0 = np.concatenate([_real(r0)] + [_real(r) for r in runs])

    def unpack(x):
        z = x[0::2] + 1j * x[1::2]
        return z[:n], z[n:].reshape(len(runs), n)

    def outputs(x):
        rr0, rr = unpack(x)
        aa = influence_from_runs(rr0, rr, design)
        ww = weighted_correction(aa, rr0, equal)
        return np.concatenate([_real(ww), _real(aa.reshape(-1))])

    from scipy.linalg import block_diag

    cov_in = block_diag(cov0, *covs)  # runs are independent; a run's probes share its keyphasor's phase error
    jac = _jacobian(outputs, x0, np.sqrt(np.diag(cov_in)))
    cov_out = jac @ cov_in @ jac.T
    cov_w = cov_out[: 2 * p, : 2 * p]
    a_var = np.diag(cov_out)[2 * p:].reshape(-1, 2)
    a_std = np.sqrt(0.5 * a_var.sum(axis=1)).reshape(n, p)
    effect = _trial_effect(r0, cov0, runs, covs)
    return InfluenceFit(planes=planes, design=design, influence=a, influence_std=a_std, correction=w,
                        correction_cov=cov_w, residual=res, reference=r0, trial_effect=effect, condition=cond,
                        chi2_dof=chi2)


def _as_full(cov) -> np.ndarray:
    """A (n, 2, 2) stack of blocks as the (2n, 2n) block-diagonal matrix; a (2n, 2n) matrix as it is."""
    cov = np.asarray(cov, dtype=float)
    return _block_diag(cov.reshape(-1, 2, 2)) if cov.ndim == 3 else cov


def _trial_effect(r0, cov0, runs, covs) -> np.ndarray:
    """|R_k − R_0| / sqrt(E|noise of R_k − R_0|²) per trial run."""
    out = []
    for r, c in zip(runs, covs):
        noise = math.sqrt(float(np.trace(cov0) + np.trace(c)))
        out.append(float(np.linalg.norm(r - r0)) / max(noise, 1e-300))
    return np.array(out)


def _real(z) -> np.ndarray:
    z = np.asarray(z, dtype=complex).reshape(-1)
    out = np.empty(2 * z.size)
    out[0::2], out[1::2] = z.real, z.imag
    return out


def _block_diag(blocks: np.ndarray) -> np.ndarray:
    n = blocks.shape[0]
    out = np.zeros((2 * n, 2 * n))
    for i in range(n):
        out[2 * i:2 * i + 2, 2 * i:2 * i + 2] = blocks[i]
    return out


def _jacobian(f, x0, scale) -> np.ndarray:
    """Central differences with steps of 1e-3 of each input's standard deviation (the outputs are smooth,
    rational functions of the inputs away from a singular design)."""
    cols = []
    for i in range(x0.size):
        h = 1e-3 * max(scale[i], 1e-30)
        e = np.zeros_like(x0)
        e[i] = h
        cols.append((f(x0 + e) - f(x0 - e)) / (2 * h))
    return np.column_stack(cols)


def propagate_linear(matrix: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """M Σ Mᵀ."""
    return matrix @ cov @ matrix.T


__all__ = ["WeakTrialWarning", "InfluenceFit", "fit_influence", "trial_design", "check_design", "influence_from_runs",
           "weighted_correction", "weighted_condition", "TRIAL_EFFECT_MIN", "MAX_CONDITION"]
