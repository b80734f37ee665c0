"""Unbalance as a rigid rotor has it: a static part plus a couple, or one unbalance in each of two planes.

Conventions (docs/balancing.md)
-------------------------------
An unbalance is a complex number in the shaft frame, U = |U| e^{jβ} [kg m], β measured from the keyphasor
mark *in the direction of rotation* (the package's unbalance angle, :mod:`amb_validate.metrics.phase`); a
mass m [kg] at radius r [m] and angle θ is U = m r e^{jθ}.  Axial positions z [m] are measured from the
centre of mass, positive towards the right bearing (left planes at z = −L, right at z = +L, as in
:mod:`amb_validate.model.rotor`).  Unbalances U_i in the planes z_i have

    static part  S = Σ U_i            [kg m]   (= m_r e_r e^{jβ}; a mass at the centre of mass)
    couple       C = Σ z_i U_i        [kg m²]  (the first moment about the centre of mass)

and exert, spinning at φ(t), the generalised force (q = [x_o, y_o, θx, θy], x = Re(F̂ e^{jφ}))

    F̂ = ω² [S, −j S, j C, C]:   F_x + j F_y = ω² S e^{jφ},   M_y − j M_x = ω² C e^{jφ}.

Any set of unbalances is, for the rigid rotor, the same as its (S, C); a pair of planes z_1 ≠ z_2 holds it
exactly:  U_1 = (z_2 S − C)/(z_2 − z_1),  U_2 = (C − z_1 S)/(z_2 − z_1).  The parameter file carries S as
``unbalance_eccentricity`` e_r = |S|/m_r with ``unbalance_phase`` β, and C as ``unbalance_couple`` |C| with
``unbalance_couple_phase`` γ (:class:`~amb_validate.model.params.RotorParams`); eq. 15 of the paper is
C = 0.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np

from amb_validate.errors import ParameterError


@dataclass(frozen=True)
class Unbalance:
    """The unbalance of a rigid rotor: static part ``static`` S [kg m] and couple ``couple`` C [kg m²],
    complex in the shaft frame (module docstring)."""

    static: complex = 0j
    couple: complex = 0j

    # --- construction -------------------------------------------------------------------------------

    @classmethod
    def of(cls, rotor) -> "Unbalance":
        """The unbalance a :class:`~amb_validate.model.params.RotorParams` describes."""
        s = rotor.mass * rotor.unbalance_eccentricity * cmath.exp(1j * rotor.unbalance_phase)
        c = rotor.unbalance_couple * cmath.exp(1j * rotor.unbalance_couple_phase) if rotor.unbalance_couple else 0j
        return cls(complex(s), complex(c))

    @classmethod
    def from_planes(cls, planes) -> "Unbalance":
        """The (S, C) of unbalances ``planes``: an iterable of (z [m], U [kg m], complex)."""
        s, c = 0j, 0j
        for z, u in planes:
            s += complex(u)
            c += float(z) * complex(u)
        return cls(s, c)

    @classmethod
    def from_mass(cls, mass: float, radius: float, angle: float, z: float = 0.0) -> "Unbalance":
        """A point mass ``mass`` [kg] at ``radius`` [m], ``angle`` [rad] from the keyphasor mark in the direction
        of rotation, in the plane ``z`` [m]: S = m r e^{jθ}, C = z S."""
        u = mass_unbalance(mass, radius, angle)
        return cls(u, float(z) * u)

    # --- arithmetic ---------------------------------------------------------------------------------

    def __add__(self, other: "Unbalance") -> "Unbalance":
        return Unbalance(self.static + other.static, self.couple + other.couple)

    def __sub__(self, other: "Unbalance") -> "Unbalance":
        return Unbalance(self.static - other.static, self.couple - other.couple)

    def __neg__(self) -> "Unbalance":
        return Unbalance(-self.static, -self.couple)

    def scaled(self, factor: float) -> "Unbalance":
        return Unbalance(factor * self.static, factor * self.couple)

    @property
    def vector(self) -> np.ndarray:
        """(Re S, Im S, Re C, Im C) [kg m, kg m, kg m², kg m²]: the real vector identification estimates."""
        return np.array([self.static.real, self.static.imag, self.couple.real, self.couple.imag])

    @classmethod
    def from_vector(cls, v) -> "Unbalance":
        v = np.asarray(v, dtype=float)
        return cls(complex(v[0], v[1]), complex(v[2], v[3]) if v.size > 2 else 0j)

    # --- views --------------------------------------------------------------------------------------

    def in_planes(self, z1: float, z2: float) -> tuple[complex, complex]:
        """The two unbalances U_1 in plane ``z1`` and U_2 in plane ``z2`` [kg m] that are this (S, C) exactly."""
        z1, z2 = float(z1), float(z2)
        if not abs(z2 - z1) > 0:
            raise ParameterError(f"planes z = {1e3 * z1:g} mm and {1e3 * z2:g} mm coincide: two planes must be apart")
        return (z2 * self.static - self.couple) / (z2 - z1), (self.couple - z1 * self.static) / (z2 - z1)

    def force_phasor(self, omega: float) -> np.ndarray:
        """F̂ (4,) complex [N, N, N m, N m]: the generalised unbalance force at ``omega`` [rad/s] (module docstring)."""
        s, c = self.static, self.couple
        return omega**2 * np.array([s, -1j * s, 1j * c, c])

    def rotor_changes(self, mass: float) -> dict:
        """``Params.replace`` keywords that give a rotor of mass ``mass`` [kg] this unbalance."""
        return {"rotor__unbalance_eccentricity": abs(self.static) / mass,
                "rotor__unbalance_phase": _angle(self.static),
                "rotor__unbalance_couple": abs(self.couple),
                "rotor__unbalance_couple_phase": _angle(self.couple)}

    def applied_to(self, params, **kwargs):
        """``params`` with this unbalance in place of its own (``kwargs`` go to ``Params.replace``)."""
        return params.replace(**self.rotor_changes(params.rotor.mass), **kwargs)

    def __repr__(self) -> str:
        return (f"Unbalance(static={abs(self.static) * 1e6:.5g} g mm at {math.degrees(_angle(self.static)):.2f} deg, "
                f"couple={abs(self.couple) * 1e9:.5g} g mm^2 at {math.degrees(_angle(self.couple)):.2f} deg)")


def _angle(u: complex) -> float:
    """arg u in [0, 2π) (0 for u = 0)."""
    if u == 0:
        return 0.0
    return math.atan2(u.imag, u.real) % (2.0 * math.pi)


def mass_unbalance(mass: float, radius: float, angle: float) -> complex:
    """U = m r e^{jθ} [kg m] of a mass ``mass`` [kg] at ``radius`` [m], ``angle`` [rad] from the keyphasor mark
    in the direction of rotation."""
    return complex(mass * radius * cmath.exp(1j * angle))


def mass_at_radius(u: complex, radius: float) -> tuple[float, float]:
    """(mass [kg], angle [rad] in [0, 2π)) of the mass at ``radius`` [m] that is the unbalance ``u`` [kg m]."""
    if not radius > 0:
        raise ParameterError(f"a correction radius must be positive, got {radius!r} m")
    return abs(u) / radius, _angle(u)


__all__ = ["Unbalance", "mass_unbalance", "mass_at_radius"]
