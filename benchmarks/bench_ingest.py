"""Ingest benchmark: ``amb_validate.read`` (+ calibration) against npTDMS's own read of the same file.

    python benchmarks/bench_ingest.py [--seconds 60] [--rate 100000] [--repeats 3]

Writes a 4-channel int16 TDMS file with NI linear scaling (``--seconds`` × ``--rate`` samples per
channel, 1-s segments, as a DAQ logging loop writes) into a temporary directory, then times, each in a
fresh subprocess so time and memory are isolated:

* ``nptdms``        ``TdmsFile.read(path)`` + ``channel[:]`` for every channel (scaled float64 values:
  the same data ``read`` returns, the fair reference);
* ``nptdms_raw``    ``TdmsFile.read(path)`` only (raw int16 codes, no scaling; for orientation);
* ``amb_read``      ``amb_validate.read(path)`` (values in memory);
* ``amb_read_cal``  ``amb_validate.read`` + ``load_rig`` + ``to_displacement`` (4-probe rig);
* ``amb_read_displacement``  ``load_rig`` + ``read_displacement`` (the same result, calibrated straight
  from the raw int16 codes: no float volts array);
* ``amb_lazy_1s``   ``read(path, memory_budget=0)`` (streaming mode) and one 1-s window of all channels.

Each is repeated ``--repeats`` times; the table gives the median wall time, the ratio to ``nptdms``
(also the best run, less sensitive to other load on the machine) and the median peak memory increase (``ru_maxrss`` after minus before the measured call, in the
subprocess).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CHANNELS = ("left_x", "left_y", "right_x", "right_y")
GROUP = "Displacement"
SLOPE = 10.0 / 32767.0  # ±10 V over 16 bit, as the NI-9215

RIG_TOML = """
name = "benchmark rig: 4 probes, 20 mV/um, 2.5 V zero gap"
[daq]
model = "NI-9215"
input_range = {{ value = 10.4, unit = "V" }}
adc_bits = 16
{probes}
"""

PROBE_TOML = """
[[probe]]
channel = "{group}/{name}"
plane = "{plane}"
axis = "{axis}"
sensitivity = {{ value = 20, unit = "mV/um" }}
zero_gap_voltage = {{ value = 2.5, unit = "V" }}
sign = 1
"""


def write_tdms(path: Path, seconds: float, rate: float) -> None:
    """4 channels of int16 codes (2.5 V ± noise and a 1x-speed sine), NI linear scaling, 1-s segments."""
    import numpy as np
    from nptdms import ChannelObject, TdmsWriter

    rng = np.random.default_rng(20240601)
    per_segment = int(rate)
    n_segments = max(1, int(round(seconds)))
    properties = {
        "NI_Number_Of_Scales": 2,
        "NI_Scale[1]_Scale_Type": "Linear",
        "NI_Scale[1]_Linear_Slope": SLOPE,
        "NI_Scale[1]_Linear_Y_Intercept": 0.0,
        "NI_Scaling_Status": "unscaled",
        "unit_string": "Volts",
        "wf_increment": 1.0 / rate,
        "wf_start_offset": 0.0,
    }
    t = np.arange(per_segment) / rate
    with TdmsWriter(str(path)) as writer:
        for s in range(n_segments):
            objects = []
            for k, name in enumerate(CHANNELS):
                volts = 2.5 + 0.5 * np.sin(2 * np.pi * 100.0 * (t + s) + k) + 0.01 * rng.standard_normal(per_segment)
                codes = np.round(volts / SLOPE).astype(np.int16)
                objects.append(ChannelObject(GROUP, name, codes, properties=properties if s == 0 else {}))
            writer.write_segment(objects)


def write_rig(path: Path) -> None:
    slots = [("left", "x"), ("left", "y"), ("right", "x"), ("right", "y")]
    probes = "".join(
        PROBE_TOML.format(group=GROUP, name=name, plane=plane, axis=axis)
        for name, (plane, axis) in zip(CHANNELS, slots)
    )
    path.write_text(RIG_TOML.format(probes=probes))


# --- worker (runs in a subprocess) -------------------------------------------------------------


def _maxrss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def worker(mode: str, tdms_path: str, rig_path: str) -> dict:
    import numpy as np
    import nptdms
    import xarray  # noqa: F401  (imported before the baseline so import cost is not counted)

    import amb_validate
    import amb_validate.io.tdms  # noqa: F401  (import cost excluded, as npTDMS's is)

    calibration = None
    if mode in ("amb_read_cal", "amb_read_displacement"):
        import amb_validate.calibration as calibration
    before = _maxrss_mib()
    start = time.perf_counter()
    if mode == "nptdms":
        tdms = nptdms.TdmsFile.read(tdms_path)
        values = [channel[:] for group in tdms.groups() for channel in group.channels()]
        checksum = float(sum(v[-1] for v in values))
    elif mode == "nptdms_raw":
        tdms = nptdms.TdmsFile.read(tdms_path)
        checksum = float(sum(int(c.raw_data[-1]) for g in tdms.groups() for c in g.channels()))
    elif mode == "amb_read":
        ds = amb_validate.read(tdms_path)
        checksum = float(sum(ds[v].values[-1] for v in ds.data_vars))
    elif mode == "amb_read_cal":
        ds = amb_validate.read(tdms_path)
        rig = calibration.load_rig(rig_path)
        out = calibration.to_displacement(ds, rig, warn=False)
        checksum = float(np.asarray(out["displacement"].values)[-1].sum())
    elif mode == "amb_read_displacement":
        rig = calibration.load_rig(rig_path)
        out = calibration.read_displacement(tdms_path, rig, warn=False)
        checksum = float(np.asarray(out["displacement"].values)[-1].sum())
    elif mode == "amb_lazy_1s":
        with amb_validate.read(tdms_path, memory_budget=0) as ds:
            rate = ds.attrs["sample_rate"]
            window = ds.isel(time=slice(int(10 * rate), int(11 * rate))).load()
            checksum = float(sum(window[v].values[-1] for v in window.data_vars))
    else:
        raise SystemExit(f"unknown mode {mode!r}")
    seconds = time.perf_counter() - start
    return {"mode": mode, "seconds": seconds, "peak_mib": _maxrss_mib() - before, "checksum": checksum}


# --- driver -----------------------------------------------------------------------------------


def _run(mode: str, tdms_path: Path, rig_path: Path) -> dict:
    result = subprocess.run(
        [sys.executable, __file__, "--worker", mode, str(tdms_path), str(rig_path)],
        capture_output=True,
        text=True,
        check=False,
    )
    if result.returncode != 0:
        raise SystemExit(f"{mode} failed:\n{result.stderr}")
    return json.loads(result.stdout.strip().splitlines()[-1])


def _have_calibration() -> bool:
    try:
        import amb_validate.calibration as calibration
    except ImportError:
        return False
    return hasattr(calibration, "load_rig") and hasattr(calibration, "to_displacement")


def _have_read_displacement() -> bool:
    try:
        import amb_validate.calibration as calibration
    except ImportError:
        return False
    return hasattr(calibration, "read_displacement")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="record length [s]")
    parser.add_argument("--rate", type=float, default=100_000.0, help="sample rate [Hz]")
    parser.add_argument("--repeats", type=int, default=3, help="runs per measurement (median)")
    parser.add_argument("--worker", nargs=3, metavar=("MODE", "TDMS", "RIG"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(*args.worker)))
        return

    modes = ["nptdms", "nptdms_raw", "amb_read"]
    if _have_calibration():
        modes.append("amb_read_cal")
        if _have_read_displacement():
            modes.append("amb_read_displacement")
    else:  # HOOK: calibration not available yet; add "amb_read_cal" once amb_validate.calibration exists
        print("note: amb_validate.calibration.to_displacement not found; timing read only")
    modes.append("amb_lazy_1s")

    with tempfile.TemporaryDirectory(prefix="amb_bench_") as tmp:
        tdms_path, rig_path = Path(tmp) / "bench.tdms", Path(tmp) / "rig.toml"
        write_tdms(tdms_path, args.seconds, args.rate)
        write_rig(rig_path)
        size_mib = os.path.getsize(tdms_path) / 2**20
        n = int(round(args.seconds)) * int(args.rate)
        print(
            f"file: {len(CHANNELS)} channels x {n} int16 samples ({args.seconds:g} s at {args.rate:g} Hz), "
            f"{size_mib:.1f} MiB; float64 output {len(CHANNELS) * n * 8 / 2**20:.0f} MiB; "
            f"median of {args.repeats} runs, each in its own subprocess"
        )
        results = {mode: [] for mode in modes}
        for _ in range(args.repeats):
            for mode in modes:  # interleaved so that machine load affects every mode alike
                results[mode].append(_run(mode, tdms_path, rig_path))
        reference = statistics.median(r["seconds"] for r in results["nptdms"])
        best_reference = min(r["seconds"] for r in results["nptdms"])
        print(f"{'measurement':<22} {'median [s]':>10} {'ratio':>6} {'min [s]':>8} {'ratio':>6} {'peak mem [MiB]':>15}")
        for mode in modes:
            t = statistics.median(r["seconds"] for r in results[mode])
            best = min(r["seconds"] for r in results[mode])
            mem = statistics.median(r["peak_mib"] for r in results[mode])
            print(f"{mode:<22} {t:10.3f} {t / reference:6.2f} {best:8.3f} {best / best_reference:6.2f} {mem:15.0f}")
        ratio = statistics.median(r["seconds"] for r in results["amb_read"]) / reference
        print(f"amb_read / nptdms = {ratio:.2f} by medians (goal <= 1.5); load average {os.getloadavg()[0]:.1f}")
        if "amb_read_displacement" in results:  # the two calibrations must give the same last sample
            a, b = (results[m][0]["checksum"] for m in ("amb_read_cal", "amb_read_displacement"))
            if abs(a - b) > 1e-12 * max(abs(a), abs(b)):
                print(f"WARNING: amb_read_cal and amb_read_displacement disagree: {a!r} vs {b!r}")
        for mode in ("amb_read_cal", "amb_read_displacement"):
            if mode in results:
                ratio = statistics.median(r["seconds"] for r in results[mode]) / reference
                print(f"{mode} / nptdms = {ratio:.2f} by medians (goal for read + calibration <= 1.5)")


if __name__ == "__main__":
    main()
