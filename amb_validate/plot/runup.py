"""Figures of a run-up / coast-down (:class:`amb_validate.runup.RunupResult`): Bode, polar (Nyquist),
waterfall (cascade) and shaft centreline.  µm, degrees and r/min for display only.

``overlay`` (another RunupResult, e.g. the simulation following the same speed profile) is drawn dashed
on top of the main (measured) one.  matplotlib is imported inside the functions (see plot/__init__).
"""

from __future__ import annotations

import math

import numpy as np

from amb_validate.plot import figure, new_figure

UM = 1e6
MAIN = {"linestyle": "-", "lw": 1.3}
OVER = {"linestyle": "--", "lw": 1.3}
AXIS_COLOURS = {"x": "#1f3b73", "y": "#d1495b"}
POLAR_COLOURS = {"main": "#1f3b73", "overlay": "#d1495b"}


def _label(result, default):
    kind = result.info.get("kind") or default
    return "synthetic " + kind if result.info.get("synthetic", "").startswith("yes") and kind == "measured" else kind


#: points whose order amplitude is below this fraction of the largest have no phase worth drawing (e.g.
#: at the slow roll after compensation)
PHASE_MIN_FRACTION = 0.02


def _curve(result, plane, axis, order=1.0, compensated=None):
    """(speed [r/min], amplitude [µm], lag [deg], vector) of one probe, sorted by speed.  The lag is
    unwrapped along speed from the first point with a usable amplitude, on the branch where that point
    lies in [0°, 360°) (metrics/phase.py); points before it get NaN."""
    vec = result.vectors(order, compensated=compensated).sel(plane=plane, axis=axis).values
    speed = result.track["speed_rpm"].values
    idx = np.argsort(speed, kind="stable")
    speed, vec = speed[idx], vec[idx]
    amp = np.abs(vec)
    lag = np.full(vec.shape, np.nan)
    usable = np.flatnonzero(amp >= PHASE_MIN_FRACTION * amp.max()) if amp.size and amp.max() > 0 else []
    if len(usable):
        i0 = int(usable[0])
        from amb_validate.metrics.phase import unwrap_along

        lag[i0:] = np.degrees(unwrap_along(-np.angle(vec[i0:])))  # the package's convention (metrics/phase.py)
    return speed, amp * UM, lag, vec


def source_text(result) -> str:
    """What the figure shows, in words: ``"synthetic measured: rec.tdms"``, ``"simulated, following
    rec.tdms"`` (a simulation's source is ``<simulation following /path/rec.tdms>``), or the kind alone."""
    src = str(result.info.get("source_file") or "")
    inner = src[1:-1] if src.startswith("<") and src.endswith(">") else src
    follows = inner.startswith("simulation following ")
    if follows:
        inner = inner[len("simulation following "):]
    name = inner.replace("\\", "/").rsplit("/", 1)[-1]
    tag = "simulated" if follows else _label(result, "measured")
    if not name:
        return tag
    return f"{tag}, following {name}" if follows else f"{tag}: {name}"


def _title(fig, result, what, overlay=None):
    i = result.info
    text = (f"{what}: {i['direction']} {i['speed_start_rpm']:.0f} → {i['speed_end_rpm']:.0f} r/min"
            + (" (slow roll compensated)" if result.compensated else ""))
    text += f"\n{source_text(result)}"
    if overlay is not None:
        text += f" — dashed: {_label(overlay, 'overlay')}"
    fig.suptitle(text, fontsize=10)


