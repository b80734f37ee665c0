"""The two filters: an unscented Kalman filter on the simulator's kernels, and an exact linear one.

Which filter, and why
---------------------
* :class:`KernelUKF` — filterpy's :class:`~filterpy.kalman.UnscentedKalmanFilter` with Van der Merwe's
  scaled sigma points (:class:`~filterpy.kalman.MerweScaledSigmaPoints`).  It runs on the full nonlinear
  model (time-domain PID with the nonlinear magnet force, Hertz contacts of the blocks, the contact
  stiffness as a state): the only filter of the two that is right when the model is not linear in its
  state or in a parameter.  Its predict step propagates **all sigma points in one call** of the compiled
  batch kernel :func:`amb_validate.sim.kernels.advance_batch` (filterpy's own predict would call a
  Python function once per sigma point per step).  The measurement — displacement at the probes plus
  their offsets — is linear in the state, so the update is the Kalman update with the unscented prior,
  done in Joseph form (filterpy's :func:`~filterpy.kalman.update`).
* :class:`LinearKF` — an exact discrete Kalman filter for the models that are linear in state and
  unbalance: ``stiffness_damping``, ``dynamic_stiffness`` and ``pid`` without blocks.  The unbalance
  pair is carried as the rotating phasor u = R(φ) (u_c, u_s), which turns the time-varying forcing into
  a time-invariant system, discretised once with the matrix exponential (Van Loan for the process
  noise).  No approximation: it is the reference the UKF is tested against, and the fast path.

Covariance hygiene (say which): Joseph-form updates; symmetrisation after every predict and update;
sigma points from an eigen-decomposition square root of the *equilibrated* covariance (scaled to unit
diagonal first), with eigenvalues below 1e-15 of the largest clipped to that floor.  The equilibration
matters: position uncertainties are nanometres while block positions are centimetres and PID states
m·s; the eigen square root (instead of Cholesky) matters because the PID derivative-filter state is
an almost deterministic function of the measured displacement, leaving the covariance numerically
singular in that direction.  Clipped eigenvalues are counted and reported (``clipped_eigenvalues``).
The default α = 1 gives the central sigma point weight Wm₀ = 0 and every covariance weight ≥ 0, so the
predicted covariance is a sum of positive semi-definite terms.  A smaller α (the contact stiffness: its
sigma points must stay within about a prior std of the mean) makes the central weights negative; the
predicted covariance is then taken in the divided-difference form of the same sigma points (DD2,
:meth:`KernelUKF.divided_difference_transform`), which is positive semi-definite for any spread.
"""

from __future__ import annotations

import contextlib
import math

import numpy as np
import scipy.linalg
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter
from filterpy.kalman import predict as kf_predict
from filterpy.kalman import update as kf_update

from amb_validate.errors import AmbValidateError, SolverError
from amb_validate.sim import kernels as K

#: eigenvalues of the equilibrated covariance below this fraction of the largest are clipped to it
EIGEN_FLOOR = 1e-15
#: sigma points along directions whose eigenvalue is below this fraction of the largest are not
#: propagated: their offset from the mean is carried over unchanged (see KernelUKF)
DEGENERATE = 1e-12
#: most integrator steps one sigma point may take between two samples
MAX_STEPS_PER_SAMPLE = 200_000


class FilterDivergenceError(AmbValidateError):
    """The filter lost the state: a sigma point left the model's domain, its covariance broke down, or
    its innovations are far outside their χ² band.  No estimate is returned."""


@contextlib.contextmanager
def numba_threads(n: int | None):
    """Run the kernels on ``n`` threads (None: leave numba's setting), restoring it afterwards.

    Each predict step is a short parallel call (a few µs to ms of work): on a machine shared with
    other processes, waking a second thread costs more than it saves, hence one thread by default."""
    if n is None:
        yield
        return
    import numba

    old = numba.get_num_threads()
    numba.set_num_threads(max(1, min(int(n), numba.config.NUMBA_NUM_THREADS)))
    try:
        yield
    finally:
        numba.set_num_threads(old)


