"""Self-contained HTML reports of ``identify``, ``stability``, ``sensitivity`` and ``sweep`` (figures
embedded as base64 PNG data URIs, inline CSS, no external references), built from the same parts as
compare's and runup's reports (:mod:`amb_validate.report.html`: the style sheet, tables, the synthetic
banner, the provenance), and the report folders of ``stability`` and ``sensitivity``.

:func:`page` is the one page layout: a title, the synthetic-recording banner when a recording was made
by the rig emulator, sections of tables and text, the figures with their captions, the provenance.
The folders are written as a whole through :func:`amb_validate._report_folder.check_report_folder` and
:func:`amb_validate._report_folder.report_folder` (the marker naming the command, the claim), as
compare's and runup's are.
"""

from __future__ import annotations

import base64
import json
import math

from amb_validate._atomic import write_atomic, write_netcdf_atomic
from amb_validate._report_folder import check_report_folder, report_folder
from amb_validate.report.html import _CSS, _e, _provenance_html, _table, synthetic_banner

#: the HTML file every report folder holds
HTML_FILE = "report.html"

#: captions of the stability figures (report.html)
STABILITY_CAPTIONS = {
    "sensitivity": "Sensitivity |S_ii| of each loop and the largest singular value of S, with the ISO 14839-3 zones",
    "bode": "Open loop L_i and closed loop T_i of each loop (the other loops closed): magnitude and phase",
    "nyquist": "Nyquist plot of each loop gain with the critical point -1 and the circle 1/|S|max",
    "campbell": "Campbell diagram: damped natural frequencies against speed, 1X/2X lines and their crossings",
    "damping": "Damping ratio and logarithmic decrement of every closed-loop mode against speed",
    "modes": "Rigid-body mode shapes at the running speed",
}


def _f(value, spec: str, scale: float = 1.0) -> str:
    """A number for a table cell ("–" for None/NaN)."""
    if value is None:
        return "–"
    try:
        v = float(value) * scale
    except (TypeError, ValueError):
        return str(value)
    return "–" if not math.isfinite(v) else format(v, spec)


def _figures_html(images: dict, captions: dict | None = None) -> str:
    parts = []
    for name, png in images.items():
        data = base64.b64encode(png).decode("ascii")
        text = f"{name}.png" + (f": {(captions or {}).get(name)}" if (captions or {}).get(name) else "")
        parts.append(f"<figure><img alt='{_e(name)}' src='data:image/png;base64,{data}'>"
                     f"<figcaption class='note'>{_e(text)}</figcaption></figure>")
    return "\n".join(parts)


def _list(items) -> str:
    items = [i for i in items or () if i]
    return "<ul>" + "".join(f"<li>{_e(i)}</li>" for i in items) + "</ul>" if items else ""


def page(title: str, *, synthetic: dict | None = None, sections=(), images: dict | None = None,
         captions: dict | None = None, provenance: dict | None = None) -> str:
    """The HTML text of one report: ``title``; the banner of :func:`~amb_validate.report.html.synthetic_banner`
    (``synthetic`` = ``{role: the file's synthetic property}``); ``sections`` = [(heading, html)]; the
    figures ``images`` = ``{name: png bytes}`` with ``captions`` = ``{name: text}``; the provenance."""
    parts = ["<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
             f"<title>amb_validate: {_e(title)}</title>", f"<style>{_CSS}</style></head><body>",
             f"<h1>amb_validate: {_e(title)}</h1>", synthetic_banner(synthetic or {})]
    for heading, body in sections:
        if body:
            parts += [f"<h2>{_e(heading)}</h2>", body]
    if images:
        parts += ["<h2>Figures</h2>", _figures_html(images, captions)]
    if provenance is not None:
        parts += ["<h2>Provenance</h2>", _provenance_html(provenance)]
    parts.append("</body></html>")
    return "\n".join(p for p in parts if p)


def _synthetic(text) -> dict:
    """``{"recording": "yes: ..."}`` for :func:`page` from a result's synthetic text (None or "" for none)."""
    return {"recording": "yes: " + str(text)} if text else {}


# --- identify ------------------------------------------------------------------------------------------


