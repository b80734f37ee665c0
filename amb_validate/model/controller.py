"""The controller as the rig has it: sampling with a zero-order hold, a loop delay, a current amplifier and
a sensor anti-alias low-pass (the options ``controller_sample_rate``, ``controller_delay``,
``amplifier_bandwidth``, ``antialias_bandwidth`` of :class:`~amb_validate.model.params.ModelOptions`).

The chain of one control axis, in the order the signal passes it (docs/model_equations.md, "The
controller as the rig has it")::

    s ──► anti-alias 1/(1 + s τ_f) ──► e = s_f + d ──► PID ──► delay T ──► hold ──► amplifier 1/(1 + s τ_a) ──► i

with τ = 1/(2π f_{-3 dB}).  Continuous (``controller_sample_rate = 0``) the PID is eq. 4, G_PID(s); sampled
at T_s = 1/f_s it is the exact zero-order-hold (step-invariant) discretisation of eq. 4's states (integral
I and filter w):

    I_{k+1} = I_k + T_s e_k,    w_{k+1} = a w_k + (1 − a) e_k,    a = exp(−T_s/τd),
    u_k = −G_A G_S (kp e_k + ki I_k + kd (e_k − w_k)/τd),

i.e. G_d(z) = kp + kd/τd + ki T_s/(z − 1) − (kd/τd)(1 − a)/(z − a) (python-control's ``c2d(..., 'zoh')`` of
the PID's state space is the independent reference in the tests), u_k is applied T after the sample and
held for T_s.

Frequency domain.  Everything but the sampler is a linear time-invariant factor of the controller:
:func:`controller_transfer` is the controller's response to a sinusoid at s = jω — G_PID(s), or sampled
G_d(e^{sT_s})·(1 − e^{−sT_s})/(sT_s) (the hold's fundamental) — times e^{−sT}/((1 + sτ_a)(1 + sτ_f)).  For a
sampled controller this *describing* response neglects the aliases the sampler makes (components at
k f_s ± f, attenuated by the rotor's 1/ω² and the filters; ~(f/f_s)² relative); :func:`sampled_loop_gain`
is the exact loop at the controller's summing point, where a DSP injects and measures (ISO 14839-3): the
plant discretised exactly with its fractional input delay (:func:`zoh_discretise`) and G_d(z).

Closed loops (for eigenvalues): continuous with the amplifier and the filter as states and the delay as a
cascade of (2,2) Padé sections (:func:`pade_sections`; a rational approximation, used for eigenvalues only
— frequency responses take e^{−sT} exactly); sampled: the exact discrete closed loop
(:func:`sampled_closed_loop`), its eigenvalues z mapped to λ = ln(z)/T_s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from amb_validate.errors import ParameterError
from amb_validate.model.params import AMBParams, ModelOptions

#: a delay within this fraction of a sample period of a whole number of periods is that whole number
#: (the delay written in seconds rounds to ~1e-16 of it; the hold then switches at the sample instants)
WHOLE_PERIOD_RTOL = 1e-9
#: the Padé cascade of a continuous delay: sections of (2,2) Padé, each covering at most this phase
#: [rad] at PADE_REFERENCE_HZ (phase error per section 6e-5 rad at 0.5 rad; it falls as the 5th power
#: of the frequency below)
PADE_SECTION_PHASE = 0.5
#: the frequency [Hz] up to which the Padé cascade holds the delay's phase to 6e-5 rad per section: above
#: the rigid-body modes and the loop's crossover (1-3 kHz for AMB loops); the rotor modes' eigenvalues then
#: agree with the exact delayed characteristic equation to 1e-7 (tests/test_stability_controller.py)
PADE_REFERENCE_HZ = 5_000.0
#: discrete closed-loop eigenvalues with |z| below this are the deadbeat states of the delay line (they
#: settle in finitely many samples: no mode); they are left out of the poles
DEADBEAT_Z = 1e-12


@dataclass(frozen=True)
class ControllerChain:
    """The four controller options, in SI (module docstring).

    Attributes
    ----------
    sample_rate : float  f_s [Hz] (0: continuous)
    delay : float  T [s]
    amplifier_bandwidth : float  [Hz] (0: ideal)
    antialias_bandwidth : float  [Hz] (0: none)
    """

    sample_rate: float = 0.0
    delay: float = 0.0
    amplifier_bandwidth: float = 0.0
    antialias_bandwidth: float = 0.0

    @classmethod
    def from_options(cls, options: ModelOptions) -> "ControllerChain":
        return cls(sample_rate=options.controller_sample_rate, delay=options.controller_delay,
                   amplifier_bandwidth=options.amplifier_bandwidth, antialias_bandwidth=options.antialias_bandwidth)

    @property
    def is_ideal(self) -> bool:
        """The paper's controller: continuous, no delay, ideal amplifier, no filter."""
        return self.sample_rate == 0 and self.delay == 0 and self.amplifier_bandwidth == 0 and self.antialias_bandwidth == 0

    @property
    def sampled(self) -> bool:
        return self.sample_rate > 0

    @property
    def sample_period(self) -> float:
        """T_s [s] (0 when continuous)."""
        return 1.0 / self.sample_rate if self.sampled else 0.0

    @property
    def amplifier_tau(self) -> float:
        """τ_a = 1/(2π f_a) [s] (0: ideal)."""
        return 1.0 / (2.0 * math.pi * self.amplifier_bandwidth) if self.amplifier_bandwidth > 0 else 0.0

    @property
    def antialias_tau(self) -> float:
        """τ_f = 1/(2π f_f) [s] (0: none)."""
        return 1.0 / (2.0 * math.pi * self.antialias_bandwidth) if self.antialias_bandwidth > 0 else 0.0

    def delay_split(self) -> tuple[int, float]:
        """(m, δ): the delay as m whole sample periods plus δ ∈ [0, T_s) [s] (sampled only).

        A delay within WHOLE_PERIOD_RTOL of a whole number of periods is that number (δ = 0)."""
        if not self.sampled:
            raise ParameterError("delay_split: the controller is continuous (controller_sample_rate = 0)")
        ts = self.sample_period
        ratio = self.delay / ts
        m = int(math.floor(ratio + WHOLE_PERIOD_RTOL))
        frac = self.delay - m * ts
        if frac < WHOLE_PERIOD_RTOL * ts:
            frac = 0.0
        return m, frac

    def lag_factor(self, s) -> np.ndarray:
        """e^{−sT}/((1 + sτ_a)(1 + sτ_f)): delay, amplifier and filter (complex s [1/s]) [-]."""
        s = np.asarray(s, dtype=complex)
        out = np.exp(-s * self.delay) if self.delay > 0 else np.ones_like(s)
        if self.amplifier_tau > 0:
            out = out / (1.0 + s * self.amplifier_tau)
        if self.antialias_tau > 0:
            out = out / (1.0 + s * self.antialias_tau)
        return out

    def describe(self) -> str:
        """One line for tables and notes."""
        if self.is_ideal:
            return "continuous PID, no delay, ideal amplifier, no anti-alias filter"
        parts = [f"sampled at {self.sample_rate:g} Hz (zero-order hold)" if self.sampled else "continuous PID"]
        parts.append(f"delay {1e6 * self.delay:g} us" if self.delay > 0 else "no delay")
        parts.append(f"amplifier {self.amplifier_bandwidth:g} Hz" if self.amplifier_bandwidth > 0 else "ideal amplifier")
        parts.append(f"anti-alias {self.antialias_bandwidth:g} Hz" if self.antialias_bandwidth > 0 else "no anti-alias filter")
        return ", ".join(parts)


