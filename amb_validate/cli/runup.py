"""``amb-validate runup``: run-up / coast-down analysis of a recording (and of the model through its speed)."""

from __future__ import annotations

import json
import sys

import click

from amb_validate.cli._common import _clean_errors, _csv_options, _csv_settings, _parse_model_options, _parse_window


def _recorded_settings(record) -> tuple:
    """(blocks, model options) a synth recording names (``amb_validate.records.load_record`` puts them
    into the record's attrs); (None, {}) for any other record."""
    settings = json.loads(record.attrs.get("recorded_settings") or "{}")
    return settings.get("blocks"), settings.get("model_options", {})


def _parse_orders(text):
    from amb_validate.errors import InputError

    try:
        orders = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"--orders {text!r}: expected numbers separated by commas, e.g. 1,2") from None
    if not orders or any(not o > 0 for o in orders):
        raise InputError(f"--orders {text!r}: orders must be positive, e.g. 1,2")
    return orders


def _closed_form(params, lo_rpm, hi_rpm):
    """Eigenvalue critical speeds of the model's linear(ised) law over the tracked speeds (+-20 %)."""
    from amb_validate.model.runup_reference import critical_speeds

    law = params.options.amb_force_law
    linear = params if law != "pid_nonlinear" else params.replace(options=params.options.replace(amb_force_law="pid"))
    lo = max(0.8 * lo_rpm, 1.0)
    return {"law": linear.options.amb_force_law + (" (linearised pid_nonlinear)" if law == "pid_nonlinear" else ""),
            "range_rpm": [lo, 1.2 * hi_rpm],
            "crossings": [c.to_dict() for c in critical_speeds(linear, lo, 1.2 * hi_rpm)]}


def _closed_form_lines(closed) -> list:
    lines = [f"closed form ({closed['law']}, eigenvalues, {closed['range_rpm'][0]:.0f}-{closed['range_rpm'][1]:.0f} r/min):"]
    if not closed["crossings"]:
        lines.append("  no mode meets the shaft speed in this range")
    for c in closed["crossings"]:
        lines.append(f"  {c['speed_rpm']:8.0f} r/min  {c['whirl']:<8} zeta {c['damping_ratio']:.3f}  "
                     f"AF ~ 1/(2 zeta) = {c['amplification_estimate']:.2f}"
                     + ("  (< 2.5: critically damped, API 684)" if c["amplification_estimate"] < 2.5 else ""))
    return lines


@click.command("runup")
@click.argument("measured", type=click.Path(dir_okay=True, path_type=str))
@click.option("--rig", "rig_path", type=click.Path(path_type=str), default=None,
              help="Rig file (TOML) turning raw volts into displacement; required for TDMS/LVM/CSV recordings.")
@click.option("--sim", "run_sim", is_flag=True,
              help="Also run the model through MEASURED's speed profile and overlay its curves (dashed).")
@click.option("--params", "params_path", type=click.Path(path_type=str), default=None,
              help="Model parameter file (TOML); default data/params/paper.toml (also gives the clearances).")
@click.option("--model-option", "model_option_items", multiple=True, metavar="KEY=VALUE",
              help="Model option for --sim, repeatable (default: those a synth recording names, else the file's).")
@click.option("--blocks/--no-blocks", "blocks", default=None,
              help="--sim with or without assault blocks (default: as a synth recording says, else with).")
@click.option("--run-in", "run_in", type=float, default=1.0, show_default=True,
              help="--sim: simulated time [s] at the first speed before the record, discarded.")
@click.option("--orders", "orders_text", default="1,2", show_default=True, metavar="K,K,...",
              help="Shaft orders to track.")
@click.option("--slow-roll", "slow_roll", type=float, default=None, metavar="RPM",
              help="Subtract the 1X/2X vectors at this slow-roll speed [r/min] (runout compensation).")
@click.option("--unbalance-angle", "unbalance_angle", type=float, default=None, metavar="DEG",
              help="Unbalance angle from the keyphasor mark [deg], if known (synth recordings: 0).")
@click.option("--revolutions-per-point", "rev_per_point", type=int, default=1, show_default=True,
              help="Whole revolutions per tracked point.")
@click.option("--window", "window_text", default=None, metavar="T0:T1", help="Time window [s] analysed.")
@click.option("--waterfall-lines", type=int, default=60, show_default=True, help="Spectra in the waterfall.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=str), default=None,
              help="Write runup.json, runup.txt, runup.nc and the PNG plots here (created if missing).")
