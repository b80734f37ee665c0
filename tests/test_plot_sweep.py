"""plot.sweep: the figure of a speed sweep (critical-speed marks, paper markers, bands) and of draws."""

from __future__ import annotations

import numpy as np
import pytest

from amb_validate.plot import figure_png
from amb_validate.plot.sweep import plot_sweep
from amb_validate.sweep import SweepSpec, run_sweep

SHORT = dict(t_end=0.03, paper_window=(0.0, 0.03), steady_window=(0.01, 0.03))


@pytest.fixture(scope="module")
def speed_draws():
    spec = SweepSpec(grid={"rpm": [9000.0, 15000.0]}, random={"rotor__block_half_span": "uniform:0.06:0.15"},
                     n_draws=2, seed=1, **SHORT)
    return run_sweep(spec, engine="serial", progress=False).to_dataset()


def test_speed_sweep_figure(speed_draws):
    fig = plot_sweep(speed_draws)
    ax_v, ax_r = fig.axes
    labels = [t.get_text() for t in ax_v.get_legend().get_texts()]
    assert {"with blocks (median)", "without blocks (median)"} <= set(labels)
    assert "critical-speed region (linear model, no blocks)" in labels
    assert any("paper, simulated" in t.get_text() for t in ax_r.get_legend().get_texts())
    assert len(ax_r.collections) >= 1 and len(ax_r.patches) >= 1  # the 5-95 % band, the critical-speed span
    med = np.median(speed_draws["reduction_ptp_paper"].sel(plane="left", axis="x").values, axis=1) * 100
    assert np.allclose(ax_r.lines[0].get_ydata(), med)  # the plotted line is the median over the draws
    assert len(figure_png(fig)) > 10_000


def test_failed_points_are_left_out_quietly(speed_draws, recwarn):
    ds = speed_draws.copy(deep=True)
    ds["ptp_paper"][0] = np.nan
    ds["reduction_ptp_paper"][0] = np.nan
    ds["status"][0] = "solver_error"
    fig = plot_sweep(ds)
    assert "2 failed (left out)" in fig.get_suptitle()  # both draws at the first speed
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
    assert np.isnan(fig.axes[1].lines[0].get_ydata()[0])


def test_draws_only_figure_is_the_empirical_distribution():
    spec = SweepSpec(fixed={"rpm": 12000.0}, random={"blocks__contact_damping": "lognormal:0.12:0.5"},
                     n_draws=3, seed=2, **SHORT)
    ds = run_sweep(spec, engine="serial", progress=False).to_dataset()
    fig = plot_sweep(ds, metric="ptp_steady")
    ax_v, ax_r = fig.axes
    y = ax_r.lines[0].get_ydata()
    assert y[-1] == 1.0 and len(ax_v.lines) >= 2
    with pytest.raises(ValueError, match="metric"):
        plot_sweep(ds, metric="rms")
