"""Recordings → what the fit compares with the model: per-revolution 1X vectors of a run-up or coast-down
(the order tracking of :mod:`amb_validate.runup`), the mean 1X of a steady recording, the measured
sensitivity of an injection recording (the H1 estimate of :mod:`amb_validate.stability.measured`), each point with
its measurement uncertainty.

Uncertainty of a 1X vector.  Each revolution is fitted by least squares (:func:`per_revolution_1x`: the
orders 1-3 and the change of the 1X over the turn); its residual variance σ² gives the standard deviation
of the real and of the imaginary part of the 1X vector, σ·sqrt(2/N), and the keyphasor's timing adds its
phase uncertainty (:func:`_observation_1x`).  A steady recording's 1X is the
mean over its revolutions, with the standard error of that mean (the scatter between revolutions: noise,
drift and keyphasor jitter alike).  A sensitivity line's is |H1|·ε with Bendat & Piersol's random error
ε = sqrt(1 − γ²)/(|γ| sqrt(2 n_d)) (:func:`amb_validate.stability.measured.random_error`), on valid lines only.

A run-up is read as quasi-steady: each revolution's 1X is the steady response at its mean speed (the error
is first order in the sweep rate: 0.15 % at 2000 r/min/s for the paper's rotor, tests/closed_form_runup.py).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from amb_validate.errors import InputError

#: orders fitted per revolution (the 1X is kept; 2X and 3X keep harmonics out of its residual)
TRACKED_ORDERS = (1.0, 2.0, 3.0)
#: the smallest standard deviation a point gets, relative to the largest |value| of its recording: data
#: without noise (a closed form, a noise-free simulation: coherence 1, residual 0) would otherwise get
#: infinite weight; far below any measured noise (a 16-bit converter is 1.5e-5 of full scale)
SIGMA_FLOOR = 1e-7
LOOPS = ("left_x", "left_y", "right_x", "right_y")


@dataclass
class Observation:
    """One recording, as the fit sees it.

    Attributes
    ----------
    kind : "bode" (run-up / coast-down 1X), "steady" (1X at one speed) or "sensitivity" (S_ii of an injection)
    source : the file;  sha256 : its hash
    omega : (n,) shaft speed of each point [rad/s]
    frequency : (n,) frequency of each point [Hz] (the 1X: the shaft frequency; S: the line)
    value : (n, 4) complex, the 1X vector at the sensors [m] (left x, left y, right x, right y) or S_ii [-]
    sigma : (n, 4) standard deviation of the real and of the imaginary part of ``value`` (same unit)
    valid : (n, 4) bool, the points the fit uses
    settings : how the data were made (revolutions, averages, ...)
    phase_var : (n,) or None, the variance [rad²] of an error of the phase reference common to the four
        channels of a point (the keyphasor's timing): the residuals of a point are then correlated, with
        covariance diag(σ²) + phase_var·w wᵀ, w = the parts of j·value (the direction a common phase error
        moves them); the fit whitens them (:meth:`whiten`)
    """

    kind: str
    source: str
    sha256: str
    omega: np.ndarray
    frequency: np.ndarray
    value: np.ndarray
    sigma: np.ndarray
    valid: np.ndarray
    settings: dict = field(default_factory=dict)
    phase_var: np.ndarray | None = None

    def whiten(self, residual: np.ndarray) -> np.ndarray:
        """The complex residuals (n, 4) (model − measured) as independent unit-variance numbers: each valid
        real and imaginary part over its σ, and, with ``phase_var``, the common phase error of each point
        taken out by its covariance's inverse square root (Sherman-Morrison:
        (D + u uᵀ)^(−1/2) = D^(−1/2) (I − β z zᵀ), z = D^(−1/2) u, β = (1 − 1/sqrt(1 + zᵀz))/zᵀz)."""
        r = np.concatenate([residual.real / self.sigma, residual.imag / self.sigma], axis=1)  # (n, 8)
        valid = np.concatenate([self.valid, self.valid], axis=1)
        r = np.where(valid, r, 0.0)
        if self.phase_var is not None:
            w = 1j * self.value
            z = np.concatenate([w.real / self.sigma, w.imag / self.sigma], axis=1)
            z = np.where(valid, z, 0.0) * np.sqrt(self.phase_var)[:, None]
            zz = np.sum(z * z, axis=1)
            with np.errstate(invalid="ignore", divide="ignore"):
                beta = np.where(zz > 0, (1.0 - 1.0 / np.sqrt(1.0 + zz)) / zz, 0.0)
            r = r - (beta * np.sum(z * r, axis=1))[:, None] * z
        return r[valid]

    @property
    def n_points(self) -> int:
        return int(np.count_nonzero(self.valid))

    @property
    def speed_range_rpm(self) -> tuple[float, float]:
        rpm = self.omega * 30.0 / math.pi
        return float(np.min(rpm)), float(np.max(rpm))

    def describe(self) -> str:
        lo, hi = self.speed_range_rpm
        name = Path(self.source).name
        if self.kind == "bode":
            return f"{name}: 1X of a {'run-up' if self.omega[-1] > self.omega[0] else 'coast-down'} {lo:.0f}-{hi:.0f} r/min, {self.n_points} vectors"
        if self.kind == "steady":
            return f"{name}: steady 1X at {lo:.0f} r/min"
        return (f"{name}: sensitivity at {lo:.0f} r/min, {self.frequency[self.valid.any(1)].min():.4g}-"
                f"{self.frequency[self.valid.any(1)].max():.4g} Hz, {self.n_points} lines")


def file_sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def per_revolution_1x(ds, *, window=None):
    """Per-revolution 1X vectors with their uncertainty: the run-up tracking's estimator
    (:func:`amb_validate.runup.tracking.track_orders`, one implementation for ``runup`` and ``calibrate``).

    Each whole revolution (keyphasor mark to mark) is fitted by least squares on [1, cos kφ, sin kφ]
    (k = 1, 2, 3) on the shaft angle smoothed through the keyphasor events (their own timing errors would
    otherwise ramp the angle across each revolution and leak conj(X)·Δ/4π into the vector: 0.5 % at
    20 000 r/min and 10 kHz); the residual variance σ² (over N − 7 degrees of freedom) gives the standard
    deviation σ·sqrt(2/N) of the real and of the imaginary part of the 1X vector.  A 1X that changes
    through the revolution by D (a run-up's grows as Ω² at low speed) leaks j conj(D)/(4π) into the fit
    (0.45 % in quadrature at 2000 r/min on a 2000 r/min/s ramp, exactly what the integral gain acts on);
    the tracking removes it with D from the neighbouring revolutions: the vector is the 1X at mid-turn,
    exact for a linear change.

    Returns
    -------
    dict: ``omega`` (n,) mean speed of each revolution [rad/s], ``vector`` (n, 4) complex [m], ``sigma``
    (n, 4) [m], ``samples`` (n,), ``time`` (n,) mid-time [s]
    """
    from amb_validate.metrics._common import prepare, revolution_bounds
    from amb_validate.runup.tracking import track_orders

    rec = prepare(ds, window)
    if rec.angle is None:
        raise InputError(f"{rec.source}: a 1X (Bode) fit needs the shaft angle of a keyphasor (rotor_angle); this "
                         "recording has none, so its 1X has no phase")
    if revolution_bounds(rec).size < 4:
        raise InputError(f"{rec.source}: fewer than 3 whole revolutions to fit a 1X on")
    tr = track_orders(ds, TRACKED_ORDERS, window=window)
    return {"omega": tr["omega"], "vector": tr["phasors"][:, 0, :], "sigma": tr["sigma"][:, 0, :],
            "samples": tr["samples"], "time": tr["time"], "duration": tr["duration"], "timing": tr["timing"]}


def _floored(sigma, value):
    return np.maximum(sigma, SIGMA_FLOOR * float(np.nanmax(np.abs(value))))


def _timing_parts(timing) -> tuple[float, float]:
    """(scatter std [s] of one keyphasor event about a smooth angle, systematic bound [s] of the rounding's
    mean over the record) of the record's keyphasor (:class:`amb_validate.speed.EdgeTiming`; 0, 0 when the
    record does not say).

    A revolution's phase sees its events' whole scatter (``event_std``: a step's rounding and the noise on a
    ramp); a mean over the record sees the rounding's bounded mean (``systematic_bound``) and the noise
    averaged (in the scatter between the revolutions of a steady recording)."""
    if timing is None:
        return 0.0, 0.0
    return float(timing.event_std), float(timing.systematic_bound)


def _observation_1x(ds, source: str, sha: str, window=None) -> Observation:
    """Per-revolution 1X (a run-up) or its mean (steady).  The keyphasor's timing is part of each vector's
    uncertainty: a revolution's phase is off by its events' scatter about the smooth angle, variance
    Ω² σ_t² (σ_t: :attr:`amb_validate.speed.EdgeTiming.event_std`), and the mean over the recording by the
    systematic bound b of the rounding's mean (as uniform: Ω² b²/3); a phase error δ moves X by |X| δ, half
    of its variance on each of the real and imaginary parts."""
    from amb_validate.runup.tracking import CONSTANT_SPEED

    track = per_revolution_1x(ds, window=window)
    timing = track["timing"]
    if timing is not None:  # the bound of the tracked revolutions' span (what a steady mean is taken over)
        timing = timing.window(float(track["time"][0] - 0.5 * track["duration"][0]),
                               float(track["time"][-1] + 0.5 * track["duration"][-1]))
    t_random, t_bound = _timing_parts(timing)
    # each revolution's speed: the tracking's angle span over its time span (the angle smoothed through the
    # events: a revolution's own period would carry both of its events' rounding, at 18 000 r/min and 10 kHz
    # per-revolution speeds 3 % apart; the smoothed speed is the closed form's to 1e-5)
    omega, vec = track["omega"], track["vector"]
    change = (np.max(omega) - np.min(omega)) / np.mean(omega)
    settings = {"revolutions": int(omega.size), "orders_per_revolution": list(TRACKED_ORDERS),
                "keyphasor_event_std_s": t_random, "keyphasor_systematic_bound_s": t_bound}
    if change > CONSTANT_SPEED:
        # the smoothed angle's error is common to the four channels (one keyphasor) and smooth along the
        # run: its variance at a point is the spline's share df of an event's (a linear smoother's mean
        # pointwise variance, trace(H)/N), Ω² σ_t² df, but it is one error over the 1/df revolutions of a
        # knot span.  Counted as independent per revolution it must carry the span's length: Ω² σ_t² per
        # revolution gives averages over spans (what the gains and the unbalance are) their right variance
        # (and over-states the scatter between neighbours, which the fit does not need)
        phase_var = omega**2 * (t_random**2 + t_bound**2 / 3.0)
        sigma = _floored(track["sigma"], vec)
        valid = np.isfinite(vec) & (sigma > 0)
        valid &= valid.all(axis=1, keepdims=True)  # a revolution is whole or out (its channels correlate)
        return Observation("bode", source, sha, omega, omega / (2 * math.pi), vec, sigma, valid, settings,
                           phase_var=phase_var)
    n = omega.size
    if n < 3:
        raise InputError(f"{source}: a steady 1X needs at least 3 whole revolutions, the recording has {n}")
    mean = vec.mean(axis=0)
    w = float(omega.mean())
    scatter2 = 0.5 * (vec.real.var(axis=0, ddof=1) + vec.imag.var(axis=0, ddof=1)) / n  # noise and random timing
    scatter = _floored(np.sqrt(scatter2), vec)
    return Observation("steady", source, sha, np.array([w]), np.array([w / (2 * math.pi)]),
                       mean[None, :], scatter[None, :], np.ones((1, 4), dtype=bool), settings,
                       phase_var=np.array([w**2 * t_bound**2 / 3.0]))


def _observation_sensitivity(path, rig, source: str, sha: str) -> Observation:
    from amb_validate.stability.measured import random_error, sensitivity_files

    est = sensitivity_files(path, rig=rig)
    data = est.data
    speed = est.settings.get("speed_rpm")
    if not speed:
        raise InputError(f"{source}: the sensitivity's shaft speed is unknown (no keyphasor and no speed_rpm): the "
                         "model's gyroscopic terms need it")
    freq = np.asarray(data["frequency"].values, dtype=float)
    h1 = np.asarray(data["h1"].transpose("frequency", "loop").values)
    coh = np.asarray(data["coherence"].transpose("frequency", "loop").values)
    valid = np.asarray(data["valid"].transpose("frequency", "loop").values, dtype=bool) & (freq[:, None] > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        eps = random_error(coh, est.settings["n_avg"])
    valid &= np.isfinite(eps)
    sigma = np.where(valid, _floored(np.abs(h1) * np.where(valid, eps, 0.0), np.where(valid, h1, 0.0)), np.inf)
    keep = valid.any(axis=1)
    omega = np.full(int(keep.sum()), float(speed) * math.pi / 30.0)
    return Observation("sensitivity", source, sha, omega, freq[keep], h1[keep], sigma[keep], valid[keep],
                       {"n_avg": int(est.settings["n_avg"]), "estimator": "H1", "window": est.settings["window"],
                        "recorded_settings": dict(est.settings.get("recorded_settings") or {})})


def has_injection(path) -> bool:
    """The recording holds ``Injection/<plane>_<axis>`` channels (an ISO 14839-3 measurement)."""
    from amb_validate.io import read
    from amb_validate.records import NETCDF_SUFFIXES
    from amb_validate.stability.measured import INJECTION_GROUP

    p = Path(path)
    if p.suffix.lower() in NETCDF_SUFFIXES:
        import xarray as xr

        with xr.open_dataset(p) as ds:
            return "injection" in ds.variables
    raw = read(p)
    try:
        return any(str(v.attrs.get("original_name", name)).startswith(f"{INJECTION_GROUP}/") for name, v in raw.data_vars.items())
    finally:
        raw.close()


def load_observation(path, *, rig=None, window=None) -> Observation:
    """A recording file as an :class:`Observation` (its kind from what it holds: injection channels → the
    sensitivity; else a keyphasor → the 1X, a run-up or coast-down when the speed changes by more than 1 %).

    Raises
    ------
    InputError  the file's problem in one line; a recording without a keyphasor (a 1X needs its phase)
    """
    from amb_validate.records import load_record

    source = str(path)
    sha = file_sha256(path)
    if has_injection(path):
        return _observation_sensitivity(path, rig, source, sha)
    ds = load_record(path, rig)
    obs = _observation_1x(ds, source, sha, window)
    obs.settings["recorded_settings"] = _recorded(ds.attrs.get("recorded_settings"))
    obs.settings["calibration"] = str(ds.attrs.get("calibration", "") or "")  # the rig's [model], for model_setup
    obs.settings["synthetic"] = str(ds.attrs.get("synthetic", ""))  # the report's banner for a synthetic file
    return obs


def _recorded(text) -> dict:
    import json

    try:
        out = json.loads(text or "{}")
    except (TypeError, ValueError):
        return {}
    return out if isinstance(out, dict) else {}


__all__ = ["Observation", "load_observation", "per_revolution_1x", "file_sha256", "has_injection", "TRACKED_ORDERS"]
