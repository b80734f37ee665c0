"""The validation quantities: what compare, runup and sensitivity compute, chosen so that the unknown
unbalance does not decide them.

Each quantity is one small function of a *side* (the measured or the simulated one, read alike) and of
the *plan* (where to read it, fixed from the measured side so that both sides are read at the same
speeds), returning ``{channel: value}`` in SI units (NaN where the side lacks it).  It is registered with
:func:`quantity`, which states its unit and what it needs: a quantity that depends on the unbalance's
size or angle (``needs``) is validated only when the unbalance is known.  Adding one (e.g. issue 25's
influence coefficients) is one decorated function of a new or an existing kind.

Why these are unbalance-free.  A rigid rotor's 1X response to one unbalance distribution is
X(Ω) = e·H(Ω)·e^{jβ}: its size e and angle β scale and rotate the whole curve.  Ratios of 1X amplitudes
at two speeds, differences of lags, critical speeds, amplification factors, the orbit's ellipse ratio
and whirl, the mean position (the weight and the bearings, not the unbalance) and the bearing loop's
sensitivity do not depend on e or β; the 1X amplitude and phase at one speed and the p-p do.  (With a
static and a couple unbalance together, two modes respond in a ratio that the unbalance sets: then the
ratios hold mode by mode only.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import xarray as xr

#: name of each unbalance property a quantity can need -> the [uncertainty] input that states it known
UNBALANCE_INPUTS = {"unbalance_eccentricity": "table2.unbalance_eccentricity",
                    "unbalance_phase": "assumed.unbalance_phase"}


@dataclass(frozen=True)
class Quantity:
    """A registered validation quantity (module docstring)."""

    kind: str
    name: str
    unit: str
    description: str
    function: object = field(repr=False, compare=False)
    needs: tuple = ()
    #: an absolute phase: E is wrapped to (−π, π]
    angle: bool = False
    #: the window's statistical spread (blocks of revolutions) applies: a mean over the window, not an extreme
    window_spread: bool = True

    def __call__(self, side, plan) -> dict:
        return self.function(side, plan)


QUANTITIES: dict[str, dict[str, Quantity]] = {}


def quantity(kind: str, name: str, unit: str, description: str, *, needs=(), angle: bool = False,
             window_spread: bool = True):
    """Register ``function(side, plan) -> {channel: value}`` as quantity ``name`` of ``kind``."""
    def register(function):
        QUANTITIES.setdefault(kind, {})[name] = Quantity(kind, name, unit, description, function, tuple(needs),
                                                         angle, window_spread)
        return function
    return register


def quantities_of(kind: str, known: set) -> list:
    """The quantities of ``kind`` whose needs are all in ``known`` (the unbalance properties stated)."""
    return [q for q in QUANTITIES.get(kind, {}).values() if set(q.needs) <= set(known)]


def evaluate(kind: str, side, plan, names=None) -> dict:
    """``{(quantity, channel): value}`` of every quantity of ``kind`` (or those in ``names``) on ``side``."""
    out = {}
    for q in QUANTITIES.get(kind, {}).values():
        if names is not None and q.name not in names:
            continue
        for channel, value in q(side, plan).items():
            out[(q.name, channel)] = float(value) if value is not None else math.nan
    return out


def _probes(values, rec) -> dict:
    """``{"left.x": value}`` of an array (n_plane, n_axis) of a Record's probes."""
    return {f"{p}.{a}": float(values[i, j]) for i, p in enumerate(rec.planes) for j, a in enumerate(rec.axes)}


# ---- compare: one steady record ---------------------------------------------------------------------


