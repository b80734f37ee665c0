"""Validation of ``identify`` on rig-emulator recordings of known truth: accuracy, coverage, model error.

    python benchmarks/study_ident_coverage.py              # 20 seeds, the tables of docs/identification.md
    python benchmarks/study_ident_coverage.py --seeds 5    # quicker

Truth: the paper's parameter file with the unbalance 1.4× (e_r = 11.2 µm) at β = 40° from the keyphasor
mark.  Recordings: ``amb_validate.emulator.emulate`` (pid_nonlinear, the emulator's reading), 12 000 r/min,
20 kS/s, 0.2 µm probe noise, 16-bit board, keyphasor; each seed has its own noise and its own run-in
(0.30 + 0.01·seed s, so the records start at different shaft angles); 0.1 s windows.  The filter never
sees the truth: it gets the recording (through the rig file, as a user would) and the unmodified
parameter file.

Table 1 (matched model, no blocks): error of e_r [%] and β [°] per seed, whether the 95 % intervals
contain the truth, NIS, and the least-squares answer.  Table 2 (model error): the same recordings
filtered with a model that differs from the recording's (force law, geometry, blocks), mean error and
coverage over the seeds.
"""

from __future__ import annotations

import argparse
import math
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

TRUE_FACTOR = 1.4
TRUE_PHASE_DEG = 40.0


def truth_params():
    p = load_params()
    return p.replace(rotor__unbalance_eccentricity=TRUE_FACTOR * p.rotor.unbalance_eccentricity,
                     rotor__unbalance_phase=math.radians(TRUE_PHASE_DEG))


def recording(seed: int, *, blocks: bool = False, law: str = "pid_nonlinear", t_end: float = 0.1, rig_file=None):
    """A calibrated rig-emulator record (Dataset) of the truth, as a user would load it."""
    raw = emulator.emulate(truth_params(), t_end=t_end, blocks=blocks, seed=seed, settle=0.30 + 0.01 * seed,
                      options={"amb_force_law": law})
    return to_displacement(raw, load_rig(rig_file), warn=False)


def errors(ident, truth):
    e = ident.estimates["unbalance_eccentricity"]
    b = ident.estimates["unbalance_phase"]
    e_true, b_true = truth.rotor.unbalance_eccentricity, truth.rotor.unbalance_phase
    err_e = 100.0 * (e.value / e_true - 1.0)
    err_b = math.degrees((b.value - b_true + math.pi) % (2 * math.pi) - math.pi)
    in_e = e.interval[0] <= e_true <= e.interval[1]
    in_b = b.interval[0] <= b_true <= b.interval[1]
    ls = ident.baseline
    ls_e = 100.0 * (ls.eccentricity / e_true - 1.0)
    ls_b = math.degrees((ls.phase - b_true + math.pi) % (2 * math.pi) - math.pi)
    ls_in_e = abs(ls.eccentricity - e_true) <= 1.96 * ls.magnitude_std / ls.mass
    ls_in_b = abs(ls.phase - b_true) <= 1.96 * ls.phase_std
    return dict(err_e=err_e, std_e=100.0 * e.std / e_true, err_b=err_b, std_b=math.degrees(b.std), in_e=in_e,
                in_b=in_b, nis=ident.consistency["mean"], ls_e=ls_e, ls_b=ls_b, ls_in_e=ls_in_e, ls_in_b=ls_in_b,
                wall=ident.info["timing"]["wall_time"])


MISMATCHES = [
    ("matched (pid_nonlinear)", {}, {}),
    ("law: pid (linearised magnet)", {"amb_force_law": "pid"}, {}),
    ("law: stiffness_damping (eq. 5)", {"amb_force_law": "stiffness_damping"}, {}),
    ("law: dynamic_stiffness (eq. 6)", {"amb_force_law": "dynamic_stiffness"}, {}),
    ("L_a +10 %", {}, {"rotor__bearing_half_span": 1.1}),
    ("L_c +10 %", {}, {"rotor__sensor_half_span": 1.1}),
    ("m_r +5 %", {}, {"rotor__mass": 1.05}),
    ("kp +10 %", {}, {"amb__kp": 1.1}),
    ("x0: text reading 0.125 mm", {"air_gap": "text"}, {}),
]


