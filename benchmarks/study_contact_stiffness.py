"""Observability of the contact stiffness K_s from shaft displacement, with the model.

    python benchmarks/study_contact_stiffness.py            # every table of docs/identification.md
    python benchmarks/study_contact_stiffness.py --quick    # the sensitivity tables only

Candidates (the issue's): the default reading (blocks pinned to the walls of turning holes), a high
sample rate, the start-up transient (bearings switched on at t = 0; blocks pinned, or released at rest
from the hole centres), and rattling blocks (holes fixed, gravity on the blocks).  For each:

1. the local information (:func:`amb_validate.ident.observability.stiffness_sensitivity`): RMS of
   ∂z/∂ln K_s, whether it is a derivative at all (two steps ε, two tight tolerances), the Cramér–Rao std
   of ln K_s with 0.2 µm probe noise (unbalance and probe offsets as nuisance) and the posterior/prior
   std ratio for a one-decade prior; observable when that ratio is <= 0.5;
2. for rattling blocks, whose trajectories are chaotic, the ensemble test
   (:func:`amb_validate.ident.observability.stiffness_ensemble`): do the response statistics change with
   K_s (×1/4, ×1, ×4) beyond the spread over random initial block placements and beyond the noise?
3. ``identify`` itself on emulated recordings (K_s = 2 x the file's): the default case and the released
   case; the record-level check it runs first (information, and linearity over the filter's reach).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings

import numba

from amb_validate.ident.observability import stiffness_ensemble, stiffness_sensitivity

PINNED = {}
CENTRED = {"initial_blocks": "centred"}
RATTLING = {"holes_rotate": False}

TIGHT = ((1e-8, 1e-12), (1e-10, 1e-14))
TIGHTER = ((1e-10, 1e-14), (1e-12, 1e-16))  # the first impacts at ~25 m/s need it to converge
CASES = [
    ("default (pinned), steady state", PINNED, 20_000.0, 0.5, 0.1, TIGHT),
    ("default (pinned), steady state", PINNED, 1e6, 0.5, 0.02, TIGHT),
    ("default (pinned), start-up", PINNED, 20_000.0, 0.0, 0.1, TIGHT),
    ("default (pinned), start-up", PINNED, 1e6, 0.0, 0.02, TIGHT),
    ("blocks released at the hole centres, start-up", CENTRED, 20_000.0, 0.0, 0.1, TIGHTER),
    ("blocks released at the hole centres, start-up", CENTRED, 1e6, 0.0, 0.005, TIGHTER),
    ("rattling (holes fixed, gravity), steady", RATTLING, 20_000.0, 0.3, 0.1, TIGHT),
    ("rattling (holes fixed, gravity), steady", RATTLING, 1e6, 0.3, 0.02, TIGHT),
    ("rattling (holes fixed, gravity), start-up", RATTLING, 20_000.0, 0.0, 0.1, TIGHT),
]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="sensitivity tables only")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--cases", default=None, help="comma-separated indices into CASES (default all)")
    ap.add_argument("--parts", default="1,2,3", help="which parts to run (1 sensitivity, 2 ensemble, 3 UKF)")
    args = ap.parse_args(argv)
    numba.set_num_threads(args.threads)
    warnings.simplefilter("ignore")
    parts = {int(p) for p in args.parts.split(",")}
    cases = range(len(CASES)) if args.cases is None else [int(c) for c in args.cases.split(",")]
    if 1 in parts:
        print("1. Local information on ln K_s (noise 0.2 um, prior std ln 10, eps 0.1 / 0.01; each case at two "
              "tolerances (rtol, atol): TIGHT = 1e-8/1e-12 vs 1e-10/1e-14, TIGHTER = 1e-10/1e-14 vs 1e-12/1e-16)\n")
        for i in cases:
            label, opts, fs, t0, dur, tol = CASES[i]
            t = time.perf_counter()
            r = stiffness_sensitivity(options=opts, sample_rate=fs, t_start=t0, duration=dur, tolerances=tol,
                                      label=f"[{i}] {label}, {fs:g} S/s, {t0:g}-{t0 + dur:g} s, "
                                            f"{'TIGHTER' if tol is TIGHTER else 'TIGHT'}")
            print(r.table())
            print(f"  ({time.perf_counter() - t:.1f} s)\n", flush=True)
    if args.quick:
        return 0
    if 2 in parts:
        print("2. Rattling blocks: response statistics over 8 random initial block placements per K_s\n")
        for fs, dur in ((20_000.0, 0.1), (1e6, 0.02)):
            e = stiffness_ensemble(options=RATTLING, sample_rate=fs, duration=dur)
            print(e.table() + "\n", flush=True)
    if 3 in parts:
        print("3. identify() on emulated recordings with K_s asked for (the record-level check decides)\n")
        ukf_cases()
    return 0


def _calibrated(raw, fs, settle, omega):
    """The emulated record through the rig file; a record shorter than three revolutions has too few keyphasor
    events to reference, so the shaft angle of the simulation (ω t, 0 at the mark) is given instead."""
    import tempfile
    from pathlib import Path

    import numpy as np

    from amb_validate.calibration import load_rig, to_displacement
    from amb_validate.emulator import rig_file_text

    text = rig_file_text()
    if raw.sizes["time"] / fs < 3 * 2 * math.pi / omega:
        head, _sep, tail = text.partition("[keyphasor]")
        text = head + tail[tail.index("[[probe]]"):]
    path = Path(tempfile.mkdtemp()) / "rig.toml"
    path.write_text(text)
    ds = to_displacement(raw, load_rig(path), warn=False)
    if "rotor_angle" not in ds:
        ds["rotor_angle"] = ("time", omega * (settle + np.asarray(ds["time"].values)), {"units": "rad"})
    return ds


def ukf_cases():
    from amb_validate import emulator
    from amb_validate.ident import identify
    from amb_validate.model.params import load_params

    p = load_params(options={"amb_force_law": "pid_nonlinear"})
    for label, opts, fs, settle, t_end, start, tol in (
            ("default (pinned), steady, 20 kS/s, 20 ms", PINNED, 20_000.0, 0.3, 0.02, "steady", (1e-6, 1e-10)),
            ("released at the hole centres, start-up, 1 MS/s, first 0.5 ms", CENTRED, 1e6, 0.0, 0.0005, "model",
             (1e-10, 1e-14))):
        model = p.replace(options=p.options.replace(**opts))
        truth = model.replace(blocks__contact_stiffness=2.0 * p.blocks.contact_stiffness,
                              rotor__unbalance_eccentricity=1.4 * p.rotor.unbalance_eccentricity,
                              rotor__unbalance_phase=math.radians(40.0))
        raw = emulator.emulate(truth, t_end=t_end, sample_rate=fs, settle=settle, seed=11, options=dict(opts))
        ds = _calibrated(raw, fs, settle, p.speed)
        t = time.perf_counter()
        r = identify(ds, model, estimate="unbalance,contact_stiffness", blocks=True, start=start, rtol=tol[0],
                     atol=tol[1], n_threads=None, baseline=False)
        k = r.estimates["contact_stiffness"]
        check = r.info["stiffness_check"] or {}
        print(f"{label} (truth K_s = 2 x file): {'K_s = %.3g' % k.value if k.value else 'no value'} - {k.note}; "
              f"e_r error {100 * (r.value('unbalance_eccentricity') / truth.rotor.unbalance_eccentricity - 1):+.3f} %; "
              f"{r.info['timing']['steps']} steps, {time.perf_counter() - t:.0f} s in all", flush=True)
        if not check.get("observable", True):
            print(f"  check: {dict((key, v) for key, v in check.items() if key != 'reason')}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
