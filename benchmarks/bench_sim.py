"""Benchmark of the simulator on the paper scenario (12 000 r/min, 0.1 s, 8 blocks).

Run:  /work/venv/bin/python benchmarks/bench_sim.py            (prints markdown tables)

What it measures, in one run, side by side:
1. ``simulate`` after warm-up (median of ``--repeat-scenarios``) with blocks (the hybrid default and the
   Hertz reference, ``block_model``) and without, for both hole readings
   (holes rotating: blocks pressed at ~3000 g; not rotating: blocks rattling under gravity): wall time,
   steps, rejected steps, RHS evaluations, impacts, and the error of left x against a tight run
   (rtol 1e-10, atol 1e-14).  Also the left-x peak-to-peak (second half of the run) with/without blocks,
   for information only (the paper's 30–35 % reduction is NOT checked here).
2. The same model through ``scipy.integrate.solve_ivp(DOP853)`` with the pure-Python right-hand side
   ``amb_validate.model.reference.reference_rhs``, at the same or better accuracy (tolerances tightened
   ×10 from ours until its left-x error against the tight run is no larger than ours), on a short window
   (solve_ivp on 0.1 s would take minutes): measured side by side on that window, and scaled linearly to
   0.1 s (stated as scaled).
3. Start-up (issue 13's goal: cold <= 4 s or <= 3x warm): ``amb-validate simulate --t-end 0.002`` in fresh
   processes with an empty NUMBA_CACHE_DIR (compiles) and with the cache that run filled (loads), wall and
   CPU time, medians and their ratio; where a cold process spends its time; how many specialisations each
   kernel holds after simulate + simulate_batch + advance_states (``--startup-only``: sections 3 and 4);
   the floor under any JIT integrator of this model (compiling the right-hand side alone); and, with
   ``--compile-profile`` only, where a cold compile's CPU time goes, by kernel and by numba stage.
4. ``simulate_batch`` of 8 parameter sets (threads taking the next run) against 8 sequential ``simulate``
   calls (goal >= 1.7x on 2 CPUs), with the members' costs and the speed-up bounds they allow.
5. Variable speed: the paper scenario through a ramp 10 000 -> 14 000 r/min and through a measured-like
   profile (one knot per revolution), against the constant 12 000 r/min, side by side.
6. The cost of the touchdown check (``--touchdown-only`` runs just this part): the same compiled kernel
   with the check on (the parameter file's backup clearance) and off (clearance 0 switches it off),
   interleaved, median of ``--repeat`` runs each, on the two block scenarios.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.integrate import solve_ivp

from amb_validate.model.contact import initial_state
from amb_validate.model.params import load_params
from amb_validate.model.reference import reference_rhs
from amb_validate.sim import simulate, simulate_batch, tolerance_vectors

TIGHT = {"rtol": 1e-10, "atol": 1e-14}


def median_time(fn, repeat=3):
    times, result = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), result


def left_x(result):
    return result.displacement[:, 0, 0]


#: (blocks, block_model) of the scenario rows: the hybrid default, the Hertz reference, no blocks
VARIANTS = ((True, "hybrid"), (True, "hertz"), (False, "hybrid"))


def scenario_rows(t_end, repeat=3):
    rows, ptp = [], {}
    for rotate in (True, False):
        for blocks, model in VARIANTS:
            params = load_params(options={"holes_rotate": rotate, "block_model": model})
            simulate(params, t_end=0.002, blocks=blocks)  # warm-up (loads the cached kernels)
            wall, r = median_time(lambda: simulate(params, t_end=t_end, blocks=blocks), repeat)
            # the error of every variant against the tight Hertz run (the reference model)
            tight = simulate(params.replace(options=params.options.replace(block_model="hertz")), t_end=t_end,
                             blocks=blocks, **TIGHT)
            err = np.max(np.abs(left_x(r) - left_x(tight)))
            early = r.time <= 0.01
            err_early = np.max(np.abs(left_x(r)[early] - left_x(tight)[early]))
            steady = r.time >= 0.5 * t_end
            p2p = float(np.ptp(left_x(r)[steady]))
            ptp[(rotate, blocks, model)] = p2p
            rows.append({"rotate": rotate, "blocks": blocks, "model": model if blocks else "-", "wall": wall,
                         "steps": r.stats["steps"],
                         "rejected": r.stats["rejected_steps"], "nfev": r.stats["rhs_evaluations"],
                         "impacts": r.stats["impacts"], "err": err, "err_early": err_early, "ptp": p2p})
    return rows, ptp


def scipy_comparison(window):
    rows = []
    for rotate in (True, False):
        params = load_params(options={"holes_rotate": rotate})
        omega = params.speed
        t_eval = np.arange(int(round(window * 50000)) + 1) / 50000.0
        ours_wall, ours = median_time(lambda: simulate(params, t_out=t_eval))
        tight = simulate(params, t_out=t_eval, **TIGHT)
        err_ours = np.max(np.abs(left_x(ours) - left_x(tight)))
        y0 = initial_state(params, omega=omega)
        chosen = None
        rtol, atol = 1e-6, 1e-10
        for _ in range(4):
            rv, av = tolerance_vectors(params, omega=omega, blocks=True, rtol=rtol, atol=atol)
            # solve_ivp takes one rtol: ours is rtol with a zero relative part for the blocks; giving
            # DOP853 rtol everywhere is at least as strict, so its accuracy is not handicapped
            t0 = time.perf_counter()
            sol = solve_ivp(lambda t, y: reference_rhs(t, y, params, omega=omega), (0.0, t_eval[-1]), y0,
                            method="DOP853", t_eval=t_eval, rtol=rtol, atol=av)
            wall = time.perf_counter() - t0
            xc = sol.y[0] - params.rotor.sensor_half_span * sol.y[3]
            err = np.max(np.abs(xc - left_x(tight)))
            chosen = {"rtol": rtol, "wall": wall, "nfev": sol.nfev, "err": err}
            if err <= err_ours:
                break
            rtol, atol = rtol / 10, atol / 10
        full = simulate(params)  # 0.1 s
        full_wall, _ = median_time(lambda: simulate(params))
        rows.append({"rotate": rotate, "window": window, "ours_wall": ours_wall, "ours_nfev": ours.stats["rhs_evaluations"],
                     "ours_err": err_ours, "ours_full": full_wall, "full_nfev": full.stats["rhs_evaluations"],
                     **{"scipy_" + k: v for k, v in chosen.items()}})
    return rows


#: the goal's command (issue 13): a short simulation through the CLI, written as netCDF
STARTUP_ARGS = ["-m", "amb_validate", "simulate", "--t-end", "0.002", "--overwrite", "--out"]
#: where a cold process spends its time, and which kernels it compiles for a plain simulate, a batch and
#: a Kalman predict (the call sequence tests/test_startup.py guards); printed as one JSON line
STARTUP_BREAKDOWN = """
import json, sys, time
stages, t0, c0 = {}, time.perf_counter(), time.process_time()
def lap(name):
    global t0, c0
    stages[name] = (time.perf_counter() - t0, time.process_time() - c0)
    t0, c0 = time.perf_counter(), time.process_time()
