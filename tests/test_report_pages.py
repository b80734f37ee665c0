"""The HTML reports of identify, stability, sensitivity and sweep (amb_validate/report/pages.py; issue
26: these commands wrote none).

References: the properties of a self-contained report (no external reference, every figure of the
folder embedded byte for byte); the numbers in their display units against the results' SI values
(×1e6 for µm: a unit slip fails); the sweep's statistics against numpy on the stored points."""

from __future__ import annotations

import base64
import html as html_lib
import math
import re

import numpy as np
import pytest
from click.testing import CliRunner

from amb_validate.cli import cli
from amb_validate.model.params import load_params


def _self_contained(text: str) -> None:
    assert text.startswith("<!DOCTYPE html>") and text.rstrip().endswith("</html>")
    assert not re.search(r"(src|href)\s*=\s*['\"](https?:|//|file:)", text), "external reference"
    assert "<script" not in text


def _embedded(text: str) -> list[bytes]:
    return [base64.b64decode(m) for m in re.findall(r"data:image/png;base64,([A-Za-z0-9+/=]+)", text)]


def _cells(text: str, first: str) -> list[str]:
    """The cells of the table row whose first cell is ``first``."""
    for row in re.findall(r"<tr>(.*?)</tr>", text, flags=re.S):
        cells = [html_lib.unescape(c) for c in re.findall(r"<t[dh][^>]*>(.*?)</t[dh]>", row, flags=re.S)]
        if cells and cells[0] == first:
            return cells
    raise AssertionError(f"no row {first!r}")


def test_stability_folder_has_a_report_with_every_figure(tmp_path):
    from amb_validate.stability import stability

    res = stability(load_params(), rpm=12000.0, rpm_range=(2000.0, 16000.0, 8))
    files = res.save(tmp_path / "st")
    text = files["html"].read_text(encoding="utf-8")
    _self_contained(text)
    pngs = sorted(p.read_bytes() for p in (tmp_path / "st").glob("*.png"))
    assert sorted(_embedded(text)) == pngs and len(pngs) == 6
    row = _cells(text, "left x")
    assert float(row[1]) == pytest.approx(res.peaks["left_x"]["peak"], rel=1e-3)
    assert float(row[3]) == pytest.approx(res.peaks["left_x"]["frequency_hz"], rel=1e-3)
    assert "ζ" in text and "Campbell crossings" in text


def test_sensitivity_folder_has_a_report(tmp_path):
    from pathlib import Path

    from amb_validate.stability.measured import sensitivity_files

    est = sensitivity_files(Path(__file__).resolve().parents[1] / "data" / "recordings" / "inject_chirp_12k_blocks_leftx.tdms")
    files = est.save(tmp_path / "se")
    text = files["html"].read_text(encoding="utf-8")
    _self_contained(text)
    assert _embedded(text) == [(tmp_path / "se" / "sensitivity.png").read_bytes()]
    row = _cells(text, "left x")
    assert float(row[1]) == pytest.approx(est.peaks["left_x"]["peak"], rel=1e-3) and row[4] == "A"


def test_identify_report_shows_the_estimates_in_micrometres(tmp_path):
    from pathlib import Path

    from amb_validate.ident import identify
    from amb_validate.records import load_record

    rec = load_record(Path(__file__).resolve().parents[1] / "data" / "recordings" / "rig12k_noblocks.tdms")
    r = identify(rec, load_params(), method="linearised", progress=False, window=(0.0, 0.1))
    files = r.export(tmp_path / "i")
    text = files["html"].read_text(encoding="utf-8")
    _self_contained(text)
    assert _embedded(text) == [(tmp_path / "i" / "identification.png").read_bytes()]
    row = _cells(text, "unbalance_eccentricity")
    assert float(row[1].split()[0]) == pytest.approx(r.value("unbalance_eccentricity") * 1e6, rel=1e-4)
    assert row[1].endswith("µm") and row[4] == "yes"
    assert "mean NIS, second half" in text


@pytest.fixture(scope="module")
def mc_sweep(tmp_path_factory):
    """A Monte-Carlo sweep on the command line: 2 speeds × 3 draws of the block half span and the unbalance
    (which spreads the p-p: quantiles that differ), 20 ms each."""
    out = tmp_path_factory.mktemp("sw") / "out"
    result = CliRunner().invoke(cli, ["sweep", "--rpm", "9000,12000", "--param", "rotor__block_half_span=uniform:0.06:0.15",
                                      "--param", "rotor__unbalance_eccentricity=uniform:4e-6:12e-6",
                                      "--draws", "3", "--seed", "4", "--t-end", "0.02", "--engine", "serial",
                                      "--out", str(out)])
    assert result.exit_code == 0, result.output
    from amb_validate.sweep import open_sweep

    return result.stdout, out, open_sweep(out / "sweep.nc")


def test_a_sweep_report_names_what_it_varies_and_tabulates_every_output(mc_sweep):
    """Reference: numpy on the stored points (mean, sample std, quantiles) in µm and %."""
    _stdout, out, res = mc_sweep
    text = (out / "report.html").read_text(encoding="utf-8")
    _self_contained(text)
    assert _embedded(text) == [(out / "sweep.png").read_bytes()]
    assert "rotor__block_half_span" in text and "uniform 0.06–0.15" in text and "9000, 12000" in text
    ds = res.to_dataset()
    rows = {(r["output"], r["blocks"], r["probe"]): r for r in res.statistics()}
    assert len(rows) == 4 * (3 * 2 + 3)  # 4 probes x (3 outputs with/without + 3 reductions)
    v = ds["ptp_paper"].sel(blocks="with", plane="right", axis="y").values.ravel()
    r = rows[("ptp_paper", "with", "right y")]
    assert r["n"] == 6 and r["mean"] == pytest.approx(v.mean()) and r["std"] == pytest.approx(v.std(ddof=1))
    assert np.ptp(v) > 0.1 * v.mean()  # a spread the quantiles can show
    assert (r["q05"], r["median"], r["q95"]) == pytest.approx(tuple(np.quantile(v, (0.05, 0.5, 0.95))))
    cells = [c for c in re.findall(r"<tr>(.*?)</tr>", text, flags=re.S) if ">ptp_paper<" in c and ">right y<" in c
             and ">with<" in c]
    shown = [float(x) for x in re.findall(r"<td>([-\d.e+]+)</td>", cells[0])]
    assert shown[1] == pytest.approx(v.mean() * 1e6, rel=1e-4)  # µm
    red = ds["reduction_1x"].sel(plane="left", axis="x").values.ravel()
    assert rows[("reduction_1x", "", "left x")]["median"] == pytest.approx(np.median(red))


def test_a_monte_carlo_sweep_prints_statistics_and_its_title_names_the_variable(mc_sweep):
    stdout, _out, res = mc_sweep
    assert ("sweep: speed map: rpm 9000, 12000 × Monte-Carlo over rotor__block_half_span (uniform 0.06–0.15), "
            "rotor__unbalance_eccentricity (uniform 4e-06–1.2e-05), 3 draws") in stdout
    line = next(ln for ln in stdout.splitlines() if ln.startswith("ptp_paper") and " with " in ln)
    v = res.to_dataset()["ptp_paper"].sel(blocks="with", plane="left", axis="x").values.ravel()
    assert float(line.split()[3]) == pytest.approx(v.mean() * 1e6, rel=1e-4)  # the mean, µm
    title = res.plot()._suptitle.get_text()
    assert "rotor__block_half_span" in title and "uniform 0.06–0.15" in title
    assert math.isfinite(float(line.split()[4]))
