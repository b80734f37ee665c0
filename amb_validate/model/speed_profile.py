"""Shaft speed against time: constant, a linear ramp, or measured samples (run-ups and coast-downs).

A :class:`SpeedProfile` is a piecewise-linear ω(t) through knots (t_i, ω_i), constant before the first
knot and after the last.  The shaft angle is its integral, exact for piecewise-linear ω (piecewise
quadratic φ)::

    φ(t) = φ_i + ω_i (t − t_i) + ½ a_i (t − t_i)²,   a_i = (ω_{i+1} − ω_i)/(t_{i+1} − t_i),  t_i ≤ t ≤ t_{i+1}

with φ(0) = 0 (the keyphasor mark at t = 0, as for a constant speed, where φ = ω t).  The angular
acceleration ω̇ = a_i is piecewise constant (0 outside the knots).

The simulator (``simulate(..., speed_profile=...)``) evaluates the same formulas in its kernels
(docs/model_equations.md, "Variable speed"); measured records give a profile through
:meth:`SpeedProfile.from_rotor_angle` (the keyphasor's per-revolution speeds).

Constructors take r/min, the one non-SI input users type (DESIGN.md); everything stored is SI.
"""

from __future__ import annotations

import json
import math

import numpy as np

from amb_validate.errors import ParameterError

__all__ = ["SpeedProfile", "RPM", "rpm_to_omega"]

#: rad/s per r/min
RPM = 2.0 * math.pi / 60.0


def rpm_to_omega(rpm):
    """r/min -> rad/s, rounded exactly as the simulator's ``rpm`` argument is (rpm * 2π / 60)."""
    return np.asarray(rpm, dtype=float) * 2.0 * math.pi / 60.0


