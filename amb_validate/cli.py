"""Command-line interface: ``amb-validate`` (also ``python -m amb_validate``).

Thin by design: each command parses its options, calls the public API and turns the library's own
errors (:class:`amb_validate.errors.AmbValidateError`) into one clean line on stderr and exit code 2.
Anything else escaping is a bug and keeps its traceback.
"""

from __future__ import annotations

import functools
import sys
import warnings

import click

from amb_validate.errors import AmbValidateError, AmbValidateWarning

EXIT_OK = 0
EXIT_TOLERANCE_EXCEEDED = 1
EXIT_BAD_INPUT = 2


def _clean_errors(func):
    """Run a command body; library errors become ``amb-validate: error: ...`` and exit 2."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with warnings.catch_warnings():
            warnings.simplefilter("always", AmbValidateWarning)
            warnings.showwarning = _show_warning
            try:
                return func(*args, **kwargs)
            except AmbValidateError as exc:
                click.echo(f"amb-validate: error: {exc}", err=True)
                sys.exit(EXIT_BAD_INPUT)
            except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
                click.echo(f"amb-validate: error: {exc.filename or ''}: {exc.strerror}", err=True)
                sys.exit(EXIT_BAD_INPUT)

    return wrapper


def _show_warning(message, category, filename, lineno, file=None, line=None):
    click.echo(f"amb-validate: warning: {message}", err=True)


_NO_ARGS_IS_HELP = getattr(click.exceptions, "NoArgsIsHelpError", ())  # click >= 8.2


class _OneLineUsageErrors(click.Group):
    """Click's own usage errors (a non-number for a float option, a directory where a file is wanted, a
    missing argument) in the project's form: one ``amb-validate: error:`` line and exit code 2, like
    the library's errors, instead of click's three lines of usage."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode, **extra)
        try:
            code = super().main(args, prog_name, complete_var, False, **extra)
        except _NO_ARGS_IS_HELP as exc:  # bare `amb-validate`: the help text, as click shows it
            exc.show()
            sys.exit(exc.exit_code)
        except click.ClickException as exc:
            where = f"{exc.ctx.command_path}: " if getattr(exc, "ctx", None) is not None else ""
            hint = f" (see {exc.ctx.command_path} --help)" if isinstance(exc, click.UsageError) and exc.ctx else ""
            click.echo(f"amb-validate: error: {where}{' '.join(exc.format_message().split())}{hint}", err=True)
            sys.exit(EXIT_BAD_INPUT if isinstance(exc, click.UsageError) else exc.exit_code)
        except click.Abort:
            click.echo("Aborted!", err=True)
            sys.exit(1)
        sys.exit(code if isinstance(code, int) else 0)


@click.group(cls=_OneLineUsageErrors, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="amb_validate")
def cli():
    """Read AMB rig recordings, simulate the reference model and compare the two."""


def main(argv=None):
    """Entry point of the console script."""
    cli.main(args=argv, prog_name="amb-validate")


def _parse_model_options(items, flag: str = "--option") -> dict:
    """``NAME=VALUE`` strings -> dict of model options (``ModelOptions``); true/false become booleans."""
    from amb_validate.errors import ParameterError

    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise ParameterError(f"{flag} {item!r}: expected NAME=VALUE, e.g. amb_force_law=pid_nonlinear")
        text = value.strip()
        out[name.strip()] = {"true": True, "false": False}.get(text.lower(), text)
    return out


def _csv_options(command):
    """--csv-rate / --csv-channels: what a header-less CSV export does not say about itself."""
    command = click.option("--csv-channels", "csv_channels", default=None, metavar="NAME,NAME,...",
                           help="Header-less CSV only: the channel names of the columns, comma-separated.")(command)
    return click.option("--csv-rate", "csv_rate", type=float, default=None, metavar="HZ",
                        help="Header-less CSV only: the sample rate [Hz].")(command)


def _read_kwargs(path, csv_rate, csv_channels) -> dict:
    """Keyword arguments of ``amb_validate.io.read`` for ``path``: the CSV options for CSV files only."""
    from amb_validate.errors import InputError
    from amb_validate.io import detect_format

    given = csv_rate is not None or csv_channels is not None
    try:
        is_csv = detect_format(path) == "csv"
    except InputError:
        is_csv = False  # read() reports the file's problem itself
    if not is_csv:
        if given:
            click.echo(f"amb-validate: warning: {path}: --csv-rate/--csv-channels ignored (not a CSV file)", err=True)
        return {}
    channels = [c.strip() for c in (csv_channels or "").split(",") if c.strip()]
    if csv_rate is None or not channels:
        raise InputError(f"{path}: CSV exports have no header; give both --csv-rate HZ and --csv-channels NAME,NAME,...")
    return {"sample_rate": csv_rate, "channels": channels}


