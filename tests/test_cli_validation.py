"""The budget's options on the command line (amb_validate/cli/_validation.py) and where the members run.

References: DESIGN.md's error rule (one line, exit 2), the issue's JSON contract (``validation``: a list of
entries with quantity, channel, E, u_num, u_input, u_D, u_val, k, verdict), and determinism: the members
are drawn in the client and each is one deterministic simulation, so an external dask scheduler with a
worker (started here, as a cluster would be) must give the serial budget bit for bit.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from amb_validate.cli import cli

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "data" / "recordings"
REC = DATA / "rig12k_noblocks.tdms"


def run(*args):
    result = CliRunner().invoke(cli, [*map(str, args)])
    return result.exit_code, result.output


@pytest.mark.parametrize("args, message", [
    (["--members", "2"], "--members 2"),
    (["--members", "1e9"], "over the limit"),
    (["--coverage", "0"], "--coverage"),
    (["--coverage", "nan"], "--coverage"),
])
def test_bad_budget_options_are_one_clean_line(args, message):
    code, out = run("compare", REC, "--sim", *args)
    assert code == 2 and message in out and "Traceback" not in out


def test_unbalance_from_and_identified_exclude_each_other():
    code, out = run("compare", REC, "--sim", "--identified", "--unbalance-from", DATA / "rig12k_blocks.tdms")
    assert code == 2 and "exclude each other" in out


def test_compare_json_holds_the_entries():
    code, out = run("compare", REC, "--sim", "--window", "0.02:0.1", "--members", "6", "--json")
    assert code == 0, out
    doc = json.loads(out)
    entries = doc["validation"]
    assert entries and all({"quantity", "channel", "E", "u_num", "u_input", "u_D", "u_val", "k", "verdict"} <= set(e)
                           for e in entries)
    assert {e["verdict"] for e in entries} <= {"consistent", "model error", "not comparable"}
    assert doc["provenance"]["validation"]["settings"]["members"] == 6


def test_compare_prints_the_table_and_no_validation_skips_it():
    code, out = run("compare", REC, "--sim", "--window", "0.02:0.06", "--members", "4")
    assert code == 0 and "validation (ASME V&V 20)" in out and "mean_position" in out
    code, out = run("compare", REC, "--sim", "--window", "0.02:0.06", "--no-validation")
    assert code == 0 and "validation (ASME V&V 20)" not in out


def test_sensitivity_model_gets_a_budget(tmp_path):
    code, out = run("sensitivity", DATA / "inject_multisine_12k_noblocks.tdms", "--model", "--members", "8",
                    "--out", tmp_path / "s")
    assert code == 0, out
    assert "sensitivity_peak" in out and "validation (ASME V&V 20)" in out
    doc = json.loads((tmp_path / "s" / "sensitivity.json").read_text())
    assert {e["quantity"] for e in doc["validation"]} == {"sensitivity_peak", "sensitivity_peak_frequency"}
    assert (tmp_path / "s" / "validation.png").is_file()


@pytest.mark.slow
def test_unbalance_identified_on_another_recording_validates_the_1x(tmp_path):
    """The bundled recordings are one rotor (the same model): the unbalance identified on the run without
    blocks is known for the run with blocks, and its 1X and p-p are validated with that interval."""
    params = tmp_path / "copy.toml"  # not the recordings' own file: their unbalance is not known otherwise
    from amb_validate.model.params import DEFAULT_PARAMS_FILE

    params.write_text(DEFAULT_PARAMS_FILE.read_text() + "\n# a copy\n")
    code, out = run("compare", DATA / "rig12k_blocks.tdms", "--sim", "--params", params, "--members", "8",
                    "--unbalance-from", REC, "--json")
    assert code == 0, out
    doc = json.loads(out)
    names = {e["quantity"]: e for e in doc["validation"]}
    assert {"amplitude_1x", "phase_1x", "ptp"} <= set(names)
    assert names["amplitude_1x"]["status"] == "validated"
    sources = {i["name"]: i["source"] for i in doc["provenance"]["validation"]["inputs"]}
    assert "identified on" in sources["table2.unbalance_eccentricity"]
    assert any("--unbalance-from" in n for n in doc["options"]["notes"])


@pytest.fixture
def dask_cluster(tmp_path):
    """An external ``dask scheduler`` and one ``dask worker`` (this tree on its path), as on a cluster."""
    pytest.importorskip("distributed")
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    exe = Path(sys.executable).parent / "dask"
    if not exe.exists():
        pytest.skip("the dask command is not installed")
    info = tmp_path / "scheduler.json"
    sched = subprocess.Popen([str(exe), "scheduler", "--scheduler-file", str(info), "--port", "0",
                              "--dashboard-address", ":0", "--no-show"], env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = None
    try:
        for _ in range(300):
            if info.exists() and info.stat().st_size:
                break
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        worker = subprocess.Popen([str(exe), "worker", "--scheduler-file", str(info), "--nthreads", "1",
                                   "--no-dashboard"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        yield address
    finally:
        for proc in (worker, sched):
            if proc is not None:
                proc.terminate()
                try:
                    proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    proc.kill()


@pytest.mark.slow
def test_serial_and_an_external_dask_scheduler_give_identical_budgets(dask_cluster):
    args = ["compare", REC, "--sim", "--window", "0.02:0.12", "--members", "8", "--json"]
    code, serial = run(*args)
    assert code == 0, serial
    code, dask = run(*args, "--scheduler", dask_cluster)
    assert code == 0, dask
    a, b = json.loads(serial), json.loads(dask)
    assert a["provenance"]["validation"]["settings"]["engine"] == "serial"
    assert b["provenance"]["validation"]["settings"]["engine"] == "dask"
    keys = ("quantity", "channel", "S", "D", "E", "u_num", "u_input", "u_D", "u_val", "verdict", "indices")
    assert [{k: e[k] for k in keys} for e in a["validation"]] == [{k: e[k] for k in keys} for e in b["validation"]]
