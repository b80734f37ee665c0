"""Which block model a run integrates: ``params.options.block_model`` ("hybrid": blocks pinned to their
hole walls between impacts, or "hertz"), or the Hertz model where the hybrid one does not apply (a solver
without event location, blocks that cannot be pinned, a singular as-printed mass matrix), with the reason
(:func:`effective_block_model`; a :class:`BlockModelFallbackWarning` for the configurations that fall back).
"""

from __future__ import annotations

import math
import warnings

from amb_validate.errors import AmbValidateWarning
from amb_validate.model.params import Params
from amb_validate.sim.checks import _source
from amb_validate.sim.kernel_args import SolverSettings


class BlockModelFallbackWarning(AmbValidateWarning):
    """``block_model = "hybrid"`` cannot pin the blocks of this configuration: the run uses the Hertz model."""


#: the hybrid model pins a block only if the centrifugal load of its hole exceeds gravity by this factor
#: at the run's lowest speed (below it the block leaves the wall every revolution: nothing to pin)
PIN_LOAD_MARGIN = 1.0
#: the as-printed reaction subtracts the pinned blocks' mass: refused when the bound on the added-mass
#: ratio, n m_s (1/m_r + L_s²/J) in M^(-1/2) units, comes closer to 1 than this (singular or indefinite)
ADDED_MASS_LIMIT = 0.5


def effective_block_model(params: Params, *, blocks: bool, solver: "SolverSettings",
                          omega_min: float) -> tuple[str, str]:
    """The block model a run integrates, and why when it is not ``params.options.block_model``.

    ``"hybrid"`` needs the DOPRI5 stepper with event location (RK4 and RKF45, the numerical study's
    steppers, and DOPRI5 with ``events=False`` integrate the Hertz model: said in the result's attrs,
    no warning) and a configuration whose blocks can be pinned: with rotating holes and block gravity
    the centrifugal load m_s ω² (r_p + cl) must exceed the block's weight at the lowest speed ``omega_min``
    [rad/s]; with ``reaction_sign = "as_printed"`` the rotor's mass matrix minus the pinned blocks' must
    stay positive definite.  Those two fall back to Hertz with a :class:`BlockModelFallbackWarning`.

    Returns
    -------
    (model, note) : model "hybrid" or "hertz"; note "" or the reason for the Hertz model
    """
    model = params.options.block_model
    if model == "hertz" or not blocks or params.blocks.n_blocks == 0:
        return "hertz" if model == "hertz" else model, ""
    if solver.method != "dopri5":
        return "hertz", f"solver={solver.method} integrates the Hertz block model (the hybrid model is DOPRI5's)"
    if not solver.events:
        return "hertz", "events=False integrates the Hertz block model (the hybrid model needs event location)"
    opts, bl, rotor = params.options, params.blocks, params.rotor
    gravity = math.hypot(*rotor.gravity)
    if opts.holes_rotate and opts.block_gravity:
        load = omega_min**2 * (bl.pitch_radius + bl.clearance)
        if not load > PIN_LOAD_MARGIN * gravity:
            return "hertz", (f"block_model=hybrid falls back to hertz: the centrifugal load {load:.3g} m/s^2 at "
                             f"{omega_min * 60 / (2 * math.pi):.4g} r/min does not exceed gravity {gravity:.3g} "
                             "m/s^2, so the blocks cannot be pinned")
    if opts.reaction_sign == "as_printed":
        ratio = bl.n_blocks * bl.mass * (1.0 / rotor.mass + rotor.block_half_span**2 / rotor.transverse_moment)
        if not ratio < ADDED_MASS_LIMIT:
            return "hertz", (f"block_model=hybrid falls back to hertz: with reaction_sign=as_printed the pinned "
                             f"blocks' negative added mass (ratio bound {ratio:.3g}) can make the rotor's mass "
                             "matrix singular")
    return "hybrid", ""


def _block_model_or_warn(params: Params, *, blocks: bool, solver, omega_min: float, stacklevel: int = 3):
    model, note = effective_block_model(params, blocks=blocks, solver=solver, omega_min=omega_min)
    if note and solver.method == "dopri5" and solver.events:
        warnings.warn(f"{_source(params)}: {note}", BlockModelFallbackWarning, stacklevel=stacklevel)
    return model, note