def plot_bode(result, *, overlay=None, order: float = 1.0, compensated=None, markers=()):
    """Bode plot: order amplitude [µm] (top) and phase lag [deg] (bottom) against speed, one column per
    plane, x and y probes in two colours; critical speeds read by the analysis marked (peak: dotted line,
    half-power band shaded; phase reading: dash-dot); ``markers``: (rpm, label) pairs drawn as green
    lines (e.g. the closed-form critical speeds)."""
    planes = [str(p) for p in result.track["plane"].values]
    axes = [str(a) for a in result.track["axis"].values]
    from matplotlib.ticker import MaxNLocator

    fig, ax = new_figure(2, len(planes), figsize=(10.0, 6.5), sharex=True)
    main_tag = _label(result, "measured")
    over_tag = None if overlay is None else _label(overlay, "overlay")
    if over_tag == main_tag:
        over_tag += " (dashed)"
    for j, p in enumerate(planes):
        for a in axes:
            colour = AXIS_COLOURS.get(a, None)
            for res, style, tag in ((result, MAIN, main_tag), (overlay, OVER, over_tag)):
                if res is None:
                    continue
                s, amp, lag, _ = _curve(res, p, a, order, compensated)
                ax[0, j].plot(s, amp, color=colour, label=f"{a} {tag}", **style)
                ax[1, j].plot(s, lag, color=colour, **style)
        if order == 1.0:
            _mark_critical(ax[:, j], result, p)
        for rpm, text in markers:
            for k in range(2):
                ax[k, j].axvline(rpm, color="#2a9d8f", lw=1.0, ls="--")
            ax[0, j].annotate(text, (rpm, ax[0, j].get_ylim()[1]), fontsize=7, color="#2a9d8f", rotation=90,
                              xytext=(-9, -4), textcoords="offset points", va="top", ha="left")
        ax[0, j].set_title(f"{p} plane, {order:g}X", fontsize=10)
        ax[0, j].set_ylabel("amplitude (0-pk) [µm]")
        ax[1, j].set_ylabel("phase lag [deg]")
        ax[1, j].set_xlabel("speed [r/min]")
        ax[1, j].xaxis.set_major_locator(MaxNLocator(6))
        for k in range(2):
            ax[k, j].grid(alpha=0.3)
    handles, labels = ax[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 4), fontsize=8, frameon=False)
    fig.subplots_adjust(bottom=0.15, top=0.88)
    _title(fig, result, "Bode", overlay)
    return fig


def _mark_critical(ax_pair, result, plane):
    seen = set()
    phase_text = []
    for c in result.summary(plane=plane):
        if math.isfinite(c["speed_peak_rpm"]) and ("peak", round(c["speed_peak_rpm"])) not in seen:
            seen.add(("peak", round(c["speed_peak_rpm"])))
            for a in ax_pair:
                a.axvline(c["speed_peak_rpm"], color="0.3", ls=":", lw=1)
            if math.isfinite(c["amplification_factor"]):
                for a in ax_pair:
                    a.axvspan(c["n1_rpm"], c["n2_rpm"], color="0.85", alpha=0.5, lw=0)
                ax_pair[0].annotate(f"Nc {c['speed_peak_rpm']:.0f}\nAF {c['amplification_factor']:.1f}",
                                    (c["speed_peak_rpm"], c["amplitude_peak_m"] * UM), fontsize=7,
                                    xytext=(4, -2), textcoords="offset points", va="top")
        if math.isfinite(c["speed_phase_rpm"]):
            ax_pair[1].axvline(c["speed_phase_rpm"], color="0.4", ls="-.", lw=0.8)
            phase_text.append(f"{c['axis']} {c['speed_phase_rpm']:.0f}")
    if phase_text:
        how = _reference_text(result, plane)
        ax_pair[1].text(0.98, 0.04, "critical from the phase [r/min]:\n" + ", ".join(phase_text) + how,
                        transform=ax_pair[1].transAxes, fontsize=7, ha="right", va="bottom",
                        bbox={"facecolor": "white", "edgecolor": "0.8", "alpha": 0.9})


def _reference_text(result, plane) -> str:
    """What the plane's phase-only readings are 90° past, in a few words (empty if mixed or unknown)."""
    refs = {k: v for k, v in result.info.get("in_phase_lags", {}).items() if k.split(".")[0] == plane}
    sources = {v["source"] for v in refs.values()}
    if any(c["method"] == "1X peak" for c in result.summary(plane=plane)) or len(sources) != 1:
        return ""
    source = sources.pop()
    if source == "unbalance angle":
        return f"\n90° past the unbalance, β = {result.options.get('unbalance_angle_deg'):g}°"
    if source == "given":
        return "\n90° past the recording's low-speed lag"
    speeds = sorted({round(v["speed_rpm"]) for v in refs.values() if v.get("speed_rpm")})
    return "\n90° past the lag at " + "/".join(f"{v:.0f}" for v in speeds) + " r/min (assumed in phase)"


