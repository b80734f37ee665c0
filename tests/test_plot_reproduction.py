"""plot/reproduction.py: the reproduction check's figure fits its texts (issue 14 D: reduction.png's
title was cut off at the right edge). Reference: the drawn artists' extents against the figure's."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from helpers import cut_off


def _result(name, reading, start, loose=False):
    """A band scenario, or (``loose``) a mechanism scenario: no band, its loose-tolerance reductions drawn."""
    scenario = SimpleNamespace(name=name, reading=reading, start=start, band=None if loose else (-0.01, 0.01),
                               loose=SimpleNamespace(solver="rkf45", rtol=5e-3) if loose else None)
    return SimpleNamespace(scenario=scenario, reductions=np.array([0.0, 0.001]), median_reduction=0.0005,
                           loose_reductions=np.array([0.33, 0.35]) if loose else None)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_reduction_figure_keeps_its_title_and_labels_inside(n):
    from amb_validate.plot.reproduction import plot_reproduction

    results = [_result("paper_literal", "eq6-fix-nog-print", "centred"), _result("physical", "eq5-rot-g-phys", "centred"),
               _result("paper_numerics", "eq6-fix-g-phys", "lifted", loose=True)]
    fig = plot_reproduction(SimpleNamespace(results=(results * 2)[:n]))  # n = 3, 4: with the mechanism scenario
    assert not cut_off(fig)
