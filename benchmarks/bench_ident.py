"""Benchmark of ``identify``: 0.1 s of 4-channel data at 20 kS/s (2 000 filter steps).

Run:  python benchmarks/bench_ident.py          (all cases; --quick leaves out the slow ones)

Measured in one run, side by side, on emulated recordings (12 000 r/min, unbalance 1.4x at 40°):
1. unbalance alone, unscented filter on the time-domain PID model with the nonlinear magnet (no blocks,
   45 sigma points), one thread (one core);  and the exact linear KF (pid law) for reference;
2. unbalance alone with the 8 pinned blocks in the model (109 sigma points, stiff contacts), one thread;
3. unbalance plus contact stiffness with pinned blocks (where K_s is NOT observable: the cost only), on a
   10 ms window, extrapolated to 2 000 steps;
4. unbalance plus contact stiffness where the model finds it observable (blocks released at the hole
   centres at the start, 1 MS/s, rtol 1e-10 needed for a converged sensitivity): the joint filter (111
   sigma points, forced: ``identify`` itself refuses it, see docs/identification.md) on the first 2 ms =
   2 000 steps;
5. the same unbalance filter as 1. with a pure-Python propagation (each sigma point integrated by scipy's
   RK45 on the numpy reference model, as filterpy's per-sigma-point ``fx`` would), on a short window,
   against the kernel propagation on the same window: the speed-up is the ratio of the two, same run.

Reported: wall time, filter steps per second, sigma-point propagations per second (one propagation =
one sigma point advanced by one sample interval).  Kernels are warmed up (compiled/cached) first.
Goals (issue 8): 1. under 10 s on one core; 4. under 60 s.  Extrapolated figures are labelled as such.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from amb_validate import emulator
from amb_validate.calibration import load_rig, to_displacement
from amb_validate.ident import identify
from amb_validate.model.params import load_params


def truth():
    p = load_params()
    return p.replace(rotor__unbalance_eccentricity=1.4 * p.rotor.unbalance_eccentricity,
                     rotor__unbalance_phase=math.radians(40.0))


def record(blocks=False, seed=0):
    path = Path(tempfile.mkdtemp()) / "rig.toml"
    emulator.write_rig_file(path)
    raw = emulator.emulate(truth(), t_end=0.1, blocks=blocks, seed=seed, settle=0.3)
    return to_displacement(raw, load_rig(path), warn=False)


def line(label, r, wall=None):
    t = r.info["timing"]
    wall = t["wall_time"] if wall is None else wall
    steps, props = t["steps"], t["propagations"]
    e = r.estimates["unbalance_eccentricity"]
    extra = ""
    if "contact_stiffness" in r.estimates:
        k = r.estimates["contact_stiffness"]
        extra = f"; K_s {k.value:.3g}" if k.value else "; K_s not identifiable"
    return (f"| {label} | {r.info['filter'].get('sigma_points', 0)} | {steps} | {wall:.2f} | {steps / wall:,.0f} | "
            f"{props / wall:,.0f} | {e.value * 1e6:.4f} ± {e.std * 1e6:.2g} µm{extra} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="only cases 1 and 4")
    ap.add_argument("--goals", action="store_true", help="only the issue-17 goals (cases G1-G3)")
    ap.add_argument("--long-seconds", type=float, default=10.0, help="record length of case G2/G3 [s]")
    ap.add_argument("--python-window", type=float, default=0.0101, help="window of case 5 [s]")
    ap.add_argument("--observable-window", type=float, default=2e-3, help="window of case 4 [s]")
    args = ap.parse_args(argv)
    if args.goals:
        return goals(args.long_seconds)
    warnings.simplefilter("ignore")
    nl = load_params(options={"amb_force_law": "pid_nonlinear"})
    ds = record()
    identify(ds, nl, blocks=False, window=(0.0, 0.0101), baseline=False)  # warm-up: load the kernels
    print("| case | sigma points | filter steps | wall [s] | steps/s | propagations/s | e_r |")
    print("|---|---|---|---|---|---|---|")
    r = identify(ds, nl, blocks=False, baseline=False, n_threads=1)
    print(line("1. unbalance, UKF, pid_nonlinear, no blocks, 1 thread", r), flush=True)
    r_lin = identify(ds, load_params(options={"amb_force_law": "pid"}), blocks=False, baseline=False)
    print(line("1'. unbalance, exact linear KF (pid law), no blocks", r_lin), flush=True)
    if not args.quick:
        dsb = record(blocks=True)
        identify(dsb, nl, blocks=True, window=(0.0, 0.0101), baseline=False, n_threads=1, block_model="states")
        r = identify(dsb, nl, blocks=True, baseline=False, n_threads=1, block_model="states")
        print(line("2. unbalance, UKF, pid_nonlinear, 8 pinned blocks as 32 states, 1 thread", r), flush=True)
        r = identify(dsb, nl, blocks=True, baseline=False, n_threads=1)
        print(line("2'. the same record, default: pinned blocks as added mass (45 sigma points)", r), flush=True)
        r = identify(dsb, nl, blocks=True, baseline=False, n_threads=1, window=(0.0, 0.0101),
                     estimate="unbalance,contact_stiffness")
        print(line("3. unbalance + K_s, pinned blocks (K_s not observable), 10 ms window, 1 thread", r), flush=True)
        print(extrapolated(r), flush=True)
        r = observable_case(args.observable_window)
        print(line(f"4. unbalance + K_s (joint UKF), blocks released at start, 1 MS/s, first "
                   f"{args.observable_window * 1e3:g} ms, rtol 1e-10, numba threads", r), flush=True)
        print(extrapolated(r), flush=True)

    w = (0.0, args.python_window)
    kernel_walls = []
    for _ in range(3):
        rk = identify(ds, nl, blocks=False, window=w, baseline=False, n_threads=1)
        kernel_walls.append(rk.info["timing"]["wall_time"])
    wk = statistics.median(kernel_walls)
    rp = identify(ds, nl, blocks=False, window=w, baseline=False, propagation="python")
    wp = rp.info["timing"]["wall_time"]
    print(line(f"5a. same filter as 1, kernels, {w[1] * 1e3:g} ms window (median of 3)", rk, wk))
    print(line(f"5b. same filter as 1, pure-Python propagation, {w[1] * 1e3:g} ms window", rp, wp))
    dmean = float(np.max(np.abs(rp.parameter_mean - rk.parameter_mean) / np.sqrt(np.diag(rk.parameter_cov))))
    print(f"\nspeed-up of the batch kernels over the pure-Python propagation of the same filter: {wp / wk:.0f}x "
          f"(same window, same run; the two estimates differ by {dmean:.2g} posterior std)")
    return 0


def extrapolated(r, steps=2000):
    t = r.info["timing"]
    per_step = t["wall_time"] / t["steps"]
    return (f"|   ↳ {per_step * 1e3:.3g} ms per filter step: {steps} steps (0.1 s at 20 kS/s) would take about "
            f"{per_step * steps:.0f} s (extrapolated, not run) | | | | | | |")


def observable_case(window):
    sys.path.insert(0, str(Path(__file__).parent))
    from study_contact_stiffness import CENTRED, _calibrated

    p = load_params(options={"amb_force_law": "pid_nonlinear", **CENTRED})
    pk = p.replace(blocks__contact_stiffness=2.0 * p.blocks.contact_stiffness)
    raw = emulator.emulate(pk, t_end=window, sample_rate=1e6, settle=0.0, seed=11, options=dict(CENTRED))
    ds = _calibrated(raw, 1e6, 0.0, p.speed)
    # the joint filter itself (the record-level check would say "not yet" over so short a window)
    return identify(ds, p, estimate="unbalance,contact_stiffness", blocks=True, start="model", rtol=1e-10,
                    atol=1e-14, n_threads=None, baseline=False, stiffness_check=False)


def goals(long_seconds=10.0):
    """Issue 17's goals, each the wall time of what a user runs (record loading included), with the peak
    resident memory after it:
    G1. ``identify`` with no options on the bundled data/recordings/rig12k_blocks.tdms (8 pinned blocks,
        pid_nonlinear from its provenance, 0.4 s at 20 kS/s): goal <= 5 s;
    G2. a ``long_seconds`` s, 4-channel, 25.6 kS/s record (closed form of eq. 5, tests/closed_form_records.py:
        the exact linear KF): goal <= 60 s for 10 s;
    G3. the same length through the unscented filter (pid_nonlinear): the cost where the law is nonlinear,
        timed on 0.5 s and extrapolated (labelled)."""
    import resource

    from amb_validate.records import load_record

    root = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(root / "tests"))
    from closed_form_records import params as cf_params
    from closed_form_records import record as cf_record

    def rss():
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0

    identify(load_record(root / "data/recordings/rig12k_noblocks.tdms"), window=(0.0, 0.02), baseline=False)  # warm-up
    t, c = time.perf_counter(), time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = identify(load_record(root / "data/recordings/rig12k_blocks.tdms"))
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    print(f"G1 rig12k_blocks.tdms, defaults: {wall:.2f} s wall, {cpu:.2f} s CPU (goal <= 5 s); {r.info['filter_name']}; "
          f"{r.info['blocks_model']}; e_r {r.value('unbalance_eccentricity') * 1e6:.5g} µm; peak RSS {rss():.0f} MB")
    folder = Path(tempfile.mkdtemp())
    t = time.perf_counter()
    ds, _truth = cf_record(3, folder, rpm=12000.0, sample_rate=25600.0, duration=long_seconds, angles_deg=(45.0, 135.0),
                           rise_samples=3.0)
    t_make = time.perf_counter() - t
    t, c = time.perf_counter(), time.process_time()
    r = identify(ds, cf_params(), blocks=False)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    print(f"G2 {long_seconds:g} s, 4 channels, 25.6 kS/s ({ds.sizes['time']} samples; made in {t_make:.1f} s): "
          f"{wall:.2f} s wall, {cpu:.2f} s CPU (goal <= 60 s for 10 s); {r.info['method']}; history rows {r.time.size}; "
          f"peak RSS {rss():.0f} MB")
    ds_nl = ds  # the same record (eq. 5 motion) through the nonlinear law: the cost, not the accuracy
    t, c = time.perf_counter(), time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = identify(ds_nl, cf_params(), blocks=False, options={"amb_force_law": "pid_nonlinear"},
                     method="linearised")
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    print(f"G2b the same {long_seconds:g} s record through pid_nonlinear, method='linearised' (tangent KF + "
          f"describing-function correction): {wall:.2f} s wall, {cpu:.2f} s CPU; peak RSS {rss():.0f} MB")
    short = 0.5
    ds_short = ds.sel(time=slice(0.0, short))
    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = identify(ds_short, cf_params(), blocks=False, options={"amb_force_law": "pid_nonlinear"}, baseline=False)
    wall = time.perf_counter() - t
    print(f"G3 unscented filter (pid_nonlinear), {short:g} s of the same record: {wall:.2f} s wall -> "
          f"EXTRAPOLATED {wall * long_seconds / short:.0f} s for {long_seconds:g} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
