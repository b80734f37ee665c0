"""When the Kalman filter gives up: why it diverged, and the least-squares 1X answer in its place.

A filter diverges when its model cannot explain the record: the innovations then carry content the model
does not have (probe runout at a shaft order, another excitation, a wrong speed or law, blocks that are
not there).  The least-squares 1X answer (:mod:`amb_validate.ident.baseline`, the influence-coefficient
method) uses only the synchronous vectors of the same record, so it survives most of what breaks the
filter (a 2X runout, a sub-synchronous vibration, a transient).  :func:`least_squares_identification`
returns it as an :class:`~amb_validate.ident.result.Identification` labelled as such
(``info["method"] = "least squares (1X)"``, ``info["fallback"]`` the reason), with its 95 % intervals.
"""

from __future__ import annotations

import math

import numpy as np

from amb_validate.ident.result import Z95, Estimate, Identification

#: the label of a result that is the least-squares answer, not the filter's
FALLBACK_METHOD = "least squares (1X)"


def divergence_reason(run, data) -> str:
    """What the innovations of a diverged run hold that the model does not: their largest spectral line,
    as a frequency and a shaft order, with its amplitude; "" without innovations."""
    if run is None or "innov" not in run:
        return ""
    innov = np.asarray(run["innov"], dtype=float)
    tail = innov[innov.shape[0] // 2:]
    n = tail.shape[0]
    if n < 16 or not np.all(np.isfinite(tail)):
        return ""
    x = tail - tail.mean(axis=0)
    window = np.hanning(n)
    spec = np.abs(np.fft.rfft(x * window[:, None], axis=0)) * 2.0 / window.sum()  # amplitude [m] per channel
    f = np.fft.rfftfreq(n, 1.0 / data.sample_rate)
    power = np.sum(spec**2, axis=1)
    power[0] = 0.0
    k = int(np.argmax(power))
    shaft_hz = data.omega / (2 * math.pi)
    rms = float(np.sqrt(np.mean(x**2)))
    return (f"the innovations ({rms * 1e6:.3g} µm RMS) are largest at {f[k]:.4g} Hz = {f[k] / shaft_hz:.3g}X "
            f"({float(np.max(spec[k])) * 1e6:.3g} µm): content the model does not have (probe runout or another "
            "excitation at that order, a wrong speed, law, blocks or noise level)")


def _nan_consistency(m: int) -> dict:
    return {"mean": math.nan, "mean_all": math.nan, "expected": float(m), "band": [math.nan, math.nan],
            "inside": False, "ratio": math.nan, "diverged": True, "steps": 0, "fraction_outside": math.nan,
            "max_block_ratio": math.nan}


def least_squares_identification(ls, data, *, reason: str, run=None, stat=None, white=None, info=None,
                                 wanted=("unbalance",), timing=None, notes=()) -> Identification:
    """The least-squares 1X answer ``ls`` (:class:`~amb_validate.ident.baseline.LeastSquaresUnbalance`) as an
    Identification labelled :data:`FALLBACK_METHOD`, ``reason`` saying why the filter's answer is not given.

    The intervals are the least-squares ones (95 %, normal; the phase's with the keyphasor timing,
    ``ls.phase_parts``); a magnitude within 1.96 σ of zero is not identifiable (no value)."""
    mag, mag_std, mass = ls.magnitude, ls.magnitude_std, ls.mass
    resolved = mag > Z95 * mag_std
    label = f"{FALLBACK_METHOD}: the Kalman filter diverged"
    estimates = {}
    if resolved:
        lo, hi = max(mag - Z95 * mag_std, 0.0), mag + Z95 * mag_std
        estimates["unbalance"] = Estimate("unbalance", "kg m", mag, mag_std, (lo, hi), True, math.nan, mag_std, label)
        estimates["unbalance_eccentricity"] = Estimate("unbalance_eccentricity", "m", mag / mass, mag_std / mass,
                                                       (lo / mass, hi / mass), True, math.nan, mag_std / mass, label)
    else:
        why = f"{label}, and its magnitude {mag:.3g} kg m is within 1.96 sigma ({mag_std:.3g}) of zero"
        for name, unit, k in (("unbalance", "kg m", 1.0), ("unbalance_eccentricity", "m", 1.0 / mass)):
            estimates[name] = Estimate(name, unit, None, None, None, False, math.nan, mag_std * k, why)
    if not ls.phase_known:
        estimates["unbalance_phase"] = Estimate("unbalance_phase", "rad", None, None, None, False, math.nan,
                                                math.nan, "undefined: the record has no keyphasor")
    elif not resolved:
        estimates["unbalance_phase"] = Estimate("unbalance_phase", "rad", None, None, None, False, math.nan,
                                                ls.phase_std, "undefined: the unbalance is not resolved from zero")
    else:
        parts = ls.phase_parts
        interval = (parts["low"], parts["high"]) if parts else (ls.phase - Z95 * ls.phase_std, ls.phase + Z95 * ls.phase_std)
        estimates["unbalance_phase"] = Estimate("unbalance_phase", "rad", ls.phase, ls.phase_std, interval, True,
                                                math.nan, ls.phase_std, label, parts=parts)
    if "contact_stiffness" in wanted:
        estimates["contact_stiffness"] = Estimate("contact_stiffness", "N/m^(10/9)", None, None, None, False, math.nan,
                                                  math.nan, f"{label}; the least-squares 1X answer has no contact "
                                                            "stiffness")
    m = len(data.channels)
    n = data.n
    innov = run["innov"] if run is not None and "innov" in run else np.full((n, m), np.nan)
    s_diag = run["s"] if run is not None and "s" in run else np.full((n, m), np.nan)
    nis = run["nis"] if run is not None and "nis" in run else np.full(n, np.nan)
    info = dict(info or {})
    info.update({"method": FALLBACK_METHOD, "fallback": reason,
                 "filter_name": f"{FALLBACK_METHOD}, {ls.method} influence coefficients (the Kalman filter diverged)"})
    info["notes"] = list(info.get("notes") or []) + [f"the Kalman filter diverged: {reason}; the estimates are the "
                                                     f"{FALLBACK_METHOD} answer from the record's synchronous vectors"]
    u = np.asarray(ls.u, dtype=float)
    return Identification(
        estimates=estimates, parameter_names=["unbalance_cos", "unbalance_sin"], parameter_mean=u.copy(),
        parameter_cov=np.asarray(ls.cov, dtype=float).copy(), time=np.asarray(data.time)[[0, -1]],
        history_mean=np.stack([u, u]), history_cov=np.stack([ls.cov, ls.cov]), innovations=innov,
        innovation_cov=s_diag, nis=nis, channels=data.channels, consistency=stat or _nan_consistency(m),
        whiteness=white or {"p_value": math.nan, "white": False, "max_lag": 0}, baseline=ls, info=info,
        warnings=list(notes) + [f"the Kalman filter diverged: {reason}"], sample_time=np.asarray(data.time))


__all__ = ["least_squares_identification", "divergence_reason", "FALLBACK_METHOD"]
