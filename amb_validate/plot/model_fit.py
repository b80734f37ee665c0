"""The calibration's figure: the model before and after against the measurement, one row per recording
(a 1X recording: amplitude and phase lag against speed; a sensitivity: |S_ii| and its phase against
frequency)."""

from __future__ import annotations

import math

import numpy as np

from amb_validate.plot import new_figure

_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red")
_LABELS = ("left x", "left y", "right x", "right y")


def _lag_deg(z):
    """The phase lag −arg z in [0, 360) [deg], unwrapped along the curve (the package's convention)."""
    lag = np.unwrap(-np.angle(z))
    return np.degrees(lag - 2 * np.pi * np.floor(lag[0] / (2 * np.pi))) if lag.size else lag


def plot_calibration(cal, *, max_recordings: int = 4):
    """Figure: per recording (at most ``max_recordings``) amplitude (or |S|) and phase, measured (points),
    the model before (dashed) and after (solid) the calibration."""
    obs_list = cal.observations[:max_recordings]
    fig, axes = new_figure(len(obs_list), 2, figsize=(11.0, 3.4 * len(obs_list) + 0.6))
    fig.subplots_adjust(top=1 - 0.6 / (3.4 * len(obs_list) + 0.6), bottom=0.55 / (3.4 * len(obs_list) + 0.6), hspace=0.45)
    for row, (obs, before, after) in enumerate(zip(obs_list, cal.before, cal.after)):
        ax_a, ax_p = axes[row]
        sens = obs.kind == "sensitivity"
        x = obs.frequency if sens else obs.omega * 30 / math.pi
        order = np.argsort(x)
        scale = 1.0 if sens else 1e6
        single = obs.value.shape[0] == 1  # a steady recording: one point per channel, markers only
        styles = ((".", "--", "-") if not single else ("o", "x", "+"))
        for j in range(4):
            ok = obs.valid[order, j]
            if not ok.any():
                continue
            xs = x[order][ok]
            c = _COLOURS[j]
            for data, style, label, kw in ((obs.value, styles[0], "measured", {"ms": 2.5 if not single else 6, "alpha": 0.35 if not single else 0.8}),
                                           (before, styles[1], "before", {"lw": 1.0, "ms": 8}),
                                           (after, styles[2], "after", {"lw": 1.4, "ms": 10})):
                ax_a.plot(xs, scale * np.abs(data[order, j][ok]), style, color=c, label=f"{_LABELS[j]} {label}", **kw)
                ax_p.plot(xs, _lag_deg(data[order, j][ok]), style, color=c, **kw)
        name = obs.source.rsplit("/", 1)[-1]
        if sens:
            ax_a.set_xscale("log")
            ax_p.set_xscale("log")
            ax_a.set_ylabel("|S_ii| [-]")
            ax_p.set_ylabel("phase lag of S_ii [deg]")
            ax_p.set_xlabel("frequency [Hz]")
            ax_a.set_xlabel("frequency [Hz]")
            ax_a.set_title(f"{name}: sensitivity at the summing point", fontsize=10)
        else:
            ax_a.set_ylabel("1X amplitude, 0-pk [µm]")
            ax_p.set_ylabel("1X phase lag [deg]")
            ax_a.set_xlabel("shaft speed [r/min]")
            ax_p.set_xlabel("shaft speed [r/min]")
            ax_a.set_title(f"{name}: 1X {'Bode' if obs.kind == 'bode' else 'at one speed'}", fontsize=10)
        ax_p.set_title("measured (o), model before (x) and after (+)" if obs.value.shape[0] == 1 else
                       "points: measured, dashed: model before, solid: after", fontsize=9)
        for ax in (ax_a, ax_p):
            ax.grid(True, alpha=0.3)
        if row == 0:
            handles = [h for h in ax_a.get_lines() if h.get_label().endswith("after")]
            ax_a.legend(handles=handles, labels=[h.get_label().replace(" after", "") for h in handles],
                        fontsize=8, loc="best")
    fitted = ", ".join(f"{k} {('--' if e['value'] is None else format(e['value'], '.6g'))}"
                       for k, e in cal.estimates.items())
    fig.suptitle(f"Calibration: {fitted}", fontsize=11)
    return fig


__all__ = ["plot_calibration"]