def chain_of(params) -> ControllerChain:
    """The :class:`ControllerChain` of a :class:`~amb_validate.model.params.Params` (its options)."""
    return ControllerChain.from_options(params.options)


# ---------------------------------------------------------------------------------------------------
# The PID, continuous and sampled
# ---------------------------------------------------------------------------------------------------


def pid_zoh(amb: AMBParams, period: float):
    """The exact zero-order-hold discretisation of eq. 4's PID at the sample period ``period`` [s].

    Returns (Φ (2, 2), Γ (2,), C (2,), D) of x_{k+1} = Φ x_k + Γ e_k, G = C x_k + D e_k with x = [I, w]
    (the per-axis controller without the factor −G_A G_S).
    """
    a = math.exp(-period / amb.tau_d)
    phi = np.array([[1.0, 0.0], [0.0, a]])
    gamma = np.array([period, 1.0 - a])
    c = np.array([amb.ki, -amb.kd / amb.tau_d])
    d = amb.kp + amb.kd / amb.tau_d
    return phi, gamma, c, d


def discrete_pid_transfer(amb: AMBParams, z, period: float):
    """G_d(z) = kp + kd/τd + ki T_s/(z − 1) − (kd/τd)(1 − a)/(z − a), a = e^{−T_s/τd} (complex z) [-]."""
    z = np.asarray(z, dtype=complex)
    a = math.exp(-period / amb.tau_d)
    return amb.kp + amb.kd / amb.tau_d + amb.ki * period / (z - 1.0) - (amb.kd / amb.tau_d) * (1.0 - a) / (z - a)


