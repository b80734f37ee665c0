"""Keyphasor timing and 1X tracking against closed forms (issue 26, keyphasor-timing findings 1-4): the figures
docs/phase.md and docs/calibration.md quote, each from recordings the simulator did not make
(tests/closed_form_records.py, tests/closed_form_runup.py).

Run:  python benchmarks/study_keyphasor_timing.py identify [--seeds 12]   # 95 % intervals of beta, step keyphasors
      python benchmarks/study_keyphasor_timing.py compare [--seeds 10]    # compare's phase within 2 u_D
      python benchmarks/study_keyphasor_timing.py tracking                # tracked 1X along a run-up's speed
      python benchmarks/study_keyphasor_timing.py calibrate               # the chord's bias: runup's phase, ki

(With ``PYTHONPATH`` on an older tree the same commands give its figures: the "before" of the docs.)

Measured on main at the merge of the keyphasor work (before: main at 0579f6d, its PYTHONPATH):
* identify, 12 seeds each at 128 (whole), 500/3, 400/3, 375/4 and 131.618... samples per revolution: 12, 12, 12,
  12, 12 of 12 intervals hold the truth (before 12, 6, 5, 9, 12: 44 of 60);
* compare, 10 seeds each: 10, 9, 10, 10, 10 of 10 within 2 u_D: 49 of 50 (before: 42 of 50);
* tracking, 2000 -> 20 000 r/min in 9 s at 10 kHz, noise-free: 1X amplitude error rms at 14 000-18 000 r/min
  0.0000 % (before 0.50 %), phase 0.05 deg (before 1.93 deg rms), speed error at most 0.01 r/min (before 558);
* a run-up with a 20 deg ramp keyphasor edge (the record's angle used as it is): 1X phase below 2500 r/min
  -0.001 deg off the closed form, calibrate's ki 10.4 [9.79, 11.1]; with the chord between events -0.673 deg
  and 8.73 [8.09, 9.36] (truth 10); the step keyphasor of tests/test_model_fit.py's run-up: ki 9.61 [7.83, 11.4].
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

#: (name, r/min, sample rate [Hz], duration [s]) of the steady step-keyphasor records
STEADY = (("128 (whole)", 12000.0, 25600.0, 0.5), ("500/3", 3600.0, 10000.0, 1.0), ("400/3", 9000.0, 20000.0, 0.5),
          ("375/4", 6400.0, 10000.0, 0.75), ("131.618 (golden)", 1.2e6 / (131 + (math.sqrt(5) - 1) / 2), 20000.0, 0.5))


def identify_coverage(seeds: int) -> None:
    from closed_form_records import params, record

    from amb_validate.ident import identify
    from amb_validate.metrics.phase import wrap_difference

    folder = Path(tempfile.mkdtemp())
    total = 0
    for name, rpm, fs, duration in STEADY:
        hits, ratio = 0, []
        for s in range(seeds):
            ds, truth = record(5000 + s, folder, rpm=rpm, sample_rate=fs, duration=duration, rise_samples=0.0)
            r = identify(ds, params(), blocks=False, baseline=False)
            b = r.estimates["unbalance_phase"]
            err = abs(wrap_difference(b.value - truth["beta"]))
            hits += err <= b.parts["half_width"]
            ratio.append(err / b.parts["half_width"])
        total += hits
        print(f"{name:17s} {rpm:8.2f} r/min {fs:6.0f} Hz {duration} s: {hits}/{seeds} hold the truth; |error|/half "
              f"width max {max(ratio):.2f}; the last: bound {math.degrees(b.parts['timing_bound']):.3f} deg, "
              f"statistical {math.degrees(b.parts['statistical_half_width']):.3f} deg", flush=True)
    print(f"all: {total}/{seeds * len(STEADY)}")


def compare_coverage(seeds: int) -> None:
    from closed_form_runup import Loop, raw_record, write_record

    from amb_validate.compare import compare
    from amb_validate.metrics.noise import noise_floor
    from amb_validate.metrics.phase import wrap_difference
    from amb_validate.model.params import load_params
    from amb_validate.records import load_record
    from amb_validate.vv.compare import _timing_parts
    from amb_validate.vv.measurement import combine
    from amb_validate.vv.measurement import compare_terms
    from amb_validate.vv.quantities import QUANTITIES, CompareSide, evaluate

    folder = Path(tempfile.mkdtemp())
    loop = Loop.from_params(load_params())
    key, total = ("phase_1x", "left.x"), 0
    spread = [q.name for q in QUANTITIES["compare"].values() if q.window_spread]
    for name, rpm, fs, duration in STEADY:
        hits = 0
        for s in range(seeds):
            rng = np.random.default_rng(7000 + s)
            beta, phi0 = float(rng.uniform(0, 2 * math.pi)), float(rng.uniform(0, 2 * math.pi))
            path = write_record(folder, f"r{s}", raw_record(loop, rpm0=rpm, duration=duration, sample_rate=fs,
                                                            e_r=9e-6, beta=beta, seed=7000 + s, phi0=phi0))
            rec = load_record(path)
            cmp = compare(rec, rec)  # (the alignment only: the measured side's quantities and u_D)
            side = CompareSide(cmp.aligned["measured"], cmp.padded["measured"])
            d = evaluate("compare", side, None, ("phase_1x",))[key]
            terms = compare_terms(side, ("phase_1x",), step=noise_floor(side.exact)["converter_step_m"],
                                  timing_parts=_timing_parts(rec, side), probe_input=None, seed=s, window_names=spread)
            u = combine(terms)[key][0]  # (u_D, its parts)
            truth = (-np.angle(loop.response(rpm * math.pi / 30) * np.exp(1j * beta))) % (2 * math.pi)
            hits += abs(wrap_difference(d - truth)) <= 2 * u
        total += hits
        print(f"{name:17s} {rpm:8.2f} r/min {fs:6.0f} Hz {duration} s: {hits}/{seeds} within 2 u_D", flush=True)
    print(f"all: {total}/{seeds * len(STEADY)}")


def tracking() -> None:
    from closed_form_runup import Loop, raw_record, rig_text, speed_ramp

    from amb_validate.calibration import load_rig, to_displacement
    from amb_validate.model.params import load_params
    from amb_validate.runup import order_track

    loop = Loop.from_params(load_params(), kp=2.0, kd=1e-3)
    rpm0, rpm1, duration = 2000.0, 20000.0, 9.0
    raw = raw_record(loop, rpm0=rpm0, rpm1=rpm1, duration=duration, sample_rate=10000.0, e_r=9e-6, beta=1.0,
                     seed=11, noise=0.0)
    rig = Path(tempfile.mkdtemp()) / "rig.toml"
    rig.write_text(rig_text(), encoding="utf-8")
    tr = order_track(to_displacement(raw, load_rig(rig), warn=False), orders=(1,))
    omega, _phi = speed_ramp(tr["time"].values, rpm0, rpm1, duration)
    rel = (tr["vector_real"] + 1j * tr["vector_imag"]).sel(order=1, plane="left", axis="x").values / (
        9e-6 * loop.response(omega) * np.exp(1j))
    rpm = tr["speed_rpm"].values
    print(f"speed error: at most {np.max(np.abs(rpm - omega * 30 / math.pi)):.3g} r/min")
    for lo, hi in ((2000, 2500), (2500, 4000), (4000, 8000), (8000, 14000), (14000, 18000), (18000, 20000)):
        m = (rpm >= lo) & (rpm < hi)
        amp, ph = np.abs(rel[m]) - 1, np.degrees(np.angle(rel[m]))
        print(f"{lo:5d}-{hi:5d} r/min: 1X amplitude error mean {100 * amp.mean():+.4f} % rms "
              f"{100 * np.sqrt(np.mean(amp**2)):.4f} %; phase mean {ph.mean():+.4f} deg rms "
              f"{np.sqrt(np.mean(ph**2)):.4f} deg ({m.sum()} revolutions)")


def _chord(times, time, *, event_std=0.0):
    """The straight line between events, continued by the end revolutions' speeds (the record's angle before)."""
    ev, t = np.asarray(times, dtype=float), np.asarray(time, dtype=float)
    k = np.interp(t, ev, np.arange(ev.size))
    k[t < ev[0]] = (t[t < ev[0]] - ev[0]) / (ev[1] - ev[0])
    k[t > ev[-1]] = ev.size - 1 + (t[t > ev[-1]] - ev[-1]) / (ev[-1] - ev[-2])
    return 2 * math.pi * k


def calibrate_angles() -> None:
    """A run-up whose keyphasor edge is a ramp of 20 deg of shaft angle (interpolated on it: the events are
    exact to 0.1 us, so the tracking keeps the record's angle): the chord's αT²/12 against the angle through
    the events, in runup's low-speed 1X phase and in calibrate's ki."""
    from closed_form_runup import Loop, raw_record, speed_ramp, write_record

    from amb_validate import speed
    from amb_validate.model.params import load_params
    from amb_validate.model_fit import calibrate_files
    from amb_validate.records import load_record
    from amb_validate.runup import order_track

    loop = Loop.from_params(load_params(), kp=2.0, kd=1.0e-3)
    folder = Path(tempfile.mkdtemp())
    path, clean = (write_record(folder, name, raw_record(
        loop, sample_rate=10000, e_r=9e-6, beta=1.0, noise=noise, rpm0=2000, rpm1=20000, duration=9.0, seed=11,
        kp_rise_deg=20.0)) for name, noise in (("runup", 0.2e-6), ("noise_free", 0.0)))
    through = speed.rotor_angle_from_events
    for label, angle in (("the angle through the events", through), ("the chord between the events", _chord)):
        speed.rotor_angle_from_events = angle
        tr = order_track(load_record(clean), orders=(1,))  # noise-free: the angle's own error
        omega, _phi = speed_ramp(tr["time"].values, 2000.0, 20000.0, 9.0)
        rel = (tr["vector_real"] + 1j * tr["vector_imag"]).sel(order=1, plane="left", axis="x").values / (
            9e-6 * loop.response(omega) * np.exp(1j))
        low = tr["speed_rpm"].values < 2500
        e = calibrate_files([path], fit="kp,ki,kd", blocks=False).estimates["ki"]
        print(f"{label}: runup's 1X phase error below 2500 r/min (median, noise-free) "
              f"{np.median(np.degrees(np.angle(rel[low]))):+.3f} deg; "
              f"calibrate --fit kp,ki,kd: ki {e['value']:.3g} [{e['interval_95'][0]:.3g}, {e['interval_95'][1]:.3g}] "
              "(truth 10)", flush=True)
    speed.rotor_angle_from_events = through
    step = write_record(folder, "step", raw_record(loop, sample_rate=10000, e_r=9e-6, beta=1.0, noise=0.2e-6,
                                                   rpm0=2000, rpm1=20000, duration=9.0, seed=11))
    est = calibrate_files([step], fit="kp,ki,kd", blocks=False).estimates
    print("the step keyphasor of tests/test_model_fit.py's run-up (the angle smoothed through the events): " + ", ".join(
        f"{n} {e['value']:.4g} [{e['interval_95'][0]:.4g}, {e['interval_95'][1]:.4g}]" for n, e in est.items()))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("identify", "compare", "tracking", "calibrate"))
    ap.add_argument("--seeds", type=int, default=None)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    if args.what == "identify":
        identify_coverage(args.seeds or 12)
    elif args.what == "compare":
        compare_coverage(args.seeds or 10)
    elif args.what == "tracking":
        tracking()
    else:
        calibrate_angles()


if __name__ == "__main__":
    main()
