"""study.readings: the 16 readings of the paper, the start states and the random block placements."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amb_validate.errors import ParameterError
from amb_validate.model.contact import hole_centres, state_layout
from amb_validate.model.params import load_params
from amb_validate.study.readings import (
    all_readings,
    apply_reading,
    apply_start,
    extra_readings,
    random_block_placement,
    reading,
    start_displacement,
)

PARAMS = load_params()


def test_sixteen_distinct_readings_from_physical_to_paper_literal():
    readings = all_readings()
    assert len({r.name for r in readings}) == 16
    assert len({tuple(sorted(r.options.items())) for r in readings}) == 16
    assert readings[0].name == reading("physical").name and readings[0].printed_choices == 0
    assert readings[-1].name == reading("paper_literal").name and readings[-1].printed_choices == 4
    assert [r.printed_choices for r in readings].count(2) == 6  # C(4, 2)


def test_physical_reading_is_the_parameter_file_default_and_paper_literal_is_every_printed_equation():
    assert apply_reading(PARAMS, "physical").options == PARAMS.options
    lit = apply_reading(PARAMS, "paper_literal").options
    assert (lit.amb_force_law, lit.holes_rotate, lit.block_gravity, lit.reaction_sign) == (
        "dynamic_stiffness", False, False, "as_printed")


def test_extra_readings_are_the_time_domain_laws_at_the_physical_switches():
    laws = [apply_reading(PARAMS, r).options.amb_force_law for r in extra_readings()]
    assert laws == ["pid", "pid_nonlinear"]


@pytest.mark.parametrize("bad", ["eq7-rot-g-phys", "eq5-rot-g", "nonsense"])
def test_unknown_reading_is_a_named_error(bad):
    with pytest.raises(ParameterError, match=bad):
        reading(bad)


def test_lifted_start_rests_on_the_touchdown_bearing_along_gravity():
    xc = np.array(start_displacement(PARAMS, "lifted"))
    c = PARAMS.rotor.backup_clearance
    g = np.array(PARAMS.rotor.gravity)
    for plane in (xc[0:2], xc[2:4]):
        assert np.linalg.norm(plane) == pytest.approx(c, rel=1e-12)
        assert np.dot(plane, g) / (np.linalg.norm(plane) * np.linalg.norm(g)) == pytest.approx(1.0)
    assert start_displacement(PARAMS, "centred") == PARAMS.rotor.initial_displacement
    assert apply_start(PARAMS, "lifted").rotor.initial_displacement == pytest.approx(tuple(xc))
    with pytest.raises(ParameterError):
        start_displacement(PARAMS, "floating")


@pytest.mark.parametrize("rd", ["physical", "paper_literal"])
def test_random_placement_lies_in_the_allowed_disc_and_moves_with_the_hole(rd):
    p = apply_reading(PARAMS, rd)
    omega = p.speed
    y0 = random_block_placement(p, omega, seed=7)
    np.testing.assert_array_equal(y0, random_block_placement(p, omega, seed=7))  # seeded
    assert not np.array_equal(y0, random_block_placement(p, omega, seed=8))
    layout = state_layout(p, blocks=True)
    centres, centre_vel = hole_centres(p, y0[0:4], y0[4:8], 0.0, omega)
    offset = y0[layout.block_pos].reshape(-1, 2) - centres
    assert np.all(np.hypot(offset[:, 0], offset[:, 1]) <= p.blocks.clearance)
    rate = omega if p.options.holes_rotate else 0.0
    rel = y0[layout.block_vel].reshape(-1, 2) - centre_vel
    np.testing.assert_allclose(rel, rate * np.column_stack([-offset[:, 1], offset[:, 0]]), atol=1e-12)


def test_random_placements_fill_the_disc_uniformly_by_area():
    """Over many seeds the squared radius (in clearance units) is uniform on [0, 1]: mean 1/2."""
    p = apply_reading(PARAMS, "paper_literal")
    layout = state_layout(p, blocks=True)
    r2 = []
    for seed in range(200):
        y0 = random_block_placement(p, p.speed, seed)
        centres, _ = hole_centres(p, y0[0:4], y0[4:8], 0.0, p.speed)
        d = y0[layout.block_pos].reshape(-1, 2) - centres
        r2.extend((d**2).sum(axis=1) / p.blocks.clearance**2)
    assert np.mean(r2) == pytest.approx(0.5, abs=0.03)
    assert math.isclose(np.median(r2), 0.5, abs_tol=0.05)
