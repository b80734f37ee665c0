"""The combination of ASME V&V 20: comparison error, validation uncertainty, verdict, and the
:class:`ValidationBudget` that holds one entry per quantity and channel.

    E = S − D,    u_val = √(u_num² + u_input² + u_D²),
    consistent   when |E| ≤ k u_val,
    model error  when |E| > k u_val: evidence of a model-form error of at least |E| − k u_val (the excess),
    not comparable when a side lacks the quantity (no peak in range, a phase below noise, ...).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from amb_validate.vv.labels import CALIBRATED, DEFAULT_K, DISPLAY, VALIDATED, VERDICTS  # noqa: F401 (re-exported)


def _finite(v) -> bool:
    return v is not None and isinstance(v, (int, float, np.floating)) and math.isfinite(float(v))


def validation_uncertainty(u_num, u_input, u_d) -> float | None:
    """u_val = √(u_num² + u_input² + u_D²) [unit of the quantity]; None when a term is unknown (None/NaN)."""
    terms = (u_num, u_input, u_d)
    if not all(_finite(t) for t in terms):
        return None
    return float(math.sqrt(sum(float(t) ** 2 for t in terms)))


def comparison_error(s, d, *, angle: bool = False) -> float | None:
    """E = S − D (simulated minus measured); an absolute phase's wrapped to (−π, π]; None when a side lacks it."""
    if not (_finite(s) and _finite(d)):
        return None
    e = float(s) - float(d)
    if angle:  # a difference of phases has no branch of its own (metrics/phase.py)
        from amb_validate.metrics.phase import wrap_difference

        e = float(wrap_difference(e))
    return e


def verdict(e, u_val, k: float = DEFAULT_K) -> tuple[str, float | None]:
    """(verdict, excess): ``consistent`` when |E| ≤ k u_val, ``model error`` with the excess |E| − k u_val,
    ``not comparable`` when E or u_val is unknown."""
    if not (_finite(e) and _finite(u_val)):
        return "not comparable", None
    bound = float(k) * float(u_val)
    if abs(float(e)) <= bound:
        return "consistent", None
    return "model error", abs(float(e)) - bound


@dataclass
class ValidationEntry:
    """One quantity on one channel: the comparison error, the three uncertainties and the verdict.

    Attributes
    ----------
    quantity, channel : str  e.g. ``"mean_position"``, ``"left.x"``
    unit : str  SI unit of S, D, E and every u (``m``, ``rad``, ``rad/s``, ``Hz``, ``1``)
    S, D, E : float or None  simulated, measured, E = S − D
    u_num, u_input, u_D, u_val : float or None  standard uncertainties; u_val = √(u_num² + u_input² + u_D²)
    k : float  coverage factor;  verdict : one of :data:`VERDICTS`;  excess : |E| − k u_val of a model error
    status : ``validated`` or ``calibrated, not validated`` (the unbalance was identified on this record)
    at : str  where it is read (``"14 300 r/min"``), or ""
    parts : dict  the terms behind u_num and u_D (``{"u_num": {...}, "u_D": {...}}``)
    indices : dict  first-order sensitivity indices of S over the uncertain inputs (``{input: S_i}``)
    dominant_input : str or None  the input with the largest index
    note : str  why not comparable, or a caveat
    """

    quantity: str
    channel: str
    unit: str
    S: float | None
    D: float | None
    E: float | None
    u_num: float | None
    u_input: float | None
    u_D: float | None
    u_val: float | None
    k: float
    verdict: str
    excess: float | None = None
    status: str = VALIDATED
    at: str = ""
    parts: dict = field(default_factory=dict)
    indices: dict = field(default_factory=dict)
    dominant_input: str | None = None
    note: str = ""

    @classmethod
    def build(cls, quantity: str, channel: str, unit: str, s, d, *, u_num, u_input, u_d, k: float = DEFAULT_K,
              angle: bool = False, **extra) -> "ValidationEntry":
        """The entry of one quantity: E, u_val and the verdict from S, D and the three terms."""
        e = comparison_error(s, d, angle=angle)
        u_val = validation_uncertainty(u_num, u_input, u_d)
        word, excess = verdict(e, u_val, k)
        note = extra.pop("note", "")
        if e is None and not note:
            note = ("the simulation lacks it" if _finite(d) else "the recording lacks it" if _finite(s)
                    else "neither side has it")
        return cls(quantity=quantity, channel=channel, unit=unit, S=_num(s), D=_num(d), E=e, u_num=_num(u_num),
                   u_input=_num(u_input), u_D=_num(u_d), u_val=u_val, k=float(k), verdict=word, excess=excess,
                   note=note, **extra)

    @property
    def normalised(self) -> float | None:
        """E / u_val (None when not comparable or u_val = 0)."""
        if not (_finite(self.E) and _finite(self.u_val)) or self.u_val == 0:
            return None
        return self.E / self.u_val

    def to_dict(self) -> dict:
        return {"quantity": self.quantity, "channel": self.channel, "unit": self.unit, "S": self.S, "D": self.D,
                "E": self.E, "u_num": self.u_num, "u_input": self.u_input, "u_D": self.u_D, "u_val": self.u_val,
                "k": self.k, "verdict": self.verdict, "excess": self.excess, "status": self.status, "at": self.at,
                "dominant_input": self.dominant_input, "indices": dict(self.indices), "parts": _plain(self.parts),
                "note": self.note}

    @classmethod
    def from_dict(cls, d: dict) -> "ValidationEntry":
        names = {f for f in cls.__dataclass_fields__}
        return cls(**{k: v for k, v in d.items() if k in names})


