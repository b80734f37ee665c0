"""Balance quality of rigid rotors, ISO 21940-11:2016 (formerly ISO 1940-1): e·ω, the grade met, and the
permissible residual unbalance per tolerance plane.

* Balance quality grade G: the product e_per·ω of the permissible specific unbalance and the maximum service
  angular speed, in mm/s, from the series G 0.4, 1, 2.5, 6.3, 16, 40, 100, 250, 630, 1600, 4000 (ratio 2.5).
* Permissible residual unbalance U_per = G·m/ω (m the rotor mass [kg], ω [rad/s]; with G in mm/s,
  U_per [g mm] = 1000 G m / ω).
* Tolerance planes: the bearing planes A, B (the standard's default reference planes).  U_per is allocated by
  the lever rule, U_per,A = U_per L_B/L, U_per,B = U_per L_A/L (L_A, L_B the distances of the centre of mass
  from A and B, L = L_A + L_B), each share kept within 30–70 % of U_per.
* A rotor's residual unbalance (static S, couple C; :mod:`amb_validate.model.unbalance`) is expressed in the two
  tolerance planes as U_A, U_B (exactly: two planes hold any S, C).  The grade met is the smallest G whose
  allocated U_per,A and U_per,B hold |U_A| and |U_B|; each plane's equivalent e·ω = ω |U_plane| / (m · share).
  The rotor's e·ω here is ω (|U_A| + |U_B|)/m, which is ω |S|/m (the static e·ω) when there is no couple.
"""

from __future__ import annotations

import math
import re

import numpy as np

from amb_validate.errors import InputError
from amb_validate.model.unbalance import Unbalance

#: the grades of ISO 21940-11, Table 1 [mm/s]
GRADES = (0.4, 1.0, 2.5, 6.3, 16.0, 40.0, 100.0, 250.0, 630.0, 1600.0, 4000.0)
#: the allocation of U_per to a tolerance plane is kept within these shares (ISO 21940-11, 7.2)
SHARE_LIMITS = (0.3, 0.7)


def grade_name(g: float) -> str:
    return f"G{g:g}"


def parse_grade(text) -> float:
    """``"G2.5"``, ``"G 6.3"`` or ``2.5`` -> 2.5 [mm/s]; InputError for anything not in the series."""
    m = re.fullmatch(r"\s*[Gg]?\s*([0-9]*\.?[0-9]+)\s*", str(text))
    value = float(m.group(1)) if m else math.nan
    for g in GRADES:
        if math.isclose(value, g, rel_tol=1e-9):
            return g
    raise InputError(f"--grade {text!r}: not a balance quality grade of ISO 21940-11; choose one of "
                     f"{', '.join(grade_name(g) for g in GRADES)}")


def permissible_unbalance(grade: float, mass: float, omega: float) -> float:
    """U_per = G m / ω [kg m] for a grade G [mm/s], rotor mass [kg] and the maximum service speed ω [rad/s]."""
    return grade * 1e-3 * mass / omega


def plane_shares(z_a: float, z_b: float) -> tuple[float, float]:
    """(share of A, share of B) of U_per by the lever rule, within :data:`SHARE_LIMITS` (planes z_a < 0 < z_b
    around the centre of mass; planes on one side of it get the limits' extreme, 30/70)."""
    la, lb = abs(z_a), abs(z_b)
    length = abs(z_b - z_a)
    share_a = lb / length if length > 0 else 0.5
    share_a = min(max(share_a, SHARE_LIMITS[0]), SHARE_LIMITS[1])
    return share_a, 1.0 - share_a


def smallest_grade(e_omega: float) -> float | None:
    """The smallest grade G >= ``e_omega`` [mm/s] (None beyond G4000)."""
    for g in GRADES:
        if e_omega <= g * (1 + 1e-12):
            return g
    return None


def quality(unbalance: Unbalance, *, mass: float, omega: float, planes: tuple[float, float],
            grade: float | None = None, label: str = "") -> dict:
    """ISO 21940-11 figures of a residual unbalance.

    Parameters
    ----------
    unbalance : static S [kg m] and couple C [kg m²]
    mass : rotor mass [kg];  omega : maximum service speed [rad/s]
    planes : tolerance planes (z_A, z_B) [m] (the bearing planes)
    grade : a grade to check [mm/s] (``--grade``), optional

    Returns
    -------
    dict: ``e_omega_mm_s`` (ω (|U_A| + |U_B|)/m), ``static_e_omega_mm_s`` (ω |S|/m), ``grade_met``, per plane
    ``planes`` [{plane, unbalance_kg_m, share, e_omega_mm_s, permissible_kg_m (with ``grade``), ok}], and with
    ``grade`` the requested grade, U_per and ``grade_ok``.
    """
    z_a, z_b = planes
    u_a, u_b = unbalance.in_planes(z_a, z_b)
    shares = plane_shares(z_a, z_b)
    total = abs(u_a) + abs(u_b)
    out = {"label": label, "speed_rpm": omega * 30.0 / math.pi, "rotor_mass_kg": mass,
           "e_omega_mm_s": 1e3 * omega * total / mass,
           "static_e_omega_mm_s": 1e3 * omega * abs(unbalance.static) / mass,
           "residual_unbalance_kg_m": total}
    plane_rows = []
    worst = 0.0
    for z, u, share in ((z_a, u_a, shares[0]), (z_b, u_b, shares[1])):
        e_plane = 1e3 * omega * abs(u) / (mass * share)
        worst = max(worst, e_plane)
        row = {"plane": z, "unbalance_kg_m": abs(u), "angle_deg": math.degrees(math.atan2(u.imag, u.real)) % 360.0,
               "share": share, "e_omega_mm_s": e_plane}
        if grade is not None:
            per = permissible_unbalance(grade, mass, omega) * share
            row["permissible_kg_m"] = per
            row["ok"] = bool(abs(u) <= per)
        plane_rows.append(row)
    met = smallest_grade(worst)
    out["grade_met"] = grade_name(met) if met is not None else None
    out["grade_met_mm_s"] = met
    out["planes"] = plane_rows
    if grade is not None:
        out["requested_grade"] = grade_name(grade)
        out["permissible_unbalance_kg_m"] = permissible_unbalance(grade, mass, omega)
        out["grade_ok"] = all(r["ok"] for r in plane_rows)
    return out


def residual_bound(correction_cov: np.ndarray, planes, *, probability: float = 0.95) -> Unbalance:
    """A residual unbalance whose plane magnitudes are the ``probability`` bound of the correction's error:
    the correction's covariance (2P, 2P) of (Re W, Im W) per plane moved to (S, C), each plane's bound
    sqrt(χ²₂(p) λ_max) along its own worst direction.  What is left after an exact application of a correction
    known only to its interval (used for the 'after correction' quality)."""
    from scipy.stats import chi2

    k = math.sqrt(float(chi2.ppf(probability, 2)))
    out = Unbalance()
    for i, z in enumerate(planes):
        block = correction_cov[2 * i:2 * i + 2, 2 * i:2 * i + 2]
        lam = float(np.max(np.linalg.eigvalsh(0.5 * (block + block.T))))
        out = out + Unbalance.from_planes([(z, k * math.sqrt(max(lam, 0.0)) + 0j)])
    return out


__all__ = ["GRADES", "SHARE_LIMITS", "grade_name", "parse_grade", "permissible_unbalance", "plane_shares",
           "smallest_grade", "quality", "residual_bound"]
