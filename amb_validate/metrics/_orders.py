"""Least-squares fit of shaft-order harmonics, whole record and per revolution, and the 1X ellipse.

Phase convention (used by every order metric of the package)::

    x(t) = mean + sum_k A_k cos(k phi(t) - theta_k)

with ``phi`` the shaft angle (0 mod 2 pi at the keyphasor mark), ``A_k >= 0`` the zero-to-peak
amplitude [m] and ``theta_k`` the phase lag [rad]: the k-th order component peaks ``theta_k / k`` of a
radian *after* the keyphasor mark.  The complex phasor is ``X_k = A_k exp(-j theta_k)``, so
``x = mean + Re(sum_k X_k exp(j k phi))``.

The fit is ordinary least squares on the basis ``[1, cos k phi, sin k phi]`` over whole revolutions
(which makes the basis nearly orthogonal, so the fit equals synchronous demodulation when the sampling
is uniform in angle, and stays exact for a pure harmonic signal when it is not).
"""

from __future__ import annotations

import numpy as np

from amb_validate.errors import InputError
from amb_validate.metrics._common import Record, per_revolution_sums, revolution_bounds, sample_chunks


def check_orders(orders, source: str) -> np.ndarray:
    k = np.atleast_1d(np.asarray(orders, dtype=float))
    if k.ndim != 1 or k.size == 0 or not np.all(k > 0) or len(set(k.tolist())) != k.size:
        raise InputError(f"{source}: orders must be distinct positive numbers, got {orders!r}")
    from amb_validate.limits import check_size

    check_size("orders", k.size, f"{source}: {k.size} orders")
    check_size("order", float(k.max()), f"{source}: order {float(k.max()):g}")
    return k


def fit_orders(rec: Record, orders) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fit mean and order phasors over the whole revolutions of the window.

    Returns
    -------
    mean : ndarray (n_channel,)
        [m].
    phasors : complex ndarray (n_order, n_channel)
        ``X_k = A_k exp(-j theta_k)`` [m].
    bounds : ndarray
        Revolution bounds used (see :func:`revolution_bounds`).
    """
    k = check_orders(orders, rec.source)
    phi, e1 = rec.shaft_angle(), rec.unit_phasor
    b = revolution_bounds(rec)
    n_col = 1 + 2 * k.size
    gram = np.zeros((n_col, n_col))
    rhs = np.zeros((rec.cols.shape[0], n_col))
    for sl in sample_chunks(int(b[0]), int(b[-1])):
        basis = _basis(phi[sl], e1[sl], k)  # (n_col, m)
        gram += basis @ basis.T
        rhs += rec.cols[:, sl] @ basis.T
    coef = _solve(gram, rhs.T, rec.source)  # (n_col, n_channel)
    phasors = coef[1::2] - 1j * coef[2::2]
    return coef[0], phasors, b


def _basis(phi: np.ndarray, e1: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Rows [1, cos k1 phi, sin k1 phi, cos k2 phi, ...] -> (1 + 2 n_order, m).

    Integer orders come from powers of exp(j phi) (one complex exponential for all of them; the
    rounding grows like k * 1e-16, harmless for the orders of interest); others get their own.
    """
    basis = np.empty((1 + 2 * k.size, phi.shape[0]))
    basis[0] = 1.0
    power, power_k = e1.copy(), 1
    for i, order in enumerate(k):
        if float(order).is_integer() and order >= power_k:
            while power_k < order:
                power *= e1
                power_k += 1
            e = power
        else:
            e = np.exp(1j * order * phi)
        basis[1 + 2 * i] = e.real
        basis[2 + 2 * i] = e.imag
    return basis


def synthesize(rec: Record, orders, mean, phasors) -> np.ndarray:
    """``mean + Re(sum_k X_k e^{j k phi})`` on every sample of the window -> (n_channel, n)."""
    k = check_orders(orders, rec.source)
    phi, e1 = rec.shaft_angle(), rec.unit_phasor
    coef = np.empty((1 + 2 * k.size, rec.cols.shape[0]))
    coef[0] = mean
    coef[1::2] = phasors.real
    coef[2::2] = -phasors.imag
    out = np.empty_like(rec.cols)
    for sl in sample_chunks(0, rec.n):
        out[:, sl] = coef.T @ _basis(phi[sl], e1[sl], k)
    return out


def _solve(gram, rhs, source):
    try:
        return np.linalg.solve(gram, rhs)
    except np.linalg.LinAlgError:
        raise InputError(f"{source}: order fit is singular (too few samples per revolution?)") from None


