"""Every output made from a synthetic recording says so (issue 26, new user: "synthetic" was missing from
sensitivity's txt/json, identify's output and JSON, runup's stdout and compare's PNG titles).

Reference: the recording's own ``synthetic`` property (data/recordings/README.md: every bundled file is
made by the rig emulator and says so in its properties), and a dataset without it, whose outputs must not
say it."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner

import amb_validate as av
from amb_validate.cli import cli
from amb_validate.synthetic import LINE_PREFIX, synthetic_line, synthetic_text

DATA = Path(__file__).resolve().parents[1] / "data" / "recordings"


def test_the_property_reads_the_same_from_a_value_a_dict_and_a_dataset():
    said = "yes: made by amb_validate rig emulator 0.1.0; not a measurement"
    ds = xr.Dataset(attrs={"synthetic": said})
    assert synthetic_text(said) == synthetic_text({"synthetic": said}) == synthetic_text(ds) \
        == "made by amb_validate rig emulator 0.1.0; not a measurement"
    assert synthetic_line(ds) == f"{LINE_PREFIX}: made by amb_validate rig emulator 0.1.0; not a measurement"
    for no in (None, "", "no", "0", xr.Dataset(), {"kind": "measured"}):
        assert synthetic_text(no) is None and synthetic_line(no) is None


def test_sensitivity_text_json_and_report_say_synthetic(tmp_path):
    from amb_validate.stability.measured import sensitivity_files

    est = sensitivity_files(DATA / "inject_multisine_12k_noblocks.tdms")
    files = est.save(tmp_path / "s")
    assert LINE_PREFIX in files["table"].read_text(encoding="utf-8")
    assert json.loads(files["json"].read_text(encoding="utf-8"))["synthetic"].startswith("made by amb_validate rig emulator")
    assert "Synthetic recording" in files["html"].read_text(encoding="utf-8")
    assert "SYNTHETIC" in est.plot().axes[0].get_title()
    est.synthetic = ""  # the same estimate of a measurement: none of it
    assert LINE_PREFIX not in est.table() and est.to_dict()["synthetic"] is None


def test_identify_summary_json_report_and_figure_say_synthetic(tmp_path):
    from amb_validate.ident import identify
    from amb_validate.records import load_record

    r = identify(load_record(DATA / "rig12k_blocks.tdms"), av.load_params(), method="linearised", progress=False)
    assert r.summary().splitlines()[1].strip().startswith(LINE_PREFIX)
    doc = json.loads(r.to_json())
    assert doc["synthetic"] and doc["info"]["synthetic"] == doc["synthetic"]
    files = r.export(tmp_path / "i")
    assert "Synthetic recording" in files["html"].read_text(encoding="utf-8")
    title = r.plot()._suptitle.get_text()
    assert "SYNTHETIC" in title and "/" not in title.split("\n")[0]  # the file's name, not its absolute path


def test_runup_stdout_says_synthetic_and_spells_micrometres_as_compare_does():
    """Also issue 26: runup printed "um" where compare prints "µm" (one spelling on stdout)."""
    result = CliRunner().invoke(cli, ["runup", str(DATA / "runup_2k_20k_noblocks.tdms"), "--unbalance-angle", "0",
                                      "--waterfall-lines", "0"])
    assert result.exit_code == 0, result.output
    out = result.stdout
    assert LINE_PREFIX in out and "µm" in out
    assert not re.search(r"\bum\b", out), [line for line in out.splitlines() if re.search(r"\bum\b", line)]


@pytest.fixture(scope="module")
def synthetic_comparison():
    return av.compare_files(DATA / "rig12k_blocks.tdms", baseline=DATA / "rig12k_noblocks.tdms", simulate=True,
                            window=(0.02, 0.1))


def test_every_compare_figure_title_says_synthetic(synthetic_comparison):
    """... on a second title line that the axes make room for (no text over another)."""
    from helpers import overlapping_texts

    figs = synthetic_comparison.plot()
    for name, fig in figs.items():
        assert "SYNTHETIC" in fig._suptitle.get_text(), name
        assert overlapping_texts(fig) == [], name
        labels = [t.get_text() for leg in fig.legends + [a.get_legend() for a in fig.axes if a.get_legend()]
                  for t in leg.get_texts()]
        assert any(lab.startswith("synthetic measured") for lab in labels), (name, labels)


def test_a_measurement_s_figures_do_not(synthetic_comparison):
    """The same records with the property removed (a measurement): no figure says synthetic."""
    meas = av.load_record(DATA / "rig12k_blocks.tdms")
    meas.attrs.pop("synthetic")
    sim = av.simulate_matched(meas, av.load_params(options={"amb_force_law": "pid_nonlinear"})).to_dataset()
    cmp = av.compare(meas.sel(time=slice(0.0, 0.1)), sim.sel(time=slice(0.0, 0.1)))
    for name, fig in cmp.plot().items():
        assert "SYNTHETIC" not in fig._suptitle.get_text(), name
    assert np.isfinite(cmp.metrics["measured"]["ptp_m"]["left"]["x"])
