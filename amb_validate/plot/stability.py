"""Figures of the stability analysis (:class:`amb_validate.stability.StabilityResult`) and of a measured
sensitivity (:class:`amb_validate.stability.measured.SensitivityEstimate`): sensitivity with the ISO 14839-3
zones, Bode of the open and closed loops, Nyquist, Campbell diagram, damping / log-dec, mode shapes.

Phase convention (``phase_convention``): ``"math"`` — the phase of the transfer function in (−180°, 180°]
(lead positive); ``"bently"`` — the Bently-Nevada convention, phase *lag* in [0°, 360°).  Every figure
with a phase states which.  :func:`phase_deg` is the one conversion (to be pointed at
``amb_validate.metrics.phase`` when that module lands).
"""

from __future__ import annotations

import math

import numpy as np

from amb_validate.plot import new_figure

LOOP_LABELS = {"left_x": "left x", "left_y": "left y", "right_x": "right x", "right_y": "right y"}
LOOP_COLOURS = {"left_x": "#1f3b73", "left_y": "#d1495b", "right_x": "#2a9d8f", "right_y": "#e9c46a"}
ZONE_COLOURS = {"A": "#d8f3dc", "B": "#fff3b0", "C": "#ffd6a5", "D": "#ffadad"}
WHIRL_STYLE = {"forward": ("^", "#1f3b73"), "backward": ("v", "#d1495b"), "both": ("o", "#555555")}
PHASE_CONVENTIONS = ("math", "bently")
STABILITY_FIGURES = ("sensitivity", "bode", "nyquist", "campbell", "damping", "modes")


def phase_deg(z, convention: str = "math") -> np.ndarray:
    """Phase of complex ``z`` [deg]: "math" ∠z in (−180, 180]; "bently" the lag −∠z in [0, 360)."""
    if convention not in PHASE_CONVENTIONS:
        from amb_validate.errors import InputError

        raise InputError(f"phase convention must be one of {', '.join(PHASE_CONVENTIONS)}, got {convention!r}")
    ang = np.degrees(np.angle(z))
    return np.mod(-ang, 360.0) if convention == "bently" else ang


def phase_curve_deg(z, convention: str = "math") -> np.ndarray:
    """The phase of a response along its frequency (or speed) axis [deg], as a continuous curve: unwrapped
    point to point (a jump of more than 180° is a turn, not a change), on the branch whose median lies in
    (−180°, 180°] ("math", lead positive) or [0°, 360°) ("bently", the lag) — so a loop gain passing −180°
    is drawn through it instead of jumping to +180° (issue 26: bode.png wrapped at 13 Hz)."""
    if convention not in PHASE_CONVENTIONS:
        phase_deg(z, convention)  # the one error message
    lead = np.degrees(np.unwrap(np.angle(np.asarray(z, dtype=complex))))
    deg = -lead if convention == "bently" else lead
    finite = deg[np.isfinite(deg)]
    if finite.size:
        median = float(np.median(finite))
        turns = math.ceil((median - 180.0) / 360.0) if convention == "math" else math.floor(median / 360.0)
        deg = deg - 360.0 * turns
    return deg


def phase_label(convention: str, unwrapped: bool = False) -> str:
    """The axis label of a phase in ``convention``; ``unwrapped``: drawn as :func:`phase_curve_deg` does."""
    if convention == "bently":
        return "phase lag [deg], Bently" if unwrapped else "phase lag [deg], Bently 0–360"
    return "phase [deg], lead positive" if unwrapped else "phase [deg], lead +, (−180, 180]"


#: font size of the zone labels beside a sensitivity axis [pt]; they are kept this far apart (×1.25)
ZONE_LABEL_SIZE = 8.0


def spread(centres, gap: float, low: float, high: float) -> np.ndarray:
    """Positions as near as possible to ``centres`` (ascending) with at least ``gap`` between neighbours,
    inside [low, high] when they fit: pushed up from the lowest, then back down from ``high``."""
    pos = np.asarray(centres, dtype=float).copy()
    for i in range(1, pos.size):
        pos[i] = max(pos[i], pos[i - 1] + gap)
    if pos.size and pos[-1] > high:
        pos[-1] = high
        for i in range(pos.size - 2, -1, -1):
            pos[i] = min(pos[i], pos[i + 1] - gap)
    return np.maximum(pos, low) if pos.size and pos[0] < low and pos[-1] - pos[0] <= high - low else pos