def zoh_factor(s, period: float):
    """(1 − e^{−sT_s})/(sT_s): the zero-order hold's fundamental (→ 1 as sT_s → 0) [-]."""
    x = np.asarray(s, dtype=complex) * period
    small = np.abs(x) < 1e-8
    safe = np.where(small, 1.0, x)
    return np.where(small, 1.0 - 0.5 * x, (1.0 - np.exp(-safe)) / safe)


def controller_transfer(amb: AMBParams, chain: ControllerChain, s):
    """The controller's response per axis at complex s [1/s], without the factor −G_A G_S [-] (module
    docstring): G_PID(s) for the ideal chain (eq. 4 exactly, :func:`amb_validate.model.amb.pid_transfer`),
    else [G_PID(s) or G_d(e^{sT_s})·ZOH(s)]·e^{−sT}/((1 + sτ_a)(1 + sτ_f)).  For a sampled controller the
    describing response (aliases neglected)."""
    from amb_validate.model import amb as amb_eq

    s = np.asarray(s, dtype=complex)
    if chain.is_ideal:
        return amb_eq.pid_transfer(amb, s)
    if chain.sampled:
        ts = chain.sample_period
        g = discrete_pid_transfer(amb, np.exp(s * ts), ts) * zoh_factor(s, ts)
    else:
        g = amb_eq.pid_transfer(amb, s)
    return g * chain.lag_factor(s)


def eq5_coefficients(amb: AMBParams, chain: ControllerChain, omega):
    """K(ω) [N/m], C(ω) [N s/m], K_d(ω) [N/m] of eqs. 5–6 with the controller chain (ω > 0 [rad/s]).

    Eq. 5 is the controller read at the shaft frequency: K + jωC = K_xx − G_A G_S K_ix G(jω).  With the
    chain, G is :func:`controller_transfer`; the ideal chain gives :mod:`amb_validate.model.amb`'s values
    bit for bit (they are those functions)."""
    from amb_validate.model import amb as amb_eq

    if chain.is_ideal:
        return amb_eq.stiffness(amb, omega), amb_eq.damping(amb, omega), amb_eq.dynamic_stiffness(amb, omega)
    omega = np.asarray(omega, dtype=float)
    g = controller_transfer(amb, chain, 1j * omega)
    gain = amb_eq.control_gain(amb) * amb_eq.current_stiffness(amb)
    k = amb_eq.displacement_stiffness(amb) - gain * g.real
    c = -gain * g.imag / omega
    return k, c, np.hypot(k, c * omega)


# ---------------------------------------------------------------------------------------------------
# State space: the chain around a rotor plant
# ---------------------------------------------------------------------------------------------------


def chain_plant(a_r: np.ndarray, b_r: np.ndarray, c_s: np.ndarray, chain: ControllerChain):
    """The rotor plant with the amplifier and the anti-alias filter: state [x_r, s_f (filter), i
    (amplifier)] (absent parts left out), input the current command [A], output the controller's input
    (s_f, or s without a filter) [m].

    Parameters
    ----------
    a_r (n, n), b_r (n, 4), c_s (4, n) : ẋ = A x + B i, s = C x of the rotor on its magnets with the
        current i [A] as input
    """
    n = a_r.shape[0]
    blocks_a = [a_r]
    n_f = 4 if chain.antialias_tau > 0 else 0
    n_a = 4 if chain.amplifier_tau > 0 else 0
    size = n + n_f + n_a
    a = np.zeros((size, size))
    b = np.zeros((size, 4))
    c = np.zeros((4, size))
    a[:n, :n] = a_r
    if n_a:
        ia = n + n_f
        a[:n, ia:ia + 4] = b_r  # the rotor feels the amplifier's current
        a[ia:ia + 4, ia:ia + 4] = -np.eye(4) / chain.amplifier_tau
        b[ia:ia + 4] = np.eye(4) / chain.amplifier_tau
    else:
        b[:n] = b_r
    if n_f:
        a[n:n + 4, :n] = c_s / chain.antialias_tau
        a[n:n + 4, n:n + 4] = -np.eye(4) / chain.antialias_tau
        c[:, n:n + 4] = np.eye(4)
    else:
        c[:, :n] = c_s
    del blocks_a
    return a, b, c


