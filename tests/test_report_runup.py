"""report/runup.py: the run-up report folder's self-contained report.html (issue 14 B).

References: a run-up document written by hand (its numbers and units known: the critical-speed and
closed-form tables must show them under their headers); the folder's own separately written files --
every PNG written beside report.html must be in it byte for byte, every critical speed of runup.json in
its tables, every note and the input file's sha256 (computed here with hashlib) in it; and the HTML
itself: no external reference."""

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


def _hand_made_document():
    """A run-up document written here (not by runup): one probe with a critical at 9 000 r/min, a 1X peak of
    12.34 µm (1.234e-5 m), half-power speeds N1 = 8 500 and N2 = 9 400 r/min (AF = 9 000/900 = 10), the
    in-phase lags 5° (left x) and 95° (left y); a closed form with a lightly and a heavily damped mode."""
    info = {"source_file": "hand.tdms", "kind": "measured", "synthetic": "", "direction": "run-up",
            "speed_start_rpm": 2000.0, "speed_end_rpm": 12000.0, "speed_min_rpm": 2000.0, "speed_max_rpm": 12000.0,
            "n_points": 100, "duration_s": 10.0, "in_phase_lags": {"left.x": {"lag_deg": 5.0}, "left.y": {"lag_deg": 95.0}}}
    crit = {"plane": "left", "axis": "y", "method": "peak", "speed_peak_rpm": 9000.0, "amplitude_peak_m": 1.234e-5,
            "n1_rpm": 8500.0, "n2_rpm": 9400.0, "amplification_factor": 10.0, "speed_phase_rpm": 9050.0,
            "phase_change_deg": 171.5, "phase_reference": "in-phase lag", "note": ""}
    measured = {"info": info, "options": {"revolutions_per_point": 1, "unbalance_angle_deg": None},
                "critical_speeds": [crit]}
    closed = {"law": "pid", "range_rpm": [2000.0, 12000.0],
              "crossings": [{"speed_rpm": 8874.0, "whirl": "forward", "damping_ratio": 0.05, "amplification_estimate": 10.0},
                            {"speed_rpm": 9500.0, "whirl": "backward", "damping_ratio": 0.4, "amplification_estimate": 1.25}]}
    return {"measured": measured, "simulated": None, "closed_form": closed, "notes": [], "provenance": {}}


def _cells(html, first):
    """The cells of the table row whose first cell is ``first``."""
    row = re.search(rf"<tr><td class=\"l\">{re.escape(first)}</td>(.*?)</tr>", html).group(1)
    return [re.sub(r"<[^>]+>", "", c) for c in re.findall(r"<td[^>]*>.*?</td>", row)]


def test_critical_speed_table_of_a_hand_made_document():
    """The table's cells are the document's numbers in the units of the header: 1X peak 12.34 [µm] (from
    1.234e-5 m), N1 8500 and N2 9400 in their columns, AF 10.00, the in-phase lag of the row's own probe
    (left y: 95.0°); the closed form's heavily damped mode (AF 1.25 < 2.5) alone is marked critically
    damped (API 684), and the section is there.  Fails with mm written under µm, N1/N2 swapped, the other
    probe's lag, the note on the wrong modes or the closed form left out."""
    from amb_validate.report.runup import runup_html

    html = runup_html(_hand_made_document(), {})
    head = re.search(r"<th class=\"l\">probe</th>.*?</tr>", html).group(0)
    assert "1X peak [µm]" in head
    cells = _cells(html, "left y")
    assert cells == ["peak", "9000", "12.34", "8500", "9400", "10.00", "9050", "171.5", "95.0", "in-phase lag"]
    assert "<h2>Closed form</h2>" in html
    rows = re.findall(r"<tr><td>(\d+)</td><td>(\w+)</td><td>([\d.]+)</td><td>([\d.]+)</td><td>(.*?)</td></tr>", html)
    assert [(r[0], r[4]) for r in rows] == [("8874", ""), ("9500", "&lt; 2.5: critically damped (API 684)")]


def test_synthetic_recording_is_named_in_the_record_table():
    """A document whose recording says it is synthetic (the file's property "yes: ...") shows it in the record
    table and in the banner; a measured one shows neither."""
    from amb_validate.report.runup import runup_html

    doc = _hand_made_document()
    doc["measured"]["info"]["synthetic"] = "yes: amb_validate emulator, seed 5"
    html = runup_html(doc, {})
    assert _cells(html, "synthetic") == ["yes: amb_validate emulator, seed 5"]
    assert "Synthetic recording, not a measurement" in html
    plain = runup_html(_hand_made_document(), {})
    assert '<td class="l">synthetic</td>' not in plain and "Synthetic recording" not in plain
