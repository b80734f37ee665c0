"""The model-based route: the unbalance identified from the reference run alone and the model's influence
coefficients give the correction, with no trial run.

    G (n×4)      the model's 1X response per unit (Re S, Im S, Re C, Im C) at the reference's probes and speed
                 (:func:`amb_validate.stability.forced.influence_matrix`: the linear loop, pinned blocks as added
                 mass, ``pid_nonlinear`` linearised at its gravity-loaded operating point)
    a_p = G_0 + z_p G_2      the model's influence coefficient of a correction in plane z_p (n,) [m per kg m]
    W = −(Aᴴ A)⁻¹ Aᴴ G v      the correction cancelling the identified unbalance's response v = (S, C) (least squares
                              over the probes and speeds, every one alike, as the measured route)

W is linear in v, so its covariance is M cov(v) Mᵀ (M the real 2P×4 map).  With two planes and the couple
identified, A W = −G v exactly and W is the two-plane form of −(S, C) (:meth:`Unbalance.in_planes`); with one
plane at the centre of mass W = −S.  The same A is what a trial run would measure: comparing it with the measured
influence coefficients is a validation of the model that does not depend on the unknown unbalance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from amb_validate.model.unbalance import Unbalance


@dataclass
class ModelFit:
    """What the model route found.

    Attributes
    ----------
    planes : (P,) z [m];  influence : (n, P) complex model influence coefficients [m per kg m]
    unit_response : (n, 4) complex G [m per unit of (Re S, Im S, Re C, Im C)]
    unbalance : the identified Unbalance;  unbalance_cov : (4, 4) [SI]
    correction : (P,) complex W [kg m];  correction_cov : (2P, 2P)
    predicted : (n,) complex G v, the model's 1X of the identified unbalance [m]
    residual : (n,) complex R_0 + A W, the measured reference with the model's effect of the correction [m]
    remaining : Unbalance left after the correction (what the planes cannot remove, e.g. a couple with one plane)
    method : how the influence coefficients were computed;  couple_estimated : the couple was identified
    identification : the :class:`~amb_validate.ident.Identification` behind it
    kp_std, kp_bound : the keyphasor's random std and systematic bound in the identified phase [rad] (the filter's
        covariance holds neither; added to the angle intervals as identify adds them to its phase interval)
    """

    planes: np.ndarray
    influence: np.ndarray
    unit_response: np.ndarray
    unbalance: Unbalance
    unbalance_cov: np.ndarray
    correction: np.ndarray
    correction_cov: np.ndarray
    predicted: np.ndarray
    residual: np.ndarray
    remaining: Unbalance
    method: str
    couple_estimated: bool
    identification: object
    kp_std: float = 0.0
    kp_bound: float = 0.0


def model_unit_response(params, speeds_rpm, channel_index, *, blocks: bool) -> tuple[np.ndarray, str]:
    """((s·m, 4) complex G stacked speed by speed, method) of the model at the given speeds and channels."""
    from amb_validate.stability.forced import influence_matrix

    reading = "pinned" if blocks else "none"
    rows = [influence_matrix(params, rpm * math.pi / 30.0, blocks=reading)[np.asarray(channel_index)]
            for rpm in speeds_rpm]
    law = params.options.amb_force_law
    how = "the linear loop" + (" linearised at its gravity-loaded operating point" if law == "pid_nonlinear" else "")
    how += ", blocks pinned as added mass" if blocks else ", no blocks"
    return np.vstack(rows), f"{law}: {how}"


def plane_influence(unit: np.ndarray, planes) -> np.ndarray:
    """(n, P): the influence coefficient a_p = G_0 + z_p G_2 of each plane (complex linear in U: G_1 = j G_0)."""
    return np.column_stack([unit[:, 0] + z * unit[:, 2] for z in planes])


def correction_map(a: np.ndarray, unit: np.ndarray, std: np.ndarray | None = None) -> np.ndarray:
    """M (2P, 4): (Re W_1, Im W_1, ...) = M v for v = (Re S, Im S, Re C, Im C), least squares (``std``: weights,
    default every probe alike)."""
    from amb_validate.balance.influence import weighted_correction

    cols = []
    for k in range(4):
        e = np.zeros(4)
        e[k] = 1.0
        w = weighted_correction(a, unit @ e, np.ones(a.shape[0]) if std is None else std)
        col = np.empty(2 * w.size)
        col[0::2], col[1::2] = w.real, w.imag
        cols.append(col)
    return np.column_stack(cols)


def model_correction(identification, params, *, speeds_rpm, channel_index, planes, reference: np.ndarray,
                     std: np.ndarray, blocks: bool) -> ModelFit:
    """The model route's correction (module docstring).

    Parameters
    ----------
    identification : Identification of the reference run (its unbalance and covariance)
    params : the model the identification ran on;  speeds_rpm, channel_index : of the reference's 1X vectors
    planes : correction planes z [m];  reference : (n,) measured 1X [m];  std : (n,) their std [m] (not a weight:
        the least squares takes every probe alike)
    blocks : the rig has blocks (pinned: added mass)
    """
    unb, cov4 = identification.unbalance()
    unit, method = model_unit_response(params, speeds_rpm, channel_index, blocks=blocks)
    a = plane_influence(unit, planes)
    m = correction_map(a, unit)
    v = unb.vector
    w_real = m @ v
    w = w_real[0::2] + 1j * w_real[1::2]
    cov_w = m @ cov4 @ m.T
    remaining = unb + Unbalance.from_planes(zip(planes, w))
    couple = "couple_cos" in identification.parameter_names
    kp = identification.estimates["unbalance_phase"].parts or {}
    return ModelFit(planes=np.asarray(planes, float), influence=a, unit_response=unit, unbalance=unb,
                    unbalance_cov=cov4, correction=w, correction_cov=cov_w, predicted=unit @ v,
                    residual=reference + a @ w, remaining=remaining, method=method, couple_estimated=couple,
                    identification=identification, kp_std=float(kp.get("timing_std", 0.0)),
                    kp_bound=float(kp.get("timing_bound", 0.0)))


def compare_influence(model: np.ndarray, measured: np.ndarray, measured_std: np.ndarray, labels, planes) -> dict:
    """The model's influence coefficients against the measured ones (a validation quantity independent of the
    unknown unbalance): per entry the magnitude ratio, the phase difference and the distance in measured
    standard deviations; overall ‖A_model − A_measured‖ / ‖A_measured‖."""
    from amb_validate.balance.weights import plane_label
    from amb_validate.metrics.phase import wrap_difference

    rows = []
    for p, z in enumerate(planes):
        for i, label in enumerate(labels):
            am, ae, s = model[i, p], measured[i, p], measured_std[i, p]
            rows.append({"plane": float(z), "plane_label": plane_label(z), "probe": label,
                         "measured_m_per_kg_m": abs(ae), "model_m_per_kg_m": abs(am),
                         "magnitude_ratio": abs(am) / abs(ae) if abs(ae) > 0 else math.nan,
                         "phase_difference_deg": math.degrees(wrap_difference(math.atan2(am.imag, am.real)
                                                                              - math.atan2(ae.imag, ae.real))),
                         "distance_in_std": abs(am - ae) / (math.sqrt(2.0) * s) if s > 0 else math.nan})
    rel = float(np.linalg.norm(model - measured) / np.linalg.norm(measured)) if np.linalg.norm(measured) > 0 else math.nan
    return {"relative_difference": rel, "entries": rows}


__all__ = ["ModelFit", "model_unit_response", "plane_influence", "correction_map", "model_correction",
           "compare_influence"]
