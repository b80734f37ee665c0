"""u_D: the measurement's uncertainty of each quantity, by seeded Monte Carlo on the measured side.

Each term perturbs the measurement the way its cause would and reads every quantity again with the same
functions (:mod:`amb_validate.vv.quantities`), so a new quantity gets its u_D without code of its own;
a term is the root-mean-square change of the quantity over the draws.

noise
    white noise and the converter step.  A steady record: white noise of the residual's RMS is added to x̂,
    the least-squares fit of the mean and the shaft orders 1..10 to the record (what the shaft did, without
    its noise; the residual, everything else, counts as noise: the safe side for a record with real
    non-synchronous motion, which the window term would also see), then re-quantised with the converter
    step (:func:`amb_validate.compare.noise.converter_step`) at a random offset; the RMS is taken about the quantity of x̂,
    so an extreme such as p-p, which noise biases upwards, carries its bias (GUM practice for an
    uncorrected systematic effect).  A run-up: added to every tracked 1X vector with the least-squares
    standard deviation σ √(2/n) per quadrature of a point of n samples, σ the record's white-noise RMS
    (√(median PSD × band), :func:`amb_validate.compare.noise.noise_floor`: the orders of a run-up sweep
    through the spectrum, so its residual about a fit is not noise).  A sensitivity: each valid line's S gets a
    complex normal error of relative std ε per quadrature, ε the H1 estimate's normalised random error (Bendat
    & Piersol: the relative std of |Ĥ1| and, in radians, of its phase; a Monte Carlo of the estimator agrees,
    tests/test_vv_measurement.py).
keyphasor
    the events' timing (:func:`amb_validate.metrics.phase.record_timing`): a random error per event
    (averaging over the revolutions a steady phase is fitted on) and the bound of a step edge's rounding
    over the window (uniform; ±½ sample at a whole number of samples per revolution, less where the
    positions drift: :meth:`amb_validate.speed.EdgeTiming.window`); a phase at speed ω moves by ω·δt.  A
    run-up's points each see an event's whole scatter (:func:`runup_event_timing`).
probe
    the probes' calibration (``measurement.probe_sensitivity``): every probe channel scaled by its own
    (1 + δ); ratios of one probe's readings do not move, absolute amplitudes and positions do.
window
    the window's statistical spread beyond noise: a steady record is cut into blocks of whole revolutions
    and each quantity read per block (standard error of their mean); a run-up's vectors scatter about
    their smoothed curve.  Only the part beyond what noise and keyphasor explain enters (their variance
    subtracted), so the noise is not counted twice.
speed resolution (run-ups)
    each tracked point stands for one revolution over which the speed changed: its speed is jittered by
    ±½ the ramp over a revolution (uniform) and by the keyphasor's quantisation of the period (normal, the
    scatter of the per-revolution speeds about their smoothed curve).  Quantities read in a time window
    (ratios, lag changes) do not move: the simulation runs through the same speeds at the same times.
resolution (sensitivity)
    a peak read on the measured lines: Δf/√12 in frequency, and the parabolic interpolation's correction
    of the magnitude (as a uniform bound).
"""

from __future__ import annotations

import math

import numpy as np

from amb_validate.vv.quantities import CompareSide, RunupSide, SensitivitySide, evaluate

#: draws per Monte-Carlo term (steady record, curves)
COMPARE_DRAWS = 32
CURVE_DRAWS = 64
#: shaft orders of x̂, the noise-free estimate of a steady record
FIT_ORDERS = 10


def _rms_change(samples: list, reference: dict) -> dict:
    """{key: √(mean_i (q_i − q_ref)²)} over the finite draws (NaN when none is finite)."""
    out = {}
    for key, ref in reference.items():
        vals = np.array([s.get(key, math.nan) for s in samples], dtype=float)
        ok = np.isfinite(vals)
        out[key] = float(np.sqrt(np.mean((vals[ok] - ref) ** 2))) if ok.any() and math.isfinite(ref) else math.nan
    return out


def _rss(*terms) -> float:
    finite = [t for t in terms if t is not None and math.isfinite(t)]
    return float(math.sqrt(sum(t * t for t in finite))) if finite else math.nan


def _excess(total, *explained) -> float:
    """√(max(0, total² − Σ explained²)): the part of a spread the named terms do not explain."""
    if total is None or not math.isfinite(total):
        return 0.0
    rest = total ** 2 - sum(t * t for t in explained if t is not None and math.isfinite(t))
    return float(math.sqrt(rest)) if rest > 0 else 0.0


def combine(terms: dict) -> dict:
    """{key: (u_D, parts)} from {term: {key: u}}: u_D the root sum of squares of the terms."""
    keys = set().union(*(t.keys() for t in terms.values())) if terms else set()
    out = {}
    for key in keys:
        parts = {name: float(t[key]) if key in t and math.isfinite(t[key]) else None for name, t in terms.items()}
        out[key] = (_rss(*(v for v in parts.values() if v is not None)), parts)
    return out


