"""The measured sensitivity: H1/H2 estimates of S(jω) from an injection recording (ISO 14839-3).

A recording made with a test signal d injected at a controller's summing point (``amb-validate synth
--inject``, or a rig's analyser) holds the sensed displacement s and d; the controller input is
e = s + d and the sensitivity is the transfer d → e.  Per loop (left/right × x/y), with Welch averages
(scipy.signal.csd / welch) of n_d segments:

    H1 = G_de / G_dd        (unbiased by noise on e: the default, the injection being known exactly)
    H2 = G_ee / G_ed        (unbiased by noise on d)
    γ² = |G_de|² / (G_dd G_ee)      coherence;  H1 = γ² H2

Random error of |H1| (Bendat & Piersol, Random Data, eq. 9.90): ε = √(1 − γ²) / (|γ| √(2 n_d));
the bounds given are |H1| (1 ± z ε) with z = 1.96 (≈ 95 %), and the phase ± z ε [rad].  Only
frequencies where the loop's injection has power (G_dd ≥ ``power_floor`` × its maximum) are kept;
(within the signal's design band, away from the shaft orders); where the coherence there is below
``min_coherence`` the estimate is flagged (a warning names the bands)
and left out of the peak.  The zone is the ISO 14839-3 zone of the peak (:mod:`amb_validate.stability.zones`).

A periodic signal (a multisine, or a chirp repeated back to back) is analysed with segments of one
period, a rectangular window and no overlap: in the steady state the estimate on its lines is exact
up to noise.  A stepped sine is fitted tone by tone (:func:`stepped_sine_frf`).  Anything else uses
Hann-windowed Welch segments with 50 % overlap.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import xarray as xr
from scipy import signal

from amb_validate._json import strict_json
from amb_validate.errors import ChannelError, DataQualityWarning, InputError
from amb_validate.stability.loop import LOOP_KEYS
from amb_validate.stability.zones import sensitivity_limits, to_db
from amb_validate.synthetic import synthetic_line, synthetic_text

#: two-sided normal quantile of the bounds (≈ 95 %)
Z_BOUND = 1.96
DEFAULT_MIN_COHERENCE = 0.9
DEFAULT_POWER_FLOOR = 1e-2
#: injection channels in a recording: "<group>/<plane>_<axis>" with this group
INJECTION_GROUP = "Injection"
#: fewest samples in an estimation segment (a period of a periodic signal): fewer give no spectrum
MIN_SEGMENT = 8
#: the keys a description must give, per kind, each a positive finite number (tones: a whole number)
_DESCRIPTION_NUMBERS = {"multisine": ("period_s", "f_min_hz", "f_max_hz"), "chirp": ("period_s", "f0_hz", "f1_hz"),
                        "swept-sine": ("f_min_hz", "f_max_hz", "tones", "dwell_s")}


def injection_description(text, source: str) -> dict:
    """The injection description a recording carries (JSON of :meth:`Injection.to_json`), checked: a JSON
    object whose numbers are positive and finite (a corrupt one gave ``JSONDecodeError``, a zero period
    ``ZeroDivisionError``).  ``{}``: no description (Welch segments of 0.2 s)."""
    from amb_validate.limits import check_size

    if isinstance(text, dict):
        desc = text
    else:
        try:
            desc = json.loads(str(text or "{}"))
        except ValueError as exc:
            raise InputError(f"{source}: the injection description is not valid JSON ({exc.msg} at character "
                             f"{exc.pos}); the file is corrupt") from None
    if not isinstance(desc, dict):
        raise InputError(f"{source}: the injection description is not a JSON object (got {type(desc).__name__})")
    if not isinstance(desc.get("kind", ""), str):
        raise InputError(f"{source}: injection description: kind = {desc['kind']!r} is not a name")
    for key in _DESCRIPTION_NUMBERS.get(desc.get("kind"), ()):
        value = desc.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
            raise InputError(f"{source}: injection description ({desc.get('kind')}): {key} = {value!r} is not a "
                             "positive number")
    if desc.get("kind") == "swept-sine":
        check_size("injection_components", desc["tones"], f"{source}: injection description: tones = {desc['tones']!r}")
    axes = desc.get("axes", [])
    if not (isinstance(axes, list) and all(a in LOOP_KEYS for a in axes)):
        raise InputError(f"{source}: injection description: axes = {axes!r} are not among {', '.join(LOOP_KEYS)}")
    return desc


def frf(d: np.ndarray, e: np.ndarray, fs: float, *, nperseg: int, window="hann", noverlap=None) -> dict:
    """H1, H2, coherence and the number of averages of the transfer d → e (1-D arrays, ``fs`` [Hz])."""
    kw = {"fs": fs, "nperseg": nperseg, "window": window, "noverlap": noverlap, "detrend": "constant"}
    f, g_dd = signal.welch(d, **kw)
    _, g_ee = signal.welch(e, **kw)
    _, g_de = signal.csd(d, e, **kw)  # scipy: conj(D)·E
    step = nperseg - (nperseg // 2 if noverlap is None else noverlap)
    n_avg = 1 + (len(d) - nperseg) // step
    with np.errstate(divide="ignore", invalid="ignore"):
        h1 = g_de / g_dd
        h2 = g_ee / np.conj(g_de)
        coh = np.abs(g_de) ** 2 / (g_dd * g_ee)
    return {"frequency": f, "h1": h1, "h2": h2, "coherence": np.clip(coh.real, 0, 1), "g_dd": g_dd, "n_avg": n_avg}


def stepped_sine_frf(t: np.ndarray, d: np.ndarray, e: np.ndarray, desc: dict, slot: int, *,
                     settle_fraction: float = 0.5, orders_hz=()) -> dict:
    """Tone-by-tone transfer d → e of a stepped sine (``desc``: :meth:`Injection.swept_sine`'s description).

    Each tone's dwell, after its first ``settle_fraction`` (the transient), is fitted by least squares with
    a cos, a sin and a constant at the tone frequency for d and e: H = Ê/D̂ (e's fit also takes cos/sin
    at the shaft orders ``orders_hz``, whose synchronous response is not noise).  The coherence-like
    ratio is the tone's power over the tone's plus the residual's; the normalised random error of |H| is
    σ_res √(2/N)/|Ê|.
    """
    freqs = np.geomspace(desc["f_min_hz"], desc["f_max_hz"], int(desc["tones"]))
    dwell = float(desc["dwell_s"])
    start = float(desc.get("start_s", 0.0)) + slot * freqs.size * dwell
    h, coh, err, power = (np.full(freqs.size, np.nan + 0j) for _ in range(4))
    for i, f in enumerate(freqs):
        t0 = start + i * dwell
        sel = (t >= t0 + settle_fraction * dwell) & (t < t0 + dwell)
        if sel.sum() < 8:
            continue
        tt = t[sel]
        basis = np.column_stack([np.cos(2 * np.pi * f * tt), np.sin(2 * np.pi * f * tt), np.ones(tt.size)])
        cd = np.linalg.lstsq(basis, d[sel], rcond=None)[0]
        span = tt[-1] - tt[0]
        extra = [g for g in orders_hz if abs(g - f) * span > 1.0]  # orders resolvable from the tone
        full = np.column_stack([basis] + [np.column_stack([np.cos(2 * np.pi * g * tt), np.sin(2 * np.pi * g * tt)])
                                          for g in extra])
        ce = np.linalg.lstsq(full, e[sel], rcond=None)[0]
        d_hat, e_hat = cd[0] - 1j * cd[1], ce[0] - 1j * ce[1]
        resid = e[sel] - full @ ce
        h[i] = e_hat / d_hat
        tone = 0.5 * abs(e_hat) ** 2
        coh[i] = tone / (tone + np.var(resid))
        err[i] = np.std(resid) * math.sqrt(2.0 / tt.size) / abs(e_hat)
        power[i] = abs(d_hat) ** 2
    return {"frequency": freqs, "h1": h, "h2": h, "coherence": coh.real, "g_dd": power.real, "error": err.real,
            "n_avg": 1}


def random_error(coherence, n_avg: int) -> np.ndarray:
    """Normalised random error of |H1|: √(1 − γ²)/(|γ|√(2 n_d)) [-] (Bendat & Piersol)."""
    coh = np.asarray(coherence, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.sqrt(np.clip(1 - coh, 0, None)) / (np.sqrt(coh) * math.sqrt(2 * n_avg))


def _bands(freq: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """Contiguous runs of ``mask`` as (f_lo, f_hi) [Hz]."""
    out, start = [], None
    for i, m in enumerate(mask):
        if m and start is None:
            start = i
        if start is not None and (not m or i == len(mask) - 1):
            stop = i if m else i - 1
            out.append((float(freq[start]), float(freq[stop])))
            start = None
    return out


@dataclass
class SensitivityEstimate:
    """Measured S(jω) per loop.  ``to_dataset()``, ``to_dict()``, ``table()``, ``plot()``, ``save()``.

    Attributes
    ----------
    data : xarray.Dataset on (frequency, loop): ``h1``, ``h2`` (complex), ``coherence``, ``magnitude_lower``,
        ``magnitude_upper`` (bounds of |H1|), ``valid`` (excited and coherent)
    peaks : {loop: {peak, peak_db, frequency_hz, zone, lower, upper}}
    settings : estimator settings;  source : the record;  notes : warnings and remarks
    synthetic : how a synthetic recording was made (its ``synthetic`` property), "" for a measurement
    """

    data: xr.Dataset
    peaks: dict
    settings: dict
    source: str
    notes: list = field(default_factory=list)
    synthetic: str = ""
    #: the ASME V&V 20 validation budget against the model (``sensitivity --model``; :mod:`amb_validate.vv`)
    validation: object = None
    #: the recording's attrs the budget needs (its rig's calibration and [uncertainty])
    record_attrs: dict = field(default_factory=dict, repr=False)

    def to_dataset(self) -> xr.Dataset:
        ds = xr.Dataset(coords=self.data.coords)
        for name in ("h1", "h2"):
            ds[f"{name}_real"] = self.data[name].real
            ds[f"{name}_imag"] = self.data[name].imag
        for name in ("coherence", "magnitude_lower", "magnitude_upper", "valid"):
            ds[name] = self.data[name]
        ds.attrs.update(source=self.source, settings=strict_json(self.settings), peaks=strict_json(self.peaks))
        if self.synthetic:
            ds.attrs["synthetic"] = "yes: " + self.synthetic
        return ds

    def to_dict(self) -> dict:
        """``source``, ``synthetic`` (how a synthetic recording was made, else None), ``iso14839_3``,
        ``settings``, ``notes``, ``validation``."""
        return {"source": self.source, "synthetic": self.synthetic or None,
                "iso14839_3": {"limits": sensitivity_limits().to_dict(), "loops": self.peaks},
                "settings": self.settings, "notes": self.notes,
                "validation": None if self.validation is None else self.validation.to_list()}

    def to_json(self) -> str:
        """Strict JSON (non-finite numbers as null), as every command writes."""
        return strict_json(self.to_dict(), indent=2)

    def table(self) -> str:
        lines = [f"Measured sensitivity of {self.source} ({self.settings['estimator']}, {self.settings['n_avg']} averages, "
                 f"{self.settings['window']} window)"]
        if self.synthetic:
            lines.append(f"  {synthetic_line('yes: ' + self.synthetic)}")
        lines += [f"  {'loop':<8} {'|S|max':>8} {'dB':>7} {'at Hz':>9} {'95% bounds':>17} {'zone':>5}"]
        for key in self.peaks:
            pk = self.peaks[key]
            lines.append(f"  {key:<8} {pk['peak']:8.4g} {pk['peak_db']:7.3g} {pk['frequency_hz']:9.4g} "
                         f"{pk['lower']:8.4g}-{pk['upper']:<8.4g} {pk['zone']:>5}")
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)

    def __repr__(self) -> str:
        worst = max((p["peak"] for p in self.peaks.values()), default=math.nan)
        return f"<SensitivityEstimate {self.source}: max |S| {worst:.4g} (zone {sensitivity_limits().zone(worst)})>"

    def _repr_html_(self) -> str:
        import html

        return f"<pre>{html.escape(self.table())}</pre>"

    def plot(self, model=None, **kwargs):
        """Measured |S| with its bounds and coherence (and a model's :class:`StabilityResult` overlaid)."""
        from amb_validate.plot.stability import plot_measured_sensitivity

        return plot_measured_sensitivity(self, model=model, **kwargs)

    def save(self, out_dir):
        """sensitivity.json, .txt, .nc, sensitivity.png and report.html into ``out_dir`` (atomic folder;
        :func:`amb_validate.report.pages.save_sensitivity`)."""
        from amb_validate.report.pages import save_sensitivity

        return save_sensitivity(self, out_dir)


def estimate_sensitivity(ds: xr.Dataset, *, estimator: str = "H1", nperseg: int | None = None, window=None,
                         noverlap=None, min_coherence: float = DEFAULT_MIN_COHERENCE,
                         power_floor: float = DEFAULT_POWER_FLOOR, start: float | None = None,
                         exclude_orders: int = 10) -> SensitivityEstimate:
    """S(jω) per loop from a Dataset with ``displacement(time, plane, axis)`` and ``injection(time, plane, axis)`` [m].

    The controller input is e = displacement + injection (the controller senses at the sensor planes,
    the model's default ``amb_sensing``).  Parameters: ``estimator`` "H1" (default) or "H2" for the peak;
    ``nperseg`` samples per segment (default: the multisine period from ``attrs["injection"]``, else
    fs/5 Hz resolution); ``window`` (default boxcar for a multisine, else hann); ``start`` [s]: analyse
    from this time (default: the injection's start plus one segment, skipping the onset transient);
    ``exclude_orders``: the shaft orders 1X..nX (speed from ``attrs["speed_rpm"]``) are left out of the
    estimate (the synchronous response is not caused by the injection; a periodic injection's line on an
    order would correlate with it).

    Raises
    ------
    InputError  no injection channel, a loop without injection, too short a record
    """
    src = str(ds.attrs.get("source_file", "record"))
    if "injection" not in ds:
        raise InputError(f"{src}: no injection channel (an ISO 14839-3 sensitivity needs the injected signal "
                         f"recorded, e.g. TDMS group {INJECTION_GROUP!r}; amb-validate synth --inject makes one)")
    if "displacement" not in ds:
        raise InputError(f"{src}: no displacement")
    if estimator not in ("H1", "H2"):
        raise InputError(f"estimator must be H1 or H2, got {estimator!r}")
    if not 0 < float(min_coherence) <= 1:
        raise InputError(f"min_coherence must be in (0, 1], got {min_coherence!r}")
    t = np.asarray(ds["time"].values, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        fs = float((t.size - 1) / (t[-1] - t[0])) if t.size >= 2 else math.nan
    if not (math.isfinite(fs) and fs > 0):
        raise InputError(f"{src}: no usable time base ({t.size} samples from {t[0] if t.size else 'nothing'} s): "
                         "the sample rate cannot be known")
    desc = injection_description(ds["injection"].attrs.get("description", ds.attrs.get("injection", "{}")), src)
    periodic = desc.get("kind") in ("multisine", "chirp")
    stepped = desc.get("kind") == "swept-sine"
    speed_hz = float(ds.attrs.get("speed_rpm", math.nan)) / 60.0
    orders_hz = [k * speed_hz for k in range(1, 1 + int(exclude_orders))] if math.isfinite(speed_hz) else []
    if nperseg is None:
        nperseg = int(round(desc["period_s"] * fs)) if periodic else int(round(fs / 5.0))
    if isinstance(nperseg, bool) or not isinstance(nperseg, (int, np.integer)) or not MIN_SEGMENT <= nperseg <= t.size:
        what = (f"the injection's period of {desc['period_s']:g} s" if periodic and "period_s" in desc
                else "a segment")
        raise InputError(f"{src}: {what} holds {nperseg} samples at {fs:g} Hz; the estimate needs {MIN_SEGMENT} to "
                         f"{t.size} (the record's length): a corrupt injection description or time base?")
    window = window or ("boxcar" if periodic else "hann")
    noverlap = (0 if periodic else nperseg // 2) if noverlap is None else noverlap
    d_all = ds["injection"].transpose("time", "plane", "axis").values.reshape(t.size, -1)
    s_all = ds["displacement"].transpose("time", "plane", "axis").values.reshape(t.size, -1)
    if d_all.shape[1] != 4:
        raise InputError(f"{src}: expected injection and displacement on 2 planes x 2 axes")
    results, peaks, notes = {}, {}, []
    for j, key in enumerate(LOOP_KEYS):
        active = np.flatnonzero(d_all[:, j] != 0)
        if active.size == 0:
            continue
        first = t[active[0]]
        if periodic and "start_s" in desc and key in desc.get("axes", ()):  # its first sample may be a zero
            slot = desc["axes"].index(key) * desc.get("repeats", 0) * desc["period_s"]  # chirps: one axis after another
            described = float(desc["start_s"]) + slot
            if abs(described - first) <= desc["period_s"]:  # else the description is not in record time: the samples
                first = max(described, t[0])
        t0 = first + (0 if stepped else nperseg / fs) if start is None else float(start)
        t1 = t[active[-1]]
        sel = (t >= t0 - 0.5 / fs) & (t <= t1 + 0.5 / fs)
        n = int(sel.sum())
        if n < nperseg:
            raise InputError(f"{src}: loop {key}: {n} samples with injection after the onset segment, fewer than "
                             f"one segment of {nperseg}; record longer or choose a smaller nperseg")
        n -= n % nperseg if periodic else 0
        idx = np.flatnonzero(sel)[:n]
        if stepped:
            slot = desc["axes"].index(key)
            results[key] = stepped_sine_frf(t, d_all[:, j], s_all[:, j] + d_all[:, j], desc, slot,
                                            orders_hz=orders_hz)
            continue
        results[key] = frf(d_all[idx, j], s_all[idx, j] + d_all[idx, j], fs, nperseg=nperseg, window=window,
                           noverlap=noverlap)
    if not results:
        raise InputError(f"{src}: the injection channels are all zero: no loop was excited")
    freq = next(iter(results.values()))["frequency"]
    shape = (freq.size, len(LOOP_KEYS))
    h1, h2 = np.full(shape, np.nan + 0j), np.full(shape, np.nan + 0j)
    coh, lower, upper = (np.full(shape, np.nan) for _ in range(3))
    valid = np.zeros(shape, bool)
    limits = sensitivity_limits()
    n_avg = min(r["n_avg"] for r in results.values())
    for j, key in enumerate(LOOP_KEYS):
        if key not in results:
            continue
        r = results[key]
        excited = np.nan_to_num(r["g_dd"]) >= power_floor * np.nanmax(r["g_dd"])
        lo = desc.get("f_min_hz", desc.get("f0_hz"))
        hi = desc.get("f_max_hz", desc.get("f1_hz"))
        if lo is not None and hi is not None:  # the band the signal was designed for (a chirp's skirts are not)
            excited &= (freq >= min(lo, hi) * (1 - 1e-9)) & (freq <= max(lo, hi) * (1 + 1e-9))
        if orders_hz and not stepped:  # bins within half a bin of a shaft order
            res = freq[1] - freq[0]
            excited &= np.min(np.abs(freq[:, None] - np.asarray(orders_hz)[None, :]), axis=1) >= 0.5 * res
        h1[excited, j], h2[excited, j], coh[excited, j] = r["h1"][excited], r["h2"][excited], r["coherence"][excited]
        err = r["error"] if "error" in r else random_error(r["coherence"], r["n_avg"])
        mag = np.abs(r["h1"])
        lower[excited, j] = (mag * np.clip(1 - Z_BOUND * err, 0, None))[excited]
        upper[excited, j] = (mag * (1 + Z_BOUND * err))[excited]
        ok = excited & (r["coherence"] >= min_coherence)
        valid[:, j] = ok
        low = excited & ~ok
        if np.any(low):
            bands = ", ".join(f"{a:.4g}-{b:.4g} Hz" for a, b in _bands(freq, low))
            msg = f"loop {key}: coherence below {min_coherence:g} at {bands}: S not estimated there"
            notes.append(msg)
            warnings.warn(f"{src}: {msg}", DataQualityWarning, stacklevel=2)
        if not np.any(ok):
            raise InputError(f"{src}: loop {key}: coherence below {min_coherence:g} at every excited frequency; "
                             "S cannot be estimated (more injection amplitude, longer record, or less noise)")
        est = np.abs(h1[:, j] if estimator == "H1" else h2[:, j])
        i = int(np.nanargmax(np.where(ok, est, np.nan)))
        peak = float(est[i])
        peaks[key] = {"peak": peak, "peak_db": float(to_db(peak)), "frequency_hz": float(freq[i]),
                      "lower": float(lower[i, j]), "upper": float(upper[i, j]), "zone": limits.zone(peak),
                      "coherence": float(coh[i, j])}
    data = xr.Dataset({
        "h1": (("frequency", "loop"), h1), "h2": (("frequency", "loop"), h2),
        "coherence": (("frequency", "loop"), coh), "magnitude_lower": (("frequency", "loop"), lower),
        "magnitude_upper": (("frequency", "loop"), upper), "valid": (("frequency", "loop"), valid),
    }, coords={"frequency": ("frequency", freq, {"units": "Hz"}), "loop": list(LOOP_KEYS)})
    if stepped:
        window, nperseg, noverlap = "tone fit", 0, 0
    settings = {"estimator": estimator, "nperseg": int(nperseg), "window": str(window), "noverlap": int(noverlap),
                "n_avg": int(n_avg), "sample_rate_hz": fs, "resolution_hz": fs / nperseg if nperseg else math.nan,
                "min_coherence": min_coherence, "power_floor": power_floor, "bound_z": Z_BOUND, "injection": desc,
                "speed_rpm": speed_hz * 60.0 if math.isfinite(speed_hz) else None}
    return SensitivityEstimate(data=data, peaks=peaks, settings=settings, source=src, notes=notes,
                               synthetic=synthetic_text(ds) or "")


def injection_from_raw(raw: xr.Dataset, time: np.ndarray, source: str) -> xr.DataArray:
    """The injection channels of a raw recording as ``injection(time, plane, axis)`` [m].

    Channels ``Injection/<plane>_<axis>`` [V] with the property ``injection_scale_V_per_m`` (what
    ``synth --inject`` writes); a missing channel is an all-zero loop (not excited).
    """
    from amb_validate.io import find_channel

    planes, axes = ("left", "right"), ("x", "y")
    out = np.zeros((time.size, 2, 2))
    found, desc = 0, "{}"
    for ip, plane in enumerate(planes):
        for ia, axis in enumerate(axes):
            name = f"{INJECTION_GROUP}/{plane}_{axis}"
            try:
                v = raw[find_channel(raw, name)]
            except ChannelError:  # a channel that is not there: that loop was not excited
                continue
            try:
                scale = float(v.attrs.get("injection_scale_V_per_m"))
            except (TypeError, ValueError):
                scale = math.nan
            if not (math.isfinite(scale) and scale > 0):
                raise InputError(f"{source}: channel {name}: no positive 'injection_scale_V_per_m' property "
                                 "(volts per metre of equivalent displacement)")
            values = np.asarray(v.values, dtype=float)
            if values.size != time.size:
                raise InputError(f"{source}: channel {name} has {values.size} samples, the displacement {time.size}")
            _check_same_time_base(raw, v, time, name, source)
            out[:, ip, ia] = values / float(scale)
            desc = v.attrs.get("injection_description", desc)
            found += 1
    if not found:
        raise InputError(f"{source}: no injection channel ({INJECTION_GROUP}/left_x ...): an ISO 14839-3 sensitivity "
                         "needs the injected signal recorded (amb-validate synth --inject makes such a file)")
    return xr.DataArray(out, dims=("time", "plane", "axis"), coords={"time": time, "plane": list(planes), "axis": list(axes)},
                        attrs={"units": "m", "description": desc})


def _check_same_time_base(raw: xr.Dataset, channel: xr.DataArray, time: np.ndarray, name: str, source: str) -> None:
    """An injection channel on another time base than the probes (10 kHz against 20 kHz, same sample
    count) would pair d and e of different instants: refused, naming both rates."""
    dim = channel.dims[0] if channel.dims else None
    if dim is None or dim not in raw.coords or time.size < 2:
        return
    own = np.asarray(raw[dim].values, dtype=float)
    step = (time[-1] - time[0]) / (time.size - 1)
    if own.shape != time.shape or not np.allclose(own, time, rtol=0.0, atol=1e-6 * abs(step)):
        own_rate = (own.size - 1) / (own[-1] - own[0]) if own.size >= 2 and own[-1] != own[0] else math.nan
        raise InputError(f"{source}: channel {name} is on another time base ({own_rate:g} Hz, from {own[0]:g} s) than "
                         f"the probes ({1.0 / step:g} Hz, from {time[0]:g} s): the transfer d -> e needs both sampled "
                         "together")


def sensitivity_files(path, *, rig=None, **kwargs) -> SensitivityEstimate:
    """:func:`estimate_sensitivity` of a recording file (what ``amb-validate sensitivity`` does)."""
    return _estimate_of_file(path, rig, kwargs)[0]


def sensitivity_with_model(path, *, rig=None, params=None, model_options=None, blocks=None,
                           allow_outside_ranges: bool = False, **kwargs):
    """The measured sensitivity of a recording file and the linear model's beside it (``amb-validate
    sensitivity --model``): ``(SensitivityEstimate, StabilityResult)``.

    The model comes from :func:`amb_validate.records.model_setup` (flags > the rig file's ``[model]`` >
    what the recording says it was made with > the package: pid_nonlinear, the one law of the package with
    a controller whose sensitivity is measured, without blocks), at the recording's speed; pinned blocks
    are added mass.  Its notes are in the estimate's ``notes``."""
    from amb_validate.records import model_setup
    from amb_validate.stability.analysis import stability

    est, ds = _estimate_of_file(path, rig, kwargs)
    setup = model_setup(ds, params=params, model_options=model_options, blocks=blocks,
                        allow_outside_ranges=allow_outside_ranges, default_blocks=False,
                        default_options={"amb_force_law": "pid_nonlinear"}, purpose="model")
    rpm = est.settings.get("speed_rpm") or setup.rpm
    model = stability(setup.params, rpm=rpm, blocks="pinned" if setup.blocks else "none")
    model.notes = list(setup.notes) + model.notes
    model.settings = setup.sources
    model.params = setup.params
    est.notes = list(est.notes) + list(setup.notes)
    return est, model


def _estimate_of_file(path, rig, kwargs):
    from amb_validate.io import read
    from amb_validate.records import load_record

    ds = load_record(path, rig=rig)
    if "injection" not in ds:  # a raw recording: the injection channels are beside the probes
        time = np.asarray(ds["time"].values, dtype=float)
        ds = ds.assign(injection=injection_from_raw(read(path), time, str(ds.attrs.get("source_file", path))))
    est = estimate_sensitivity(ds, **kwargs)
    est.record_attrs = {k: ds.attrs[k] for k in ("calibration", "recorded_params_sha256", "source_file") if k in ds.attrs}
    try:  # what the recording says it was made with (synth): the model to compare with
        est.settings["recorded_settings"] = json.loads(ds.attrs.get("recorded_settings") or "{}")
    except ValueError:
        est.settings["recorded_settings"] = {}
    return est, ds


__all__ = ["frf", "random_error", "estimate_sensitivity", "SensitivityEstimate", "sensitivity_files",
           "sensitivity_with_model", "injection_from_raw", "injection_description", "INJECTION_GROUP"]
