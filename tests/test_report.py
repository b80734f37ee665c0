"""Comparison.save(): the files, atomic writes, self-contained HTML, provenance, never overwriting inputs."""

from __future__ import annotations

import base64
import hashlib
import json
import math
import os
import re

import numpy as np
import pytest
import xarray as xr

from amb_validate.compare import Comparison, compare
from amb_validate.errors import InputError
from amb_validate.report import files as report_files
from amb_validate.report.provenance import collect, sha256_file

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def make_record(scale=1.0, *, fs=10000.0, t_end=0.06, kind="measured", seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(t_end * fs))) / fs
    phi = 2 * np.pi * 200.0 * t + 0.3
    x = np.empty((t.size, 2, 2))
    for p, (a, b, sag) in enumerate([(20e-6, 12e-6, -15e-6), (10e-6, 8e-6, -12e-6)]):
        x[:, p, 0] = sag + scale * a * np.cos(phi - 0.4)
        x[:, p, 1] = sag + scale * b * np.sin(phi - 0.4)
    x += 0.1e-6 * rng.standard_normal(x.shape)
    return xr.Dataset({"displacement": (("time", "plane", "axis"), x, {"units": "m"}),
                       "rotor_angle": ("time", phi)},
                      coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                      attrs={"sample_rate": fs, "speed_rpm": 12000.0, "kind": kind})


@pytest.fixture(scope="module")
def comparison():
    return compare(make_record(), make_record(1.1, kind="simulated"), baseline_measured=make_record(1.4, seed=1),
                   baseline_simulated=make_record(1.6, kind="simulated", seed=2), tolerances={"ptp_rel": 0.2})


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """One report, saved once for the module (rendering four figures takes a few seconds)."""
    tmp = tmp_path_factory.mktemp("report")
    src = tmp / "measured.nc"
    make_record().to_netcdf(src)
    m = xr.load_dataset(src)
    m.attrs["source_file"] = str(src)
    cmp = compare(m, make_record(1.1, kind="simulated"), baseline_measured=make_record(1.4, seed=1),
                  baseline_simulated=make_record(1.6, kind="simulated", seed=2), tolerances={"ptp_rel": 0.2})
    prov = collect({"measured": src}, options={"note": "test"}, argv=["amb-validate", "compare", str(src)])
    out = tmp / "new" / "report"  # created with parents
    written = cmp.save(out, provenance=prov)
    return {"cmp": cmp, "written": written, "out": out, "digest": hashlib.sha256(src.read_bytes()).hexdigest(),
            "src": src}


def test_save_writes_every_file_and_no_temp_files(saved):
    out, written, cmp = saved["out"], saved["written"], saved["cmp"]
    names = sorted(os.listdir(out))
    assert names == sorted([".amb-validate-report.json", "comparison.json", "comparison.nc", "report.html",
                            "traces.png", "orbits.png",
                            "spectra.png", "ptp_per_revolution.png", "full_spectrum.png", "filtered_orbits.png"])
    for name in names:  # the report folder's marker (issue 26) is the one hidden file
        assert (name == ".amb-validate-report.json" or not name.startswith(".")) and not name.endswith(".tmp")
    for key in ("traces", "orbits", "spectra", "ptp_per_revolution", "full_spectrum", "filtered_orbits"):
        assert written[key].read_bytes().startswith(PNG_MAGIC)
    back = Comparison.from_json(written["json"].read_text(encoding="utf-8"))
    assert back.metrics == json.loads(cmp.to_json())["metrics"]
    assert xr.load_dataset(written["netcdf"]).attrs["schema"] == "amb_validate.compare/1"


def test_html_is_self_contained(saved):
    html = saved["written"]["html"].read_text(encoding="utf-8")
    refs = re.findall(r"""(?:src|href)\s*=\s*["']([^"']*)["']""", html, flags=re.I)
    assert refs and all(r.startswith("data:image/png;base64,") for r in refs)
    assert not re.search(r"<link|<script|@import|url\(", html, flags=re.I)
    assert not re.search(r"https?://", html)
    for r in refs:  # every image decodes to a PNG
        assert base64.b64decode(r.split(",", 1)[1]).startswith(PNG_MAGIC)
    assert len(refs) == 6  # traces, orbits, spectra, p-p per revolution, full spectrum, filtered orbits
    assert "PASS" in html and "~30 %" in html and "~35 %" in html  # verdict and the paper's values


def test_provenance_in_html_and_json(saved):
    d = json.loads(saved["written"]["json"].read_text(encoding="utf-8"))
    assert d["provenance"]["inputs"]["measured"] == {"path": str(saved["src"]), "sha256": saved["digest"]}
    for pkg in ("python", "numpy", "scipy", "xarray", "numba", "amb_validate"):
        assert pkg in d["provenance"]["versions"]
    assert d["provenance"]["command_line"][:2] == ["amb-validate", "compare"]
    html = saved["written"]["html"].read_text(encoding="utf-8")
    assert saved["digest"] in html and "created (UTC)" in html


