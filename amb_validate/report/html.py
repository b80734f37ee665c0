"""Self-contained HTML summary of a comparison (figures embedded as base64 PNG data URIs, inline CSS,
no external references) and :func:`save_report`, which writes it with the JSON, netCDF and PNG files."""

from __future__ import annotations

import base64
import html
import json
import os
from pathlib import Path

from amb_validate._report_folder import check_report_folder, report_folder
from amb_validate.report import provenance as _prov
from amb_validate.report._markup import _CSS, _e, _table  # noqa: F401 (re-exported: every report's markup)
from amb_validate.report.files import write_atomic, write_netcdf_atomic
from amb_validate.report.text import header_lines, metric_rows, reduction_rows

FILES = {"json": "comparison.json", "netcdf": "comparison.nc", "html": "report.html"}

def _verdict_html(cmp) -> str:
    if cmp.verdict is None:
        return '<p><span class="verdict none">no verdict: no tolerances given</span></p>'
    ok = cmp.verdict["passed"]
    banner = f'<p><span class="verdict {"pass" if ok else "fail"}">{"PASS" if ok else "FAIL"}</span></p>'
    rows = [[c["key"], c["description"], "n/a" if c["value"] is None else f"{c['value']:.4g}",
             f"{c['limit']:g}", c["channel"] or "", "ok" if c["passed"] else "EXCEEDED"]
            for c in cmp.verdict["checks"]]
    return banner + _table(["tolerance", "meaning", "worst value", "limit", "at", "result"], rows, left=2)


def synthetic_banner(synthetic: dict) -> str:
    """The header line of a report on synthetic recordings: ``{role: the file's synthetic property}``."""
    if not synthetic:
        return ""
    items = "".join(f"<li>{_e(role.replace('_', ' '))}: {_e(text[3:].lstrip(': ').strip())}</li>"
                    for role, text in synthetic.items())
    return ("<div class='verdict none'>Synthetic recording" + ("s" if len(synthetic) > 1 else "")
            + f", not a measurement:<ul>{items}</ul></div>")


def _provenance_html(prov: dict) -> str:
    rows = [["created (UTC)", prov.get("created_utc", "")]]
    git = prov.get("git")
    rows.append(["git commit", "unknown" if not git else git["commit"] + (" (modified tree)" if git["dirty"] else "")])
    rows += [[name, v or "not installed"] for name, v in (prov.get("versions") or {}).items()]
    rows.append(["platform", prov.get("platform", "")])
    files = [[role, e["path"], e["sha256"] or "unreadable"] for role, e in (prov.get("inputs") or {}).items() if e]
    for label in ("params_file", "rig_file"):
        e = prov.get(label)
        if e:
            files.append([label.replace("_", " "), e["path"], e["sha256"] or "unreadable"])
    out = _table(["item", "value"], rows, left=1)
    if files:
        out += "<h3>Input files</h3>" + _table(["role", "path", "sha256"], files, left=3)
    out += "<h3>Command line</h3><pre>" + _e(" ".join(prov.get("command_line") or [])) + "</pre>"
    out += "<h3>Options</h3><pre>" + _e(json.dumps(prov.get("options") or {}, indent=1)) + "</pre>"
    return out


