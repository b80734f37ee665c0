"""``amb-validate synth``: a synthetic rig recording from the rig emulator."""

from __future__ import annotations

import click

from amb_validate.cli._common import _clean_errors, _note_cold_start, echo_notes, model_flags, model_inputs
from amb_validate.cli._weights import add_weight_option, apply_weights


@click.command("synth")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False),
              help="Output recording (.tdms or .lvm).")
@model_inputs(blocks_help="With / without the assault blocks (default: the rig file's [model] blocks, else with).",
              model_option_help="Model option on top of amb_force_law=pid_nonlinear (the package default with the "
                                "bundled parameter file), repeatable (recorded in the file).",
              rig_help="Rig file (TOML) whose [model] section describes the machine to emulate: params, blocks, "
                       "force law, touchdown clearance, running speed (the probes are the emulator's).")
@click.option("--rpm", type=float, default=None,
              help="Shaft speed [r/min] (default: the rig file's [model] running_speed, else the parameter file's, "
                   "12000 for the bundled one).")
@click.option("--t-end", type=float, default=0.2, show_default=True, help="Record length [s].")
@click.option("--noise-um", type=float, default=0.2, show_default=True,
              help="White probe noise [µm RMS] per probe.")
@click.option("--seed", type=int, default=0, show_default=True, help="Noise seed.")
@click.option("--drift-rpm-per-s", type=float, default=0.0, show_default=True,
              help="Speed drift [r/min per s] about --rpm: the model is simulated through that ramp.")
@click.option("--ramp", "ramp_text", default=None, metavar="RPM0:RPM1",
              help="Run-up (RPM0 < RPM1) or coast-down: linear speed from RPM0 at the record start to RPM1 at "
                   "its end, RPM0 during --settle; replaces --rpm.")
@click.option("--format", "fmt", type=click.Choice(["tdms", "lvm"]), default=None,
              help="Output format (default: from the suffix of --out).")
@click.option("--sample-rate", type=float, default=20000.0, show_default=True, help="Board sample rate [Hz].")
@click.option("--settle", type=float, default=1.0, show_default=True,
              help="Run-in simulated and discarded before the record [s], so that the record is in "
                   "steady state as a rig's would be (the PID integral settles with ~0.14 s); 0 records "
                   "from the moment the bearings switch on.")
@click.option("--rig-out", type=click.Path(dir_okay=False), default=None,
              help="Also write the matching rig description file (TOML).")
@click.option("--overwrite", is_flag=True, help="Replace existing output files.")
@click.option("--inject", "inject_kind", type=click.Choice(["multisine", "chirp", "swept-sine"]), default=None,
              help="ISO 14839-3 measurement: inject this test signal at the controllers' summing point and "
                   "record it (channels Injection/<plane>_<axis>); PID laws only.")
@click.option("--inject-um", type=float, default=2.0, show_default=True,
              help="--inject amplitude [µm] (RMS per axis for a multisine, peak for chirp and swept-sine).")
@click.option("--inject-band", default="20:2000", show_default=True, metavar="F0:F1",
              help="--inject frequency band [Hz].")
@click.option("--inject-axis", "inject_axes", multiple=True, default=("all",), show_default=True,
              help="Loops to excite (left_x, left_y, right_x, right_y or all), repeatable; chirp and "
                   "swept-sine excite one loop after the other, a multisine all at once on interleaved lines.")
@click.option("--inject-resolution", type=float, default=10.0, show_default=True,
              help="Multisine line spacing [Hz] (period 1/value); swept-sine: tones = band width / value, at most 60.")
