"""ident/pinned.py against closed forms: the acceleration of a sum of shaft orders, |d²/dt² A cos(kωt)| =
k² ω² A (so Σ k² ω² |X_k| bounds it and is reached where the orders' phases line up), checked against a
finite-difference second derivative of the signal; the pinning rule ω² (r_p + cl) ≥ 10 (g + a_vib) worked
by hand on both sides of its margin."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from amb_validate.ident.pinned import PINNED_MARGIN, blocks_stay_pinned, vibration_acceleration
from amb_validate.model.params import load_params

OMEGA = 12000 * 2 * math.pi / 60


def _data(z, omega=OMEGA, n_rev=20, per_rev=200):
    phi = np.arange(n_rev * per_rev) * 2 * math.pi / per_rev
    return SimpleNamespace(shaft_angle=phi, z=z(phi), omega=omega, time=phi / omega)


def test_vibration_acceleration_of_orders_1_to_3():
    """Two probes: orders 1, 2, 3 of 4, 1, 0.5 µm on the first and 1, 2, 0.2 µm on the second (phases
    arbitrary): the bound is ω² (1·4 + 4·2 + 9·0.5) µm, each order's largest probe.  On one probe with
    every order at phase 0 the bound is reached at φ = 0: the finite-difference second derivative of the
    signal there equals it.  Fails with k for k², ω for ω² or the mean probe for the largest."""
    def two(phi):
        return np.column_stack([4e-6 * np.cos(phi + 0.3) + 1e-6 * np.sin(2 * phi) + 0.5e-6 * np.cos(3 * phi - 1.0),
                                1e-6 * np.cos(phi) + 2e-6 * np.cos(2 * phi + 2.0) + 0.2e-6 * np.sin(3 * phi)])
    a = vibration_acceleration(_data(two))
    assert a == pytest.approx(OMEGA**2 * (1 * 4e-6 + 4 * 2e-6 + 9 * 0.5e-6), rel=1e-9)

    amps = (3e-6, 1e-6, 0.4e-6)
    def aligned(phi):
        return sum(ak * np.cos(k * phi) for k, ak in zip((1, 2, 3), amps))[:, None]
    bound = vibration_acceleration(_data(aligned))
    dt = 1e-7
    t = np.array([-dt, 0.0, dt])
    x = sum(ak * np.cos(k * OMEGA * t) for k, ak in zip((1, 2, 3), amps))
    second = (x[0] - 2 * x[1] + x[2]) / dt**2
    assert bound == pytest.approx(abs(second), rel=1e-5)


def test_pinning_rule_on_both_sides_of_its_margin():
    """At 12 000 r/min the hole holds a block with ω² (r_p + cl) = 1579² × 21 mm ≈ 5.24e4 m/s²; against
    gravity 9.80 m/s² and a vibration a_vib (a 1X orbit of amplitude a_vib/ω²), the blocks stay pinned when
    the ratio is at least 10.  Vibration chosen for ratios 10.2 and 9.8 by hand: pinned, then not.  Fails
    with the clearance left out of the hold (ratio ×20/21) or ω for ω² in the vibration."""
    p = load_params()
    b = p.blocks
    hold = OMEGA**2 * (b.pitch_radius + b.clearance)
    g = math.hypot(*p.rotor.gravity)
    for ratio, pinned in ((10.2, True), (9.8, False)):
        a_vib = hold / ratio - g
        ok, reason = blocks_stay_pinned(p, _data(lambda phi, a=a_vib: (a / OMEGA**2) * np.cos(phi)[:, None]))
        assert ok is pinned, reason
        assert f"margin {ratio:.3g}" in reason
    assert PINNED_MARGIN == 10.0


def test_blocks_in_holes_that_do_not_turn_are_not_pinned():
    """Nothing presses a block on the wall of a hole that does not turn (no centrifugal load): whatever the
    speed and the vibration, it rattles, and the model is not the added-mass rotor."""
    p = load_params(options={"holes_rotate": False})
    ok, reason = blocks_stay_pinned(p, _data(lambda phi: np.zeros((phi.size, 1))))
    assert ok is False and "do not turn" in reason
