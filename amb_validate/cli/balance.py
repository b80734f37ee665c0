"""``amb-validate balance``: correction masses from trial runs (measured influence coefficients) and/or the model
(the identified unbalance), with ISO 21940-11."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from amb_validate.cli._common import (
    _allow_outside_ranges_option,
    _clean_errors,
    _csv_options,
    _csv_settings,
    _model_option,
    _params_for,
    _parse_model_options,
    _parse_window,
)


@click.command("balance")
@click.argument("reference", type=click.Path(dir_okay=True, path_type=str))
@click.option("--trial", "trial_paths", multiple=True, type=click.Path(dir_okay=True, path_type=str),
              help="A trial run: the reference with one trial weight added (the others removed); repeatable, each "
                   "with its --trial-weight in the same order.")
@click.option("--trial-weight", "trial_weights", multiple=True, metavar="G:MM:DEG[:PLANE]",
              help="The trial weight of the --trial in the same position: grams, radius [mm], angle [deg] from the "
                   "keyphasor mark in the direction of rotation, plane z [mm] from the centre of mass (+ towards the "
                   "right bearing; default 0).")
@click.option("--model", "use_model", is_flag=True,
              help="Also (without --trial: only) the model route: identify REFERENCE's unbalance (static and couple, "
                   "as `identify`) and correct it with the model's influence coefficients.")
@click.option("--planes", "planes_text", default=None, metavar="Z1[,Z2]",
              help="--model: the correction planes z [mm] (default: the trial planes, else 0, the centre of mass).")
@click.option("--correction-radius", "radius_mm", type=float, default=None, metavar="MM",
              help="Radius of the correction masses [mm] (default: the trial weights').")
@click.option("--speeds", "speeds_text", default=None, metavar="RPM[,RPM...]",
              help="Take every run's 1X at these speeds [r/min] (run-ups, or runs a little apart in speed); "
                   "default: one steady run per recording, all at one speed.")
@click.option("--grade", "grade_text", default=None, metavar="G2.5",
              help="ISO 21940-11 balance quality grade to check, with its permissible residual unbalance per "
                   "bearing plane.")
@click.option("--holes", "holes_text", default=None, metavar="N[:DEG]",
              help="Split each correction onto two of N equally spaced positions (the first at DEG from the "
                   "keyphasor mark, default 0).")
@click.option("--window", "window_text", default=None, metavar="T0:T1",
              help="Time window [s] of every recording (default: the whole record).")
@click.option("--rig", "rig_path", type=click.Path(path_type=str), default=None,
              help="Rig file (TOML) of raw recordings (default: beside each file, in its properties, ...).")
@click.option("--params", "params_path", type=click.Path(path_type=str), default=None,
              help="Model parameter file (TOML); default: the bundled paper.toml (rotor mass and bearing planes "
                   "for ISO 21940-11, the model of --model).")
@_model_option
@click.option("--blocks/--no-blocks", "blocks", default=None,
              help="The rig had assault blocks / had none (default: what the recording says, else blocks).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=str), default=None,
              help="Write balance.json, .nc, .txt, the polar plot and report.html into this folder (replaced as a "
                   "whole; never one holding inputs).")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON instead of the text report.")
@_csv_options
@_allow_outside_ranges_option
@_clean_errors
def command(reference, trial_paths, trial_weights, use_model, planes_text, radius_mm, speeds_text, grade_text,
            holes_text, window_text, rig_path, params_path, model_option_items, blocks, out_dir, as_json, csv_rate,
            csv_channels, allow_outside_ranges):
    """Correction masses that balance the rotor of recording REFERENCE.

    \b
    Influence coefficients, measured:  balance REF --trial T1 --trial-weight 0.5:30:0
        [--trial T2 --trial-weight 0.5:30:0:120 ...]   (one weight per trial run;
        one or two planes; the least squares over all probes and speeds)
    Model-based:  balance REF --model [--planes -120,120] --correction-radius 30
        (the identified unbalance and the model's influence coefficients;
        with trial runs too, the model's influence coefficients are compared
        with the measured ones)

    \b
    Angles from the keyphasor mark in the direction of rotation, 0-360 deg;
    95 % intervals from the 1X uncertainties; ISO 21940-11 e*omega and grades.
    Exit status: 0 done, 2 bad input.
    """
    from amb_validate.balance import balance_files
    from amb_validate.errors import InputError

    if len(trial_paths) != len(trial_weights):
        raise InputError(f"{len(trial_paths)} --trial run(s) and {len(trial_weights)} --trial-weight(s): give each trial "
                         "run its trial weight, in the same order")
    params = _params_for(params_path, allow_outside_ranges)
    result = balance_files(
        reference, list(zip(trial_paths, trial_weights)), model=use_model, rig=rig_path, params=params,
        model_options=_parse_model_options(model_option_items, "--model-option"), blocks=blocks,
        planes=_parse_planes(planes_text), correction_radius=None if radius_mm is None else radius_mm * 1e-3,
        speeds_rpm=_parse_speeds(speeds_text, params), window=_parse_window(window_text), grade=_parse_grade(grade_text),
        holes=_parse_holes(holes_text), csv=_csv_settings(csv_rate, csv_channels), out=out_dir, argv=sys.argv)
    if as_json:
        click.echo(result.to_json())
    else:
        click.echo(result.summary(warnings=False))  # the warnings went to stderr, once
        if out_dir:
            click.echo(f"\nreport: {Path(out_dir) / 'report.html'}")


def _numbers(text, flag, unit):
    from amb_validate.errors import InputError

    try:
        values = [float(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise InputError(f"{flag} {text!r}: expected numbers [{unit}] separated by commas") from None
    import math

    if not values or not all(math.isfinite(v) for v in values):
        raise InputError(f"{flag} {text!r}: expected finite numbers [{unit}] separated by commas")
    return values


def _parse_planes(text):
    if text is None:
        return None
    from amb_validate.errors import InputError

    values = _numbers(text, "--planes", "mm")
    if len(values) > 2:
        raise InputError(f"--planes {text!r}: one or two correction planes (a rigid rotor needs no more)")
    return [v * 1e-3 for v in values]


def _parse_speeds(text, params):
    if text is None:
        return None
    from amb_validate.limits import check_size
    from amb_validate.model.params import Params, check_rpm, load_params

    values = _numbers(text, "--speeds", "r/min")
    check_size("balance_speeds", len(values), f"--speeds with {len(values)} speeds")
    p = params if isinstance(params, Params) else load_params(params)
    for v in values:
        check_rpm(p, v, "--speeds")
    return values


def _parse_grade(text):
    if text is None:
        return None
    from amb_validate.balance import parse_grade

    return parse_grade(text)


def _parse_holes(text):
    if text is None:
        return None
    import math

    from amb_validate.errors import InputError
    from amb_validate.limits import check_size

    head, _, first = str(text).partition(":")
    try:
        n = float(head)
        first_deg = float(first) if first.strip() else 0.0
    except ValueError:
        raise InputError(f"--holes {text!r}: expected N[:DEG], e.g. 12 or 12:15") from None
    if not (math.isfinite(first_deg) and n == int(n) and n >= 3):
        raise InputError(f"--holes {text!r}: N must be a whole number of positions, at least 3")
    return check_size("correction_positions", n, f"--holes {text}"), math.radians(first_deg)
