"""The run-up report folder: ``runup.json``, ``runup.txt``, ``runup.nc`` (``runup_sim.nc``), the PNG
figures and a self-contained ``report.html`` (figures embedded as base64 PNG data URIs, inline CSS, no
external references) — the record, the critical-speed tables of the recording and of the simulation, the
closed form, every figure, the notes and the provenance, as compare's report has them."""

from __future__ import annotations

import base64
import json
import math

from amb_validate._atomic import write_atomic, write_netcdf_atomic
from amb_validate._report_folder import check_report_folder, report_folder
from amb_validate.report.html import _CSS, _e, _provenance_html, _table, synthetic_banner

#: files :func:`save_runup` writes (simulation files only with a simulation)
OUTPUT_FILES = {"json": "runup.json", "table": "runup.txt", "netcdf": "runup.nc", "netcdf_sim": "runup_sim.nc",
                "html": "report.html"}
#: what a run-up report folder holds
REPORT_FILES = (*OUTPUT_FILES.values(), "*.png")
#: the command whose report folder this is (the folder's marker names it: amb_validate._report_folder)
REPORT_COMMAND = "runup"

#: what each figure shows (the caption under it in report.html)
CAPTIONS = {
    "bode": "Bode plot: 1X amplitude (0-pk) and phase lag against speed per plane; dotted: 1X peak, shaded: "
            "half-power band, dash-dot: critical from the phase, green dashed: closed-form critical speeds",
    "polar": "Polar (Nyquist) plot of the 1X vector per probe, lag growing clockwise, speeds along the curve",
    "centreline": "Shaft centreline: the mean position of each revolution inside the air gap and the "
                  "touchdown clearance, and zoomed",
    "waterfall": "Waterfall of the recording: amplitude spectra stacked by speed, order lines dashed",
    "waterfall_sim": "Waterfall of the simulation through the same speed profile",
    "trends": "1X and 2X amplitude and phase of every probe against time (phase convention stated on the plot)",
    "validation": "Validation budget (ASME V&V 20): E / u_val per quantity and probe with bars ±k, and the inputs "
                  "that dominate u_input",
}


def caption(name: str) -> str:
    """The caption of a run-up figure, also for the per-probe and per-plane ones (``waterfall_left_y``,
    ``full_cascade_right``)."""
    if name in CAPTIONS:
        return CAPTIONS[name]
    if name.startswith("waterfall_"):
        return f"Waterfall of the recording's {name.removeprefix('waterfall_').replace('_', ' ')} probe"
    if name.startswith("full_cascade_"):
        return (f"Full-spectrum cascade of the {name.removeprefix('full_cascade_')} plane: forward (positive) and "
                "reverse (negative) whirl orders stacked by speed")
    return ""


def _f(v, fmt, scale=1.0) -> str:
    return "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v * scale, fmt)


def _critical_table(doc: dict) -> str:
    refs = doc["info"].get("in_phase_lags") or {}
    rows = []
    for c in doc["critical_speeds"]:
        ref = refs.get(f"{c['plane']}.{c['axis']}", {})
        rows.append([f"{c['plane']} {c['axis']}", c["method"], _f(c["speed_peak_rpm"], ".0f"),
                     _f(c["amplitude_peak_m"], ".2f", 1e6), _f(c["n1_rpm"], ".0f"), _f(c["n2_rpm"], ".0f"),
                     _f(c["amplification_factor"], ".2f"), _f(c["speed_phase_rpm"], ".0f"),
                     _f(c["phase_change_deg"], ".1f"), _f(ref.get("lag_deg"), ".1f"), c.get("phase_reference", "")])
    head = ["probe", "method", "Nc peak [r/min]", "1X peak [µm]", "N1 [r/min]", "N2 [r/min]", "AF",
            "Nc phase [r/min]", "phase change [deg]", "in-phase lag [deg]", "phase reading"]
    notes = sorted({c["note"] for c in doc["critical_speeds"] if c["note"]})
    return _table(head, rows, left=2) + "".join(f"<p class='note'>{_e(n)}</p>" for n in notes)


def _record_rows(doc: dict) -> list:
    i, o = doc["info"], doc["options"]
    rows = [["source", i.get("source_file") or "dataset"], ["kind", i.get("kind") or "?"]]
    if i.get("synthetic"):
        rows.append(["synthetic", i["synthetic"]])
    rows += [["direction", i["direction"]],
             ["speed", f"{i['speed_start_rpm']:.0f} → {i['speed_end_rpm']:.0f} r/min "
                       f"(range {i['speed_min_rpm']:.0f}–{i['speed_max_rpm']:.0f})"],
             ["points", f"{i['n_points']} points of {o['revolutions_per_point']} revolution(s) over {i['duration_s']:.3g} s"]]
    if o.get("slow_roll_rpm"):
        rows.append(["slow roll", f"{o['slow_roll_rpm']:g} r/min subtracted"])
    rows.append(["unbalance angle", "unknown" if o.get("unbalance_angle_deg") is None else f"{o['unbalance_angle_deg']:g} deg"])
    return rows


