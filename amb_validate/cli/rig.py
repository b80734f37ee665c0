"""``amb-validate rig init FILE``: a rig file drafted from a recording's channels, for the user to edit."""

from __future__ import annotations

import click

from amb_validate.cli._common import EXIT_BAD_INPUT, _clean_errors, _csv_options, _csv_settings, model_flags, model_inputs


@click.group("rig")
def command():
    """Rig files: which channel is which probe, how volts become displacement, and the machine (docs/rigs.md)."""


@command.command("init")
@click.argument("file", type=click.Path(dir_okay=True, path_type=str))
@click.option("--out", "out_path", type=click.Path(dir_okay=False, path_type=str), default=None,
              help="Write the rig file here (e.g. FILE's name with .rig.toml, where compare finds it); "
                   "default: print it.")
@click.option("--overwrite", is_flag=True, help="Replace an existing --out file.")
@_csv_options
@_clean_errors
def init_command(file, out_path, overwrite, csv_rate, csv_channels):
    """Draft a rig file (TOML) for recording FILE from its channels.

    \b
    A recording that carries its rig (made by `amb-validate synth`, or with a
    rig_toml property) gives that rig, complete.  Otherwise every channel named
    after its plane and axis (left_x, Left X, L-X, ...) becomes a probe, the
    keyphasor is found by name (kp, keyphasor, ...), and whatever the file
    cannot tell (sensitivity, zero-gap voltage, angle, sign, the board) is a
    placeholder marked EDIT.  A draft starts with `draft = true`, which every
    command refuses until you have checked the values and deleted that line.
    Save it as REC.rig.toml beside REC.tdms and `compare REC.tdms` uses it.
    """
    from amb_validate._atomic import check_outputs, write_atomic
    from amb_validate.io import read
    from amb_validate.records import draft_rig_toml, read_options_for

    if out_path is not None:  # before reading: an output never replaces the recording
        check_outputs({"--out": out_path}, {"FILE": file}, overwrite=overwrite)
    raw = read(file, **read_options_for(file, _csv_settings(csv_rate, csv_channels)))
    try:
        text, is_draft = draft_rig_toml(raw)
    finally:
        raw.close()
    if out_path is None:
        click.echo(text, nl=False)
        return
    written = write_atomic(out_path, text)
    click.echo(f"wrote {'draft ' if is_draft else ''}rig file {written}"
               + ("; edit the values marked EDIT, then delete the line `draft = true`" if is_draft else ""),
               err=True)


@command.command("check")
@click.argument("rig_file", metavar="RIG", type=click.Path(dir_okay=False, path_type=str))
@model_inputs(rig=False, blocks="flag",
              params_help="Parameter file (TOML) instead of the rig file's [model] params.",
              blocks_help="Blocks fitted / not fitted instead of the rig file's [model] blocks (pinned: added mass).")
@click.option("--rpm", type=float, default=None,
              help="Running speed [r/min] instead of the rig file's [model] running_speed.")
@click.option("--json", "as_json", is_flag=True, help="Print the findings as JSON.")
@_clean_errors
def check_command(rig_file, params_path, allow_outside_ranges, model_option_items, blocks, rpm, as_json, rig_path=None):
    """Check the machine rig file RIG describes: one line per finding.

    \b
    ranges         every parameter inside its physical limits; assumptions
                   outside the paper's plausible ranges are notes
    closed loop    stable at the running speed (the linearised law)
    sensor planes  the probe planes on the rotor (from m, J, J_z)
    clearance      the touchdown clearance larger than the static sag
    Levels: ok, note, warning, impossible.  Exit status: 0 the model can
    run the rig, 2 an impossible rig (or a bad file).
    """
    import json
    import sys

    from amb_validate.rig_check import check_rig

    flags = model_flags(params_path, None, model_option_items, blocks, allow_outside_ranges)
    flags.pop("rig")
    result = check_rig(rig_file, **flags, rpm=rpm)
    if as_json:
        click.echo(json.dumps(result.to_dict(), indent=1))
    else:
        for line in result.lines():
            click.echo(line)
    if result.impossible:
        sys.exit(EXIT_BAD_INPUT)