def identification_html(ident, images: dict, provenance: dict | None = None) -> str:
    """The report of an :class:`amb_validate.ident.Identification`: the record and the filter, the
    estimates with their 95 % intervals, the least-squares answer beside them, the consistency checks,
    notes and warnings, the figure and the provenance."""
    info, c, w = ident.info, ident.consistency, ident.whiteness
    record = [["source", info.get("source")],
              ["window", f"{_f(ident.time[0], '.6g')}–{_f(ident.time[-1], '.6g')} s, {ident.time.size} samples at "
                         f"{_f(info.get('sample_rate'), 'g')} Hz"],
              ["speed", f"{_f(info.get('speed_rpm'), '.6g')} r/min"], ["channels", ", ".join(ident.channels)],
              ["model", f"{info.get('amb_force_law')}, blocks {'yes' if info.get('blocks') or info.get('blocks_in_record') else 'no'}"],
              ["filter", info.get("filter_name")],
              ["measurement noise", f"{'/'.join(_f(s, '.3g', 1e6) for s in info.get('noise_m') or [])} µm RMS "
                                    f"({info.get('noise_source')})"]]
    rows = [[r["name"], r["value"], r["std"], r["interval"], "yes" if r["identified"] else "NO", r["note"]]
            for r in ident.estimate_rows()]
    estimates = _table(["quantity", "estimate", "std", "95 % interval", "identified", "note"], rows, left=1)
    baseline = ""
    if ident.baseline is not None:
        b, d = ident.baseline, ident.distance_to_baseline()
        lsq = [["e_r (least squares)", f"{_f(b.eccentricity, '.5g', 1e6)} µm ± {_f(b.magnitude_std / b.mass, '.2g', 1e6)}"],
               ["β (least squares)", f"{_f(math.degrees(b.phase) % 360.0, '.2f')}° ± {_f(math.degrees(b.phase_std), '.2g')}"
                if b.phase_known else "undefined (no keyphasor)"],
               ["Kalman vs least squares, magnitude", f"{_f(d['magnitude_ratio_minus_1'], '+.3g', 100)} %"],
               ["Kalman vs least squares, vector distance", f"{_f(d['vector_distance_relative'], '.3g', 100)} % of |u|"]]
        baseline = ("<p class='note'>The 1X answer from the model's influence coefficients ("
                    f"{_e(b.method)}), independent of the filter.</p>" + _table(["item", "value"], lsq, left=2))
    floor = (f"; includes the scatter of the noise floor read from the record ({c['noise_floor_dof']:.0f} degrees "
             "of freedom)") if c.get("noise_floor_dof") else ""
    consistency = _table(["check", "value", "expected", "result"], [
        ["mean NIS, second half", _f(c["mean"], ".4g"), f"{c['expected']:g}, 95 % band {_f(c['band'][0], '.4g')}–"
                                                          f"{_f(c['band'][1], '.4g')}{floor}",
         "inside" if c["inside"] else "OUTSIDE"],
        ["whiteness (Ljung–Box)", f"p = {_f(w.get('p_value'), '.3g')}", "p ≥ 0.05", "white" if w.get("white") else "NOT white"],
    ], left=1)
    sections = [("Record and filter", _table(["item", "value"], record, left=2)), ("Estimates", estimates),
                ("Least squares beside the Kalman filter", baseline), ("Consistency", consistency),
                ("Notes", _list(info.get("notes"))), ("Warnings", _list(ident.warnings))]
    name = str(info.get("source") or "").replace("\\", "/").rsplit("/", 1)[-1]
    return page(f"identification of {name}", synthetic=_synthetic(info.get("synthetic")), sections=sections,
                images=images, captions={"identification": "Estimates ± 95 % over time (least squares dashed), "
                                         "innovations and NIS"}, provenance=provenance)


# --- stability and sensitivity ---------------------------------------------------------------------------


