"""The balancing report: text lines (``amb-validate balance``), the notebook view, and the report folder
(``balance.json``, ``balance.nc``, ``balance_polar.png``, ``balance.txt``, a self-contained ``report.html``)."""

from __future__ import annotations

import base64
from pathlib import Path

from amb_validate._report_folder import check_report_folder, report_folder
from amb_validate.report import provenance as _prov
from amb_validate.report.files import write_atomic, write_netcdf_atomic
from amb_validate.report.html import _CSS, _e, _provenance_html, _table

FILES = {"json": "balance.json", "netcdf": "balance.nc", "png": "balance_polar.png", "text": "balance.txt",
         "html": "report.html"}
#: what a balancing report folder holds
REPORT_FILES = tuple(FILES.values())
#: the command whose report folder this is (the folder's marker names it: amb_validate._report_folder)
REPORT_COMMAND = "balance"


def _g(kg) -> str:
    return f"{1e3 * kg:.4g} g"


def correction_table(rows) -> tuple[list, list]:
    header = ["plane", "route", "mass", "95 % interval", "radius", "angle", "95 % interval", "unbalance"]
    body = []
    for r in rows:
        lo, hi = r["mass_interval_kg"]
        a_lo, a_hi = r["angle_interval_deg"]
        body.append([r["plane_label"], r["route"], _g(r["mass_kg"]), f"{1e3 * lo:.4g} – {1e3 * hi:.4g} g",
                     f"{1e3 * r['radius_m']:g} mm", f"{r['angle_deg']:.2f}°", f"{a_lo:.2f} – {a_hi:.2f}°",
                     f"{1e6 * r['unbalance_kg_m']:.4g} g mm"])
    return header, body


def _split_text(r) -> str:
    parts = [f"{_g(p['mass_kg'])} at position {p['position']} ({p['angle_deg']:.1f}°)" for p in r.get("split", [])]
    return "; ".join(parts)


def iso_lines(iso: dict) -> list[str]:
    b, a = iso["before"], iso["after"]
    with_blocks = " with its blocks" if iso.get("with_blocks") else ""
    lines = [f"ISO 21940-11 (rotor {iso['rotor_mass_kg']:g} kg{with_blocks}, {iso['service_speed_rpm']:.6g} r/min, tolerance planes "
             f"the bearings at z = {1e3 * iso['tolerance_planes'][0]:+g} / {1e3 * iso['tolerance_planes'][1]:+g} mm):",
             f"  as found: e·ω = {b['e_omega_mm_s']:.4g} mm/s (static part {b['static_e_omega_mm_s']:.4g} mm/s), "
             f"grade met {b['grade_met'] or 'none (above G4000)'}"]
    for p in b["planes"]:
        per = f", permissible {1e6 * p['permissible_kg_m']:.4g} g mm: {'ok' if p['ok'] else 'EXCEEDED'}" \
            if "permissible_kg_m" in p else ""
        lines.append(f"    bearing plane z = {1e3 * p['plane']:+g} mm: {1e6 * p['unbalance_kg_m']:.4g} g mm at "
                     f"{p['angle_deg']:.1f}° (share {100 * p['share']:.0f} %, e·ω {p['e_omega_mm_s']:.4g} mm/s){per}")
    if b.get("requested_grade"):
        lines.append(f"  {b['requested_grade']}: U_per = {1e6 * b['permissible_unbalance_kg_m']:.4g} g mm for the rotor; "
                     f"as found {'meets' if b['grade_ok'] else 'does NOT meet'} it; after the correction "
                     f"{'meets' if a['grade_ok'] else 'does NOT meet'} it")
    lines.append(f"  after the correction: e·ω <= {a['e_omega_mm_s']:.3g} mm/s ({a['grade_met'] or 'above G4000'}): "
                 "the 95 % bound of the correction's uncertainty plus what its planes cannot remove")
    return lines