import amb_validate.cli
from amb_validate.model.params import load_params
from amb_validate.sim import advance_states, pack_params, simulate, simulate_batch
lap("imports (cli, params, sim, numba)")
p = load_params()
r = simulate(p, t_end=0.002, progress=False)
lap("first simulate (compiles integrate_core)")
r.save(sys.argv[1])
lap("save (xarray, netCDF4, dask)")
simulate_batch([p, p], t_end=0.002)
lap("simulate_batch, 2 runs")
advance_states(r.states[-1:].repeat(2, axis=0), pack_params(p, omega=p.speed), p, 0.002, 0.003)
lap("advance_states (Kalman predict)")
from amb_validate.sim._jit_cache import compiled_signatures
print(json.dumps({"stages": stages, "signatures": compiled_signatures()}))
"""

# The floor under any JIT-compiled integrator of this model: the right-hand side alone (``rhs_once``:
# prepare_work + rhs with its force laws and contact laws, which every solver calls), then the smallest
# DOPRI5 loop around it (stages, RMS error test, step control: no events, block modes, checks or output),
# each compiled in a fresh process with an empty cache, on the packed arguments a plain ``simulate`` passes.
RHS_FLOOR = """
import json, time
import numpy as np
from numba import njit
from amb_validate.model.params import load_params
from amb_validate.model.contact import initial_state, state_layout
from amb_validate.sim import option_codes, pack_params
from amb_validate.sim import kernels as K
p = load_params()
packed = pack_params(p, omega=p.speed)
opts = option_codes(p.options, n_blocks=state_layout(p, blocks=True).n_blocks)
y0 = initial_state(p, omega=p.speed)
c0 = time.process_time()
K.rhs_once(0.0, y0, packed, opts)
c1 = time.process_time()
# the package's own DOPRI5 tableau (amb_validate.sim._tableaux), as a matrix for a loop over the stages
A = np.array([[0.0] * 6, [K.A21] + [0.0] * 5, [K.A31, K.A32] + [0.0] * 4, [K.A41, K.A42, K.A43] + [0.0] * 3,
              [K.A51, K.A52, K.A53, K.A54, 0.0, 0.0], [K.A61, K.A62, K.A63, K.A64, K.A65, 0.0],
              [K.A71, 0.0, K.A73, K.A74, K.A75, K.A76]])