def _loop_rows(peaks: dict, margins: dict | None = None) -> list:
    """Per loop: name, |S|max, dB, Hz, zone ("–" where ISO 14839-3 does not grade the law), and the gain
    margins (reduction, increase) and phase margin with ``margins``, else the 95 % bounds and coherence."""
    rows = []
    for key, pk in peaks.items():
        mg = (margins or {}).get(key, {})
        row = [key.replace("_", " ") if key != "mimo" else "σ_max (MIMO)", _f(pk.get("peak"), ".4g"),
               _f(pk.get("peak_db"), ".3g"), _f(pk.get("frequency_hz"), ".4g"), pk.get("zone") or "–"]
        if margins is not None:
            row += [_f(mg.get("gain_reduction_margin_db", mg.get("gain_margin_db")), ".3g"),
                    _f(mg.get("gain_increase_margin_db"), ".3g"), _f(mg.get("phase_margin_deg"), ".3g")]
        else:
            row += [f"{_f(pk.get('lower'), '.4g')}–{_f(pk.get('upper'), '.4g')}", _f(pk.get("coherence"), ".3f")]
        rows.append(row)
    return rows


def stability_html(result, images: dict, provenance: dict | None = None) -> str:
    """The report of a :class:`amb_validate.stability.StabilityResult`: the ISO 14839-3 sensitivity and
    the margins per loop, the Campbell crossings with their damping and the API separation margins, the
    command's table, the figures and the provenance."""
    grm = "GRM [dB]" if getattr(result, "open_loop_unstable", True) else "GM- [dB]"
    loops = _table(["loop", "|S|max", "dB", "at Hz", "zone", grm, "GIM [dB]", "PM [deg]"],
                   _loop_rows(result.peaks, result.margins), left=1)
    applies, why = getattr(result, "iso14839_3", (True, ""))
    if not applies:
        loops = f"<p class='note'>{_e(why)}: the peaks are not graded by ISO 14839-3.</p>" + loops
    crossings = _table(["order", "speed [r/min]", "frequency [Hz]", "whirl", "mode", "ζ", "AF"],
                       [[f"{c['order']}X", _f(c["rpm"], ".6g"), _f(c["frequency_hz"], ".4g"), c["whirl"], c["kind"],
                         _f(c["damping_ratio"], ".3g"), _f(c["amplification_factor"], ".3g")] for c in result.crossings],
                       left=1) if result.crossings else "<p>No 1X/2X crossing in the speed range.</p>"
    separation = _table(["critical [r/min]", "margin [%]", "required [%]", "result"],
                        [[_f(s["critical_rpm"], ".6g"), _f(s["margin_percent"], ".3g"), _f(s["required_percent"], ".3g"),
                          "ok" if s["ok"] else "NOT MET"] for s in result.separation], left=0) if result.separation else ""
    head = (f"<p>Law <b>{_e(result.loop.law)}</b>, blocks {_e(result.loop.blocks)}, running speed "
            f"{result.running_rpm:.6g} r/min: closed loop <b>{_e(result.stability_status)}</b>.</p>")
    sections = [("Loop", head), ("ISO 14839-3 sensitivity and margins", loops), ("Campbell crossings", crossings),
                ("API separation margins", separation), ("The command's table", f"<pre>{_e(result.table())}</pre>"),
                ("Notes", _list(result.notes))]
    return page(f"stability, {result.loop.law}, {result.running_rpm:.6g} r/min", sections=sections, images=images,
                captions=STABILITY_CAPTIONS, provenance=provenance)


def sensitivity_html(estimate, images: dict, model=None, provenance: dict | None = None) -> str:
    """The report of a measured :class:`amb_validate.stability.measured.SensitivityEstimate` (and the model's
    peaks when a :class:`~amb_validate.stability.StabilityResult` is given): per loop the peak |S| with
    its 95 % bounds and zone, the estimator's settings, the notes, the figure and the provenance."""
    st = estimate.settings
    loops = _table(["loop", "|S|max", "dB", "at Hz", "zone", "95 % bounds", "coherence"],
                   _loop_rows(estimate.peaks), left=1)
    settings = _table(["setting", "value"], [
        ["estimator", st.get("estimator")], ["averages", st.get("n_avg")], ["window", st.get("window")],
        ["resolution", f"{_f(st.get('resolution_hz'), '.4g')} Hz"], ["minimum coherence", st.get("min_coherence")],
        ["bounds", f"|H| (1 ± z ε), z = {st.get('bound_z')}"], ["shaft speed", f"{_f(st.get('speed_rpm'), '.6g')} r/min"],
    ], left=2)
    sections = [("Record", f"<p>{_e(estimate.source)}</p>"), ("Measured sensitivity per loop (ISO 14839-3)", loops),
                ("Estimator", settings)]
    if model is not None:
        sections.append((f"Model ({model.loop.law}, blocks {model.loop.blocks})",
                         _table(["loop", "|S|max", "dB", "at Hz", "zone", "GRM/GM- [dB]", "GIM [dB]", "PM [deg]"],
                                _loop_rows({k: v for k, v in model.peaks.items() if k != "mimo"}, model.margins), left=1)))
    validation = getattr(estimate, "validation", None)
    if validation is not None:  # the ASME V&V 20 budget against the model (amb_validate.vv), as compare's
        from amb_validate.report.validation import budget_html

        sections.append(("Validation (ASME V&V 20)", budget_html(validation, images.get("validation"))))
        images = {k: v for k, v in images.items() if k != "validation"}  # shown in its own section
    sections.append(("Notes", _list(estimate.notes)))
    name = str(estimate.source).replace("\\", "/").rsplit("/", 1)[-1]
    return page(f"measured sensitivity of {name}", synthetic=_synthetic(getattr(estimate, "synthetic", "")),
                sections=sections, images=images,
                captions={"sensitivity": "Measured |S| per loop with its 95 % bounds, phase and coherence"
                          + ("; the model dashed" if model is not None else "")},
                provenance=provenance)