def _zone_bands(ax, limits, top_db: float):
    """Shade the ISO 14839-3 zones on a dB axis and label them beside it, each at its band's visible
    middle, moved apart where narrow bands would stack the labels on each other (a thin leader line to
    the band then)."""
    edges = [-1e3] + [20 * math.log10(b) for b in limits.boundaries] + [max(top_db, 20 * math.log10(limits.boundaries[-1]) + 3)]
    y0, y1 = ax.get_ylim()
    centres = []
    for zone, lo, hi in zip("ABCD", edges[:-1], edges[1:]):
        ax.axhspan(lo, hi, color=ZONE_COLOURS[zone], alpha=0.6, lw=0, zorder=0)
        centres.append((max(lo, y0) + min(hi, y1)) / 2)
    # the labels' minimum spacing in data units: the font's height on this axes
    height_px = ax.get_window_extent().height or 1.0
    gap = 1.25 * ZONE_LABEL_SIZE / 72.0 * ax.figure.dpi * (y1 - y0) / height_px
    placed = spread(centres, gap, y0 + 0.5 * gap, y1 - 0.5 * gap)
    for zone, centre, y in zip("ABCD", centres, placed):
        moved = abs(y - centre) > 0.05 * gap
        ax.annotate(f"zone {zone}", (1.0, centre), xycoords=ax.get_yaxis_transform(), xytext=(1.035 if moved else 1.005, y),
                    textcoords=ax.get_yaxis_transform(), fontsize=ZONE_LABEL_SIZE, va="center", annotation_clip=False,
                    arrowprops={"arrowstyle": "-", "lw": 0.5, "color": "0.4", "shrinkA": 0, "shrinkB": 0} if moved else None)
    ax.text(0.01, 0.98, f"{limits.name} zones (|S| {', '.join(f'{b:g}' for b in limits.boundaries)}): {limits.status}",
            transform=ax.transAxes, fontsize=7, va="top")


def _legend_below(fig, axes_list, *, bottom: float) -> None:
    """One legend of the entries of ``axes_list`` below the axes (never over the data), the figure's
    bottom margin raised by its rows."""
    entries = {}
    for a in axes_list:
        for h, lab in zip(*a.get_legend_handles_labels()):
            entries.setdefault(lab, h)
    if not entries:
        return
    ncol = 2 if len(entries) > 2 else len(entries)
    rows = -(-len(entries) // ncol)
    fig.legend(list(entries.values()), list(entries), loc="lower center", ncol=ncol, fontsize=7.5, frameon=False)
    fig.subplots_adjust(bottom=bottom + rows * 0.16 / fig.get_figheight())


def _sensitivity_axes(ax, freq, curves, limits, title, *, own_figure: bool):
    top = 0.0
    for key, mag, kw in curves:
        db = 20 * np.log10(mag)
        top = max(top, float(np.nanmax(db)))
        ax.semilogx(freq, db, **kw)
    if own_figure:  # first: it moves the axes, and the zone labels are spaced in the axes' final pixels
        _legend_below(ax.figure, [ax], bottom=0.1)
    else:  # drawn into the caller's axes: its own legend
        ax.legend(fontsize=8, loc="lower right")
    if limits is None:  # a law without a controller: no ISO 14839-3 zones to shade
        ax.set_ylim(min(-20.0, ax.get_ylim()[0]), top + 3.0)
    else:
        ax.set_ylim(min(-20.0, ax.get_ylim()[0]), max(top + 3.0, 20 * math.log10(limits.boundaries[-1]) + 3.0))
        _zone_bands(ax, limits, ax.get_ylim()[1])
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("|S| [dB]")
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)


