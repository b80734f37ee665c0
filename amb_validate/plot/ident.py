"""Figures of an identification: estimates ± 95 % interval over time, innovations and NIS.

Display units: µm for the eccentricity and the innovations, degrees for the phase, ms for time.
"""

from __future__ import annotations

import math

import numpy as np

from amb_validate.plot import new_figure

Z95 = 1.959963984540054


def plot_identification(ident, *, channel: int = 0, skip: int = 1, title: str | None = None):
    """Four panels: e_r ± 95 % over time (least-squares answer dashed), β ± 95 %, the innovations of one
    channel with their ±2σ band, and the NIS (moving mean over 50 steps) in its χ² band.  With the
    contact stiffness estimated, the β panel is joined by K_s (log scale) in a fifth row.

    Parameters
    ----------
    ident : :class:`amb_validate.ident.Identification`
    channel : index into ``ident.channels`` for the innovation panel
    skip : leave out the first ``skip`` samples (the prior) from the estimate panels

    Returns
    -------
    matplotlib.figure.Figure
    """
    from amb_validate.ident.consistency import nis_band

    has_k = "log_contact_stiffness" in ident.parameter_names
    fig, axes = new_figure(3 if has_k else 2, 2, figsize=(11.0, 8.5 if has_k else 6.5))
    t_ms = ident.time * 1e3
    sl = slice(max(int(skip), 0), None)

    ax = axes[0, 0]
    m, s = ident.parameter_history("unbalance_eccentricity")
    _band(ax, t_ms[sl], m[sl] * 1e6, s[sl] * 1e6, "Kalman e_r")
    if ident.baseline is not None:
        ax.axhline(ident.baseline.eccentricity * 1e6, color="C3", ls="--", lw=1, label="least squares (1X)")
    ax.set_ylabel("e_r [µm]")
    ax.set_title("unbalance eccentricity ± 95 %")
    ax.legend(loc="best", fontsize=8)

    ax = axes[0, 1]
    if ident.info.get("phase_known", True):
        m, s = ident.parameter_history("unbalance_phase")
        _band(ax, t_ms[sl], np.degrees(m[sl]), np.degrees(s[sl]), "Kalman β")
        if ident.baseline is not None:
            ax.axhline(math.degrees(ident.baseline.phase), color="C3", ls="--", lw=1, label="least squares (1X)")
        ax.set_title("unbalance phase β ± 95 %")
        ax.legend(loc="best", fontsize=8)
    else:
        ax.text(0.5, 0.5, "phase undefined:\nno keyphasor", ha="center", va="center", transform=ax.transAxes)
        ax.set_title("unbalance phase")
    ax.set_ylabel("β [deg]")

    row = 1
    if has_k:
        ax = axes[1, 0]
        m, s = ident.parameter_history("log_contact_stiffness")
        ax.fill_between(t_ms[sl], np.exp(m[sl] - Z95 * s[sl]), np.exp(m[sl] + Z95 * s[sl]), alpha=0.3, color="C0")
        ax.plot(t_ms[sl], np.exp(m[sl]), color="C0", lw=1)
        ax.set_yscale("log")
        ax.set_ylabel("K_s [N/m^(10/9)]")
        k = ident.estimates.get("contact_stiffness")
        verdict = "identified" if (k is not None and k.identifiable) else "NOT identifiable"
        ax.set_title(f"contact stiffness ± 95 % ({verdict})")
        ax = axes[1, 1]
        ax.plot(t_ms[sl], s[sl], color="C0", lw=1, label="posterior")
        prior = ident.estimates["contact_stiffness"].prior_std
        if np.isfinite(prior):
            ax.axhline(prior, color="k", ls=":", lw=1, label="prior")
            ax.axhline(0.5 * prior, color="C3", ls="--", lw=1, label="identifiable below")
        ax.set_ylabel("std of ln K_s")
        ax.set_title("ln K_s: posterior vs prior std")
        ax.legend(loc="best", fontsize=8)
        row = 2

    ax = axes[row, 0]
    c = int(channel)
    innov = ident.innovations[:, c] * 1e6
    sd = np.sqrt(np.maximum(ident.innovation_cov[:, c, c], 0.0)) * 1e6
    ax.plot(t_ms, innov, lw=0.5, color="C0", label=f"innovation {ident.channels[c]}")
    ax.plot(t_ms, 2 * sd, color="k", lw=0.8, ls="--", label="±2σ (filter)")
    ax.plot(t_ms, -2 * sd, color="k", lw=0.8, ls="--")
    ax.set_ylabel("[µm]")
    ax.set_xlabel("time [ms]")
    ax.set_title("innovations")
    ax.legend(loc="upper right", fontsize=8)

    ax = axes[row, 1]
    m_dim = len(ident.channels)
    win = min(50, max(1, ident.nis.size // 4))
    moving = np.convolve(ident.nis, np.ones(win) / win, mode="valid")
    ax.plot(t_ms[win - 1:], moving, lw=0.8, color="C0", label=f"NIS, mean of {win} steps")
    lo, hi = nis_band(m_dim, win)
    ax.axhspan(lo, hi, color="C2", alpha=0.2, label="95 % χ² band")
    ax.axhline(m_dim, color="C2", lw=0.8)
    ax.set_xlabel("time [ms]")
    ax.set_title(f"NIS (second-half mean {ident.consistency['mean']:.3g}, expected {m_dim})")
    ax.legend(loc="upper right", fontsize=8)

    for a in axes.ravel():
        a.grid(True, alpha=0.3)
    for a in axes[:-1].ravel():
        a.set_xlabel("time [ms]")
    fig.suptitle(title or f"identification: {ident.info.get('source')} ({ident.info.get('method')})", fontsize=10)
    return fig


def _band(ax, t, mean, std, label):
    ax.fill_between(t, mean - Z95 * std, mean + Z95 * std, alpha=0.3, color="C0", lw=0)
    ax.plot(t, mean, color="C0", lw=1, label=label)