def _save_folder(out_dir, stem: str, obj, protected, figures: dict, html) -> dict:
    """``stem``.json, .txt, .nc of ``obj`` (to_json, table, to_dataset), the PNGs ``figures``
    ({name: callable returning a Figure}) and ``report.html`` (``html(images)``) into ``out_dir``, written
    as a whole: the report folder of command ``stem`` (:mod:`amb_validate._report_folder`: its marker, the
    claim)."""
    from amb_validate.plot import figure_png

    folder = check_report_folder(out_dir, protected, command=stem)
    names, images = {}, {}
    with report_folder(folder, command=stem) as tmp:
        names["json"] = write_atomic(tmp / f"{stem}.json", obj.to_json())
        names["table"] = write_atomic(tmp / f"{stem}.txt", obj.table() + "\n")
        names["netcdf"] = write_netcdf_atomic(obj.to_dataset(), tmp / f"{stem}.nc")
        for name, make in figures.items():
            images[name] = figure_png(make())
            names[name] = write_atomic(tmp / f"{name}.png", images[name])
        names["html"] = write_atomic(tmp / HTML_FILE, html(images))
    return {key: folder / path.name for key, path in names.items()}


def _provenance(inputs: dict, params=None, options=None) -> dict:
    from amb_validate.report.provenance import collect

    return collect(inputs, params=params, options=options)


def save_stability(result, out_dir, *, protected=(), phase_convention: str = "math", provenance=None) -> dict:
    """stability.json, .txt, .nc, one PNG per figure and report.html into ``out_dir`` (written as a whole).
    ``provenance`` defaults to one collected here (the parameter file, the law, blocks and speed)."""
    from amb_validate.plot.stability import STABILITY_FIGURES, plot_stability

    if provenance is None:
        provenance = _provenance({}, result.loop.params, {"law": result.loop.law, "blocks": result.loop.blocks,
                                                          "running_rpm": result.running_rpm,
                                                          "phase_convention": phase_convention})

    figures = {kind: (lambda kind=kind: plot_stability(
        result, kind, **({"phase_convention": phase_convention} if kind == "bode" else {}))) for kind in STABILITY_FIGURES}
    return _save_folder(out_dir, "stability", result, protected, figures,
                        lambda images: stability_html(result, images, provenance))


def save_sensitivity(estimate, out_dir, *, model=None, protected=(), phase_convention: str = "math",
                     provenance=None) -> dict:
    """sensitivity.json, .txt, .nc, sensitivity.png and report.html into ``out_dir`` (written as a whole).
    ``provenance`` defaults to one collected here (the recording, the model's parameter file, the settings)."""
    from amb_validate.plot.stability import plot_measured_sensitivity

    if provenance is None:
        settings = {k: v for k, v in estimate.settings.items() if k not in ("injection", "recorded_settings")}
        provenance = _provenance({"recording": None if str(estimate.source).startswith("<") else estimate.source},
                                 None if model is None else model.loop.params, settings)

    figures = {"sensitivity": lambda: plot_measured_sensitivity(estimate, model=model, phase_convention=phase_convention)}
    if getattr(estimate, "validation", None) is not None:  # the budget against the model (amb_validate.vv)
        figures["validation"] = estimate.validation.plot
    return _save_folder(out_dir, "sensitivity", estimate, protected, figures,
                        lambda images: sensitivity_html(estimate, images, model, provenance))