def summary_lines(result, *, warnings: bool = True) -> list[str]:
    ref = result.reference
    lines = [f"Balancing of {ref.source}",
             f"  speeds {', '.join(f'{v:.6g}' for v in ref.speeds_rpm)} r/min; probes {', '.join(ref.channels)}; "
             f"{len(result.trials)} trial run{'s' if len(result.trials) != 1 else ''}"]
    for k, (run, w) in enumerate(result.trials):
        eff = f", changed the 1X by {result.influence.trial_effect[k]:.3g}x its noise" if result.influence is not None else ""
        lines.append(f"  trial {k + 1}: {run.source}: {w}{eff}")
    lines.append("")
    lines.append("Correction (angles from the keyphasor mark in the direction of rotation; 95 % intervals):")
    for route, rows in result.routes.items():
        tag = " (used)" if route == result.primary else " (cross-check)"
        name = {"influence": "measured influence coefficients", "model": "model (identified unbalance)"}[route]
        lines.append(f"  {name}{tag if len(result.routes) > 1 else ''}:")
        for r in rows:
            lo, hi = r["mass_interval_kg"]
            a_lo, a_hi = r["angle_interval_deg"]
            lines.append(f"    {r['plane_label']}: add {_g(r['mass_kg'])} at {1e3 * r['radius_m']:g} mm, {r['angle_deg']:.2f}° "
                         f"(95 %: {1e3 * lo:.4g} – {1e3 * hi:.4g} g, {a_lo:.2f} – {a_hi:.2f}°); "
                         f"{1e6 * r['unbalance_kg_m']:.4g} g mm")
            if r.get("split"):
                lines.append(f"      split: {_split_text(r)}")
    lines.append("")
    lines.append("Predicted 1X after the correction (fraction of the reference's):")
    for route, fit in (("influence", result.influence), ("model", result.model)):
        if fit is None:
            continue
        frac = result.residual_fraction(route)
        worst = int(frac.argmax())
        lines.append(f"  {route}: largest {100 * frac[worst]:.3g} % ({ref.labels()[worst]}), mean {100 * frac.mean():.3g} %"
                     + (f"; least-squares χ²/dof {fit.chi2_dof:.3g}, condition {fit.condition:.3g}"
                        if route == "influence" else ""))
    if result.comparison is not None:
        c = result.comparison
        worst = max(c["entries"], key=lambda e: abs(e["magnitude_ratio"] - 1))
        lines.append("")
        lines.append(f"Model vs measured influence coefficients: |A_model − A_measured| / |A_measured| = "
                     f"{100 * c['relative_difference']:.3g} %; worst {worst['probe']} ({worst['plane_label']}): ratio "
                     f"{worst['magnitude_ratio']:.4g}, phase {worst['phase_difference_deg']:+.3g}°, "
                     f"{worst['distance_in_std']:.3g} std")
    lines.append("")
    lines += iso_lines(result.iso21940)
    for msg in result.notes:
        lines.append(f"note: {msg}")
    if warnings:
        for msg in result.warnings:
            lines.append(f"warning: {msg}")
    return lines


def summary_html(result) -> str:
    """The notebook view: the corrections and the ISO figures."""
    rows = [r for route_rows in result.routes.values() for r in route_rows]
    iso = result.iso21940
    return (f"<div><strong>amb_validate.BalanceResult</strong> &mdash; {_e(result.reference.source)}; "
            f"route used: {_e(result.primary)}{_table(*correction_table(rows))}"
            f"<p>ISO 21940-11 as found: e·ω = {iso['e_omega_mm_s']:.4g} mm/s ({_e(iso['grade_met'])})</p></div>")


def render_html(result, png: bytes) -> str:
    rows = [r for route_rows in result.routes.values() for r in route_rows]
    text = "\n".join(summary_lines(result))
    data = base64.b64encode(png).decode("ascii")
    parts = ["<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
             "<title>amb_validate balancing</title>", f"<style>{_CSS}</style></head><body>",
             f"<h1>amb_validate: balancing {_e(result.reference.source)}</h1>",
             "<h2>Correction</h2><p class='note'>Masses at the correction radius, angles from the keyphasor mark in "
             "the direction of rotation; 95 % intervals propagated from the 1X uncertainties.</p>",
             _table(*correction_table(rows))]
    split = [[r["plane_label"], r["route"], _split_text(r)] for r in rows if r.get("split")]
    if split:
        parts.append(_table(["plane", "route", "split onto the positions"], split, left=3))
    parts += ["<h2>ISO 21940-11</h2><pre>" + _e("\n".join(iso_lines(result.iso21940))) + "</pre>",
              f"<h2>Polar plot</h2><figure><img alt='polar' src='data:image/png;base64,{data}'></figure>",
              "<h2>Report</h2><pre>" + _e(text) + "</pre>",
              "<h2>Provenance</h2>", _provenance_html(result.provenance or {}), "</body></html>"]
    return "\n".join(parts)


def check_balance_folder(directory, inputs) -> Path:
    """The resolved report folder, checked before any work and claimed for the run: no input inside it, and
    missing, empty or a previous balancing report (its marker; :mod:`amb_validate._report_folder`)."""
    return check_report_folder(directory, [p for p in inputs if p], command=REPORT_COMMAND)


def save_balance(result, directory) -> dict:
    """Write the report folder as a whole (a temporary folder renamed into place); returns {name: path}."""
    from amb_validate.plot import figure_png

    inputs = _prov.input_paths(result.provenance or {}, {"reference": result.reference.source})
    d = check_balance_folder(directory, inputs)
    names = {}
    with report_folder(d, command=REPORT_COMMAND) as tmp:
        png = figure_png(result.plot())
        names["png"] = write_atomic(tmp / FILES["png"], png).name
        names["json"] = write_atomic(tmp / FILES["json"], result.to_json() + "\n").name
        names["netcdf"] = write_netcdf_atomic(result.to_dataset(), tmp / FILES["netcdf"]).name
        names["text"] = write_atomic(tmp / FILES["text"], "\n".join(summary_lines(result)) + "\n").name
        names["html"] = write_atomic(tmp / FILES["html"], render_html(result, png)).name
    return {key: d / name for key, name in names.items()}


__all__ = ["summary_lines", "summary_html", "render_html", "save_balance", "check_balance_folder", "iso_lines",
           "REPORT_FILES", "REPORT_COMMAND", "FILES"]
