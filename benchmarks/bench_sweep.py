"""Benchmark of sweeps: 1 against 2 dask workers, task size, scheduler overhead, and the whole speed map.

Run:  python benchmarks/bench_sweep.py            (prints markdown tables; ~5 min on 2 idle cores)
      python benchmarks/bench_sweep.py --quick    (a smoke run: 8 speeds, 30 ms runs)

What it measures, in one run, side by side:
1. Machine load (``os.getloadavg``) before and after: the machine is shared, so every figure is as
   loaded as that says.
2. The speed map of the paper geometry with default options — 40 speeds from 2 000 to 30 000 r/min,
   0.1 s each, with and without blocks (80 simulations) — on a LocalCluster of 1 worker and one of 2
   workers (both started and warmed up first; one thread per worker, NUMBA_NUM_THREADS=1), the two
   sweeps alternated ``--repeat`` times so that both see the same background load: wall time, points
   per second, medians, and the ratio 2-worker/1-worker throughput (of the medians, and per pair).
   With each sweep, the CPU seconds the workers got (psutil): on a shared machine the CPU share
   (worker CPU / wall) says how many cores the sweep really had, which bounds the ratio.
3. Task size at 2 workers: 1, 2, 4 and 8 points per task on the same map (one sweep each).
4. Scheduler overhead per task: 2 000 no-op tasks through the 2-worker cluster.
5. Start-up: starting a LocalCluster of 2 workers and warming them up (numba kernels loaded from the
   cache, metrics imported), and the speed map as a user runs it from nothing
   (``run_sweep(spec, engine="dask", workers=2)``: cluster start included).
6. Per-point cost: one ``simulate`` call (12 000 r/min, 0.1 s, with blocks; and without) in this
   process, the 80 simulations of the map as a plain loop of ``simulate`` calls, and the serial engine
   on the same map (simulations + metrics + result assembly), against the 2-worker wall time per point.
"""

from __future__ import annotations

import argparse
import logging
import os
import statistics
import time

import numpy as np


def load() -> str:
    a, b, c = os.getloadavg()
    return f"{a:.2f} / {b:.2f} / {c:.2f} (1 / 5 / 15 min), {os.cpu_count()} cores"


def start_cluster(n_workers):
    import dask
    from distributed import Client, LocalCluster

    from amb_validate.model.params import load_params
    from amb_validate.sweep import _warm_up

    t0 = time.perf_counter()
    with dask.config.set({"distributed.nanny.pre-spawn-environ.NUMBA_NUM_THREADS": 1}):
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR)
    client = Client(cluster)
    t1 = time.perf_counter()
    client.run(_warm_up, load_params())
    t2 = time.perf_counter()
    return cluster, client, t1 - t0, t2 - t1


def _cpu_seconds():
    import psutil

    t = psutil.Process().cpu_times()
    return t.user + t.system


def timed_sweep(spec, **kw):
    """Wall time of a sweep, and the CPU seconds its workers got (psutil, summed over the workers): on a
    shared machine the CPU share (worker CPU / wall) says how many cores the sweep actually had."""
    from amb_validate.sweep import run_sweep

    import contextlib

    from distributed import get_task_stream

    client = kw.get("client")
    cpu0 = sum(client.run(_cpu_seconds).values()) if client is not None else None
    own0 = time.process_time()
    with (get_task_stream(client=client) if client is not None else contextlib.nullcontext()) as stream:
        t0 = time.perf_counter()
        res = run_sweep(spec, progress=False, **kw)
        wall = time.perf_counter() - t0
    own = time.process_time() - own0
    cpu = sum(client.run(_cpu_seconds).values()) - cpu0 if client is not None else own
    assert res.stats["computed"] == spec.n_points and res.stats["failed"] == 0, res.stats
    # seconds the workers spent inside our tasks (wall clock in the worker): compared with
    # n_workers x wall it says whether the workers were fed; compared with their CPU seconds, whether
    # they got a core while computing
    busy = sum(ss["stop"] - ss["start"] for rec in (stream.data if stream is not None else [])
               if str(rec["key"]).startswith("amb-sweep") for ss in rec["startstops"] if ss["action"] == "compute")
    res.stats.update(bench_worker_cpu=cpu, bench_client_cpu=own, bench_busy=busy)
    return wall, res


