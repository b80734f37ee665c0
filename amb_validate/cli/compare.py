"""``amb-validate compare``: a recording against the model or another record."""

from __future__ import annotations

import sys

import click

from amb_validate.cli._common import (
    EXIT_TOLERANCE_EXCEEDED,
    _clean_errors,
    _csv_options,
    _parse_model_options,
    _parse_tolerances,
    _parse_window,
    _read_kwargs,
)

_NETCDF_SUFFIXES = (".nc", ".nc4", ".netcdf", ".cdf")

def _read_record(path, rig, rpm, read_kwargs=None):
    """A file as a common-data-model Dataset: netCDF files holding ``displacement`` as they are, raw
    recordings (TDMS/LVM/CSV, volts) through the rig file."""

    import xarray as xr

    from amb_validate.calibration import to_displacement
    from amb_validate.errors import FormatError, InputError
    from amb_validate.io import read
    from amb_validate.io._files import checked_file

    p = checked_file(path)
    if p.suffix.lower() in _NETCDF_SUFFIXES:
        try:
            ds = xr.load_dataset(p)
        except (OSError, ValueError) as exc:
            reason = " ".join(str(exc).split())  # xarray's messages span lines: keep the error one line
            raise FormatError(f"{p}: cannot be read as netCDF ({reason[:200]})") from None
        if "displacement" not in ds.variables:
            raise InputError(f"{p}: netCDF file has no 'displacement' variable (not a record in the common data model)")
        if ds.attrs.get("source_file") and ds.attrs["source_file"] != str(p):
            ds.attrs["origin_source_file"] = ds.attrs["source_file"]
        ds.attrs["source_file"] = str(p)
        if rpm is not None:
            ds.attrs["speed_rpm"] = float(rpm)
        return ds
    raw = read(p, **(read_kwargs or {}))
    if "displacement" in raw.variables:
        return raw
    if rig is None:
        raise InputError(f"{p}: is a raw recording in volts; give the rig file with --rig FILE (probe channels "
                         "and sensitivities; recordings made by `amb-validate synth` use data/rigs/emulator_rig.toml)")
    ds = to_displacement(raw, rig, speed_rpm=rpm)
    _check_rpm_against_keyphasor(ds, rpm, p)
    _refuse_dead_probes(ds, rig, p)
    return ds


def _refuse_dead_probes(ds, rig, path):
    """A probe channel holding one value throughout (dead, unplugged or railed) gives no displacement:
    its plane's metrics would be numbers about nothing, so the comparison stops here."""
    import json

    from amb_validate.errors import ChannelError

    flags = json.loads(ds.attrs.get("quality_flags") or "{}")
    dead = [p.channel for p in rig.probes if (flags.get(p.channel, {}).get("constant") or {}).get("count")]
    if dead:
        raise ChannelError(f"{path}: probe channel(s) {', '.join(map(repr, dead))} hold one constant value "
                           "(dead, unplugged or railed probe): nothing to compare")


def _check_rpm_against_keyphasor(ds, rpm, path):
    """--rpm on a recording with a keyphasor: the shaft angle comes from the keyphasor, so a speed that
    contradicts it would compare the measurement with a simulation at another speed (refused)."""
    from amb_validate.errors import InputError

    if rpm is None or "speed_per_revolution" not in ds.variables:
        return
    measured = float(ds["speed_per_revolution"].mean())
    if abs(float(rpm) - measured) > 0.01 * measured:
        raise InputError(f"{path}: --rpm {float(rpm):g} contradicts the keyphasor's {measured:.6g} r/min by more "
                         "than 1 %; --rpm is for recordings without a keyphasor")


def _matched_simulation(record, params, *, blocks, window, rpm, run_in):
    """The reference model at ``record``'s speed and sample times (only up to the end of the comparison
    window, plus two revolutions), after ``run_in`` [s] of simulated time that is discarded.

    A recording is in steady state, a simulation starts from the model's initial state (rotor centred,
    bearings just switched on; the PID integral then settles with a time constant of about 0.14 s), so
    the run-in plays the part of the time the rig ran before the recording started.  ``run_in = 0``
    is :func:`simulate_matched` as is (the paper's "0 to 0.1 s after AMB works").
    """
    import importlib

    import numpy as np

    sim = importlib.import_module("amb_validate.sim.simulate")
    t = np.asarray(record["time"].values, dtype=float)
    speed = rpm if rpm is not None else sim.measured_speed_rpm(record)
    if window is not None:
        t_stop = window[1] + 2 * 60.0 / float(speed)  # a little margin past the window end
        if t_stop < t[-1]:
            record = record.isel(time=slice(0, int(np.searchsorted(t, t_stop)) + 1))
            t = t[: record.sizes["time"]]
    if run_in <= 0:
        return sim.simulate_matched(record, params, blocks=blocks, rpm=speed).to_dataset()
    fs = (t.size - 1) / (t[-1] - t[0])
    sim.check_sample_count(int(round(run_in * fs)) + t.size, f"--run-in {run_in:g} s + the record at {fs:g} Hz")
    n_run = int(round(run_in * fs))
    t_out = np.concatenate([np.arange(n_run) / fs, n_run / fs + (t - t[0])])
    ds = sim.simulate(params, rpm=speed, t_out=t_out, blocks=blocks).to_dataset()
    ds = ds.isel(time=slice(n_run, None)).assign_coords(time=("time", t, {"units": "s"}))
    ds.attrs["run_in_s"] = n_run / fs
    return ds