def plot_polar(result, *, overlay=None, order: float = 1.0, compensated=None, labels: int = 6):
    """Polar (Nyquist) plot of the order vector per probe: radius = amplitude [µm], angle = the phase lag,
    growing clockwise (against the rotation +x → +y), 0 at the right; ``labels`` speeds [r/min] marked
    along the curve."""
    planes = [str(p) for p in result.track["plane"].values]
    axes = [str(a) for a in result.track["axis"].values]
    fig = figure(figsize=(9.0, 9.0))
    fig.subplots_adjust(left=0.06, right=0.96, bottom=0.08, top=0.86, wspace=0.35, hspace=0.45)
    for i, p in enumerate(planes):
        for j, a in enumerate(axes):
            axp = fig.add_subplot(len(planes), len(axes), i * len(axes) + j + 1, projection="polar")
            for res, style, key in ((result, MAIN, "main"), (overlay, OVER, "overlay")):
                if res is None:
                    continue
                s, amp, lag, _ = _curve(res, p, a, order, compensated)
                tag = _label(res, key) + (" (dashed)" if key == "overlay" and _label(res, key) == _label(result, "main") else "")
                axp.plot(np.radians(lag), amp, color=POLAR_COLOURS[key], label=tag, **style)
                if key == "main" and s.size:
                    for target in np.linspace(s[0], s[-1], labels):
                        k = int(np.nanargmin(np.where(np.isfinite(lag), np.abs(s - target), np.nan))) \
                            if np.isfinite(lag).any() else 0
                        axp.plot(np.radians(lag[k]), amp[k], "o", ms=3, color="0.2")
                        axp.annotate(f"{s[k]:.0f}", (np.radians(lag[k]), amp[k]), fontsize=6,
                                     xytext=(3, 3), textcoords="offset points")
            axp.set_theta_direction(-1)  # the lag grows clockwise, against the rotation +x -> +y
            axp.set_title(f"{p} {a}, {order:g}X [µm]; angle = lag [deg]", fontsize=9, pad=14)
            axp.tick_params(labelsize=7)
    handles, lab = fig.axes[0].get_legend_handles_labels()
    fig.legend(handles, lab, loc="lower center", ncol=2, fontsize=8, frameon=False)
    _title(fig, result, "Polar (speeds in r/min along the curve; lag clockwise)", overlay)
    return fig


def stacked_spectra(ax, f, speed, amp, *, lines: float = 4.0, colour="#1f3b73") -> tuple[float, float, float]:
    """Draw spectra ``amp`` (line, frequency) [µm] stacked at their ``speed`` [r/min] from the back (high
    speed), so nearer lines hide farther ones; the largest line spans ``lines`` line spacings.  Sets the
    y-limits so that the top line is whole, with a free strip above it for labels.  Returns (scale
    [r/min per µm], line spacing [r/min], top of the highest drawn line [r/min])."""
    span = float(speed.max() - speed.min()) or 1.0
    step = span / max(len(speed) - 1, 1)
    scale = lines * step / max(float(amp.max()), 1e-30)
    peak = float(speed.min())
    for k in np.argsort(speed)[::-1]:
        base = speed[k]
        y = base + scale * amp[k]
        ax.fill_between(f, base, y, color="white", lw=0, zorder=2 * (len(speed) - k))
        ax.plot(f, y, color=colour, lw=0.6, zorder=2 * (len(speed) - k) + 1)
        peak = max(peak, float(np.nanmax(y)))
    ax.set_ylim(float(speed.min()) - step, peak + LABEL_STRIP * step)  # the top line whole, a strip above
    return scale, step, peak


#: free room above the highest spectrum of a waterfall, in line spacings (the order labels live there)
LABEL_STRIP = 3.0


