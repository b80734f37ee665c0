"""``amb-validate info``: channels, rate, flags and speed of a recording."""

from __future__ import annotations

import click

from amb_validate.cli._common import _clean_errors, _csv_options, _csv_settings

def _fmt_number(value, spec: str = ".6g") -> str:
    return "-" if value is None else format(value, spec)


def _fmt_rate(rate, duration=None) -> str:
    """``at 20000 Hz``, or why there is no rate: the file gives no time base at all, or its (measured)
    times are not uniformly spaced (they still span a duration)."""
    if rate is not None:
        return f"at {_fmt_number(rate)} Hz"
    return "(no time base)" if duration is None else "(non-uniform sample times)"


def _fmt_flags(entry: dict) -> str:
    """Non-zero flags of one channel, e.g. ``nan 3, clipped 12``; ``-`` if none."""
    parts = [f"{flag} {item['count']}" for flag, item in entry.items()
             if isinstance(item, dict) and item.get("count")]
    return ", ".join(parts) or "-"


def _info_table(info: dict) -> str:
    """Human-readable form of :func:`amb_validate.calibration.file_info` (µm and r/min only here)."""
    status = info["file_status"] or "unknown"
    lines = [
        f"file         {info['file']}",
        f"format       {info['format'] or '?'} ({status})",
        f"start time   {info['start_time'] or 'unknown'}",
        f"samples      {info['samples']} {_fmt_rate(info['sample_rate'], info['duration'])}, "
        f"duration {_fmt_number(info['duration'])} s",
        f"units        {', '.join(u or '(none)' for u in info['units']) or '-'}",
    ]
    if info["speed_rpm"] is not None:
        revs = f", {info['revolutions']} revolutions" if info["revolutions"] else ""
        lines.append(f"speed        {info['speed_rpm']:.6g} r/min ({info['speed_source']}{revs})")
    else:
        lines.append("speed        unknown (no keyphasor via --rig, no speed_rpm/rpm property in the file)")
    if info["rig"]:
        lines.append(f"rig          {info['rig']['source'] or info['rig']['file']}")
    if info["synthetic"] is not None:
        lines.append(f"synthetic    {info['synthetic']}")
    if len(info["time_bases"]) > 1:
        bases = "; ".join(f"{b['dim']}: {b['samples']} {_fmt_rate(b['sample_rate'], b['duration'])}" for b in info["time_bases"])
        lines.append(f"time bases   {bases}")
    header = ("channel", "role", "units", "samples", "rate [Hz]", "min", "max", "flags")
    rows = [
        (c["name"], c["role"] or "-", c["units"] or "-", str(c["samples"]), _fmt_number(c["sample_rate"]),
         _fmt_number(c["min"]), _fmt_number(c["max"]), _fmt_flags(info["quality_flags"].get(c["name"], {})))
        for c in info["channels"]
    ]
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    lines.append("")
    for row in [header, *rows]:
        lines.append("  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())
    return "\n".join(lines)


@click.command("info")
@click.argument("file", type=click.Path(dir_okay=True, path_type=str))
@click.option("--rig", "rig_path", type=click.Path(path_type=str), default=None,
              help="Rig file (TOML): channel roles, DAQ range, linear ranges, keyphasor speed (default: "
                   "FILE.rig.toml beside FILE, or the rig in FILE's properties).")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output (keys: docs/info_json.md).")
@_csv_options
@_clean_errors
def command(file, rig_path, as_json, csv_rate, csv_channels):
    """Channels, sample rate, duration, file status, quality flags and speed of a recording FILE."""
    import json

    from amb_validate.io import read
    from amb_validate.records import read_options_for

    raw = read(file, **read_options_for(file, _csv_settings(csv_rate, csv_channels)))
    from amb_validate.calibration import file_info
    from amb_validate.records import find_rig

    try:
        info = file_info(raw, find_rig(raw, rig_path))
    finally:
        raw.close()
    click.echo(json.dumps(info, indent=2) if as_json else _info_table(info))