C = np.array([0.0, K.C2, K.C3, K.C4, K.C5, 1.0, 1.0])
E = np.array([K.E1, 0.0, K.E3, K.E4, K.E5, K.E6, K.E7])
prepare_work, rhs = K.prepare_work, K.rhs
@njit(error_model="numpy")
def bare_dopri5(y0, p, opts, t1, rtol, atol):
    n = y0.shape[0]
    work = prepare_work(p, opts)
    k = np.empty((7, n))
    y = y0.copy()
    yt = np.empty(n)
    t, h = 0.0, 1e-6
    rhs(t, y, p, opts, k[0], work)
    while t < t1:
        h = min(h, t1 - t)
        for s in range(1, 7):
            for i in range(n):
                acc = 0.0
                for j in range(s):
                    acc += A[s, j] * k[j, i]
                yt[i] = y[i] + h * acc
            rhs(t + C[s] * h, yt, p, opts, k[s], work)
        err = 0.0
        for i in range(n):
            e = 0.0
            for j in range(7):
                e += E[j] * k[j, i]
            err += (h * e / (atol + rtol * max(abs(y[i]), abs(yt[i])))) ** 2
        err = np.sqrt(err / n)
        if err <= 1.0:
            for i in range(n):
                y[i] = yt[i]
                k[0, i] = k[6, i]
            t += h
        h *= min(10.0, max(0.2, 0.9 * err ** -0.2)) if err > 0.0 else 10.0
    return y
bare_dopri5(y0, packed, opts, 1e-5, 1e-6, 1e-10)
c2 = time.process_time()
print(json.dumps({"rhs_compile_cpu": c1 - c0, "loop_compile_cpu": c2 - c1}))
"""


# Where the compile goes (wall time: numba's pipeline timings are wall times): every kernel's own compile (its callees' compiles subtracted, through
# numba's compile events) and numba's pipeline stages summed over the kernels (type inference, native
# lowering with LLVM's optimisation and code generation, numba's other passes, and what lies outside the
# pipeline: cache writes, wrappers), for a plain ``simulate`` in a fresh process with an empty cache.
COMPILE_PROFILE = """
import collections, json, time
from numba.core import event
own, child, seen, stack = collections.Counter(), collections.Counter(), {}, []
class Timer(event.Listener):
    def on_start(self, ev):
        d = ev.data["dispatcher"]
        seen[d.py_func.__name__] = d
        stack.append((d.py_func.__name__, time.perf_counter()))
    def on_end(self, ev):
        name, c0 = stack.pop()
        dt = time.perf_counter() - c0
        own[name] += dt
        if stack:
            own[stack[-1][0]] -= dt
            child[stack[-1][0]] += dt