def pade_sections(delay: float) -> int:
    """Number of (2,2) Padé sections for the continuous delay ``delay`` [s] (:data:`PADE_SECTION_PHASE`)."""
    if delay <= 0:
        return 0
    return max(1, int(math.ceil(2.0 * math.pi * PADE_REFERENCE_HZ * delay / PADE_SECTION_PHASE)))


def pade_delay(delay: float, sections: int | None = None):
    """State space (A, B, C, D) of e^{−sT} ≈ [(1 − p/2 + p²/12)/(1 + p/2 + p²/12)]^k, p = sT/k (one SISO
    channel; 2k states), each section in the balanced form ẋ = (A_p x + B_p u)/τ, y = C_p x + u."""
    k = pade_sections(delay) if sections is None else int(sections)
    if k == 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
    tau = delay / k
    a1 = np.array([[0.0, 1.0], [-12.0, -6.0]]) / tau
    b1 = np.array([[0.0], [1.0]]) / tau
    c1 = np.array([[0.0, -12.0]])
    a = np.zeros((2 * k, 2 * k))
    b = np.zeros((2 * k, 1))
    c = np.zeros((1, 2 * k))
    # section j takes y_{j-1} = C x_{j-1} + y_{j-2}...: the cascade's input to section j is the output of j-1
    for j in range(k):
        sl = slice(2 * j, 2 * j + 2)
        a[sl, sl] = a1
        b[sl] = b1  # the direct part of every earlier section's output is the input u
        for i in range(j):  # plus the state parts of the earlier sections' outputs
            a[sl, 2 * i:2 * i + 2] = b1 @ c1
        c[0, sl] = c1[0]
    return a, b, c, np.ones((1, 1))


def continuous_closed_loop(a_r: np.ndarray, b_r: np.ndarray, c_s: np.ndarray, amb: AMBParams,
                           chain: ControllerChain, gain: float) -> np.ndarray:
    """The continuous closed loop's state matrix with the PID and the chain: state [x_r, I (4), w (4),
    s_f (4, filter), i (4, amplifier), Padé states of the delay] — the simulator's order for the parts it
    has (docs/model_equations.md) [1/s].

    ``gain`` is G_A G_S [A/m]; ``a_r, b_r, c_s`` as in :func:`chain_plant`.
    """
    if chain.sampled:
        raise ParameterError("continuous_closed_loop: the controller is sampled (sampled_closed_loop)")
    n = a_r.shape[0]
    eye, zero = np.eye(4), np.zeros((4, 4))
    n_f = 4 if chain.antialias_tau > 0 else 0
    n_a = 4 if chain.amplifier_tau > 0 else 0
    ad, bd, cd, dd = pade_delay(chain.delay)
    nd1 = ad.shape[0]
    nd = 4 * nd1
    ip, iff, ia, idl = n, n + 8, n + 8 + n_f, n + 8 + n_f + n_a
    size = idl + nd
    a = np.zeros((size, size))
    a[:n, :n] = a_r
    # e: the controller's input as a row block over the state
    e = np.zeros((4, size))
    if n_f:
        e[:, iff:iff + 4] = eye
        a[iff:iff + 4, :n] = c_s / chain.antialias_tau
        a[iff:iff + 4, iff:iff + 4] = -eye / chain.antialias_tau
    else:
        e[:, :n] = c_s
    tau = amb.tau_d
    # PID: İ = e, ẇ = (e − w)/τd, u = −g (kp e + ki I + kd (e − w)/τd)
    a[ip:ip + 4] += e
    a[ip + 4:ip + 8] += e / tau
    a[ip + 4:ip + 8, ip + 4:ip + 8] -= eye / tau
    u = -gain * ((amb.kp + amb.kd / tau) * e)
    u[:, ip:ip + 4] += -gain * amb.ki * eye
    u[:, ip + 4:ip + 8] += gain * amb.kd / tau * eye
    # the delay (Padé, per axis) turns u into u_d
    if nd1:
        ud = np.zeros((4, size))
        for j in range(4):
            sl = slice(idl + j * nd1, idl + (j + 1) * nd1)
            a[sl] += bd @ u[j:j + 1]
            a[sl, sl] += ad
            ud[j] = dd[0, 0] * u[j]
            ud[j, sl] += cd[0]
    else:
        ud = u
    if n_a:
        a[ia:ia + 4] += ud / chain.amplifier_tau
        a[ia:ia + 4, ia:ia + 4] -= eye / chain.amplifier_tau
        current = np.zeros((4, size))
        current[:, ia:ia + 4] = eye
    else:
        current = ud
    a[:n] += b_r @ current
    del zero
    return a