# ---- a steady record ----------------------------------------------------------------------------------


def _with_displacement(side: CompareSide, padded_values: np.ndarray, angle_shift: float = 0.0) -> CompareSide:
    """A side whose padded displacement is ``padded_values`` (time, plane, axis) [m] (rotor angle shifted):
    built as bare Datasets, the draws' cost being mostly xarray's."""
    import xarray as xr

    src = side.padded
    data = {"displacement": (("time", "plane", "axis"), padded_values)}
    if "rotor_angle" in src.variables:
        data["rotor_angle"] = ("time", src["rotor_angle"].values + angle_shift)
    padded = xr.Dataset(data, coords={"time": src["time"].values, "plane": src["plane"].values,
                                      "axis": src["axis"].values}, attrs=src.attrs)
    lo = _pad_offset(side)
    exact = padded.isel(time=slice(lo, lo + side.exact.sizes["time"]))
    return CompareSide(exact, padded)


def _pad_offset(side: CompareSide) -> int:
    t0 = float(side.exact["time"].values[0])
    return int(np.searchsorted(side.padded["time"].values, t0 - 1e-12))


def fitted_record(side: CompareSide, orders: int = FIT_ORDERS) -> tuple[np.ndarray, int]:
    """x̂: the padded record's least-squares mean + shaft orders 1..``orders`` per channel (time, plane, axis),
    and the number of basis functions fitted."""
    from amb_validate.metrics._common import prepare

    rec = prepare(side.padded)
    phi = rec.shaft_angle()
    k_max = max(1, min(int(orders), int(0.45 * rec.sample_rate / max(rec.speed_hz, 1e-9))))
    cols = [np.ones_like(phi)]
    for k in range(1, k_max + 1):
        cols += [np.cos(k * phi), np.sin(k * phi)]
    basis = np.column_stack(cols)
    x = side.padded["displacement"].values
    flat = x.reshape(x.shape[0], -1)
    coef, *_ = np.linalg.lstsq(basis, flat, rcond=None)
    return (basis @ coef).reshape(x.shape), basis.shape[1]


def compare_terms(side: CompareSide, names, *, step: float | None, timing_parts, probe_input,
                  draws: int | None = None, seed: int = 0, window_names=()) -> dict:
    """{term: {(quantity, channel): u}} of a steady measured record (module docstring).

    ``step`` the converter step [m] or None; ``timing_parts`` (random std,
    systematic bound) [rad] of a window-fitted phase or None; ``probe_input`` the probe-calibration entry or
    None; ``window_names`` the quantities the window's spread applies to."""
    draws = COMPARE_DRAWS if draws is None else int(draws)
    rng = np.random.default_rng(seed)
    ref = evaluate("compare", side, None, names)
    x = side.padded["displacement"].values
    terms = {}
    xhat, n_basis = fitted_record(side)
    white_rms = np.sqrt(np.sum((x - xhat) ** 2, axis=0) / max(x.shape[0] - n_basis, 1))
    hat = evaluate("compare", _with_displacement(side, xhat), None, names)
    samples = []
    for _ in range(draws):
        noisy = xhat + rng.standard_normal(x.shape) * white_rms[None, :, :]
        if step:
            offset = rng.uniform(0.0, step, size=(1,) + x.shape[1:])
            noisy = np.round((noisy + offset) / step) * step - offset
        samples.append(evaluate("compare", _with_displacement(side, noisy), None, names))
    terms["noise"] = _rms_change(samples, hat)
    if probe_input is not None and probe_input.size > 0:
        samples = []
        for _ in range(draws):
            u = rng.uniform(1e-12, 1.0 - 1e-12, size=(1,) + x.shape[1:])
            scale = np.vectorize(lambda v: probe_input.value_at(v, 1.0))(u)
            samples.append(evaluate("compare", _with_displacement(side, x * scale), None, names))
        terms["probe"] = _rms_change(samples, ref)
    if timing_parts is not None and any(timing_parts):
        rand, bound = timing_parts
        samples = [evaluate("compare", _with_displacement(side, x, rng.normal(0.0, rand) + rng.uniform(-bound, bound)),
                            None, names) for _ in range(draws)]
        terms["keyphasor"] = _rms_change(samples, ref)
    terms["window"] = _window_spread(side, names, window_names, terms)
    return terms


#: blocks of whole revolutions the window's spread is read on (at least 2 revolutions a block)
WINDOW_BLOCKS = 8


