"""Least-squares unbalance from the 1X response and the model's influence coefficients.

What balancing engineers do (the influence-coefficient method, e.g. ISO 21940-13 / Goodman 1964): the
measured synchronous vectors X_i (one per probe, keyphasor-referenced) are linear in the unbalance,
X_i = C_c,i u_c + C_s,i u_s, with the influence coefficients C from the model; the unbalance is the
(weighted) least-squares solution over all probes.  Here the influence coefficients come from the
closed-form linear response (:func:`amb_validate.model.frequency_response.unbalance_response`) when the
model is linear without blocks, and otherwise from three simulations of the full model (no unbalance,
u_c only, u_s only) started on the linear steady state and fitted over whole revolutions.

Phase convention: z = mean + Re(X e^{jφ}), φ the shaft angle (0 at the keyphasor mark); the unbalance
u_c + j u_s = m_r e_r e^{jβ}.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from amb_validate.model import frequency_response as fr
from amb_validate.model.params import Params

#: simulated time before the influence-coefficient fit [s] (after a start on the linear steady state)
SIM_RUN_IN = 0.05
#: revolutions fitted in each influence-coefficient simulation
SIM_FIT_REVOLUTIONS = 10


@dataclass
class LeastSquaresUnbalance:
    """The least-squares unbalance (1X influence coefficients).

    Attributes
    ----------
    u : (2,) (u_c, u_s) = m_r e_r (cos β, sin β) [kg m];  cov : (2, 2) its covariance [kg² m²]
    phasors : (m,) complex measured 1X vectors [m];  influence : (m, 2) complex C_c, C_s [m/(kg m)]
    residual : (m,) complex X − C u [m];  chi2_dof : weighted residual sum of squares per degree of freedom
        (the covariance is scaled by it when it exceeds 1, as for a fit whose scatter exceeds the noise)
    method : "closed form" or "simulation";  mass : m_r [kg];  phase_known : keyphasor-referenced
    """

    u: np.ndarray
    cov: np.ndarray
    phasors: np.ndarray
    influence: np.ndarray
    residual: np.ndarray
    chi2_dof: float
    method: str
    mass: float
    phase_known: bool = True
    channels: tuple = field(default_factory=tuple)
    #: the phase's 95 % interval with the keyphasor timing (:func:`amb_validate.metrics.phase.phase_interval`),
    #: set by ``identify``
    phase_parts: dict | None = None
    #: the couple unbalance (c_c, c_s) = |C| (cos γ, sin γ) [kg m²] and the joint covariance of (u_c, u_s, c_c,
    #: c_s) when it was estimated (:func:`amb_validate.ident.couple.least_squares_static_couple`), else None
    couple: np.ndarray | None = None
    full_cov: np.ndarray | None = None
    couple_phase_parts: dict | None = None

    @property
    def couple_magnitude(self) -> float:
        """|C| [kg m²] (NaN when the couple was not estimated)."""
        return float(math.hypot(*self.couple)) if self.couple is not None else float("nan")

    @property
    def couple_magnitude_std(self) -> float:
        if self.couple is None:
            return float("nan")
        g = self.couple / max(self.couple_magnitude, 1e-300)
        return float(math.sqrt(max(g @ self.full_cov[2:4, 2:4] @ g, 0.0)))

    @property
    def couple_phase(self) -> float:
        """γ [rad] in [0, 2π) (NaN without a keyphasor or a couple)."""
        from amb_validate.metrics.phase import wrap_positive

        if self.couple is None or not self.phase_known:
            return float("nan")
        return wrap_positive(math.atan2(self.couple[1], self.couple[0]))

    @property
    def couple_phase_std(self) -> float:
        if self.couple is None or not self.phase_known:
            return float("nan")
        g = np.array([-self.couple[1], self.couple[0]]) / max(self.couple_magnitude**2, 1e-300)
        return float(math.sqrt(max(g @ self.full_cov[2:4, 2:4] @ g, 0.0)))

    @property
    def magnitude(self) -> float:
        """m_r e_r [kg m]."""
        return float(math.hypot(*self.u))

    @property
    def eccentricity(self) -> float:
        """e_r [m]."""
        return self.magnitude / self.mass

    @property
    def phase(self) -> float:
        """β [rad] in [0, 2π) (the package's convention, :mod:`amb_validate.metrics.phase`; NaN without a
        keyphasor)."""
        from amb_validate.metrics.phase import wrap_positive

        return wrap_positive(math.atan2(self.u[1], self.u[0])) if self.phase_known else float("nan")

    @property
    def magnitude_std(self) -> float:
        g = self.u / max(self.magnitude, 1e-300)
        return float(math.sqrt(max(g @ self.cov @ g, 0.0)))

    @property
    def phase_std(self) -> float:
        r2 = max(self.magnitude**2, 1e-300)
        g = np.array([-self.u[1], self.u[0]]) / r2
        return float(math.sqrt(max(g @ self.cov @ g, 0.0))) if self.phase_known else float("nan")

    def to_dict(self) -> dict:
        return {
            "method": self.method,
            "unbalance_kg_m": self.magnitude,
            "unbalance_std_kg_m": self.magnitude_std,
            "eccentricity_m": self.eccentricity,
            "phase_rad": self.phase,
            "phase_std_rad": self.phase_std,
            "unbalance_cos_kg_m": float(self.u[0]),
            "unbalance_sin_kg_m": float(self.u[1]),
            "chi2_per_dof": self.chi2_dof,
            "phase_interval_parts": self.phase_parts,
        } | ({} if self.couple is None else {
            "couple_kg_m2": self.couple_magnitude,
            "couple_std_kg_m2": self.couple_magnitude_std,
            "couple_phase_rad": self.couple_phase,
            "couple_phase_std_rad": self.couple_phase_std,
            "couple_cos_kg_m2": float(self.couple[0]),
            "couple_sin_kg_m2": float(self.couple[1]),
            "couple_phase_interval_parts": self.couple_phase_parts,
            "covariance": self.full_cov.tolist(),
        })


def measured_phasors(data, sigma) -> tuple[np.ndarray, np.ndarray]:
    """1X vectors X (m,) [m] of the window (mean + 1X..3X least squares on the model's shaft angle) and
    the standard deviation of each real component [m] from the noise σ (m,) [m]."""
    phi = data.shaft_angle
    cols = [np.ones_like(phi)]
    for k in (1, 2, 3):
        cols += [np.cos(k * phi), np.sin(k * phi)]
    basis = np.column_stack(cols)
    coef, *_ = np.linalg.lstsq(basis, data.z, rcond=None)
    phasor = coef[1] - 1j * coef[2]
    cov_unit = np.linalg.inv(basis.T @ basis)
    comp_std = np.sqrt(np.array([cov_unit[1, 1], cov_unit[2, 2]]))[None, :] * np.asarray(sigma)[:, None]
    return phasor, comp_std


def influence_closed_form(params: Params, omega: float, channel_index) -> np.ndarray:
    """(m, 2) complex response per unit u_c and u_s [m/(kg m)] of the linear model without blocks."""
    mr = params.rotor.mass
    out = []
    for beta in (0.0, 0.5 * math.pi):
        p = params.replace(rotor__unbalance_eccentricity=1.0 / mr, rotor__unbalance_phase=beta,
                           allow_outside_ranges=True)  # a unit unbalance (linear superposition), not a rotor
        out.append(fr.unbalance_response(p, omega)[channel_index])
    return np.column_stack(out)


def influence_of_matrix(a_ss: np.ndarray, params: Params, omega: float, channel_index) -> np.ndarray:
    """(m, 2) complex 1X response per unit u_c and u_s [m/(kg m)] of the linear system ẏ = A y + B f with
    the unbalance force on the rotor's translations (the layout of ``frequency_response``): the influence
    coefficients of any state matrix, e.g. the nonlinear law's tangent."""
    from amb_validate.model.rotor import mass_matrix, planes_from_centre

    n = a_ss.shape[0]
    b = np.zeros(n, dtype=complex)
    b[4:8] = np.linalg.inv(mass_matrix(params.rotor)) @ (omega**2 * np.array([1.0, -1j, 0.0, 0.0]))
    y_hat = np.linalg.solve(1j * omega * np.eye(n) - a_ss, b)
    c = planes_from_centre(params.rotor.sensor_half_span)[np.asarray(channel_index)] @ y_hat[:4]
    return np.column_stack([c, 1j * c])


def influence_simulated(params: Params, omega: float, channel_index, *, blocks: bool, scale: float,
                        sample_rate: float = 50_000.0) -> np.ndarray:
    """(m, 2) complex influence coefficients from three simulations of the full model (one batch)."""
    mr = params.rotor.mass
    probes = [params.replace(rotor__unbalance_eccentricity=math.hypot(u_c, u_s) / mr,
                             rotor__unbalance_phase=math.atan2(u_s, u_c), allow_outside_ranges=True)  # a probe unbalance
              for u_c, u_s in ((0.0, 0.0), (scale, 0.0), (0.0, scale))]
    ph = steady_1x_batch(params, probes, omega, channel_index, blocks=blocks, sample_rate=sample_rate)
    return np.column_stack([(ph[1] - ph[0]) / scale, (ph[2] - ph[0]) / scale])


def steady_1x_batch(params: Params, probes, omega: float, channel_index, *, blocks: bool,
                    sample_rate: float = 50_000.0) -> np.ndarray:
    """(len(probes), m) complex 1X [m] of the full model with each of ``probes`` (Params differing from
    ``params`` in their unbalance only), simulated in one batch: each run started on its linear steady state
    (the blocks pinned), run in for SIM_RUN_IN and fitted on [1, cos φ, sin φ] over SIM_FIT_REVOLUTIONS."""
    from amb_validate.model.contact import initial_blocks, state_layout
    from amb_validate.sim.simulate import pack_params, simulate_batch

    lay = state_layout(params, blocks=blocks)
    rows, y0s = [], []
    for p in probes:
        rows.append(pack_params(p, omega=omega, blocks=blocks))
        y_static, y_hat = fr.linear_steady_state(p, omega)
        y_lin = y_static + y_hat.real
        y0 = np.zeros(lay.n_state)
        y0[0:8] = y_lin[0:8]
        if lay.has_pid:
            y0[lay.pid_int] = y_lin[8:12]
            y0[lay.pid_filt] = y_lin[12:16]
        if lay.has_blocks:
            pos, vel = initial_blocks(p.replace(options=p.options.replace(initial_blocks="pinned")),
                                      y0[0:4], y0[4:8], omega)
            y0[lay.block_pos], y0[lay.block_vel] = pos.ravel(), vel.ravel()
        y0s.append(y0)
    period = 2 * math.pi / omega
    t_fit = SIM_RUN_IN + np.arange(int(round(SIM_FIT_REVOLUTIONS * period * sample_rate))) / sample_rate
    t_out = np.concatenate([[0.0], t_fit])
    res = simulate_batch(np.array(rows), base=params, t_out=t_out, y0=np.array(y0s), blocks=blocks,
                         rpm=omega * 30 / math.pi)
    disp = res.displacement[:, 1:].reshape(len(probes), -1, 4)[:, :, channel_index]
    phi = omega * t_fit
    basis = np.column_stack([np.ones_like(phi), np.cos(phi), np.sin(phi)])
    coef = np.linalg.lstsq(basis, disp.transpose(1, 0, 2).reshape(len(phi), -1), rcond=None)[0]
    return (coef[1] - 1j * coef[2]).reshape(len(probes), -1)


def least_squares_unbalance(data, params: Params, sigma, *, blocks: bool, method: str = "auto",
                            scale: float | None = None) -> LeastSquaresUnbalance:
    """Weighted least-squares unbalance from the window's 1X vectors.

    Parameters
    ----------
    data : FilterData (:func:`amb_validate.ident._data.filter_data`)
    params : the model;  sigma : (m,) noise per channel [m];  blocks : model with blocks
    method : "closed form", "simulation" or "auto" (closed form for a linear law without blocks)
    scale : unbalance of the influence simulations [kg m] (default the parameter file's m_r e_r)
    """
    x, comp_std = measured_phasors(data, sigma)
    linear = params.options.amb_force_law in ("stiffness_damping", "dynamic_stiffness", "pid")
    if method == "auto":
        method = "closed form" if (linear and not blocks) else "simulation"
    if method == "closed form":
        c = influence_closed_form(params, data.omega, data.channel_index)
    else:
        # the full model is not exactly linear (magnet force, contacts): the influence coefficients are
        # taken at the size of the unbalance found by a first pass, as a balancer's trial weight would be
        ue = scale or params.rotor.mass * params.rotor.unbalance_eccentricity
        c = influence_simulated(params, data.omega, data.channel_index, blocks=blocks, scale=ue)
        if scale is None:
            first = _solve(x, comp_std, c)[0]
            if np.hypot(*first) > 0:
                c = influence_simulated(params, data.omega, data.channel_index, blocks=blocks,
                                        scale=float(np.hypot(*first)))
    u, cov, r, chi2 = _solve(x, comp_std, c)
    m = x.shape[0]
    return LeastSquaresUnbalance(u=u, cov=cov, phasors=x, influence=c, residual=r[:m] + 1j * r[m:], chi2_dof=chi2,
                                 method=method, mass=params.rotor.mass, phase_known=data.phase_known,
                                 channels=data.channels)


def solve_weighted(x: np.ndarray, comp_std: np.ndarray, g: np.ndarray):
    """Weighted least squares of the real-linear map [Re X; Im X] = [Re G; Im G] v for k unknowns:
    (v (k,), cov (k, k), residual (2m,), χ²/dof); the covariance is scaled by χ²/dof when the scatter exceeds
    the noise (the static unbalance: k = 2; with the couple: k = 4)."""
    a = np.vstack([g.real, g.imag])
    b = np.concatenate([x.real, x.imag])
    w = 1.0 / np.concatenate([comp_std[:, 0], comp_std[:, 1]]) ** 2
    aw = a * w[:, None]
    cov = np.linalg.inv(a.T @ aw)
    v = cov @ (aw.T @ b)
    r = b - a @ v
    chi2 = float(np.sum(w * r * r) / max(b.size - a.shape[1], 1))
    return v, cov * max(chi2, 1.0), r, chi2


def _solve(x, comp_std, c):
    """:func:`solve_weighted` for the static unbalance (u_c, u_s): ``c`` the (m, 2) complex coefficients."""
    return solve_weighted(x, comp_std, c)