def order_lines(ax, orders, f_min: float, f_max: float, peak: float, top: float) -> None:
    """Order lines k × speed (dashed) from the origin to the top of the axes, each labelled where no
    spectrum is: in the strip above the highest line (``peak``) when the line gets there inside the
    frequency range [f_min, f_max], else just outside the edge where it leaves the axes (a reverse
    order, k < 0, to the left)."""
    for o in orders:
        ax.plot([0.0, o * top / 60.0], [0.0, top], ls="--", lw=0.7, color="#d1495b", zorder=1000)
        y_lab = peak + 0.5 * (top - peak)
        x_lab = o * y_lab / 60.0
        right = o > 0
        if o != 0 and 0.97 * f_min <= x_lab <= 0.97 * f_max:
            ax.annotate(f"{o:g}X", (x_lab, y_lab), fontsize=7, color="#d1495b", xytext=(3 if right else -3, 0),
                        textcoords="offset points", ha="left" if right else "right", va="center", zorder=1001)
        elif o != 0:  # leaves through the side edge: labelled just outside it
            edge = f_max if right else f_min
            if 60.0 * edge / o > ax.get_ylim()[0]:
                ax.annotate(f"{o:g}X", (edge, 60.0 * edge / o), fontsize=7, color="#d1495b",
                            xytext=(3 if right else -3, 0), textcoords="offset points",
                            ha="left" if right else "right", va="center", annotation_clip=False)


def plot_waterfall(result, *, plane: str = "left", axis: str = "x", max_lines: int = 60,
                   orders=(0.5, 1, 2, 3, 4, 5)):
    """Waterfall (cascade): amplitude spectra [µm] stacked by the speed of their segment, one probe;
    order lines k × speed dashed and labelled above the spectra (or beyond the right edge), never over a
    line."""
    wf = result.waterfall
    if wf is None:
        from amb_validate.errors import InputError

        raise InputError("this run-up result has no waterfall (waterfall_lines = 0)")
    spec = wf.sel(plane=plane, axis=axis)
    f = spec["frequency"].values
    speed = spec["speed_rpm"].values
    keep = np.unique(np.linspace(0, speed.size - 1, min(max_lines, speed.size)).round().astype(int))
    amp = spec.values[keep] * UM
    speed = speed[keep]
    fig, ax = new_figure(1, 1, figsize=(9.0, 7.0))
    fig.subplots_adjust(left=0.11, right=0.94, top=0.86)
    ax = ax[0, 0]
    ax.set_xlim(0.0, f[-1])
    scale, step, peak = stacked_spectra(ax, f, speed, amp)
    order_lines(ax, orders, 0.0, f[-1], peak, ax.get_ylim()[1])
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("speed [r/min]  (line height: amplitude)")
    ax.set_title(f"{plane} {axis}: Hann, {wf.attrs.get('nperseg')} samples per line; "
                 f"{4 * step / scale:.3g} µm = 4 line spacings", fontsize=9)
    _title(fig, result, "Waterfall")
    return fig