def _closed_form_html(closed: dict) -> str:
    rows = [[f"{c['speed_rpm']:.0f}", c["whirl"], f"{c['damping_ratio']:.3f}", _f(c["amplification_estimate"], ".2f"),
             "< 2.5: critically damped (API 684)" if c["amplification_estimate"] < 2.5 else ""]
            for c in closed["crossings"]]
    lo, hi = closed["range_rpm"]
    head = (f"<p>The model's law <b>{_e(closed['law'])}</b>: eigenvalue crossings |λ(Ω)| = Ω in "
            f"{lo:.0f}–{hi:.0f} r/min.</p>")
    if not rows:
        return head + "<p>No mode meets the shaft speed in this range.</p>"
    return head + _table(["N_c [r/min]", "whirl", "ζ", "AF ≈ 1/(2ζ)", ""], rows, left=0)


def runup_html(document: dict, images: dict) -> str:
    """The HTML text of a run-up report document (:meth:`amb_validate.runup.RunupReport.to_dict`);
    ``images`` = ``{name: png bytes}``."""
    meas, sim = document["measured"], document.get("simulated")
    i = meas["info"]
    title = f"{i['direction']} {i['speed_start_rpm']:.0f} → {i['speed_end_rpm']:.0f} r/min"
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>amb_validate run-up: {_e(title)}</title>",
        f"<style>{_CSS}</style></head><body>",
        f"<h1>amb_validate: run-up analysis, {_e(title)}</h1>",
        synthetic_banner({"recording": i["synthetic"]} if (i.get("synthetic") or "").startswith("yes") else {}),
        "<h2>Record</h2>", _table(["item", "value"], _record_rows(meas), left=2),
    ]
    if sim is not None:
        parts += ["<h3>Simulation through the same speed profile</h3>",
                  _table(["item", "value"], _record_rows(sim), left=2)]
    parts += ["<h2>Critical speeds (API 684)</h2>",
              "<p class='note'>N_c from the 1X amplitude peak, N1 &lt; N_c &lt; N2 where it crosses 0.707 × peak, "
              "AF = N_c / (N2 − N1); the critical from the phase is where the 1X lag is 90° past the in-phase "
              "lag (the column says which).</p>",
              "<h3>Recording</h3>", _critical_table(meas)]
    if sim is not None:
        parts += ["<h3>Simulation</h3>", _critical_table(sim)]
    if document.get("closed_form"):
        parts += ["<h2>Closed form</h2>", _closed_form_html(document["closed_form"])]
    if document.get("validation"):
        from amb_validate.report.validation import budget_html
        from amb_validate.vv.budget import ValidationBudget

        rest = (document.get("provenance") or {}).get("validation") or {}
        budget = ValidationBudget.from_dict({**rest, "entries": document["validation"]})
        parts += ["<h2>Validation (ASME V&V 20)</h2>", budget_html(budget, images.get("validation"))]
    notes = document.get("notes") or []
    if notes:
        parts += ["<h2>Notes</h2><ul>", *(f"<li>{_e(n)}</li>" for n in notes), "</ul>"]
    parts.append("<h2>Figures</h2>")
    for name, png in images.items():
        if name == "validation":  # shown in its own section
            continue
        data = base64.b64encode(png).decode("ascii")
        parts.append(f"<figure><img alt='{_e(name)}' src='data:image/png;base64,{data}'>"
                     f"<figcaption class='note'>{_e(name)}.png: {_e(caption(name))}</figcaption></figure>")
    parts += ["<h2>Provenance</h2>", _provenance_html(document.get("provenance") or {}), "</body></html>"]
    return "\n".join(p for p in parts if p)


def save_runup(directory, measured, simulated=None, *, document: dict, figures: dict, protected=()) -> dict:
    """Write the run-up report folder as a whole (module docstring): a temporary folder beside
    ``directory`` renamed into place, so an interrupted run leaves the previous one complete.
    ``directory`` must not hold any of the ``protected`` input paths and must be missing, empty or a
    previous run-up report (its marker: :mod:`amb_validate._report_folder`).  ``figures`` = ``{name: Figure}``.  Returns ``{name: path}``."""
    from amb_validate.plot import figure_png

    folder = check_report_folder(directory, protected, command=REPORT_COMMAND)
    names, images = {}, {}
    with report_folder(folder, command=REPORT_COMMAND) as tmp:
        names["json"] = write_atomic(tmp / OUTPUT_FILES["json"], json.dumps(document, indent=1, allow_nan=False))
        text = "measured\n" + measured.table() + ("" if simulated is None else "\n\nsimulated\n" + simulated.table())
        names["table"] = write_atomic(tmp / OUTPUT_FILES["table"], text + "\n")
        names["netcdf"] = write_netcdf_atomic(measured.to_dataset(), tmp / OUTPUT_FILES["netcdf"])
        if simulated is not None:
            names["netcdf_sim"] = write_netcdf_atomic(simulated.to_dataset(), tmp / OUTPUT_FILES["netcdf_sim"])
        for name, fig in figures.items():
            images[name] = figure_png(fig)
            names[name] = write_atomic(tmp / f"{name}.png", images[name])
        full = document if "measured" in document else {  # one result's document: no closed form, no notes
            "measured": document, "simulated": None if simulated is None else json.loads(simulated.to_json()),
            "closed_form": None, "notes": [], "provenance": document.get("provenance")}
        names["html"] = write_atomic(tmp / OUTPUT_FILES["html"], runup_html(full, images))
    return {key: folder / path.name for key, path in names.items()}


__all__ = ["runup_html", "save_runup", "OUTPUT_FILES", "REPORT_FILES", "REPORT_COMMAND", "CAPTIONS"]
