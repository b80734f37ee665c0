"""Do the assault blocks stay pinned over a record?  Then the model is the rotor with added mass.

A block in a turning hole lies against the hole's outer wall: the wall supplies the centripetal
acceleration ω² r (r = pitch radius + radial clearance, ~3 000 g at 12 000 r/min).  In the hole's frame
the block feels that centrifugal load outwards and, against it, gravity (``block_gravity``) and the
rotor's own vibration acceleration.  While ω² r exceeds their sum the wall's normal force stays
positive and the block cannot leave it: it moves with its contact point, i.e. it is a point mass
there (:func:`amb_validate.study.mechanism.pinned_equivalent`: rotor mass + n m_s, transverse moment
+ n m_s L_s²; the contact's own ~70 kHz mode is far above anything the probes resolve).

The rule asks for a margin of :data:`PINNED_MARGIN` (the Hertz contact, the holes' turning geometry and
the acceleration of orders above 3X are not in the bound).  The vibration acceleration is read from
the record: ω² Σ_k k² |X_k| over orders 1–3 of the largest probe, which bounds the acceleration of a
signal made of those orders.
"""

from __future__ import annotations

import math

import numpy as np

#: ω² r must exceed gravity plus vibration acceleration this many times over
PINNED_MARGIN = 10.0


def vibration_acceleration(data) -> float:
    """Largest rotor acceleration the record's orders 1–3 can make [m/s²] (see module docstring)."""
    phi = data.shaft_angle
    cols = [np.ones_like(phi)]
    for k in (1, 2, 3):
        cols += [np.cos(k * phi), np.sin(k * phi)]
    coef, *_ = np.linalg.lstsq(np.column_stack(cols), data.z, rcond=None)
    amps = [np.max(np.hypot(coef[2 * k - 1], coef[2 * k])) for k in (1, 2, 3)]
    return float(data.omega**2 * sum(k * k * a for k, a in zip((1, 2, 3), amps)))


def blocks_stay_pinned(params, data, start: str = "steady") -> tuple[bool, str]:
    """(pinned, reason): whether every block stays on its wall over the record's window."""
    opts = params.options
    if not opts.holes_rotate:
        return False, "the holes do not turn with the shaft (holes_rotate = false): the blocks rattle"
    if start == "model" and opts.initial_blocks != "pinned":
        return False, f"the record starts with the blocks released (initial_blocks = {opts.initial_blocks})"
    bl = params.blocks
    hold = data.omega**2 * (bl.pitch_radius + bl.clearance)
    g = math.hypot(*params.rotor.gravity) if opts.block_gravity else 0.0
    a_vib = vibration_acceleration(data)
    margin = hold / max(g + a_vib, 1e-300)
    text = (f"centrifugal hold {hold / 9.81:.4g} g against {g / 9.81:.3g} g of gravity and {a_vib / 9.81:.3g} g of "
            f"vibration (orders 1-3): margin {margin:.3g}")
    if margin >= PINNED_MARGIN:
        return True, f"the blocks stay pinned over the window ({text})"
    return False, f"the blocks may leave their walls ({text}, below {PINNED_MARGIN:g})"


def pinned_model(params):
    """The rotor with pinned blocks as added mass (:func:`~amb_validate.study.mechanism.pinned_equivalent`)."""
    from amb_validate.study.mechanism import pinned_equivalent

    return pinned_equivalent(params)