class SpeedProfile:
    """Piecewise-linear shaft speed ω(t) [rad/s] and its integral, the shaft angle φ(t) [rad].

    Build one with :meth:`constant`, :meth:`ramp`, :meth:`from_samples` or :meth:`from_rotor_angle`.

    Attributes
    ----------
    time : (n,) knot times [s], strictly increasing (one knot for a constant speed)
    omega : (n,) speed at the knots [rad/s], >= 0
    kind : "constant", "ramp", "samples" or "measured" (how it was made; informative)
    """

    __slots__ = ("time", "omega", "kind", "_phi")

    def __init__(self, time, omega, *, kind: str = "samples"):
        t = np.array(time, dtype=float, ndmin=1)
        w = np.array(omega, dtype=float, ndmin=1)
        if t.ndim != 1 or t.shape != w.shape or t.size == 0:
            raise ParameterError(f"speed profile: times and speeds must be 1-D of equal length, got {t.shape} and {w.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(w))):
            raise ParameterError("speed profile: times and speeds must be finite numbers")
        if np.any(np.diff(t) <= 0):
            raise ParameterError("speed profile: knot times must be strictly increasing")
        if np.any(w < 0):
            raise ParameterError(f"speed profile: speeds must be >= 0, got {w.min() / RPM:g} r/min "
                                 "(the shaft turns in one direction; reversal is not modelled)")
        if t.size > 1 and np.all(w == w[0]):
            t, w, kind = t[:1], w[:1], "constant"
        t.flags.writeable = False
        w.flags.writeable = False
        self.time, self.omega, self.kind = t, w, str(kind)
        phi = np.zeros(t.size)
        if t.size > 1:
            phi[1:] = np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(t))  # exact: ω linear on each interval
        # shift so that φ(0) = 0 (the angle at t = 0 is the keyphasor mark)
        phi -= self._angle_from(phi, np.zeros(1))[0]
        phi.flags.writeable = False
        self._phi = phi

    # ---- constructors ------------------------------------------------------------------------------

    @classmethod
    def constant(cls, rpm: float) -> "SpeedProfile":
        """A constant speed ``rpm`` [r/min] (> 0)."""
        rpm = _speed("rpm", rpm, zero_ok=False)
        return cls([0.0], [rpm_to_omega(rpm)], kind="constant")

    @classmethod
    def ramp(cls, rpm0: float, rpm1: float, t0: float, t1: float) -> "SpeedProfile":
        """A linear ramp from ``rpm0`` at ``t0`` [s] to ``rpm1`` at ``t1`` [s] (constant outside) [r/min].

        ``rpm0 < rpm1`` is a run-up, ``rpm0 > rpm1`` a coast-down.
        """
        rpm0, rpm1 = _speed("rpm0", rpm0, zero_ok=True), _speed("rpm1", rpm1, zero_ok=True)
        t0, t1 = float(t0), float(t1)
        if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
            raise ParameterError(f"speed ramp: need finite times t0 < t1, got t0 = {t0!r} s, t1 = {t1!r} s")
        return cls([t0, t1], rpm_to_omega([rpm0, rpm1]), kind="ramp")

    @classmethod
    def from_samples(cls, t, rpm) -> "SpeedProfile":
        """Speed samples (t [s], rpm [r/min]), linear in between, constant beyond the ends."""
        return cls(t, rpm_to_omega(rpm), kind="samples")

    @classmethod
    def from_rotor_angle(cls, time, angle) -> "SpeedProfile":
        """The speed of a record with a shaft angle (``rotor_angle``, 0 mod 2π at the keyphasor mark).

        Each whole revolution k (between the instants t_k, t_{k+1} where the angle passes 2πk and
        2π(k+1)) gives one knot: its mean speed 2π/(t_{k+1} − t_k) at its mid-time.  For a linear ramp
        the mean speed of an interval is the speed at its middle, so the profile is then exact; in
        general it is the per-revolution speed a keyphasor measures, linearly interpolated.

        Parameters
        ----------
        time : (n,) sample times [s];  angle : (n,) unwrapped shaft angle [rad], increasing
        """
        t = np.asarray(time, dtype=float)
        a = np.asarray(angle, dtype=float)
        if t.ndim != 1 or t.shape != a.shape or t.size < 2 or not np.all(np.isfinite(a)):
            raise ParameterError("speed profile from rotor_angle: need finite 1-D time and angle of equal length")
        if np.any(np.diff(a) <= 0):
            raise ParameterError("speed profile from rotor_angle: the angle must increase strictly with time")
        k = np.arange(math.ceil(a[0] / (2 * math.pi)), math.floor(a[-1] / (2 * math.pi)) + 1)
        if k.size < 2:
            raise ParameterError("speed profile from rotor_angle: the record holds no whole revolution")
        marks = np.interp(2 * math.pi * k, a, t)  # the angle is monotonic: invert it by interpolation
        period = np.diff(marks)
        return cls(0.5 * (marks[1:] + marks[:-1]), 2 * math.pi / period, kind="measured")

    @classmethod
    def from_dict(cls, doc: dict) -> "SpeedProfile":
        """Inverse of :meth:`to_dict`."""
        try:
            omega = doc["omega_rad_s"] if "omega_rad_s" in doc else rpm_to_omega(doc["rpm"])
            return cls(doc["time_s"], omega, kind=doc.get("kind", "samples"))
        except (KeyError, TypeError) as exc:
            raise ParameterError(f"speed profile: expected keys time_s and rpm, got {doc!r}"[:200]) from exc

    # ---- evaluation --------------------------------------------------------------------------------

    @property
    def is_constant(self) -> bool:
        """One speed throughout."""
        return self.time.size == 1

    def speed(self, t) -> np.ndarray:
        """ω(t) [rad/s]."""
        return np.interp(np.asarray(t, dtype=float), self.time, self.omega)

    def rpm(self, t) -> np.ndarray:
        """ω(t) in [r/min] (for display)."""
        return self.speed(t) / RPM

    def acceleration(self, t) -> np.ndarray:
        """ω̇(t) [rad/s²]: the slope of the interval holding t (0 before the first and after the last
        knot; at a knot, the slope of the interval that starts there)."""
        t = np.asarray(t, dtype=float)
        if self.is_constant:
            return np.zeros_like(t)
        slope = np.diff(self.omega) / np.diff(self.time)
        i = np.searchsorted(self.time, t, side="right") - 1
        inside = (i >= 0) & (i < slope.size)
        return np.where(inside, slope[np.clip(i, 0, slope.size - 1)], 0.0)

    def angle(self, t) -> np.ndarray:
        """φ(t) = ∫₀ᵗ ω dt' [rad] (exact for the piecewise-linear ω)."""
        return self._angle_from(self._phi, np.asarray(t, dtype=float))

    def _angle_from(self, phi, t):
        tk, wk = self.time, self.omega
        t = np.asarray(t, dtype=float)
        i = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, tk.size - 1)
        dt = t - tk[i]
        if tk.size == 1:
            return phi[0] + wk[0] * dt
        slope = np.append(np.diff(wk) / np.diff(tk), 0.0)
        before = t < tk[0]
        a = np.where(before, 0.0, slope[i])
        return phi[i] + dt * (wk[i] + 0.5 * a * dt)

    def mean_rpm(self, t0: float, t1: float) -> float:
        """Mean speed over [t0, t1]: (φ(t1) − φ(t0))/(t1 − t0) [r/min]."""
        if self.is_constant:
            return float(self.omega[0] / RPM)
        return float((self.angle(t1) - self.angle(t0)) / (t1 - t0) / RPM)

    def range_rpm(self, t0: float, t1: float) -> tuple[float, float]:
        """Smallest and largest speed over [t0, t1] [r/min] (at the ends or at knots inside)."""
        inside = self.time[(self.time > t0) & (self.time < t1)]
        w = self.speed(np.concatenate([[t0, t1], inside]))
        return float(w.min() / RPM), float(w.max() / RPM)

    # ---- transformations and serialisation ---------------------------------------------------------

    def shifted(self, dt: float) -> "SpeedProfile":
        """The same profile ``dt`` [s] later: ω_new(t) = ω(t − dt) (e.g. after a run-in of ``dt``)."""
        return SpeedProfile(self.time + float(dt), self.omega, kind=self.kind)

    def packed(self) -> np.ndarray:
        """The kernels' profile block: ``[n, t_0..t_{n-1}, ω_0..ω_{n-1}, φ_0..φ_{n-1}]`` (n = 0 for a
        constant speed: the kernels then use the packed constant P_OMEGA); layout in
        :mod:`amb_validate.sim.kernels`."""
        if self.is_constant:
            return np.zeros(1)
        return np.concatenate([[float(self.time.size)], self.time, self.omega, self._phi])

    def to_dict(self) -> dict:
        """JSON-safe ``{"kind", "time_s": [...], "omega_rad_s": [...], "rpm": [...]}`` (the speeds in rad/s
        are the exact values; r/min for reading)."""
        return {"kind": self.kind, "time_s": self.time.tolist(), "omega_rad_s": self.omega.tolist(),
                "rpm": (self.omega / RPM).tolist()}

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    def __eq__(self, other):
        if not isinstance(other, SpeedProfile):
            return NotImplemented
        return np.array_equal(self.time, other.time) and np.array_equal(self.omega, other.omega)

    def __hash__(self):
        return hash((self.time.tobytes(), self.omega.tobytes()))

    def __repr__(self) -> str:
        rpm = self.omega / RPM
        if self.is_constant:
            return f"SpeedProfile.constant({rpm[0]:g} r/min)"
        if self.kind == "ramp":
            return (f"SpeedProfile.ramp({rpm[0]:g} -> {rpm[-1]:g} r/min, "
                    f"{self.time[0]:g} -> {self.time[-1]:g} s)")
        return (f"SpeedProfile({self.kind}, {self.time.size} knots, {rpm[0]:.6g} -> {rpm[-1]:.6g} r/min, "
                f"{self.time[0]:.6g} -> {self.time[-1]:.6g} s, {rpm.min():.6g}..{rpm.max():.6g} r/min)")


def _speed(name, value, *, zero_ok: bool) -> float:
    """``value`` as a speed [r/min]: finite and > 0 (>= 0 with ``zero_ok``), else ParameterError."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not (math.isfinite(v) and (v >= 0 if zero_ok else v > 0)):
        need = "a speed >= 0" if zero_ok else "a positive speed"
        raise ParameterError(f"speed profile: {name} must be {need} [r/min], got {value!r}")
    return v