def zoh_discretise(a: np.ndarray, b: np.ndarray, period: float, early: float = 0.0):
    """Exact discretisation of ẋ = A x + B u with a held input that switches ``early`` [s] into each
    period: u_old on [t_k, t_k + δ), u_new on [t_k + δ, t_k + T).  x_{k+1} = Φ x_k + Γ_early u_old +
    Γ_late u_new, Φ = e^{AT}, Γ_late = ∫₀^{T−δ} e^{Aσ} dσ B, Γ_early = e^{A(T−δ)} ∫₀^{δ} e^{Aσ} dσ B.

    Returns (Φ, Γ_early, Γ_late); δ = 0 gives the plain zero-order hold (Γ_early = 0)."""
    n, m = b.shape

    def block(t):
        big = np.zeros((n + m, n + m))
        big[:n, :n] = a * t
        big[:n, n:] = b * t
        e = expm(big)
        return e[:n, :n], e[:n, n:]

    phi, _ = block(period)
    phi_late, gamma_late = block(period - early)
    if early > 0:
        _, gamma_d = block(early)
        gamma_early = phi_late @ gamma_d
    else:
        gamma_early = np.zeros((n, m))
    return phi, gamma_early, gamma_late


@dataclass(frozen=True)
class SampledLoop:
    """The exact discrete loop of a sampled controller around a continuous plant (module docstring).

    Attributes
    ----------
    phi, gamma_early, gamma_late : the plant [x_p] discretised with its fractional input delay
    c_p : (4, n_p) the controller's input;  whole_periods : m;  period : T_s [s]
    pid : (Φ_c, Γ_c, C_c, D_c) of :func:`pid_zoh`;  gain : G_A G_S [A/m]
    """

    phi: np.ndarray
    gamma_early: np.ndarray
    gamma_late: np.ndarray
    c_p: np.ndarray
    whole_periods: int
    period: float
    pid: tuple
    gain: float
    amb: AMBParams

    def controller(self, z) -> np.ndarray:
        """C_d(z) = −G_A G_S G_d(z) per axis [A/m] (any shape of complex z)."""
        return -self.gain * discrete_pid_transfer(self.amb, z, self.period)

    def plant(self, z) -> np.ndarray:
        """P_d(z) = C_p (zI − Φ)⁻¹ (Γ_late + Γ_early z⁻¹) z⁻ᵐ, (..., 4, 4): command → the sampled input."""
        z = np.asarray(z, dtype=complex)[..., None, None]
        n = self.phi.shape[0]
        lhs = z * np.eye(n) - self.phi
        rhs = (self.gamma_late + self.gamma_early / z) * z ** (-self.whole_periods)
        return self.c_p @ np.linalg.solve(lhs, np.broadcast_to(rhs, lhs.shape[:-2] + rhs.shape[-2:]))

    def loop_gain(self, z) -> np.ndarray:
        """L(z) = −P_d(z) C_d(z), (..., 4, 4): e = d − L e at the controller's summing point."""
        return -self.plant(z) * np.asarray(self.controller(z))[..., None, None]

    def sensitivity(self, z) -> np.ndarray:
        """S(z) = (I + L(z))⁻¹, (..., 4, 4)."""
        return np.linalg.inv(np.eye(4) + self.loop_gain(z))

    def closed_loop_matrix(self) -> np.ndarray:
        """Φ_cl of the discrete closed loop, state [x_p, I (4), w (4), u_{k−1}, …, u_{k−m−1} (4 each)]."""
        n = self.phi.shape[0]
        m = self.whole_periods
        phi_c, gamma_c, c_c, d_c = self.pid
        nr = 4 * (m + 1)
        size = n + 8 + nr
        out = np.zeros((size, size))
        eye = np.eye(4)
        e = np.zeros((4, size))
        e[:, :n] = self.c_p
        # u_k = −g (C_c x_c + D_c e_k)
        u = -self.gain * d_c * e
        u[:, n:n + 4] += -self.gain * c_c[0] * eye
        u[:, n + 4:n + 8] += -self.gain * c_c[1] * eye
        ir = n + 8  # register j (1..m+1) holds u_{k−j} at rows ir + 4(j−1)

        def reg(j):
            r = np.zeros((4, size))
            r[:, ir + 4 * (j - 1):ir + 4 * j] = eye
            return r

        u_new = u if m == 0 else reg(m)  # u_{k−m}
        u_old = reg(m + 1)  # u_{k−m−1}
        out[:n] = self.phi @ np.hstack([np.eye(n), np.zeros((n, size - n))]) + self.gamma_late @ u_new + self.gamma_early @ u_old
        out[n:n + 4] = phi_c[0, 0] * np.hstack([np.zeros((4, n)), eye, np.zeros((4, size - n - 4))]) + gamma_c[0] * e
        out[n + 4:n + 8] = phi_c[1, 1] * np.hstack([np.zeros((4, n + 4)), eye, np.zeros((4, size - n - 8))]) + gamma_c[1] * e
        out[ir:ir + 4] = u
        for j in range(2, m + 2):
            out[ir + 4 * (j - 1):ir + 4 * j] = reg(j - 1)
        return out

    def eigen(self):
        """(λ, eigenvectors) of the closed loop: λ = ln(z)/T_s [1/s] of its eigenvalues z, the deadbeat
        ones (|z| < DEADBEAT_Z) left out; eigenvectors over [x_p, …] (the rotor's q first)."""
        z, vec = np.linalg.eig(self.closed_loop_matrix())
        keep = np.abs(z) >= DEADBEAT_Z
        return np.log(z[keep].astype(complex)) / self.period, vec[:, keep]


