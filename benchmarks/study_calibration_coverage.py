"""Coverage study of calibrate's 95 % intervals (issue 23): seeded closed-form run-ups of the retuned rotor
(tests/closed_form_runup.py: kp 2.0, kd 1.0e-3, e_r 9 um, beta 1 rad; 2000 -> 20 000 r/min in 9 s, 10 kHz,
0.2 um noise, the shaft's start angle varied), `calibrate --fit kp,kd --no-blocks` on each; how often each
interval holds its truth, and the mean and std of (estimate - truth)/std (0 and 1 for calibrated intervals).

Run:  python benchmarks/study_calibration_coverage.py [--runs 24] [--first-seed 100]

Measured 2026-12-24 (24 runs), after the tracking estimator was shared with runup: kp 24/24, kd 22/24, e_r 22/24,
beta 22/24 held; z-scores mean -0.02 / -0.09 / 0.02 / 0.04, std 0.74 / 1.23 / 1.04 / 1.15 (95 % of 24 is 22.8;
before: the same counts, z std 0.74 / 1.21 / 1.02 / 1.17).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from closed_form_runup import Loop, raw_record, write_record  # noqa: E402

from amb_validate.model.params import load_params  # noqa: E402
from amb_validate.model_fit import calibrate, load_observation  # noqa: E402

TRUTH = {"kp": 2.0, "kd": 1e-3, "unbalance_eccentricity": 9e-6, "unbalance_phase": 1.0}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=24)
    ap.add_argument("--first-seed", type=int, default=100)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    p = load_params()
    loop = Loop.from_params(p, kp=2.0, kd=1.0e-3)
    held = {k: 0 for k in TRUTH}
    z = {k: [] for k in TRUTH}
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(args.first_seed, args.first_seed + args.runs):
            ds = raw_record(loop, rpm0=2000, rpm1=20000, duration=9.0, sample_rate=10000, e_r=9e-6, beta=1.0,
                            seed=seed, noise=0.2e-6, phi0=0.37 * seed)
            cal = calibrate([load_observation(write_record(Path(tmp), f"r{seed}", ds))], p, "kp,kd", blocks=False)
            est = {**cal.estimates, **cal.nuisance}
            for k, truth in TRUTH.items():
                lo, hi = est[k]["interval_95"]
                held[k] += int(lo <= truth <= hi)
                z[k].append((est[k]["value"] - truth) / est[k]["std"])
    for k in TRUTH:
        print(f"{k:<24} held {held[k]}/{args.runs}   z mean {np.mean(z[k]):+.2f}  std {np.std(z[k]):.2f}")


if __name__ == "__main__":
    main()