class CompareSide:
    """One aligned record of a comparison: ``exact`` (whole revolutions) and ``padded`` (one more sample at
    each end), as :func:`amb_validate.compare.compare` aligns them.  Its quantities are compare's own
    metrics (``mean_position`` and ``peak_to_peak`` of ``exact``, ``ellipse_1x`` of ``padded``), computed
    with the same functions below the Datasets (:mod:`amb_validate.metrics`), once per side."""

    def __init__(self, exact, padded=None):
        self.exact = exact
        self.padded = exact if padded is None else padded

    @cached_property
    def record(self):
        from amb_validate.metrics._common import prepare

        return prepare(self.exact)

    @cached_property
    def fit(self) -> dict:
        """The 1X fit of ``ellipse_1x``: ``phasor`` (n_plane, n_axis) and the ellipse of each plane."""
        from amb_validate.metrics._common import prepare
        from amb_validate.metrics._orders import ellipse, fit_orders, xy_index

        rec = prepare(self.padded)
        _mean, phasors, _b = fit_orders(rec, [1.0])
        phasor = rec.as_probes(phasors[0])
        ix, iy = xy_index(rec, "the 1X orbit")
        return {"rec": rec, "phasor": phasor, "ellipse": ellipse(phasor[..., ix], phasor[..., iy])}


@quantity("compare", "mean_position", "m", "mean (static) position over the window: the sag")
def _mean_position(side, plan):
    rec = side.record
    return _probes(rec.as_probes(rec.cols.mean(axis=1)), rec)


@quantity("compare", "ellipse_ratio", "1", "1X orbit ellipse ratio b/a, signed by the whirl: +1 forward circular, "
          "-1 backward circular, 0 a line")
def _ellipse_ratio(side, plan):
    e, rec = side.fit["ellipse"], side.fit["rec"]
    f, b = e["forward_radius"], e["backward_radius"]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(f + b > 0, (f - b) / (f + b), np.nan)
    return {str(p): float(ratio[i]) for i, p in enumerate(rec.planes)}


@quantity("compare", "amplitude_1x", "m", "1X amplitude (0-pk) at the record's speed",
          needs=("unbalance_eccentricity",))
def _amplitude_1x(side, plan):
    return _probes(np.abs(side.fit["phasor"]), side.fit["rec"])


@quantity("compare", "phase_1x", "rad", "1X phase lag behind the keyphasor mark at the record's speed",
          needs=("unbalance_eccentricity", "unbalance_phase"), angle=True)
def _phase_1x(side, plan):
    from amb_validate.metrics.phase import lag_from_phasor

    rec = side.fit["rec"]
    if rec.angle is None:
        return _probes(np.full(rec.probe_shape, np.nan), rec)
    return _probes(np.asarray(lag_from_phasor(side.fit["phasor"]), dtype=float), rec)


@quantity("compare", "ptp", "m", "S(p-p) over the window", needs=("unbalance_eccentricity",), window_spread=False)
def _ptp(side, plan):
    rec = side.record
    return _probes(rec.as_probes(np.ptp(rec.cols, axis=1)), rec)


# ---- runup: the 1X curves against speed -------------------------------------------------------------
#
# A run-up is read at the recording's speeds, but its points are selected by *time*: the simulation runs
# through the recording's speed profile on its sample times, so one time window is one speed band on both
# sides.  (The per-revolution speed of a keyphasor is quantised by the sample interval, to some 300 r/min
# at 20 000 r/min and 25 kHz: a band chosen by the points' own speeds would hold the few values that
# quantisation leaves.)  Speeds of points are the per-revolution speeds smoothed over SMOOTH_POINTS.


