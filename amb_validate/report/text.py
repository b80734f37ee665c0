"""The comparison as a text table a person reads at a glance: µm, degrees and percent (display only)."""

from __future__ import annotations

import math

from amb_validate.roles import ROLES

UM = 1e6
DEG = 180.0 / math.pi

_ROLE_TITLES = {
    "measured": "measured",
    "simulated": "simulated",
    "baseline_measured": "meas. w/o",
    "baseline_simulated": "sim. w/o",
}

# (label, metric key, scale, decimals, difference key, difference style)
# style: "pct" = fraction shown in %, "deg" = radians shown in degrees, "um" = metres shown in µm,
# "db" = dB as is.
ROWS = [
    ("p-p [µm]", "ptp_m", UM, 2, "ptp_rel", "pct"),
    ("p-p per rev, mean [µm]", "ptp_rev_mean_m", UM, 2, "ptp_rev_mean_rel", "pct"),
    ("p-p per rev, std [µm]", "ptp_rev_std_m", UM, 2, None, None),
    ("S_max [µm]", "smax_m", UM, 2, "smax_rel", "pct"),
    ("1X amplitude 0-pk [µm]", "amplitude_1x_m", UM, 2, "amplitude_1x_rel", "pct"),
    ("1X phase lag [deg]", "phase_1x_rad", DEG, 1, "phase_1x_error_rad", "deg"),
    ("1X ellipse semi-major [µm]", "semi_major_m", UM, 2, "semi_major_rel", "pct"),
    ("1X ellipse semi-minor [µm]", "semi_minor_m", UM, 2, "semi_minor_rel", "pct"),
    ("1X ellipse tilt [deg]", "tilt_rad", DEG, 1, "tilt_error_rad", "deg"),
    ("whirl", "whirl", None, None, None, None),
    ("mean position [µm]", "mean_position_m", UM, 2, "mean_position_difference_m", "um"),
    ("2X amplitude 0-pk [µm]", "amplitude_2x_m", UM, 3, "amplitude_2x_rel", "pct"),
    ("3X amplitude 0-pk [µm]", "amplitude_3x_m", UM, 3, None, None),
    ("non-synchronous RMS [µm]", "broadband_rms_m", UM, 3, "broadband_rms_rel", "pct"),
    ("log-spectral distance [dB]", None, None, None, "lsd_db", "db"),
]

REDUCTION_ROWS = [
    ("p-p", "ptp_m"),
    ("p-p per rev, mean", "ptp_rev_mean_m"),
    ("S_max", "smax_m"),
    ("1X amplitude", "amplitude_1x_m"),
]


def _channels(nested, only=None) -> list:
    """[(label, value)] of a nested per-probe {plane: {axis: v}} or per-plane {plane: v} dict,
    restricted to the ``plane.axis`` channels in ``only`` (and their planes) when given (any spelling
    :func:`amb_validate.roles.channel_key` reads: ``left_x`` too)."""
    from amb_validate.roles import channel_key

    only = None if only is None else [channel_key(c) for c in only]
    out = []
    for plane, v in nested.items():
        if isinstance(v, dict):
            out.extend((f"{plane} {axis}", w) for axis, w in v.items()
                       if only is None or f"{plane}.{axis}" in only)
        elif only is None or any(c.split(".")[0] == plane for c in only):
            out.append((plane, v))
    return out


def _num(v, scale, decimals) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, str):
        return v
    if not math.isfinite(v):
        return "n/a"
    return f"{v * scale:.{decimals}f}"


def _diff(v, style) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    if style == "pct":
        return f"{v * 100:+.1f} %"
    if style == "deg":
        return f"{v * DEG:+.1f} deg"
    if style == "um":
        return f"{v * UM:+.2f} µm"
    return f"{v:.2f} dB"


def _grid(header, rows) -> list:
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    fmt = lambda r: "  ".join(str(c).ljust(w) if i < 2 else str(c).rjust(w)  # noqa: E731
                              for i, (c, w) in enumerate(zip(r, widths))).rstrip()
    return [fmt(header), fmt(["-" * w for w in widths]), *(fmt(r) for r in rows)]


def metric_rows(cmp, channels=None) -> tuple[list, list]:
    """Header and rows (lists of str) of the metrics table."""
    roles = [r for r in ROLES if r in cmp.metrics]
    header = ["metric", "channel", *(_ROLE_TITLES[r] for r in roles)]
    has_diff = cmp.differences is not None
    if has_diff:
        header.append("sim vs meas")
    rows = []
    below = cmp.options.get("below_noise") or {}
    for label, key, scale, dec, dkey, style in ROWS:
        if key is None and not has_diff:
            continue
        source = cmp.metrics[roles[0]][key] if key else cmp.differences[dkey]
        for i, (chan, _) in enumerate(_channels(source, channels)):
            cells = [label if i == 0 else "", chan]
            for r in roles:
                cells.append(_value_cell(cmp, r, key, chan, scale, dec) if key else "")
            if has_diff:
                reason = (below.get(dkey) or {}).get(chan.replace(" ", ".")) if dkey else None
                cells.append(reason or (_diff(dict(_channels(cmp.differences[dkey]))[chan], style) if dkey else ""))
            rows.append(cells)
    return header, rows


