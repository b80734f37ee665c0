"""Readings of the paper, start states and initial block placements used by the reproduction study.

A *reading* fixes the four choices where the printed equations and the physics part ways
(MODEL_NOTES items 2, 3, 5 and the unprinted hole kinematics):

=============  ==========================  =========================================================
switch         physical (default)          as printed
=============  ==========================  =========================================================
force law      ``stiffness_damping`` (eq.5) ``dynamic_stiffness`` (eq. 6, "calculated using eq. 6")
holes          rotate with the shaft        fixed at their t = 0 angles (eq. 21 gives no motion)
block gravity  on                           off (eq. 23 has none)
reaction       ``physical`` (Newton III)    ``as_printed`` (eq. 24 + eq. 7, +S F_s)
=============  ==========================  =========================================================

The 16 combinations are named ``<law>-<holes>-<gravity>-<reaction>``, e.g. ``eq5-rot-g-phys`` (the
defaults, alias ``physical``) and ``eq6-fix-nog-print`` (every printed equation as printed, alias
``paper_literal``).

Start states ("0 to 0.1 s after AMB works", Section 4): ``centred`` — the rotor at rest at the bearing
centre when the bearings switch on (the parameter file's default); ``lifted`` — the rotor at rest on the
touchdown bearing, displaced by ``backup_clearance`` along gravity, when the bearings switch on.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from amb_validate.errors import ParameterError
from amb_validate.model.contact import hole_centres, hole_phase, initial_state, state_layout
from amb_validate.model.params import Params
from amb_validate.model.rotor import initial_coordinates

LAWS = {"eq5": "stiffness_damping", "eq6": "dynamic_stiffness"}
#: time-domain readings of eq. 4 (not among the 16 combinations: the paper says the force follows eq. 6)
EXTRA_LAWS = {"pid": "pid", "pidnl": "pid_nonlinear"}
HOLES = {"rot": True, "fix": False}
GRAVITY = {"g": True, "nog": False}
REACTIONS = {"phys": "physical", "print": "as_printed"}
ALIASES = {"physical": "eq5-rot-g-phys", "paper_literal": "eq6-fix-nog-print"}
START_STATES = ("centred", "lifted")


@dataclass(frozen=True)
class Reading:
    """One reading of the paper: a name and the model options it sets."""

    name: str
    options: dict

    @property
    def printed_choices(self) -> int:
        """How many of the four switches take the printed (rather than the physical) reading."""
        law, holes, gravity, reaction = self.name.split("-")
        return (law == "eq6") + (holes == "fix") + (gravity == "nog") + (reaction == "print")

    @property
    def law(self) -> str:
        return self.name.split("-")[0]

    def describe(self) -> str:
        law, holes, gravity, reaction = self.name.split("-")
        return ", ".join([
            {"eq5": "eq. 5 K, C", "eq6": "eq. 6 spring K_d", "pid": "time-domain PID (eq. 4)",
             "pidnl": "PID with the nonlinear magnet force"}[law],
            "holes fixed" if holes == "fix" else "holes rotate",
            "no block gravity" if gravity == "nog" else "block gravity",
            "reaction as printed" if reaction == "print" else "Newton's third law",
        ])


def reading(name: str) -> Reading:
    """The reading called ``name`` (a combination name or an alias ``physical``/``paper_literal``)."""
    key = ALIASES.get(name, name)
    parts = key.split("-")
    if len(parts) != 4:
        raise ParameterError(f"unknown reading {name!r}; readings are <law>-<holes>-<gravity>-<reaction> "
                             f"({'/'.join(LAWS)}-{'/'.join(HOLES)}-{'/'.join(GRAVITY)}-{'/'.join(REACTIONS)}) "
                             f"or {', '.join(ALIASES)}")
    law, holes, gravity, reaction = parts
    try:
        options = {"amb_force_law": {**LAWS, **EXTRA_LAWS}[law], "holes_rotate": HOLES[holes], "block_gravity": GRAVITY[gravity],
                   "reaction_sign": REACTIONS[reaction]}
    except KeyError:
        raise ParameterError(f"unknown reading {name!r}: {law!r}, {holes!r}, {gravity!r} or {reaction!r} "
                             "is not a known choice") from None
    return Reading(name=key, options=options)


def all_readings() -> list[Reading]:
    """The 16 combinations, physical first, paper-literal last."""
    return [reading("-".join(c)) for c in itertools.product(LAWS, HOLES, GRAVITY, REACTIONS)]


def extra_readings() -> list[Reading]:
    """The physical switches with the time-domain PID laws (the rig emulator's reading is ``pidnl``)."""
    return [reading(f"{law}-rot-g-phys") for law in EXTRA_LAWS]


def apply_reading(params: Params, which: Reading | str) -> Params:
    """``params`` with the options of a reading."""
    r = reading(which) if isinstance(which, str) else which
    return params.replace(options=params.options.replace(**r.options))


def start_displacement(params: Params, start: str) -> tuple[float, float, float, float]:
    """Initial sensor-plane displacement (x_c1, y_c1, x_c2, y_c2) of a start state [m].

    ``centred``: the parameter file's ``initial_rotor_displacement`` (zero by default); ``lifted``: both
    planes at ``backup_clearance`` along gravity (the rotor rests on its touchdown bearings, no tilt).
    """
    if start == "centred":
        return tuple(params.rotor.initial_displacement)
    if start == "lifted":
        g = np.asarray(params.rotor.gravity, dtype=float)
        u = g / np.linalg.norm(g)
        c = params.rotor.backup_clearance
        return (c * u[0], c * u[1], c * u[0], c * u[1])
    raise ParameterError(f"unknown start state {start!r}; choose from {', '.join(START_STATES)}")


def apply_start(params: Params, start: str) -> Params:
    """``params`` whose initial rotor displacement is that of the start state."""
    # a start state is the study's, not a user's parameter set: "lifted" rests the rotor on its touchdown
    # clearance circle, which with a varied clearance lies past the per-component [assumed] range of the
    # initial displacement; the simulator checks the physical bound (check_start_inside_clearance)
    return params.replace(rotor__initial_displacement=start_displacement(params, start), allow_outside_ranges=True)


#: the paper's block model: free blocks with Hertz contacts (issue 13 adds a pinned-block "hybrid" model
#: as the simulator's default; the study of the paper's integration keeps the paper's model)
PAPER_BLOCK_MODEL = "hertz"


def apply_block_model(params: Params, name: str = PAPER_BLOCK_MODEL) -> Params:
    """``params`` with the block model ``name`` ("hertz": the paper's).  Where the model options have no
    ``block_model`` (before issue 13), the kernels integrate Hertz contacts only: "hertz" is then the
    model itself and any other name is refused."""
    if hasattr(params.options, "block_model"):
        return params.replace(options=params.options.replace(block_model=name))
    if name != PAPER_BLOCK_MODEL:
        raise ParameterError(f"block model {name!r}: this version integrates only {PAPER_BLOCK_MODEL!r} blocks")
    return params


def random_block_placement(params: Params, omega: float, seed: int) -> np.ndarray:
    """Initial state with every block at a random point of its allowed disc (|p − c| ≤ R_h − R_s).

    Seeded (``numpy.random.default_rng(seed)``), uniform over the disc's area.  Velocities: moving with
    the hole as a rigid body (v = ċ + φ̇_h ẑ × (p − c)): at rest when the holes do not turn.  The rotor
    and controller states are those of :func:`amb_validate.model.contact.initial_state`.
    """
    rng = np.random.default_rng(seed)
    y0 = initial_state(params, omega=omega, blocks=True)
    layout = state_layout(params, blocks=True)
    q0 = initial_coordinates(params.rotor)
    centres, centre_vel = hole_centres(params, q0, np.zeros(4), 0.0, omega)
    _phi, rate = hole_phase(params, omega, 0.0)
    n = layout.n_blocks
    radius = params.blocks.clearance * np.sqrt(rng.uniform(0.0, 1.0, n))
    angle = rng.uniform(0.0, 2.0 * math.pi, n)
    offset = radius[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
    y0[layout.block_pos] = (centres + offset).ravel()
    y0[layout.block_vel] = (centre_vel + rate * np.column_stack([-offset[:, 1], offset[:, 0]])).ravel()
    return y0


__all__ = ["Reading", "reading", "all_readings", "apply_reading", "start_displacement", "apply_start",
           "apply_block_model", "PAPER_BLOCK_MODEL",
           "random_block_placement", "extra_readings", "START_STATES", "ALIASES"]
