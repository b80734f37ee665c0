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
3. Start-up: a fresh process running a short simulation with an empty NUMBA_CACHE_DIR (compiles) and a
   second one with that cache (loads the compiled kernels).
4. ``simulate_batch`` of 8 parameter sets (prange over 2 cores) against 8 sequential ``simulate`` calls.
5. Variable speed: the paper scenario through a ramp 10 000 -> 14 000 r/min and through a measured-like
   profile (one knot per revolution), against the constant 12 000 r/min, side by side.
6. The cost of the touchdown check (``--touchdown-only`` runs just this part): the same compiled kernel
   with the check on (the parameter file's backup clearance) and off (clearance 0 switches it off),
   interleaved, median of ``--repeat`` runs each, on the two block scenarios.
"""

from __future__ import annotations

import argparse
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


def startup_times():
    code = ("import time; t0 = time.perf_counter(); from amb_validate.model.params import load_params; "
            "from amb_validate.sim import simulate; simulate(load_params(), t_end=0.002); "
            "print(time.perf_counter() - t0)")
    out = []
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for _ in range(2):
            t0 = time.perf_counter()
            proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
            out.append((time.perf_counter() - t0, float(proc.stdout.strip().splitlines()[-1])))
    return out


def batch_speedup(t_end):
    base = load_params(options={"holes_rotate": False})
    sets = [base.replace(rotor__unbalance_eccentricity=e) for e in np.linspace(4e-6, 12e-6, 8)]
    simulate_batch(sets[:2], t_end=0.002)  # warm-up
    t0 = time.perf_counter()
    simulate_batch(sets, t_end=t_end)
    batch = time.perf_counter() - t0
    t0 = time.perf_counter()
    for p in sets:
        simulate(p, t_end=t_end)
    serial = time.perf_counter() - t0
    return batch, serial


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
    from amb_validate.sim.simulate import _run_single, sample_times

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
    ap.add_argument("--scenarios-only", action="store_true", help="only the scenario table (section 1)")
    ap.add_argument("--repeat-scenarios", type=int, default=5, help="runs per scenario row (median)")
    args = ap.parse_args(argv)
    print(f"load average at start: {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs\n")
    if args.touchdown_only:
        print_touchdown_cost(args.t_end, args.repeat)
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

    start = startup_times()
    print("## start-up of a fresh process (import + 2 ms simulation)\n")
    print("| NUMBA_CACHE_DIR | process wall [s] | inside Python [s] |")
    print("|---|---|---|")
    print(f"| empty (compiles) | {start[0][0]:.1f} | {start[0][1]:.1f} |")
    print(f"| filled by the first process | {start[1][0]:.1f} | {start[1][1]:.1f} |")
    print()

    print_touchdown_cost(args.t_end, args.repeat)

    batch, serial = batch_speedup(args.t_end)
    print("## batch (holes fixed, 8 unbalance values, 0.1 s each)\n")
    print(f"simulate_batch {batch:.3f} s vs 8 × simulate {serial:.3f} s: {serial / batch:.2f}× "
          f"on {os.cpu_count()} CPUs")
    print()
    print(f"## variable speed (paper scenario, blocks, {args.t_end:g} s)\n")
    print("| speed | wall [s] (median of 3) | steps | RHS evals | impacts |")
    print("|---|---|---|---|---|")
    for r in profile_rows(args.t_end):
        print(f"| {r['name']} | {r['wall']:.3f} | {r['steps']} | {r['nfev']} | {r['impacts']} |")
    print(f"\nload average at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