def fit_1x_per_revolution(rec: Record) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and 1X phasor of every whole revolution, by a 3-parameter least-squares fit each.

    Returns ``mean (n_rev, n_channel)`` [m], ``phasor (n_rev, n_channel)`` complex [m], ``bounds``.
    """
    e1 = rec.unit_phasor
    b = revolution_bounds(rec)

    def terms(sl):
        c, s, x = e1[sl].real, e1[sl].imag, rec.cols[:, sl]
        return [np.ones_like(c), c, s, c * c, c * s, s * s, x, x * c, x * s]

    n1, sc, ss, scc, scs, sss, sx, sxc, sxs = per_revolution_sums(b, terms)
    gram = np.stack(
        [np.stack([n1, sc, ss], -1), np.stack([sc, scc, scs], -1), np.stack([ss, scs, sss], -1)], -2
    )  # (n_rev, 3, 3)
    rhs = np.stack([sx, sxc, sxs], 1)  # (n_rev, 3, n_channel)
    try:
        coef = np.linalg.solve(gram, rhs)
    except np.linalg.LinAlgError:
        raise InputError(f"{rec.source}: per-revolution 1X fit is singular (too few samples per revolution)") from None
    return coef[:, 0], coef[:, 1] - 1j * coef[:, 2], b


def fit_orders_per_revolution(rec: Record, orders, bounds=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and order phasors of every revolution (or of every span ``bounds[i]:bounds[i+1]``) by a
    least-squares fit on ``[1, cos k phi, sin k phi, ...]`` each: the DFT of each revolution in the
    shaft-angle domain (run-up order tracking).

    Returns ``mean (n_rev, n_channel)`` [m], ``phasors (n_rev, n_order, n_channel)`` complex [m], ``bounds``.
    """
    k = check_orders(orders, rec.source)
    phi, e1 = rec.shaft_angle(), rec.unit_phasor
    b = revolution_bounds(rec) if bounds is None else np.asarray(bounds, dtype=np.int64)
    n_col = 1 + 2 * k.size
    iu, ju = np.triu_indices(n_col)

    def gram_terms(sl):
        basis = _basis(phi[sl], e1[sl], k)
        return [basis[iu] * basis[ju]]

    (g_upper,) = per_revolution_sums(b, gram_terms)  # (n_rev, n_pairs)
    gram = np.zeros((g_upper.shape[0], n_col, n_col))
    gram[:, iu, ju] = g_upper
    gram[:, ju, iu] = g_upper
    rhs = np.empty((g_upper.shape[0], n_col, rec.cols.shape[0]))
    for c in range(rec.cols.shape[0]):  # one channel at a time keeps the temporaries small
        (rc,) = per_revolution_sums(b, lambda sl, c=c: [rec.cols[c, sl] * _basis(phi[sl], e1[sl], k)])
        rhs[:, :, c] = rc
    try:
        coef = np.linalg.solve(gram, rhs)  # (n_rev, n_col, n_channel)
    except np.linalg.LinAlgError:
        raise InputError(f"{rec.source}: per-revolution order fit is singular (too few samples per revolution)") from None
    phasors = coef[:, 1::2] - 1j * coef[:, 2::2]
    return coef[:, 0], phasors, b


def amplitude_phase(phasor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``A = |X|`` [m] and phase lag ``theta = -arg X`` in (-pi, pi] [rad]."""
    theta = -np.angle(phasor)
    theta = np.where(theta <= -np.pi, theta + 2 * np.pi, theta)
    return np.abs(phasor), theta


def ellipse(px: np.ndarray, py: np.ndarray) -> dict:
    """Ellipse traced by ``x = Re(px e^{j phi})``, ``y = Re(py e^{j phi})`` as phi increases.

    Writing ``z = x + j y = F e^{j phi} + B e^{-j phi}`` with the forward and backward circular
    components ``F = (px + j py) / 2`` and ``B = (conj(px) + j conj(py)) / 2``:

    * semi-major axis ``a = |F| + |B|``, semi-minor axis ``b = ||F| - |B||`` [m];
    * tilt of the major axis from +x towards +y, ``(arg F + arg B) / 2`` folded into (-pi/2, pi/2]
      [rad] (undefined for a circle, where it is returned but meaningless);
    * whirl: "forward" when ``|F| > |B|`` (the orbit turns +x -> +y, like the shaft, whose angle
      increases in that sense), "backward" when ``|F| < |B|``, "line" when they are equal to within
      1e-9 relative (a straight-line orbit);
    * the keyphasor mark on the orbit (phi = 0): ``(Re px, Re py)`` [m].
    """
    f = 0.5 * (px + 1j * py)
    bk = 0.5 * (np.conj(px) + 1j * np.conj(py))
    rf, rb = np.abs(f), np.abs(bk)
    tilt = 0.5 * (np.angle(f) + np.angle(bk))
    tilt = (tilt + 0.5 * np.pi) % np.pi - 0.5 * np.pi  # (-pi/2, pi/2]
    tilt = np.where(tilt <= -0.5 * np.pi, tilt + np.pi, tilt)
    tol = 1e-9 * np.maximum(rf + rb, np.finfo(float).tiny)
    whirl = np.where(rf - rb > tol, "forward", np.where(rb - rf > tol, "backward", "line"))
    return {
        "semi_major": rf + rb,
        "semi_minor": np.abs(rf - rb),
        "tilt": tilt,
        "whirl": whirl,
        "forward_radius": rf,
        "backward_radius": rb,
        "mark_x": np.real(px),
        "mark_y": np.real(py),
    }


ELLIPSE_ATTRS = {
    "semi_major": {"units": "m", "long_name": "1X orbit semi-major axis"},
    "semi_minor": {"units": "m", "long_name": "1X orbit semi-minor axis"},
    "tilt": {"units": "rad", "long_name": "major-axis angle from +x towards +y, in (-pi/2, pi/2]"},
    "whirl": {"long_name": "forward (with rotation, +x -> +y) / backward / line"},
    "forward_radius": {"units": "m", "long_name": "forward circular component |F| (full-spectrum +1X line)"},
    "backward_radius": {"units": "m", "long_name": "backward circular component |B| (full-spectrum -1X line)"},
    "mark_x": {"units": "m", "long_name": "x of the 1X orbit at the keyphasor mark, about the mean"},
    "mark_y": {"units": "m", "long_name": "y of the 1X orbit at the keyphasor mark, about the mean"},
}


def xy_index(rec: Record, what: str) -> tuple[int, int]:
    try:
        return rec.axes.index("x"), rec.axes.index("y")
    except ValueError:
        raise InputError(f"{rec.source}: {what} needs axis labels 'x' and 'y', got {rec.axes}") from None
