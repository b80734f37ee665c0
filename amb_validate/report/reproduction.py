"""Report of the reproduction check: what ``amb-validate reproduce`` runs (:func:`check`: the study's check
with its provenance) and writes (:func:`save_reproduction`: JSON, netCDF, the figure and a self-contained
HTML page).  The check itself is :mod:`amb_validate.study.reproduce`, a lower layer that imports neither
plot nor report."""

from __future__ import annotations

import base64
import html

from amb_validate._atomic import write_atomic, write_netcdf_atomic
from amb_validate._report_folder import check_report_folder, report_folder
from amb_validate.plot import figure_png
from amb_validate.report import provenance as _prov

FILES = {"json": "reproduction.json", "netcdf": "reproduction.nc", "png": "reduction.png", "html": "report.html"}
#: the command whose report folder this is (the folder's marker names it: amb_validate._report_folder)
REPORT_COMMAND = "reproduce"


def check(names=None, *, params=None, members: int | None = None, full: bool = False, progress: bool | None = False,
          out=None):
    """:func:`amb_validate.study.reproduce.reproduce` with the provenance of the run (code and package
    versions, the scenario and parameter files with their sha256, the options): a
    :class:`~amb_validate.study.reproduce.Reproduction`.  ``out``: the report folder that
    :func:`save_reproduction` will write, checked before any work (it must not hold an input, and an
    existing folder must hold only a previous reproduction report)."""
    from pathlib import Path

    from amb_validate.model.params import load_params
    from amb_validate.study.reproduce import reproduce, resolve_scenarios

    params = load_params() if params is None else params
    scenarios = resolve_scenarios(names)
    if out is not None:
        inputs = {Path(s.path).resolve() for s in scenarios} | {Path(params.source_file).resolve()}
        check_report_folder(out, inputs, command=REPORT_COMMAND)
    result = reproduce([s.path for s in scenarios], params=params, members=members, full=full, progress=progress)
    result.provenance = _prov.collect({f"scenario {s.name}": s.path for s in scenarios}, params=params,
                                      options={"members": members, "full": full})
    return result


def reproduction_html(reproduction, png: bytes) -> str:
    e = html.escape
    blocks = "".join(f"<pre>{e(r.text())}</pre>" for r in reproduction.results)
    img = base64.b64encode(png).decode("ascii")
    return (
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>amb_validate reproduction check</title>"
        "<style>body{font-family:system-ui,sans-serif;max-width:72em;margin:2em auto;line-height:1.4}"
        "pre{background:#f7f7f7;padding:.6em;overflow-x:auto;font-size:.85em}"
        "table{border-collapse:collapse}td,th{padding:.2em .7em;border-bottom:1px solid #ddd}</style></head><body>"
        "<h1>Reproduction check of the paper's 30–35 % reduction</h1>"
        f"{reproduction._repr_html_()}<p>{e(reproduction.header())}</p>"
        f"<img alt='reduction per scenario' src='data:image/png;base64,{img}' style='max-width:100%'>"
        f"<h2>Scenarios</h2>{blocks}"
        "<p>Study, mechanisms and evidence: docs/reproduction.md in the source repository.</p>"
        f"<h2>Provenance</h2><pre>{e(str(reproduction.provenance))}</pre></body></html>"
    )


def save_reproduction(reproduction, directory) -> dict:
    """Write the four files as one folder (a temporary folder renamed into place as a whole, so an
    interrupted run leaves the previous report complete); the folder must not hold an input (scenario
    or parameter file).  Returns ``{name: Path}``."""
    d = check_report_folder(directory, _prov.input_paths(reproduction.provenance), command=REPORT_COMMAND)
    from amb_validate.plot.reproduction import plot_reproduction

    png = figure_png(plot_reproduction(reproduction))
    with report_folder(d, command=REPORT_COMMAND) as tmp:
        write_atomic(tmp / FILES["json"], reproduction.to_json())
        write_netcdf_atomic(reproduction.to_dataset(), tmp / FILES["netcdf"])
        write_atomic(tmp / FILES["png"], png)
        write_atomic(tmp / FILES["html"], reproduction_html(reproduction, png))
    return {key: d / name for key, name in FILES.items()}
