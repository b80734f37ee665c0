"""``amb-validate sensitivity``: the measured ISO 14839-3 sensitivity of an injection recording."""

from __future__ import annotations

import click

from amb_validate.cli._common import _clean_errors, _model_option, _parse_model_options
from amb_validate.cli._validation import validation_from, validation_options
from amb_validate.cli.stability import _report_options


@click.command("sensitivity")
@click.argument("recording", type=click.Path(dir_okay=True, path_type=str))
@click.option("--rig", "rig_path", type=click.Path(path_type=str), default=None,
              help="Rig file (TOML) turning raw volts into displacement (default: found beside the file).")
@click.option("--estimator", type=click.Choice(["H1", "H2"]), default="H1", show_default=True,
              help="Estimator of the peak (H1 is unbiased by noise on the response).")
@click.option("--min-coherence", type=float, default=0.9, show_default=True,
              help="Frequencies with a lower coherence are left out (and named in a warning).")
@click.option("--model", "with_model", is_flag=True,
              help="Also compute the linear model's sensitivity and overlay it: the law and blocks the recording "
                   "names (synth records them; blocks as pinned added mass), else pid_nonlinear without blocks; "
                   "--model-option overrides.")
@click.option("--params", "params_path", type=click.Path(dir_okay=False, path_type=str), default=None,
              help="--model: parameter file (default the bundled paper.toml).")
@_model_option(help_text="--model: model option, repeatable.")
@_report_options("sensitivity.json, .txt, .nc and sensitivity.png")
@validation_options(unbalance=False)
@_clean_errors
def command(recording, rig_path, estimator, min_coherence, with_model, params_path, model_option_items,
            phase_convention, out_dir, as_json, no_validation, validation_members, validation_k, validation_scheduler):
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
    from amb_validate.plot.stability import SENSITIVITY_FILES, save_sensitivity
    from amb_validate.report.html import check_report_folder
    from amb_validate.sensitivity import sensitivity_files

    validation = validation_from(no_validation or not with_model, validation_members, validation_k, validation_scheduler)
    protected = {"RECORDING": recording, "--rig": rig_path,
                 PARAMS_INPUT: (params_path or DEFAULT_PARAMS_FILE) if with_model else None}
    if out_dir:
        check_report_folder(out_dir, protected, replaceable=SENSITIVITY_FILES)
    estimate = sensitivity_files(recording, rig=rig_path, estimator=estimator, min_coherence=min_coherence)
    model = None
    if with_model:
        from amb_validate.stability import stability_files

        recorded = estimate.settings.get("recorded_settings") or {}
        options = {"amb_force_law": "pid_nonlinear", **(recorded.get("model_options") or {}),
                   **_parse_model_options(model_option_items)}
        rpm = estimate.settings.get("speed_rpm")
        model = stability_files(params_path, model_options=options, rpm=rpm,
                                blocks="pinned" if recorded.get("blocks") else "none")
        if validation.enabled:
            from amb_validate.vv.files import sensitivity_validation

            sensitivity_validation(estimate, _model_params(params_path, options),
                                   rpm=model.running_rpm, blocks=model.loop.blocks, options=validation)
    click.echo(estimate.to_json() if as_json else estimate.table())
    if model is not None and not as_json:
        click.echo(f"model ({model.loop.law}, blocks {model.loop.blocks}): "
                   + ", ".join(f"{k} {v['peak']:.4g} (zone {v['zone']})" for k, v in model.peaks.items() if k != "mimo"))
        if estimate.validation is not None:
            click.echo("\n" + estimate.validation.table())
    if out_dir:
        written = save_sensitivity(estimate, out_dir, model=model, protected=protected,
                                   phase_convention=phase_convention)
        if not as_json:
            click.echo(f"wrote {len(written)} files into {out_dir}")


def _model_params(params_path, options):
    """The model's parameters as ``stability_files`` builds them (the file, then the options)."""
    from amb_validate.model.params import load_params

    p = load_params(params_path)
    return p.replace(options=p.options.replace(**options)) if options else p
