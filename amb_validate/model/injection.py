"""Test signals injected at the controller's summing point (the ISO 14839-3 sensitivity measurement).

An :class:`Injection` is a sum of sine components, each on one control axis (0 left x, 1 left y,
2 right x, 3 right y) and active on [t_start, t_end)::

    d_j(t) = Σ_k a_k sin(φ_k + 2π (f_k τ + ½ r_k τ²)),   τ = t − t_start,k,  for components k on axis j

(r_k: sweep rate [Hz/s], 0 for a fixed tone).  The signal is in metres of equivalent sensed
displacement: the controller sees e = s + d instead of s (docs/model_equations.md, "Injection").
Three standard signals:

- :meth:`Injection.multisine`: a periodic multisine of period T on the frequency lines k/T, Schroeder
  phases (low crest factor); with several axes the lines are dealt out in turn (axis j gets lines
  j, j + n_axes, ...), so that at every line one loop alone is excited;
- :meth:`Injection.chirp`: a linear sweep f0 → f1, repeated (a periodic chirp) over each axis' time slot;
- :meth:`Injection.swept_sine`: a stepped sine, ``n`` log-spaced tones of ``dwell`` seconds each,
  phase-continuous, per axis' time slot.

With several axes the chirp and the stepped sine excite one loop after the other (time slots), as the
ISO measurement is done loop by loop with the other loops closed.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np

from amb_validate.errors import ParameterError
from amb_validate.limits import check_size

AXIS_KEYS = ("left_x", "left_y", "right_x", "right_y")
KINDS = ("multisine", "chirp", "swept-sine")
#: number of packed numbers per component: axis, amplitude, f0, rate, phase, t_start, t_end
FIELDS = 7
#: the fewest samples a component's time window may hold when it is recorded (a stepped-sine tone's dwell,
#: one sweep of a chirp): the sensitivity's tone fit needs 8 after its settling half
MIN_SAMPLES = 16


def _axes(axes) -> tuple[int, ...]:
    if axes is None or axes == "all":
        return (0, 1, 2, 3)
    if isinstance(axes, (str, int)):
        axes = [axes]
    out = []
    for a in axes:
        if isinstance(a, str):
            key = "_".join(a.strip().lower().replace(".", " ").replace("-", " ").replace("_", " ").split())
            if key not in AXIS_KEYS:  # left_x, left.x, "Left X" name one loop
                raise ParameterError(f"injection axis {a!r}: choose from {', '.join(AXIS_KEYS)} (or left.x, ...) "
                                     "or 'all'")
            out.append(AXIS_KEYS.index(key))
        elif int(a) in range(4):
            out.append(int(a))
        else:
            raise ParameterError(f"injection axis {a!r}: 0..3")
    if len(set(out)) != len(out):
        raise ParameterError(f"injection axes repeat: {axes!r}")
    return tuple(out)


def _positive(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ParameterError(f"injection {name} must be a positive number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Injection:
    """A sum of sine components (module docstring).  ``components``: (n, 7) array of
    [axis, amplitude [m], f0 [Hz], rate [Hz/s], phase [rad], t_start [s], t_end [s]]."""

    kind: str
    components: np.ndarray
    description: dict

    def __post_init__(self):
        c = np.asarray(self.components, dtype=float)
        if c.ndim != 2 or c.shape[1] != FIELDS or c.shape[0] == 0:
            raise ParameterError(f"injection components must be an (n >= 1, {FIELDS}) array")
        if not np.all(np.isfinite(c[:, :6])) or np.any(c[:, 6] < c[:, 5]):
            raise ParameterError("injection components: non-finite values or t_end < t_start")
        object.__setattr__(self, "components", c)

    # --- constructors ------------------------------------------------------------------------------

    @classmethod
    def multisine(cls, amplitude: float, f_min: float, f_max: float, period: float, *, axes="all",
                  start: float = 0.0, exclude_hz=()) -> "Injection":
        """Periodic multisine on the lines k/``period`` in [f_min, f_max] [Hz], RMS ``amplitude`` [m] per axis.

        ``exclude_hz``: frequencies to leave free [Hz] (e.g. the shaft orders, so that the synchronous
        response does not fall on an excited line): lines within half a line spacing are dropped."""
        amplitude, period = _positive("amplitude", amplitude), _positive("period", period)
        f_min, f_max = _positive("f_min", f_min), _positive("f_max", f_max)
        ax = _axes(axes)
        first, last = f_min * period - 1e-9, f_max * period + 1e-9
        if math.isfinite(last - first):  # lines counted before they are made: a tiny resolution asked for 1e12
            check_size("injection_components", max(0.0, math.floor(last) - math.ceil(first) + 1),
                       f"multisine: lines between {f_min:g} and {f_max:g} Hz at a period of {period:g} s")
        else:
            raise ParameterError(f"multisine: period {period:g} s x {f_max:g} Hz is not a finite number of lines")
        k = np.arange(math.ceil(first), math.floor(last) + 1)
        for f_ex in np.atleast_1d(np.asarray(exclude_hz, dtype=float)):
            k = k[np.abs(k - f_ex * period) >= 0.5]
        if k.size < len(ax):
            raise ParameterError(f"multisine: {k.size} lines between {f_min:g} and {f_max:g} Hz at a period of "
                                 f"{period:g} s, fewer than the {len(ax)} axes")
        rows = []
        for slot, j in enumerate(ax):
            lines = k[slot::len(ax)]
            n = lines.size
            a = amplitude * math.sqrt(2.0 / n)  # RMS of the sum = amplitude
            phases = -np.pi * np.arange(n) * (np.arange(n) + 1) / n  # Schroeder
            rows += [[j, a, lines[i] / period, 0.0, phases[i], start, np.inf] for i in range(n)]
        return cls("multisine", np.array(rows), {"kind": "multisine", "amplitude_rms_m": amplitude,
                                                  "f_min_hz": f_min, "f_max_hz": f_max, "period_s": period,
                                                  "axes": [AXIS_KEYS[j] for j in ax], "start_s": start,
                                                  "excluded_hz": [float(f) for f in np.atleast_1d(exclude_hz)],
                                                  "lines": "axis j gets lines j, j + n_axes, ... of k/period"})

    @classmethod
    def chirp(cls, amplitude: float, f0: float, f1: float, duration: float, *, repeats: int = 1, axes="all",
              start: float = 0.0) -> "Injection":
        """Linear sweep f0 → f1 [Hz] of amplitude ``amplitude`` [m] lasting ``duration`` [s], repeated
        ``repeats`` times back to back (a periodic chirp of period ``duration``) per axis, one axis after
        the other from ``start`` [s]."""
        amplitude, duration = _positive("amplitude", amplitude), _positive("duration", duration)
        f0, f1 = _positive("f0", f0), _positive("f1", f1)
        if not (isinstance(repeats, int) and repeats >= 1):
            raise ParameterError(f"chirp: repeats must be an integer >= 1, got {repeats!r}")
        ax = _axes(axes)
        check_size("injection_components", repeats * len(ax), f"chirp: {repeats} sweeps x {len(ax)} axes")
        rate = (f1 - f0) / duration
        slot = repeats * duration
        rows = [[j, amplitude, f0, rate, 0.0, start + i * slot + r * duration, start + i * slot + (r + 1) * duration]
                for i, j in enumerate(ax) for r in range(repeats)]
        return cls("chirp", np.array(rows), {"kind": "chirp", "amplitude_m": amplitude, "f0_hz": f0, "f1_hz": f1,
                                              "period_s": duration, "repeats": repeats,
                                              "axes": [AXIS_KEYS[j] for j in ax], "start_s": start,
                                              "slots": "one axis after the other, each repeats x period_s"})

    @classmethod
    def swept_sine(cls, amplitude: float, f_min: float, f_max: float, n: int, dwell: float, *, axes="all",
                   start: float = 0.0) -> "Injection":
        """Stepped sine: ``n`` log-spaced tones in [f_min, f_max] [Hz], ``dwell`` [s] each, phase-continuous."""
        amplitude, dwell = _positive("amplitude", amplitude), _positive("dwell", dwell)
        f_min, f_max = _positive("f_min", f_min), _positive("f_max", f_max)
        if not (isinstance(n, int) and n >= 1):
            raise ParameterError(f"swept-sine: number of tones must be an integer >= 1, got {n!r}")
        ax = _axes(axes)
        check_size("injection_components", n * len(ax), f"swept-sine: {n} tones x {len(ax)} axes")
        freqs = np.geomspace(f_min, f_max, n)
        rows = []
        t = start
        for j in ax:
            phase = 0.0
            for f in freqs:
                rows.append([j, amplitude, f, 0.0, phase, t, t + dwell])  # t: the tone's start
                phase = math.fmod(phase + 2 * math.pi * f * dwell, 2 * math.pi)
                t += dwell
        return cls("swept-sine", np.array(rows), {"kind": "swept-sine", "amplitude_m": amplitude, "f_min_hz": f_min,
                                                   "f_max_hz": f_max, "tones": n, "dwell_s": dwell,
                                                   "axes": [AXIS_KEYS[j] for j in ax], "start_s": start})

    # --- evaluation --------------------------------------------------------------------------------

    def signal(self, t) -> np.ndarray:
        """d(t) per axis, shape t.shape + (4,) [m] (the same formula the kernel evaluates)."""
        t = np.asarray(t, dtype=float)
        out = np.zeros(t.shape + (4,))
        for axis, a, f0, rate, phase, t0, t1 in self.components:
            tau = t - t0
            on = (t >= t0) & (t < t1)
            out[..., int(axis)] += np.where(on, a * np.sin(phase + 2 * np.pi * (f0 * tau + 0.5 * rate * tau * tau)), 0.0)
        return out

    def check_sampling(self, sample_rate: float, what: str = "injection") -> None:
        """ParameterError when the signal cannot be recorded at ``sample_rate`` [Hz]: a frequency above the
        Nyquist frequency (a band of 20:20000 Hz at 20 kHz), or a component shorter than
        :data:`MIN_SAMPLES` samples (a chirp sweep shorter than one sample, 240 tones in 1 ms)."""
        fs = _positive("sample rate", sample_rate)
        c = self.components
        span = c[:, 6] - c[:, 5]
        finite = np.isfinite(span)
        f_end = c[:, 2] + c[:, 3] * np.where(finite, span, 0.0)  # a chirp ends at f0 + rate x its duration
        f_top = float(max(np.max(np.abs(c[:, 2])), np.max(np.abs(f_end))))
        if f_top > 0.5 * fs:
            raise ParameterError(f"{what}: frequencies up to {f_top:g} Hz lie above the Nyquist frequency "
                                 f"{0.5 * fs:g} Hz of {fs:g} Hz sampling: lower the band or raise the sample rate")
        if np.any(finite):
            shortest = float(np.min(span[finite]))
            if shortest * fs < MIN_SAMPLES:
                raise ParameterError(f"{what}: a component lasts {shortest:g} s, {shortest * fs:.3g} samples at "
                                     f"{fs:g} Hz (at least {MIN_SAMPLES}): a chirp period or a tone's dwell shorter "
                                     "than the sampling can show; lower the resolution or record longer")

    def active_span(self, axis: int) -> tuple[float, float]:
        """[first start, last end) of the components on ``axis`` [s] (NaN, NaN if none)."""
        c = self.components[self.components[:, 0] == axis]
        if c.size == 0:
            return math.nan, math.nan
        return float(c[:, 5].min()), float(c[:, 6].max())

    @property
    def end(self) -> float:
        """Last finite end of a component [s] (the start of the last open-ended one otherwise)."""
        ends = self.components[:, 6]
        finite = ends[np.isfinite(ends)]
        return float(max(finite.max() if finite.size else 0.0, self.components[:, 5].max()))

    def packed(self) -> np.ndarray:
        """[n_components, then 7 numbers per component] (the kernels' layout; t_end = inf is kept)."""
        return np.concatenate([[float(self.components.shape[0])], self.components.ravel()])

    def shifted(self, dt: float) -> "Injection":
        """The same signal delayed by ``dt`` [s] (for a run-in before the record)."""
        c = self.components.copy()
        c[:, 5:7] += dt
        return Injection(self.kind, c, {**self.description, "start_s": self.description.get("start_s", 0.0) + dt})

    def to_json(self) -> str:
        return json.dumps(self.description, sort_keys=True)


__all__ = ["Injection", "AXIS_KEYS", "KINDS", "FIELDS", "MIN_SAMPLES"]