def plot_sensitivity(result, *, ax=None):
    """|S_ii| of the four loops and σ_max(S) [dB] against frequency, peaks marked, ISO 14839-3 zones
    (labelled beside the axes, apart); the legend below the axes."""
    from amb_validate.stability.zones import sensitivity_limits

    fig, axes = (None, None) if ax is not None else new_figure(figsize=(9, 6.2))
    if fig is not None:
        fig.subplots_adjust(right=0.88)
    ax = ax if ax is not None else axes[0, 0]
    resp = result.responses
    freq = resp["frequency"].values
    applies, why = result.iso14839_3

    def zone(k):
        return f"zone {result.peaks[k]['zone']}" if applies else "no ISO zone"
    curves = [(k, np.abs(resp["sensitivity"].sel(loop=k).values),
               {"color": LOOP_COLOURS[k], "lw": 1.4, "label": f"{LOOP_LABELS[k]}: peak {result.peaks[k]['peak']:.3g} "
                                                               f"({result.peaks[k]['peak_db']:.3g} dB, {zone(k)})"})
              for k in LOOP_COLOURS]
    curves.append(("mimo", resp["sigma_max"].values, {"color": "k", "ls": "--", "lw": 1.1,
                                                      "label": f"largest singular value: {result.peaks['mimo']['peak']:.3g}"}))
    _sensitivity_axes(ax, freq, curves, sensitivity_limits() if applies else None,
                      f"Model sensitivity S = 1/(1+L), {result.loop.law}, {result.running_rpm:.6g} r/min"
                      + ("" if applies else f": {why}"), own_figure=fig is not None)
    for k in LOOP_COLOURS:
        pk = result.peaks[k]
        ax.plot([pk["frequency_hz"]], [pk["peak_db"]], "o", color=LOOP_COLOURS[k], ms=4)
    return fig if fig is not None else ax.figure


def _gain_margin_label(result, mg) -> str:
    """The gain margins as named in the table: a gain-reduction margin for an open-loop-unstable plant."""
    red, inc = mg.get("gain_reduction_margin_db", math.nan), mg.get("gain_increase_margin_db", math.nan)
    return (f"{'GRM' if result.open_loop_unstable else 'GM-'} {red:.3g} dB, GIM {inc:.3g} dB")


def plot_bode(result, *, phase_convention: str = "math"):
    """Open loop L_i and closed loop T_i of each loop: magnitude [dB] and phase, margins noted."""
    fig, axes = new_figure(2, 1, figsize=(9, 7))
    resp = result.responses
    freq = resp["frequency"].values
    for k in LOOP_COLOURS:
        lg = resp["loop_gain"].sel(loop=k).values
        tc = resp["closed_loop"].sel(loop=k).values
        mg = result.margins[k]
        axes[0, 0].semilogx(freq, 20 * np.log10(np.abs(lg)), color=LOOP_COLOURS[k], lw=1.3,
                            label=f"L {LOOP_LABELS[k]}: {_gain_margin_label(result, mg)}, PM {mg['phase_margin_deg']:.3g} deg")
        axes[0, 0].semilogx(freq, 20 * np.log10(np.abs(tc)), color=LOOP_COLOURS[k], lw=1.0, ls=":")
        axes[1, 0].semilogx(freq, phase_curve_deg(lg, phase_convention), color=LOOP_COLOURS[k], lw=1.3)
        axes[1, 0].semilogx(freq, phase_curve_deg(tc, phase_convention), color=LOOP_COLOURS[k], lw=1.0, ls=":")
    axes[0, 0].axhline(0, color="k", lw=0.8)
    axes[0, 0].set_ylabel("magnitude [dB]")
    axes[0, 0].set_title(r"Open loop $L_i = 1/S_{ii} - 1$ (solid) and closed loop $T_i = 1 - S_{ii}$ (dotted), "
                         "other loops closed", fontsize=10)
    axes[0, 0].legend(fontsize=7)
    if phase_convention == "math":
        axes[1, 0].axhline(-180.0, color="k", lw=0.6, ls="--")  # the phase margin is read against it
    axes[1, 0].set_ylabel(phase_label(phase_convention, unwrapped=True))
    axes[1, 0].set_xlabel("frequency [Hz]")
    for a in axes[:, 0]:
        a.grid(True, which="both", alpha=0.3)
    return fig