@click.command("compare")
@click.argument("measured", type=click.Path(dir_okay=True, path_type=str))
@click.option("--sim", "run_sim", is_flag=True,
              help="Run the reference model at MEASURED's speed and sample times (with blocks) and compare; "
                   "with --baseline also without blocks at the baseline's speed and sample times.")
@click.option("--identified", is_flag=True,
              help="With --sim: identify MEASURED's unbalance (Kalman filter, as `identify`) and simulate with it.")
@click.option("--simulated", "simulated_path", type=click.Path(path_type=str), default=None,
              help="Compare with this record instead of running the model (a saved simulation .nc, or a "
                   "second recording).")
@click.option("--baseline", "baseline_path", type=click.Path(path_type=str), default=None,
              help="Recording of the same rig WITHOUT assault blocks: reductions 1 - with/without.")
@click.option("--no-blocks", "measured_without_blocks", is_flag=True,
              help="MEASURED itself was recorded without assault blocks: --sim simulates without them "
                   "(not with --baseline).")
@click.option("--rig", "rig_path", type=click.Path(path_type=str), default=None,
              help="Rig file (TOML) turning raw volts into displacement; required for TDMS/LVM/CSV recordings.")
@click.option("--params", "params_path", type=click.Path(path_type=str), default=None,
              help="Model parameter file (TOML); default data/params/paper.toml.")
@click.option("--model-option", "model_option_items", multiple=True, metavar="KEY=VALUE",
              help="Override a model option of the parameter file, repeatable, e.g. "
                   "amb_force_law=pid_nonlinear (the options: docs/model_equations.md).")
@click.option("--run-in", "run_in", type=float, default=1.0, show_default=True,
              help="Simulated time [s] before the record starts, discarded (the rig ran before it was "
                   "recorded); 0 = start at the record's first sample from the model's initial state.")
@click.option("--rpm", type=float, default=None,
              help="Shaft speed [r/min] of recordings without a keyphasor (overrides file metadata; must agree with a keyphasor within 1 %).")
@click.option("--window", "window_text", default=None, metavar="T0:T1",
              help="Time window [s] compared in every record (default: from --settle to the end).")
@click.option("--settle", type=float, default=0.02, show_default=True,
              help="Start of the default window [s] (skips the simulation's start-up).")
@click.option("--tolerance", "tolerance_items", multiple=True, metavar="KEY=VALUE",
              help="Pass/fail limit, repeatable: ptp_rel, ptp_rev_rel, smax_rel, amp_1x_rel, phase_deg, "
                   "semi_axes_rel, tilt_deg, mean_offset_m, lsd_db, reduction_abs.")
@click.option("--channel", "channels", multiple=True, metavar="PLANE.AXIS",
              help="Channels the tolerances check and the table shows, repeatable (default all), e.g. left.x.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=str), default=None,
              help="Write comparison.json, comparison.nc, PNG figures and report.html here (created if missing).")
