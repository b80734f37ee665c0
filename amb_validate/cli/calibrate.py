"""``amb-validate calibrate``: fit model parameters to recordings and write the calibrated parameter file."""

from __future__ import annotations

import sys

import click

from amb_validate.cli._common import (
    _allow_outside_ranges_option,
    _clean_errors,
    _model_option,
    _parse_model_options,
    _parse_window,
)


@click.command("calibrate")
@click.argument("measured", nargs=-1, required=True, type=click.Path(dir_okay=True, path_type=str))
@click.option("--fit", "fit_text", required=True, metavar="NAME[,NAME...]",
              help="Parameters to fit, as paper.toml names them: kp, ki, kd, tau_d, amplifier_gain, rotor_mass, "
                   "transverse_moment, polar_moment, controller_delay, amplifier_bandwidth, antialias_bandwidth; "
                   "unbalance (e_r and its angle) to write it too (else it is a nuisance parameter).")
@click.option("--rig", "rig_path", type=click.Path(path_type=str), default=None,
              help="Rig file (TOML) turning raw volts into displacement (default: found beside each file).")
@click.option("--params", "params_path", type=click.Path(dir_okay=False, path_type=str), default=None,
              help="Model parameter file (TOML) to calibrate; default the bundled paper.toml (never changed: "
                   "the result goes to --out DIR/params.toml).")
@click.option("--blocks/--no-blocks", "blocks", default=None,
              help="The rig had assault blocks (pinned: added mass) / had none (default: what the recordings say, "
                   "else blocks).")
@_model_option
@click.option("--window", "window_text", default=None, metavar="T0:T1",
              help="Time window [s] of the 1X recordings (default: all of each).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=str), default=None,
              help="Write params.toml (the calibrated parameter file), calibration.json, .txt, .nc, .png and "
                   "report.html into this folder (replaced as a whole).")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON instead of the table.")
@_allow_outside_ranges_option
@_clean_errors
def command(measured, fit_text, rig_path, params_path, blocks, model_option_items, window_text, out_dir, as_json,
            allow_outside_ranges):
    """Fit model parameters (--fit) to the recordings MEASURED and write the calibrated parameter file.

    \b
    A run-up or coast-down gives its 1X Bode (order tracking per revolution),
    a steady recording its 1X, an injection recording its measured
    sensitivity (H1).  Weighted least squares (each point by its measurement
    uncertainty) with the unbalance as a nuisance parameter of the 1X data;
    95 % intervals from the Jacobian, the correlation matrix, and no number
    for what the data cannot determine.  Validate the calibrated file on a
    recording that was not used for the fit (docs/calibration.md).

    \b
    Exit status: 0 done, 2 bad input (a name that is not a parameter, a
    parameter the recordings cannot inform, a recording without keyphasor).
    """
    from amb_validate._atomic import PARAMS_INPUT
    from amb_validate.model.params import DEFAULT_PARAMS_FILE
    from amb_validate.model_fit import calibrate_files, parse_fit
    from amb_validate._report_folder import check_report_folder
    from amb_validate.report.model_fit import REPORT_COMMAND

    parse_fit(fit_text)  # a bad name: one line before any file is read
    protected = {f"MEASURED {i + 1}": p for i, p in enumerate(measured)}
    protected.update({"--rig": rig_path, PARAMS_INPUT: params_path or DEFAULT_PARAMS_FILE})
    if out_dir:  # before any work: the folder must not hold an input
        check_report_folder(out_dir, protected, command=REPORT_COMMAND)
    cal = calibrate_files(list(measured), fit=fit_text, rig=rig_path, params=params_path, blocks=blocks,
                          model_options=_parse_model_options(model_option_items) or None,
                          allow_outside_ranges=allow_outside_ranges, window=_parse_window(window_text))
    written = cal.save(out_dir, protected=protected) if out_dir else None
    if as_json:
        click.echo(cal.to_json())
    else:
        click.echo(cal.table())
        if written:
            click.echo(f"\nwrote {', '.join(str(p) for p in written.values())}")
        else:
            click.echo("\n(no --out: nothing written; --out DIR writes DIR/params.toml)")
    sys.stdout.flush()
