"""``amb-validate sweep``: the model over a grid of speeds/parameters and/or random draws (dask or serial)."""

from __future__ import annotations

import sys

import click

from amb_validate.cli._common import (
    EXIT_INTERRUPTED,
    EXIT_TOLERANCE_EXCEEDED,
    SIGNAL_MESSAGES,
    _clean_errors,
    _parse_model_options,
    _raise_interrupt_behind,
    _signal_of,
    echo_notes,
    exit_interrupted,
    model_inputs,
)
#: exit status when the sweep ran but some points failed or were lost (the summary is on stderr)
EXIT_POINTS_FAILED = EXIT_TOLERANCE_EXCEEDED


def _spec_from_options(spec_path, rpm, param_items, draws, seed, sampling, option_items, params_path, t_end,
                       sample_rate):
    """The SweepSpec of a TOML file (optional) with the command-line options on top."""
    from amb_validate.errors import ParameterError
    from amb_validate.sweep import SweepSpec

    spec = SweepSpec.from_toml(spec_path) if spec_path else SweepSpec()
    items = list(param_items) + ([f"rpm={rpm}"] if rpm is not None else [])
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name.strip() or not text.strip():
            raise ParameterError(f"--param {item!r}: expected NAME=SPEC, e.g. rotor__block_half_span=uniform:0.06:0.15")
        spec = spec.with_variable(name.strip(), text.strip())
    changes = {}
    if option_items:
        changes["options"] = {**spec.options, **_parse_model_options(option_items, "--model-option")}
    for key, value in (("n_draws", draws), ("seed", seed), ("sampling", sampling), ("params_file", params_path),
                       ("t_end", t_end), ("sample_rate", sample_rate)):
        if value is not None:
            changes[key] = value
    return spec.replace(**changes)


def _table(summary, with_band: bool) -> list[str]:
    rows = summary.get("by_rpm")
    if not rows:
        return []
    head = f"{'r/min':>8} {'p-p with':>10} {'without':>10} {'reduction':>10}"
    lines = [head + (f" {'5 %':>8} {'95 %':>8}" if with_band else "")
             + f"   ({summary['probe']}, paper window, µm{', median over draws' if with_band else ''})"]
    for r in rows:
        line = (f"{r['rpm']:8.0f} {1e6 * r['ptp_paper_with_m']:10.3f} {1e6 * r['ptp_paper_without_m']:10.3f} "
                f"{r['reduction_ptp_paper']:10.2%}")
        if with_band:
            line += f" {r['reduction_ptp_paper_5']:8.2%} {r['reduction_ptp_paper_95']:8.2%}"
        lines.append(line)
    return lines


@click.command("sweep")
@click.argument("spec_path", metavar="[SPEC.toml]", required=False,
                type=click.Path(dir_okay=False, path_type=str))
@click.option("--rpm", default=None, metavar="SPEC",
              help="Speeds [r/min]: START:STOP:NUM (evenly spaced, ends included), A,B,C, or one value.")
@click.option("--param", "param_items", multiple=True, metavar="NAME=SPEC",
              help="Repeatable. NAME like rotor__block_half_span (SI); SPEC a grid (A:B:N, A,B), one value, "
                   "or uniform:LO:HI / normal:MEAN:STD / lognormal:MEDIAN:SIGMA.")
@click.option("--draws", type=int, default=None, help="Number of random draws of the distributed parameters.")
@click.option("--seed", type=int, default=None, help="Seed of the random draws (default 0).")
@click.option("--sampling", type=click.Choice(["random", "lhs"]), default=None,
              help="Plain random draws or a Latin hypercube (default random).")
@model_inputs(blocks=None, model_option_help="Model option of every point, repeatable (e.g. amb_force_law=pid).",
              params_help="Model parameter file (TOML); default the rig file's [model] params, else the bundled "
                          "amb_validate/model/paper.toml.",
              rig_help="Rig file (TOML) whose [model] section describes the machine: params, force law, touchdown "
                       "clearance, running speed (every point is run with and without blocks).")