# --- commands -------------------------------------------------------------------------------
# Each command: @cli.command(...) + @_clean_errors, options parsed here, work done by the library.
# (Edit only your own command's block; add new ones above the END marker with str_replace.)

# --- info (owner: calibration) ---


def _fmt_number(value, spec: str = ".6g") -> str:
    return "-" if value is None else format(value, spec)


def _fmt_flags(entry: dict) -> str:
    """Non-zero flags of one channel, e.g. ``nan 3, clipped 12``; ``-`` if none."""
    parts = [f"{flag} {item['count']}" for flag, item in entry.items()
             if isinstance(item, dict) and item.get("count")]
    return ", ".join(parts) or "-"


def _info_table(info: dict) -> str:
    """Human-readable form of :func:`amb_validate.calibration.file_info` (µm and r/min only here)."""
    status = info["file_status"] or "unknown"
    lines = [
        f"file         {info['file']}",
        f"format       {info['format'] or '?'} ({status})",
        f"start time   {info['start_time'] or 'unknown'}",
        f"samples      {info['samples']} at {_fmt_number(info['sample_rate'])} Hz, "
        f"duration {_fmt_number(info['duration'])} s",
        f"units        {', '.join(u or '(none)' for u in info['units']) or '-'}",
    ]
    if info["speed_rpm"] is not None:
        revs = f", {info['revolutions']} revolutions" if info["revolutions"] else ""
        lines.append(f"speed        {info['speed_rpm']:.6g} r/min ({info['speed_source']}{revs})")
    else:
        lines.append("speed        unknown (no keyphasor via --rig, no speed_rpm/rpm property in the file)")
    if info["rig"]:
        lines.append(f"rig          {info['rig']['file']}")
    if info["synthetic"] is not None:
        lines.append(f"synthetic    {info['synthetic']}")
    if len(info["time_bases"]) > 1:
        bases = "; ".join(f"{b['dim']}: {b['samples']} at {_fmt_number(b['sample_rate'])} Hz" for b in info["time_bases"])
        lines.append(f"time bases   {bases}")
    header = ("channel", "role", "units", "samples", "rate [Hz]", "min", "max", "flags")
    rows = [
        (c["name"], c["role"] or "-", c["units"] or "-", str(c["samples"]), _fmt_number(c["sample_rate"]),
         _fmt_number(c["min"]), _fmt_number(c["max"]), _fmt_flags(info["quality_flags"].get(c["name"], {})))
        for c in info["channels"]
    ]
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    lines.append("")
    for row in [header, *rows]:
        lines.append("  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())
    return "\n".join(lines)


@cli.command("info")
@click.argument("file", type=click.Path(dir_okay=True, path_type=str))
@click.option("--rig", "rig_path", type=click.Path(path_type=str), default=None,
              help="Rig description (TOML): channel roles, DAQ range, linear ranges, speed from the keyphasor.")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output (keys: docs/info_json.md).")
@_csv_options
@_clean_errors
def info_command(file, rig_path, as_json, csv_rate, csv_channels):
    """Channels, sample rate, duration, file status, quality flags and speed of a recording FILE."""
    import json

    from amb_validate.calibration import file_info, load_rig
    from amb_validate.io import read

    rig = load_rig(rig_path) if rig_path else None
    raw = read(file, **_read_kwargs(file, csv_rate, csv_channels))
    try:
        info = file_info(raw, rig)
    finally:
        raw.close()
    click.echo(json.dumps(info, indent=2) if as_json else _info_table(info))


# --- compare (owner: compare/report) ---

_NETCDF_SUFFIXES = (".nc", ".nc4", ".netcdf", ".cdf")


def _parse_window(text):
    """``T0:T1`` [s] -> (t0, t1); one clear error otherwise."""
    from amb_validate.errors import InputError

    if text is None:
        return None
    try:
        t0, t1 = (float(v) for v in text.split(":"))
    except ValueError:
        raise InputError(f"--window {text!r}: expected T0:T1 in seconds, e.g. 0.02:0.1") from None
    return t0, t1


def _parse_tolerances(items) -> dict:
    from amb_validate.errors import InputError

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise InputError(f"--tolerance {item!r}: expected KEY=VALUE, e.g. ptp_rel=0.1")
        try:
            out[key.strip()] = float(value)
        except ValueError:
            raise InputError(f"--tolerance {item!r}: {value!r} is not a number") from None
    return out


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


@cli.command("compare")
@click.argument("measured", type=click.Path(dir_okay=True, path_type=str))
@click.option("--sim", "run_sim", is_flag=True,
              help="Run the reference model at MEASURED's speed and sample times (with blocks) and compare; "
                   "with --baseline also without blocks at the baseline's speed and sample times.")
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
def compare_command(measured, run_sim, simulated_path, baseline_path, measured_without_blocks, rig_path,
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
        options = {"sim": run_sim, "run_in_s": run_in if run_sim else None, "model_options": model_options,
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


# --- synth (owner: rig emulator) ---


@cli.command("synth")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False),
              help="Output recording (.tdms or .lvm).")
@click.option("--params", "params_file", type=click.Path(dir_okay=False), default=None,
              help="Model parameter TOML (default: data/params/paper.toml).")
@click.option("--rpm", type=float, default=12000.0, show_default=True, help="Shaft speed [r/min].")
@click.option("--t-end", type=float, default=0.2, show_default=True, help="Record length [s].")
@click.option("--no-blocks", is_flag=True, help="Simulate without the assault blocks.")
@click.option("--noise-um", type=float, default=0.2, show_default=True,
              help="White probe noise [µm RMS] per probe.")
@click.option("--seed", type=int, default=0, show_default=True, help="Noise seed.")
@click.option("--drift-rpm-per-s", type=float, default=0.0, show_default=True,
              help="Speed drift [r/min per s], emulated by a time warp (an approximation).")
@click.option("--format", "fmt", type=click.Choice(["tdms", "lvm"]), default=None,
              help="Output format (default: from the suffix of --out).")
@click.option("--sample-rate", type=float, default=20000.0, show_default=True, help="Board sample rate [Hz].")
@click.option("--settle", type=float, default=1.0, show_default=True,
              help="Run-in simulated and discarded before the record [s], so that the record is in "
                   "steady state as a rig's would be (the PID integral settles with ~0.14 s); 0 records "
                   "from the moment the bearings switch on.")
@click.option("--option", "model_options", multiple=True, metavar="NAME=VALUE",
              help="Model option on top of amb_force_law=pid_nonlinear (repeatable).")
@click.option("--rig-out", type=click.Path(dir_okay=False), default=None,
              help="Also write the matching rig description file (TOML).")
@click.option("--overwrite", is_flag=True, help="Replace existing output files.")
@_clean_errors
def synth(out, params_file, rpm, t_end, no_blocks, noise_um, seed, drift_rpm_per_s, fmt, sample_rate,
          settle, model_options, rig_out, overwrite):
    """Make a synthetic rig recording: simulation + emulated probes, keyphasor and NI-9215 board."""
    import math as _math
    from pathlib import Path as _Path

    from amb_validate import export, rig
    from amb_validate.errors import InputError

    if not (_math.isfinite(noise_um) and noise_um >= 0):
        raise InputError(f"--noise-um must be >= 0, got {noise_um!r}")
    out_path = _Path(out)
    export.output_format(out_path.absolute(), fmt)  # fail on a bad suffix before simulating
    if rig_out and _Path(rig_out).absolute() == out_path.absolute():
        raise InputError(f"{out_path.absolute()}: --out and --rig-out name the same file")
    if params_file and any(_Path(t).absolute() == _Path(params_file).absolute() for t in [out, rig_out] if t):
        raise InputError(f"{_Path(params_file).absolute()}: an output would overwrite the parameter file --params")
    for target in [out_path] + ([_Path(rig_out)] if rig_out else []):  # before the simulation, not after
        if not target.absolute().parent.is_dir():
            raise InputError(f"{target.absolute()}: output folder {target.absolute().parent} does not exist")
        if target.exists() and not overwrite:
            raise InputError(f"{target.absolute()}: file exists; choose another name or pass --overwrite")
    chain = rig.SensorChain(probe_noise=noise_um * 1e-6)
    # the command in canonical form (output by file name only), recorded in the file
    command = (f"amb-validate synth --out {out_path.name}"
               + (f" --params {params_file}" if params_file else "")
               + f" --rpm {rpm:g} --t-end {t_end:g}" + (" --no-blocks" if no_blocks else "")
               + f" --noise-um {noise_um:g} --seed {seed} --drift-rpm-per-s {drift_rpm_per_s:g}"
               + f" --sample-rate {sample_rate:g} --settle {settle:g}"
               + "".join(f" --option {o}" for o in model_options) + (f" --format {fmt}" if fmt else ""))
    raw = rig.emulate(params_file, rpm=rpm, t_end=t_end, sample_rate=sample_rate, blocks=not no_blocks,
                      chain=chain, seed=seed, drift_rpm_per_s=drift_rpm_per_s, settle=settle,
                      options=_parse_model_options(model_options), properties={"command": command})
    written = export.write_recording(raw, out_path, format=fmt, overwrite=overwrite)
    figures = rig.noise_figures(chain)
    click.echo(f"wrote {written} ({written.stat().st_size} bytes): {raw.sizes['time']} samples at "
               f"{sample_rate:g} Hz x {len(raw.data_vars)} channels ({', '.join(raw.data_vars)})")
    click.echo(f"synthetic: {raw.attrs['synthetic']}")
    click.echo(f"chain: {chain.sensitivity * 1e-3:g} mV/um, zero gap {chain.zero_gap_voltage:g} V, probes at "
               f"{', '.join(f'{_math.degrees(a):g}' for a in chain.probe_angles)} deg, noise "
               f"{noise_um:g} um RMS; board LSB {figures['lsb_V'] * 1e6:.1f} uV = "
               f"{figures['lsb_m'] * 1e9:.1f} nm, quantisation {figures['quantisation_rms_m'] * 1e9:.1f} nm RMS; "
               f"expected total {figures['total_rms_per_probe_m'] * 1e6:.3f} um RMS per probe")
    if rig_out:
        rig_path = rig.write_rig_file(rig_out, chain, overwrite=overwrite)
        click.echo(f"wrote rig file {rig_path}")


# --- simulate (owner: simulator) ---


@cli.command("simulate")
@click.option("--params", "params_path", type=click.Path(dir_okay=False, path_type=str), default=None,
              help="Model parameter file (TOML); default data/params/paper.toml.")
@click.option("--rpm", type=float, default=None, help="Shaft speed [r/min] (default: the parameter file's, 12000).")
@click.option("--t-end", "t_end", type=float, default=None, help="Simulated time [s] (default: the file's, 0.1).")
@click.option("--no-blocks", is_flag=True, help="Simulate without the assault blocks.")
@click.option("--option", "option_items", multiple=True, metavar="NAME=VALUE",
              help="Model option, repeatable, e.g. holes_rotate=false, amb_force_law=pid (see ModelOptions).")
@click.option("--sample-rate", type=float, default=50000.0, show_default=True, help="Output sample rate [Hz].")
@click.option("--rtol", type=float, default=1e-6, show_default=True, help="Relative tolerance.")
@click.option("--atol", type=float, default=1e-10, show_default=True, help="Absolute tolerance [m].")
@click.option("--all-outputs", is_flag=True,
              help="Also store block positions, contact forces and bearing forces (larger file).")
@click.option("--out", "out_path", required=True, type=click.Path(dir_okay=False, path_type=str),
              help="Output netCDF file (common data model, kind = simulated).")
@click.option("--overwrite", is_flag=True, help="Replace an existing output file.")
@_clean_errors
def simulate_command(params_path, rpm, t_end, no_blocks, option_items, sample_rate, rtol, atol, all_outputs,
                     out_path, overwrite):
    """Simulate the rotor-AMB-assault-block model and write the run as netCDF."""
    from pathlib import Path

    import numpy as np

    from amb_validate.errors import InputError
    from amb_validate.model.params import load_params
    from amb_validate.sim.simulate import DEFAULT_OUTPUTS, OUTPUTS, simulate

    out = Path(out_path)
    if out.exists() and not overwrite:
        raise InputError(f"{out.absolute()}: file exists; choose another name or pass --overwrite")
    if params_path is not None and out.absolute() == Path(params_path).absolute():
        raise InputError(f"{out.absolute()}: --out would overwrite the parameter file")
    params = load_params(params_path, options=_parse_model_options(option_items) or None)
    result = simulate(params, rpm=rpm, t_end=t_end, sample_rate=sample_rate, blocks=not no_blocks, rtol=rtol,
                      atol=atol, outputs=OUTPUTS if all_outputs else DEFAULT_OUTPUTS, progress=None)
    result.save(out)
    x = result.displacement[:, 0, 0]
    steady = result.time >= 0.5 * result.time[-1]
    s = result.stats
    click.echo(f"wrote {out}  ({len(result.time)} samples, {s['steps']} steps, {s['rhs_evaluations']} RHS "
               f"evaluations, {s['impacts']} impacts, {s['wall_time']:.3g} s)")
    click.echo(f"left x peak-to-peak over the second half: {1e6 * float(np.ptp(x[steady])):.3f} µm")


# --- END of commands ---