event.register("numba:compile", Timer())
from amb_validate.model.params import load_params
from amb_validate.sim import simulate
c0 = time.perf_counter()
simulate(load_params(), t_end=0.002, progress=False)
total = time.perf_counter() - c0
stages = collections.Counter()
for name, d in seen.items():
    for sig in d.signatures:
        times = d.get_metadata(sig).get("pipeline_times", {}).get("nopython", {})
        ti = sum(v.run for k, v in times.items() if "type_inference" in k) - child[name]
        low = sum(v.run for k, v in times.items() if "native_lowering" in k)
        rest = sum(v.init + v.run + v.finalize for v in times.values()) - ti - child[name] - low
        stages["type inference"] += ti
        stages["native lowering (LLVM optimisation and code generation included)"] += low
        stages["numba's other passes"] += rest
        stages["outside the pipeline (cache writes, wrappers)"] += own[name] - ti - low - rest
print(json.dumps({"total": total, "own": dict(own.most_common()), "stages": dict(stages)}))
"""


def print_compile_profile():
    """``--compile-profile``: where a cold compile's CPU time goes (COMPILE_PROFILE, one fresh process)."""
    import json

    with tempfile.TemporaryDirectory() as tmp:
        prof = json.loads(_fresh_process(["-c", COMPILE_PROFILE], tmp)[2].strip().splitlines()[-1])
    print(f"## compile profile: a plain `simulate` in a fresh process, empty cache ({prof['total']:.2f} s wall; numba's pipeline timings are wall times, so this needs a quiet machine)\n")
    print("| numba stage (all kernels) | wall [s] |")
    print("|---|---|")
    for name, cpu in prof["stages"].items():
        print(f"| {name} | {cpu:.2f} |")
    print("\n| kernel (own compile, callees excluded) | wall [s] |")
    print("|---|---|")
    for name, cpu in prof["own"].items():
        if cpu >= 0.1:
            print(f"| {name} | {cpu:.2f} |")
    small = [cpu for cpu in prof["own"].values() if cpu < 0.1]
    print(f"| {len(small)} more, each below 0.1 | {sum(small):.2f} |\n")