def plot_nyquist(result):
    """Nyquist plot of each loop's L_i with the critical point −1 and the circle |1 + L| = 1/|S|max."""
    fig, axes = new_figure(figsize=(6.5, 6.5))
    ax = axes[0, 0]
    resp = result.responses
    worst = max(result.peaks[k]["peak"] for k in LOOP_COLOURS)
    for k in LOOP_COLOURS:
        lg = resp["loop_gain"].sel(loop=k).values
        ax.plot(lg.real, lg.imag, color=LOOP_COLOURS[k], lw=1.2, label=LOOP_LABELS[k])
        ax.plot(lg.real, -lg.imag, color=LOOP_COLOURS[k], lw=0.6, ls=":")
    ax.plot([-1], [0], "k+", ms=12, mew=2)
    th = np.linspace(0, 2 * np.pi, 200)
    if np.isfinite(worst):
        r = 1.0 / worst
        ax.plot(-1 + r * np.cos(th), r * np.sin(th), "k--", lw=0.8, label=f"|1+L| = 1/|S|max = {r:.3g}")
    ax.set_xlim(-4, 2)
    ax.set_ylim(-3, 3)
    ax.set_aspect("equal")
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.set_title("Nyquist: loop gains (others closed), critical point -1", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def plot_campbell(result, *, orders=(1, 2)):
    """Damped natural frequencies against speed, forward/backward whirl marked, nX lines and crossings."""
    fig, axes = new_figure(figsize=(9, 6))
    ax = axes[0, 0]
    tab = result.campbell
    rpm = tab["rpm"]
    f = tab["damped_hz"]
    for whirl, (marker, colour) in WHIRL_STYLE.items():
        sel = tab["whirl"] == whirl
        if np.any(sel):
            ii, kk = np.nonzero(sel)
            ax.scatter(rpm[ii], f[ii, kk], marker=marker, s=9, color=colour, label=f"{whirl} whirl", zorder=2)
    top = float(np.nanmax(f)) * 1.15 if np.isfinite(np.nanmax(f)) else 1.0
    for n in orders:
        ax.plot(rpm, n * rpm / 60.0, "k-" if n == 1 else "k--", lw=1.0, label=f"{n}X")
    lines = []
    for i, c in enumerate(result.crossings):
        ax.plot([c["rpm"]], [c["frequency_hz"]], "s", mfc="none", mec="k", ms=7)
        ax.annotate(str(i + 1), (c["rpm"], c["frequency_hz"]), fontsize=7, xytext=(5, -10), textcoords="offset points")
        lines.append(f"{i + 1}: {c['order']}X at {c['rpm']:.0f} r/min, {c['frequency_hz']:.4g} Hz, {c['whirl']} "
                     f"{c['kind']}, ζ {c['damping_ratio']:.2f}")
    if lines:
        ax.text(0.99, 0.03, "\n".join(lines), transform=ax.transAxes, fontsize=7, ha="right", va="bottom",
                family="monospace", bbox={"facecolor": "white", "alpha": 0.85, "lw": 0.5})
    ax.axvline(result.running_rpm, color="#2a9d8f", lw=1.2, label=f"running speed {result.running_rpm:.6g} r/min")
    ax.set_ylim(0, top)
    ax.set_xlim(rpm[0], rpm[-1])
    ax.set_xlabel("shaft speed [r/min]")
    ax.set_ylabel("damped natural frequency Im(λ)/2π [Hz]")
    ax.set_title(f"Campbell diagram, {result.loop.law}, blocks {result.loop.blocks} (rigid rotor, linearised bearings)",
                 fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", ncol=2)
    return fig


def plot_damping(result):
    """Damping ratio and logarithmic decrement of each mode against speed (whirl marked)."""
    fig, axes = new_figure(2, 1, figsize=(9, 7))
    tab = result.campbell
    rpm = tab["rpm"]
    for name, ax, label in (("damping_ratio", axes[0, 0], "damping ratio ζ [-]"),
                            ("log_decrement", axes[1, 0], "logarithmic decrement δ = 2πζ/√(1 − ζ²) [-]")):
        val = tab[name]
        for whirl, (marker, colour) in WHIRL_STYLE.items():
            ii, kk = np.nonzero(tab["whirl"] == whirl)
            if ii.size:
                ax.scatter(rpm[ii], val[ii, kk], marker=marker, s=9, color=colour, label=f"{whirl} whirl")
        ax.axhline(0, color="k", lw=0.8)
        ax.axvline(result.running_rpm, color="#2a9d8f", lw=1.0)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    finite = tab["log_decrement"][np.isfinite(tab["log_decrement"])]
    if finite.size:
        axes[1, 0].set_ylim(min(-0.5, finite.min() * 1.1), min(finite.max() * 1.1, 30))
    axes[0, 0].legend(fontsize=8)
    axes[0, 0].set_title("Damping of the closed-loop modes against speed (unstable below 0)", fontsize=10)
    axes[1, 0].set_xlabel("shaft speed [r/min]")
    return fig


def plot_modes(result):
    """Rigid-body mode shapes at the running speed: whirl radius along the shaft, bearing and sensor planes."""
    shapes = result.shapes
    n = max(1, len(shapes))
    fig, axes = new_figure(1, n, figsize=(2.6 * n + 1, 4))
    for i, m in enumerate(shapes):
        ax = axes[0, i]
        z = m["z"] * 1e3
        ax.plot(z, m["amplitude"], color="#1f3b73", lw=1.6)
        ax.plot(z, -m["amplitude"], color="#1f3b73", lw=0.8, ls=":")
        for name, zz, style in (("bearing", m["planes"]["bearing"], "k-"), ("sensor", m["planes"]["sensor"], "r--")):
            for sgn in (-1, 1):
                ax.axvline(sgn * zz * 1e3, color=style[0], ls=style[1:], lw=0.8)
        ax.set_title(f"{m['frequency_hz']:.4g} Hz, {m['whirl']}\n{m['kind']}, ζ {m['damping_ratio']:.2f}", fontsize=8)
        ax.set_xlabel("z [mm]")
        ax.set_ylim(-1.15, 1.15)
        ax.grid(True, alpha=0.3)
    axes[0, 0].set_ylabel("whirl radius (normalised)")
    fig.suptitle(f"Mode shapes at {result.running_rpm:.6g} r/min: bearing planes solid, sensor planes dashed", fontsize=10)
    fig.subplots_adjust(top=0.78, bottom=0.14, wspace=0.35)
    return fig


def plot_stability(result, kind: str = "sensitivity", **kwargs):
    """One of :data:`STABILITY_FIGURES`."""
    funcs = {"sensitivity": plot_sensitivity, "bode": plot_bode, "nyquist": plot_nyquist, "campbell": plot_campbell,
             "damping": plot_damping, "modes": plot_modes}
    if kind not in funcs:
        from amb_validate.errors import InputError

        raise InputError(f"unknown stability figure {kind!r}; choose from {', '.join(funcs)}")
    return funcs[kind](result, **kwargs)


def plot_measured_sensitivity(estimate, *, model=None, phase_convention: str = "math"):
    """Measured |S| per loop (H1, 95 % bounds shaded, invalid points hollow), coherence below, model dashed."""
    from amb_validate.stability.zones import sensitivity_limits

    fig, axes = new_figure(3, 1, figsize=(9, 9.6))
    fig.subplots_adjust(hspace=0.35, right=0.88)
    data = estimate.data
    freq = data["frequency"].values
    ax, axp, axc = axes[0, 0], axes[1, 0], axes[2, 0]
    curves = []
    for key in estimate.peaks:
        h1 = data["h1"].sel(loop=key).values
        ok = data["valid"].sel(loop=key).values
        pk = estimate.peaks[key]
        curves.append((key, np.where(ok, np.abs(h1), np.nan),
                       {"color": LOOP_COLOURS[key], "marker": ".", "ms": 3, "lw": 1.0,
                        "label": f"{LOOP_LABELS[key]} H1: peak {pk['peak']:.3g} ({pk['peak_db']:.3g} dB) zone {pk['zone']}"}))
        lo, hi = data["magnitude_lower"].sel(loop=key).values, data["magnitude_upper"].sel(loop=key).values
        with np.errstate(divide="ignore", invalid="ignore"):
            ax.fill_between(freq, 20 * np.log10(np.where(ok, np.maximum(lo, 1e-6), np.nan)),
                            20 * np.log10(np.where(ok, hi, np.nan)), color=LOOP_COLOURS[key], alpha=0.25, lw=0)
        axp.semilogx(freq[ok], phase_curve_deg(h1[ok], phase_convention), ".", color=LOOP_COLOURS[key], ms=3)
        axc.semilogx(freq, data["coherence"].sel(loop=key).values, ".", color=LOOP_COLOURS[key], ms=3,
                     label=LOOP_LABELS[key])
    if model is not None:
        mf = model.responses["frequency"].values
        for key in estimate.peaks:
            s = model.responses["sensitivity"].sel(loop=key).values
            curves.append((key, np.abs(s), {"color": LOOP_COLOURS[key], "ls": "--", "lw": 0.9}))
            axp.semilogx(mf, phase_curve_deg(s, phase_convention), "--", color=LOOP_COLOURS[key], lw=0.9)
        curves[-1][2]["label"] = f"model ({model.loop.law}, blocks {model.loop.blocks}), dashed"
    # model curves live on another grid: draw them separately
    ax.set_xscale("log")
    for key, mag, kw in curves:
        x = freq if mag.shape == freq.shape else model.responses["frequency"].values
        ax.semilogx(x, 20 * np.log10(mag), **kw)
    ax.set_xlim(freq[freq > 0].min() if np.any(freq > 0) else 1, freq.max())
    _legend_below(fig, [ax], bottom=0.06)  # first: it moves the axes the zone labels are spaced in
    with np.errstate(divide="ignore"):
        db_all = np.concatenate([20 * np.log10(np.asarray(c[1], dtype=float)).ravel() for c in curves])
    db_all = db_all[np.isfinite(db_all)]
    # every point in view: down to 3 dB below the lowest (a loop at −40 dB was drawn off the axes), at least
    # −20 to +16 dB (the ISO zones)
    ax.set_ylim(min(-20.0, float(db_all.min()) - 3.0) if db_all.size else -20.0,
                max(16.0, float(db_all.max()) + 3.0) if db_all.size else 16.0)
    _zone_bands(ax, sensitivity_limits(), ax.get_ylim()[1])
    ax.set_ylabel("|S| [dB]")
    ax.set_title(f"Measured sensitivity ({estimate.settings['estimator']}, {estimate.settings['n_avg']} averages, "
                 f"95% bounds from the coherence): {estimate.source.split('/')[-1]}"
                 + ("\nSYNTHETIC: the recording was made by the rig emulator, not measured"
                    if getattr(estimate, "synthetic", "") else ""), fontsize=9)
    axp.set_ylabel(phase_label(phase_convention, unwrapped=True))
    axc.set_ylabel("coherence [-]")
    axc.axhline(estimate.settings["min_coherence"], color="k", ls=":", lw=0.8)
    axc.set_ylim(0, 1.05)
    axc.set_xlabel("frequency [Hz]")
    for a in (ax, axp, axc):
        a.set_xlim(ax.get_xlim())
        a.grid(True, which="both", alpha=0.3)
    return fig


# the report folders (the files, report.html) are written by amb_validate.report.pages (save_stability,
# save_sensitivity): a figure module does not write folders
__all__ = ["phase_deg", "phase_curve_deg", "phase_label", "spread", "plot_sensitivity", "plot_bode", "plot_nyquist", "plot_campbell",
           "plot_damping", "plot_modes", "plot_stability", "plot_measured_sensitivity", "STABILITY_FIGURES",
           "PHASE_CONVENTIONS"]
