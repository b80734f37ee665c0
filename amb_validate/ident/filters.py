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

from amb_validate.errors import AmbValidateError, SolverError
from amb_validate.sim import kernels as K

#: eigenvalues of the equilibrated covariance below this fraction of the largest are clipped to it
EIGEN_FLOOR = 1e-15
#: sigma points along directions whose eigenvalue is below this fraction of the largest are not
#: propagated: their offset from the mean is carried over unchanged (see KernelUKF)
DEGENERATE = 1e-12
#: most integrator steps one sigma point may take between two samples
MAX_STEPS_PER_SAMPLE = 200_000
#: halvings of a sigma point's offset tried before the filter gives up on a point outside the model's domain
MAX_HALVINGS = 8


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
    per filter step for all of them.  Counts calls and trajectory propagations.

    Row 0 of every batch is the mean.  A sigma point that leaves the model's domain (a block through
    its hole wall, the rotor on its touchdown bearing) does not end the run: it is moved towards the
    mean by halves until its propagation stays inside, and its image is extrapolated linearly back to
    its full offset, f(x₀ + d) ≈ f(x₀) + 2^k (f(x₀ + d/2^k) − f(x₀)) — the sigma point is clipped, its
    weight kept (the linearisation the UKF falls back to where the model has an edge).  Only the mean
    leaving the domain is a divergence."""

    def __init__(self, model, *, max_steps: int = MAX_STEPS_PER_SAMPLE):
        self.model = model
        self.max_steps = int(max_steps)
        self.calls = 0
        self.propagations = 0
        self.integrator_steps = 0
        #: sigma points clipped (moved towards the mean) because they left the model's domain, and the
        #: largest number of halvings one needed
        self.clipped = 0
        self.max_halvings = 0
        self.first_clip = None
        self._h = 0.0

    def _advance(self, x, t0, t1):
        m = self.model
        y, rows = m.kernel_inputs(x, t0)
        dt = t1 - t0
        h0 = dt if self._h <= 0.0 else min(dt, self._h)
        status, stats = K.advance_batch(y, rows, m.opts, float(t0), float(t1), m.rtol_vec, m.atol_vec, h0, dt,
                                        self.max_steps)
        self.calls += 1
        self.propagations += x.shape[0]
        self.integrator_steps += int(stats[:, K.S_STEPS].sum())
        return m.filter_states(y, x, t1), status, stats

    def __call__(self, x: np.ndarray, t0: float, t1: float) -> np.ndarray:
        out, status, stats = self._advance(x, t0, t1)
        bad = np.flatnonzero(status != K.OK)
        if bad.size and bad[0] == 0:  # the mean itself left the domain: the filter has lost the state
            raise FilterDivergenceError(f"the filter's mean state left the model's domain at t = {t0:.9g} s (kernel "
                                        f"time): {self._reason(status[0], stats[0])}")
        if bad.size:
            out = self._clip(x, out, bad, status, stats, t0, t1)
        good = status == K.OK
        self._h = float(np.median(stats[good, K.S_H])) if good.any() else self._h
        return out

    def _reason(self, status, stats) -> str:
        """The simulator's own words for a kernel status."""
        from amb_validate.sim.simulate import raise_for_status

        try:
            raise_for_status(int(status), stats, self.model.params, self.model.blocks)
        except SolverError as exc:
            return str(exc)
        except Exception:  # noqa: BLE001 - a message only
            pass
        return f"kernel status {int(status)}"

    def _clip(self, x, out, bad, status, stats, t0, t1):
        if self.first_clip is None:
            self.first_clip = (float(t0), self._reason(status[bad[0]], stats[bad[0]]))
        d = x[bad] - x[0]
        todo = np.arange(bad.size)
        for k in range(1, MAX_HALVINGS + 1):
            f = 0.5**k
            img, st, _ = self._advance(x[0] + f * d[todo], t0, t1)
            ok = st == K.OK
            out[bad[todo[ok]]] = out[0] + (img[ok] - out[0]) / f
            self.max_halvings = max(self.max_halvings, k) if ok.any() else self.max_halvings
            todo = todo[~ok]
            if todo.size == 0:
                break
        if todo.size:  # still outside at 2^-MAX_HALVINGS of the spread: the linearisation at the mean
            raise FilterDivergenceError(
                f"sigma points stay outside the model's domain at t = {t0:.9g} s (kernel time) even at "
                f"{0.5**MAX_HALVINGS:.2g} of their spread: {self.first_clip[1]}")
        self.clipped += int(bad.size)
        return out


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
            if getattr(m, "i_couple", None) is not None:
                c_c, c_s = x[i, m.i_couple]
                changes["rotor__unbalance_couple"] = math.hypot(c_c, c_s)
                changes["rotor__unbalance_couple_phase"] = math.atan2(c_s, c_c)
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