def _children_cpu():
    import resource

    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _fresh_process(args, cache):
    """(wall, CPU) [s] of one child process with NUMBA_CACHE_DIR=cache, and its stdout."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    env.pop("NUMBA_DISABLE_JIT", None)
    c0, t0 = _children_cpu(), time.perf_counter()
    proc = subprocess.run([sys.executable, *args], env=env, capture_output=True, text=True, check=True)
    return time.perf_counter() - t0, _children_cpu() - c0, proc.stdout


def startup_times(repeat):
    """``amb-validate simulate --t-end 0.002``: ``repeat`` cold processes (each with an empty
    NUMBA_CACHE_DIR) and as many warm ones (the cache the cold one filled), interleaved; then one cold
    process of STARTUP_BREAKDOWN.  Returns (cold [(wall, cpu)], warm [(wall, cpu)], breakdown dict)."""
    import json

    cold, warm = [], []
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "x.nc")
        for i in range(repeat):
            cache = os.path.join(tmp, f"cache{i}")
            cold.append(_fresh_process([*STARTUP_ARGS, out], cache)[:2])
            warm.append(_fresh_process([*STARTUP_ARGS, out], cache)[:2])
        *_, stdout = _fresh_process(["-c", STARTUP_BREAKDOWN, out], os.path.join(tmp, "cache_breakdown"))
        breakdown = json.loads(stdout.strip().splitlines()[-1])
        floors = [json.loads(_fresh_process(["-c", RHS_FLOOR], os.path.join(tmp, f"cache_rhs{i}"))[2]
                             .strip().splitlines()[-1]) for i in range(repeat)]
        for key in ("rhs_compile_cpu", "loop_compile_cpu"):
            breakdown[key] = statistics.median(f[key] for f in floors)
    return cold, warm, breakdown


def print_startup(repeat):
    cold, warm, breakdown = startup_times(repeat)
    med = {k: [statistics.median(v[i] for v in rows) for i in (0, 1)] for k, rows in (("cold", cold), ("warm", warm))}
    print(f"## start-up: `amb-validate simulate --t-end 0.002 --out X.nc` in a fresh process (median of {repeat})\n")
    print("| NUMBA_CACHE_DIR | process wall [s] | process CPU [s] | walls [s] |")
    print("|---|---|---|---|")
    for key, label, rows in (("cold", "empty (compiles)", cold), ("warm", "filled by the cold run", warm)):
        print(f"| {label} | {med[key][0]:.2f} | {med[key][1]:.2f} | {', '.join(f'{w:.1f}' for w, _ in rows)} |")
    ratio_wall, ratio_cpu = med["cold"][0] / med["warm"][0], med["cold"][1] / med["warm"][1]
    ok = med["cold"][0] <= 4.0 or ratio_wall <= 3.0
    print(f"\n- cold / warm: {ratio_wall:.2f}× wall, {ratio_cpu:.2f}× CPU (goal: cold <= 4 s or <= 3× warm: "
          f"{'met' if ok else 'NOT met'} on this machine)")
    rhs_cpu, loop_cpu = breakdown["rhs_compile_cpu"], breakdown["loop_compile_cpu"]
    warm_cpu, cold_cpu = med["warm"][1], med["cold"][1]
    floor = warm_cpu + rhs_cpu + loop_cpu
    allowed = max(4.0, 3.0 * warm_cpu)  # cold <= 4 s, or <= 3x warm
    print(f"- floor under any JIT integrator of this model (fresh processes, median of {repeat}, CPU s): "
          f"compiling the right-hand side alone (`rhs_once`: prepare_work + rhs, which every solver calls) "
          f"{rhs_cpu:.2f}, the smallest DOPRI5 loop around it (no events, block modes, checks or output) "
          f"{loop_cpu:.2f}; with the warm process {floor:.2f} ({floor / warm_cpu:.2f}× warm). The goal allows "
          f"{allowed:.2f}, which leaves {allowed - floor:.2f} for the event location, the hybrid block modes, "
          f"the checks and the output, which take {cold_cpu - floor:.2f} today")
    print("\nwhere a cold process spends its time (one run, wall / CPU [s]):\n")
    print("| stage | wall [s] | CPU [s] |")
    print("|---|---|---|")
    for name, (wall, cpu) in breakdown["stages"].items():
        print(f"| {name} | {wall:.2f} | {cpu:.2f} |")
    sigs = breakdown["signatures"]
    dup = {k: v for k, v in sigs.items() if v > 1}
    print(f"\ncompiled by that sequence: {len(sigs)} kernels, {sum(sigs.values())} specialisations "
          f"({', '.join(f'{k} {v}' for k, v in sorted(sigs.items()))}); "
          f"more than one specialisation: {dup or 'none'}\n")


def batch_speedup(t_end, repeat=3):
    """simulate_batch of 8 members against 8 sequential simulate calls, interleaved, median of ``repeat``.

    Also each member's cost (CPU time of its simulate call) and what it means for the schedule: the
    speed-up bound of a static split into contiguous blocks (the prange drivers' schedule) and of
    threads taking the next run when free (simulate_batch's), for the same number of threads.
    """
    import numba

    base = load_params(options={"holes_rotate": False})
    sets = [base.replace(rotor__unbalance_eccentricity=e) for e in np.linspace(4e-6, 12e-6, 8)]
    simulate_batch(sets[:2], t_end=0.002)  # warm-up
    batch_walls, serial_walls, costs = [], [], [[] for _ in sets]
    for _ in range(repeat):
        t0 = time.perf_counter()
        simulate_batch(sets, t_end=t_end)
        batch_walls.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        for i, p in enumerate(sets):
            c0 = time.thread_time()
            simulate(p, t_end=t_end, progress=False)
            costs[i].append(time.thread_time() - c0)
        serial_walls.append(time.perf_counter() - t0)
    cost = [statistics.median(c) for c in costs]
    threads = numba.get_num_threads()
    split = thread_cpu_split(sets, t_end)
    block = -(-len(cost) // threads)
    static = max(sum(cost[i:i + block]) for i in range(0, len(cost), block))
    free = [0.0] * threads
    for c in cost:  # each run to the thread that is free first
        free[free.index(min(free))] += c
    return {"batch": statistics.median(batch_walls), "serial": statistics.median(serial_walls), "cost": cost,
            "threads": threads, "bound_static": sum(cost) / static, "bound_dynamic": sum(cost) / max(free),
            "repeat": repeat, "split": split}


def thread_cpu_split(sets, t_end):
    """CPU seconds each thread of one simulate_batch call spent in the single-run kernel, by thread: how
    evenly the schedule spread the work, which a loaded machine's wall times cannot show.  Measured by
    wrapping the kernel for that call only; {} when simulate_batch does not call it from Python (the
    prange drivers of earlier versions)."""
    import threading

    from amb_validate.sim import kernels

    kernel, split = kernels.integrate_core, {}

    def timed(*args):
        c0 = time.thread_time()
        try:
            return kernel(*args)
        finally:
            name = threading.current_thread().name
            split[name] = split.get(name, 0.0) + time.thread_time() - c0

    kernels.integrate_core = timed
    try:
        simulate_batch(sets, t_end=t_end)
    finally:
        kernels.integrate_core = kernel
    return split


def parallel_capacity(threads, repeat=3):
    """Speed-up of a perfectly parallel control (a GIL-free busy loop, 8 equal pieces) on ``threads``
    Python threads against one: what this machine can give right now (other jobs take CPUs too)."""
    from concurrent.futures import ThreadPoolExecutor

    from numba import njit

    @njit(nogil=True)
    def busy(n):
        s = 0.0
        for i in range(n):
            s += math.sin(i * 1e-3)
        return s

    busy(10)
    ratios = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(8):
            busy(2_000_000)
        serial = time.perf_counter() - t0
        t0 = time.perf_counter()
        with ThreadPoolExecutor(threads) as pool:
            list(pool.map(busy, [2_000_000] * 8))
        ratios.append(serial / (time.perf_counter() - t0))
    return statistics.median(ratios)


def print_batch(t_end):
    b = batch_speedup(t_end)
    print(f"## batch (holes fixed, 8 unbalance values, {t_end:g} s each; median of {b['repeat']}, interleaved)\n")
    print(f"simulate_batch {b['batch']:.3f} s vs 8 × simulate {b['serial']:.3f} s: **{b['serial'] / b['batch']:.2f}×** "
          f"on {b['threads']} threads ({os.cpu_count()} CPUs; goal >= 1.7× on 2 CPUs)\n")
    print(f"- the members' costs differ (CPU s each): {', '.join(f'{c:.3f}' for c in b['cost'])}")
    print(f"- speed-up bound from those costs on {b['threads']} threads: {b['bound_static']:.2f}× with a static split "
          f"into contiguous blocks (the prange drivers), {b['bound_dynamic']:.2f}× with threads taking the next run "
          "when free (simulate_batch)")
    if b["split"]:
        cpu = sorted(b["split"].values(), reverse=True)
        print(f"- one simulate_batch call, CPU in the kernel by thread: {', '.join(f'{c:.3f}' for c in cpu)} s "
              f"(work balance allows {sum(cpu) / cpu[0]:.2f}× on an idle machine)")
    print(f"- a perfectly parallel control on {b['threads']} threads gives {parallel_capacity(b['threads']):.2f}× on this "
          "machine now: the batch's wall ratio means something only when this is close to the thread count")
    print()


def profile_rows(t_end):
    """Wall time (median of 3), steps and RHS evaluations of constant speed vs two speed profiles."""
    from amb_validate.model.speed_profile import SpeedProfile

    params = load_params()
    ramp = SpeedProfile.ramp(10000, 14000, 0.0, t_end)
    knots = np.arange(0.0, t_end + 0.005, 0.005)  # one knot per revolution at 12 000 r/min
    measured = SpeedProfile.from_samples(knots, 12000 + 150 * np.sin(2 * np.pi * 7.0 * knots))
    rows = []
    for name, kw in (("constant 12 000 r/min", {"rpm": 12000}), ("ramp 10 000 -> 14 000 r/min", {"speed_profile": ramp}),
                     (f"samples, {knots.size} knots", {"speed_profile": measured})):
        simulate(params, t_end=0.002, **kw)
        wall, r = median_time(lambda: simulate(params, t_end=t_end, **kw))
        rows.append({"name": name, "wall": wall, "steps": r.stats["steps"], "nfev": r.stats["rhs_evaluations"],
                     "impacts": r.stats["impacts"]})
    return rows


def touchdown_check_cost(t_end, repeat):
    """Median wall time [s] of the block scenarios with the touchdown check on and off (one kernel)."""
    from amb_validate.sim.simulate import sample_times
    from amb_validate.sim.single import _run_single

    rows = []
    for rotate in (True, False):
        on = load_params(options={"holes_rotate": rotate})
        off = on.replace(rotor__backup_clearance=0.0)  # P_BACKUP <= 0: the kernel skips the check
        t_out = sample_times(t_end, 50000.0)
        y0 = initial_state(on, omega=on.speed)
        kw = dict(rtol=1e-6, atol=1e-10, max_steps=10**7, max_impacts=100_000, progress=False, t_start=0.0)
        _run_single(on, on.speed, True, t_out[:50], y0, **kw)  # warm-up
        walls = {"on": [], "off": []}
        for _ in range(repeat):
            for label, params in (("on", on), ("off", off)):
                t0 = time.perf_counter()
                states, stats, *_ = _run_single(params, params.speed, True, t_out, y0, **kw)
                walls[label].append(time.perf_counter() - t0)
        rows.append({"rotate": rotate, "steps": int(stats[1]), "on": statistics.median(walls["on"]),
                     "off": statistics.median(walls["off"])})
    return rows


def print_touchdown_cost(t_end, repeat):
    rows = touchdown_check_cost(t_end, repeat)
    print(f"## touchdown check cost ({t_end:g} s, 8 blocks, median of {repeat}, on/off interleaved)\n")
    print("| holes | steps | check on [s] | check off [s] | on/off |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {'rotating' if r['rotate'] else 'fixed'} | {r['steps']} | {r['on']:.4f} | {r['off']:.4f} | "
              f"{r['on'] / r['off']:.3f} |")
    print()


def print_scenarios(t_end, repeat):
    rows, ptp = scenario_rows(t_end, repeat)
    print(f"## simulate, paper scenario (12 000 r/min, {t_end:g} s, 50 kHz output, rtol 1e-6, atol 1e-10 m)\n")
    print(f"| holes | blocks | block model | wall [s] (median of {repeat}) | steps | rejected | RHS evals | impacts | "
          "left-x error vs tight Hertz [m] (0–10 ms) | left x p-p [µm] |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {'rotating' if r['rotate'] else 'fixed'} | {'yes' if r['blocks'] else 'no'} | {r['model']} | "
              f"{r['wall']:.4f} | {r['steps']} | {r['rejected']} | {r['nfev']} | {r['impacts']} | "
              f"{r['err']:.2e} ({r['err_early']:.1e}) | {r['ptp'] * 1e6:.3f} |")
    print()
    for rotate in (True, False):
        none = next(r for r in rows if r["rotate"] == rotate and not r["blocks"])
        for model in ("hybrid", "hertz"):
            with_blocks = next(r for r in rows if r["rotate"] == rotate and r["blocks"] and r["model"] == model)
            red = 1 - ptp[(rotate, True, model)] / ptp[(rotate, False, "hybrid")]
            print(f"- holes {'rotating' if rotate else 'fixed'}, {model}: blocks/no blocks "
                  f"{with_blocks['steps'] / none['steps']:.2f}x the steps, {with_blocks['wall'] / none['wall']:.2f}x the "
                  f"wall time; left-x p-p reduction by the blocks {100 * red:+.2f} % (information only)")
        hyb = next(r for r in rows if r["rotate"] == rotate and r["model"] == "hybrid")
        her = next(r for r in rows if r["rotate"] == rotate and r["model"] == "hertz")
        print(f"- holes {'rotating' if rotate else 'fixed'}: hybrid/Hertz wall {hyb['wall'] / her['wall']:.2f}x, "
              f"steps {hyb['steps'] / her['steps']:.2f}x")
    print("- goals (issue 13): rotating holes, hybrid <= 3x the steps and <= 5x the wall time of no blocks; "
          "fixed holes: hybrid no slower than Hertz\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--t-end", type=float, default=0.1, help="scenario length [s]")
    ap.add_argument("--scipy-window", type=float, default=0.002, help="window of the solve_ivp comparison [s]")
    ap.add_argument("--repeat", type=int, default=15, help="runs per variant of the touchdown-check timing")
    ap.add_argument("--touchdown-only", action="store_true", help="only the touchdown-check cost (section 6)")
    ap.add_argument("--startup-repeat", type=int, default=3, help="cold and warm processes of the start-up timing")
    ap.add_argument("--startup-only", action="store_true", help="only start-up and batch (sections 3 and 4)")
    ap.add_argument("--scenarios-only", action="store_true", help="only the scenario table (section 1)")
    ap.add_argument("--compile-profile", action="store_true",
                    help="only where a cold compile's CPU time goes (by kernel and by numba stage)")
    ap.add_argument("--repeat-scenarios", type=int, default=5, help="runs per scenario row (median)")
    args = ap.parse_args(argv)
    print(f"load average at start: {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs\n")
    if args.touchdown_only:
        print_touchdown_cost(args.t_end, args.repeat)
        print(f"load average at end: {os.getloadavg()[0]:.2f}")
        return

    if args.compile_profile:
        print_compile_profile()
        print(f"load average at end: {os.getloadavg()[0]:.2f}")
        return

    if args.startup_only:
        print_startup(args.startup_repeat)
        print_batch(args.t_end)
        print(f"load average at end: {os.getloadavg()[0]:.2f}")
        return

    print_scenarios(args.t_end, args.repeat_scenarios)
    if args.scenarios_only:
        print(f"load average at end: {os.getloadavg()[0]:.2f}")
        return

    comp = scipy_comparison(args.scipy_window)
    print(f"## against solve_ivp(DOP853) + pure-Python reference_rhs (window {args.scipy_window * 1e3:g} ms, 8 blocks)\n")
    print("| holes | ours wall [s] | ours RHS evals | ours left-x error [m] | DOP853 rtol | DOP853 wall [s] | "
          "DOP853 RHS evals | DOP853 error [m] | speed-up (window, measured) | DOP853 0.1 s (scaled) [s] | "
          "ours 0.1 s [s] | speed-up 0.1 s (scaled) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for c in comp:
        scaled = c["scipy_wall"] * 0.1 / c["window"]
        print(f"| {'rotating' if c['rotate'] else 'fixed'} | {c['ours_wall']:.4f} | {c['ours_nfev']} | {c['ours_err']:.1e} | "
              f"{c['scipy_rtol']:.0e} | {c['scipy_wall']:.2f} | {c['scipy_nfev']} | {c['scipy_err']:.1e} | "
              f"{c['scipy_wall'] / c['ours_wall']:.0f}× | {scaled:.0f} | {c['ours_full']:.3f} | {scaled / c['ours_full']:.0f}× |")
    print("\n(the 0.1 s DOP853 figure is its window time × 0.1 s / window: scaled, not measured)\n")

    print_startup(args.startup_repeat)

    print_touchdown_cost(args.t_end, args.repeat)

    print_batch(args.t_end)
    print(f"## variable speed (paper scenario, blocks, {args.t_end:g} s)\n")
    print("| speed | wall [s] (median of 3) | steps | RHS evals | impacts |")
    print("|---|---|---|---|---|")
    for r in profile_rows(args.t_end):
        print(f"| {r['name']} | {r['wall']:.3f} | {r['steps']} | {r['nfev']} | {r['impacts']} |")
    print(f"\nload average at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