def _num(v):
    return float(v) if _finite(v) else None


def _plain(obj):
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj




@dataclass
class ValidationBudget:
    """The validation budget of one comparison (compare, runup or sensitivity): an entry per quantity and
    channel, the uncertain inputs it propagated, the ensemble's settings and sensitivity indices.

    ``to_list()`` is the ``validation`` list of the JSON outputs; ``to_dict()`` adds the inputs, settings
    and notes (the provenance's ``validation``).  ``table()``, ``plot()``, ``to_dataset()``, ``save()``.
    """

    entries: list
    inputs: list = field(default_factory=list)
    settings: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    #: wall time of the budget's parts [s] (``total``, ``u_num``, ``u_input``, ``u_D``): shown, not serialised
    costs: dict = field(default_factory=dict, repr=False)

    # -- views ---------------------------------------------------------------------------------------

    def counts(self) -> dict:
        out = {v: 0 for v in VERDICTS}
        for e in self.entries:
            out[e.verdict] += 1
        return out

    @property
    def model_errors(self) -> list:
        return [e for e in self.entries if e.verdict == "model error"]

    def entry(self, quantity: str, channel: str) -> ValidationEntry:
        for e in self.entries:
            if e.quantity == quantity and e.channel == channel:
                return e
        raise KeyError((quantity, channel))

    # -- serialisation -------------------------------------------------------------------------------

    def to_list(self) -> list:
        """The ``validation`` list of compare/runup/sensitivity JSON: one dict per entry."""
        return [e.to_dict() for e in self.entries]

    def to_dict(self) -> dict:
        return {"entries": self.to_list(), "inputs": _plain(self.inputs), "settings": _plain(self.settings),
                "notes": list(self.notes), "counts": self.counts()}

    def to_json(self, indent=1) -> str:
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    @classmethod
    def from_dict(cls, d: dict) -> "ValidationBudget":
        entries = d["entries"] if isinstance(d, dict) else d
        return cls(entries=[ValidationEntry.from_dict(e) for e in entries],
                   inputs=list(d.get("inputs") or []) if isinstance(d, dict) else [],
                   settings=dict(d.get("settings") or {}) if isinstance(d, dict) else {},
                   notes=list(d.get("notes") or []) if isinstance(d, dict) else [])

    def to_dataset(self):
        """One row per entry (dimension ``entry``): S, D, E, the u terms, k and the verdict; attrs hold the
        inputs and settings as JSON."""
        import xarray as xr

        n = len(self.entries)
        cols = {name: ("entry", np.array([np.nan if getattr(e, name) is None else getattr(e, name) for e in self.entries],
                                         dtype=float)) for name in ("S", "D", "E", "u_num", "u_input", "u_D", "u_val", "k")}
        for name in ("quantity", "channel", "unit", "verdict", "status", "at", "note"):
            cols[name] = ("entry", np.array([str(getattr(e, name) or "") for e in self.entries], dtype=str))
        ds = xr.Dataset(cols, coords={"entry": np.arange(n)})
        ds.attrs.update(inputs=json.dumps(_plain(self.inputs)), settings=json.dumps(_plain(self.settings)),
                        schema="amb_validate.validation/1")
        return ds

    def save(self, path) -> "object":
        """Write :meth:`to_json` atomically to ``path`` (``validation.json``); returns the path."""
        from amb_validate._atomic import write_atomic

        return write_atomic(path, self.to_json())

    # -- display -------------------------------------------------------------------------------------

    def table(self) -> str:
        """The validation table the commands print (display units: µm, deg, r/min)."""
        k = self.entries[0].k if self.entries else self.settings.get("k", DEFAULT_K)
        head = (f"{'quantity':<28} {'channel':<8} {'unit':>5} {'S':>9} {'D':>9} {'E':>9} {'u_num':>8} {'u_input':>8} "
                f"{'u_D':>8} {'u_val':>8}  verdict")
        lines = [f"validation (ASME V&V 20): E = S - D, u_val = sqrt(u_num^2 + u_input^2 + u_D^2), "
                 f"consistent when |E| <= {k:g} u_val", head, "-" * len(head)]

        def f(v, scale, fmt="9.4g"):
            return "-" if v is None else format(v * scale, fmt)

        for e in self.entries:
            scale, label = DISPLAY.get(e.unit, (1.0, e.unit))
            name = e.quantity + (f" @{e.at}" if e.at else "")
            word = e.verdict + (f" (+{e.excess * scale:.3g} {label})".replace(" )", ")") if e.excess else "")
            if e.status != VALIDATED:
                word += f" [{e.status}]"
            lines.append(f"{name:<28} {e.channel:<8} {label:>5} {f(e.S, scale)} {f(e.D, scale)} {f(e.E, scale)} "
                         f"{f(e.u_num, scale, '8.2g')} {f(e.u_input, scale, '8.2g')} {f(e.u_D, scale, '8.2g')} "
                         f"{f(e.u_val, scale, '8.2g')}  {word}")
        c = self.counts()
        lines.append(f"{c['consistent']} consistent, {c['model error']} model error, {c['not comparable']} not comparable"
                     + (f"; {self.settings.get('members')} members ({self.settings.get('engine')})"
                        if self.settings.get("members") else "")
                     + (f", {self.costs['total']:.3g} s" if self.costs.get("total") else ""))
        dominant = self.dominant_inputs()
        if dominant:
            lines.append("dominant inputs (first-order index of u_input): " + "; ".join(
                f"{name} in {n} entr{'y' if n == 1 else 'ies'}" for name, n in dominant))
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)

    def dominant_inputs(self) -> list:
        """(input, number of entries it dominates), most frequent first."""
        counts: dict = {}
        for e in self.entries:
            if e.dominant_input:
                counts[e.dominant_input] = counts.get(e.dominant_input, 0) + 1
        return sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))

    def plot(self, **kwargs):
        """E with ±k u_val bars per quantity and channel, normalised by u_val, with the dominant inputs
        (:func:`amb_validate.plot.validation.plot_validation`)."""
        from amb_validate.plot.validation import plot_validation

        return plot_validation(self, **kwargs)

    def __repr__(self) -> str:
        c = self.counts()
        return (f"<ValidationBudget {len(self.entries)} entries: {c['consistent']} consistent, {c['model error']} "
                f"model error, {c['not comparable']} not comparable>")

    def _repr_html_(self) -> str:
        from amb_validate.report.validation import budget_html

        return budget_html(self)


__all__ = ["ValidationEntry", "ValidationBudget", "validation_uncertainty", "comparison_error", "verdict",
           "DEFAULT_K", "VERDICTS", "VALIDATED", "CALIBRATED", "DISPLAY"]