# --- sweep ------------------------------------------------------------------------------------------------


def sweep_html(result, images: dict, provenance: dict | None = None) -> str:
    """The report of a :class:`amb_validate.sweep.SweepResult`: what was varied and how, the points, the
    statistics of every output over all points (per probe), the table against speed for a speed map, the
    figure and the provenance."""
    s = result.summary()
    varied = _table(["variable", "how", "values"], [[v["name"], v["kind"], v["values"]] for v in result.varied()],
                    left=3) if result.varied() else "<p>Nothing varied: one point.</p>"
    points = _table(["item", "value"], [["dims", ", ".join(f"{k} {v}" for k, v in s["dims"].items()) or "one point"],
                                        ["points done", f"{s['done']} / {s['points']}"], ["failed", s["failed"]]], left=2)
    stats = _table(["output", "blocks", "probe", "unit", "n", "mean", "std", "min", "5 %", "median", "95 %", "max"],
                   [[r["output"], r["blocks"], r["probe"], r["unit"], r["n"], *(_f(r[k], ".5g", r["scale"]) for k in
                     ("mean", "std", "min", "q05", "median", "q95", "max"))] for r in result.statistics()], left=4)
    sections = [("What was varied", varied), ("Points", points),
                ("Statistics of every output over the points", "<p class='note'>Over all points (every grid value "
                 "and draw), failed points left out; p-p in µm, reductions 1 − with/without in %.</p>" + stats)]
    rows = s.get("by_rpm") or []
    if rows:
        band = bool(s["dims"].get("draw"))
        head = ["r/min", "p-p with [µm]", "p-p without [µm]", "reduction"] + (["5 %", "95 %"] if band else [])
        sections.append((f"Against speed ({s['probe']}, paper window{', median over the draws' if band else ''})",
                         _table(head, [[_f(r["rpm"], ".0f"), _f(r["ptp_paper_with_m"], ".3f", 1e6),
                                        _f(r["ptp_paper_without_m"], ".3f", 1e6), _f(r["reduction_ptp_paper"], ".2%")]
                                       + ([_f(r["reduction_ptp_paper_5"], ".2%"), _f(r["reduction_ptp_paper_95"], ".2%")]
                                          if band else []) for r in rows], left=0)))
    crit = s.get("critical_speeds") or {}
    if crit.get("damped_rpm"):
        sections.append(("Critical speeds of the linear model without blocks",
                         f"<p>damped {', '.join(f'{v:.0f}' for v in crit['damped_rpm'])} r/min; undamped "
                         f"{', '.join(f'{v:.0f}' for v in crit['undamped_rpm'])} r/min</p>"))
    return page(f"sweep — {result.title()}", sections=sections, images=images,
                captions={"sweep": "The output with and without blocks and the reduction, against the varied "
                                   "variable (median and 5–95 % band over draws), or their distributions"},
                provenance=provenance)


def sweep_statistics_lines(result) -> list:
    """The statistics table ``amb-validate sweep`` prints (the summary probe; µm and %)."""
    probe = result.summary()["probe"]
    rows = [r for r in result.statistics() if r["probe"] == probe.replace(".", " ")]
    head = (f"{'output':<22} {'blocks':<8} {'n':>4} {'mean':>10} {'std':>10} {'5 %':>10} {'median':>10} "
            f"{'95 %':>10}   ({probe}; p-p in µm, reductions in %)")
    lines = [head]
    for r in rows:
        lines.append(f"{r['output']:<22} {r['blocks']:<8} {r['n']:>4} " + " ".join(
            f"{_f(r[k], '.3g' if k == 'std' else '.5g', r['scale']):>10}" for k in ("mean", "std", "q05", "median", "q95")))
    return lines


__all__ = ["page", "identification_html", "stability_html", "sensitivity_html", "sweep_html", "save_stability",
           "save_sensitivity", "sweep_statistics_lines", "HTML_FILE"]
