""":class:`BalanceResult`: what :func:`amb_validate.balance.balance` returns — corrections with intervals, the
influence coefficients (measured and the model's), the predicted residual vibration, ISO 21940-11."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from amb_validate._json import json_safe
from amb_validate.balance.weights import plane_label

SCHEMA = "amb_validate.balance/1"
#: two-sided 95 % normal quantile
Z95 = 1.959963984540054


def correction_rows(planes, correction, cov, radius: float, route: str, *, kp_std: float = 0.0,
                    kp_bound: float = 0.0, holes: tuple[int, float] | None = None) -> list[dict]:
    """The JSON rows of a correction: per plane the mass at ``radius`` [m], its angle from the keyphasor mark in
    the direction of rotation [deg, 0–360), 95 % intervals (mass from the covariance; angle from it and the
    keyphasor's timing as :func:`amb_validate.metrics.phase.phase_interval` does: half width z·sqrt(σ² + σ_kp²) +
    b_kp, with ``kp_std``, ``kp_bound`` [rad] where the covariance does not hold them) and, with ``holes`` =
    (N, first angle [rad]), the split onto two of N equally spaced positions."""
    from amb_validate.balance.weights import split_onto_positions
    from amb_validate.model.unbalance import mass_at_radius

    rows = []
    for p, z in enumerate(planes):
        u = complex(correction[p])
        c = np.asarray(cov)[2 * p:2 * p + 2, 2 * p:2 * p + 2]
        mass, angle = mass_at_radius(u, radius)
        mag = abs(u)
        g = np.array([u.real, u.imag]) / max(mag, 1e-300)
        h = np.array([-u.imag, u.real]) / max(mag**2, 1e-300)
        u_std = float(math.sqrt(max(g @ c @ g, 0.0)))
        a_std = float(math.sqrt(max(h @ c @ h, 0.0)))
        half = Z95 * math.hypot(a_std, kp_std) + kp_bound
        deg = math.degrees(angle)
        row = {"plane": float(z), "plane_label": plane_label(z), "route": route,
               "mass_kg": mass, "radius_m": float(radius), "angle_deg": deg,
               "unbalance_kg_m": mag, "unbalance_std_kg_m": u_std,
               "mass_std_kg": u_std / radius, "mass_interval_kg": [max(mass - Z95 * u_std / radius, 0.0),
                                                                  mass + Z95 * u_std / radius],
               "angle_std_deg": math.degrees(a_std),
               "angle_interval_deg": [deg - math.degrees(half), deg + math.degrees(half)],
               "angle_keyphasor_random_deg": math.degrees(kp_std), "angle_systematic_deg": math.degrees(kp_bound)}
        if holes is not None:
            n, first = holes
            row["split"] = [{"angle_deg": math.degrees(a), "mass_kg": m,
                             "position": int(round(((a - first) % (2 * math.pi)) / (2 * math.pi / n))) % n}
                            for a, m in split_onto_positions(mass, angle, n, first)]
        rows.append(row)
    return rows


@dataclass
class BalanceResult:
    """The result of a balancing run (:func:`amb_validate.balance.balance`).

    Attributes
    ----------
    corrections : the correction per plane, rows of :func:`correction_rows` (the measured route's when trial runs
        were given, else the model's)
    routes : {"influence": rows, "model": rows} of each route computed
    reference : :class:`~amb_validate.balance.vectors.OneX` of the reference run;  trials : [(OneX, Weight)]
    influence : :class:`~amb_validate.balance.influence.InfluenceFit` or None
    model : :class:`~amb_validate.balance.model_route.ModelFit` or None
    iso21940 : ISO 21940-11 figures before (``e_omega_mm_s``, ``grade_met``, planes) and after the correction
    comparison : the model's influence coefficients against the measured ones (None unless both)
    notes, warnings : what was decided and warned;  options : the settings;  provenance : inputs and versions
    """

    corrections: list
    routes: dict
    reference: object
    trials: list
    influence: object | None
    model: object | None
    iso21940: dict
    comparison: dict | None
    radius: float
    rotor_mass: float
    notes: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    options: dict = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)

    # ---- numbers ------------------------------------------------------------------------------

    @property
    def primary(self) -> str:
        """"influence" (measured influence coefficients) or "model"."""
        return "influence" if self.influence is not None else "model"

    def predicted_residual(self, route: str | None = None) -> np.ndarray:
        """(n,) complex 1X after the correction [m] (R_0 + A W of ``route``, default the primary)."""
        fit = self.influence if (route or self.primary) == "influence" else self.model
        return fit.residual

    def residual_fraction(self, route: str | None = None) -> np.ndarray:
        """(n,) |1X after| / |1X before| per probe and speed."""
        return np.abs(self.predicted_residual(route)) / np.abs(self.reference.flat)

    def to_dict(self) -> dict:
        ref = self.reference
        labels = ref.labels()
        doc = {
            "schema": SCHEMA,
            "corrections": self.corrections,
            "routes": self.routes,
            "primary_route": self.primary,
            "radius_m": self.radius,
            "reference": ref.to_dict(),
            "trials": [{"run": t.to_dict(), "weight": w.to_dict(),
                        "effect_over_noise": float(self.influence.trial_effect[k]) if self.influence is not None else None}
                       for k, (t, w) in enumerate(self.trials)],
            "predicted_residual": {route: _vectors(fit.residual, labels, ref.flat)
                                   for route, fit in (("influence", self.influence), ("model", self.model))
                                   if fit is not None},
            "iso21940": self.iso21940,
            "influence_coefficients": self._influence_dict(labels),
            "comparison_model_vs_measured": self.comparison,
            "notes": list(self.notes),
            "warnings": list(self.warnings),
            "options": self.options,
            "provenance": self.provenance,
        }
        if self.model is not None:
            ident = self.model.identification
            u = self.model.unbalance
            doc["identified_unbalance"] = {
                "static_kg_m": abs(u.static), "static_angle_deg": math.degrees(math.atan2(u.static.imag, u.static.real)) % 360,
                "couple_kg_m2": abs(u.couple) if self.model.couple_estimated else None,
                "couple_angle_deg": (math.degrees(math.atan2(u.couple.imag, u.couple.real)) % 360
                                     if self.model.couple_estimated else None),
                "covariance": self.model.unbalance_cov.tolist(),
                "remaining_after_correction": {"static_kg_m": abs(self.model.remaining.static),
                                               "couple_kg_m2": abs(self.model.remaining.couple)},
                "model_influence": self.model.method,
                "identification": ident.to_dict() if ident is not None else None}
        return json_safe(doc)

    def _influence_dict(self, labels) -> dict:
        out = {}
        for route, fit in (("measured", self.influence), ("model", self.model)):
            if fit is None:
                continue
            a = fit.influence
            entry = {"planes": [float(z) for z in fit.planes], "probes": labels,
                     "real_m_per_kg_m": a.real.tolist(), "imag_m_per_kg_m": a.imag.tolist(),
                     "magnitude_m_per_kg_m": np.abs(a).tolist()}
            if route == "measured":
                entry.update({"std_m_per_kg_m": fit.influence_std.tolist(), "condition_number": fit.condition,
                              "chi2_per_dof": fit.chi2_dof})
            else:
                entry["method"] = fit.method
            out[route] = entry
        return out

    def to_json(self, indent=1) -> str:
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    def to_dataset(self):
        """The vectors (reference, trials, predicted residual), influence coefficients (real and imaginary parts:
        netCDF has no complex numbers) and corrections as an xarray Dataset; everything else as JSON attrs."""
        import xarray as xr

        ref = self.reference
        labels = ref.labels()
        data = {"reference_real": ("probe", ref.flat.real, {"units": "m"}),
                "reference_imag": ("probe", ref.flat.imag, {"units": "m"}),
                "reference_std": ("probe", ref.flat_std, {"units": "m"})}
        coords = {"probe": labels}
        if self.trials:
            tr = np.array([t.flat for t, _ in self.trials])
            data["trial_real"] = (("trial", "probe"), tr.real, {"units": "m"})
            data["trial_imag"] = (("trial", "probe"), tr.imag, {"units": "m"})
            coords["trial"] = np.arange(1, len(self.trials) + 1)
        for route, fit in (("influence", self.influence), ("model", self.model)):
            if fit is None:
                continue
            data[f"residual_{route}_real"] = ("probe", fit.residual.real, {"units": "m"})
            data[f"residual_{route}_imag"] = ("probe", fit.residual.imag, {"units": "m"})
            dim = f"plane_{route}"
            coords[dim] = np.asarray(fit.planes, float)
            data[f"influence_{route}_real"] = (("probe", dim), fit.influence.real, {"units": "m/(kg m)"})
            data[f"influence_{route}_imag"] = (("probe", dim), fit.influence.imag, {"units": "m/(kg m)"})
            rows = self.routes[route]
            data[f"correction_{route}_mass"] = (dim, [r["mass_kg"] for r in rows], {"units": "kg"})
            data[f"correction_{route}_angle"] = (dim, [r["angle_deg"] for r in rows],
                                                 {"units": "deg", "long_name": "from the keyphasor mark in the direction of rotation"})
        ds = xr.Dataset(data, coords=coords)
        doc = self.to_dict()
        ds.attrs.update({"kind": "balance", "schema": SCHEMA, "source_file": str(ref.source),
                         "corrections": json.dumps(doc["corrections"]), "iso21940": json.dumps(doc["iso21940"]),
                         "document": json.dumps(doc)})
        return ds

    # ---- figures and files ----------------------------------------------------------------------

    def plot(self, **kwargs):
        """Polar plot of the reference, trial and predicted 1X vectors per probe, and of the corrections
        (:func:`amb_validate.plot.balance.plot_balance`)."""
        from amb_validate.plot.balance import plot_balance

        return plot_balance(self, **kwargs)

    def save(self, directory, *, provenance=None) -> dict:
        """Write ``balance.json``, ``balance.nc``, ``balance_polar.png``, ``balance.txt`` and a self-contained
        ``report.html`` as one folder (replaced as a whole, never holding an input); returns {name: path}."""
        from amb_validate.report.balance import save_balance

        if provenance is not None:
            self.provenance = provenance
        return save_balance(self, directory)

    # ---- text ---------------------------------------------------------------------------------

    def summary(self, warnings: bool = True) -> str:
        """The text report (grams, millimetres, degrees, µm, r/min at the display edge)."""
        from amb_validate.report.balance import summary_lines

        return "\n".join(summary_lines(self, warnings=warnings))

    def __repr__(self) -> str:
        parts = [f"{1e3 * r['mass_kg']:.4g} g at {1e3 * r['radius_m']:g} mm, {r['angle_deg']:.1f}° ({r['plane_label']})"
                 for r in self.corrections]
        iso = self.iso21940.get("before", {})
        e = iso.get("e_omega_mm_s")
        return (f"<BalanceResult {self.primary} route: {'; '.join(parts)}"
                + (f"; e·ω {e:.4g} mm/s ({iso.get('grade_met')})" if e is not None else "") + ">")

    def _repr_html_(self) -> str:
        from amb_validate.report.balance import summary_html

        return summary_html(self)


def _vectors(z, labels, before) -> dict:
    return {"probes": labels, "amplitude_m": np.abs(z).tolist(),
            "lag_deg": np.degrees(np.mod(-np.angle(z), 2 * math.pi)).tolist(),
            "fraction_of_reference": (np.abs(z) / np.abs(before)).tolist()}



__all__ = ["BalanceResult", "correction_rows", "SCHEMA"]
