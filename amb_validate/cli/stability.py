"""``amb-validate stability``: the linear model's ISO 14839-3 sensitivity, Campbell diagram and margins."""

from __future__ import annotations

import click

from amb_validate.cli._common import _clean_errors, model_flags, model_inputs


def _parse_range(text):
    from amb_validate.errors import InputError

    try:
        a, b, n = text.split(":")
        return float(a), float(b), int(n)
    except ValueError:
        raise InputError(f"--rpm {text!r}: expected START:STOP:N in r/min, e.g. 500:20000:120") from None


def _report_options(what: str):
    """--phase-convention, --out, --json of the stability and sensitivity commands."""
    def decorate(command):
        command = click.option("--json", "as_json", is_flag=True, help="Print the result as JSON instead of the table.")(command)
        command = click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=str), default=None,
                               help=f"Write {what} into this folder (replaced as a whole).")(command)
        return click.option("--phase-convention", type=click.Choice(["math", "bently"]), default="math",
                            show_default=True,
                            help="Phase on the figures: (-180, 180] lead positive, or the Bently 0-360 lag.")(command)
    return decorate


@click.command("stability")
@model_inputs(blocks="choice",
              model_option_help="Model option, repeatable, e.g. amb_force_law=pid_nonlinear (the law to linearise; "
                                "default: the rig file's [model.options], else the parameter file's).",
              rig_help="Rig file (TOML) whose [model] section describes the machine: params, blocks, force law, "
                       "touchdown clearance, running speed (docs/rigs.md).")
@click.option("--rpm", "rpm_text", default=None, metavar="START:STOP:N",
              help="Speeds of the Campbell diagram [r/min] (default 500 to 1.5x the running speed, 120).")
@click.option("--running-rpm", type=float, default=None,
              help="Running speed [r/min] for the sensitivity, margins and mode shapes (default: the rig file's "
                   "[model] running_speed, else the parameter file's).")
@_report_options("stability.json, .txt, .nc, the figures (PNG) and report.html")
@_clean_errors
def command(params_path, rig_path, allow_outside_ranges, model_option_items, blocks, rpm_text, running_rpm,
            phase_convention, out_dir, as_json):
    """Stability of the linear rotor-bearing loop (the force law linearised at its operating point).

    \b
    Per loop (left/right x/y) the sensitivity S = 1/(1+L) at the controller's
    summing point, its peak and ISO 14839-3 zone, the largest singular value
    of the 4x4 sensitivity, gain and phase margins; eigenvalues against speed
    (Campbell diagram with 1X/2X crossings, forward/backward whirl, damping and
    log-dec), API separation margins and the rigid-body mode shapes.  The
    eq. 5 and eq. 6 laws have no controller: ISO 14839-3 does not apply to
    them and no zone is given.  The gain margins of an open-loop-unstable
    plant (the magnet) are gain-reduction margins (GRM).
    """
    from amb_validate._atomic import PARAMS_INPUT
    from amb_validate.model.params import DEFAULT_PARAMS_FILE
    from amb_validate.report.pages import save_stability
    from amb_validate.stability import stability_files

    protected = {PARAMS_INPUT: params_path or DEFAULT_PARAMS_FILE, "--rig": rig_path}
    if out_dir:  # refuse a bad output folder before computing anything
        from amb_validate._report_folder import check_report_folder

        check_report_folder(out_dir, protected, command="stability")
    result = stability_files(**model_flags(params_path, rig_path, model_option_items, blocks, allow_outside_ranges),
                             rpm=running_rpm, rpm_range=_parse_range(rpm_text) if rpm_text else None)
    click.echo(result.to_json() if as_json else result.table())
    if out_dir:
        written = save_stability(result, out_dir, protected=protected, phase_convention=phase_convention)
        if not as_json:
            click.echo(f"wrote {len(written)} files into {out_dir}")