def _window_spread(side: CompareSide, names, window_names, terms) -> dict:
    """The standard error of the block means beyond the noise and keyphasor terms (module docstring)."""
    from amb_validate.metrics._common import prepare, revolution_bounds

    try:
        b = revolution_bounds(prepare(side.exact))
    except Exception:  # noqa: BLE001  no whole revolutions: no spread to read
        return {}
    n_blocks = min(WINDOW_BLOCKS, (len(b) - 1) // 2)
    if n_blocks < 2:
        return {}
    edges = b[np.linspace(0, len(b) - 1, n_blocks + 1).round().astype(int)]
    lo = _pad_offset(side)
    values = []
    for i0, i1 in zip(edges[:-1], edges[1:]):
        exact = side.exact.isel(time=slice(int(i0), int(i1)))
        padded = side.padded.isel(time=slice(max(0, lo + int(i0) - 1), lo + int(i1) + 1))
        values.append(evaluate("compare", CompareSide(exact, padded), None, [n for n in names if n in window_names]))
    out = {}
    for key in values[0]:
        vals = np.array([v[key] for v in values], dtype=float)
        if np.count_nonzero(np.isfinite(vals)) < 2:
            continue
        se = float(np.nanstd(vals, ddof=1) / math.sqrt(np.count_nonzero(np.isfinite(vals))))
        if key[0] == "phase_1x":
            se = float(np.nanstd(np.angle(np.exp(1j * (vals - vals[0]))), ddof=1)
                       / math.sqrt(np.count_nonzero(np.isfinite(vals))))
        out[key] = _excess(se, terms.get("noise", {}).get(key), terms.get("keyphasor", {}).get(key))
    return out


# ---- a run-up ---------------------------------------------------------------------------------------------


def runup_terms(side: RunupSide, plan, names, *, point_noise: dict, mean_noise: dict, omega: np.ndarray, timing,
                probe_input, draws: int | None = None, seed: int = 0) -> dict:
    """{term: {(quantity, channel): u}} of a run-up's tracked curves (module docstring).

    ``point_noise`` {probe: (n,) std per quadrature of each point's 1X vector [m]}; ``mean_noise`` {probe: std
    of the mean over the run [m]}; ``omega`` (n,) the
    points' speeds [rad/s]; ``timing`` the record's :class:`amb_validate.speed.EdgeTiming` or None, read as a
    run-up's (:func:`runup_event_timing`)."""
    timing = runup_event_timing(timing)
    draws = CURVE_DRAWS if draws is None else int(draws)
    rng = np.random.default_rng(seed)
    ref = evaluate("runup", side, plan, names)
    n = side.speed.size
    terms = {}

    def run(perturb):
        return _rms_change([evaluate("runup", perturb(), plan, names) for _ in range(draws)], ref)

    def noisy():  # σ√(2/n) per quadrature of a vector, σ/√n of the mean over the run's n samples
        return side.replaced(vectors={p: v + point_noise[p] * (rng.standard_normal(n) + 1j * rng.standard_normal(n))
                                      for p, v in side.vectors.items()},
                             mean_position={p: v + mean_noise[p] * rng.standard_normal()
                                            for p, v in side.mean_position.items()})

    terms["noise"] = run(noisy)
    if timing is not None and (timing.random_std > 0 or timing.systematic_bound > 0):
        def late():
            common = rng.uniform(-timing.systematic_bound, timing.systematic_bound)
            return side.replaced(vectors={p: v * np.exp(-1j * omega * (rng.normal(0.0, timing.random_std, n) + common))
                                          for p, v in side.vectors.items()})
        terms["keyphasor"] = run(late)
    if probe_input is not None and probe_input.size > 0:
        def scaled():
            f = {p: probe_input.value_at(rng.uniform(1e-12, 1 - 1e-12), 1.0) for p in side.vectors}
            return side.replaced(vectors={p: v * f[p] for p, v in side.vectors.items()},
                                 mean_position={p: v * f[p] for p, v in side.mean_position.items()})
        terms["probe"] = run(scaled)
    order = np.argsort(side.time, kind="stable")
    spacing = np.zeros(n)
    if n > 1:  # the speed change over a point's revolution (of the smoothed, ramping speed)
        spacing[order] = np.abs(np.gradient(side.smooth_speed[order]))
    quantised = float(np.sqrt(np.mean((side.speed - side.smooth_speed) ** 2))) if n > 1 else 0.0

    def jittered():  # ±½ the ramp over a revolution, and the keyphasor's period quantisation about it
        return side.replaced(speed=side.speed + spacing * rng.uniform(-0.5, 0.5, n) + rng.normal(0.0, quantised, n))

    terms["speed_resolution"] = run(jittered)
    scatter = _excess_scatter(side, plan, point_noise, omega, timing)
    terms["window"] = run(lambda: side.replaced(vectors={
        p: v + scatter[p] * (rng.standard_normal(n) + 1j * rng.standard_normal(n)) for p, v in side.vectors.items()}))
    return terms


def runup_event_timing(timing):
    """A run-up's keyphasor timing, as each tracked point sees it: an event's whole scatter about the smooth
    shaft angle (:attr:`amb_validate.speed.EdgeTiming.event_std`: a step's rounding, the noise on a ramp),
    independent from point to point, and the bound of the rounding's mean over the record
    (:attr:`~amb_validate.speed.EdgeTiming.systematic_bound`, tiny where the samples per revolution keep
    changing), common to all — the split calibrate's 1X points use too."""
    if timing is None or not timing.n_events >= 2:
        return None
    from types import SimpleNamespace

    return SimpleNamespace(random_std=float(timing.event_std), systematic_bound=float(timing.systematic_bound))


def _excess_scatter(side: RunupSide, plan, point_noise, omega, timing) -> dict:
    """Per probe and point: the std per quadrature of the vectors' scatter about their smoothed curve that
    noise and keyphasor timing do not explain [m] (local, over the plan's band width)."""
    out = {}
    order = np.argsort(side.time, kind="stable")
    inverse = np.empty_like(order)
    inverse[order] = np.arange(order.size)
    rand = timing.random_std if timing is not None else 0.0
    duration = float(plan.reference_window[1] - plan.reference_window[0])
    if not (math.isfinite(duration) and duration > 0):
        return {p: np.zeros(side.speed.size) for p in side.vectors}
    for p, v in side.vectors.items():
        s, smooth = side.smoothed(p, duration)
        r = v[order] - smooth
        c = np.concatenate([[0.0], np.cumsum(0.5 * np.abs(r) ** 2)])  # per quadrature
        lo = np.searchsorted(s, s - 0.5 * duration, side="left")
        hi = np.searchsorted(s, s + 0.5 * duration, side="right")
        local = (c[hi] - c[lo]) / np.maximum(hi - lo, 1)
        explained = point_noise[p][order] ** 2 + 0.5 * (np.abs(v[order]) * omega[order] * rand) ** 2
        out[p] = np.sqrt(np.maximum(local - explained, 0.0))[inverse]
    return out


# ---- a sensitivity on measured lines -----------------------------------------------------------------------


def sensitivity_terms(side: SensitivitySide, names, *, random_error: dict, probe_input, draws: int | None = None,
                      seed: int = 0) -> dict:
    """{term: {(quantity, loop): u}} of a measured sensitivity (module docstring); ``random_error`` {loop: (n,)
    normalised random error ε of |H1| per line}."""
    draws = CURVE_DRAWS if draws is None else int(draws)
    rng = np.random.default_rng(seed)
    ref = evaluate("sensitivity", side, None, names)
    terms = {}

    def run(perturb):
        return _rms_change([evaluate("sensitivity", perturb(), None, names) for _ in range(draws)], ref)

    def noisy():
        return SensitivitySide(side.frequency, {
            k: s + np.abs(s) * np.nan_to_num(random_error[k])  # ε is the relative std of |H1| and of each quadrature
            * (rng.standard_normal(s.size) + 1j * rng.standard_normal(s.size)) for k, s in side.S.items()}, side.valid)

    terms["noise"] = run(noisy)
    if probe_input is not None and probe_input.size > 0:
        def scaled():  # e = s + d with s read (1 + δ) too large: S = 1 + (1 + δ)(S − 1)
            return SensitivitySide(side.frequency, {
                k: 1.0 + probe_input.value_at(rng.uniform(1e-12, 1 - 1e-12), 1.0) * (s - 1.0)
                for k, s in side.S.items()}, side.valid)
        terms["probe"] = run(scaled)
    terms["resolution"] = _line_resolution(side)
    return terms


def _line_resolution(side: SensitivitySide) -> dict:
    """Reading a peak on lines: Δf/√12 for its frequency, and the parabola's correction of its magnitude
    through the three lines around it (a bound, uniform: /√3)."""
    out = {}
    f = side.frequency
    for loop, s in side.S.items():
        mag = np.where(side.valid[loop], np.abs(s), np.nan)
        if not np.any(np.isfinite(mag)):
            continue
        i = int(np.nanargmax(mag))
        df = float(np.median(np.diff(f))) if f.size > 1 else math.nan
        out[("sensitivity_peak_frequency", loop)] = df / math.sqrt(12.0)
        if 0 < i < f.size - 1 and np.all(np.isfinite(mag[i - 1:i + 2])):
            a, b, c = mag[i - 1], mag[i], mag[i + 1]
            den = a - 2 * b + c
            corr = -0.125 * (c - a) ** 2 / den if den < 0 else 0.0
            out[("sensitivity_peak", loop)] = abs(float(corr)) / math.sqrt(3.0)
    return out


__all__ = ["compare_terms", "runup_terms", "sensitivity_terms", "combine", "fitted_record", "COMPARE_DRAWS",
           "CURVE_DRAWS", "WINDOW_BLOCKS"]
