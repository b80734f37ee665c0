"""Benchmark of the validation budget (issue 24): what the default budget of a 0.1 s compare costs.

Run:  python benchmarks/bench_validation.py             (the goal: exit 1 when the budget exceeds 10 s)
      python benchmarks/bench_validation.py --tiny      (a smoke run: 4 members, 4 draws)
      python benchmarks/bench_validation.py --repeat 5 --runup

What it measures, in one run, side by side (the machine load before and after: a shared machine's
figures are as loaded as that says):
1. ``compare --sim`` of the bundled rig12k recordings over a 0.1 s window (0.02-0.12 s, 2 000 samples at
   20 kHz; with and without blocks), without the budget (``validation=False``) and with the default one
   (32 members, serial): the wall time of each, the budget's own cost and its parts (u_num: the tighter
   tolerance and the longer run-in; u_input: the ensemble; u_D: the Monte Carlo on the record), and the
   ratio with / without.  Goal: the budget of a 0.1 s compare costs at most 10 s (``--goal``).
2. The ensemble's members one by one (``CompareMember.evaluate``) against on the batch kernels
   (``evaluate_many``, one thread per member): what running the members together buys on this machine.
3. With ``--runup``: the default budget of the bundled run-up (2 s at 25 kHz, 32 members).

The first call loads (or compiles) the numba kernels; it is run once before anything is timed.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "data" / "recordings"
WINDOW = (0.02, 0.12)


def load() -> str:
    a, b, c = os.getloadavg()
    return f"{a:.2f} / {b:.2f} / {c:.2f} (1 / 5 / 15 min), {os.cpu_count()} cores"


def compare_times(path, validation, repeat):
    from amb_validate.compare import compare_files

    walls, budgets = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        cmp = compare_files(path, simulate=True, window=WINDOW, progress=False, validation=validation)
        walls.append(time.perf_counter() - t0)
        budgets.append(cmp.validation)
    return walls, budgets


def member_times(path, members):
    """Members one by one against on the batch kernels [s]."""
    import numpy as np

    from amb_validate.compare import compare_files
    from amb_validate.records import load_record, matched_model
    from amb_validate.vv.compare import CompareMember, _batch_settings, record_template

    record = load_record(path)
    cmp = compare_files(record, simulate=True, window=WINDOW, progress=False, validation=False)
    model, blocks, _ = matched_model(record, None, None, None, [])
    exact, padded = cmp.aligned["simulated"], cmp.padded["simulated"]
    t = padded["time"].values
    span = (float(exact["time"].values[0]), float(exact["time"].values[-1]))
    i0 = int(np.searchsorted(t, span[0] - 1e-9))
    settings = CompareMember(template=record_template(record), blocks=blocks, window=WINDOW, rpm=None, run_in=1.0,
                             span=span, pads=(i0, padded.sizes["time"] - i0 - exact.sizes["time"]),
                             names=("mean_position", "ellipse_ratio", "amplitude_1x", "phase_1x", "ptp"),
                             rtol=1e-6, atol=1e-10)
    params = [model.replace(amb__kp=model.amb.kp * (1 + 0.002 * i)) for i in range(members)]
    t0 = time.perf_counter()
    for p in params:
        settings.evaluate(p)
    single = time.perf_counter() - t0
    settings.batch = _batch_settings(record, WINDOW, None, 1.0)
    t0 = time.perf_counter()
    settings.evaluate_many(model, params)
    return single, time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--tiny", action="store_true", help="4 members, 4 draws: does it run")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--goal", type=float, default=10.0, help="most seconds the default budget may cost")
    ap.add_argument("--runup", action="store_true", help="also the bundled run-up's budget")
    args = ap.parse_args(argv)
    import amb_validate.vv.measurement as measurement

    members = 4 if args.tiny else 32
    repeat = 1 if args.tiny else args.repeat
    if args.tiny:
        measurement.COMPARE_DRAWS = measurement.CURVE_DRAWS = 4
    validation = {"members": members}
    print(f"load before: {load()}")
    compare_times(DATA / "rig12k_noblocks.tdms", validation, 1)  # kernels loaded or compiled, imports done
    rows = []
    worst = 0.0
    for name in ("rig12k_noblocks", "rig12k_blocks"):
        path = DATA / f"{name}.tdms"
        plain, _ = compare_times(path, False, repeat)
        full, budgets = compare_times(path, validation, repeat)
        costs = [b.costs for b in budgets]
        total = statistics.median(c["total"] for c in costs)
        worst = max(worst, max(c["total"] for c in costs))
        parts = {k: statistics.median(c.get(k, 0.0) for c in costs) for k in ("u_num", "u_input", "u_D")}
        rows.append((name, statistics.median(plain), statistics.median(full), total, parts,
                     budgets[0].counts()))
    print(f"\n## Budget of a 0.1 s compare (window {WINDOW[0]}-{WINDOW[1]} s, {members} members, serial, median of "
          f"{repeat})\n")
    print("| recording | compare without [s] | with the budget [s] | budget [s] | u_num | u_input | u_D | ratio | verdicts |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, plain, full, total, parts, counts in rows:
        print(f"| {name} | {plain:.2f} | {full:.2f} | {total:.2f} | {parts['u_num']:.2f} | {parts['u_input']:.2f} | "
              f"{parts['u_D']:.2f} | {full / plain:.1f} | {counts['consistent']} consistent, "
              f"{counts['model error']} model error |")
    single, batch = member_times(DATA / "rig12k_blocks.tdms", members)
    print(f"\n## Members: {members} one by one {single:.2f} s, on the batch kernels {batch:.2f} s "
          f"(ratio {single / batch:.2f}; {os.cpu_count()} cores)")
    if args.runup:
        from amb_validate.runup import runup_files

        t0 = time.perf_counter()
        report = runup_files(DATA / "runup_2k_20k_noblocks.tdms", simulate=True, waterfall_lines=0, progress=False,
                             validation=validation)
        print(f"\n## Run-up budget (bundled 2 s run-up, {members} members): {report.validation.costs['total']:.2f} s "
              f"of {time.perf_counter() - t0:.2f} s; {report.validation.counts()}")
    print(f"\nload after: {load()}")
    ok = worst <= args.goal
    print(f"goal: the budget of a 0.1 s compare <= {args.goal:g} s: {'met' if ok else 'NOT met'} "
          f"(worst {worst:.2f} s)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
