"""Figures of the reproduction check; matplotlib is imported inside (through ``new_figure``)."""

from __future__ import annotations

import numpy as np

from amb_validate.plot import new_figure


def plot_reproduction(reproduction):
    """Reduction of every member (dots) and the median (bar) per scenario [%], with the paper's 30–35 %
    (shaded) and each scenario's regression band (bracket).

    Returns
    -------
    matplotlib.figure.Figure
    """
    results = reproduction.results
    fig, axes = new_figure(1, 1, figsize=(max(6.0, 2.2 * len(results) + 2.0), 4.5))
    ax = axes[0, 0]
    ax.axhspan(30.0, 35.0, color="tab:green", alpha=0.2, label="paper: 30 % measured – 35 % simulated")
    ax.axhline(0.0, color="k", lw=0.6)
    rng = np.random.default_rng(0)  # jitter of the dots only
    for i, r in enumerate(results):
        red = 100.0 * r.reductions
        ax.scatter(i + rng.uniform(-0.15, 0.15, red.size), red, s=12, color="tab:blue", alpha=0.7,
                   label="members" if i == 0 else None)
        ax.plot([i - 0.3, i + 0.3], [100.0 * r.median_reduction] * 2, color="tab:red", lw=2.5,
                label="median" if i == 0 else None)
        lo, hi = (100.0 * b for b in r.scenario.band)
        ax.plot([i + 0.35, i + 0.4, i + 0.4, i + 0.35], [lo, lo, hi, hi], color="k", lw=1.0,
                label="regression band" if i == 0 else None)
    ax.set_xticks(range(len(results)))
    ax.set_xticklabels([f"{r.scenario.name}\n{r.scenario.reading}\n{r.scenario.start}" for r in results], fontsize=8)
    ax.set_xlim(-0.6, len(results) - 0.4)
    ax.set_ylabel("p-p reduction of left x, 1 − with/without [%]")
    ax.set_title("Reproduction check: the model's reduction against the paper's 30–35 %")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.subplots_adjust(bottom=0.2)
    return fig
