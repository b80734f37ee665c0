"""``amb-validate rig init FILE``: a rig file drafted from a recording's channels, for the user to edit."""

from __future__ import annotations

import click

from amb_validate.cli._common import _clean_errors, _csv_options, _csv_settings


@click.group("rig")
def command():
    """Rig files: which channel is which probe, and how volts become displacement (docs/rigs.md)."""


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