#: metrics shown as "< floor" where they are below the measured record's amplitude floor
_FLOORED = ("amplitude_1x_m", "amplitude_2x_m", "amplitude_3x_m")


def _value_cell(cmp, role, key, chan, scale, dec) -> str:
    """A metric's cell: its number, "< floor" for an order amplitude below the measured record's noise
    floor (:mod:`amb_validate.compare.noise`), "undefined" for the tilt of a round orbit."""
    value = dict(_channels(cmp.metrics[role][key]))[chan]
    noise = cmp.options.get("noise_floor")
    if noise and key in _FLOORED and " " in chan and isinstance(value, float) and math.isfinite(value):
        plane, axis = chan.split(" ", 1)
        floor = noise["amplitude_floor_m"][plane][axis]
        if value < floor:
            return f"< {floor * scale:.{dec}f}"
    rounds = (cmp.options.get("below_noise") or {}).get("round_orbits") or {}
    if key == "tilt_rad" and chan in rounds.get(role, ()):
        return "undefined"
    return _num(value, scale, dec)


def reduction_rows(cmp, channels=None) -> tuple[list, list]:
    """Header and rows of the reduction table (1 - with / without), the paper's values beside ours."""
    sides = list(cmp.reductions)
    header = ["reduction with blocks", "channel", *sides, "paper meas.", "paper sim."]
    rows = []
    paper_chan = cmp.paper["channel"].replace(".", " ")
    for label, key in REDUCTION_ROWS:
        for i, (chan, _) in enumerate(_channels(cmp.reductions[sides[0]][key], channels)):
            cells = [label if i == 0 else "", chan]
            cells += [_diff(dict(_channels(cmp.reductions[s][key]))[chan], "pct").lstrip("+") for s in sides]
            is_paper = key == "ptp_m" and chan == paper_chan
            cells += [f"~{cmp.paper['measured'] * 100:.0f} %" if is_paper else "",
                      f"~{cmp.paper['simulated'] * 100:.0f} %" if is_paper else ""]
            rows.append(cells)
    return header, rows


def verdict_lines(cmp) -> list:
    if cmp.verdict is None:
        return ["verdict: none (no tolerances given)"]
    checks = cmp.verdict["checks"]
    n_ok = sum(c["passed"] for c in checks)
    lines = [f"verdict: {'PASS' if cmp.verdict['passed'] else 'FAIL'} ({n_ok} of {len(checks)} checks passed)"]
    for c in checks:
        value = "n/a" if c["value"] is None else f"{c['value']:.4g}"
        rel = "<=" if c["passed"] else ">"
        where = f" at {c['channel']}" if c["channel"] else ""
        extra = f" (not available: {', '.join(c['not_available'])})" if c["not_available"] else ""
        lines.append(f"  {c['key']:<14} {value} {rel} {c['limit']:g}{where}  "
                     f"{'ok' if c['passed'] else 'EXCEEDED'}{extra}")
    return lines


def header_lines(cmp) -> list:
    o = cmp.options
    lines = []
    for role in (r for r in ROLES if r in cmp.metrics):
        w = o["window_s"][role]
        speed = o["speed_rpm"][role]
        source = cmp.sources.get(role) or "<dataset>"
        if (o.get("kind") or {}).get(role) == "simulated" and source.endswith(".toml"):
            source = f"simulation, parameters {source}"
        lines.append(f"{role:<19} {source}")
        synthetic = (o.get("synthetic") or {}).get(role)
        if synthetic:
            lines.append(f"{'':<19} SYNTHETIC, not a measurement: {synthetic[3:].lstrip(': ').strip()}")
        lines.append(f"{'':<19} window {w[0]:.4f}-{w[1]:.4f} s, {speed:.0f} r/min, "
                     f"1X phase from {o['phase_reference'][role]}"
                     + (f", resampled ({o['resampled'][role]})" if role in o["resampled"] else ""))
        flags = (o.get("quality_flags") or {}).get(role)
        if flags:
            listing = "; ".join(f"{ch}: " + ", ".join(f"{k} {v}" for k, v in c.items()) for ch, c in flags.items())
            lines.append(f"{'':<19} quality flags: {listing}")
    lines.append(f"{o['n_revolutions']} whole revolutions per record at {o['sample_rate_hz']:g} Hz"
                 + ("; differences are simulated relative to measured" if cmp.differences is not None else ""))
    lines += [f"note: {note}" for note in o.get("notes") or ()]  # which rig, where the settings came from
    lines += noise_lines(cmp)
    return lines


