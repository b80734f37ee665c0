"""The filters: the unscented filter on the batch kernels against the exact linear Kalman filter (two
implementations agreeing), one kernel call per step for all sigma points, the pure-Python propagation
against the kernels, and the covariance square root."""

from __future__ import annotations

import numpy as np
import pytest

from amb_validate.ident import identify
from amb_validate.ident.filters import EquilibratedSqrt
from amb_validate.model.params import load_params
from ident_records import recording


@pytest.fixture(scope="module")
def pid_record():
    return recording(seed=3, law="pid")


def test_ukf_on_the_kernels_agrees_with_the_exact_linear_filter(pid_record):
    """Linear model (time-domain PID, no blocks): the unscented transform of a linear map is exact, so
    the UKF (sigma points through DOPRI5 kernels at rtol 1e-9) must reproduce the exactly discretised KF."""
    p = load_params(options={"amb_force_law": "pid"})
    lin = identify(pid_record, p, blocks=False, method="linear", baseline=False)
    ukf = identify(pid_record, p, blocks=False, method="ukf", baseline=False, rtol=1e-9, atol=1e-13)
    assert lin.info["method"] == "linear" and ukf.info["method"] == "ukf"
    std = np.sqrt(np.diag(lin.parameter_cov))
    np.testing.assert_allclose(ukf.parameter_mean, lin.parameter_mean, rtol=0, atol=1e-3 * std.min())
    np.testing.assert_allclose(ukf.parameter_cov, lin.parameter_cov, rtol=1e-3, atol=1e-6 * std.min() ** 2)
    np.testing.assert_allclose(ukf.nis, lin.nis, rtol=1e-3, atol=1e-6)


def test_one_kernel_call_per_step_propagates_every_sigma_point(pid_record):
    p = load_params(options={"amb_force_law": "pid_nonlinear"})
    r = identify(pid_record, p, blocks=False, window=(0.0, 0.02), baseline=False)
    t = r.info["timing"]
    n_sigma = r.info["filter"]["sigma_points"]
    assert t["kernel_calls"] == t["steps"] == r.time.size - 1
    assert t["propagations"] + r.info["filter"]["sigma_points_carried"] == t["steps"] * n_sigma


def test_python_propagation_agrees_with_the_kernels():
    ds = recording(seed=4, law="stiffness_damping")
    p = load_params()
    kw = dict(blocks=False, method="ukf", window=(0.0, 0.0105), baseline=False, rtol=1e-8, atol=1e-12)
    fast = identify(ds, p, **kw)
    slow = identify(ds, p, propagation="python", **kw)
    std = np.sqrt(np.diag(fast.parameter_cov))
    np.testing.assert_allclose(slow.parameter_mean, fast.parameter_mean, rtol=0, atol=1e-2 * std.min())
    np.testing.assert_allclose(slow.parameter_cov, fast.parameter_cov, rtol=1e-2)


def test_equilibrated_square_root():
    rng = np.random.default_rng(5)
    a = rng.normal(size=(6, 6))
    scale = np.array([1e-9, 1e-6, 1.0, 1e3, 2e-2, 5e-12])
    cov = (a @ a.T + 1e-3 * np.eye(6)) * np.outer(scale, scale)
    sq = EquilibratedSqrt()
    u = sq(cov)
    np.testing.assert_allclose(u.T @ u, cov, rtol=1e-9, atol=1e-12 * np.abs(cov).max())
    assert sq.clipped == 0
    singular = np.outer(scale, scale)  # rank one
    u = sq(singular)
    assert sq.clipped == 5 and np.all(np.isfinite(u))
    np.testing.assert_allclose(u.T @ u, singular, rtol=1e-6, atol=1e-12 * np.abs(singular).max())


def test_divided_difference_covariance_equals_the_unscented_one_for_a_linear_map():
    from filterpy.kalman import unscented_transform

    from amb_validate.ident.filters import KernelUKF

    rng = np.random.default_rng(9)
    n = 6
    a = rng.normal(size=(n, n))
    f = KernelUKF(n, np.eye(2, n), np.ones(n), lambda x, t0, t1: x, alpha=0.3)
    x = rng.normal(size=n)
    cov = a @ a.T + np.eye(n)
    sig = f.points_fn.sigma_points(x, cov)
    jac = rng.normal(size=(n, n))
    moved = sig @ jac.T
    q = 0.1 * np.eye(n)
    m_ut, p_ut = unscented_transform(moved, f.Wm, f.Wc, q)
    m_dd, p_dd = f.divided_difference_transform(moved, f.Wm, f.Wc, q)
    np.testing.assert_allclose(m_dd, m_ut, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(p_dd, jac @ cov @ jac.T + q, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(p_ut, p_dd, rtol=1e-7, atol=1e-7)
    assert f.Wc.min() < 0  # alpha < 1: negative central weights, hence the divided-difference form


def test_sigma_points_outside_the_domain_are_clipped_not_fatal():
    """A propagation that fails beyond a radius around the mean (as a block through its wall does): the
    failed points are moved towards the mean and extrapolated back.  Reference: for a linear map the
    extrapolation is exact, so the clipped images equal the map of the original points."""
    import pytest

    from amb_validate.ident.filters import FilterDivergenceError, KernelPropagator
    from amb_validate.sim import kernels as K

    class Fake(KernelPropagator):
        def __init__(self):
            self.calls = self.propagations = self.integrator_steps = self.clipped = self.max_halvings = 0
            self.first_clip, self._h, self.model = None, 0.0, None

        def _advance(self, x, t0, t1):  # a linear map, "outside the domain" beyond 0.3 from x = 1
            status = np.where(np.abs(x[:, 0] - 1.0) > 0.3, K.BLOCK_PENETRATION, K.OK)
            return 2.0 * x + 1.0, status, np.zeros((x.shape[0], K.N_STATS))

    x = np.array([[1.0, 0.0], [1.25, 0.1], [2.0, 0.2], [-1.5, 0.3]])  # row 0 the mean
    f = Fake()
    np.testing.assert_allclose(f(x, 0.0, 1.0), 2.0 * x + 1.0, rtol=1e-12)
    assert f.clipped == 2 and f.max_halvings == 4  # |−2.5| needs 2^-4 to come within 0.3
    bad_mean = x.copy()
    bad_mean[0, 0] = 5.0  # the mean itself outside: a divergence, reported
    with pytest.raises(FilterDivergenceError, match="mean state left the model's domain"):
        Fake()(bad_mean, 0.0, 1.0)


def test_vectorised_sigma_points_are_filterpys():
    """Two implementations: KernelUKF.sigma_points (vectorised) and filterpy's MerweScaledSigmaPoints."""
    from amb_validate.ident.filters import KernelUKF

    rng = np.random.default_rng(5)
    a = rng.normal(size=(5, 5))
    for alpha, kappa in ((1.0, 0.0), (0.15, 0.0), (0.7, 1.5)):
        f = KernelUKF(5, np.eye(5), np.ones(5), None, alpha=alpha, kappa=kappa)
        f.x, f.P = rng.normal(size=5), a @ a.T + np.eye(5)
        np.testing.assert_allclose(f.sigma_points(), f.points_fn.sigma_points(f.x, f.P), rtol=1e-12, atol=1e-12)