@click.option("--t-end", "t_end", type=float, default=None, help="Simulated time per run [s] (default 0.1).")
@click.option("--sample-rate", type=float, default=None, help="Output sample rate [Hz] (default 50000).")
@click.option("--engine", type=click.Choice(["auto", "dask", "serial"]), default="auto", show_default=True,
              help="dask.distributed (local cluster or --scheduler) or this process only; auto: this process "
                   "below 32 points to compute (a cluster's start-up costs more than it saves), dask from 32 "
                   "points and always with --scheduler or --workers.")
@click.option("--dashboard", "dashboard", default=None, is_flag=False, flag_value=":8787", metavar="[ADDR]",
              help="Start the local cluster's dask dashboard (default off), at ADDR (default :8787).")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Local worker processes (default: one per core, one thread each).")
@click.option("--scheduler", default=None, metavar="ADDR", help="Use a running dask scheduler, tcp://HOST:PORT.")
@click.option("--points-per-task", type=click.IntRange(min=1), default=None,
              help="Points per dask task (default: ~10 tasks per worker, at most 8 points).")
@click.option("--store", "store_path", type=click.Path(dir_okay=False, path_type=str), default=None,
              help="Resumable netCDF store (default OUT/sweep.nc); a rerun computes only missing points.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=str), default="sweep_out",
              show_default=True, help="Folder for sweep.png, sweep.json and report.html (and the default store).")
