"""``amb-validate sensitivity``: the measured ISO 14839-3 sensitivity of an injection recording."""

from __future__ import annotations

import click

from amb_validate.cli._common import _clean_errors, model_flags, model_inputs
from amb_validate.cli._validation import validation_from, validation_options
from amb_validate.cli.stability import _report_options


@click.command("sensitivity")
@click.argument("recording", type=click.Path(dir_okay=True, path_type=str))
@model_inputs(blocks="choice",
              params_help="--model: parameter file (default: the rig file's [model] params, else the bundled "
                          "paper.toml).",
              model_option_help="--model: model option, repeatable.",
              blocks_help="--model: assault blocks not modelled, or pinned (added mass); default: the rig file's "
                          "[model], else what the recording says, else none.",
              rig_help="Rig file (TOML) turning raw volts into displacement (default: found beside the file); its "
                       "[model] section describes the machine for --model.")
@click.option("--estimator", type=click.Choice(["H1", "H2"]), default="H1", show_default=True,
              help="Estimator of the peak (H1 is unbiased by noise on the response).")
@click.option("--min-coherence", type=float, default=0.9, show_default=True,
              help="Frequencies with a lower coherence are left out (and named in a warning).")
@click.option("--model", "with_model", is_flag=True,
              help="Also compute the linear model's sensitivity and overlay it: the law and blocks of the rig "
                   "file's [model], else those the recording names (synth records them; blocks as pinned added "
                   "mass), else pid_nonlinear without blocks; --model-option and --blocks override.")
@_report_options("sensitivity.json, .txt, .nc, sensitivity.png and report.html")
@validation_options(unbalance=False)
@_clean_errors
def command(recording, rig_path, params_path, allow_outside_ranges, model_option_items, blocks, estimator,
            min_coherence, with_model, phase_convention, out_dir, as_json, no_validation, validation_members,
            validation_k, validation_scheduler):
    """Estimate the sensitivity S(jw) of each loop from RECORDING (H1/H2, coherence, 95 % bounds).

    \b
    RECORDING holds the probes and the injected signal (channels
    Injection/<plane>_<axis>, as `amb-validate synth --inject` writes): the
    controller input is e = s + d and S is the transfer d -> e.  Prints the
    peak per loop with its ISO 14839-3 zone.  With --model, a validation
    budget (ASME V&V 20, docs/validation.md) of the peak |S| and its frequency
    against the model's; --no-validation skips it.
    """
    from amb_validate._atomic import PARAMS_INPUT
    from amb_validate.model.params import DEFAULT_PARAMS_FILE
    from amb_validate._report_folder import check_report_folder
    from amb_validate.report.pages import save_sensitivity
    from amb_validate.stability.measured import sensitivity_files, sensitivity_with_model

    validation = validation_from(no_validation or not with_model, validation_members, validation_k, validation_scheduler)
    protected = {"RECORDING": recording, "--rig": rig_path,
                 PARAMS_INPUT: (params_path or DEFAULT_PARAMS_FILE) if with_model else None}
    if out_dir:
        check_report_folder(out_dir, protected, command="sensitivity")
    settings = dict(estimator=estimator, min_coherence=min_coherence)
    model = None
    if with_model:
        flags = model_flags(params_path, None, model_option_items, blocks, allow_outside_ranges)
        estimate, model = sensitivity_with_model(recording, **{**flags, "rig": rig_path}, **settings)
        if validation.enabled:  # the budget of the measured peak against this model (amb_validate.vv)
            from amb_validate.vv.files import sensitivity_validation

            sensitivity_validation(estimate, model.params, rpm=model.running_rpm, blocks=model.loop.blocks,
                                   options=validation)
    else:
        estimate = sensitivity_files(recording, rig=rig_path, **settings)
    click.echo(estimate.to_json() if as_json else estimate.table())
    if model is not None and not as_json:
        click.echo(f"model ({model.loop.law}, blocks {model.loop.blocks}): "
                   + ", ".join(f"{k} {v['peak']:.4g} (zone {v['zone'] or '-'})" for k, v in model.peaks.items()
                               if k != "mimo"))
        if estimate.validation is not None:
            click.echo("\n" + estimate.validation.table())
    if out_dir:
        written = save_sensitivity(estimate, out_dir, model=model, protected=protected,
                                   phase_convention=phase_convention)
        if not as_json:
            click.echo(f"wrote {len(written)} files into {out_dir}")

