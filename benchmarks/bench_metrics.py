"""Time every metric family on a 4-channel record (default 1e7 samples per channel), median of 3.

    python benchmarks/bench_metrics.py [--samples 10000000] [--repeat 3]

The record is rig-like: 51.2 kHz sampling, 3000 r/min with a slow +-1 % speed wobble (so revolutions
are unequal in length and the general ``reduceat`` path is timed), a 1X ellipse, 2X, a sub-synchronous
line and white noise.  Prints one table row per metric: median / min / max wall time [s] and the
median cost per sample and channel [ns].
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np
import xarray as xr


def rig_like_dataset(n: int, uniform: bool = False, seed: int = 1) -> xr.Dataset:
    fs, f = 51_200.0, 50.0
    t = np.arange(n) / fs
    phi = 2 * np.pi * f * t
    if not uniform:
        phi = phi + 0.01 * f / 0.7 * np.sin(2 * np.pi * 0.7 * t)  # +-1 % speed wobble
    rng = np.random.default_rng(seed)
    disp = np.empty((n, 2, 2))
    for p, scale in enumerate((1.0, 0.7)):
        disp[:, p, 0] = -4e-5 + scale * (3e-5 * np.cos(phi - 0.3) + 3e-6 * np.cos(2 * phi))
        disp[:, p, 1] = -1e-5 + scale * (1.5e-5 * np.sin(phi - 0.3) + 1e-6 * np.cos(2 * np.pi * 21.0 * t))
    disp += 2e-7 * rng.standard_normal(disp.shape)
    return xr.Dataset(
        {"displacement": (("time", "plane", "axis"), disp, {"units": "m"}), "rotor_angle": ("time", phi)},
        coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
        attrs={"sample_rate": fs, "speed_rpm": 60 * f, "kind": "simulated"},
    )


def cases(m, ds):
    return [
        ("ptp", "peak_to_peak", lambda: m.peak_to_peak(ds)),
        ("ptp", "peak_to_peak_robust (q=1e-3)", lambda: m.peak_to_peak_robust(ds)),
        ("ptp", "peak_to_peak_per_revolution", lambda: m.peak_to_peak_per_revolution(ds)),
        ("ptp", "peak_to_peak_per_revolution_robust", lambda: m.peak_to_peak_per_revolution_robust(ds)),
        ("ptp", "smax (no diameter)", lambda: m.smax(ds, diameter=False)),
        ("ptp", "smax (with hull diameter)", lambda: m.smax(ds)),
        ("ptp", "smax_robust", lambda: m.smax_robust(ds)),
        ("orbit", "mean_position", lambda: m.mean_position(ds)),
        ("orbit", "orbit_bounds", lambda: m.orbit_bounds(ds)),
        ("orbit", "ellipse_1x", lambda: m.ellipse_1x(ds)),
        ("orbit", "orbit_1x", lambda: m.orbit_1x(ds)),
        ("orbit", "orbit_per_revolution", lambda: m.orbit_per_revolution(ds)),
        ("spectra", "amplitude_spectrum (hann)", lambda: m.amplitude_spectrum(ds)),
        ("spectra", "psd (welch)", lambda: m.psd(ds)),
        ("spectra", "order_amplitudes (1,2,3)", lambda: m.order_amplitudes(ds)),
        ("spectra", "full_spectrum", lambda: m.full_spectrum(ds)),
        ("spectra", "subsynchronous_rms", lambda: m.subsynchronous_rms(ds)),
        ("spectra", "broadband_rms", lambda: m.broadband_rms(ds)),
        ("summary", "summary", lambda: m.summary(ds)),
    ]


def uniform_cases(m, ds):
    return [
        ("ptp", "peak_to_peak_per_revolution [uniform]", lambda: m.peak_to_peak_per_revolution(ds)),
        ("ptp", "peak_to_peak_per_revolution_robust [uniform]", lambda: m.peak_to_peak_per_revolution_robust(ds)),
        ("orbit", "orbit_per_revolution [uniform]", lambda: m.orbit_per_revolution(ds)),
    ]


def time_cases(case_list, repeat):
    rows = []
    for family, name, func in case_list:
        times = []
        for _ in range(repeat):
            start = time.perf_counter()
            func()
            times.append(time.perf_counter() - start)
        rows.append((family, name, statistics.median(times), min(times), max(times)))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=10_000_000, help="samples per channel")
    ap.add_argument("--repeat", type=int, default=3, help="runs per metric (median reported)")
    args = ap.parse_args(argv)

    import amb_validate.metrics as m

    t0 = time.perf_counter()
    ds = rig_like_dataset(args.samples)
    print(f"built a 4-channel dataset of {args.samples:,} samples in {time.perf_counter() - t0:.1f} s")
    m.peak_to_peak(ds.isel(time=slice(0, 5000)))  # imports and first-call costs out of the timings
    rows = time_cases(cases(m, ds), args.repeat)
    del ds  # one record in memory at a time (1e7 x 4 float64 = 320 MB, plus temporaries)
    rows += time_cases(uniform_cases(m, rig_like_dataset(args.samples, uniform=True)), args.repeat)

    per = 4 * args.samples
    print(f"\n{'family':8s} {'metric':44s} {'median s':>9s} {'min s':>7s} {'max s':>7s} {'ns/sample':>10s}")
    print("-" * 90)
    for family, name, med, lo, hi in rows:
        print(f"{family:8s} {name:44s} {med:9.3f} {lo:7.3f} {hi:7.3f} {1e9 * med / per:10.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
