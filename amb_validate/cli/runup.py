"""``amb-validate runup``: run-up / coast-down analysis of a recording (and of the model through its speed)."""

from __future__ import annotations

import sys

import click

from amb_validate.cli._common import (
    _clean_errors,
    _csv_options,
    _csv_settings,
    _note_cold_start,
    _parse_window,
    echo_notes,
    model_flags,
    model_inputs,
)
from amb_validate.cli._validation import validation_from, validation_options


def _parse_orders(text):
    from amb_validate.errors import InputError
    from amb_validate.limits import check_size

    try:
        orders = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"--orders {text!r}: expected numbers separated by commas, e.g. 1,2") from None
    if not orders or any(not o > 0 for o in orders):
        raise InputError(f"--orders {text!r}: orders must be positive, e.g. 1,2")
    check_size("orders", len(orders), f"--orders {text}: {len(orders)} orders")
    check_size("order", max(orders), f"--orders {text}")
    return orders


def _check_sizes(waterfall_lines, unbalance_angle):
    """What a user can type too large or not a number, refused before anything is imported or read."""
    import math

    from amb_validate.errors import InputError
    from amb_validate.limits import check_size

    check_size("waterfall_lines", waterfall_lines, f"--waterfall-lines {waterfall_lines}")
    if unbalance_angle is not None and not math.isfinite(unbalance_angle):
        raise InputError(f"--unbalance-angle {unbalance_angle}: must be a finite angle [deg]")


@click.command("runup")
@click.argument("measured", type=click.Path(dir_okay=True, path_type=str))
@click.option("--sim", "run_sim", is_flag=True,
              help="Also run the model through MEASURED's speed profile and overlay its curves (dashed).")
@model_inputs(params_help="Model parameter file (TOML); default the rig file's [model] params, else the bundled "
                          "amb_validate/model/paper.toml (also gives the clearances and the closed form).",
              model_option_help="Model option for --sim, repeatable (default: the rig file's [model.options], then "
                                "those a synth recording names, else the file's).",
              blocks_help="--sim with or without assault blocks (default: the rig file's [model], else as a synth "
                          "recording says, else with).",
              rig_help="Rig file (TOML) turning raw volts into displacement (default: REC.rig.toml beside REC or the "
                       "file's properties); its [model] section describes the machine.")
@click.option("--run-in", "run_in", type=float, default=1.0, show_default=True,
              help="--sim: simulated time [s] at the first speed before the record, discarded.")
@click.option("--orders", "orders_text", default="1,2", show_default=True, metavar="K,K,...",
              help="Shaft orders to track.")
@click.option("--slow-roll", "slow_roll", type=float, default=None, metavar="RPM",
              help="Subtract the 1X/2X vectors at this slow-roll speed [r/min] (runout compensation).")
@click.option("--unbalance-angle", "unbalance_angle", type=float, default=None, metavar="DEG",
              help="Unbalance angle from the keyphasor mark [deg], if known (synth recordings: 0).")
@click.option("--revolutions-per-point", "rev_per_point", type=int, default=1, show_default=True,
              help="Whole revolutions per tracked point.")
@click.option("--window", "window_text", default=None, metavar="T0:T1", help="Time window [s] analysed.")
@click.option("--waterfall-lines", type=int, default=60, show_default=True, help="Spectra in the waterfall.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=str), default=None,
              help="Write runup.json, .txt, .nc and the PNG plots into this folder (replaced as a whole; "
                   "never one holding inputs).")
@click.option("--json", "as_json", is_flag=True, help="Print the analysis as JSON instead of the table.")
@_csv_options
@validation_options
@_clean_errors
def command(measured, rig_path, run_sim, params_path, model_option_items, blocks, run_in, orders_text, slow_roll,
            unbalance_angle, rev_per_point, window_text, waterfall_lines, out_dir, as_json, csv_rate, csv_channels,
            allow_outside_ranges, no_validation, validation_members, validation_k, validation_scheduler, unbalance_from):
    """Run-up / coast-down analysis of recording MEASURED (needs its keyphasor).

    \b
    Order tracking per revolution (1X, 2X: amplitude and phase against
    speed), critical speeds from the 1X peak (API 684 amplification factor,
    half-power method) and from the phase, Bode, polar, waterfall and shaft
    centreline plots; the model's closed-form critical speeds alongside.
    With --sim the model runs through the same speed profile and its curves
    overlay the measured ones, and a validation budget (ASME V&V 20,
    docs/validation.md) says per quantity whether the difference lies within
    what the numerics, the uncertain inputs and the measurement allow.
    """
    orders = _parse_orders(orders_text)
    _check_sizes(waterfall_lines, unbalance_angle)
    validation = validation_from(no_validation, validation_members, validation_k, validation_scheduler, unbalance_from)
    from amb_validate.runup import runup_files

    if run_sim:
        _note_cold_start()
    report = runup_files(
        measured, simulate=run_sim, **model_flags(params_path, rig_path, model_option_items, blocks, allow_outside_ranges),
        run_in=run_in,
        orders=orders, window=_parse_window(window_text), slow_roll_rpm=slow_roll,
        unbalance_angle_deg=unbalance_angle, revolutions_per_point=rev_per_point, waterfall_lines=waterfall_lines,
        csv=_csv_settings(csv_rate, csv_channels), out=out_dir, argv=sys.argv, validation=validation)
    if as_json:
        click.echo(report.to_json())
        return
    echo_notes(report.notes)
    click.echo(report.text())
    if report.validation is not None:
        click.echo("\n" + report.validation.table())
    if report.files:
        click.echo(f"\nwrote {len(report.files)} files in {report.files['json'].parent}")