@click.option("--json", "as_json", is_flag=True, help="Print the analysis as JSON instead of the table.")
@_csv_options
@_clean_errors
def command(measured, rig_path, run_sim, params_path, model_option_items, blocks, run_in, orders_text, slow_roll,
            unbalance_angle, rev_per_point, window_text, waterfall_lines, out_dir, as_json, csv_rate, csv_channels):
    """Run-up / coast-down analysis of recording MEASURED (needs its keyphasor).

    \b
    Order tracking per revolution (1X, 2X: amplitude and phase against
    speed), critical speeds from the 1X peak (API 684 amplification factor,
    half-power method) and from the phase, Bode, polar, waterfall and shaft
    centreline plots; the model's closed-form critical speeds alongside.
    With --sim the model runs through the same speed profile and its curves
    overlay the measured ones.
    """
    from tqdm import tqdm

    from amb_validate.calibration import load_rig
    from amb_validate.errors import InputError
    from amb_validate.model.params import load_params
    from amb_validate.report.provenance import collect, input_paths
    from amb_validate.records import load_record
    from amb_validate.runup import runup, simulate_runup, write_outputs

    window = _parse_window(window_text)
    orders = _parse_orders(orders_text)
    model_options = _parse_model_options(model_option_items, "--model-option")
    if (model_options or blocks is not None) and not run_sim:
        raise InputError("--model-option and --blocks/--no-blocks need --sim (they change the model that is run)")
    if not (run_in >= 0 and run_in < float("inf")):
        raise InputError(f"--run-in {run_in:g}: must be a finite time >= 0 [s]")
    if waterfall_lines < 0:
        raise InputError(f"--waterfall-lines {waterfall_lines}: must be >= 0 (0: no waterfall)")
    steps = 2 + bool(run_sim) * 2 + bool(out_dir)
    notes = []
    with tqdm(total=steps, desc="runup", unit="step", file=sys.stderr, disable=None, leave=False) as bar:
        def step(what):
            bar.set_postfix_str(what)
            bar.update(0)

        step("reading")
        rig = load_rig(rig_path) if rig_path else None
        record = load_record(measured, rig, csv=_csv_settings(csv_rate, csv_channels))
        bar.update(1)
        recorded_blocks, recorded_options = _recorded_settings(record)
        if run_sim and not model_options and recorded_options:
            model_options = recorded_options
            notes.append(f"--sim uses the model options the recording names: amb_force_law="
                         f"{recorded_options.get('amb_force_law')} (override with --model-option)")
        params = load_params(params_path, options=model_options or None)
        analysis = dict(orders=orders, window=window, slow_roll_rpm=slow_roll, revolutions_per_point=rev_per_point,
                        waterfall_lines=waterfall_lines, unbalance_angle_deg=unbalance_angle,
                        clearance=params.amb.air_gap, backup_clearance=params.rotor.backup_clearance)
        step("analysing")
        result = runup(record, **analysis)
        bar.update(1)
        sim_result = None
        if run_sim:
            use_blocks = blocks if blocks is not None else (recorded_blocks if recorded_blocks is not None else True)
            if blocks is None and recorded_blocks is not None:
                notes.append(f"--sim {'with' if use_blocks else 'without'} blocks, as the recording says "
                             "(override with --blocks/--no-blocks)")
            step("simulating")
            sim_ds = simulate_runup(record, params, blocks=use_blocks, run_in=run_in)
            bar.update(1)
            step("analysing the simulation")
            if unbalance_angle is None:  # the model knows its unbalance angle
                analysis["unbalance_angle_deg"] = float(__import__("math").degrees(params.rotor.unbalance_phase))
            sim_result = runup(sim_ds, **analysis)
            bar.update(1)
        closed = _closed_form(params, result.info["speed_min_rpm"], result.info["speed_max_rpm"])
        options = {"sim": run_sim, "run_in_s": run_in if run_sim else None, "model_options": model_options,
                   "orders": orders, "window": window, "slow_roll_rpm": slow_roll,
                   "unbalance_angle_deg": unbalance_angle, "revolutions_per_point": rev_per_point,
                   "waterfall_lines": waterfall_lines}
        provenance = collect({"measured": measured}, params=params.source_file or params_path, rig=rig_path,
                             options=options, argv=sys.argv)
        result.provenance = provenance
        document = {"schema": "amb_validate.runup_report/1", "measured": result.to_dict(),
                    "simulated": None if sim_result is None else sim_result.to_dict(),
                    "closed_form": closed, "notes": notes, "provenance": provenance}
        written = None
        if out_dir:
            step("writing")
            markers = [(c["speed_rpm"], f"closed form {c['speed_rpm']:.0f} ({c['whirl']})")
                       for c in closed["crossings"] if c["whirl"] != "backward"]
            written = write_outputs(out_dir, result, sim_result, document=document,
                                    protected=input_paths(provenance), markers=markers)
            bar.update(1)
    if as_json:
        from amb_validate.compare import _json_safe

        click.echo(json.dumps(_json_safe(document), indent=1, allow_nan=False))
        return
    for note in notes:
        click.echo(f"note: {note}", err=True)
    click.echo("measured: " + result.table())
    if sim_result is not None:
        click.echo("\nsimulated (same speed profile): " + sim_result.table())
    click.echo("\n" + "\n".join(_closed_form_lines(closed)))
    if written:
        click.echo(f"\nwrote {len(written)} files in {written['json'].parent}")
