"""The Comparison result object and its JSON/netCDF round trip (NaN stored as None).
"""

from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass, field

import numpy as np
import xarray as xr

from amb_validate._json import json_safe
from amb_validate.compare.differences import _UNIT_SUFFIX
from amb_validate.errors import InputError
from amb_validate.metrics import nested_dict
from amb_validate.roles import ROLES


SCHEMA = "amb_validate.compare/1"


@dataclass
class Comparison:
    """Result of :func:`compare`.  Numbers are SI (m, rad) or dimensionless fractions; nested plain
    dicts ``{plane: {axis: value}}`` (per-plane metrics ``{plane: value}``), NaN stored as None.

    Attributes
    ----------
    metrics : dict
        ``{role: {name: nested}}``, role in ``measured, simulated, baseline_measured,
        baseline_simulated``; names ``ptp_m``, ``ptp_rev_mean_m``, ``ptp_rev_std_m``, ``ptp_rev_max_m``,
        ``ptp_rev_min_m``, ``smax_m``, ``mean_position_m``, ``amplitude_1x_m``, ``phase_1x_rad``,
        ``semi_major_m``, ``semi_minor_m``, ``tilt_rad``, ``whirl``, ``amplitude_2x_m``,
        ``amplitude_3x_m``, ``broadband_rms_m``.
    differences : dict or None
        Simulated relative to measured (names in the module docstring); None without a simulation.
    reductions : dict or None
        ``{"measured"|"simulated": {metric: nested}}`` fractions ``1 - with / without``.
    per_revolution : dict
        ``{role: {plane: {axis: [p-p of each revolution]}}}`` [m].
    tolerances, verdict : dict or None
        The limits asked for and ``{"passed": bool, "checks": [...]}``.
    options : dict
        How the records were aligned (window per role, revolutions, sample rate, resampling, band).
    sources : dict
        ``{role: source file}``.
    paper : dict
        :data:`PAPER_PTP_REDUCTION`.
    provenance : dict
        Filled by :meth:`save` / the CLI (package versions, files and their sha256, command line).
    aligned, padded, spectra : dict
        The aligned records (whole revolutions, common rate; ``padded`` with one more sample at each
        end, as the per-revolution metrics need) and their amplitude spectra, for the plots; not part
        of the JSON (empty after :meth:`from_json`).
    """

    metrics: dict
    differences: dict | None
    reductions: dict | None
    per_revolution: dict
    tolerances: dict | None
    options: dict
    sources: dict
    paper: dict
    verdict: dict | None = None
    provenance: dict = field(default_factory=dict)
    aligned: dict = field(default_factory=dict, repr=False)
    padded: dict = field(default_factory=dict, repr=False)
    spectra: dict = field(default_factory=dict, repr=False)
    #: ISO 14839-2 per role (:func:`amb_validate.stability.zones.clearance_evaluation`), when C_min is known
    iso14839_2: dict | None = None
    #: the ASME V&V 20 validation budget (:class:`amb_validate.vv.ValidationBudget`) of ``compare --sim``
    validation: object = field(default=None, repr=False)

    @property
    def passed(self) -> bool | None:
        """True / False when tolerances were given, None otherwise."""
        return None if self.verdict is None else bool(self.verdict["passed"])

    @property
    def roles(self) -> list:
        return [r for r in ROLES if r in self.metrics]

    # -- serialisation --------------------------------------------------------------------------

    def to_dict(self) -> dict:
        """Everything but the traces, as plain JSON-ready Python objects."""
        return copy.deepcopy({
            "schema": SCHEMA,
            "sources": self.sources,
            "options": self.options,
            "metrics": self.metrics,
            "differences": self.differences,
            "reductions": self.reductions,
            "per_revolution": self.per_revolution,
            "paper": self.paper,
            "tolerances": self.tolerances,
            "verdict": self.verdict,
            "provenance": self.provenance,
            **({"iso14839_2": self.iso14839_2} if self.iso14839_2 is not None else {}),
            "validation": None if self.validation is None else self.validation.to_list(),
        })

    def to_json(self, indent=1) -> str:
        """JSON text of :meth:`to_dict` (NaN as null, strict JSON)."""
        return json.dumps(_json_safe(self.to_dict()), indent=indent, allow_nan=False)

    @classmethod
    def from_dict(cls, d: dict) -> "Comparison":
        if d.get("schema") != SCHEMA:
            raise InputError(f"not a comparison of schema {SCHEMA!r} (schema = {d.get('schema')!r})")
        return cls(
            metrics=d["metrics"], differences=d["differences"], reductions=d["reductions"],
            per_revolution=d["per_revolution"], tolerances=d["tolerances"], options=d["options"],
            sources=d["sources"], paper=d["paper"], verdict=d["verdict"], provenance=d.get("provenance") or {},
            iso14839_2=d.get("iso14839_2"), validation=_budget(d),
        )

    @classmethod
    def from_json(cls, text: str) -> "Comparison":
        """Inverse of :meth:`to_json` (the traces and spectra are not stored, so trace, orbit and
        spectrum plots are unavailable on the result)."""
        try:
            d = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"comparison JSON is malformed: {exc}") from None
        return cls.from_dict(d)

    def to_dataset(self) -> xr.Dataset:
        """The numbers as one netCDF-safe Dataset.

        Variables ``<metric>(role, plane[, axis])``, ``diff_<name>(plane[, axis])``,
        ``reduction_<metric>(side, plane[, axis])``, ``ptp_per_revolution(role, plane, axis,
        revolution)``, ``spectrum_<role>(frequency_<role>, plane, axis)``; attrs ``verdict``,
        ``tolerances``, ``options``, ``sources``, ``paper``, ``provenance`` (JSON strings).
        """
        out = xr.Dataset()
        roles = self.roles
        for name in self.metrics[roles[0]]:
            if name == "whirl":
                continue
            arrays = [_from_nested(self.metrics[r][name]) for r in roles]
            out[name] = xr.concat(arrays, dim="role").assign_coords(role=roles)
        out["whirl"] = xr.concat([_from_nested(self.metrics[r]["whirl"]).astype(str) for r in roles],
                                 dim="role").assign_coords(role=roles)
        for name, nested in (self.differences or {}).items():
            out[f"diff_{name}"] = _from_nested(nested)
        if self.reductions:
            sides = list(self.reductions)
            for name in self.reductions[sides[0]]:
                arrays = [_from_nested(self.reductions[s][name]) for s in sides]
                out[f"reduction_{name}"] = xr.concat(arrays, dim="side").assign_coords(side=sides)
        out["ptp_per_revolution"] = xr.concat(
            [_from_nested(self.per_revolution[r]) for r in roles], dim="role").assign_coords(role=roles)
        out["ptp_per_revolution"].attrs["units"] = "m"
        for role, spec in self.spectra.items():
            out[f"spectrum_{role}"] = spec.rename(frequency=f"frequency_{role}")
        for key in ("verdict", "tolerances", "options", "sources", "paper", "provenance"):
            out.attrs[key] = json.dumps(_json_safe(getattr(self, key)))
        if self.validation is not None:
            out.attrs["validation"] = json.dumps(_json_safe(self.validation.to_list()))
        out.attrs["schema"] = SCHEMA
        return out

    # -- display and output ---------------------------------------------------------------------

    def __repr__(self) -> str:
        from amb_validate.report.text import summary_text

        return summary_text(self)

    def _repr_html_(self) -> str:
        from amb_validate.report.html import summary_html

        return summary_html(self)

    def table(self, channels=None) -> str:
        """The at-a-glance text table (µm, degrees, %) the CLI prints; ``channels`` (``"plane.axis"``)
        restricts its rows."""
        from amb_validate.report.text import format_table

        return format_table(self, channels)

    def plot(self) -> dict:
        """Figures ``{name: matplotlib Figure}``: ``traces``, ``orbits``, ``spectra`` (need the aligned
        records, i.e. not after :meth:`from_json`) and ``ptp_per_revolution``."""
        from amb_validate.plot.compare import comparison_figures

        return comparison_figures(self)

    def save(self, directory, *, provenance=None) -> dict:
        """Write ``comparison.json``, ``comparison.nc``, the PNG figures and a self-contained
        ``report.html`` into ``directory`` (created if missing), each atomically; never overwrites
        an input file.  Returns ``{name: path}``."""
        from amb_validate.report.html import save_report

        return save_report(self, directory, provenance=provenance)