def noise_lines(cmp) -> list:
    """The measured record's noise floor in one line (what "below noise" and "< floor" mean)."""
    noise = cmp.options.get("noise_floor")
    if not noise:
        return []
    floors = [v for axes in noise["amplitude_floor_m"].values() for v in axes.values()]
    white = [v for axes in noise["white_noise_rms_m"].values() for v in axes.values()]
    step = noise.get("converter_step_m")
    def span(values, fmt):
        lo, hi = format(min(values) * UM, fmt), format(max(values) * UM, fmt)
        return lo if lo == hi else f"{lo}-{hi}"

    return [f"noise floor of the measured record: order amplitudes below {span(floors, '.3g')} µm "
            f"are noise (max of {noise['sigmas']:g} sigma of a least-squares amplitude over {noise['n_samples']} samples"
            + (f" and the converter step {step * UM:.3g} µm" if step else "; converter step unknown")
            + f"); white-noise RMS {span(white, '.3g')} µm; the log-spectral distance "
            "counts only PSD bins above the measured noise"]


#: the rows of the short summary (repr): label, metric, scale, decimals, difference key, style
SUMMARY_ROWS = [r for r in ROWS if r[1] in ("ptp_m", "amplitude_1x_m", "phase_1x_rad")]


def summary_rows(cmp) -> tuple[list, list]:
    """Header and rows of the short summary: p-p, 1X amplitude and phase per channel and role."""
    roles = [r for r in ROLES if r in cmp.metrics]
    header = ["metric", "channel", *(_ROLE_TITLES[r] for r in roles)] + (["sim vs meas"] if cmp.differences else [])
    rows = []
    for label, key, scale, dec, dkey, style in SUMMARY_ROWS:
        for i, (chan, _) in enumerate(_channels(cmp.metrics[roles[0]][key])):
            cells = [label if i == 0 else "", chan]
            cells += [_num(dict(_channels(cmp.metrics[r][key]))[chan], scale, dec) for r in roles]
            if cmp.differences:
                cells.append(_diff(dict(_channels(cmp.differences[dkey]))[chan], style))
            rows.append(cells)
    return header, rows


def summary_text(cmp) -> str:
    """A few lines for ``repr(Comparison)``: roles, alignment, the left-plane headline numbers, verdict."""
    o = cmp.options
    roles = [r for r in ROLES if r in cmp.metrics]
    names = ", ".join(f"{r} ({_short(cmp.sources.get(r))})" for r in roles)
    head = f"<amb_validate.Comparison: {names}>"
    lines = [head, f"alignment: {o.get('n_revolutions')} whole revolutions at {o.get('sample_rate_hz', 0):g} Hz"]
    header, rows = summary_rows(cmp)
    rows = [r for r in rows if r[1].startswith("left")][:6]
    lines += ["  " + line for line in _grid(header, rows)]
    lines.append(verdict_lines(cmp)[0] + "  (.table() for every metric, .to_dict(), .plot(), .save(dir))")
    return "\n".join(lines)


def _short(source) -> str:
    if not source:
        return "dataset"
    text = str(source)
    return "simulation" if text.endswith(".toml") else text.replace("\\", "/").rsplit("/", 1)[-1]


def format_table(cmp, channels=None) -> str:
    """The whole text report: sources and windows, metrics table, reductions, verdict.

    ``channels`` (``"plane.axis"`` strings) restricts the table rows; default all channels.
    """
    lines = header_lines(cmp) + [""]
    lines += _grid(*metric_rows(cmp, channels))
    if cmp.reductions:
        lines += [""] + _grid(*reduction_rows(cmp, channels))
        lines.append(f"paper: {cmp.paper['quote_measured']}; {cmp.paper['quote_simulated']}")
    lines += iso14839_2_lines(cmp)
    lines += [""] + verdict_lines(cmp)
    return "\n".join(lines)


def iso14839_2_rows(cmp):
    """(header, rows) of the ISO 14839-2 evaluation (µm, fraction of C_min, zone) per role and plane."""
    header = ["record", "plane", "D_max [µm]", "D_max/C_min", "zone", "S_max/C_min", "zone (about mean)"]
    rows = []
    for role, ev in (cmp.iso14839_2 or {}).items():
        for plane, v in ev["planes"].items():
            rows.append([role, plane, f"{v['d_max_m'] * UM:.2f}", f"{v['d_max_fraction']:.3f}", v["zone"],
                         f"{v['s_max_fraction']:.3f}", v["zone_about_mean"]])
    return header, rows


def iso14839_2_lines(cmp) -> list:
    """The ISO 14839-2 block of the text table (empty when C_min was not known)."""
    if not cmp.iso14839_2:
        return []
    ev = next(iter(cmp.iso14839_2.values()))
    lim = ev["limits"]
    lines = ["", f"ISO 14839-2: displacement against C_min = {ev['c_min_m'] * UM:.4g} µm ({ev['c_min_source']}); "
                 f"zones A/B/C/D at {', '.join(f'{b:g}' for b in lim['boundaries'])} C_min ({lim['status']})"]
    return lines + _grid(*iso14839_2_rows(cmp))


__all__ = ["format_table", "metric_rows", "reduction_rows", "verdict_lines", "header_lines", "summary_rows",
           "summary_text"]
