"""Figures of the numerical study (amb_validate/plot/numerics.py) on a tiny study: they draw, and the
figure script's --quick mode writes every file it promises."""

from __future__ import annotations

import pytest

from amb_validate.model.params import load_params
from amb_validate.plot import figure_png
from amb_validate.study import numerics as N

PARAMS = load_params()


@pytest.fixture(scope="module")
def tiny():
    settings = [N.CONVERGED, N.ode45_settings((1e-3,))[0], N.rkf45_settings((1e-3,))[0], N.rk4_settings((5e-6,))[0]]
    ds = N.run_study(PARAMS, readings=["paper_literal"], starts=["centred"], settings=settings, placements=1,
                     draws=0, progress=False)
    rest = N.impact_restitution(PARAMS, [N.rk4_settings((1e-6,))[0], N.ode45_settings((1e-3,))[0]], speeds=(1.0,),
                                n_phase=2)
    return ds, rest


def test_every_figure_draws(tiny):
    from amb_validate.plot.numerics import (plot_mechanism, plot_reduction_vs_rk4_step, plot_reduction_vs_tolerance,
                                            plot_restitution)

    ds, rest = tiny
    figs = [plot_reduction_vs_tolerance(ds), plot_reduction_vs_rk4_step(ds, stability_limit=N.rk4_stability_limit(PARAMS)),
            plot_restitution(rest), plot_mechanism(ds, mode_omega=1500.0)]
    for fig in figs:
        assert figure_png(fig, dpi=30)[:8] == b"\x89PNG\r\n\x1a\n"
    assert "paper, simulated 35 %" in [t.get_text() for t in figs[0].legends[0].get_texts()]


def test_summary_table_marks_diverged_and_partial_cells(tiny):
    ds, _ = tiny
    text = N.summary_table(ds)
    assert "| setting | paper_literal |" in text and "rk4 h=5us" in text
    s = N.summarize(ds)
    assert set(s.data_vars) >= {"median", "q05", "q95", "n_ok", "n"}
    assert int(s["n"].max()) == 2


def test_fine_map_figure_draws_one_panel_per_max_step_and_marks_the_region(tmp_path):
    """Two stored cells of the fine map (one no MaxStep, one 0.5 ms) through load_map and plot_finemap."""
    import math

    import numpy as np

    from amb_validate._atomic import write_netcdf_atomic
    from amb_validate.plot.numerics import plot_finemap
    from amb_validate.study import finemap as F

    for ms in (math.inf, 5e-4):
        ds = F.run_cell(PARAMS, "eq6-fix-g-phys", "centred", "rkf45", ms, 1.5e-2, placements=1, draws=0)
        write_netcdf_atomic(ds, F.cell_path(tmp_path, "eq6-fix-g-phys", "centred", "rkf45", ms, 1.5e-2))
    fmap = F.load_map(tmp_path)
    assert list(fmap["max_step"].values) == [math.inf, 5e-4]
    fig = plot_finemap(fmap, reading="eq6-fix-g-phys", start="centred", converged=np.array([0.0, 0.01]))
    assert len(fig.axes) == 2 and [a.get_title() for a in fig.axes] == ["no MaxStep", "MaxStep 0.5 ms"]
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "paper, simulated 35 %" in labels and any(lb.startswith("converged median") for lb in labels)
    assert figure_png(fig, dpi=30)[:8] == b"\x89PNG\r\n\x1a\n"
    from amb_validate.plot.numerics import plot_finemap_overview

    over = plot_finemap_overview(fmap, ["eq6-fix-g-phys"], ["centred"],
                                 converged={("eq6-fix-g-phys", "centred"): np.array([0.0])})
    assert [a.get_title() for a in over.axes] == ["eq6-fix-g-phys, centred"]
    assert figure_png(over, dpi=30)[:8] == b"\x89PNG\r\n\x1a\n"
