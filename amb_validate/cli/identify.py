"""``amb-validate identify``: unbalance (and contact stiffness) of a recording by Kalman filtering."""

from __future__ import annotations

import sys

import click

from amb_validate.cli._common import _clean_errors, _csv_options, _csv_settings, _parse_model_options, _parse_window, model_inputs


def _load_record(path, rig_path, rpm, csv_rate, csv_channels):
    """The recording as a common-data-model Dataset, loaded exactly as ``compare`` loads it
    (:func:`amb_validate.records.load_record`: the rig from --rig, beside the file or in its properties)."""
    from amb_validate.records import load_record

    return load_record(path, rig_path, rpm=rpm, csv=_csv_settings(csv_rate, csv_channels))


#: what Identification.export writes into --out
_EXPORT_FILES = ("identification.json", "identification.nc", "identification.png")


@click.command("identify")
@click.argument("measured", type=click.Path(dir_okay=True, path_type=str))
@model_inputs(blocks_help="The rig had assault blocks / had none (default: the rig file's [model], else what the "
                           "recording says, else blocks).",
              rig_help="Rig file (TOML) turning raw volts into displacement (default: found beside or in the file); "
                       "its [model] section describes the machine (docs/rigs.md).")
@click.option("--estimate", "estimate_text", default="unbalance", show_default=True,
              metavar="NAME[,NAME]", help="What to identify: unbalance; unbalance,couple (the static and the couple "
                   "unbalance: probes in both planes, else the static alone, said so); unbalance,contact_stiffness.")
@click.option("--window", "window_text", default=None, metavar="T0:T1",
              help="Time window [s] the filter runs on (default: the whole record).")
@click.option("--noise-um", "noise_um", type=float, default=None,
              help="Probe noise [µm RMS] (default: the record's high-frequency noise floor).")
@click.option("--start", type=click.Choice(["steady", "model"]), default="steady", show_default=True,
              help="steady: the record is in steady state; model: it starts when the bearings switch on.")
@click.option("--method", type=click.Choice(["auto", "ukf", "linear", "linearised"]), default="auto", show_default=True,
              help="auto: exact linear KF where the model is linear, else the unscented filter; linearised: "
                   "the tangent KF of pid_nonlinear (fast, ~0.01 % systematic).")
@click.option("--rpm", type=float, default=None,
              help="Shaft speed [r/min] of recordings without a keyphasor (the phase is then undefined).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=str), default=None,
              help="Write identification.json, .nc and .png here (created if missing).")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON instead of the summary.")
@_csv_options
@_clean_errors
def command(measured, rig_path, params_path, model_option_items, estimate_text, window_text, blocks, noise_um,
            start, method, rpm, out_dir, as_json, csv_rate, csv_channels, allow_outside_ranges):
    """Identify the unbalance (and contact stiffness) of recording MEASURED.

    \b
    A Kalman filter runs the reference model along the record and estimates
    the unbalance e_r and its angle from the keyphasor mark (and, when asked,
    the contact stiffness K_s), with 95 % intervals; beside it the least-
    squares 1X answer from the model's influence coefficients.  A quantity
    the data cannot determine is reported as not identifiable, with no number.

    \b
    Parameters, blocks and model options default to the rig file's [model],
    then to what the recording says it was made with (as for compare --sim);
    blocks that stay pinned are added mass.  A filter that diverges falls
    back to the least-squares 1X answer, labelled as such.
    Phases: angle from the keyphasor mark in the direction of rotation,
    0-360 deg; the interval includes the keyphasor's timing.

    \b
    Exit status: 0 done, 2 bad input or a filter that diverged (no result).
    """
    from amb_validate.errors import InputError
    from amb_validate.ident import identify

    if out_dir:  # before any work: no output replaces an input, none goes next to one
        from amb_validate._atomic import PARAMS_INPUT, check_outputs
        from amb_validate.model.params import DEFAULT_PARAMS_FILE

        check_outputs({f"--out {name}": f"{out_dir}/{name}" for name in _EXPORT_FILES},
                      {"MEASURED": measured, "--rig": rig_path, PARAMS_INPUT: params_path or DEFAULT_PARAMS_FILE},
                      overwrite=True, into={"--out": out_dir})
    window = _parse_window(window_text)
    if noise_um is not None and not noise_um > 0:
        raise InputError(f"--noise-um {noise_um:g}: must be a positive noise level [µm RMS]")
    model_options = _parse_model_options(model_option_items, "--model-option")
    record = _load_record(measured, rig_path, rpm, csv_rate, csv_channels)
    # the model: flags > the rig file's [model] > the recording (records.model_setup, inside identify)
    ident = identify(record, params_path, estimate=estimate_text, blocks=blocks, options=model_options or None,
                     window=window, noise=None if noise_um is None else noise_um * 1e-6, start=start, method=method,
                     progress=None, allow_outside_ranges=allow_outside_ranges)
    written = None
    if out_dir:
        from pathlib import Path

        inputs = (measured, rig_path, params_path, ident.info.get("params_file"), record.attrs.get("rig_file"))
        written = ident.export(out_dir, protected={Path(p).resolve() for p in inputs if p})
    if as_json:
        click.echo(ident.to_json())
    else:
        click.echo(ident.summary(warnings=False))  # the warnings went to stderr, once
        if written:
            click.echo(f"\nwrote {', '.join(str(p) for p in written.values())}")
    sys.stdout.flush()