class EquilibratedSqrt:
    """Matrix square root U with Uᵀ U = A for filterpy's sigma points (rows of U are the offsets).

    A = D C D with D = diag(√diag A): C's symmetric eigen-decomposition V Λ Vᵀ gives U = Λ^½ Vᵀ D.
    Eigenvalues of C below ``EIGEN_FLOOR``·max are raised to that floor (counted in ``clipped``)."""

    def __init__(self, cholesky_first: bool = False):
        self.clipped = 0
        self.cholesky_failures = 0
        self.cholesky_first = cholesky_first
        self.degenerate = np.zeros(0, dtype=bool)

    def __call__(self, a):
        d = np.sqrt(np.clip(np.diag(a), 1e-300, None))
        c = a / np.outer(d, d)
        c = 0.5 * (c + c.T)
        if self.cholesky_first:
            try:
                r = scipy.linalg.cholesky(c, lower=False)
                self.degenerate = np.zeros(c.shape[0], dtype=bool)
                return r * d[None, :]
            except np.linalg.LinAlgError:
                self.cholesky_failures += 1
        w, v = np.linalg.eigh(c)
        floor = EIGEN_FLOOR * max(float(w[-1]), 1e-300)
        if w[0] < floor:
            self.clipped += int(np.count_nonzero(w < floor))
            w = np.maximum(w, floor)
        self.degenerate = w <= DEGENERATE * float(w[-1])
        return (np.sqrt(w)[:, None] * v.T) * d[None, :]


class KernelPropagator:
    """Sigma points through the batch kernel: one :func:`~amb_validate.sim.kernels.advance_batch` call
    per filter step for all of them.  Counts calls and trajectory propagations."""

    def __init__(self, model, *, max_steps: int = MAX_STEPS_PER_SAMPLE):
        self.model = model
        self.max_steps = int(max_steps)
        self.calls = 0
        self.propagations = 0
        self.integrator_steps = 0
        self._h = 0.0

    def __call__(self, x: np.ndarray, t0: float, t1: float) -> np.ndarray:
        m = self.model
        y, rows = m.kernel_inputs(x, t0)
        dt = t1 - t0
        h0 = dt if self._h <= 0.0 else min(dt, self._h)
        status, stats = K.advance_batch(y, rows, m.opts, float(t0), float(t1), m.rtol_vec, m.atol_vec, h0, dt,
                                        self.max_steps)
        self.calls += 1
        self.propagations += x.shape[0]
        self.integrator_steps += int(stats[:, K.S_STEPS].sum())
        bad = np.flatnonzero(status != K.OK)
        if bad.size:
            _raise_kernel_failure(m, int(status[bad[0]]), stats[bad[0]], int(bad[0]), t0)
        self._h = float(np.median(stats[:, K.S_H]))
        return m.filter_states(y, x, t1)


class PythonPropagator:
    """The same propagation in pure Python: each sigma point integrated on its own with scipy's RK45 on
    the numpy reference model (:func:`amb_validate.model.reference.reference_rhs`).  This is what a
    filter written around filterpy's per-sigma-point ``fx`` would do; it exists for the benchmark's
    speed-up ratio and the test that the two propagations agree."""

    def __init__(self, model):
        self.model = model
        self.calls = 0
        self.propagations = 0
        self.integrator_steps = 0

    def __call__(self, x: np.ndarray, t0: float, t1: float) -> np.ndarray:
        from scipy.integrate import solve_ivp

        from amb_validate.model.reference import reference_rhs

        m = self.model
        y0, _rows = m.kernel_inputs(x, t0)
        y1 = np.empty_like(y0)
        mr = m.params.rotor.mass
        for i in range(x.shape[0]):
            u_c, u_s = x[i, m.i_unbalance]
            changes = {"rotor__unbalance_eccentricity": math.hypot(u_c, u_s) / mr,
                       "rotor__unbalance_phase": math.atan2(u_s, u_c)}
            if m.i_log_stiffness is not None:
                changes["blocks__contact_stiffness"] = math.exp(x[i, m.i_log_stiffness])
            p = m.params.replace(allow_outside_ranges=True, **changes)  # a sigma point, not a user's parameter set
            sol = solve_ivp(lambda t, y: reference_rhs(t, y, p, omega=m.omega, blocks=m.blocks), (t0, t1),
                            y0[i], method="RK45", rtol=m.rtol_vec[0], atol=m.atol_vec, first_step=t1 - t0)
            if not sol.success:
                raise FilterDivergenceError(f"sigma point {i}: the reference integration failed at t = {t0:.9g} s "
                                            f"({sol.message})")
            y1[i] = sol.y[:, -1]
            self.integrator_steps += int(sol.t.size - 1)
        self.calls += 1
        self.propagations += x.shape[0]
        return m.filter_states(y1, x, t1)


def innovation(x, P, z, R, H):
    """Innovation ν = z − H x and its covariance S = H P Hᵀ + R (before the update)."""
    return z - H @ x, H @ P @ H.T + R


def _raise_kernel_failure(model, status, stats, index, t0):
    from amb_validate.sim.simulate import raise_for_status

    try:
        raise_for_status(status, stats, model.params, model.blocks, prefix=f"sigma point {index}: ")
    except SolverError as exc:
        raise FilterDivergenceError(f"a sigma point left the model's domain at t = {t0:.9g} s (kernel time): {exc}"
                                    ) from None


