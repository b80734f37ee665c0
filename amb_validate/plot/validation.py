"""The validation budget's figure: E with ±k·u_val per quantity and channel, normalised by u_val, and a
table of the inputs that dominate u_input (matplotlib imported inside the function, as the package does)."""

from __future__ import annotations

import math

from amb_validate.plot import figure

#: verdict -> colour of its marker and bar
COLOURS = {"consistent": "#2b8a3e", "model error": "#c92a2a"}


def _label(e) -> str:
    at = f" @{e.at}" if e.at else ""
    return f"{e.quantity}{at}  {e.channel}"


def plot_validation(budget, *, max_rows: int = 60):
    """E / u_val with bars ±k for every comparable entry (consistent: the bar covers 0), the not comparable
    entries counted below, and the dominant input of each quantity (its first-order index of u_input and
    u_input's share of u_val²) in a table beside.  Returns a :func:`amb_validate.plot.figure`."""
    import numpy as np

    rows = [e for e in budget.entries if e.verdict != "not comparable" and e.u_val is not None and e.u_val > 0]
    rows = rows[:max_rows]
    missing = [e for e in budget.entries if e.verdict == "not comparable"]
    k = budget.entries[0].k if budget.entries else 2.0
    height = max(3.2, 0.24 * len(rows) + 1.8)
    fig = figure(figsize=(12.0, height))
    ax = fig.add_axes([0.27, 1.1 / height, 0.33, 1 - 1.8 / height])
    y = np.arange(len(rows))[::-1]
    z = np.array([e.E / e.u_val for e in rows]) if rows else np.zeros(0)
    for yi, zi, e in zip(y, z, rows):
        colour = COLOURS[e.verdict]
        ax.errorbar([zi], [yi], xerr=[[k], [k]], fmt="o", color=colour, ms=4, capsize=2, lw=1.2)
    ax.axvline(0.0, color="k", lw=0.8)
    span = max(3.0 * k, float(np.max(np.abs(z))) + k if z.size else 3.0 * k)
    if span > 12.0 * k:  # a large model error: logarithmic beyond 3k, so the consistent bars stay readable
        ax.set_xscale("symlog", linthresh=3.0 * k, linscale=2.0)
    ax.axvspan(-k, k, color="#e9ecef", zorder=0)
    ax.set_xlim(-1.1 * span, 1.1 * span)
    ax.set_yticks(y)
    ax.set_yticklabels([_label(e) for e in rows], fontsize=7)
    ax.set_ylim(-0.7, len(rows) - 0.3)
    ax.set_xlabel(f"E / u_val  (bars: ±k, k = {k:g}; consistent when a bar covers 0)")
    counts = budget.counts()
    fig.text(0.01, 1 - 0.2 / height, f"Validation (ASME V&V 20): E = S − D against u_val = √(u_num² + u_input² + u_D²) — "
             f"{counts['consistent']} consistent, {counts['model error']} model error, {counts['not comparable']} not "
             "comparable", fontsize=10, va="top")
    if missing:
        names = sorted({e.quantity for e in missing})
        fig.text(0.01, 0.25 / height, "not comparable (a side lacks it): " + ", ".join(names), fontsize=7)
    tab = fig.add_axes([0.62, 1.1 / height, 0.37, 1 - 1.8 / height])
    tab.axis("off")
    table_rows = _dominant_rows(budget)
    if table_rows:
        t = tab.table(cellText=table_rows, colLabels=["quantity", "dominant input", "S_i", "u_in²/u_val²"],
                      loc="upper left", cellLoc="left")
        t.auto_set_font_size(False)
        t.set_fontsize(7)
        t.auto_set_column_width(list(range(4)))  # each column as wide as its longest text: nothing cut
        t.scale(1.0, 1.2)
    else:
        varied = (budget.settings or {}).get("varied_inputs")
        why = ("no uncertain model input varied" if not varied else
               f"too few members ({budget.settings.get('members')}) for the indices of {len(varied)} inputs")
        tab.text(0.0, 1.0, why, va="top", fontsize=8)
    tab.set_title("inputs that dominate u_input", fontsize=9, loc="left")
    return fig


def _dominant_rows(budget) -> list:
    """Per quantity (over its channels): the input dominating most entries, its mean index, u_input's share."""
    out = []
    seen = []
    for e in budget.entries:
        if e.quantity not in seen:
            seen.append(e.quantity)
    for name in seen:
        entries = [e for e in budget.entries if e.quantity == name and e.dominant_input]
        if not entries:
            continue
        votes: dict = {}
        for e in entries:
            votes[e.dominant_input] = votes.get(e.dominant_input, 0) + 1
        top = max(votes, key=lambda n: (votes[n], n))
        index = sum(e.indices.get(top, 0.0) for e in entries) / len(entries)
        shares = [e.u_input ** 2 / e.u_val ** 2 for e in entries if e.u_val and e.u_input is not None]
        share = sum(shares) / len(shares) if shares else math.nan
        out.append([name, top, f"{index:.2f}", f"{share:.2f}" if math.isfinite(share) else "-"])
    return out


__all__ = ["plot_validation"]
