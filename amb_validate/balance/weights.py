"""Trial and correction weights: what a balancing engineer screws onto the rotor, and how a correction is split
onto fixed positions (holes, tapped bores).

A weight is a mass m [kg] at radius r [m] and angle θ [rad] from the keyphasor mark *in the direction of rotation*
(the unbalance angle of :mod:`amb_validate.metrics.phase`) in the axial plane z [m] (from the centre of mass, +
towards the right bearing); its unbalance is U = m r e^{jθ} (:func:`amb_validate.model.unbalance.mass_unbalance`).
On the command line it is ``G:MM:DEG[:PLANE]``: grams, millimetres, degrees and the plane in millimetres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from amb_validate.errors import InputError
from amb_validate.model.unbalance import mass_unbalance

#: planes closer than this are one plane [m] (a thousandth of a millimetre: what a drawing cannot tell apart)
PLANE_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Weight:
    """A mass ``mass`` [kg] at ``radius`` [m], ``angle`` [rad] (from the keyphasor mark in the direction of
    rotation) in the plane ``plane`` [m] (z from the centre of mass)."""

    mass: float
    radius: float
    angle: float
    plane: float = 0.0

    def __post_init__(self):
        for name in ("mass", "radius", "angle", "plane"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise InputError(f"weight {name} = {value!r} is not a finite number")
        if not self.mass > 0:
            raise InputError(f"a trial weight of {1e3 * self.mass:g} g: its mass must be positive (a weight of zero "
                             "changes nothing, so no influence coefficient can be measured)")
        if not self.radius > 0:
            raise InputError(f"a weight at radius {1e3 * self.radius:g} mm: the radius must be positive")

    @classmethod
    def parse(cls, text: str, what: str = "--trial-weight") -> "Weight":
        """``G:MM:DEG[:PLANE]`` (grams, millimetres, degrees, plane z in millimetres) -> Weight (SI)."""
        parts = [p.strip() for p in str(text).split(":")]
        if len(parts) not in (3, 4):
            raise InputError(f"{what} {text!r}: expected G:MM:DEG[:PLANE] (grams, radius in mm, angle in degrees from "
                             "the keyphasor mark in the direction of rotation, plane z in mm), e.g. 0.5:30:0")
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise InputError(f"{what} {text!r}: G, MM, DEG and PLANE must be numbers") from None
        if not all(math.isfinite(v) for v in values):
            raise InputError(f"{what} {text!r}: G, MM, DEG and PLANE must be finite numbers")
        grams, mm, deg = values[:3]
        if grams == 0:
            raise InputError(f"{what} {text!r}: a trial weight of zero changes nothing (no influence coefficient can "
                             "be measured); give its mass in grams")
        if grams < 0:
            raise InputError(f"{what} {text!r}: a negative mass; give the weight's mass in grams and where it sits "
                             "(the angle), not a sign")
        if not mm > 0:
            raise InputError(f"{what} {text!r}: the radius must be a positive number of millimetres")
        plane = values[3] * 1e-3 if len(values) == 4 else 0.0
        return cls(grams * 1e-3, mm * 1e-3, math.radians(deg), plane)

    @property
    def unbalance(self) -> complex:
        """U = m r e^{jθ} [kg m]."""
        return mass_unbalance(self.mass, self.radius, self.angle)

    def to_dict(self) -> dict:
        return {"mass_kg": self.mass, "radius_m": self.radius, "angle_deg": math.degrees(self.angle) % 360.0,
                "plane": self.plane, "unbalance_kg_m": abs(self.unbalance)}

    def __str__(self) -> str:
        return (f"{1e3 * self.mass:g} g at {1e3 * self.radius:g} mm, {math.degrees(self.angle) % 360.0:g} deg, "
                f"{plane_label(self.plane)}")


def with_weights(params, weights):
    """``params`` with the masses ``weights`` (:class:`Weight`) added to its rotor's unbalance: the static part
    gains Σ m r e^{jθ}, the couple Σ z m r e^{jθ} (what a trial or correction weight does to the model)."""
    from amb_validate.model.unbalance import Unbalance

    unb = Unbalance.of(params.rotor)
    for w in weights:
        unb = unb + Unbalance.from_mass(w.mass, w.radius, w.angle, w.plane)
    return unb.applied_to(params)


def plane_label(z: float) -> str:
    """``"z = +40 mm"`` (``"z = 0 mm"`` for the centre-of-mass plane)."""
    mm = 1e3 * float(z)
    return "z = 0 mm" if abs(mm) < 1e-9 else f"z = {mm:+g} mm"


def split_onto_positions(mass: float, angle: float, positions: int, first: float = 0.0) -> list[tuple[float, float]]:
    """A correction ``mass`` [kg] at ``angle`` [rad] as masses on the two neighbouring of ``positions`` equally
    spaced places (the first at ``first`` [rad] from the keyphasor mark): [(angle [rad], mass [kg]), ...].

    The vector split of the balancing handbooks: m_a sin(θ_b − θ_a) = m sin(θ_b − θ), m_b sin(θ_b − θ_a) =
    m sin(θ − θ_a), so that m_a e^{jθ_a} + m_b e^{jθ_b} = m e^{jθ} exactly (one position when θ is on it)."""
    n = int(positions)
    if n < 3:
        raise InputError(f"--holes {positions}: a split needs at least 3 equally spaced positions")
    pitch = 2.0 * math.pi / n
    rel = (angle - first) % (2.0 * math.pi)
    k = int(math.floor(rel / pitch + 1e-12)) % n
    theta_a = first + k * pitch
    frac = rel - k * pitch
    if abs(frac) < 1e-12 * pitch or abs(frac - pitch) < 1e-12 * pitch:
        return [(theta_a % (2 * math.pi) if abs(frac) < 1e-12 * pitch else (theta_a + pitch) % (2 * math.pi), mass)]
    m_a = mass * math.sin(pitch - frac) / math.sin(pitch)
    m_b = mass * math.sin(frac) / math.sin(pitch)
    return [(theta_a % (2 * math.pi), m_a), ((theta_a + pitch) % (2 * math.pi), m_b)]


__all__ = ["Weight", "with_weights", "plane_label", "split_onto_positions", "PLANE_TOLERANCE"]