class KernelUKF(UnscentedKalmanFilter):
    """filterpy's UKF whose predict propagates every sigma point in one batch call, and whose update is
    the exact (Joseph-form) Kalman update of the linear measurement z = H x + v.

    The filter works in scaled coordinates x_s = x / scale (scale: the prior standard deviations), so
    that the unscented transform adds numbers of similar size.

    Parameters
    ----------
    n : state dimension;  H : (m, n) measurement matrix [physical];  scale : (n,) [physical units]
    propagate : callable (X (N, n) physical, t0, t1) -> X (N, n) physical
    alpha, beta, kappa : Merwe scaled sigma-point parameters
    """

    def __init__(self, n, H, scale, propagate, *, alpha=1.0, beta=2.0, kappa=0.0, cholesky_first=False):
        self.sqrt = EquilibratedSqrt(cholesky_first)
        points = MerweScaledSigmaPoints(n, alpha=alpha, beta=beta, kappa=kappa, sqrt_method=self.sqrt)
        super().__init__(dim_x=n, dim_z=H.shape[0], dt=1.0, hx=None, fx=None, points=points)
        # spread of the sigma points in standard deviations: c = sqrt(n + λ) = α sqrt(n + κ)
        self.spread = math.sqrt(alpha**2 * (n + kappa))
        # with α < 1 the central weights are negative and the unscented covariance can lose positive
        # definiteness where the model is strongly nonlinear (contacts, ln K_s): use the divided-difference
        # form instead (positive semi-definite for any spread)
        self._transform = None if self.Wc.min() >= 0.0 else self.divided_difference_transform
        self.scale = np.asarray(scale, dtype=float)
        self.H_scaled = H * self.scale[None, :]
        self._propagate = propagate
        self._t = (0.0, 0.0)
        self.skipped = 0

    def set_state(self, x, P, Q):
        """Mean x, covariance P and per-step process noise Q in physical units."""
        self.x = np.asarray(x, dtype=float) / self.scale
        self.P = np.asarray(P, dtype=float) / np.outer(self.scale, self.scale)
        self.Q = np.asarray(Q, dtype=float) / np.outer(self.scale, self.scale)

    def compute_process_sigmas(self, dt, fx=None, **fx_args):  # filterpy hook: the batched propagation
        sigmas = self.points_fn.sigma_points(self.x, self.P)
        n = sigmas.shape[1]
        live = ~self.sqrt.degenerate
        # sigma points along (numerically) degenerate directions — e.g. pinned blocks, whose state is a
        # fixed function of the rotor's — differ from the mean by ~1e-6 of a standard deviation: their
        # offset is carried over unchanged instead of being integrated (their weight in the covariance is
        # below 1e-12); every other sigma point goes through the kernel, all in one call
        index = np.concatenate([[0], 1 + np.flatnonzero(live), n + 1 + np.flatnonzero(live)])
        moved = self._propagate(sigmas[index] * self.scale[None, :], *self._t) / self.scale[None, :]
        out = sigmas - sigmas[0] + moved[0]
        out[index] = moved
        self.sigmas_f = out
        self.skipped += sigmas.shape[0] - index.size

    def divided_difference_transform(self, sigmas, wm, _wc, noise_cov, _mean_fn=None, _residual_fn=None):
        """Mean with the Merwe weights; covariance of the central-difference (DD2) filter (Nørgaard, Poulsen
        & Ravn, Automatica 36, 2000): Σ_k d_k d_kᵀ / c² + (c² − 1)/c⁴ Σ_k e_k e_kᵀ + Q with
        d_k = (f(χ₀ + c s_k) − f(χ₀ − c s_k))/2 and e_k = (f(χ₀ + c s_k) + f(χ₀ − c s_k) − 2 f(χ₀))/2 (the
        second-order term only for c > 1).  Equal to the unscented covariance for a linear model, and a sum of
        positive semi-definite terms whatever the spread c."""
        n = sigmas.shape[1]
        f0, fp, fm = sigmas[0], sigmas[1:n + 1], sigmas[n + 1:]
        x = wm @ sigmas
        c2 = self.spread**2
        d = 0.5 * (fp - fm)
        p = d.T @ d / c2
        if c2 > 1.0:
            e = 0.5 * (fp + fm) - f0
            p += (c2 - 1.0) / c2**2 * (e.T @ e)
        return x, p + noise_cov

    def step(self, t0, t1, z, R):
        """Predict from t0 to t1 [s, kernel time], then update with z (m,) [m] and R (m, m) [m²].

        Returns (innovation ν (m,) [m], its covariance S (m, m) [m²])."""
        self._t = (t0, t1)
        self.predict(UT=self._transform)
        self.P = 0.5 * (self.P + self.P.T)
        return self.measure(z, R)

    def measure(self, z, R):
        """The update alone (the first sample has no predict before it)."""
        y, s = innovation(self.x, self.P, z, R, self.H_scaled)
        x, P = kf_update(self.x, self.P, z, R, self.H_scaled)
        self.x, self.P = x, 0.5 * (P + P.T)
        self.y, self.S = y, s
        if not (np.all(np.isfinite(self.x)) and np.all(np.isfinite(self.P))):
            raise FilterDivergenceError("the filter's state or covariance became non-finite")
        return y, s

    @property
    def mean(self) -> np.ndarray:
        return self.x * self.scale

    @property
    def covariance(self) -> np.ndarray:
        return self.P * np.outer(self.scale, self.scale)


