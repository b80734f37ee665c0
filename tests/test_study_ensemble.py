"""study.ensemble: Latin hypercube, member prefixes, assumptions within their ranges, touchdown flags."""

from __future__ import annotations

import numpy as np
import pytest

from amb_validate.errors import InputError, ParameterError
from amb_validate.model.params import load_params
from amb_validate.study.ensemble import (
    EnsembleDesign,
    apply_assumptions,
    assumption_ranges,
    latin_hypercube,
    run_ensemble,
)

PARAMS = load_params()


def test_latin_hypercube_has_one_point_per_stratum_in_every_dimension():
    u = latin_hypercube(17, 5, seed=3)
    assert u.shape == (17, 5) and np.all((u >= 0) & (u < 1))
    for col in u.T:
        assert sorted(np.floor(col * 17).astype(int)) == list(range(17))
    np.testing.assert_array_equal(u, latin_hypercube(17, 5, seed=3))


def test_lhs_members_stay_inside_the_documented_ranges():
    design = EnsembleDesign("physical", "lifted", "lhs", "option", 24, 5)
    ranges = assumption_ranges(PARAMS)
    members = design.member_assumptions(PARAMS)
    assert "backup_clearance" in members[0]  # only drawn for the lifted start
    for m in members:
        for name, v in m.items():
            if name.startswith("hole_angles"):
                assert 0.0 <= v < np.pi / 2  # a pattern offset; the 90° spacing is kept
            else:
                assert ranges[name].low <= v <= ranges[name].high
    p = apply_assumptions(PARAMS, members[0])
    assert p.rotor.block_half_span == members[0]["block_half_span"]
    offsets = np.diff(np.array(p.blocks.hole_angles_left))
    np.testing.assert_allclose(offsets, np.pi / 2)


def test_a_prefix_of_members_is_the_same_pairs_as_in_the_whole_design():
    """Member i is the same pair whatever is run with it: the CI check's prefix equals the study's."""
    design = EnsembleDesign("paper_literal", "centred", "lhs", "random", 6, 11)
    whole = run_ensemble(PARAMS, design, t_end=0.02, windows={"w": (0.0, 0.02)})
    prefix = run_ensemble(PARAMS, design, members=[0, 1, 2], t_end=0.02, windows={"w": (0.0, 0.02)})
    np.testing.assert_array_equal(prefix.ptp_with["w"], whole.ptp_with["w"][:3])
    np.testing.assert_array_equal(prefix.ptp_without["w"], whole.ptp_without["w"][:3])


def test_without_blocks_the_pair_does_not_depend_on_the_placement():
    """Members of a nominal design differ only in their block placement: the no-block run is the same
    for all, the with-block run is not (eq. 6, fixed holes, gravity: the blocks fall and hit their walls
    at placement-dependent times)."""
    design = EnsembleDesign("eq6-fix-g-phys", "centred", "nominal", "random", 4, 2)
    res = run_ensemble(PARAMS, design, t_end=0.02, windows={"w": (0.0, 0.02)})
    assert np.ptp(res.ptp_without["w"]) == 0.0
    assert np.ptp(res.ptp_with["w"]) > 1e-3 * res.ptp_with["w"].mean()  # placement matters with blocks
    assert len(set(res.impacts.tolist())) > 1