def plot_centreline(result, *, overlay=None, zoom: bool = True):
    """Shaft centreline: mean position per point [µm] against speed (colour), per plane, inside the
    clearance circles (air gap x0 and touchdown clearance, when known), with a zoomed row below."""
    from matplotlib import colormaps

    planes = [str(p) for p in result.track["plane"].values]
    rows = 2 if zoom else 1
    fig, ax = new_figure(rows, len(planes), figsize=(10.0, 9.0 if zoom else 5.0))
    cmap = colormaps["viridis"]
    clear = result.info.get("clearance_m")
    backup = result.info.get("backup_clearance_m")
    scatter = None
    for j, p in enumerate(planes):
        for r in range(rows):
            a = ax[r, j]
            for res, style in ((result, MAIN), (overlay, OVER)):
                if res is None:
                    continue
                pos = res.track["mean_position"].sel(plane=p) * UM
                x, y = pos.sel(axis="x").values, pos.sel(axis="y").values
                s = res.track["speed_rpm"].values
                xs, ys = _smooth(x), _smooth(y)  # the path through the per-revolution noise
                a.plot(xs, ys, color="0.3" if res is result else "#d1495b", zorder=3, **style)
                if res is result:
                    scatter = a.scatter(x, y, c=s, cmap=cmap, s=5, zorder=2, alpha=0.7, lw=0)
                    if r == rows - 1:  # start and end of the path, where it can be told apart (the zoom)
                        _mark_ends(a, xs, ys, s)
            if r == 0:
                t = np.linspace(0, 2 * np.pi, 361)
                for radius, name, ls in ((clear, "AMB air gap", "-"), (backup, "touchdown clearance", ":")):
                    if radius:
                        a.plot(radius * UM * np.cos(t), radius * UM * np.sin(t), color="k", ls=ls, lw=0.8,
                               label=f"{name}, radius {radius * UM:.0f} µm")
                if clear or backup:
                    a.legend(fontsize=7, loc="upper right")
                a.set_title(f"{p} plane (sensor), clearance view", fontsize=9)
            else:
                a.set_title(f"{p} plane, zoomed", fontsize=9)
            if r == 0:
                a.axhline(0, color="0.8", lw=0.5, zorder=0)
                a.axvline(0, color="0.8", lw=0.5, zorder=0)
            else:  # the zoom frames the measured path itself
                pos = result.track["mean_position"].sel(plane=p) * UM
                x, y = pos.sel(axis="x").values, pos.sel(axis="y").values
                half = 0.6 * max(np.ptp(x), np.ptp(y), 1e-3)
                a.set_xlim(0.5 * (x.min() + x.max()) - half, 0.5 * (x.min() + x.max()) + half)
                a.set_ylim(0.5 * (y.min() + y.max()) - half, 0.5 * (y.min() + y.max()) + half)
            a.set_aspect("equal", adjustable="box" if r else "datalim")
            a.set_xlabel("x [µm]")
            a.set_ylabel("y [µm]")
            a.grid(alpha=0.3)
    fig.subplots_adjust(right=0.86, top=0.88)
    if scatter is not None:
        cb = fig.colorbar(scatter, cax=fig.add_axes([0.89, 0.15, 0.02, 0.7]))
        cb.set_label("speed [r/min] (dots: each point; line: running mean)")
    _title(fig, result, "Shaft centreline (mean position; gravity pulls towards −x, −y)", overlay)
    return fig


def _mark_ends(a, x, y, speed):
    """Start (circle) and end (square) of a centreline path, labelled with their speeds on opposite
    sides of the path's middle, so that the two labels do not overlap where the path starts and ends
    close together."""
    cx, cy = 0.5 * (x.min() + x.max()), 0.5 * (y.min() + y.max())
    for k, marker, text in ((0, "o", f"start {speed[0]:.0f} r/min"), (-1, "s", f"end {speed[-1]:.0f} r/min")):
        a.plot(x[k], y[k], marker, ms=5, mfc="white", mec="k", zorder=5)
        side = -1.0 if (k == 0) else 1.0  # start to the upper left, end to the lower right of the middle
        dx, dy = (x[k] - cx), (y[k] - cy)
        if abs(dx) + abs(dy) > 0:  # away from the middle, when the end is not at the middle
            side = 1.0 if dx >= 0 else -1.0
        a.annotate(text, (x[k], y[k]), fontsize=7, zorder=6, ha="left" if side > 0 else "right",
                   xytext=(8 * side, 12 if k == 0 else -14), textcoords="offset points",
                   arrowprops={"arrowstyle": "-", "lw": 0.5, "color": "0.3"},
                   bbox={"boxstyle": "round,pad=0.2", "facecolor": "white", "edgecolor": "0.7", "alpha": 0.9})


def _smooth(v, parts: int = 40):
    """Running mean over about 1/``parts`` of the points (at least 1), same length."""
    k = max(1, v.size // parts)
    if k == 1:
        return v
    pad = np.pad(v, (k // 2, k - 1 - k // 2), mode="edge")
    return np.convolve(pad, np.ones(k) / k, mode="valid")


__all__ = ["plot_bode", "plot_polar", "plot_waterfall", "plot_centreline", "stacked_spectra", "order_lines"]