def mismatched_params(options: dict, scale: dict):
    p = load_params(options={"amb_force_law": "pid_nonlinear", **options})
    changes = {}
    for key, factor in scale.items():
        head, tail = key.split("__")
        changes[key] = getattr(getattr(p, head), tail) * factor
    return p.replace(**changes) if changes else p


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--mismatch-seeds", type=int, default=5)
    ap.add_argument("--tables", default="1,2,3", help="which tables (3: recordings with blocks; slow)")
    args = ap.parse_args(argv)
    truth = truth_params()
    tmp = Path(tempfile.mkdtemp())
    rig_file = tmp / "rig.toml"
    emulator.write_rig_file(rig_file)
    warnings.simplefilter("ignore")
    matched = load_params(options={"amb_force_law": "pid_nonlinear"})
    print(f"truth: e_r = {truth.rotor.unbalance_eccentricity * 1e6:.4g} µm, beta = {TRUE_PHASE_DEG:g} deg; "
          f"records 0.1 s, 12000 r/min, 20 kS/s, 0.2 um noise; filter: parameter file as shipped, pid_nonlinear")
    print("\nTable 1 - matched model (no blocks), one row per seed")
    print(f"{'seed':>4} {'e_r err %':>10} {'std %':>7} {'in95':>5} {'beta err deg':>13} {'std deg':>8} {'in95':>5} "
          f"{'NIS':>6} {'LS e_r %':>9} {'LS beta deg':>12} {'wall s':>7}")
    rows, records = [], {}
    for seed in range(args.seeds):
        ds = recording(seed, rig_file=rig_file)
        records[seed] = ds
        r = errors(identify(ds, matched, blocks=False), truth)
        rows.append(r)
        print(f"{seed:>4} {r['err_e']:>10.4f} {r['std_e']:>7.4f} {'yes' if r['in_e'] else 'NO':>5} {r['err_b']:>13.4f} "
              f"{r['std_b']:>8.4f} {'yes' if r['in_b'] else 'NO':>5} {r['nis']:>6.3f} {r['ls_e']:>9.4f} {r['ls_b']:>12.4f} "
              f"{r['wall']:>7.2f}", flush=True)
    n = len(rows)
    cov_e = sum(r["in_e"] for r in rows)
    cov_b = sum(r["in_b"] for r in rows)
    print(f"coverage of the 95 % intervals: e_r {cov_e}/{n}, beta {cov_b}/{n} (goal >= {math.ceil(0.85 * n)}/{n}); "
          f"least squares: e_r {sum(r['ls_in_e'] for r in rows)}/{n}, beta {sum(r['ls_in_b'] for r in rows)}/{n}")
    print(f"largest |error|: e_r {max(abs(r['err_e']) for r in rows):.4f} % (goal 5 %), beta "
          f"{max(abs(r['err_b']) for r in rows):.4f} deg (goal 5 deg); median wall {np.median([r['wall'] for r in rows]):.2f} s")

    tables = {int(t) for t in args.tables.split(",")}
    k = min(args.mismatch_seeds, args.seeds)
    if 2 in tables:
        table2(records, truth, k)
    if 3 in tables:
        table3(truth, matched, k, rig_file)
    return 0


def table2(records, truth, k):
    print(f"\nTable 2 - model error: the same recordings (seeds 0..{k - 1}) through a filter model that differs")
    print(f"{'filter model':<34} {'mean e_r err %':>15} {'max |e_r| %':>12} {'mean beta err':>14} {'max |beta|':>11} "
          f"{'cover e_r':>10} {'cover beta':>11} {'mean NIS':>9} {'LS e_r %':>9} {'LS beta':>8}")
    for label, options, scale in MISMATCHES:
        p = mismatched_params(options, scale)
        res = []
        for seed in range(k):
            try:
                res.append(errors(identify(records[seed], p, blocks=False), truth))
            except Exception as exc:  # a diverged filter is a result of this table, reported as such
                print(f"{label:<34} seed {seed}: {type(exc).__name__}: {exc}")
        if not res:
            continue
        ee = np.array([r["err_e"] for r in res])
        bb = np.array([r["err_b"] for r in res])
        print(f"{label:<34} {ee.mean():>15.4f} {np.abs(ee).max():>12.4f} {bb.mean():>14.4f} {np.abs(bb).max():>11.4f} "
              f"{sum(r['in_e'] for r in res):>5}/{len(res):<4} {sum(r['in_b'] for r in res):>6}/{len(res):<4} "
              f"{np.mean([r['nis'] for r in res]):>9.3f} {np.mean([r['ls_e'] for r in res]):>9.4f} "
              f"{np.mean([r['ls_b'] for r in res]):>8.4f}", flush=True)


def table3(truth, matched, k, rig_file):
    print(f"\nTable 3 - blocks: recordings WITH the 8 pinned blocks (seeds 0..{k - 1})")
    for label, blocks_model, how in (("filter without blocks", False, "auto"),
                                     ("filter with the blocks' 32 states", True, "states"),
                                     ("filter with pinned blocks as added mass", True, "auto")):
        res = []
        for seed in range(min(k, 3) if how == "states" else k):
            ds = recording(seed, blocks=True, rig_file=rig_file)
            t0 = time.perf_counter()
            r = errors(identify(ds, matched, blocks=blocks_model, block_model=how), truth)
            r["wall"] = time.perf_counter() - t0
            res.append(r)
        ee = np.array([r["err_e"] for r in res])
        bb = np.array([r["err_b"] for r in res])
        print(f"{label:<34} seeds {len(res)}: e_r err mean {ee.mean():.4f} % (max |.| {np.abs(ee).max():.4f}), beta err "
              f"mean {bb.mean():.4f} deg (max |.| {np.abs(bb).max():.4f}), cover e_r {sum(r['in_e'] for r in res)}/"
              f"{len(res)}, beta {sum(r['in_b'] for r in res)}/{len(res)}, NIS {np.mean([r['nis'] for r in res]):.3f}, "
              f"wall {np.median([r['wall'] for r in res]):.1f} s", flush=True)


if __name__ == "__main__":
    sys.exit(main())