@add_weight_option
@_clean_errors
def command(out, params_path, rig_path, allow_outside_ranges, model_option_items, blocks, rpm, t_end, noise_um,
            seed, drift_rpm_per_s, ramp_text, fmt, sample_rate, settle, rig_out, overwrite, inject_kind, inject_um,
            inject_band, inject_axes, inject_resolution, add_weights=()):
    """Make a synthetic rig recording: simulation + emulated probes, keyphasor and NI-9215 board."""
    import math as _math
    from pathlib import Path as _Path

    from amb_validate import emulator, export
    from amb_validate._atomic import PARAMS_INPUT, check_outputs
    from amb_validate.errors import InputError
    from amb_validate.records import model_setup

    from amb_validate.limits import check_seed

    model_options = model_option_items
    check_seed(seed, f"--seed {seed}")
    if not (_math.isfinite(noise_um) and noise_um >= 0):
        raise InputError(f"--noise-um must be >= 0, got {noise_um!r}")
    profile = _parse_ramp(ramp_text, t_end, drift_rpm_per_s)
    # the model: flags > the rig file's [model] > the package (pid_nonlinear with the bundled file); a typed
    # speed checked like the parameter file's text.speed
    setup = model_setup(None, **model_flags(params_path, rig_path, model_option_items, blocks, allow_outside_ranges),
                        rpm=rpm if profile is None else None, default_options={"amb_force_law": "pid_nonlinear"},
                        with_speed=profile is None)
    rpm = setup.rpm
    no_blocks = not setup.blocks
    params_file = params_path
    injection = _injection(inject_kind, inject_um, inject_band, inject_axes, inject_resolution, t_end,
                           None if profile is not None else rpm)
    out_path = _Path(out)
    export.output_format(out_path.absolute(), fmt)  # fail on a bad suffix before simulating
    # every input (the default parameter file too) against every output, before the simulation
    check_outputs({"--out": out, "--rig-out": rig_out},
                  {PARAMS_INPUT: setup.sources["params"]["value"], "--rig": rig_path}, overwrite=overwrite)
    echo_notes(setup.notes)
    _note_cold_start()
    chain = emulator.SensorChain(probe_noise=noise_um * 1e-6)
    # the command in canonical form (output by file name only), recorded in the file
    command = (f"amb-validate synth --out {out_path.name}"
               + (f" --params {params_file}" if params_file else "")
               + (f" --rig {_Path(rig_path).name}" if rig_path else "")
               + (" --allow-outside-ranges" if allow_outside_ranges else "")
               + (f" --ramp {ramp_text.strip()}" if profile is not None else f" --rpm {rpm:g}")
               + f" --t-end {t_end:g}" + (" --no-blocks" if no_blocks else "")
               + f" --noise-um {noise_um:g} --seed {seed}"
               + ("" if profile is not None else f" --drift-rpm-per-s {drift_rpm_per_s:g}")
               + f" --sample-rate {sample_rate:g} --settle {settle:g}"
               + "".join(f" --model-option {o}" for o in model_options) + (f" --format {fmt}" if fmt else "")
               + "".join(f" --add-weight {w}" for w in add_weights)
               + (f" --inject {inject_kind} --inject-um {inject_um:g} --inject-band {inject_band}"
                  + "".join(f" --inject-axis {a}" for a in inject_axes)
                  + f" --inject-resolution {inject_resolution:g}" if injection is not None else ""))
    # the options the model runs with, the force law always (emulate's own default is pid_nonlinear)
    options = {"amb_force_law": setup.params.options.amb_force_law, **setup.options}
    model_params = apply_weights(setup.params, add_weights)
    raw = emulator.emulate(model_params, rpm=rpm, t_end=t_end, sample_rate=sample_rate, blocks=setup.blocks,
                      chain=chain, seed=seed, drift_rpm_per_s=drift_rpm_per_s, settle=settle,
                      options=options, properties={"command": command},
                      speed_profile=profile, injection=injection)
    written = export.write_recording(raw, out_path, format=fmt, overwrite=overwrite)
    figures = emulator.noise_figures(chain)
    click.echo(f"wrote {written} ({written.stat().st_size} bytes): {raw.sizes['time']} samples at "
               f"{sample_rate:g} Hz x {len(raw.data_vars)} channels ({', '.join(raw.data_vars)})")
    click.echo(f"synthetic: {raw.attrs['synthetic']}")
    click.echo(f"chain: {chain.sensitivity * 1e-3:g} mV/µm, zero gap {chain.zero_gap_voltage:g} V, probes at "
               f"{', '.join(f'{_math.degrees(a):g}' for a in chain.probe_angles)} deg, noise "
               f"{noise_um:g} um RMS; board LSB {figures['lsb_V'] * 1e6:.1f} uV = "
               f"{figures['lsb_m'] * 1e9:.1f} nm, quantisation {figures['quantisation_rms_m'] * 1e9:.1f} nm RMS; "
               f"expected total {figures['total_rms_per_probe_m'] * 1e6:.3f} µm RMS per probe")
    if rig_out:
        rig_path = emulator.write_rig_file(rig_out, chain, overwrite=overwrite)
        click.echo(f"wrote rig file {rig_path}")