class RunupSide:
    """The tracked 1X curves of a run-up: the points' mid-times [s] and speeds [r/min], the complex 1X
    vector X = A e^{−jθ} [m] per probe, and the mean position over the run [m] per probe (:func:`run_mean`)."""

    def __init__(self, speed_rpm, vectors: dict, mean_position: dict, time=None):
        self.speed = np.asarray(speed_rpm, dtype=float)
        self.time = np.arange(self.speed.size, dtype=float) if time is None else np.asarray(time, dtype=float)
        self.vectors = {k: np.asarray(v, dtype=complex) for k, v in vectors.items()}
        self.mean_position = {k: float(v) for k, v in mean_position.items()}

    @classmethod
    def from_result(cls, result, record, window=None) -> "RunupSide":
        """The side of a run-up analysis ``result`` of ``record`` (the record gives the mean over the run)."""
        vec = result.vectors(1.0)
        track = result.track
        probes = [(str(p), str(a)) for p in track["plane"].values for a in track["axis"].values]
        return cls(track["speed_rpm"].values, {f"{p}.{a}": vec.sel(plane=p, axis=a).values for p, a in probes},
                   run_mean(record, window), time=track["time"].values)

    def replaced(self, *, speed=None, vectors=None, mean_position=None) -> "RunupSide":
        return RunupSide(self.speed if speed is None else speed, self.vectors if vectors is None else vectors,
                         self.mean_position if mean_position is None else mean_position, time=self.time)

    @cached_property
    def smooth_speed(self) -> np.ndarray:
        """The points' speeds [r/min] smoothed by a line through SMOOTH_POINTS neighbours in time (the
        keyphasor's quantisation averaged out, a ramp kept, at the ends too)."""
        order = np.argsort(self.time, kind="stable")
        out = np.empty_like(self.speed)
        out[order] = _local_line(self.time[order], self.speed[order], SMOOTH_POINTS)
        return out

    def window_of(self, band) -> tuple:
        """The time window [s] in which the smoothed speed lies in ``band`` = (lo, hi) [r/min]: from the first
        point inside to the last of that first pass through the band (gaps of up to SMOOTH_POINTS points, where
        the smoothed speed still jitters across an edge, do not end it); (NaN, NaN) when no point is inside."""
        order = np.argsort(self.time, kind="stable")
        s, t = self.smooth_speed[order], self.time[order]
        idx = np.flatnonzero((s >= band[0]) & (s <= band[1]))
        if idx.size == 0:
            return (math.nan, math.nan)
        breaks = np.flatnonzero(np.diff(idx) > SMOOTH_POINTS)
        last = idx[breaks[0]] if breaks.size else idx[-1]
        return (float(t[idx[0]]), float(t[last]))

    def speed_at(self, t: float) -> float:
        """The smoothed speed at time ``t`` [r/min] (linear between points)."""
        order = np.argsort(self.time, kind="stable")
        return float(np.interp(t, self.time[order], self.smooth_speed[order]))

    def band_vector(self, probe: str, window) -> complex:
        """The 1X vector at the centre of the time ``window`` = (t0, t1) [s]: a least-squares quadratic in
        time through the points inside it (its BAND_POINTS nearest points when it holds fewer), at the
        centre: where the revolutions fall does not move it, as it would a plain mean on a steep curve."""
        if window is None or not all(map(math.isfinite, window)) or self.time.size < BAND_POINTS:
            return complex(math.nan, math.nan)
        centre, half = 0.5 * (window[0] + window[1]), 0.5 * (window[1] - window[0])
        sel = (self.time >= window[0]) & (self.time <= window[1])
        if np.count_nonzero(sel) < BAND_POINTS:  # a window a few revolutions long: its nearest points
            sel = np.zeros(self.time.size, bool)
            sel[np.argsort(np.abs(self.time - centre), kind="stable")[:BAND_POINTS]] = True
        span = max(half, float(np.max(np.abs(self.time[sel] - centre))))
        u = (self.time[sel] - centre) / (span if span > 0 else 1.0)
        v = self.vectors[probe][sel]
        return complex(np.polyval(np.polyfit(u, v.real, 2), 0.0), np.polyval(np.polyfit(u, v.imag, 2), 0.0))

    def smoothed(self, probe: str, duration: float):
        """(times sorted [s], 1X vectors averaged over ±duration/2 [m])."""
        order = np.argsort(self.time, kind="stable")
        t, v = self.time[order], self.vectors[probe][order]
        c = np.concatenate([[0], np.cumsum(v)])
        lo = np.searchsorted(t, t - 0.5 * duration, side="left")
        hi = np.searchsorted(t, t + 0.5 * duration, side="right")
        return t, (c[hi] - c[lo]) / np.maximum(hi - lo, 1)

    @cached_property
    def _critical(self) -> dict:
        from amb_validate.metrics.critical import read_critical_speeds

        out = {}
        for probe, vec in self.vectors.items():
            peaks = [r for r in read_critical_speeds(self.speed, vec) if r["method"] == "1X peak"]
            out[probe] = max(peaks, key=lambda r: r["amplitude_peak_m"]) if peaks else None
        return out


