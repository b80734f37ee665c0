"""``amb-validate simulate``: one run of the reference model, written as netCDF."""

from __future__ import annotations

import click

from amb_validate.cli._common import _allow_outside_ranges_option, _clean_errors, _model_option, _note_cold_start, _parse_model_options
from amb_validate.cli._weights import add_weight_option, apply_weights


@click.command("simulate")
@click.option("--params", "params_path", type=click.Path(dir_okay=False, path_type=str), default=None,
              help="Model parameter file (TOML); default: the bundled paper.toml.")
@click.option("--rpm", type=float, default=None, help="Shaft speed [r/min] (default: the parameter file's, 12000).")
@click.option("--t-end", "t_end", type=float, default=None, help="Simulated time [s] (default: the file's, 0.1).")
@click.option("--no-blocks", is_flag=True, help="Simulate without the assault blocks.")
@_model_option
@click.option("--sample-rate", type=float, default=50000.0, show_default=True, help="Output sample rate [Hz].")
@click.option("--rtol", type=float, default=1e-6, show_default=True, help="Relative tolerance.")
@click.option("--atol", type=float, default=1e-10, show_default=True, help="Absolute tolerance [m].")
@click.option("--max-steps", type=click.IntRange(min=1), default=10_000_000, show_default=True,
              help="Step budget of the integrator (a run needing more stops with an error).")
@click.option("--all-outputs", is_flag=True,
              help="Also store block positions, contact forces and bearing forces (larger file).")
@click.option("--out", "out_path", required=True, type=click.Path(dir_okay=False, path_type=str),
              help="Output netCDF file (common data model, kind = simulated).")
@click.option("--overwrite", is_flag=True, help="Replace an existing output file.")
@add_weight_option
@_allow_outside_ranges_option
@_clean_errors
def command(params_path, rpm, t_end, no_blocks, model_option_items, sample_rate, rtol, atol, max_steps, all_outputs,
            out_path, overwrite, allow_outside_ranges, add_weights=()):
    """Simulate the rotor-AMB-assault-block model and write the run as netCDF."""
    import numpy as np

    from amb_validate._atomic import PARAMS_INPUT, check_outputs
    from amb_validate.model.params import DEFAULT_PARAMS_FILE, load_params

    # every input (the default parameter file too) against the output, before the run
    out = check_outputs({"--out": out_path}, {PARAMS_INPUT: params_path or DEFAULT_PARAMS_FILE},
                        overwrite=overwrite)["--out"]
    params = load_params(params_path, options=_parse_model_options(model_option_items) or None,
                         allow_outside_ranges=allow_outside_ranges)
    params = apply_weights(params, add_weights)
    if rpm is not None:
        from amb_validate.model.params import check_rpm

        check_rpm(params, rpm)
    from amb_validate.sim.simulate import DEFAULT_OUTPUTS, OUTPUTS, simulate  # numba: after the input checks
    _note_cold_start()
    result = simulate(params, rpm=rpm, t_end=t_end, sample_rate=sample_rate, blocks=not no_blocks, rtol=rtol,
                      atol=atol, max_steps=max_steps, outputs=OUTPUTS if all_outputs else DEFAULT_OUTPUTS, progress=None)
    result.save(out)
    x = result.displacement[:, 0, 0]
    steady = result.time >= 0.5 * result.time[-1]
    s = result.stats
    click.echo(f"wrote {out}  ({len(result.time)} samples, {s['steps']} steps, {s['rhs_evaluations']} RHS "
               f"evaluations, {s['impacts']} impacts, {s['wall_time']:.3g} s)")
    click.echo(f"left x peak-to-peak over the second half: {1e6 * float(np.ptp(x[steady])):.3f} µm")
