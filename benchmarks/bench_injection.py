"""Benchmark of the ISO 14839-3 injection in the kernels (issue 18): what the optional injection block
costs a PID-law run, measured side by side in one run.

Run:  python benchmarks/bench_injection.py [--repeats 7]

Cases (pid_nonlinear, no blocks, 12 000 r/min, 0.3 s at 20 kS/s; kernels warmed up first):
1. no injection block (the packed vector as before issue 18);
2. a zero-amplitude injection (the new code path taken, e = s + 0.0: the same bits as 1.);
3. the multisine `synth --inject multisine` uses (2 µm RMS per loop, 20–2000 Hz, 10 Hz lines: 49 or 50
   sines per loop evaluated in every right-hand side).
Reported: median wall time per run and the ratios to case 1 (machines are noisy: medians, one run).
Measured 2026-12-18 on the shared 2-core machine under load (to be rerun quietly): 4.2 ms, 3.7 ms
(0.88: no cost within the noise), 260 ms (61x: the solver now resolves a 2 kHz forcing and every
right-hand side sums ~200 sines; a 1.6 s `synth --inject` recording still simulates in about 1.5 s).
"""

from __future__ import annotations

import argparse

import numpy as np

from amb_validate.model.injection import Injection
from amb_validate.model.params import load_params
from amb_validate.sim.simulate import simulate
from _timing import median_seconds  # the benchmarks' own folder (the script's)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args(argv)
    p = load_params(options={"amb_force_law": "pid_nonlinear"})
    zero = Injection("multisine", np.array([[0, 0.0, 100.0, 0.0, 0.0, 0.0, np.inf]]), {"kind": "multisine"})
    multisine = Injection.multisine(2e-6, 20, 2000, 0.1, exclude_hz=[200.0 * k for k in range(1, 11)])
    cases = {"no injection": None, "zero injection": zero, "multisine": multisine}
    for inj in cases.values():  # warm-up (compile or load the kernels)
        simulate(p, rpm=12000, t_end=0.005, blocks=False, injection=inj)
    base = None
    for name, inj in cases.items():
        t = median_seconds(lambda inj=inj: simulate(p, rpm=12000, t_end=0.3, blocks=False, injection=inj), args.repeats)
        base = t if base is None else base
        print(f"{name:<15} median {t * 1e3:8.2f} ms   ratio {t / base:5.2f}")


if __name__ == "__main__":
    main()