def _local_line(t: np.ndarray, x: np.ndarray, n: int) -> np.ndarray:
    """``x`` smoothed by a least-squares line through the ``n`` points centred on each (shifted inwards at
    the ends, where a centred mean would be biased by the ramp), evaluated at the point."""
    size = x.size
    if size < 3:
        return x.astype(float).copy()
    n = max(2, min(int(n), size))
    start = np.clip(np.arange(size) - n // 2, 0, size - n)
    tc = t - t.mean()
    csum = [np.concatenate([[0.0], np.cumsum(v)]) for v in (np.ones(size), tc, tc * tc, x, tc * x)]
    s0, s1, s2, sx, stx = (c[start + n] - c[start] for c in csum)
    den = s0 * s2 - s1 * s1
    slope = np.where(den > 0, (s0 * stx - s1 * sx) / np.where(den > 0, den, 1.0), 0.0)
    return (sx - slope * s1) / s0 + slope * tc


def run_mean(record, window=None) -> dict:
    """The mean position over the whole revolutions of a record, averaged over the shaft angle:
    ∫ x dφ / ∫ dφ (trapezoidal) [m] per probe.

    Over whole turns the 1X of a run-up averages out to O(|dX/dφ|/N) for N revolutions, where a
    per-revolution least-squares mean keeps O(|dX/dφ|) of it.  The angle is the record's: through the
    keyphasor events and exact for a constant acceleration (:func:`amb_validate.speed.rotor_angle_from_events`;
    the chord between events, which a shaft accelerating at α passes by up to αT²/8 inside a revolution of
    period T, leaked A α sin θ / ω² of a 1X of amplitude A and lag θ into any mean: 2 nm for 10 µm at
    10 000 r/min and 2000 r/min/s); a simulation has its exact angle."""
    from amb_validate.metrics._common import prepare, revolution_bounds

    rec = prepare(record, window)
    b = revolution_bounds(rec)
    i0, i1 = int(b[0]), int(min(b[-1], rec.n - 1))
    phi = rec.angle[i0:i1 + 1]
    dphi = np.diff(phi)
    x = rec.cols[:, i0:i1 + 1]
    integral = np.sum(0.5 * (x[:, 1:] + x[:, :-1]) * dphi[None, :], axis=1) / float(phi[-1] - phi[0])
    values = rec.as_probes(integral)
    return {f"{p}.{a}": float(values[i, j]) for i, p in enumerate(rec.planes) for j, a in enumerate(rec.axes)}


@dataclass(frozen=True)
class RunupPlan:
    """Where a run-up's quantities are read, fixed from the recording and used for both sides: the
    reference and top bands [r/min] and their time windows [s], each probe's critical speed [r/min] and
    its window, and the band width [r/min]."""

    reference: tuple
    top: tuple
    critical: dict
    width: float
    reference_window: tuple = (math.nan, math.nan)
    top_window: tuple = (math.nan, math.nan)
    critical_windows: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"reference_band_rpm": list(self.reference), "top_band_rpm": list(self.top),
                "critical_rpm": dict(self.critical), "band_width_rpm": self.width,
                "reference_window_s": list(self.reference_window), "top_window_s": list(self.top_window),
                "critical_windows_s": {k: list(v) for k, v in self.critical_windows.items()}}


#: band width as a fraction of the tracked speed span, and where the reference band starts: the lowest
#: speed whose 1X amplitude is this fraction of the largest (its phase means something)
BAND_FRACTION = 0.04
REFERENCE_MIN_AMPLITUDE = 0.10
#: points skipped at the start of the record (the first revolution's angle is extrapolated from the second)
SKIP_POINTS = 2
#: points the per-revolution speeds are averaged over
SMOOTH_POINTS = 9
#: least points a band's quadratic is fitted through
BAND_POINTS = 5
RPM = math.pi / 30.0  # rad/s per r/min