def cholesky_update(x, P, z, R, H):
    """Kalman update of the linear measurement z = H x + v, v ~ N(0, R), in Cholesky form.

    With S = H P Hᵀ + R = L Lᵀ, A = L⁻¹ H P and w = L⁻¹ ν: x⁺ = x + Aᵀ w, P⁺ = P − Aᵀ A (symmetrised).
    The same numbers as the textbook gain K = P Hᵀ S⁻¹ to rounding, from one factorisation that also
    gives the whitened innovation w (NIS = wᵀ w) — no explicit inverse, no Joseph products per step.

    Returns (x⁺, P⁺, ν, S, w)."""
    pht = P @ H.T
    s = H @ pht + R
    y = z - H @ x
    chol = np.linalg.cholesky(s)
    a = np.linalg.solve(chol, pht.T)
    w = np.linalg.solve(chol, y)
    p = P - a.T @ a
    return x + a.T @ w, 0.5 * (p + p.T), y, s, w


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

    def predict(self, dt=None, UT=None, fx=None, **fx_args):
        """filterpy's predict without its last step: filterpy redraws sigma points from the prior for its
        own unscented update, which this filter does not use (its update is the exact linear one) — a
        second matrix square root per step for nothing."""
        from filterpy.kalman.unscented_transform import unscented_transform

        self.compute_process_sigmas(dt)
        self.x, self.P = (UT or unscented_transform)(self.sigmas_f, self.Wm, self.Wc, self.Q, self.x_mean,
                                                     self.residual_x)
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()

    def sigma_points(self):
        """Van der Merwe's scaled sigma points of (x, P), as filterpy's ``MerweScaledSigmaPoints`` builds them
        (rows x, x + U_k, x − U_k with Uᵀ U = (n + λ) P), without its Python loop over the rows."""
        pts = self.points_fn
        u = pts.sqrt(self.spread**2 * self.P)
        return np.vstack([self.x[None, :], self.x[None, :] + u, self.x[None, :] - u])

    def compute_process_sigmas(self, dt, fx=None, **fx_args):  # filterpy hook: the batched propagation
        sigmas = self.sigma_points()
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
        """The update alone (the first sample has no predict before it); the whitened innovation is left
        in ``self.white``."""
        try:
            self.x, self.P, y, s, self.white = cholesky_update(self.x, self.P, z, R, self.H_scaled)
        except np.linalg.LinAlgError:
            raise FilterDivergenceError("the innovation covariance lost positive definiteness") from None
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

    State ξ = [y (rotor, PID), u (2), (c (2)), ln K (absent), o (m)] with u = R(φ) (u_c, u_s) the unbalance
    phasor turning with the shaft: u̇ = ω J u, J = [[0, −1], [1, 0]], and the unbalance force ω² u; a couple
    unbalance c = R(φ) (c_c, c_s) likewise, with the moment (M_x, M_y) = ω² (−c_2, c_1).
    ξ̇ = F ξ + g (gravity) is time-invariant; Φ = expm(F dt) and the process noise by Van Loan's method.
    Means and covariances are reported back in the (u_c, u_s) frame by the inverse rotation.
    """

    def __init__(self, model, dt: float, Qc: np.ndarray, *, linearised: bool = False):
        from amb_validate.model.rotor import gravity_force, mass_matrix

        p = model.params
        if linearised:  # the nonlinear law's tangent at its own gravity equilibrium (nonlinear_tangent)
            a_ss, y_eq = nonlinear_tangent(model)
        else:
            a_ss, y_eq = fr_state_matrix(p, model.omega), None
        ny = a_ss.shape[0]
        if ny != model.n_model:
            raise AmbValidateError("LinearKF: state layout mismatch")
        self.a_ss = a_ss
        n = model.n
        f = np.zeros((n, n))
        f[:ny, :ny] = a_ss
        m_inv = np.linalg.inv(mass_matrix(p.rotor))
        iu = model.i_unbalance
        f[4:8, iu] = m_inv[:, 0:2] * model.omega**2
        f[iu, iu] = model.omega * np.array([[0.0, -1.0], [1.0, 0.0]])
        ic = getattr(model, "i_couple", None)
        if ic is not None:  # the couple phasor turns with the shaft too; its moment (M_x, M_y) = ω² (−c_s, c_c)
            f[4:8, ic] = m_inv[:, 2:4] @ np.array([[0.0, -1.0], [1.0, 0.0]]) * model.omega**2
            f[ic, ic] = model.omega * np.array([[0.0, -1.0], [1.0, 0.0]])
        g = np.zeros(n)
        if y_eq is None:
            g[4:8] = m_inv @ gravity_force(p.rotor)
        else:  # ẏ = A (y − y_eq): the affine term holds gravity and the bias of the magnet law
            g[:ny] = -a_ss @ y_eq
        self.y_equilibrium = y_eq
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
        ic = getattr(self.model, "i_couple", None)
        if ic is not None:
            t[ic, ic] = [[c, -s], [s, c]]
        return t

    def set_state(self, x, P, phi):
        t = self.rotation(phi)
        self.xi = t @ x
        self.P = t @ P @ t.T
        self.white = np.zeros(self.H.shape[0])

    def step(self, z, R):
        """Predict one sample interval, then update with z: (innovation, its covariance S).  The whitened
        innovation L⁻¹ν (S = L Lᵀ) is left in ``self.white``."""
        self.xi = self.Phi @ self.xi + self.gd
        self.P = self.Phi @ self.P @ self.Phi.T + self.Qd
        return self.measure(z, R)

    def measure(self, z, R):
        """The Kalman update (Cholesky form of the gain: P Hᵀ S⁻¹ from the factor of S; the covariance
        update P − K S Kᵀ, symmetrised).  Same numbers as filterpy's update to rounding, without its
        per-step matrix inverse and Joseph products (the filter is linear and its S well conditioned)."""
        self.xi, self.P, y, s, self.white = cholesky_update(self.xi, self.P, z, R, self.H)
        return y, s

    def physical(self, phi):
        """Mean and covariance in the (u_c, u_s) frame at shaft angle φ."""
        t = self.rotation(-phi)
        return t @ self.xi, t @ self.P @ t.T


def nonlinear_tangent(model, *, tol: float = 1e-13, max_iter: int = 30):
    """(A, y_eq): the Jacobian of the simulator's own right-hand side (the compiled kernel, no blocks, no
    unbalance) at its gravity equilibrium y_eq, found by Newton's method from the linear law's equilibrium.

    For ``pid_nonlinear`` this linearises the magnet force about the operating point the rotor actually
    sits at (bias currents plus the integral current that holds the weight) — not about the centred,
    weightless point the ``pid`` law assumes; the filter on it is exact to first order in the vibration
    amplitude over the air gap."""
    from amb_validate.model.frequency_response import linear_steady_state

    p = model.params
    packed = np.array(model.packed, dtype=float)
    packed[K.P_ER] = 0.0
    y = np.array(linear_steady_state(p.replace(rotor__unbalance_eccentricity=0.0), model.omega)[0], dtype=float)
    lay = model.layout
    floor = np.full(y.size, 1e-5)
    floor[lay.qdot] = 1e-2
    if lay.has_pid:
        floor[lay.pid_int] = 1e-7
    f = lambda v: K.rhs_once(0.0, v, packed, model.opts)  # noqa: E731

    def jac(v):
        h = 1e-6 * np.maximum(np.abs(v), floor)
        cols = []
        for i in range(v.size):
            e = np.zeros(v.size)
            e[i] = h[i]
            cols.append((f(v + e) - f(v - e)) / (2 * h[i]))
        return np.column_stack(cols)

    for _ in range(max_iter):
        a = jac(y)
        step = np.linalg.solve(a, -f(y))
        y = y + step
        if np.max(np.abs(step) / floor) < tol / 1e-6:
            break
    return jac(y), y


def fr_state_matrix(params, omega):
    from amb_validate.model.frequency_response import state_matrix

    return state_matrix(params, omega)


def linearisable(model) -> bool:
    """The nonlinear magnet law without blocks or contact stiffness: a tangent filter applies (approximate)."""
    return (model.params.options.amb_force_law == "pid_nonlinear" and not model.blocks
            and model.i_log_stiffness is None)


def linear_model_applies(model) -> bool:
    """The model is linear in state and unbalance: a linear law, no blocks, no contact stiffness."""
    return (model.params.options.amb_force_law in ("stiffness_damping", "dynamic_stiffness", "pid")
            and not model.blocks and model.i_log_stiffness is None)