@click.option("--json", "as_json", is_flag=True, help="Print the comparison as JSON instead of the table.")
@_csv_options
@_clean_errors
def command(measured, run_sim, identified, simulated_path, baseline_path, measured_without_blocks, rig_path,
                    params_path, model_option_items, run_in, rpm, window_text, settle, tolerance_items, channels, out_dir, as_json,
                    csv_rate, csv_channels):
    """Compare recording MEASURED with the reference model (or another record).

    \b
    What is compared:
      --sim                  MEASURED vs the matched simulation (with blocks)
      --sim --baseline B     also B vs the matched simulation without blocks,
                             and the reductions 1 - with/without, measured next
                             to simulated and the paper's 30 % / 35 % (left x p-p)
      --simulated FILE       MEASURED vs FILE (no model run)
      --baseline B only      the measured reductions (B = without blocks)
      nothing                a summary of MEASURED alone
    Records are aligned on a common steady-state window of whole keyphasor
    revolutions at a common sample rate; differences are simulated relative to
    measured.  Raw recordings (TDMS/LVM, and CSV with --csv-rate/--csv-channels) need --rig; netCDF records in the
    common data model (e.g. a saved simulation) do not.

    \b
    Exit status: 0 done (tolerances met or none given), 1 a tolerance is
    exceeded, 2 bad input.
    """

    from tqdm import tqdm

    from amb_validate.calibration import load_rig
    from amb_validate.compare import compare
    from amb_validate.errors import InputError
    from amb_validate.report.provenance import collect

    if run_sim and simulated_path:
        raise InputError("--sim and --simulated exclude each other (run the model, or compare with a file)")
    window = _parse_window(window_text)
    tolerances = _parse_tolerances(tolerance_items)
    if tolerances and not (run_sim or simulated_path):
        raise InputError("--tolerance needs something to compare with: add --sim or --simulated FILE")
    if not (run_in >= 0 and run_in < float("inf")):
        raise InputError(f"--run-in {run_in:g}: must be a finite time >= 0 [s]")
    model_options = _parse_model_options(model_option_items, "--model-option")
    if identified and not run_sim:
        raise InputError("--identified needs --sim (it changes the model that is run)")
    if model_options and not run_sim:
        raise InputError("--model-option needs --sim (it changes the model that is run)")
    if measured_without_blocks and (baseline_path or not run_sim):
        raise InputError("--no-blocks needs --sim and no --baseline (with --baseline, MEASURED is the run "
                         "with blocks)")
    steps = 2 + bool(baseline_path) + bool(run_sim) * (1 + bool(baseline_path)) + bool(out_dir)
    with tqdm(total=steps, desc="compare", unit="step", file=sys.stderr, disable=None, leave=False) as bar:
        def step(what):
            bar.set_postfix_str(what)
            bar.update(0)

        step("reading")
        rig = load_rig(rig_path) if rig_path else None
        meas = _read_record(measured, rig, rpm, _read_kwargs(measured, csv_rate, csv_channels))
        bar.update(1)
        base = sim = base_sim = None
        params = None
        if baseline_path:
            step("reading baseline")
            base = _read_record(baseline_path, rig, rpm, _read_kwargs(baseline_path, csv_rate, csv_channels))
            bar.update(1)
        if simulated_path:
            sim = _read_record(simulated_path, rig, rpm, _read_kwargs(simulated_path, csv_rate, csv_channels))
        if run_sim:
            from amb_validate.model.params import load_params

            params = load_params(params_path, options=model_options or None)
            with_blocks = not measured_without_blocks
            if identified:
                from amb_validate.ident import identified_params

                step("identifying the unbalance")
                params, ident = identified_params(meas, params, blocks=with_blocks, window=window)
                click.echo(f"identified: {ident!r}", err=True)
            step("simulating with blocks" if with_blocks else "simulating without blocks")
            sim = _matched_simulation(meas, params, blocks=with_blocks, window=window, rpm=rpm, run_in=run_in)
            bar.update(1)
            if base is not None:
                step("simulating without blocks")
                base_sim = _matched_simulation(base, params, blocks=False, window=window, rpm=rpm, run_in=run_in)
                bar.update(1)
        step("comparing")
        cmp = compare(meas, sim, baseline_measured=base, baseline_simulated=base_sim, window=window,
                      settle=settle, tolerances=tolerances or None, channels=list(channels) or None)
        bar.update(1)
        options = {"sim": run_sim, "identified": identified, "run_in_s": run_in if run_sim else None, "model_options": model_options,
                   "window": window, "settle": settle, "rpm": rpm, "tolerances": tolerances,
                   "channels": list(channels), "alignment": cmp.options}
        cmp.provenance = collect({"measured": measured, "baseline_measured": baseline_path,
                                  "simulated": simulated_path},
                                 params=(params.source_file or params_path) if params is not None else None,
                                 rig=rig_path, options=options, argv=sys.argv)
        written = None
        if out_dir:
            step("writing report")
            written = cmp.save(out_dir, provenance=cmp.provenance)
            bar.update(1)
    if as_json:
        click.echo(cmp.to_json())
    else:
        click.echo(cmp.table(list(channels) or None))
        if written:
            click.echo(f"\nreport: {written['html']}")
    if cmp.passed is False:
        sys.exit(EXIT_TOLERANCE_EXCEEDED)