def sampled_loop(a_r: np.ndarray, b_r: np.ndarray, c_s: np.ndarray, amb: AMBParams, chain: ControllerChain,
                 gain: float) -> SampledLoop:
    """The :class:`SampledLoop` of the rotor plant (``a_r, b_r, c_s`` as in :func:`chain_plant`) with the
    chain's amplifier and filter, its delay and sampling, and the discretised PID; ``gain`` = G_A G_S [A/m]."""
    if not chain.sampled:
        raise ParameterError("sampled_loop: the controller is continuous (controller_sample_rate = 0)")
    a_p, b_p, c_p = chain_plant(a_r, b_r, c_s, chain)
    m, frac = chain.delay_split()
    ts = chain.sample_period
    phi, g_early, g_late = zoh_discretise(a_p, b_p, ts, frac)
    return SampledLoop(phi=phi, gamma_early=g_early, gamma_late=g_late, c_p=c_p, whole_periods=m, period=ts,
                       pid=pid_zoh(amb, ts), gain=gain, amb=amb)


def sampled_frequencies_ok(chain: ControllerChain, frequency) -> np.ndarray:
    """Mask of the frequencies [Hz] below the sampled controller's Nyquist frequency (all for continuous)."""
    f = np.asarray(frequency, dtype=float)
    if not chain.sampled:
        return np.ones(f.shape, dtype=bool)
    return f < 0.5 * chain.sample_rate


__all__ = ["ControllerChain", "chain_of", "pid_zoh", "discrete_pid_transfer", "zoh_factor", "controller_transfer",
           "eq5_coefficients", "chain_plant", "pade_sections", "pade_delay", "continuous_closed_loop",
           "zoh_discretise", "SampledLoop", "sampled_loop", "sampled_frequencies_ok", "WHOLE_PERIOD_RTOL",
           "PADE_SECTION_PHASE", "PADE_REFERENCE_HZ", "DEADBEAT_Z"]
