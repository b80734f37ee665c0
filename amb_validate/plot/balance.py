"""The balancing figure (:class:`amb_validate.balance.BalanceResult`): a polar plot per probe of the 1X vectors
of the reference run, of every trial run and of the predicted vibration after the correction, and a polar plot
of the correction masses with their 95 % intervals.

Conventions: a 1X vector is drawn at radius = amplitude [µm] and angle = its phase lag, growing clockwise
(against the rotation, as :func:`amb_validate.plot.runup.plot_polar`); a correction mass at radius = mass [g] and
angle = its position from the keyphasor mark *in the direction of rotation*, counter-clockwise.
"""

from __future__ import annotations

import math

import numpy as np

from amb_validate.plot import figure

UM = 1e6
COLOURS = {"reference": "#1b1b1b", "model": "#2a7f62", "influence": "#1f3b73"}
TRIAL_COLOURS = ("#d1495b", "#edae49", "#8e6c8a", "#00798c", "#6a994e")


def _lag(z):
    return np.mod(-np.angle(z), 2 * math.pi)


def _arrow(ax, z, colour, label=None, style="-", width=1.6):
    theta, r = float(_lag(z)), abs(z) * UM
    ax.annotate("", xy=(theta, r), xytext=(0.0, 0.0),
                arrowprops={"arrowstyle": "-|>", "color": colour, "lw": width, "linestyle": style,
                            "shrinkA": 0, "shrinkB": 0})
    ax.plot([theta], [r], "o", ms=3, color=colour, label=label)


def plot_balance(result, *, speed_index: int | None = None):
    """The figure (module docstring).  With several speeds every speed's vectors are drawn, its speed written at
    the tip (``speed_index`` draws one speed only)."""
    from matplotlib.ticker import MaxNLocator

    ref = result.reference
    n_ch = len(ref.channels)
    speeds = range(ref.phasors.shape[0]) if speed_index is None else [int(speed_index)]
    if n_ch > 2:  # 2 x 3: the probes left, the corrections top right
        nrows, ncols, slots, corr_slot = 2, 3, [1, 2, 4, 5][:n_ch], 3
    else:
        nrows, ncols, slots, corr_slot = 1, n_ch + 1, list(range(1, n_ch + 1)), n_ch + 1
    fig = figure(figsize=(12.0, 8.2 if nrows == 2 else 4.6))
    fig.subplots_adjust(left=0.04, right=0.97, bottom=0.12, top=0.86, wspace=0.45, hspace=0.5)
    routes = [(name, fit) for name, fit in (("influence", result.influence), ("model", result.model)) if fit is not None]
    for c, slot in enumerate(slots):
        ax = fig.add_subplot(nrows, ncols, slot, projection="polar")
        ax.set_theta_direction(-1)
        top = 0.0
        for s in speeds:
            i = s * n_ch + c
            tag = f"{ref.requested_rpm[s]:.0f}" if len(speeds) > 1 else None
            _arrow(ax, ref.flat[i], COLOURS["reference"], "reference" if s == speeds[0] else None)
            top = max(top, abs(ref.flat[i]) * UM)
            for k, (run, w) in enumerate(result.trials):
                colour = TRIAL_COLOURS[k % len(TRIAL_COLOURS)]
                _arrow(ax, run.flat[i], colour, f"trial {k + 1}: {w}" if s == speeds[0] else None, width=1.2)
                top = max(top, abs(run.flat[i]) * UM)
            for name, fit in routes:
                _arrow(ax, fit.residual[i], COLOURS[name], f"after correction ({name} route)" if s == speeds[0] else None,
                       style="--", width=1.2)
            if tag:
                ax.annotate(tag, (float(_lag(ref.flat[i])), abs(ref.flat[i]) * UM), fontsize=6, xytext=(3, 3),
                            textcoords="offset points")
        ax.set_ylim(0, 1.1 * top if top > 0 else 1.0)
        ax.yaxis.set_major_locator(MaxNLocator(4))
        ax.set_rlabel_position(292.5)
        ax.set_title(f"{ref.channels[c]}: 1X [µm]\nangle = phase lag (clockwise)", fontsize=9, pad=12)
        ax.tick_params(labelsize=7)
    # the corrections
    axc = fig.add_subplot(nrows, ncols, corr_slot, projection="polar")
    top = 0.0
    for name, fit in routes:
        rows = result.routes[name]
        for r in rows:
            theta, g = math.radians(r["angle_deg"]), 1e3 * r["mass_kg"]
            lo, hi = (1e3 * v for v in r["mass_interval_kg"])
            a_lo, a_hi = (math.radians(v) for v in r["angle_interval_deg"])
            axc.plot([theta, theta], [lo, hi], color=COLOURS[name], lw=3, alpha=0.35)
            arc = np.linspace(a_lo, a_hi, 30)
            axc.plot(arc, np.full_like(arc, g), color=COLOURS[name], lw=3, alpha=0.35)
            axc.plot([theta], [g], "D", ms=5, color=COLOURS[name],
                     label=f"{name}: {g:.4g} g at {r['angle_deg']:.1f}° ({r['plane_label']})")
            top = max(top, hi)
            for part in r.get("split", []):
                axc.plot([math.radians(part["angle_deg"])], [1e3 * part["mass_kg"]], "s", ms=4, mfc="none",
                         color=COLOURS[name])
    axc.set_ylim(0, 1.15 * top if top > 0 else 1.0)
    axc.yaxis.set_major_locator(MaxNLocator(4))
    axc.set_title(f"correction [g] at {1e3 * result.radius:g} mm\nangle: from the mark, with the rotation",
                  fontsize=9, pad=12)
    axc.tick_params(labelsize=7)
    axc.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), fontsize=7, frameon=False,
               title="95 % intervals shaded; split positions: squares", title_fontsize=7)
    handles, labels = fig.axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 4), fontsize=8, frameon=False)
    iso = result.iso21940
    speeds_text = ", ".join(f"{v:.0f}" for v in ref.requested_rpm)
    name = str(ref.source).replace("\\", "/").rsplit("/", 1)[-1]  # the file's name, not a (temporary) folder path
    fig.suptitle(f"Balancing {name}: {speeds_text} r/min; ISO 21940-11 as found e·ω = "
                 f"{iso['e_omega_mm_s']:.4g} mm/s ({iso['grade_met']})", fontsize=10)
    return fig


__all__ = ["plot_balance"]