@click.option("--overwrite", is_flag=True, help="Discard a store holding another (or this) sweep and start anew.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON instead of the table.")
@_clean_errors
def command(spec_path, rpm, param_items, draws, seed, sampling, model_option_items, params_path, rig_path,
            allow_outside_ranges, t_end, sample_rate, engine, dashboard, workers, scheduler, points_per_task,
            store_path, out_dir, overwrite, as_json):
    """Sweep the model over speeds/parameters (grid) and/or random draws; each point is simulated with
    and without blocks and reduced to p-p, 1X and reductions. Writes a resumable store, sweep.png,
    sweep.json and report.html; rerunning the same command resumes an interrupted sweep.

    \b
    examples:
      amb-validate sweep --rpm 2000:30000:40                      the speed map, local cluster
      amb-validate sweep --param rotor__block_half_span=uniform:0.06:0.15 --draws 64 --seed 1
      amb-validate sweep spec.toml --scheduler tcp://10.0.0.5:8786 --points-per-task 4

    \b
    Exit status: 0 every point computed, 1 some points failed or were lost
    (summary on stderr, reasons in the store), 2 bad input (nothing run),
    130 Ctrl-C, 143 SIGTERM (both resumable: rerun the same command).
    """
    from pathlib import Path

    from amb_validate.errors import InputError
    from amb_validate.records import model_setup
    from amb_validate.report.files import output_dir
    from amb_validate.sweep import check_output_folder, run_sweep

    spec = _spec_from_options(spec_path, rpm, param_items, draws, seed, sampling, model_option_items, params_path,
                              t_end, sample_rate)
    if engine == "serial" and (scheduler or workers or dashboard):
        raise InputError("--engine serial runs in this process: --workers/--scheduler/--dashboard do not apply")
    # the base model: the spec and flags > the rig file's [model] > the package (points without a speed run at
    # its running speed)
    setup = model_setup(None, rig=rig_path, params=spec.params_file, model_options=spec.options,
                        allow_outside_ranges=allow_outside_ranges, with_speed=not spec.grid.get("rpm"),
                        default_blocks=None, purpose="sweep")
    if spec.params_file is None and setup.sources["params"]["source"] != "package default":
        spec = spec.replace(params_file=setup.sources["params"]["value"])
    inputs = [p for p in (spec_path, setup.sources["params"]["value"], rig_path) if p]
    store = Path(store_path) if store_path else Path(out_dir) / "sweep.nc"
    check_output_folder(out_dir, inputs, store=store)  # before the sweep, not after it
    base = setup.params
    spec.resolve(base)  # every setting and value checked before the output folder is made
    if not as_json:
        echo_notes(setup.notes)
    out = output_dir(out_dir)
    try:
        try:
            result = run_sweep(spec, base, engine=engine, workers=workers, scheduler=scheduler, dashboard=dashboard,
                               store=store, overwrite=overwrite, points_per_task=points_per_task, progress=None,
                               inputs=inputs)
        except Exception as exc:
            _raise_interrupt_behind(exc)  # e.g. a SystemError from a kernel call the signal landed in
            raise
    except KeyboardInterrupt as exc:
        what = SIGNAL_MESSAGES[_signal_of(exc)].split(";")[0]
        exit_interrupted(exc, f"{what}; the finished points are in {store}: rerun the same command to resume")
    written = result.write_outputs(out, inputs=inputs)
    summary = result.summary()
    if as_json:
        click.echo(result.to_json())
        _exit_if_points_failed(result, summary, store)
        return
    s = result.stats
    if s.get("engine_reason") and s["computed"]:
        click.echo(f"note: engine {s['engine_reason']}", err=True)
    if s.get("dashboard"):
        click.echo(f"note: dask dashboard at {s['dashboard']}", err=True)
    line = (f"{summary['done']}/{summary['points']} points ({s['reused']} from the store, {s['computed']} computed, "
            f"{summary['failed']} failed)")
    if s["computed"] or s["task_errors"]:
        line += (f" on {s['engine']} with {s['workers']} worker(s), {s['points_per_task']} point(s)/task, "
                 f"{s['wall_time']:.1f} s ({s['startup']:.1f} s of it starting the workers)")
    click.echo(line)
    if s.get("task_errors"):
        click.echo(f"amb-validate: warning: {s['task_errors']} points lost their task (worker failures); "
                   "rerun to compute them", err=True)
    click.echo(f"sweep: {result.title()}")
    for line in _table(summary, with_band=bool(summary["dims"].get("draw"))):
        click.echo(line)
    if summary["dims"].get("draw"):  # a Monte-Carlo sweep: the statistics of its outputs over the draws
        from amb_validate.report.pages import sweep_statistics_lines

        for line in sweep_statistics_lines(result):
            click.echo(line)
    crit = summary.get("critical_speeds") or {}
    if crit.get("damped_rpm"):
        click.echo("critical speeds of the linear model without blocks [r/min]: damped "
                   + ", ".join(f"{v:.0f}" for v in crit["damped_rpm"]) + "; undamped "
                   + ", ".join(f"{v:.0f}" for v in crit["undamped_rpm"]))
    click.echo(f"wrote {store}, " + ", ".join(str(p) for p in written.values()))
    _exit_if_points_failed(result, summary, store)


def _exit_if_points_failed(result, summary, store) -> None:
    """A sweep whose points failed is not a success: counts per reason and one example on stderr, exit 1."""
    import collections

    import numpy as np

    lost = int(result.stats.get("task_errors") or 0)
    if not summary["failed"] and not lost:
        return
    ds = result.to_dataset()
    status = np.asarray(ds["status"].values).astype(str).ravel()
    error = np.asarray(ds["error"].values).astype(str).ravel()
    counts = collections.Counter(s for s in status if s not in ("ok", ""))
    first = next((e for s, e in zip(status, error) if s not in ("ok", "") and e), "")
    reasons = ", ".join(f"{n} {s}" for s, n in counts.most_common())
    click.echo(f"amb-validate: error: {summary['failed']} of {summary['points']} points failed (failed runs: {reasons}); "
               f"e.g. {first.splitlines()[0] if first else 'no message'}; every reason is in {store} (variable error)",
               err=True)
    sys.exit(EXIT_POINTS_FAILED)
