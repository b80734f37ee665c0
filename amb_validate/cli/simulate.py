"""``amb-validate simulate``: one run of the reference model, written as netCDF."""

from __future__ import annotations

import click

from amb_validate.cli._common import _clean_errors, _note_cold_start, echo_notes, model_flags, model_inputs
from amb_validate.cli._weights import add_weight_option, apply_weights


@click.command("simulate")
@model_inputs(blocks_help="With / without the assault blocks (default: the rig file's [model] blocks, else with).",
              rig_help="Rig file (TOML) whose [model] section describes the machine: params, blocks, force law, "
                       "touchdown clearance, running speed (docs/rigs.md).")
@click.option("--rpm", type=float, default=None,
              help="Shaft speed [r/min] (default: the rig file's [model] running_speed, else the parameter file's).")
@click.option("--t-end", "t_end", type=float, default=None, help="Simulated time [s] (default: the file's, 0.1).")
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
@_clean_errors
def command(params_path, rig_path, allow_outside_ranges, model_option_items, blocks, rpm, t_end, sample_rate, rtol,
            atol, max_steps, all_outputs, out_path, overwrite, add_weights=()):
    """Simulate the rotor-AMB-assault-block model and write the run as netCDF."""
    import numpy as np

    from amb_validate._atomic import PARAMS_INPUT, check_outputs
    from amb_validate.records import model_setup

    # the model: flags > the rig file's [model] > the package (the speed checked like text.speed)
    setup = model_setup(None, **model_flags(params_path, rig_path, model_option_items, blocks, allow_outside_ranges),
                        rpm=rpm, with_speed=True)
    # every input (the parameter file too) against the output, before the run
    out = check_outputs({"--out": out_path}, {PARAMS_INPUT: setup.sources["params"]["value"], "--rig": rig_path},
                        overwrite=overwrite)["--out"]
    echo_notes(setup.notes)
    params = apply_weights(setup.params, add_weights)
    from amb_validate.sim.simulate import DEFAULT_OUTPUTS, OUTPUTS, simulate  # numba: after the input checks
    _note_cold_start()
    result = simulate(params, t_end=t_end, sample_rate=sample_rate, blocks=setup.blocks, rtol=rtol,
                      atol=atol, max_steps=max_steps, outputs=OUTPUTS if all_outputs else DEFAULT_OUTPUTS, progress=None)
    result.save(out)
    x = result.displacement[:, 0, 0]
    steady = result.time >= 0.5 * result.time[-1]
    s = result.stats
    click.echo(f"wrote {out}  ({len(result.time)} samples, {s['steps']} steps, {s['rhs_evaluations']} RHS "
               f"evaluations, {s['impacts']} impacts, {s['wall_time']:.3g} s)")
    click.echo(f"left x peak-to-peak over the second half: {1e6 * float(np.ptp(x[steady])):.3f} µm")
