"""report/runup.py: the run-up report folder's self-contained report.html (issue 14 B).

Reference: the folder's own separately written files — every PNG written beside report.html must be in
it byte for byte, every critical speed of runup.json in its tables, every note and the input file's
sha256 (computed here with hashlib) in it — and the HTML itself: no external reference."""

from __future__ import annotations

import base64
import hashlib
import json
import re
from html import escape as html_escape
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
RUNUP = REPO / "data" / "recordings" / "runup_2k_20k_noblocks.tdms"


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    from amb_validate.runup import runup_files

    out = tmp_path_factory.mktemp("runup") / "report"
    runup_files(RUNUP, simulate=True, run_in=0.1, window=(0.0, 0.4), waterfall_lines=8, out=out)
    return out


def test_report_html_embeds_every_figure_of_the_folder(folder):
    html = (folder / "report.html").read_text(encoding="utf-8")
    pngs = sorted(folder.glob("*.png"))
    assert {"bode", "polar", "centreline", "waterfall", "waterfall_sim", "trends"} <= {p.stem for p in pngs}
    embedded = re.findall(r"src='data:image/png;base64,([^']+)'", html)
    assert sorted(base64.b64decode(e) for e in embedded) == sorted(p.read_bytes() for p in pngs)
    assert "</figcaption>" in html and ".png: </figcaption>" not in html  # every figure has its caption


def test_report_html_holds_the_tables_notes_and_provenance(folder):
    html = (folder / "report.html").read_text(encoding="utf-8")
    doc = json.loads((folder / "runup.json").read_text())
    for role in ("measured", "simulated"):
        for c in doc[role]["critical_speeds"]:
            assert f"<td class=\"l\">{c['plane']} {c['axis']}</td><td class=\"l\">{c['method']}</td>" in html
            assert f"{c['phase_change_deg']:.1f}" in html
    for c in doc["closed_form"]["crossings"]:
        assert f"{c['speed_rpm']:.0f}" in html
    for note in doc["notes"]:
        assert html_escape(note, quote=True) in html
    assert hashlib.sha256(RUNUP.read_bytes()).hexdigest() in html
    assert doc["provenance"]["versions"]["numpy"] in html
    assert "Synthetic recording, not a measurement" in html          # the file says it is synthetic


def test_report_html_is_self_contained(folder):
    html = (folder / "report.html").read_text(encoding="utf-8")
    assert not re.search(r"""(src|href)\s*=\s*['"](?!data:)""", html)
    assert "<link" not in html and "<script" not in html
