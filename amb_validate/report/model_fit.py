"""The calibration's output folder: ``calibration.json``, ``calibration.txt``, ``calibration.nc``,
``calibration.png``, ``params.toml`` (the calibrated parameter file) and a self-contained ``report.html``
(the figure embedded, inline CSS), written as one atomic folder."""

from __future__ import annotations

import base64
import math

from amb_validate._atomic import write_atomic, write_netcdf_atomic
from amb_validate._report_folder import check_report_folder, report_folder
from amb_validate.report.html import _CSS, _e, _provenance_html, _table, synthetic_banner

OUTPUT_FILES = {"json": "calibration.json", "table": "calibration.txt", "netcdf": "calibration.nc",
                "figure": "calibration.png", "params": "params.toml", "html": "report.html"}
#: what a calibration folder holds (an existing folder with anything else is not replaced)
REPORT_FILES = tuple(OUTPUT_FILES.values())
#: the command whose report folder this is (the folder's marker names it: amb_validate._report_folder)
REPORT_COMMAND = "calibrate"


def _value(v, unit):
    if v is None:
        return "–"
    return f"{v:.6g}" if math.isfinite(v) else "∞"


def calibration_html(cal, png: bytes, provenance: dict) -> str:
    doc = cal.to_dict()
    rows = []
    for name, e in {**doc["estimates"], **doc["nuisance"]}.items():
        iv = e["interval_95"]
        rows.append([name, e["unit"], _value(e["start"], e["unit"]), _value(e["value"], e["unit"]),
                     "not determined" if iv is None else f"[{_value(iv[0], e['unit'])}, {_value(iv[1], e['unit'])}]",
                     "yes" if e["identifiable"] else "no", e["note"]])
    res = doc["residual"]
    rec_rows = [[r["path"], r["kind"], r["points"], r["sha256"][:16] + "…"] for r in doc["recordings"]]
    fit_rows = [[r["recording"], r["kind"], r["points"], _value(r["rms_weighted_before"], ""),
                 _value(r["rms_weighted_after"], ""), _value(None if r["median_relative_before"] is None else
                                                               100 * r["median_relative_before"], ""),
                 _value(None if r["median_relative_after"] is None else 100 * r["median_relative_after"], "")]
                for r in res["per_recording"]]
    corr = doc["correlation"]
    corr_rows = [[a] + ["–" if v is None else f"{v:+.3f}" for v in row] for a, row in zip(corr["names"], corr["matrix"])]
    synthetic = {f"recording {i}": o.settings.get("synthetic", "") for i, o in enumerate(cal.observations)
                 if str(o.settings.get("synthetic", "")).startswith("yes")}
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<title>amb_validate calibration</title>", f"<style>{_CSS}</style></head><body>",
        "<h1>amb_validate: model calibration</h1>", synthetic_banner(synthetic),
        f"<p>Parameter file <code>{_e(doc['params'])}</code>, law {_e(doc['law'])}, "
        f"{'blocks pinned (added mass)' if doc['blocks'] else 'no blocks'}; fitted: {_e(', '.join(doc['fit']))}.</p>",
        "<h2>Recordings</h2>", _table(["file", "kind", "points", "sha256"], rec_rows, left=2),
        "<h2>Estimates (95 % intervals)</h2>",
        _table(["name", "unit", "file", "fitted", "95 % interval", "determined", "note"], rows, left=2),
        f"<p class='note'>Weighted least squares (scipy.optimize.least_squares); χ² {res['chi2_before']:.4g} before, "
        f"{res['chi2_after']:.4g} after, {res['n_residuals']} residuals, reduced χ² {res['reduced_chi2']:.3g}"
        f"{' (the intervals are scaled by it)' if res['reduced_chi2'] > 1 else ''}.  A parameter is determined when "
        f"its standard deviation is at most {doc['identifiable_ratio']:g} of its scale (identify's rule).</p>",
        "<h2>Residuals</h2>",
        _table(["recording", "kind", "points", "RMS (model−meas)/σ before", "after", "median misfit before [%]", "after [%]"],
               fit_rows, left=2),
        "<h2>Correlation</h2>", _table(["", *corr["names"]], corr_rows, left=1),
        "<h2>Figure</h2>",
        f"<figure><img alt='calibration' src='data:image/png;base64,{base64.b64encode(png).decode('ascii')}'>"
        "<figcaption class='note'>calibration.png: measured (points), the model before (dashed) and after (solid) the "
        "calibration</figcaption></figure>",
    ]
    if doc["notes"]:
        parts += ["<h2>Notes</h2><ul>", *(f"<li>{_e(n)}</li>" for n in doc["notes"]), "</ul>"]
    parts += ["<p class='note'>Validate the calibrated file on a recording not used here: a fit reproduces the data "
              "it was fitted to by construction (docs/calibration.md).</p>",
              "<h2>Provenance</h2>", _provenance_html(provenance), "</body></html>"]
    return "\n".join(p for p in parts if p)


def save_calibration(directory, cal, *, protected=()) -> dict:
    """Write the calibration folder as a whole (module docstring); ``protected``: input paths it must not
    hold.  Returns {name: path}."""
    import json

    from amb_validate.plot import figure_png
    from amb_validate.report.provenance import collect

    folder = check_report_folder(directory, protected, command=REPORT_COMMAND)
    params_text = cal.params_toml()  # before anything is written: a file that would not read back is refused
    provenance = collect({f"recording {i}": o.source for i, o in enumerate(cal.observations)},
                         params=cal.params_before, options=cal.settings.get("model_options"))
    fig = cal.plot()
    png = figure_png(fig)
    names = {}
    with report_folder(folder, command=REPORT_COMMAND) as tmp:
        doc = cal.to_dict()
        doc["provenance"] = provenance
        names["json"] = write_atomic(tmp / OUTPUT_FILES["json"], json.dumps(doc, indent=1, allow_nan=False, default=str))
        names["table"] = write_atomic(tmp / OUTPUT_FILES["table"], cal.table() + "\n")
        names["netcdf"] = write_netcdf_atomic(cal.to_dataset(), tmp / OUTPUT_FILES["netcdf"])
        names["figure"] = write_atomic(tmp / OUTPUT_FILES["figure"], png)
        names["params"] = write_atomic(tmp / OUTPUT_FILES["params"], params_text)
        names["html"] = write_atomic(tmp / OUTPUT_FILES["html"], calibration_html(cal, png, provenance))
    return {key: folder / path.name for key, path in names.items()}


__all__ = ["save_calibration", "calibration_html", "OUTPUT_FILES", "REPORT_FILES", "REPORT_COMMAND"]
