"""The validation budget in the HTML reports (compare, runup, sensitivity) and in notebooks: the figure, the
table of entries with their terms and verdicts, the uncertain inputs with where each came from."""

from __future__ import annotations

import base64
import math

from amb_validate.report._markup import _e, _table

_EXPLAIN = ("E = S − D is the simulated minus the measured value; u_val = √(u_num² + u_input² + u_D²) combines the "
            "numerics (the run repeated at a 10× tighter tolerance and a longer run-in), the uncertain inputs (a "
            "Latin-hypercube ensemble over the [uncertainty] entries below) and the measurement (noise and converter "
            "step, keyphasor timing, probe calibration, the window's spread). |E| ≤ k·u_val: consistent; beyond, "
            "evidence of a model error of at least |E| − k·u_val. Only quantities the unknown unbalance does not decide "
            "are validated unless the unbalance is known (docs/validation.md).")


def _fmt(v, scale) -> str:
    return "–" if v is None or not math.isfinite(v) else f"{v * scale:.4g}"


def entry_rows(budget) -> tuple[list, list]:
    """(header, rows) of the entries in display units."""
    from amb_validate.vv.labels import DISPLAY, VALIDATED

    head = ["quantity", "channel", "unit", "S", "D", "E", "u_num", "u_input", "u_D", "u_val", "verdict",
            "dominant input"]
    rows = []
    for e in budget.entries:
        scale, label = DISPLAY.get(e.unit, (1.0, e.unit))
        word = e.verdict + (f" (+{e.excess * scale:.3g})" if e.excess else "")
        if e.status != VALIDATED:
            word += f" [{e.status}]"
        name = e.quantity + (f" @{e.at}" if e.at else "")
        rows.append([name, e.channel, label, *(_fmt(getattr(e, k), scale) for k in ("S", "D", "E", "u_num", "u_input",
                                                                                    "u_D", "u_val")),
                     word + (f" — {e.note}" if e.note else ""), e.dominant_input or ""])
    return head, rows


def input_rows(budget) -> tuple[list, list]:
    head = ["input", "distribution", "size", "standard uncertainty", "propagated", "source", "reason"]
    rows = []
    for i in budget.inputs:
        size = i.get("std", i.get("half_width"))
        size_text = f"{100 * size:g} %" if i.get("relative") else f"{size:g} (SI)"
        su = i.get("standard_uncertainty")
        rows.append([i["name"], i["distribution"], size_text, "–" if su is None else f"{su:.3g}", i.get("propagated", ""),
                     i.get("source", ""), i.get("reason", "")])
    return head, rows


def budget_html(budget, png: bytes | None = None) -> str:
    """The budget's HTML: explanation, the figure (``png``), the entries, the inputs, the notes."""
    c = budget.counts()
    s = budget.settings or {}
    parts = [f"<p><b>{c['consistent']} consistent, {c['model error']} model error, {c['not comparable']} not "
             f"comparable</b> (k = {s.get('k', 2):g}; {s.get('members', 0)} members, {_e(s.get('engine', ''))}, "
             f"seed {s.get('seed', 0)})</p>", f"<p class='note'>{_e(_EXPLAIN)}</p>"]
    if png:
        data = base64.b64encode(png).decode("ascii")
        parts.append(f"<figure><img alt='validation' src='data:image/png;base64,{data}'><figcaption class='note'>"
                     "validation.png: E / u_val per quantity and channel with bars ±k (a bar covering 0 is consistent); "
                     "the inputs that dominate u_input beside</figcaption></figure>")
    parts.append(_table(*entry_rows(budget), left=3))
    if budget.inputs:
        parts += ["<h3>Uncertain inputs</h3>", _table(*input_rows(budget), left=7)]
    parts += [f"<p class='note'>{_e(n)}</p>" for n in budget.notes]
    return "".join(parts)


__all__ = ["budget_html", "entry_rows", "input_rows"]
