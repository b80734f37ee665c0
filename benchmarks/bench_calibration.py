"""Benchmark of issue 23: the calibration of a run-up, and the sampled controller's cost against the
continuous one, measured side by side in one run.

Run:  python benchmarks/bench_calibration.py [--repeats 5] [--quick]

1. `calibrate --fit kp,kd --no-blocks` on the closed-form run-up of the done-when (tests/closed_form_runup.py:
   kp 2.0, kd 1.0e-3, 2000 -> 20 000 r/min in 9 s at 10 kHz, 0.2 um noise): the whole library call
   (reading the TDMS, the 1X tracking, the fit, the result), its median wall time against the 300 s goal;
   and the fit of kp, kd, controller_delay, amplifier_bandwidth on a run-up with a delay and an amplifier.
2. The simulator, pid_nonlinear without blocks at 12 000 r/min (0.2 s) and with blocks (0.05 s, hybrid
   model): the continuous PID, the continuous PID with a 2 kHz amplifier and a 10 kHz anti-alias filter,
   and the PID sampled at 20 kHz with a 50 us delay (every sample instant is a step end).  Reported: median
   wall time and the ratios to the continuous PID.

The integrator measures on the quiet machine; the author only checked that it runs (--quick: one repeat,
short runs) on the shared machine, where timings are not figures.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))  # the closed-form recordings

from closed_form_runup import Loop, raw_record, write_record  # noqa: E402

from amb_validate.model.params import load_params  # noqa: E402
from amb_validate.model_fit import calibrate_files  # noqa: E402
from amb_validate.sim.simulate import simulate  # noqa: E402
from _timing import median_seconds  # noqa: E402  (benchmarks/, the script's own folder)

GOAL_S = 300.0


def calibration_cases(folder: Path, repeats: int, quick: bool):
    p = load_params()
    duration = 3.0 if quick else 9.0
    plain = write_record(folder, "runup", raw_record(Loop.from_params(p, kp=2.0, kd=1.0e-3), rpm0=2000, rpm1=20000,
                                                     duration=duration, sample_rate=10000, e_r=9e-6, beta=1.0,
                                                     seed=11, noise=0.2e-6))
    digital = write_record(folder, "digital", raw_record(
        Loop.from_params(p, kp=2.0, kd=1.0e-3, delay=6e-5, amplifier_bandwidth=1500.0), rpm0=2000, rpm1=24000,
        duration=duration * 11 / 9, sample_rate=10000, e_r=9e-6, beta=1.0, seed=31, noise=0.2e-6))
    for name, path, fit in (("calibrate kp,kd (done-when)", plain, "kp,kd"),
                            ("calibrate kp,kd,delay,amplifier", digital, "kp,kd,controller_delay,amplifier_bandwidth")):
        t = median_seconds(lambda path=path, fit=fit: calibrate_files([path], fit=fit, blocks=False), repeats)
        print(f"{name:<34} median {t:8.2f} s   goal {GOAL_S:g} s: {'met' if t < GOAL_S else 'NOT MET'}")


def simulator_cases(repeats: int, quick: bool):
    base = {"amb_force_law": "pid_nonlinear"}
    cases = {"continuous PID": {}, "amplifier 2 kHz + filter 10 kHz": {"amplifier_bandwidth": 2000.0,
                                                                     "antialias_bandwidth": 10000.0},
             "sampled 20 kHz, 50 us delay": {"controller_sample_rate": 20000.0, "controller_delay": 5e-5}}
    for blocks, t_end in ((False, 0.02 if quick else 0.2), (True, 0.005 if quick else 0.05)):
        ref = None
        for name, extra in cases.items():
            p = load_params(options={**base, **extra})
            simulate(p, rpm=12000, t_end=0.002, blocks=blocks)  # warm-up (compile or load the kernels)
            t = median_seconds(lambda p=p: simulate(p, rpm=12000, t_end=t_end, blocks=blocks), repeats)
            ref = t if ref is None else ref
            print(f"{'blocks' if blocks else 'no blocks':<10} {name:<34} median {t * 1e3:9.2f} ms   ratio {t / ref:5.2f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="one repeat, short runs (a check that it runs)")
    args = ap.parse_args(argv)
    repeats = 1 if args.quick else args.repeats
    with tempfile.TemporaryDirectory() as tmp:
        calibration_cases(Path(tmp), repeats, args.quick)
    simulator_cases(repeats, args.quick)


if __name__ == "__main__":
    main()