def _budget(d: dict):
    """The validation budget of a comparison document (its ``validation`` list and the provenance's rest)."""
    if not d.get("validation"):
        return None
    from amb_validate.vv.budget import ValidationBudget

    rest = (d.get("provenance") or {}).get("validation") or {}
    return ValidationBudget.from_dict({**rest, "entries": d["validation"]})


def _to_nested(d: dict) -> dict:
    out = {}
    for name, da in d.items():
        key = name + _UNIT_SUFFIX.get(name, "")
        if "revolution" in da.dims:
            out[key] = {str(p): {str(a): [_plain(v) for v in da.sel(plane=p, axis=a).values]
                                 for a in da["axis"].values} for p in da["plane"].values}
        else:
            out[key] = nested_dict(da)
    return out


def _nest(da: xr.DataArray):
    return _to_nested({"value": da})["value"]


def _plain(v):
    v = v.item() if isinstance(v, np.generic) else v
    return None if isinstance(v, float) and math.isnan(v) else v


def _from_nested(obj) -> xr.DataArray:
    """Inverse of the nesting: {plane: {axis: v | [v...]}} or {plane: v} -> DataArray."""
    planes = list(obj)
    first = obj[planes[0]]
    if isinstance(first, dict):
        axes = list(first)
        if isinstance(first[axes[0]], list):
            data = [[[np.nan if v is None else v for v in obj[p][a]] for a in axes] for p in planes]
            return xr.DataArray(np.asarray(data, float), dims=("plane", "axis", "revolution"),
                                coords={"plane": planes, "axis": axes})
        data = [[_nan(obj[p][a]) for a in axes] for p in planes]
        return xr.DataArray(np.asarray(data), dims=("plane", "axis"), coords={"plane": planes, "axis": axes})
    return xr.DataArray(np.asarray([_nan(obj[p]) for p in planes]), dims=("plane",), coords={"plane": planes})


def _nan(v):
    return np.nan if v is None else v


_json_safe = json_safe  # the one NaN -> null helper (amb_validate/_json.py), under its old name