def _injection(kind, amplitude_um, band, axes, resolution, t_end, rpm):
    """The --inject signal over the record (None without --inject); a multisine leaves the shaft orders free."""
    from amb_validate.errors import InputError
    from amb_validate.model.injection import Injection

    if kind is None:
        return None
    try:
        f0, f1 = (float(v) for v in band.split(":"))
    except ValueError:
        raise InputError(f"--inject-band {band!r}: expected F0:F1 in Hz, e.g. 20:2000") from None
    if not (0 < f0 < f1 and _finite(f0, f1)):
        raise InputError(f"--inject-band {band!r}: need 0 < F0 < F1")
    if not (resolution > 0 and _finite(resolution)):
        raise InputError(f"--inject-resolution must be > 0 Hz, got {resolution!r}")
    axes = "all" if "all" in axes else list(axes)
    n_axes = 4 if axes == "all" else len(axes)
    a = amplitude_um * 1e-6
    if kind == "multisine":
        orders = [k * rpm / 60.0 for k in range(1, int(f1 * 60.0 / rpm) + 2)] if rpm else []
        return Injection.multisine(a, f0, f1, 1.0 / resolution, axes=axes, exclude_hz=orders)
    if kind == "chirp":  # periodic: sweeps of 1/resolution s back to back, as many as fit each loop's slot
        period = 1.0 / resolution
        repeats = int(t_end / n_axes / period + 1e-9)
        if repeats < 2:
            raise InputError(f"--inject chirp: --t-end {t_end:g} s holds fewer than 2 sweeps of {period:g} s per loop "
                             "(one for the onset, one to measure); lengthen --t-end or raise --inject-resolution")
        return Injection.chirp(a, f0, f1, period, repeats=repeats, axes=axes)
    tones = max(1, min(60, int((f1 - f0) / resolution)))
    return Injection.swept_sine(a, f0, f1, tones, t_end / (n_axes * tones), axes=axes)


def _parse_ramp(text, t_end, drift_rpm_per_s):
    """``RPM0:RPM1`` -> the run-up/coast-down profile over the record (None without --ramp)."""
    from amb_validate.errors import InputError
    from amb_validate.model.speed_profile import SpeedProfile

    if text is None:
        return None
    if drift_rpm_per_s:
        raise InputError("--ramp and --drift-rpm-per-s exclude each other (a ramp is the whole speed profile)")
    try:
        rpm0, rpm1 = (float(v) for v in text.split(":"))
    except ValueError:
        raise InputError(f"--ramp {text!r}: expected RPM0:RPM1 in r/min, e.g. 2000:20000") from None
    if not (rpm0 > 0 and rpm1 > 0 and _finite(rpm0, rpm1)):
        raise InputError(f"--ramp {text!r}: both speeds must be positive numbers of r/min")
    if not (t_end > 0 and _finite(t_end)):
        raise InputError(f"--t-end must be a positive number of seconds, got {t_end!r}")
    return SpeedProfile.ramp(rpm0, rpm1, 0.0, t_end)


def _finite(*values) -> bool:
    import math

    return all(math.isfinite(v) for v in values)