def scheduler_overhead(client, n=2000):
    t0 = time.perf_counter()
    futures = client.map(_noop, range(n), pure=False)
    client.gather(futures)
    return (time.perf_counter() - t0) / n


def _noop(x):
    return x


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="8 speeds, 30 ms runs (smoke test)")
    ap.add_argument("--repeat", type=int, default=3, help="alternated 1-/2-worker sweeps (default 3)")
    args = ap.parse_args()

    from amb_validate.model.params import load_params
    from amb_validate.sim import simulate
    from amb_validate.sweep import SweepSpec, choose_points_per_task, run_sweep

    n_speeds, t_end = (8, 0.03) if args.quick else (40, 0.1)
    spec = SweepSpec(grid={"rpm": f"2000:30000:{n_speeds}"}, t_end=t_end,
                     **({"paper_window": (0.0, t_end), "steady_window": (0.01, t_end)} if args.quick else {}))
    n = spec.n_points
    print(f"# bench_sweep: {n} speeds 2000-30000 r/min, {t_end:g} s, with and without blocks ({2 * n} runs)\n")
    print(f"load before: {load()}\n")

    # 5. start-up, then keep both clusters for the side-by-side runs
    c1, cl1, start1, warm1 = start_cluster(1)
    c2, cl2, start2, warm2 = start_cluster(2)
    ppt = choose_points_per_task(n, 2)
    rows, cpu_rows = [], []
    for _ in range(args.repeat):
        w1, r1 = timed_sweep(spec, client=cl1, points_per_task=ppt)
        w2, r2 = timed_sweep(spec, client=cl2, points_per_task=ppt)
        rows.append((w1, w2))
        cpu_rows.append((r1.stats, r2.stats))
    same = all(np.array_equal(r1.to_dataset()[v].values, r2.to_dataset()[v].values, equal_nan=True)
               for v in ("ptp_paper", "ptp_steady", "reduction_ptp_paper", "steps"))
    med1 = statistics.median(w for w, _ in rows)
    med2 = statistics.median(w for _, w in rows)
    print("## 1 against 2 workers (alternated, same map, points per task "
          f"{ppt} = choose_points_per_task({n}, 2))\n")
    print("| run | 1 worker wall [s] | points/s | 2 workers wall [s] | points/s | ratio |")
    print("|---|---|---|---|---|---|")
    for k, (w1, w2) in enumerate(rows):
        print(f"| {k + 1} | {w1:.2f} | {n / w1:.2f} | {w2:.2f} | {n / w2:.2f} | {w1 / w2:.2f} |")
    print(f"| **median** | **{med1:.2f}** | **{n / med1:.2f}** | **{med2:.2f}** | **{n / med2:.2f}** | "
          f"**{med1 / med2:.2f}** |")
    print(f"\nsame numbers on 1 and 2 workers: {same}\n")
    print("Where the time went (1 worker | 2 workers): *fed* = seconds the workers spent in tasks / "
          "(workers x wall), i.e. whether the scheduler kept them busy; *CPU* = cores the workers got "
          "(psutil CPU seconds / wall); *CPU in task* = CPU seconds / seconds in tasks, i.e. whether a "
          "computing worker had a core to itself on this shared machine.\n")
    print("| run | fed 1w | CPU 1w [cores] | CPU in task 1w | fed 2w | CPU 2w [cores] | CPU in task 2w | "
          "CPU/point 1w / 2w [s] | client CPU 1w / 2w [s] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for k, ((w1, w2), (s1, s2)) in enumerate(zip(rows, cpu_rows)):
        cpu1, cpu2 = s1["bench_worker_cpu"], s2["bench_worker_cpu"]
        b1, b2 = s1["bench_busy"], s2["bench_busy"]
        print(f"| {k + 1} | {b1 / w1:.2f} | {cpu1 / w1:.2f} | {cpu1 / b1:.2f} | {b2 / (2 * w2):.2f} | {cpu2 / w2:.2f} | "
              f"{cpu2 / b2:.2f} | {cpu1 / n:.3f} / {cpu2 / n:.3f} | {s1['bench_client_cpu']:.2f} / "
              f"{s2['bench_client_cpu']:.2f} |")
    print()

    # 3. task size
    print("## task size, 2 workers\n")
    print("| points per task | tasks | wall [s] | points/s | worker CPU share [cores] |")
    print("|---|---|---|---|---|")
    for size in (1, 2, 4, 8):
        w, r = timed_sweep(spec, client=cl2, points_per_task=size)
        print(f"| {size} | {-(-n // size)} | {w:.2f} | {n / w:.2f} | {r.stats['bench_worker_cpu'] / w:.2f} |")

    # 4. scheduler overhead
    per_task = scheduler_overhead(cl2)
    print(f"\n## scheduler overhead\n\n{1e3 * per_task:.2f} ms per no-op task (2 000 tasks, 2 workers, "
          "client and scheduler in this process)\n")
    for c in (cl1, cl2, c1, c2):
        c.close()

    # 5. start-up and the speed map from nothing
    cold, res_cold = timed_sweep(spec, engine="dask", workers=2)
    print("## start-up\n")
    print(f"- LocalCluster start: {start1:.2f} s (1 worker), {start2:.2f} s (2 workers)")
    print(f"- warm-up (kernels from the numba cache, metrics imported): {warm1:.2f} s (1 worker), "
          f"{warm2:.2f} s (2 workers, in parallel)")
    print(f"- the speed map from nothing, `run_sweep(spec, engine='dask', workers=2)`: {cold:.2f} s wall, of "
          f"which {res_cold.stats['startup']:.2f} s cluster start and warm-up\n")

    # 6. per-point cost
    params = load_params()
    simulate(params, t_end=0.002)  # kernels loaded
    one = {}
    for blocks in (True, False):
        ts = []
        for _ in range(3):
            t0 = time.perf_counter()
            simulate(params, rpm=12000.0, t_end=t_end, blocks=blocks)
            ts.append(time.perf_counter() - t0)
        one[blocks] = statistics.median(ts)
    t0 = time.perf_counter()
    sim_total = 0.0
    for rpm in spec.grid["rpm"]:
        for blocks in (True, False):
            sim_total += simulate(params, rpm=rpm, t_end=t_end, blocks=blocks).stats["wall_time"]
    loop = time.perf_counter() - t0
    serial, _ = timed_sweep(spec, engine="serial")
    print("## per-point cost (a point = one speed, with and without blocks)\n")
    print("| what | seconds | per point [s] |")
    print("|---|---|---|")
    print(f"| one simulate, 12 000 r/min, with blocks | {one[True]:.3f} | |")
    print(f"| one simulate, 12 000 r/min, without blocks | {one[False]:.4f} | |")
    print(f"| the map's {2 * n} simulate calls in a loop (kernel time {sim_total:.2f} s) | {loop:.2f} | {loop / n:.3f} |")
    print(f"| serial engine (simulations + metrics + Dataset) | {serial:.2f} | {serial / n:.3f} |")
    print(f"| 1 worker (median above) | {med1:.2f} | {med1 / n:.3f} |")
    print(f"| 2 workers (median above) | {med2:.2f} | {med2 / n:.3f} |")
    print(f"\nper point on 2 workers against one simulate with blocks at 12 000 r/min: "
          f"{med2 / n / one[True]:.2f}x\n")
    print(f"load after: {load()}")


if __name__ == "__main__":
    main()
