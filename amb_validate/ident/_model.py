"""The filter's view of the model: augmented state, packed parameters, measurement matrix and prior.

Filter state (physical units)::

    x = [ y (the simulator's state, docs/model_equations.md layout),
          u_c, u_s        unbalance pair m_r e_r cos β, m_r e_r sin β [kg m]
          c_c, c_s        couple unbalance |C| cos γ, |C| sin γ [kg m²]   — only when estimated ("couple")
          ln K_s          contact stiffness, natural log of [N/m^(10/9)]   — only when estimated
          o_1 … o_m ]     probe offsets (the probe's electrical zero minus the bearing centre) [m]

The unbalance is estimated as the pair (m e cos β, m e sin β): the model is linear in it (the force is
ω² (u_c cos φ − u_s sin φ, u_c sin φ + u_s cos φ)), its prior is rotation-invariant, and the phase never
wraps; e_r = |u|/m_r and β = atan2(u_s, u_c) are what the packed parameter vector takes.  The contact
stiffness enters as its logarithm: it is positive, and what the data could tell is a factor, not a
difference.  The probe offsets are nuisance constants: a real probe's zero is never exactly the bearing
centre, and without them a 1 µm zero error would have to be explained by the dynamics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from amb_validate.errors import InputError, ParameterError
from amb_validate.model import frequency_response as fr
from amb_validate.model.contact import block_planes, initial_blocks, initial_state, state_layout
from amb_validate.model.params import Params
from amb_validate.model.rotor import axis_displacement, planes_from_centre, sensing_half_span
from amb_validate.sim import kernels as K
from amb_validate.sim.simulate import option_codes, pack_params, tolerance_vectors

#: what ``identify(estimate=...)`` accepts ("couple": the couple unbalance beside the static one)
ESTIMABLE = ("unbalance", "couple", "contact_stiffness")
#: prior standard deviation of ln K_s: one decade (Hertz stiffnesses for a given pair of steel parts
#: computed with different contact theories and radii spread over about that much)
DEFAULT_LOG_STIFFNESS_STD = math.log(10.0)
#: prior standard deviation of each unbalance component, in units of the parameter file's m_r e_r
DEFAULT_UNBALANCE_PRIOR = 10.0
#: prior standard deviation of each probe offset [m]
DEFAULT_OFFSET_STD = 5e-6
#: a filter mean whose block penetrates its wall by more than this fraction of the radial clearance is
#: projected back onto the wall (FilterModel.project_blocks); the model's domain ends at the whole clearance
PROJECT_FRACTION = 0.25


@dataclass(frozen=True)
class Settings:
    """Tuning of the filter (all SI).

    Attributes
    ----------
    unbalance_prior_std : prior std of each unbalance component [kg m] (prior mean 0: no direction preferred)
    log_stiffness_prior : (mean, std) of ln K_s [ln(N/m^(10/9))]
    offset_std : prior std of each probe offset [m]
    parameter_drift : random-walk std of each parameter per √s, as a fraction of its prior std [1/√s]
    force_noise : white force noise on the rotor's x and y, one-sided amplitude density [N/√Hz]
        (unmodelled forces; the model error allowance of the rotor state)
    alpha, beta, kappa : Merwe scaled sigma-point parameters
    rtol, atol : integration tolerances of the propagation (as ``simulate``)
    start : "steady" (the record is in steady state; state from the first revolution) or "model" (the
        record starts at the model's initial state, bearings switched on at record time 0)
    """

    unbalance_prior_std: float
    log_stiffness_prior: tuple
    offset_std: float
    parameter_drift: float
    force_noise: float
    alpha: float
    beta: float
    kappa: float
    rtol: float
    atol: float
    start: str
    #: prior std of each couple-unbalance component [kg m²] (used when the couple is estimated)
    couple_prior_std: float = 0.0


class FilterModel:
    """Augmented state layout, kernel inputs and measurement matrix for one identification.

    Parameters
    ----------
    params : Params  the filter's model (its unbalance and K_s are only the prior's scale, never a value)
    omega : shaft speed [rad/s];  blocks : model the assault blocks
    estimate : names from :data:`ESTIMABLE`;  channel_index : measured channels (0..3 of X_c)
    """

    def __init__(self, params: Params, *, omega: float, blocks: bool, estimate, channel_index, rtol, atol,
                 pinned_blocks: bool | None = None, unbalance_mass: float | None = None):
        unknown = sorted(set(estimate) - set(ESTIMABLE))
        if unknown:
            raise ParameterError(f"cannot estimate {', '.join(unknown)}; choose from {', '.join(ESTIMABLE)}")
        if "unbalance" not in estimate:
            raise ParameterError("the unbalance is always estimated (it drives the response); "
                                 "estimate=('unbalance', ...)")
        self.params = params
        #: m_r of e_r = |u| / m_r (the rotor's own mass, also when the filter's model carries pinned blocks)
        self.unbalance_mass = float(params.rotor.mass if unbalance_mass is None else unbalance_mass)
        self.omega = float(omega)
        self.blocks = bool(blocks)
        #: the blocks sit pinned on the walls of turning holes (the steady state at speed)
        self.pinned_blocks = (self.blocks and params.options.holes_rotate) if pinned_blocks is None else bool(pinned_blocks)
        self.estimate = tuple(e for e in ESTIMABLE if e in estimate)
        self.layout = state_layout(params, blocks=blocks)
        self.n_model = self.layout.n_state
        k = self.n_model
        self.i_unbalance = slice(k, k + 2)
        k += 2
        self.i_couple = None
        if "couple" in self.estimate:
            self.i_couple = slice(k, k + 2)
            k += 2
        self.i_log_stiffness = None
        if "contact_stiffness" in self.estimate:
            self.i_log_stiffness = k
            k += 1
        self.channel_index = np.asarray(channel_index, dtype=np.int64)
        m = self.channel_index.shape[0]
        self.i_offsets = slice(k, k + m)
        self.n = k + m
        self.packed = pack_params(params, omega=self.omega, blocks=blocks)
        self.opts = option_codes(params.options, n_blocks=self.layout.n_blocks)
        self.rtol_vec, self.atol_vec = tolerance_vectors(params, omega=self.omega, blocks=blocks, rtol=rtol, atol=atol)
        self.c_sensor = planes_from_centre(params.rotor.sensor_half_span)[self.channel_index]  # (m, 4)
        self.H = np.zeros((m, self.n))
        self.H[:, 0:4] = self.c_sensor
        self.H[:, self.i_offsets] = np.eye(m)

    @property
    def parameter_names(self) -> list[str]:
        names = ["unbalance_cos", "unbalance_sin"]
        if self.i_couple is not None:
            names += ["couple_cos", "couple_sin"]
        if self.i_log_stiffness is not None:
            names.append("log_contact_stiffness")
        return names

    @property
    def parameter_index(self) -> np.ndarray:
        idx = [self.i_unbalance.start, self.i_unbalance.start + 1]
        if self.i_couple is not None:
            idx += [self.i_couple.start, self.i_couple.start + 1]
        if self.i_log_stiffness is not None:
            idx.append(self.i_log_stiffness)
        return np.asarray(idx, dtype=np.int64)

    def state_names(self) -> list[str]:
        from amb_validate.sim.checks import _state_names

        names = _state_names(self.params, self.blocks)
        names += ["unbalance_cos", "unbalance_sin"]
        if self.i_couple is not None:
            names += ["couple_cos", "couple_sin"]
        if self.i_log_stiffness is not None:
            names.append("log_contact_stiffness")
        return names + [f"offset {c}" for c in self.channel_index]

    def kernel_inputs(self, x: np.ndarray, t: float = 0.0):
        """States (N, n_model) and packed parameter rows (N, n_par) of sigma points x (N, n) at kernel
        time t [SI]: the simulator's absolute coordinates (see :meth:`equilibrium_shift`)."""
        y = np.array(x[:, : self.n_model])
        rows = np.repeat(self.packed[None, :], x.shape[0], axis=0)
        u_c, u_s = x[:, self.i_unbalance.start], x[:, self.i_unbalance.start + 1]
        rows[:, K.P_ER] = np.hypot(u_c, u_s) / self.params.rotor.mass
        rows[:, K.P_UPHASE] = np.arctan2(u_s, u_c)
        if self.i_couple is not None:  # the kernels take the couple as its shaft-frame components
            rows[:, K.P_UCX], rows[:, K.P_UCY] = x[:, self.i_couple.start], x[:, self.i_couple.start + 1]
        if self.i_log_stiffness is not None:
            rows[:, K.P_KS] = np.exp(x[:, self.i_log_stiffness])
            y += self.equilibrium_shift(x[:, self.i_log_stiffness], t)
        return np.ascontiguousarray(y), np.ascontiguousarray(rows)

    def filter_states(self, y: np.ndarray, x: np.ndarray, t: float) -> np.ndarray:
        """Sigma points x (N, n) with their model part replaced by kernel states y (N, n_model) at time t."""
        out = x.copy()
        out[:, : self.n_model] = y
        if self.i_log_stiffness is not None:
            out[:, : self.n_model] -= self.equilibrium_shift(x[:, self.i_log_stiffness], t)
        return out

    def equilibrium_shift(self, log_k: np.ndarray, t: float) -> np.ndarray:
        """(N, n_model) offset of the kernel's block coordinates from the filter's.

        With the contact stiffness estimated and the holes turning, a pinned block's equilibrium
        penetration δ₀ = (m_s ω² (r_p + R_h − R_s)/K_s)^(9/10) depends on K_s.  The filter holds every block
        *relative to that equilibrium* (its kernel position minus δ₀(K_s) along the hole's radial direction,
        velocity likewise): the pinned state is then the same filter state whatever K_s, and a sigma point
        with another K_s does not start its blocks a micrometre off their equilibrium — which would ring the
        ~70 kHz contact mode and make the filter read information on K_s that the data do not hold."""
        shift = np.zeros((log_k.shape[0], self.n_model))
        if not self.pinned_blocks:
            return shift
        bl = self.params.blocks
        load = bl.mass * self.omega**2 * (bl.pitch_radius + bl.clearance)
        delta0 = (load / np.exp(log_k)) ** (1.0 / K.HERTZ_EXPONENT)  # (N,)
        psi = np.asarray(bl.hole_angles_left + bl.hole_angles_right, dtype=float) + self.omega * t
        radial = np.column_stack([np.cos(psi), np.sin(psi)]).ravel()  # interleaved x, y per block
        tangential = self.omega * np.column_stack([-np.sin(psi), np.cos(psi)]).ravel()
        shift[:, self.layout.block_pos] = delta0[:, None] * radial[None, :]
        shift[:, self.layout.block_vel] = delta0[:, None] * tangential[None, :]
        return shift

    def project_blocks(self, x: np.ndarray, t: float) -> tuple[np.ndarray, int]:
        """The filter mean x (n,) with every block that the update pushed far into its wall (δ beyond
        :data:`PROJECT_FRACTION` of the radial clearance, where the model's domain ends at the whole
        clearance) put back where the model says it is: on the wall of its turning hole, co-moving (the
        pinned state, :func:`amb_validate.model.contact.initial_blocks`), or, holes that do not turn,
        on the wall with the hole's velocity.  The estimate-projection method of constrained Kalman
        filtering (Simon & Chia, IEE Proc. Control Theory Appl. 149, 2002); the covariance is kept.
        Returns (x, number of blocks projected)."""
        from amb_validate.model.contact import penetration

        if not self.blocks or self.i_log_stiffness is not None:
            return x, 0
        lay, p = self.layout, self.params
        q, qd = x[0:4], x[4:8]
        pos = x[lay.block_pos].reshape(-1, 2)
        vel = x[lay.block_vel].reshape(-1, 2)
        pen = penetration(p, q, qd, pos, vel, t, self.omega)
        bad = pen.delta > PROJECT_FRACTION * p.blocks.clearance
        if not bad.any():
            return x, 0
        if p.options.holes_rotate:
            pin_pos, pin_vel = initial_blocks(p.replace(options=p.options.replace(initial_blocks="pinned")), q, qd,
                                              self.omega, t)
        else:
            from amb_validate.model.contact import hole_centres

            centres, centre_vel = hole_centres(p, q, qd, t, self.omega)
            pin_pos, pin_vel = centres + p.blocks.clearance * pen.normal, centre_vel
        pos, vel = pos.copy(), vel.copy()
        pos[bad], vel[bad] = pin_pos[bad], pin_vel[bad]
        out = x.copy()
        out[lay.block_pos], out[lay.block_vel] = pos.ravel(), vel.ravel()
        return out, int(bad.sum())

    # ---- prior -----------------------------------------------------------------------------------

    def block_offsets_for(self, dq: np.ndarray, dqdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Shift of every block (position, velocity; interleaved x, y) that keeps it where it is in its
        hole when the rotor coordinates change by dq, dq̇ (the blocks ride with their plane)."""
        z = block_planes(self.params)
        ax, ay = axis_displacement(dq, z)
        vx, vy = axis_displacement(dqdot, z)
        return np.column_stack([ax, ay]).ravel(), np.column_stack([vx, vy]).ravel()


def _rotor_column(model: FilterModel, dq, dqdot) -> np.ndarray:
    """A prior factor moving the rotor by (dq, dq̇) with everything that follows it deterministically:
    the PID derivative filter (w ≈ s − τd ṡ) and the blocks riding in their holes."""
    v = np.zeros(model.n)
    v[0:4] = dq
    v[4:8] = dqdot
    lay = model.layout
    if lay.has_pid:
        t_s = planes_from_centre(sensing_half_span(model.params))
        v[lay.pid_filt] = t_s @ dq - model.params.amb.tau_d * (t_s @ dqdot)
    if lay.has_blocks:
        pos, vel = model.block_offsets_for(dq, dqdot)
        v[lay.block_pos] = pos
        v[lay.block_vel] = vel
    return v


def _first_revolution_fit(z, phi, omega, n_fit):
    """Mean + 1X + 2X least squares over the first ``n_fit`` samples; value, rate and 1X phasor at the
    first sample, and the residual std per channel."""
    ph = phi[:n_fit]
    basis = np.column_stack([np.ones(n_fit), np.cos(ph), np.sin(ph), np.cos(2 * ph), np.sin(2 * ph)])
    coef, *_ = np.linalg.lstsq(basis, z[:n_fit], rcond=None)
    resid = z[:n_fit] - basis @ coef
    dof = max(n_fit - basis.shape[1], 1)
    res_std = np.sqrt(np.sum(resid**2, axis=0) / dof)
    p0 = phi[0]
    b0 = np.array([1.0, math.cos(p0), math.sin(p0), math.cos(2 * p0), math.sin(2 * p0)])
    db0 = omega * np.array([0.0, -math.sin(p0), math.cos(p0), -2 * math.sin(2 * p0), 2 * math.cos(2 * p0)])
    phasor_1x = coef[1] - 1j * coef[2]  # z = mean + Re(X e^{jφ}) + ...
    return b0 @ coef, db0 @ coef, coef[0], phasor_1x, res_std


def prior(model: FilterModel, data, sigma: np.ndarray, settings: Settings):
    """Prior mean x0 (n,) and covariance P0 (n, n) at the first sample, in physical units.

    The covariance is built as L Lᵀ from independent factors, so that quantities the model ties together
    stay tied (the PID derivative filter to the sensed displacement, the blocks to their holes, the
    rotor position to the probe offsets through z = C q + o): a prior that broke those ties would start
    sigma points far from any state the model can be in.
    """
    params = model.params
    lay = model.layout
    omega = model.omega
    c = model.c_sensor
    m = c.shape[0]
    c_pinv = np.linalg.pinv(c)
    null = _null_space(c)
    t0 = float(data.kernel_time[0])
    x0 = np.zeros(model.n)
    cols = []

    q_eq = _equilibrium_q(params)
    samples_per_rev = int(math.ceil(2 * math.pi / omega * data.sample_rate))
    n_fit = int(min(data.n, max(samples_per_rev, 8)))
    z0, zdot0, zmean, phasor, res_std = _first_revolution_fit(data.z, data.shaft_angle, omega, n_fit)

    if settings.start == "model":
        y_init = initial_state(params, omega=omega, blocks=model.blocks)
        q0, qdot0 = y_init[0:4].copy(), y_init[4:8].copy()
        offsets = data.z[0] - c @ q0
        pos_std, vel_std = sigma, sigma * omega
    else:
        offsets = zmean - c @ q_eq
        q0 = c_pinv @ (z0 - offsets) + (np.eye(4) - c_pinv @ c) @ q_eq
        qdot0 = c_pinv @ zdot0
        fit_std = np.maximum(res_std, sigma) * math.sqrt(5.0 / n_fit)
        pos_std, vel_std = 3.0 * fit_std, 3.0 * 2.0 * omega * fit_std
    x0[0:4], x0[4:8] = q0, qdot0
    x0[model.i_offsets] = offsets

    # probe offsets: z = C q + o, so an offset moves the rotor the opposite way
    for i in range(m):
        e = np.zeros(m)
        e[i] = settings.offset_std
        v = _rotor_column(model, -c_pinv @ e, np.zeros(4)) if settings.start != "model" else np.zeros(model.n)
        v[model.i_offsets.start + i] = settings.offset_std
        cols.append(v)
    for i in range(m):  # position and velocity at the first sample
        e = np.zeros(m)
        e[i] = pos_std[i]
        cols.append(_rotor_column(model, c_pinv @ e, np.zeros(4)))
        e[i] = vel_std[i]
        cols.append(_rotor_column(model, np.zeros(4), c_pinv @ e))
    for j in range(null.shape[1]):  # rotor directions no probe sees (fewer than four channels)
        cols.append(_rotor_column(model, null[:, j] * settings.offset_std, np.zeros(4)))
        cols.append(_rotor_column(model, np.zeros(4), null[:, j] * settings.offset_std * omega))

    if lay.has_pid:
        _pid_prior(model, x0, cols, q0, qdot0, c_pinv, phasor, sigma, settings, float(data.shaft_angle[0]))
    if lay.has_blocks:
        _block_prior(model, x0, cols, q0, qdot0, t0, settings)

    for i in range(2):
        v = np.zeros(model.n)
        v[model.i_unbalance.start + i] = settings.unbalance_prior_std
        cols.append(v)
    if model.i_couple is not None:
        for i in range(2):
            v = np.zeros(model.n)
            v[model.i_couple.start + i] = settings.couple_prior_std
            cols.append(v)
    if model.i_log_stiffness is not None:
        mean, std = settings.log_stiffness_prior
        x0[model.i_log_stiffness] = mean
        v = np.zeros(model.n)
        v[model.i_log_stiffness] = std
        cols.append(v)
    factors = np.column_stack(cols)
    if model.i_log_stiffness is not None:  # blocks relative to their K_s-dependent equilibrium
        x0[: model.n_model] -= model.equilibrium_shift(np.array([x0[model.i_log_stiffness]]), t0)[0]
    return x0, factors @ factors.T


def _pid_prior(model, x0, cols, q0, qdot0, c_pinv, phasor, sigma, settings, phi0):
    """PID integral and derivative-filter states: static balance of the weight plus the synchronous
    part of the sensed motion (I = ∫s, w = s/(1 + jωτd) at 1X)."""
    params, lay, omega = model.params, model.layout, model.omega
    t_s = planes_from_centre(sensing_half_span(params))
    if settings.start == "model":
        x0[lay.pid_filt] = t_s @ q0
        for i in range(4):
            v = np.zeros(model.n)
            v[lay.pid_int.start + i] = float(np.max(sigma)) / omega
            cols.append(v)
        return
    y_static, _ = fr.linear_steady_state(params.replace(rotor__unbalance_eccentricity=0.0), omega)
    i_static = y_static[8:12]
    s_hat = t_s @ (c_pinv @ phasor)
    x0[lay.pid_int] = i_static + np.real(s_hat / (1j * omega) * np.exp(1j * phi0))
    x0[lay.pid_filt] = t_s @ q0 - params.amb.tau_d * (t_s @ qdot0)
    for i in range(4):
        v = np.zeros(model.n)
        # 30 % of the static value (the share of the weight each axis holds depends on the unknown
        # offsets) plus a synchronous amplitude's worth
        v[lay.pid_int.start + i] = 0.3 * abs(i_static[i]) + abs(s_hat[i]) / omega + float(np.max(sigma)) / omega
        cols.append(v)
        v = np.zeros(model.n)
        v[lay.pid_filt.start + i] = 1e-3 * float(np.max(sigma))
        cols.append(v)


def _block_prior(model, x0, cols, q0, qdot0, t0, settings):
    """Blocks: pinned to the outer wall of their turning holes (the steady state at speed), or — holes
    that do not turn — somewhere in the hole (rattling: position and velocity hardly known)."""
    params, lay, omega = model.params, model.layout, model.omega
    if settings.start == "model":
        pos, vel = initial_blocks(params, q0, qdot0, omega, t0)
        tiny = 1e-9
    elif params.options.holes_rotate:
        # pinned: the block's place in its hole is fixed by the centrifugal load; it has no uncertainty of
        # its own (its contact vibration, nanometres at ~70 kHz, is far below anything the probes see)
        pos, vel = initial_blocks(params.replace(options=params.options.replace(initial_blocks="pinned")),
                                  q0, qdot0, omega, t0)
        tiny = 0.0
    else:
        pos, vel = initial_blocks(params.replace(options=params.options.replace(initial_blocks="centred")),
                                  q0, qdot0, omega, t0)
        tiny = None
    x0[lay.block_pos] = pos.ravel()
    x0[lay.block_vel] = vel.ravel()
    bl = params.blocks
    if tiny == 0.0:
        return
    if tiny is not None:
        # the contact mode's frequency sets the velocity scale of a nanometre of contact vibration
        w_contact = math.sqrt(K.HERTZ_EXPONENT * bl.contact_stiffness / bl.mass
                              * max(_pinned_delta(params, omega), 1e-12) ** (1.0 / 9.0))
        stds = [(lay.block_pos, tiny), (lay.block_vel, tiny * max(w_contact, omega))]
    else:
        stds = [(lay.block_pos, 0.5 * bl.clearance), (lay.block_vel, 0.1)]
    for sl, std in stds:
        for i in range(sl.start, sl.stop):
            v = np.zeros(model.n)
            v[i] = std
            cols.append(v)


def _pinned_delta(params, omega):
    from amb_validate.model.contact import pinned_offset

    return pinned_offset(params.blocks, omega) if params.options.holes_rotate else 0.0


def _equilibrium_q(params: Params) -> np.ndarray:
    """Rotor coordinates at the gravity equilibrium: the sag of eq. 5's spring, none with PID integral."""
    from amb_validate.model.rotor import centre_from_planes

    sag = fr.static_sag(params)
    return centre_from_planes(params.rotor.sensor_half_span) @ sag


def _null_space(c: np.ndarray) -> np.ndarray:
    _u, s, vt = np.linalg.svd(c)
    rank = int(np.sum(s > 1e-12 * s.max()))
    return vt[rank:].T


def default_couple_std(params: Params) -> float:
    """Prior std of each couple-unbalance component [kg m²]: the static prior's unbalance as a pair ±U at the
    bearing planes (C = 2 L_a U)."""
    return 2.0 * params.rotor.bearing_half_span * default_unbalance_std(params)


def default_unbalance_std(params: Params) -> float:
    """Prior std of each unbalance component [kg m]: ten times the parameter file's m_r e_r."""
    ue = params.rotor.mass * params.rotor.unbalance_eccentricity
    if not ue > 0:
        raise InputError("the parameter file's unbalance eccentricity is 0: give unbalance_prior_std [kg m]")
    return DEFAULT_UNBALANCE_PRIOR * ue