def test_ensemble_ptp_is_max_minus_min_of_the_left_x_trace():
    """The p-p the study reports, against numpy's p-p of the member's own traces (``member_simulations``,
    single ``simulate`` calls) and, without blocks, against the closed form of the linear model
    (``study.mechanism.linear_time_response``: matrix exponential plus the steady-state solution)."""
    from amb_validate.study.ensemble import member_simulations
    from amb_validate.study.mechanism import linear_time_response
    from amb_validate.study.readings import apply_reading

    design = EnsembleDesign("eq6-fix-g-phys", "centred", "nominal", "random", 2, 5)
    window = (0.005, 0.02)
    res = run_ensemble(PARAMS, design, t_end=0.02, windows={"w": window})
    for m in (0, 1):
        without, with_blocks = member_simulations(PARAMS, design, m, t_end=0.02, outputs=("displacement",))
        t = with_blocks.time
        sel = (t >= window[0] - 1e-12) & (t <= window[1] + 1e-12)
        assert res.ptp_with["w"][m] == pytest.approx(np.ptp(with_blocks.displacement[sel, 0, 0]), rel=1e-6)
        assert res.ptp_without["w"][m] == pytest.approx(np.ptp(without.displacement[sel, 0, 0]), rel=1e-9)
    t = np.arange(1001) / 50_000.0
    closed = linear_time_response(apply_reading(PARAMS, "eq6-fix-g-phys"), t)[:, 0]
    sel = (t >= window[0] - 1e-12) & (t <= window[1] + 1e-12)
    assert res.ptp_without["w"][0] == pytest.approx(np.ptp(closed[sel]), rel=2e-3)


def test_touchdown_flag_marks_eq6_released_from_the_touchdown_bearing():
    """eq. 6 has no damping: a rotor lifted off its touchdown bearing swings through the centre to the
    other side and beyond the clearance; eq. 5 damps it and stays inside (it starts ON the circle)."""
    eq6 = run_ensemble(PARAMS, EnsembleDesign("eq6-rot-g-phys", "lifted", "nominal", "option", 1, 1))
    eq5 = run_ensemble(PARAMS, EnsembleDesign("physical", "lifted", "nominal", "option", 1, 1))
    from amb_validate.sim import kernels as K

    assert eq6.touchdown.all() and eq6.status_without[0] == K.TOUCHDOWN  # the kernel stops it there
    assert np.isnan(eq6.reduction("paper")[0])  # no p-p of a motion the rig cannot make
    assert not eq5.touchdown.any()
    assert eq5.max_radius_without[0] == pytest.approx(PARAMS.rotor.backup_clearance, rel=1e-6)


def test_bad_design_is_refused():
    with pytest.raises(ParameterError):
        EnsembleDesign("physical", "centred", "grid", "option", 4, 1)
    with pytest.raises(ParameterError):
        EnsembleDesign("physical", "centred", "lhs", "option", 0, 1)
    with pytest.raises(ParameterError, match="members"):
        run_ensemble(PARAMS, EnsembleDesign("physical", "centred"), members=[99])
    with pytest.raises(ParameterError, match="whole number"):
        EnsembleDesign("physical", "centred", size=2.5)


def test_an_oversized_design_is_refused_at_once_with_the_limit(monkeypatch):
    # reference: docs/limits.md: the "members" limit bounds an ensemble however it is asked for (a scenario
    # file, --members, or EnsembleDesign from Python); the default is 100 000
    with pytest.raises(InputError, match="AMB_VALIDATE_MAX_MEMBERS"):
        EnsembleDesign("physical", "centred", size=10**12)
    monkeypatch.setenv("AMB_VALIDATE_MAX_MEMBERS", "8")
    EnsembleDesign("physical", "centred", size=8)
    with pytest.raises(InputError, match="over the limit of 8"):
        EnsembleDesign("physical", "centred", size=9)


def test_lifted_members_start_on_their_own_touchdown_clearance():
    """The lifted start is applied after the member's assumptions: a drawn clearance moves the start."""
    design = EnsembleDesign("physical", "lifted", "lhs", "option", 4, 9)
    res = run_ensemble(PARAMS, design, t_end=0.01, windows={"w": (0.0, 0.01)})
    clearances = np.array([a["backup_clearance"] for a in res.assumptions])
    np.testing.assert_allclose(res.backup_clearance, clearances)
    np.testing.assert_allclose(res.max_radius_without, clearances, rtol=1e-6)  # eq. 5 moves it inwards
    assert not res.touchdown.any()