def runup_plan(side: RunupSide) -> RunupPlan:
    """The plan of a run-up's quantities from its measured side (docs/validation.md)."""
    s = side.smooth_speed
    lo, hi = float(np.min(s)), float(np.max(s))
    width = BAND_FRACTION * (hi - lo)
    starts = []
    for vec in side.vectors.values():
        amp = np.abs(vec)
        ok = np.flatnonzero(amp >= REFERENCE_MIN_AMPLITUDE * np.nanmax(amp))
        ok = ok[ok >= SKIP_POINTS] if np.any(ok >= SKIP_POINTS) else ok
        starts.append(float(s[ok].min()) if ok.size else lo)
    start = max(starts)
    reference = (start, start + width)
    top = (hi - width, hi)
    ref_window, top_window = side.window_of(reference), side.window_of(top)
    critical, windows = {}, {}
    for probe in side.vectors:
        peak = side._critical[probe]
        rpm = peak["speed_peak_rpm"] if peak else _phase_critical_rpm(side, probe, ref_window)
        critical[probe] = float(rpm) if rpm is not None and math.isfinite(rpm) else math.nan
        windows[probe] = (side.window_of((rpm - 0.5 * width, rpm + 0.5 * width)) if math.isfinite(critical[probe])
                          else (math.nan, math.nan))
    return RunupPlan(reference, top, critical, width, ref_window, top_window, windows)


def _duration(window) -> float:
    return float(window[1] - window[0]) if window and all(map(math.isfinite, window)) else math.nan


def _lag_change(side: RunupSide, probe: str, window, reference) -> float:
    """lag(window) − lag(reference) [rad] of the fitted vectors, on the branch the smoothed curve follows."""
    ref = side.band_vector(probe, reference)
    at = side.band_vector(probe, window)
    if not (np.isfinite(ref) and np.isfinite(at)):
        return math.nan
    from amb_validate.metrics.phase import near_branch

    t, v = side.smoothed(probe, max(_duration(reference), _duration(window)))
    lag = np.unwrap(-np.angle(v))
    along = float(np.interp(0.5 * sum(window), t, lag) - np.interp(0.5 * sum(reference), t, lag))  # turns made
    return float(near_branch(-np.angle(at) + np.angle(ref), along))


def _phase_critical_rpm(side: RunupSide, probe: str, reference) -> float:
    """The speed [r/min] after the reference window where the smoothed 1X lag has grown by 90° from the
    reference window's: the critical from the phase, on each side's own reference (the unbalance angle drops out)."""
    ref = side.band_vector(probe, reference)
    if not np.isfinite(ref):
        return math.nan
    t, v = side.smoothed(probe, _duration(reference))
    lag = np.unwrap(-np.angle(v))
    i0 = int(np.searchsorted(t, reference[1]))
    if i0 >= t.size - 1:
        return math.nan
    from amb_validate.metrics.phase import near_branch

    lag0 = float(near_branch(-np.angle(ref), lag[i0]))
    g = lag[i0:] - lag0 - 0.5 * math.pi
    cross = np.flatnonzero(np.sign(g[:-1]) != np.sign(g[1:]))
    if cross.size == 0:
        return math.nan
    j = int(cross[0])
    a, b = g[j], g[j + 1]
    tc = float(t[i0 + j] + (0.0 - a) / (b - a) * (t[i0 + j + 1] - t[i0 + j])) if b != a else float(t[i0 + j])
    return side.speed_at(tc)


def _per_probe(side, fn) -> dict:
    return {probe: fn(probe) for probe in side.vectors}


@quantity("runup", "critical_speed_peak", "rad/s", "speed of the 1X amplitude peak (API 684)", window_spread=False)
def _critical_peak(side, plan):
    return _per_probe(side, lambda p: side._critical[p]["speed_peak_rpm"] * RPM if side._critical[p] else math.nan)


@quantity("runup", "amplification_factor", "1", "API 684 amplification factor N_c/(N2 - N1) of the 1X peak",
          window_spread=False)
def _amplification(side, plan):
    return _per_probe(side, lambda p: side._critical[p]["amplification_factor"] if side._critical[p] else math.nan)


@quantity("runup", "phase_change_half_power", "rad", "1X lag change across the half-power band N1-N2 of the peak",
          window_spread=False)
def _phase_change_half_power(side, plan):
    return _per_probe(side, lambda p: math.radians(side._critical[p]["phase_change_deg"]) if side._critical[p]
                      else math.nan)