def render_html(cmp, images: dict, provenance: dict | None = None) -> str:
    """The HTML text.  ``images`` = ``{name: png bytes}`` (embedded as data URIs)."""
    prov = provenance if provenance is not None else cmp.provenance
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<title>amb_validate comparison</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>amb_validate: measured vs simulated</h1>",
        synthetic_banner(cmp.options.get("synthetic") or {}),
        _verdict_html(cmp),
        "<h2>Records and alignment</h2><pre>" + _e("\n".join(header_lines(cmp))) + "</pre>",
        "<h2>Metrics</h2>",
        "<p class='note'>Differences are simulated relative to measured: relative errors sim/meas - 1, "
        "phase and tilt errors sim - meas (wrapped), positions sim - meas.</p>",
        _table(*metric_rows(cmp)),
    ]
    if cmp.reductions:
        parts += ["<h2>Reduction with assault blocks (1 - with / without)</h2>", _table(*reduction_rows(cmp)),
                  f"<p class='note'>Paper values quoted from {_e(cmp.paper['reference'])}: "
                  f"{_e(cmp.paper['quote_measured'])}; {_e(cmp.paper['quote_simulated'])}.</p>"]
    if getattr(cmp, "validation", None) is not None:
        from amb_validate.report.validation import budget_html

        parts += ["<h2>Validation (ASME V&V 20)</h2>", budget_html(cmp.validation, images.get("validation"))]
    if cmp.iso14839_2:
        from amb_validate.report.text import iso14839_2_lines, iso14839_2_rows

        parts += ["<h2>ISO 14839-2: displacement against the touchdown clearance</h2>",
                  f"<p class='note'>{_e(iso14839_2_lines(cmp)[1])}. D_max: largest distance from the bearing "
                  "centre; S_max: from the mean position (docs/stability.md).</p>", _table(*iso14839_2_rows(cmp))]
    parts.append("<h2>Figures</h2>")
    for name, png in images.items():
        if name == "validation":  # shown in its own section
            continue
        data = base64.b64encode(png).decode("ascii")
        parts.append(f"<figure><img alt='{_e(name)}' src='data:image/png;base64,{data}'>"
                     f"<figcaption class='note'>{_e(name)}</figcaption></figure>")
    parts += ["<h2>Provenance</h2>", _provenance_html(prov or {}), "</body></html>"]
    return "\n".join(parts)


def summary_html(cmp) -> str:
    """The notebook view of a comparison (``Comparison._repr_html_``): sources, the verdict and a table
    of p-p, 1X amplitude and phase per channel, without figures."""
    from amb_validate.report.text import summary_rows

    sources = "".join(f"<li>{_e(role)}: {_e(path or 'dataset')}</li>" for role, path in cmp.sources.items())
    verdict = ("no tolerances" if cmp.verdict is None else "PASS" if cmp.verdict["passed"] else "FAIL")
    o = cmp.options
    return (f"<div><strong>amb_validate.Comparison</strong> &mdash; {o.get('n_revolutions')} whole revolutions at "
            f"{o.get('sample_rate_hz', 0):g} Hz; verdict: {_e(verdict)}<ul>{sources}</ul>"
            f"{_table(*summary_rows(cmp))}</div>")


def save_report(cmp, directory, *, provenance=None) -> dict:
    """Write ``comparison.json``, ``comparison.nc``, ``<figure>.png`` and ``report.html`` as one folder.

    The files are written into a temporary folder beside ``directory``, which then replaces
    ``directory`` as a whole (:func:`amb_validate._atomic.atomic_folder`): an interrupted run leaves the
    previous report complete, never a mix of old and new files.  ``directory`` must not hold any input
    (a file named in the provenance or a source file) and must be missing, empty or a previous
    comparison report (its marker, :mod:`amb_validate._report_folder`).
    ``provenance`` (from :func:`amb_validate.report.provenance.collect`) defaults to the comparison's
    own, or one collected from its source files.  Returns ``{name: Path}`` (the final paths).
    """
    from amb_validate.plot import figure_png
    from amb_validate.plot.compare import comparison_figures

    if provenance is not None:
        cmp.provenance = provenance
    elif not cmp.provenance:
        cmp.provenance = _prov.collect(cmp.sources, options=cmp.options)
    d = check_report_folder(directory, _prov.input_paths(cmp.provenance, cmp.sources), command=REPORT_COMMAND)
    names = {}
    with report_folder(d, command=REPORT_COMMAND) as tmp:
        images = {}
        figures = dict(comparison_figures(cmp))
        if getattr(cmp, "validation", None) is not None:
            figures["validation"] = cmp.validation.plot()
        for name, fig in figures.items():
            images[name] = figure_png(fig)
            names[name] = write_atomic(tmp / f"{name}.png", images[name]).name
        names["json"] = write_atomic(tmp / FILES["json"], cmp.to_json()).name
        names["netcdf"] = write_netcdf_atomic(cmp.to_dataset(), tmp / FILES["netcdf"]).name
        names["html"] = write_atomic(tmp / FILES["html"], render_html(cmp, images)).name
    return {key: d / name for key, name in names.items()}


#: the command whose report folder this is (the folder's marker names it: amb_validate._report_folder)
REPORT_COMMAND = "compare"
#: what a comparison's report folder holds
REPORT_FILES = (*FILES.values(), "*.png")
