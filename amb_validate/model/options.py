"""How the ambiguous parts of the paper are read: :class:`ModelOptions`, every reading a named option whose
default is the physically consistent one (see the class for what each option means).

Its own module (split from :mod:`amb_validate.model.params`, which re-exports everything here) so that
modules the parameter loader itself uses (``model/uncertainty.py``: the names an ``[uncertainty]`` entry may
take) can know the options without importing the loader.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from amb_validate.errors import ParameterError
from amb_validate.model.controller_options import CONTROLLER_OPTION_RANGES, controller_number

AMB_FORCE_LAWS = ("stiffness_damping", "dynamic_stiffness", "pid", "pid_nonlinear")
AIR_GAP_READINGS = ("table1", "text")
REACTION_SIGNS = ("physical", "as_printed")
AMB_SENSING = ("sensor", "bearing")
INITIAL_BLOCKS = ("pinned", "centred")
BLOCK_MODELS = ("hybrid", "hertz")



@dataclass(frozen=True)
class ModelOptions:
    """How the ambiguous parts of the paper are read.  Defaults are the physically consistent readings.

    Attributes
    ----------
    amb_force_law : str
        ``"stiffness_damping"`` — eq. 5, F = K(ω)·x + C(ω)·ẋ with K, C < 0 (restoring and damping);
        ``"dynamic_stiffness"`` — eq. 6 as the paper says, F = −K_d(ω)·x (no damping);
        ``"pid"`` — time-domain PID (eq. 4) with integral and filtered-derivative states and the
        linearised force of eq. 2; ``"pid_nonlinear"`` — the same controller with the differential
        magnet force μ0AN²/4·[(I0+i)²/(x0−x)² − (I0−i)²/(x0+x)²] and |i| ≤ current limit.
    air_gap : str
        ``"table1"`` (x0 = 0.25 mm, consistent with eq. 1) or ``"text"`` (x0 = 1.25e-4 m).
    holes_rotate : bool
        Hole centres rotate with the shaft (physical) or stay at their t = 0 angles.
    block_gravity : bool
        Gravity acts on the blocks (physical; eq. 23 omits it).
    reaction_sign : str
        ``"physical"`` — the rotor feels minus the eq. 22 force (Newton's third law);
        ``"as_printed"`` — eq. 24 with eq. 7 (+S·F_s) applies eq. 22's block force to the rotor too.
    amb_sensing : str
        Bearing force from the displacement at the ``"sensor"`` planes (the paper) or ``"bearing"`` planes.
    initial_blocks : str
        ``"pinned"``: blocks start co-moving with their hole, on its outer wall, at the static penetration
        of the centrifugal load; ``"centred"``: at rest in the inertial frame at the hole centre.
    block_model : str
        How a block pressed on its wall is integrated (docs/model_equations.md, "Hybrid block model").
        ``"hybrid"`` (default): a pinned block is a constrained body sliding along its wall (penetration
        slaved quasi-statically to the normal force through the Hertz law, reaction = the constraint force),
        released by an event when that force reaches zero and captured again when its contact oscillation
        has settled; a free block hits the wall with eqs. 21–23.  ``"hertz"``: eqs. 21–23 at all times (the
        ~70 kHz contact of a pinned block resolved by the stepper; the reference of the hybrid model).
        The two agree within the verified tolerances; the hybrid model is ~20x cheaper with pinned blocks.
    controller_delay : float
        A pure loop delay [s] (computation and converters) between the sensed displacement and the
        current command; 0 (default) is none.  Frequency domain: the factor e^{−jωT}.  Time domain: the
        sampled controller's output is applied T after its sample; a continuous controller with a delay
        is a delay equation the simulator refuses (docs/model_equations.md, "The controller as the rig
        has it").
    controller_sample_rate : float
        0 (default): the continuous PID of eq. 4.  Above 0 [Hz]: the PID runs sampled at this rate, its
        states updated at the sample instants by the exact zero-order-hold discretisation of eq. 4 and
        its output held (zero-order hold) until the next one.
    amplifier_bandwidth : float
        The current amplifier as a first-order lag with this −3 dB bandwidth [Hz]; 0 (default) is ideal.
    antialias_bandwidth : float
        One first-order anti-alias low-pass on the sensed displacement, −3 dB bandwidth [Hz]; 0 (default)
        is none.
    The four controller options act on the time-domain PID laws (``pid``, ``pid_nonlinear``) as states of
    the loop; on eqs. 5/6 through K(ω), C(ω), K_d(ω), the controller's response at the shaft speed
    (docs/model_equations.md).  Their defaults give the continuous model, bit for bit.
    """

    amb_force_law: str = "stiffness_damping"
    air_gap: str = "table1"
    holes_rotate: bool = True
    block_gravity: bool = True
    reaction_sign: str = "physical"
    amb_sensing: str = "sensor"
    initial_blocks: str = "pinned"
    block_model: str = "hybrid"
    controller_delay: float = 0.0
    controller_sample_rate: float = 0.0
    amplifier_bandwidth: float = 0.0
    antialias_bandwidth: float = 0.0

    def __post_init__(self):
        _check_choice("amb_force_law", self.amb_force_law, AMB_FORCE_LAWS)
        _check_choice("air_gap", self.air_gap, AIR_GAP_READINGS)
        _check_choice("reaction_sign", self.reaction_sign, REACTION_SIGNS)
        _check_choice("amb_sensing", self.amb_sensing, AMB_SENSING)
        _check_choice("initial_blocks", self.initial_blocks, INITIAL_BLOCKS)
        _check_choice("block_model", self.block_model, BLOCK_MODELS)
        for name in ("holes_rotate", "block_gravity"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"option {name} must be true or false, got {getattr(self, name)!r}")
        for name, (low, high, unit) in CONTROLLER_OPTION_RANGES.items():
            object.__setattr__(self, name, controller_number(name, getattr(self, name), low, high, unit))
        if self.controller_sample_rate > 0:
            from amb_validate.limits import check_size

            whole = math.floor(self.controller_delay * self.controller_sample_rate * (1.0 + 1e-12))
            try:
                check_size("controller_delay_samples", whole,
                           f"option controller_delay {self.controller_delay:g} s at controller_sample_rate "
                           f"{self.controller_sample_rate:g} Hz ({whole} sample periods)")
            except Exception as exc:  # InputError: the one-line message as a parameter error
                raise ParameterError(str(exc)) from None

    @property
    def controller_is_ideal(self) -> bool:
        """True when the controller is the paper's: continuous, no delay, ideal amplifier, no anti-alias
        filter (the four controller options at their defaults)."""
        return (self.controller_delay == 0.0 and self.controller_sample_rate == 0.0
                and self.amplifier_bandwidth == 0.0 and self.antialias_bandwidth == 0.0)

    def replace(self, **changes) -> "ModelOptions":
        """A copy with some options changed (unknown names are an error)."""
        _check_fields(self, changes)
        return dataclasses.replace(self, **changes)


def _check_choice(name, value, choices):
    if value not in choices:
        raise ParameterError(f"option {name} = {value!r} is not one of {', '.join(map(repr, choices))}")


def _check_fields(obj, changes):
    names = {f.name for f in dataclasses.fields(obj)}
    unknown = sorted(set(changes) - names)
    if unknown:
        if isinstance(obj, ModelOptions):  # what users type (--option, [options]): no class names
            raise ParameterError(f"unknown model option(s) {', '.join(unknown)}; known: {', '.join(sorted(names))}")
        raise ParameterError(f"{type(obj).__name__} has no field(s) {', '.join(unknown)}; fields: {', '.join(sorted(names))}")