@quantity("runup", "critical_speed_phase", "rad/s", "speed where the 1X lag has grown 90 deg from the reference "
          "band's (each side's own lag: the unbalance angle drops out)", window_spread=False)
def _critical_phase(side, plan):
    return _per_probe(side, lambda p: _phase_critical_rpm(side, p, plan.reference_window) * RPM)


def _ratio(side, probe, window, reference):
    ref, at = side.band_vector(probe, reference), side.band_vector(probe, window)
    return abs(at) / abs(ref) if np.isfinite(ref) and abs(ref) > 0 and np.isfinite(at) else math.nan


@quantity("runup", "amplitude_ratio_critical", "1", "1X amplitude at the recording's critical speed over the "
          "amplitude at the reference band")
def _ratio_critical(side, plan):
    return _per_probe(side, lambda p: _ratio(side, p, plan.critical_windows.get(p), plan.reference_window))


@quantity("runup", "phase_change_critical", "rad", "1X lag at the recording's critical speed minus the lag at the "
          "reference band")
def _phase_critical_change(side, plan):
    return _per_probe(side, lambda p: _lag_change(side, p, plan.critical_windows.get(p), plan.reference_window))


@quantity("runup", "amplitude_ratio_top", "1", "1X amplitude at the top speed band over the reference band's")
def _ratio_top(side, plan):
    return _per_probe(side, lambda p: _ratio(side, p, plan.top_window, plan.reference_window))


@quantity("runup", "phase_change_top", "rad", "1X lag at the top speed band minus the reference band's")
def _phase_top(side, plan):
    return _per_probe(side, lambda p: _lag_change(side, p, plan.top_window, plan.reference_window))


@quantity("runup", "mean_position", "m", "mean position (shaft centreline) averaged over the run's shaft angle")
def _runup_mean(side, plan):
    return dict(side.mean_position)


@quantity("runup", "amplitude_1x_critical", "m", "1X amplitude at the recording's critical speed",
          needs=("unbalance_eccentricity",))
def _amp_critical(side, plan):
    return _per_probe(side, lambda p: abs(side.band_vector(p, plan.critical_windows.get(p))))


@quantity("runup", "phase_1x_critical", "rad", "1X lag at the recording's critical speed",
          needs=("unbalance_eccentricity", "unbalance_phase"), angle=True)
def _lag_critical(side, plan):
    def one(p):
        v = side.band_vector(p, plan.critical_windows.get(p))
        return float(np.mod(-np.angle(v), 2 * math.pi)) if np.isfinite(v) else math.nan
    return _per_probe(side, one)


# ---- sensitivity: S(jω) per loop on the measured lines ---------------------------------------------


class SensitivitySide:
    """S(jω) per loop on the lines where the measurement is valid: ``frequency`` (n,) [Hz], ``S``
    {loop: (n,) complex}, ``valid`` {loop: (n,) bool}."""

    def __init__(self, frequency, S: dict, valid: dict):
        self.frequency = np.asarray(frequency, dtype=float)
        self.S = {k: np.asarray(v, dtype=complex) for k, v in S.items()}
        self.valid = {k: np.asarray(v, dtype=bool) for k, v in valid.items()}

    def peak(self, loop: str) -> tuple[float, float]:
        """(|S| max over the valid lines, its frequency [Hz])."""
        mag = np.where(self.valid[loop], np.abs(self.S[loop]), np.nan)
        if not np.any(np.isfinite(mag)):
            return math.nan, math.nan
        i = int(np.nanargmax(mag))
        return float(mag[i]), float(self.frequency[i])


@quantity("sensitivity", "sensitivity_peak", "1", "largest |S| over the measured lines (ISO 14839-3)")
def _s_peak(side, plan):
    return {loop: side.peak(loop)[0] for loop in side.S}


@quantity("sensitivity", "sensitivity_peak_frequency", "Hz", "frequency of the largest |S| over the measured lines")
def _s_peak_frequency(side, plan):
    return {loop: side.peak(loop)[1] for loop in side.S}


__all__ = ["Quantity", "QUANTITIES", "quantity", "quantities_of", "evaluate", "CompareSide", "RunupSide",
           "RunupPlan", "runup_plan", "SensitivitySide", "UNBALANCE_INPUTS"]
