"""Spectra of shaft displacement: amplitude spectrum, Welch PSD, order amplitudes / phases, full
spectrum (forward / backward whirl), and RMS in frequency bands (sub-synchronous, broadband).

Scaling conventions
-------------------
* :func:`amplitude_spectrum` -- one-sided, **peak** (zero-to-peak) amplitude [m]: a sinusoid of
  amplitude ``A`` at a bin centre reads ``A``.  The taper's coherent gain ``sum(w) / N`` is divided
  out; the DC bin is not doubled.  Between bins a Hann taper reads low by up to 15.1 % (scalloping,
  -1.42 dB), scipy's flat-top taper by < 0.12 % (-0.01 dB): use ``taper="flattop"`` for
  amplitudes off the bin grid.
* :func:`psd` -- one-sided power spectral density [m^2/Hz] (``scipy.signal.welch``, density scaling:
  the taper's noise-equivalent bandwidth ``ENBW = fs sum(w^2) / sum(w)^2`` is divided out, so white
  noise of variance ``s^2`` reads ``2 s^2 / fs``, and the PSD integrates to the signal's variance).
* :func:`full_spectrum` -- two-sided spectrum of ``z = x + j y`` per plane [m]; positive frequencies
  are forward whirl (+x -> +y, with the shaft), negative ones backward.  Line height = radius of the
  circular component: a 1X ellipse shows ``|F|`` at +1X and ``|B|`` at -1X, with
  ``semi-major = |F| + |B|``, ``semi-minor = ||F| - |B||``.
* :func:`order_amplitudes` -- least-squares fit over whole revolutions, phases referenced to the
  keyphasor: ``x(t) = mean + sum_k A_k cos(k phi(t) - theta_k)``, ``theta_k`` = phase lag [rad] in
  [0, 2 pi) (see :mod:`amb_validate.metrics.phase`).
* :func:`band_energy` -- RMS [m] in frequency bands from the Welch PSD, ``sqrt(sum PSD df)``, with
  the order lines ``k * f1`` (+- ``line_halfwidth``) left out when asked.

The word ``window`` always means the time window ``(t0, t1)`` [s], as in the rest of the package; the
spectral window function is ``taper`` (any name ``scipy.signal.get_window`` knows: "hann",
"flattop", "boxcar", ("kaiser", 8), ...).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.fft
import scipy.signal
import xarray as xr

from amb_validate.errors import InputError
from amb_validate.metrics._common import prepare
from amb_validate.metrics._orders import amplitude_phase, check_orders, fit_orders, synthesize, xy_index

__all__ = [
    "amplitude_spectrum",
    "psd",
    "order_amplitudes",
    "full_spectrum",
    "band_energy",
    "subsynchronous_rms",
    "broadband_rms",
    "taper_properties",
]

# Default frequency resolution of the PSD as a fraction of 1X: fine enough that the Hann main lobe of
# the 1X line (+- 2 bins) stays within +- 1/8 X and sub-synchronous content is resolved.
_PSD_BINS_PER_ORDER = 16
# Default half-width of an excluded order line, in PSD bins: the Hann main lobe is +- 2 bins; two more
# bins take the first side lobes (-31 dB, falling 18 dB/octave) out of the band sums.
_LINE_HALFWIDTH_BINS = 4
# Orders fitted and subtracted in the time domain before band sums (see _without_orders).
_SUBTRACT_ORDERS = 4


def _taper(taper, n: int, source: str) -> np.ndarray:
    try:
        return scipy.signal.get_window(taper, n, fftbins=True)
    except (ValueError, TypeError) as exc:
        raise InputError(f"{source}: unknown taper {taper!r} ({exc})") from None


def taper_properties(taper, n: int, sample_rate: float) -> dict:
    """Coherent gain ``sum(w)/N`` [-], ENBW in bins ``N sum(w^2)/sum(w)^2`` [-] and in hertz [Hz] of
    the periodic (DFT-even) taper of ``n`` samples."""
    return _window_constants(_taper(taper, n, "<taper>"), sample_rate)


def _window_constants(w: np.ndarray, sample_rate: float) -> dict:
    n = w.shape[0]
    s1, s2 = float(w.sum()), float(np.dot(w, w))
    enbw_bins = n * s2 / s1**2
    return {"coherent_gain": s1 / n, "enbw_bins": enbw_bins, "enbw_hz": enbw_bins * sample_rate / n}


def _taper_attrs(taper, w, fs) -> dict:
    props = _window_constants(w, fs)
    return {
        "taper": str(taper),
        "coherent_gain": props["coherent_gain"],
        "enbw_hz": props["enbw_hz"],
        "resolution_hz": fs / w.shape[0],
    }


def amplitude_spectrum(ds, window=None, *, taper="hann", detrend=True, **kw) -> xr.DataArray:
    """One-sided peak-amplitude spectrum per probe.

    Parameters
    ----------
    ds : xarray.Dataset or xarray.DataArray
        Common data model (``displacement(time, plane, axis)`` [m]).
    window : (float, float), optional
        Time window ``(t0, t1)`` [s]; default the whole record.
    taper : str or tuple
        Spectral window (``scipy.signal.get_window`` name), default "hann".
    detrend : bool
        Subtract the mean first (default), so the static sag does not leak into the low bins.

    Returns
    -------
    xarray.DataArray (frequency, plane, axis)
        Peak amplitude [m] at ``frequency`` [Hz] = k fs / N.  Attrs: ``taper``, ``coherent_gain``,
        ``enbw_hz`` [Hz], ``resolution_hz`` [Hz].
    """
    rec = prepare(ds, window, **kw)
    n, fs = rec.n, rec.sample_rate
    w = _taper(taper, n, rec.source)
    amp = np.empty((rec.cols.shape[0], n // 2 + 1))
    # One channel at a time keeps the complex temporaries at n/2 values.
    for c, col in enumerate(rec.cols):
        if detrend:
            col = col - col.mean()
        amp[c] = np.abs(scipy.fft.rfft(col * w))
    amp *= 2.0 / w.sum()
    amp[:, 0] *= 0.5
    if n % 2 == 0:
        amp[:, -1] *= 0.5  # the Nyquist bin has no negative-frequency twin either
    freq = np.arange(amp.shape[1]) * (fs / n)
    out = rec.probes_like(amp.T, leading=(("frequency", freq),))
    out.attrs.update(units="m", long_name="peak amplitude spectrum", **_taper_attrs(taper, w, fs))
    out["frequency"].attrs["units"] = "Hz"
    return out


def _default_nperseg(rec) -> int:
    if rec.speed_hz is not None:
        target = _PSD_BINS_PER_ORDER * rec.sample_rate / rec.speed_hz
    else:
        target = 4096
    return int(min(rec.n, 2 ** math.ceil(math.log2(max(target, 16)))))


def psd(ds, window=None, *, taper="hann", nperseg=None, overlap=0.5, **kw) -> xr.DataArray:
    """One-sided Welch power spectral density per probe [m^2/Hz].

    Parameters
    ----------
    taper : str or tuple
        Spectral window per segment (default "hann").
    nperseg : int, optional
        Segment length [samples]; default the power of two giving a resolution of at most 1X / 16
        (4096 when the speed is unknown), capped at the record length.
    overlap : float
        Segment overlap as a fraction of ``nperseg`` (default 0.5).

    Returns
    -------
    xarray.DataArray (frequency, plane, axis)
        PSD [m^2/Hz] (segment mean removed, density scaling).  Attrs ``taper``, ``enbw_hz``,
        ``resolution_hz``, ``n_segments``, ``nperseg``.
    """
    return _welch(prepare(ds, window, **kw), taper=taper, nperseg=nperseg, overlap=overlap)


def _welch(rec, *, taper="hann", nperseg=None, overlap=0.5) -> xr.DataArray:
    fs = rec.sample_rate
    nps = _default_nperseg(rec) if nperseg is None else int(nperseg)
    if not 2 <= nps <= rec.n:
        raise InputError(f"{rec.source}: nperseg must be in [2, {rec.n}], got {nperseg!r}")
    if not 0.0 <= overlap < 1.0:
        raise InputError(f"{rec.source}: overlap must be in [0, 1), got {overlap!r}")
    noverlap = int(round(overlap * nps))
    w = _taper(taper, nps, rec.source)  # also a clean error for a bad taper name
    # One channel at a time: scipy holds every segment's spectrum at once (~ 2 n complex values).
    p = None
    for c, col in enumerate(rec.cols):
        freq, pc = scipy.signal.welch(
            col, fs=fs, window=w, nperseg=nps, noverlap=noverlap, detrend="constant",
            return_onesided=True, scaling="density",
        )
        if p is None:
            p = np.empty((freq.shape[0], rec.cols.shape[0]))
        p[:, c] = pc
    out = rec.probes_like(p, leading=(("frequency", freq),))
    n_seg = 1 + (rec.n - nps) // (nps - noverlap)
    out.attrs.update(
        units="m^2/Hz", long_name="power spectral density (Welch)", nperseg=nps, n_segments=int(n_seg),
        **_taper_attrs(taper, w, fs),
    )
    out["frequency"].attrs["units"] = "Hz"
    return out


def order_amplitudes(ds, window=None, *, orders=(1, 2, 3), **kw) -> xr.Dataset:
    """Amplitude and phase of shaft orders (1X, 2X, ...) per probe.

    Least-squares fit of ``x(t) = mean + sum_k A_k cos(k phi(t) - theta_k)`` over the whole
    revolutions of the window, ``phi`` = ``rotor_angle`` (keyphasor-referenced) or, without it,
    ``2 pi f (t - t_start)`` from ``speed_rpm`` (phases then relative to the window start).

    Parameters
    ----------
    orders : sequence of float
        Orders ``k`` (multiples of the shaft speed; 0.5 for half-speed whirl is allowed).

    Returns
    -------
    xarray.Dataset
        ``amplitude(order, plane, axis)`` [m] zero-to-peak, ``phase(order, plane, axis)`` [rad] lag in
        [0, 2 pi) (metrics/phase.py), ``mean(plane, axis)`` [m]; ``frequency(order)`` [Hz].  Attrs ``speed_hz``,
        ``n_revolutions``, ``phase_reference``, ``phase_convention``.
    """
    rec = prepare(ds, window, **kw)
    k = check_orders(orders, rec.source)
    mean, phasors, b = fit_orders(rec, k)
    amp, theta = amplitude_phase(phasors)
    lead = (("order", k),)
    out = xr.Dataset(
        {
            "amplitude": rec.probes_like(amp, lead),
            "phase": rec.probes_like(theta, lead),
            "mean": rec.probes_like(mean),
            "frequency": ("order", k * rec.speed_hz),
        },
        attrs={
            "speed_hz": rec.speed_hz,
            "n_revolutions": int(b.shape[0] - 1),
            "phase_reference": rec.phase_reference,
            "phase_convention": "x = mean + A cos(k*phi - phase); phase > 0 is a lag",
        },
    )
    out["amplitude"].attrs.update(units="m", long_name="order amplitude, zero-to-peak")
    out["phase"].attrs.update(units="rad", long_name="order phase lag")
    out["mean"].attrs["units"] = "m"
    out["frequency"].attrs["units"] = "Hz"
    return out


def full_spectrum(ds, window=None, *, taper="hann", detrend=True, **kw) -> xr.DataArray:
    """Full (two-sided) spectrum of the orbit ``z = x + j y`` per plane.

    Returns
    -------
    xarray.DataArray (frequency, plane)
        ``|sum w z e^{-j 2 pi f t}| / sum(w)`` [m], ``frequency`` from -fs/2 to fs/2 [Hz] ascending;
        positive frequencies = forward whirl.  A forward circular orbit of radius ``r`` at a bin centre
        reads ``r`` at +f; a 1X ellipse reads ``|F|`` at +1X and ``|B|`` at -1X (see module docstring).
    """
    rec = prepare(ds, window, **kw)
    ix, iy = xy_index(rec, "the full spectrum")
    n, fs = rec.n, rec.sample_rate
    w = _taper(taper, n, rec.source)
    amp = np.empty((n, len(rec.planes)))
    for p in range(len(rec.planes)):
        z = rec.row(p, ix) + 1j * rec.row(p, iy)
        if detrend:
            z = z - z.mean()
        amp[:, p] = np.abs(scipy.fft.fftshift(scipy.fft.fft(z * w)))
    amp /= w.sum()
    freq = scipy.fft.fftshift(scipy.fft.fftfreq(n, d=1.0 / fs))
    out = xr.DataArray(amp, dims=("frequency", "plane"), coords={"frequency": freq, "plane": list(rec.planes)})
    out.attrs.update(units="m", long_name="full spectrum of x + jy (positive = forward)", **_taper_attrs(taper, w, fs))
    out["frequency"].attrs["units"] = "Hz"
    return out


def _band_rms(p: xr.DataArray, bands, exclude_freqs, halfwidth) -> np.ndarray:
    freq = p["frequency"].values
    df = float(freq[1] - freq[0])
    keep = np.ones(freq.shape, bool)
    for f0 in exclude_freqs:
        keep &= np.abs(freq - f0) > halfwidth
    vals = p.values.reshape(freq.shape[0], -1)  # (frequency, n_channel)
    out = []
    for lo, hi in bands:
        sel = keep & (freq >= lo) & (freq < hi)
        out.append(np.sqrt(vals[sel].sum(axis=0) * df))
    return np.asarray(out).reshape((len(bands),) + p.shape[1:])


def _split_kw(kw):
    """Separate input-preparation keywords from PSD keywords."""
    prep = {k: kw.pop(k) for k in ("rotor_angle", "speed_rpm") if k in kw}
    bad = set(kw) - {"taper", "nperseg", "overlap"}
    if bad:
        raise TypeError(f"unexpected keyword arguments {sorted(bad)}")
    return prep, kw


def band_energy(
    ds, bands, window=None, *, exclude_orders=True, line_halfwidth=None, subtract_orders=None, **kw
) -> xr.DataArray:
    """RMS displacement in frequency bands, from the Welch PSD: ``sqrt(sum_{lo <= f < hi} PSD df)``.

    Parameters
    ----------
    bands : sequence of (float, float)
        Frequency bands ``(f_lo, f_hi)`` [Hz], lower edge included, upper excluded.
    exclude_orders : bool
        Leave out the PSD bins within ``line_halfwidth`` of every order line ``k * f1`` (k = 1, 2, ...
        up to Nyquist), so the RMS measures what is *not* synchronous (needs the speed).
    line_halfwidth : float, optional
        Half-width of an excluded line [Hz]; default 4 PSD bins (Hann main lobe +- 2 bins plus the
        first side lobes).
    subtract_orders : int, optional
        Before the PSD, subtract the least-squares fit of orders 1..n (keyphasor-referenced when
        ``rotor_angle`` exists) from the signal, so that the lines' taper leakage does not reach the
        bands; default 4 when ``exclude_orders``, else 0.
    **kw
        Passed to :func:`psd` (``taper``, ``nperseg``, ``overlap``) and to the input preparation
        (``rotor_angle``, ``speed_rpm``).

    Returns
    -------
    xarray.DataArray (band, plane, axis)
        RMS [m]; coords ``band_low``, ``band_high`` [Hz] along ``band``.  Attrs ``line_halfwidth_hz``,
        ``excluded_orders`` (number of order lines removed), ``resolution_hz``.
    """
    prep, psd_kw = _split_kw(dict(kw))
    rec = prepare(ds, window, **prep)
    return _band_energy(rec, _check_bands(bands, rec.source), exclude_orders, line_halfwidth, psd_kw, subtract_orders)


def _without_orders(rec, n_orders: int):
    """The record with its least-squares 1X..nX components subtracted (keyphasor-referenced fit).

    Removing the lines in the time domain keeps their taper side lobes (Hann: -31 dB, falling
    18 dB/octave) out of neighbouring bands, where a 50 um 1X between PSD bins would put a few tenths
    of a micrometre RMS.  Without ``rotor_angle`` the fit assumes the ``speed_rpm`` speed is exact and
    constant; whatever it misses stays within the +- ``line_halfwidth`` exclusion of the band sums.
    """
    if n_orders <= 0:
        return rec
    # Orders at or above Nyquist cannot be fitted (their sine column vanishes or aliases).
    f1 = rec.require_speed("subtracting order components")
    n_orders = min(n_orders, int(math.floor(0.5 * rec.sample_rate / f1 - 1e-9)))
    if n_orders <= 0:
        return rec
    k = np.arange(1, n_orders + 1, dtype=float)
    _, phasors, _ = fit_orders(rec, k)
    lines = synthesize(rec, k, np.zeros(rec.cols.shape[0]), phasors)
    lines -= rec.cols
    np.negative(lines, out=lines)  # residual = cols - lines, in place
    out = dataclasses.replace(rec, cols=lines)
    out.__dict__["unit_phasor"] = rec.unit_phasor  # same angle: keep the cached exp(j phi)
    return out


def _band_energy(rec, bands, exclude_orders, line_halfwidth, psd_kw, subtract_orders=None) -> xr.DataArray:
    if subtract_orders is None:
        subtract_orders = _SUBTRACT_ORDERS if exclude_orders else 0
    p = _welch(_without_orders(rec, int(subtract_orders)), **psd_kw)
    df = p.attrs["resolution_hz"]
    half = _LINE_HALFWIDTH_BINS * df if line_halfwidth is None else float(line_halfwidth)
    lines = []
    if exclude_orders:
        f1 = rec.require_speed("excluding order lines")
        lines = f1 * np.arange(1, int(0.5 * rec.sample_rate / f1) + 1)
    rms = _band_rms(p, bands, lines, half)
    out = rec.dims_like(rms, leading=(("band", np.arange(len(bands))),))
    out = out.assign_coords(band_low=("band", [b[0] for b in bands]), band_high=("band", [b[1] for b in bands]))
    out.attrs.update(
        units="m", long_name="band RMS", line_halfwidth_hz=half, excluded_orders=len(lines),
        subtracted_orders=int(subtract_orders), resolution_hz=df,
    )
    return out


def _check_bands(bands, source):
    try:
        bands = [(float(lo), float(hi)) for lo, hi in bands]
    except (TypeError, ValueError):
        raise InputError(f"{source}: bands must be a list of (f_lo, f_hi) pairs [Hz], got {bands!r}") from None
    for lo, hi in bands:
        if not (0 <= lo < hi):
            raise InputError(f"{source}: band ({lo:g}, {hi:g}) Hz is empty or negative")
    return bands


def _psd_resolution(rec, psd_kw) -> float:
    nps = psd_kw.get("nperseg") or _default_nperseg(rec)
    return rec.sample_rate / int(nps)


def subsynchronous_rms(ds, window=None, *, margin=None, f_min=None, subtract_orders=None, **kw) -> xr.DataArray:
    """RMS below 1X: the band ``[f_min, f1 - margin)`` of the Welch PSD [m] (plane, axis).

    Parameters
    ----------
    margin : float, optional
        Distance kept from the 1X line [Hz]; default 4 PSD bins (see :func:`band_energy`).
    f_min : float, optional
        Lower edge [Hz]; default one PSD bin (the DC bin is left out).
    subtract_orders : int, optional
        Orders 1..n fitted and subtracted before the PSD (see :func:`band_energy`); default 4.
    **kw
        As :func:`band_energy` (``taper``, ``nperseg``, ``overlap``, ``rotor_angle``, ``speed_rpm``).
    """
    prep, psd_kw = _split_kw(dict(kw))
    rec = prepare(ds, window, **prep)
    return _subsynchronous(rec, margin, f_min, psd_kw, subtract_orders)


def _subsynchronous(rec, margin, f_min, psd_kw, subtract_orders=None) -> xr.DataArray:
    f1 = rec.require_speed("sub-synchronous RMS")
    df = _psd_resolution(rec, psd_kw)
    lo = df if f_min is None else float(f_min)
    hi = f1 - (_LINE_HALFWIDTH_BINS * df if margin is None else float(margin))
    if not hi > lo:
        raise InputError(
            f"{rec.source}: sub-synchronous band ({lo:g}, {hi:g}) Hz is empty: 1X = {f1:g} Hz is too "
            "close to the PSD resolution; pass a larger nperseg or a smaller margin"
        )
    n_sub = _SUBTRACT_ORDERS if subtract_orders is None else int(subtract_orders)
    out = _band_energy(rec, [(lo, hi)], False, None, psd_kw, n_sub).isel(band=0, drop=True)
    out.attrs.update(long_name="sub-synchronous RMS", band_low_hz=lo, band_high_hz=hi)
    return out


def broadband_rms(
    ds, window=None, *, f_min=None, f_max=None, line_halfwidth=None, subtract_orders=None, **kw
) -> xr.DataArray:
    """RMS over ``[f_min, f_max)`` with every order line ``k * f1`` removed [m] (plane, axis): the
    non-synchronous part of the motion (noise, sub- and super-synchronous whirl, broadband from impacts).

    Defaults: ``f_min`` one PSD bin (DC left out), ``f_max`` above the Nyquist frequency (all bins),
    ``subtract_orders`` 4 (see :func:`band_energy`).
    """
    prep, psd_kw = _split_kw(dict(kw))
    rec = prepare(ds, window, **prep)
    df = _psd_resolution(rec, psd_kw)
    lo = df if f_min is None else float(f_min)
    hi = (0.5 * rec.sample_rate + df) if f_max is None else float(f_max)
    out = _band_energy(rec, [(lo, hi)], True, line_halfwidth, psd_kw, subtract_orders).isel(band=0, drop=True)
    out.attrs.update(long_name="broadband RMS (order lines removed)", band_low_hz=lo, band_high_hz=hi)
    return out
