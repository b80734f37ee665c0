"""The contact-stiffness observability finding, guarded: pinned blocks (the default reading) carry no
information on K_s; blocks released at speed do, at MHz sampling over the first impacts; rattling blocks'
response statistics do not change with K_s.  (Full tables: benchmarks/study_contact_stiffness.py.)"""

from __future__ import annotations

import math

from amb_validate.ident.observability import stiffness_ensemble, stiffness_sensitivity

TIGHTER = ((1e-10, 1e-14), (1e-12, 1e-16))


def test_pinned_blocks_carry_no_information_on_the_contact_stiffness():
    r = stiffness_sensitivity(sample_rate=20_000.0, duration=0.02, horizons=[0.02])
    row = r.rows[0]
    assert row["smooth"] and not row["observable"]
    assert row["rms_sensitivity_m"] < 1e-10  # below 0.1 nm per e-fold of K_s, against 200 nm of noise
    assert row["crb_std"] > 10 * math.log(10.0) and row["posterior_ratio"] > 0.99
    assert "not observable" in r.table()


def test_blocks_released_at_speed_make_it_observable_at_mhz_sampling():
    r = stiffness_sensitivity(options={"initial_blocks": "centred"}, sample_rate=1e6, duration=0.002,
                              horizons=[0.0005, 0.002], tolerances=TIGHTER)
    early, first_impacts = r.rows
    assert not early["observable"]
    assert first_impacts["smooth"] and first_impacts["observable"] and first_impacts["crb_std"] < 0.5
    assert r.impacts > 0


def test_rattling_blocks_response_statistics_do_not_depend_on_the_contact_stiffness():
    e = stiffness_ensemble(options={"holes_rotate": False}, factors=(0.25, 4.0), members=4, duration=0.05)
    assert e.verdict == "not distinguishable"
    assert "verdict" in e.table()
