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
    fallback = bool(ident.info.get("fallback"))  # the least-squares answer: the filter diverged (no history)
    sl = slice(0 if fallback else max(int(skip), 0), None)
    who = "least squares (1X): the filter diverged" if fallback else "Kalman"

    ax = axes[0, 0]
    m, s = ident.parameter_history("unbalance_eccentricity")
    ls_e = ident.baseline.eccentricity * 1e6 if ident.baseline is not None else None
    _band(ax, t_ms[sl], m[sl] * 1e6, s[sl] * 1e6, f"{who} e_r")
    if ls_e is not None:
        ax.axhline(ls_e, color="C3", ls="--", lw=1, label="least squares (1X)")
    _converged_view(ax, t_ms[sl], m[sl] * 1e6, s[sl] * 1e6, ls_e)
    ax.set_ylabel("e_r [µm]")
    ax.set_title("unbalance eccentricity ± 95 %")
    ax.legend(loc="upper left", fontsize=8)

    ax = axes[0, 1]
    if ident.info.get("phase_known", True):
        from amb_validate.metrics.phase import near_branch

        m, s = ident.parameter_history("unbalance_phase")  # on the final estimate's branch, in [0°, 360°)
        _band(ax, t_ms[sl], np.degrees(m[sl]), np.degrees(s[sl]), f"{who} β")
        ls_b = None
        if ident.baseline is not None and math.isfinite(ident.baseline.phase):
            ls_b = math.degrees(float(near_branch(ident.baseline.phase, m[-1])))
            ax.axhline(ls_b, color="C3", ls="--", lw=1, label="least squares (1X)")
        _converged_view(ax, t_ms[sl], np.degrees(m[sl]), np.degrees(s[sl]), ls_b)
        ax.set_title("unbalance angle β ± 95 % (0–360°)")
        ax.legend(loc="upper left", fontsize=8)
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
    ts_ms = ident.sample_time * 1e3
    innov = ident.innovations[:, c] * 1e6
    sd = np.sqrt(np.maximum(ident.innovation_cov[:, c], 0.0)) * 1e6
    ax.plot(ts_ms, innov, lw=0.5, color="C0", label=f"innovation {ident.channels[c]}")
    ax.plot(ts_ms, 2 * sd, color="k", lw=0.8, ls="--", label="±2σ (filter)")
    ax.plot(ts_ms, -2 * sd, color="k", lw=0.8, ls="--")
    tail = sd[sd.size // 4:]
    if tail.size and np.isfinite(tail).all() and tail.max() > 0:  # the prior's first steps would flatten it
        lim = 5.0 * float(np.max(tail))
        ax.set_ylim(-lim, lim)
    ax.set_ylabel("[µm]")
    ax.set_xlabel("time [ms]")
    ax.set_title("innovations")
    ax.legend(loc="upper right", fontsize=8)

    ax = axes[row, 1]
    m_dim = len(ident.channels)
    win = min(50, max(1, ident.nis.size // 4))
    moving = np.convolve(ident.nis, np.ones(win) / win, mode="valid")
    ax.plot(ts_ms[win - 1:], moving, lw=0.8, color="C0", label=f"NIS, mean of {win} steps")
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


def _converged_view(ax, t, mean, std, line=None):
    """Scale the axis to the converged second half (its band and the least-squares line, with room), and
    show the whole history — the prior's transient — in an inset."""
    n = mean.size
    if n < 8:
        return
    half = slice(n // 2, None)
    lo = float(np.min(mean[half] - Z95 * std[half]))
    hi = float(np.max(mean[half] + Z95 * std[half]))
    if line is not None and math.isfinite(line):
        lo, hi = min(lo, line), max(hi, line)
    pad = 0.25 * max(hi - lo, 1e-12 * max(abs(hi), 1.0))
    whole_lo, whole_hi = float(np.nanmin(mean - Z95 * std)), float(np.nanmax(mean + Z95 * std))
    ax.set_ylim(lo - pad, hi + pad)
    if whole_lo < lo - pad or whole_hi > hi + pad:
        early = slice(0, max(n // 5, 4))  # the first fifth of the run: where the prior is forgotten
        m_early = mean[early]
        a, b = np.nanpercentile(m_early, [2, 98])
        a, b = min(a, lo), max(b, hi)
        inset = ax.inset_axes([0.58, 0.06, 0.4, 0.32])
        inset.plot(t[early], m_early, color="C0", lw=0.8)
        inset.axhspan(lo - pad, hi + pad, color="0.85", lw=0)
        inset.set_ylim(a - 0.1 * (b - a), b + 0.1 * (b - a))
        inset.set_title("first fifth of the run (grey: main view)", fontsize=7)
        inset.tick_params(labelsize=6)


def _band(ax, t, mean, std, label):
    ax.fill_between(t, mean - Z95 * std, mean + Z95 * std, alpha=0.3, color="C0", lw=0)
    ax.plot(t, mean, color="C0", lw=1, label=label)