def test_never_overwrites_an_input_file(tmp_path):
    src = tmp_path / "comparison.json"  # an input that happens to carry an output's name
    src.write_text("precious", encoding="utf-8")
    cmp = compare(make_record(), make_record(1.1, kind="simulated"))
    cmp.sources["measured"] = str(src)
    with pytest.raises(InputError, match="must not hold inputs"):
        cmp.save(tmp_path)
    assert src.read_text(encoding="utf-8") == "precious"
    assert os.listdir(tmp_path) == ["comparison.json"]  # nothing else written either


def test_write_atomic_leaves_no_temp_file_and_keeps_the_old_file_on_failure(tmp_path, monkeypatch):
    target = tmp_path / "a.txt"
    report_files.write_atomic(target, "one")
    assert target.read_text() == "one"

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(report_files.write_atomic.__globals__["os"], "replace", broken_replace)
    with pytest.raises(OSError):
        report_files.write_atomic(target, "two")
    assert target.read_text() == "one"
    assert os.listdir(tmp_path) == ["a.txt"]


def test_output_dir_that_is_a_file_is_a_clean_error(tmp_path, comparison):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(InputError, match="not a directory"):
        comparison.save(f)


def test_sha256_file_and_missing_file(tmp_path):
    p = tmp_path / "b"
    p.write_bytes(b"abc")
    assert sha256_file(p) == hashlib.sha256(b"abc").hexdigest()
    assert sha256_file(tmp_path / "missing") is None


def test_figures_use_display_units(comparison):
    from amb_validate.plot.compare import ptp_per_revolution, trace_overlay

    figs = {"traces": trace_overlay(comparison), "ptp_per_revolution": ptp_per_revolution(comparison)}
    labels = [ax.get_ylabel() + ax.get_xlabel() for fig in figs.values() for ax in fig.axes]
    assert any("[µm]" in s for s in labels) and any("[ms]" in s for s in labels)
    # the trace plot shows the first 5 revolutions: 25 ms at 12 000 r/min
    ax = figs["traces"].axes[0]
    x = ax.lines[0].get_xdata()
    assert x[0] == 0.0 and x[-1] < 25.0 and x[-1] > 24.0
    # the measured trace is the record in µm
    measured_line = [ln for ln in ax.lines if ln.get_label() == "measured"][0]
    y0 = comparison.aligned["measured"]["displacement"].sel(plane="left", axis="x").values[0]
    assert measured_line.get_ydata()[0] == pytest.approx(y0 * 1e6)


def test_plots_after_json_round_trip_only_need_the_numbers(comparison):
    from amb_validate.plot.compare import figure_names

    assert figure_names(comparison) == ["traces", "orbits", "spectra", "ptp_per_revolution", "full_spectrum",
                                        "filtered_orbits"]
    back = Comparison.from_json(comparison.to_json())
    assert figure_names(back) == ["ptp_per_revolution"]


def test_table_shows_micrometres_degrees_and_percent(comparison):
    text = comparison.table()
    assert "p-p [µm]" in text and "1X phase lag [deg]" in text and "+10.0 %" in text
    assert "verdict: PASS" in text
    only = comparison.table(["left.x"])
    assert "right x" not in only and "left x" in only
    assert not any(math.isnan(float(v)) for v in re.findall(r"[-+]?\d+\.\d+", text))


def test_peak_decimation_keeps_the_lines():
    from amb_validate.plot.compare import _peak_decimate

    f = np.arange(100_000.0)
    y = np.full(f.size, 1e-3)
    y[[12_345, 67_890]] = [5.0, 2.0]
    fd, yd = _peak_decimate(f, y, n_max=1000)
    assert fd.size <= 1000
    assert 12_345.0 in fd and 67_890.0 in fd and yd.max() == 5.0


def test_quality_flags_of_the_inputs_are_shown():
    m = make_record()
    m.attrs["quality_flags"] = json.dumps({"Displacement/left_x": {"samples": 600, "clipped": {"count": 3},
                                                                   "nan": {"count": 0}}})
    cmp = compare(m, make_record(1.1, kind="simulated"))
    assert cmp.options["quality_flags"]["measured"] == {"Displacement/left_x": {"clipped": 3}}
    assert "quality flags: Displacement/left_x: clipped 3" in cmp.table()


def test_a_synthetic_recording_is_named_synthetic_in_the_report_header():
    """Issue 14 D. Reference: the recording's own ``synthetic`` property (what the file says about
    itself) must appear in the HTML header and the text table; a measurement gets no such banner."""
    from amb_validate.report.html import render_html

    said = "yes: made by amb_validate rig emulator 0.1.0 from a simulation; not a measurement"
    meas = make_record().assign_attrs(synthetic=said)
    cmp = compare(meas, make_record(1.1, kind="simulated"))
    page = render_html(cmp, {}, provenance={})
    head = page[:page.index("<h2>")]
    assert "Synthetic recording, not a measurement" in head and "made by amb_validate rig emulator 0.1.0" in head
    assert "SYNTHETIC, not a measurement: made by amb_validate rig emulator" in cmp.table()
    plain = render_html(compare(make_record(), make_record(1.1, kind="simulated")), {}, provenance={})
    assert "Synthetic" not in plain