class LinearKF:
    """Exact Kalman filter of a model that is linear in its state and in the unbalance.

    State ξ = [y (rotor, PID), u (2), ln K (absent), o (m)] with u = R(φ) (u_c, u_s) the unbalance
    phasor turning with the shaft: u̇ = ω J u, J = [[0, −1], [1, 0]], and the unbalance force ω² u.
    ξ̇ = F ξ + g (gravity) is time-invariant; Φ = expm(F dt) and the process noise by Van Loan's method.
    Means and covariances are reported back in the (u_c, u_s) frame by the inverse rotation.
    """

    def __init__(self, model, dt: float, Qc: np.ndarray):
        from amb_validate.model.rotor import gravity_force, mass_matrix

        p = model.params
        a_ss = fr_state_matrix(p, model.omega)
        ny = a_ss.shape[0]
        if ny != model.n_model:
            raise AmbValidateError("LinearKF: state layout mismatch")
        n = model.n
        f = np.zeros((n, n))
        f[:ny, :ny] = a_ss
        m_inv = np.linalg.inv(mass_matrix(p.rotor))
        iu = model.i_unbalance
        f[4:8, iu] = m_inv[:, 0:2] * model.omega**2
        f[iu, iu] = model.omega * np.array([[0.0, -1.0], [1.0, 0.0]])
        g = np.zeros(n)
        g[4:8] = m_inv @ gravity_force(p.rotor)
        aug = np.zeros((n + 1, n + 1))
        aug[:n, :n] = f
        aug[:n, n] = g
        phi_aug = scipy.linalg.expm(aug * dt)
        self.Phi, self.gd = phi_aug[:n, :n], phi_aug[:n, n]
        vl = np.zeros((2 * n, 2 * n))  # Van Loan: Q_d = Φ ∫ e^{-Fs} Qc e^{-Fᵀs} ds
        vl[:n, :n] = -f
        vl[:n, n:] = Qc
        vl[n:, n:] = f.T
        e = scipy.linalg.expm(vl * dt)
        self.Qd = self.Phi @ e[:n, n:]
        self.Qd = 0.5 * (self.Qd + self.Qd.T)
        self.model = model
        self.H = model.H

    def rotation(self, phi: float) -> np.ndarray:
        """Transformation T(φ) with ξ = T x (x: the (u_c, u_s) frame)."""
        t = np.eye(self.model.n)
        c, s = math.cos(phi), math.sin(phi)
        t[self.model.i_unbalance, self.model.i_unbalance] = [[c, -s], [s, c]]
        return t

    def set_state(self, x, P, phi):
        t = self.rotation(phi)
        self.xi = t @ x
        self.P = t @ P @ t.T

    def step(self, z, R):
        self.xi, self.P = kf_predict(self.xi, self.P, F=self.Phi, Q=self.Qd, u=1.0, B=self.gd)
        return self.measure(z, R)

    def measure(self, z, R):
        y, s = innovation(self.xi, self.P, z, R, self.H)
        xi, P = kf_update(self.xi, self.P, z, R, self.H)
        self.xi, self.P = xi, 0.5 * (P + P.T)
        return y, s

    def physical(self, phi):
        """Mean and covariance in the (u_c, u_s) frame at shaft angle φ."""
        t = self.rotation(-phi)
        return t @ self.xi, t @ self.P @ t.T


def fr_state_matrix(params, omega):
    from amb_validate.model.frequency_response import state_matrix

    return state_matrix(params, omega)


def linear_model_applies(model) -> bool:
    """The model is linear in state and unbalance: a linear law, no blocks, no contact stiffness."""
    return (model.params.options.amb_force_law in ("stiffness_damping", "dynamic_stiffness", "pid")
            and not model.blocks and model.i_log_stiffness is None)
