"""``amb-validate reproduce``: does the reference model reproduce the paper's 30–35 % reduction?"""

from __future__ import annotations

import sys

import click

from amb_validate.cli._common import EXIT_TOLERANCE_EXCEEDED, _allow_outside_ranges_option, _clean_errors


@click.command("reproduce")
@click.argument("scenarios", nargs=-1, metavar="[SCENARIO ...]")
@click.option("--members", type=int, default=None,
              help="Ensemble members per scenario (default: the file's check_members; a prefix of the study's).")
@click.option("--full", is_flag=True, help="Run every member of each scenario's design (the study's ensemble).")
@click.option("--params", "params_path", type=click.Path(dir_okay=False, path_type=str), default=None,
              help="Model parameter file (TOML); default: the paper's.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=str), default=None,
              help="Write reproduction.json, reproduction.nc, reduction.png and report.html here.")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON instead of text.")
@_allow_outside_ranges_option
@_clean_errors
def command(scenarios, members, full, params_path, out_dir, as_json, allow_outside_ranges):
    """Run the reproduction check on SCENARIO files (bundled names or paths; default: all bundled).

    \b
    The first line is the verdict on the paper's claim (reproduced at
    converged tolerance or not, and where 30-35 % appears instead) and
    whether the guard held.  Then, for each scenario: p-p of the left
    sensor's x with and without blocks (ensemble median and range), the
    reduction, the paper's 35 % (simulated) and 30 % (measured) beside it,
    the verdict and what the scenario guards (a band of the study's median,
    or the integration-error mechanism of paper_numerics).
    Exit status: 0 every guarded finding holds, 1 a guarded finding failed
    (the model's result moved), 2 bad input.  Exit 0 does NOT mean that the
    paper's claim is reproduced: see the verdict (JSON:
    paper_claim_reproduced, guard_passed, integration_artefact).
    """
    from amb_validate.errors import InputError
    from amb_validate.model.params import load_params
    from amb_validate.report.reproduction import check, save_reproduction

    if members is not None and full:
        raise InputError("--members and --full exclude each other")
    if members is not None:
        from amb_validate.limits import check_size

        if members < 1:
            raise InputError(f"--members {members}: must be at least 1")
        check_size("members", members, f"--members {members}")
    params = load_params(params_path, allow_outside_ranges=allow_outside_ranges)
    result = check(list(scenarios), params=params, members=members, full=full, progress=None, out=out_dir)
    written = save_reproduction(result, out_dir) if out_dir else None
    click.echo(result.to_json() if as_json else result.text())
    if written and not as_json:
        click.echo(f"\nreport: {written['html']}")
    if not result.guard_passed:
        sys.exit(EXIT_TOLERANCE_EXCEEDED)
