"""Report of the reproduction check: JSON, netCDF, the figure and a self-contained HTML page."""

from __future__ import annotations

import base64
import html

from amb_validate.plot import figure_png
from amb_validate.report.files import output_dir, write_atomic, write_netcdf_atomic

FILES = {"json": "reproduction.json", "netcdf": "reproduction.nc", "png": "reduction.png", "html": "report.html"}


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
        f"<p>{e(reproduction.header())}</p>{reproduction._repr_html_()}"
        f"<img alt='reduction per scenario' src='data:image/png;base64,{img}' style='max-width:100%'>"
        f"<h2>Scenarios</h2>{blocks}"
        "<p>Study, mechanisms and evidence: docs/reproduction.md in the source repository.</p>"
        f"<h2>Provenance</h2><pre>{e(str(reproduction.provenance))}</pre></body></html>"
    )


def save_reproduction(reproduction, directory) -> dict:
    """Write the four files into ``directory`` (created if missing), each atomically; returns {name: path}."""
    d = output_dir(directory)
    fig = reproduction.plot()
    png = figure_png(fig)
    written = {
        "json": write_atomic(d / FILES["json"], reproduction.to_json()),
        "netcdf": write_netcdf_atomic(reproduction.to_dataset(), d / FILES["netcdf"]),
        "png": write_atomic(d / FILES["png"], png),
    }
    written["html"] = write_atomic(d / FILES["html"], reproduction_html(reproduction, png))
    return written
