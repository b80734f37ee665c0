"""``amb-validate compare``: a recording against the model or another record."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from amb_validate.cli._common import (
    EXIT_TOLERANCE_EXCEEDED,
    _clean_errors,
    _csv_options,
    _csv_settings,
    _note_cold_start,
    _parse_tolerances,
    _parse_window,
    model_flags,
    model_inputs,
)
from amb_validate.cli._validation import validation_from, validation_options


@click.command("compare")
@click.argument("measured", type=click.Path(dir_okay=True, path_type=str))
@click.option("--sim", "run_sim", is_flag=True,
              help="Run the reference model at MEASURED's speed and sample times and compare; with "
                   "--baseline also without blocks at the baseline's.")
@click.option("--identified", is_flag=True,
              help="With --sim: identify MEASURED's unbalance (Kalman filter, as `identify`) and simulate with it.")
@click.option("--simulated", "simulated_path", type=click.Path(path_type=str), default=None,
              help="Compare with this record instead of running the model (a saved simulation .nc, or a "
                   "second recording).")
@click.option("--baseline", "baseline_path", type=click.Path(path_type=str), default=None,
              help="Recording of the same rig WITHOUT assault blocks: reductions 1 - with/without.")
@model_inputs(blocks_help="--sim: simulate MEASURED with/without blocks (default: the rig file's [model], else what "
                           "its properties say, else with; --no-blocks not with --baseline).",
              rig_help="Rig file (TOML) of raw recordings (default: REC.rig.toml beside REC, the file's properties, "
                       "or channel names); its [model] section describes the machine (docs/rigs.md).")
@click.option("--run-in", "run_in", type=float, default=None,
              help="Simulated time [s] before the record, discarded (the rig ran before it was recorded); "
                   "default 1 (simulate_matched's); 0 = the record starts at the initial state.")
@click.option("--rpm", type=float, default=None,
              help="Shaft speed [r/min] of recordings without a keyphasor (must agree with a keyphasor "
                   "within 1 %).")
@click.option("--window", "window_text", default=None, metavar="T0:T1",
              help="Time window [s] compared in every record (default: from --settle to the end).")
@click.option("--settle", type=float, default=0.02, show_default=True,
              help="Start of the default window [s] (skips the simulation's start-up).")
@click.option("--tolerance", "tolerance_items", multiple=True, metavar="KEY=VALUE",
              help="Pass/fail limit, repeatable: ptp_rel, ptp_rev_rel, smax_rel, amp_1x_rel, phase_deg, "
                   "semi_axes_rel, tilt_deg, mean_offset_m, lsd_db, reduction_abs.")
@click.option("--channel", "channels", multiple=True, metavar="PLANE.AXIS",
              help="Channels the tolerances check and the table shows, repeatable (default all), e.g. left.x "
                   "or left_x.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=str), default=None,
              help="Write comparison.json, .nc, PNG figures and report.html into this folder (replaced as "
                   "a whole; never one holding inputs).")
@click.option("--json", "as_json", is_flag=True, help="Print the comparison as JSON instead of the table.")
@_csv_options
@validation_options
@_clean_errors
def command(measured, run_sim, identified, simulated_path, baseline_path, blocks, rig_path, params_path,
            model_option_items, run_in, rpm, window_text, settle, tolerance_items, channels, out_dir, as_json, csv_rate,
            csv_channels, allow_outside_ranges, no_validation, validation_members, validation_k, validation_scheduler,
            unbalance_from):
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
    measured.  Raw recordings (TDMS, LVM, CSV) go through their rig: --rig, a
    REC.rig.toml beside REC, the rig in REC's properties (files made by
    `amb-validate synth`), or channels in µm/mm named left_x, left_y, ...
    A recording made by synth also gives --sim its blocks and model options.

    With --sim a validation budget follows (ASME V&V 20, docs/validation.md):
    per quantity that the unknown unbalance does not decide (sag, orbit shape;
    1X and p-p once the unbalance is known), E = S - D against
    u_val = sqrt(u_num^2 + u_input^2 + u_D^2): consistent, model error, or not
    comparable.  --no-validation skips it.

    \b
    Exit status: 0 done (tolerances met or none given), 1 a tolerance is
    exceeded, 2 bad input.
    """
    from amb_validate.compare import compare_files

    validation = validation_from(no_validation, validation_members, validation_k, validation_scheduler, unbalance_from)
    if run_sim:
        _note_cold_start()
    cmp = compare_files(
        measured, simulate=run_sim, simulated=simulated_path, baseline=baseline_path,
        **model_flags(params_path, rig_path, model_option_items, blocks, allow_outside_ranges), identified=identified, run_in=run_in, rpm=rpm, window=_parse_window(window_text), settle=settle,
        tolerances=_parse_tolerances(tolerance_items), channels=list(channels),
        csv=_csv_settings(csv_rate, csv_channels), out=out_dir, argv=sys.argv, validation=validation)
    if as_json:
        click.echo(cmp.to_json())
    else:
        click.echo(cmp.table(list(channels) or None))
        if cmp.validation is not None:
            click.echo("\n" + cmp.validation.table())
        if out_dir:
            click.echo(f"\nreport: {Path(out_dir) / 'report.html'}")
    if cmp.passed is False:
        sys.exit(EXIT_TOLERANCE_EXCEEDED)
