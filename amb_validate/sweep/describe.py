"""A sweep in words, from its Dataset: what it varies and how (the grid dims, the drawn variables and the
spec), and its title ("speed map: rpm 2000–30000 (40 values) × Monte-Carlo over rotor__block_half_span
(uniform 0.06–0.15), 64 draws") — the figure's, the report's and the command's (issue 26)."""

from __future__ import annotations

import json


def _spec(ds) -> dict:
    try:
        return json.loads(ds.attrs.get("spec") or "{}")
    except ValueError:
        return {}


def _values_text(values) -> str:
    """A grid's values in a few words: all of them when few, else the range and the count."""
    vals = list(values)

    def f(v):
        return format(v, ".6g") if isinstance(v, float) else str(v)

    if len(vals) <= 5 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
        return ", ".join(f(v) for v in vals)
    return f"{f(min(vals))}–{f(max(vals))} ({len(vals)} values)"


def _distribution_text(text: str) -> str:
    """``uniform:0.06:0.15`` as ``uniform 0.06–0.15``, ``normal:M:S`` as ``normal M ± S`` (σ), ``lognormal:M:S``
    as ``lognormal, median M, σ(ln) S``."""
    kind, _, rest = str(text).partition(":")
    a, _, b = rest.partition(":")
    return {"uniform": f"uniform {a}–{b}", "normal": f"normal {a} ± {b} (1σ)",
            "lognormal": f"lognormal, median {a}, σ of ln {b}"}.get(kind, str(text))


def varied_variables(ds) -> list[dict]:
    """What a sweep varies (from its Dataset: the grid dims, the drawn variables and the spec): per
    variable ``name``, ``kind`` ("grid" or "random") and ``values`` in words."""
    spec = _spec(ds)
    out = []
    for d in ds["done"].dims:
        if d != "draw":
            out.append({"name": d, "kind": "grid", "values": _values_text(ds[d].values.tolist())})
    random = spec.get("random") or {}
    drawn = [v for v in ds.data_vars if ds[v].dims == ("draw",) and v not in ("done", "worker")]
    for name in sorted(set(random) | set(drawn)):
        how = f"{ds.sizes.get('draw', 0)} draws, {spec.get('sampling', 'random')} sampling, seed {spec.get('seed', 0)}"
        out.append({"name": name, "kind": "random",
                    "values": (_distribution_text(random[name]) + "; " if name in random else "") + how})
    return out


def sweep_title(ds) -> str:
    """The sweep in a few words, naming what it varies: "Monte-Carlo over rotor__block_half_span (uniform
    0.06–0.15), 64 draws", "speed map: rpm 2000–30000 (40 values)", both joined by "×"."""
    parts = []
    for v in varied_variables(ds):
        if v["kind"] == "grid":
            parts.append(f"{'speed map' if v['name'] == 'rpm' else 'grid'}: {v['name']} {v['values']}")
    random = [v for v in varied_variables(ds) if v["kind"] == "random"]
    if random:
        spec = _spec(ds).get("random") or {}
        names = ", ".join(v["name"] + (f" ({_distribution_text(spec[v['name']])})" if v["name"] in spec else "")
                          for v in random)
        parts.append(f"Monte-Carlo over {names}, {ds.sizes.get('draw', 0)} draws")
    return " × ".join(parts) or "one point"


__all__ = ["varied_variables", "sweep_title"]
