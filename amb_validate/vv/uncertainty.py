"""Which uncertain inputs a run has: the documented defaults, the parameter file's and the rig file's
``[uncertainty]`` (parsed by :mod:`amb_validate.model.uncertainty`), and what the run itself knows (the
unbalance of a recording's own model, an unbalance identified on another recording).

Precedence: the defaults (``default_uncertainty.toml`` beside this module, each entry with its reason),
then the parameter file's entries, then the rig file's, each replacing entries of the same name; a file
with ``defaults = false`` drops the defaults.  Entries the run adds last (the unbalance) replace any.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

from amb_validate.model.uncertainty import UncertainInput, is_active, nominal_value, parse_uncertainty
from amb_validate.vv.quantities import UNBALANCE_INPUTS

DEFAULT_UNCERTAINTY_FILE = Path(str(resources.files("amb_validate.vv").joinpath("default_uncertainty.toml")))


@functools.cache
def default_inputs() -> tuple:
    """The documented default entries (``default_uncertainty.toml``), source ``"default"``."""
    from amb_validate.units import read_toml

    doc, _ = read_toml(DEFAULT_UNCERTAINTY_FILE, what="uncertainty defaults")
    _keep, entries = parse_uncertainty(doc["uncertainty"], str(DEFAULT_UNCERTAINTY_FILE))
    return tuple(replace(e, source="default") for e in entries)


def params_file_uncertainty(params) -> tuple[bool, tuple]:
    """(keep the defaults, entries) of the parameter file ``params`` came from ((True, ()) without one)."""
    from amb_validate.units import read_toml

    src = getattr(params, "source_file", "")
    if not src or src.startswith("<") or not Path(src).is_file():
        return True, ()
    doc, _ = read_toml(Path(src), what="parameter TOML file")
    if "uncertainty" not in doc:
        return True, ()
    return parse_uncertainty(doc["uncertainty"], src)


def rig_uncertainty(record) -> tuple[bool, tuple]:
    """(keep the defaults, entries) of the rig a record was calibrated with (its ``calibration`` attr)."""
    try:
        cal = json.loads(record.attrs.get("calibration") or "{}")
    except (TypeError, ValueError):
        return True, ()
    u = cal.get("uncertainty") or {}
    entries = []
    for e in u.get("entries") or []:
        size = e.get("std", e.get("half_width"))
        entries.append(UncertainInput(name=e["name"], distribution=e["distribution"], size=float(size),
                                      relative=bool(e.get("relative")), source=e.get("source") or "rig file",
                                      reason=e.get("reason") or ""))
    return bool(u.get("defaults", True)), tuple(entries)


@dataclass
class InputSet:
    """The uncertain inputs of one run: model inputs (propagated by the ensemble), measurement inputs (in
    u_D), the unbalance properties stated known, notes."""

    model: list
    measurement: list
    nominal: dict
    known: set
    inactive: list = field(default_factory=list)
    notes: list = field(default_factory=list)

    def probe_sensitivity(self) -> UncertainInput | None:
        return next((e for e in self.measurement if e.key == "probe_sensitivity"), None)

    def to_list(self) -> list:
        """The inputs as recorded in the provenance: entry, nominal value, standard uncertainty [SI]."""
        out = []
        for e in self.model:
            nominal = self.nominal[e.name]
            out.append({**e.to_dict(), "nominal": nominal, "standard_uncertainty": e.standard_uncertainty(nominal),
                        "propagated": "ensemble (u_input)"})
        for e in self.measurement:
            out.append({**e.to_dict(), "propagated": "measurement (u_D)"})
        for e in self.inactive:
            out.append({**e.to_dict(), "propagated": "not used by this run (the air_gap option selects the other reading)"})
        return out


def resolve_inputs(params, record=None, *, extra=()) -> InputSet:
    """The uncertain inputs of a run of ``params`` against ``record`` (module docstring); ``extra``:
    entries the run adds (an identified or the recording's own unbalance), last."""
    keep_p, from_params = params_file_uncertainty(params)
    keep_r, from_rig = rig_uncertainty(record) if record is not None else (True, ())
    merged: dict = {}
    if keep_p and keep_r:
        merged.update({e.name: e for e in default_inputs()})
    for entries in (from_params, from_rig, tuple(extra)):
        merged.update({e.name: e for e in entries})
    notes = []
    if not (keep_p and keep_r):
        notes.append("defaults = false: only the entries the files state are uncertain")
    model, measurement, inactive, nominal = [], [], [], {}
    for e in merged.values():
        if e.is_measurement:
            measurement.append(e)
        elif not is_active(params, e.name):
            inactive.append(e)
        else:
            nominal[e.name] = nominal_value(params, e.name)
            model.append(e)
    known = {prop for prop, name in UNBALANCE_INPUTS.items() if name in merged}
    return InputSet(model=model, measurement=measurement, nominal=nominal, known=known, inactive=inactive,
                    notes=notes)


def own_model_unbalance(record, params) -> tuple:
    """Exact unbalance entries when ``record`` says it was made with ``params``' very parameter file (synth's
    ``params_sha256``): its unbalance is then known, without uncertainty; else ()."""
    made_with = str(record.attrs.get("recorded_params_sha256") or "")
    if not made_with or made_with != getattr(params, "source_sha256", None):
        return ()
    src = f"the recording's own model ({Path(params.source_file).name}, sha256 {made_with[:12]})"
    reason = "the recording was made with this parameter file: its unbalance is the model's"
    return (UncertainInput("table2.unbalance_eccentricity", "normal", 0.0, source=src, reason=reason),
            UncertainInput("assumed.unbalance_phase", "normal", 0.0, source=src, reason=reason))


def identified_unbalance(identification, source: str) -> tuple:
    """Entries of an unbalance identified on *another* recording (:class:`amb_validate.ident.Identification`):
    normal with the identification's standard deviations (the phase's with its keyphasor timing)."""
    est = identification.estimates
    e_r, beta = est["unbalance_eccentricity"], est["unbalance_phase"]
    out = [UncertainInput("table2.unbalance_eccentricity", "normal", float(e_r.std or 0.0), source=source,
                          reason="identified (Kalman filter) on another recording of the same rotor")]
    if beta.value is not None and beta.interval is not None:
        half = 0.5 * (beta.interval[1] - beta.interval[0])
        out.append(UncertainInput("assumed.unbalance_phase", "normal", float(half / 1.959963984540054), source=source,
                                  reason="identified on another recording; its 95 % interval (with the keyphasor "
                                         "timing) / 1.96"))
    return tuple(out)


__all__ = ["InputSet", "resolve_inputs", "default_inputs", "own_model_unbalance", "identified_unbalance",
           "DEFAULT_UNCERTAINTY_FILE"]
