"""What the filters need from a recording: samples, time base, phase reference and noise floor.

Only the displacement, the time stamps, the shaft angle (``rotor_angle``, from the keyphasor) and,
without a keyphasor, the speed (``speed_rpm``) are read.  Nothing else of the record's metadata is
used: a synthetic recording names the parameter file it was made with, and an identification that read
it would be reading the answer.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.signal

from amb_validate.errors import AmbValidateWarning, InputError
from amb_validate.metrics._common import MODEL_CHANNELS, model_channels, prepare

#: the four measurement channels in the order of the model's sensor vector X_c (docs/model_equations.md)
CHANNELS = MODEL_CHANNELS
#: band of the white-noise floor, as fractions of the sample rate: above every rotor mode and order of
#: interest at the usual rates, below the anti-aliasing roll-off of delta-sigma boards (0.45 fs)
NOISE_BAND = (0.25, 0.45)
#: a phase reference whose residual from a constant-speed fit exceeds this is warned about [rad]
PHASE_RESIDUAL_WARN = math.radians(1.0)


class UndefinedPhaseWarning(AmbValidateWarning):
    """The recording has no keyphasor (no ``rotor_angle``): the unbalance phase is undefined."""


class SpeedVariationWarning(AmbValidateWarning):
    """The shaft angle departs from constant speed: the model runs at one speed."""


@dataclass(frozen=True)
class FilterData:
    """The samples a filter runs on.

    Attributes
    ----------
    time : (n,) record time stamps [s]
    z : (n, m) measured displacement [m], channels ``channels`` (a subset of :data:`CHANNELS`, in its order)
    channel_index : (m,) index of each channel into the model's sensor vector (0..3)
    channels : tuple of "plane.axis" names
    sample_rate : [Hz]
    omega : constant shaft speed of the model [rad/s] (least-squares slope of the shaft angle)
    t_offset : kernel time = record time + t_offset [s]: the model's shaft angle ω t_kernel equals the
        recording's (0 mod 2π at the keyphasor mark); 0 without a keyphasor
    phase_known : a keyphasor gave the shaft angle, with at least one of its events inside the window
    phase_residual : largest departure of the shaft angle from the constant-speed fit [rad]
    source : name of the recording for messages
    """

    time: np.ndarray
    z: np.ndarray
    channel_index: np.ndarray
    channels: tuple
    sample_rate: float
    omega: float
    t_offset: float
    phase_known: bool
    phase_residual: float
    source: str
    #: why the phase is undefined ("" when it is known)
    phase_note: str = ""

    @property
    def n(self) -> int:
        return int(self.time.shape[0])

    @property
    def kernel_time(self) -> np.ndarray:
        """Model time of every sample [s]."""
        return self.time + self.t_offset

    @property
    def shaft_angle(self) -> np.ndarray:
        """Model shaft angle ω t_kernel of every sample [rad]."""
        return self.omega * self.kernel_time


def filter_data(measured, window=None, *, min_revolutions: float = 2.0) -> FilterData:
    """Check a common-data-model record and cut the window the filter will run on.

    Parameters
    ----------
    measured : xarray.Dataset
        ``displacement(time, plane, axis)`` [m]; ``rotor_angle(time)`` [rad] when a keyphasor was
        recorded, else ``attrs["speed_rpm"]``.
    window : (float, float), optional
        Time window [s], both ends included.

    Warns
    -----
    UndefinedPhaseWarning  no ``rotor_angle``: the unbalance phase cannot be referenced to the shaft
    SpeedVariationWarning  the shaft angle departs from a constant speed by more than 1°
    """
    rec = prepare(measured, window)
    source = rec.source
    index, rows = model_channels(rec)
    if not index:
        raise InputError(f"{source}: displacement has none of the channels left/right x/y the model measures "
                         f"(planes {list(rec.planes)}, axes {list(rec.axes)})")
    z = np.ascontiguousarray(rec.cols[rows].T)
    t = rec.time
    if rec.angle is not None:
        slope, intercept = np.polyfit(t, rec.angle, 1)
        residual = float(np.max(np.abs(rec.angle - (slope * t + intercept))))
        omega, phase_known = float(slope), True
        if not omega > 0:
            raise InputError(f"{source}: rotor_angle does not increase over the window")
        # kernel time t_k with ω t_k ≡ φ (mod 2π): the smallest non-negative offset
        t_offset = float(np.mod(intercept, 2.0 * math.pi) / omega)
        # a keyphasor event is timed to within half a sample (a step edge): the angle between events can
        # depart from constant speed by that much without the shaft doing so
        if residual > PHASE_RESIDUAL_WARN + 0.5 * omega / float(rec.sample_rate):
            warnings.warn(f"{source}: the shaft angle departs from constant speed by up to "
                          f"{math.degrees(residual):.3g}° over the window; the model runs at the mean speed "
                          f"{omega * 30 / math.pi:.6g} r/min (shorten the window)", SpeedVariationWarning, stacklevel=3)
    else:
        if rec.speed_hz is None:
            raise InputError(f"{source}: no keyphasor (rotor_angle) and no speed (attrs speed_rpm): the model "
                             "needs the shaft speed (give --rpm)")
        omega, phase_known, t_offset, residual = 2.0 * math.pi * rec.speed_hz, False, 0.0, 0.0
        warnings.warn(f"{source}: no keyphasor (no rotor_angle): the unbalance phase is undefined (only its "
                      "magnitude is identified; phases refer to the start of the window)", UndefinedPhaseWarning,
                      stacklevel=3)
    phase_note = "" if phase_known else "the record has no keyphasor (no rotor_angle)"
    if phase_known and "keyphasor_event_time" in measured.variables:
        events = np.asarray(measured["keyphasor_event_time"].values, dtype=float)
        if not np.any((events >= t[0]) & (events <= t[-1])):
            # the angle inside the window is extrapolated from revolutions outside it: not a phase reference
            phase_known = False
            phase_note = (f"the window {t[0]:.6g}–{t[-1]:.6g} s holds no keyphasor edge (the shaft angle there is "
                          "extrapolated)")
            warnings.warn(f"{source}: {phase_note}: the unbalance phase is undefined (only its magnitude is "
                          "identified)", UndefinedPhaseWarning, stacklevel=3)
    revolutions = omega * (t[-1] - t[0]) / (2.0 * math.pi)
    if t.size < 3:
        raise InputError(f"{source}: the window holds {t.size} samples; identification needs more")
    if revolutions < min_revolutions:
        raise InputError(f"{source}: the window holds {revolutions:.3g} revolutions; identification needs at "
                         f"least {min_revolutions:g}")
    return FilterData(time=t, z=z, channel_index=np.asarray(index, dtype=np.int64),
                      channels=tuple(f"{CHANNELS[k][0]}.{CHANNELS[k][1]}" for k in index),
                      sample_rate=float(rec.sample_rate), omega=omega, t_offset=t_offset,
                      phase_known=phase_known, phase_residual=residual, source=source, phase_note=phase_note)


def _floor_bins(n: int, sample_rate: float, shaft_hz: float | None, band=NOISE_BAND) -> tuple[int, np.ndarray]:
    """(Welch segment length, mask of the one-sided frequencies averaged) of :func:`noise_floor`: the
    ``band`` (fractions of fs) without ±2 bins around every shaft order in it (if 3 bins remain)."""
    nperseg = int(min(256, max(16, n // 8)))
    f = np.fft.rfftfreq(nperseg, 1.0 / sample_rate)
    keep = (f >= band[0] * sample_rate) & (f <= band[1] * sample_rate)
    if shaft_hz:
        df = f[1] - f[0]
        orders = np.arange(1, int(f[-1] / shaft_hz) + 2) * shaft_hz
        near = np.min(np.abs(f[:, None] - orders[None, :]), axis=1) <= 2 * df
        if np.count_nonzero(keep & ~near) >= 3:
            keep &= ~near
    return nperseg, keep


def noise_floor_moments(n: int, sample_rate: float, *, shaft_hz: float | None = None, band=NOISE_BAND,
                        tail: int | None = None) -> dict:
    """How well :func:`noise_floor` knows a white noise's variance from ``n`` samples: its estimate σ̂²
    is a quadratic form zᵀAz of the samples (Welch segments of ``nperseg`` with 50 % overlap, each
    detrended and Hann-windowed, the band's bins averaged), so for white Gaussian noise of variance σ²
    (exactly, no asymptotics)

    * ``var_rel`` = var(σ̂²)/σ⁴ = 2 tr(A²)/tr(A)², and ``dof`` = 2/var_rel, its χ² degrees of freedom;
    * ``cov_rel`` = cov(s², σ̂²)/σ⁴ = 2 Σ_tail A_ii / (N tr A) with s² the mean square of the last
      ``tail`` = N samples (what a filter's NIS averages over its second half): the floor is made partly
      of the same samples, so the two are correlated.

    Returns ``{"var_rel", "cov_rel", "dof", "nperseg", "segments", "bins"}``.
    """
    from scipy.signal import get_window

    nperseg, keep = _floor_bins(n, sample_rate, shaft_hz, band)
    step = nperseg - nperseg // 2  # scipy's default overlap: nperseg // 2
    segments = (n - nperseg) // step + 1
    w = get_window("hann", nperseg)
    m = np.arange(nperseg)
    bins = np.flatnonzero(keep)
    # the windowed DFT row of each bin; detrend="constant" removes the segment mean before the window, so
    # the row acting on the raw segment is w·e − mean(w·e)
    h = w[None, :] * np.exp(-2j * np.pi * bins[:, None] * m[None, :] / nperseg)
    h = h - h.mean(axis=1, keepdims=True)
    p = np.real(np.conj(h).T @ h)  # one segment's quadratic form, Σ_bins |h·x|² = xᵀ P x
    tr_a = segments * np.trace(p)
    overlap = float(np.sum(p[step:, step:] * p[: nperseg - step, : nperseg - step])) if segments > 1 else 0.0
    tr_a2 = segments * float(np.sum(p * p)) + 2 * (segments - 1) * overlap
    var_rel = 2.0 * tr_a2 / tr_a**2
    cov_rel = 0.0
    if tail:
        tail = int(min(tail, n))
        diag = np.zeros(n)
        for s_ in range(segments):
            diag[s_ * step: s_ * step + nperseg] += np.diag(p)
        cov_rel = 2.0 * float(diag[n - tail:].sum()) / (tail * tr_a)
    return {"var_rel": float(var_rel), "cov_rel": float(cov_rel), "dof": float(2.0 / var_rel),
            "nperseg": int(nperseg), "segments": int(segments), "bins": int(bins.size)}


def noise_floor(z: np.ndarray, sample_rate: float, *, shaft_hz: float | None = None, band=NOISE_BAND,
                source: str = "<record>") -> np.ndarray:
    """White-noise standard deviation per channel from the high-frequency floor of the spectrum [m].

    The one-sided Welch PSD of white noise of variance s² is 2 s²/fs; s² is read as fs/2 times the mean
    PSD over ``band`` (fractions of fs), leaving out ±2 bins around every shaft order that falls in it.
    Above a few kHz a rotor on magnetic bearings has no response left (the closed loop rolls off like
    1/(m ω²)), so what remains there is the probes' and the converter's noise.

    Parameters
    ----------
    z : (n, m) samples [m];  sample_rate : [Hz];  shaft_hz : shaft frequency [Hz] (orders excluded)
    """
    z = np.asarray(z, dtype=float)
    n = z.shape[0]
    nperseg, keep = _floor_bins(n, sample_rate, shaft_hz, band)
    _f, pxx = scipy.signal.welch(z, fs=sample_rate, nperseg=nperseg, axis=0, detrend="constant")
    if np.count_nonzero(keep) < 2:
        raise InputError(f"{source}: too few samples ({n}) for a noise floor; give the noise level (noise=)")
    var = 0.5 * sample_rate * pxx[keep].mean(axis=0)
    sigma = np.sqrt(var)
    if not np.all(sigma > 0):
        raise InputError(f"{source}: a channel has no noise above {band[0] * sample_rate:g} Hz (constant or "
                         "filtered data?); give the noise level (noise=)")
    return sigma
