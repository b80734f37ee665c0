"""``amb_validate._atomic``: outputs never overwrite inputs (every path resolved, every input against every
output), report folders replaced as a whole, SIGTERM cleaned up like Ctrl-C.  Each test failed before
the fix it guards (the check compared ``absolute()`` paths; report files were written one by one into the
folder; SIGTERM was not handled)."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap

import pytest
from click.testing import CliRunner

from amb_validate._atomic import atomic_folder, check_outputs
from amb_validate.cli import cli
from amb_validate.errors import InputError


def run(*args):
    result = CliRunner().invoke(cli, [*map(str, args)])
    if result.exception and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result


# --- check_outputs ---------------------------------------------------------------------------------

def test_dotdot_and_symlinks_do_not_get_past_the_input_check(tmp_path):
    (tmp_path / "x").mkdir()
    params = tmp_path / "x" / "p.toml"
    params.write_text("precious")
    (tmp_path / "link.toml").symlink_to(params)
    for out in (tmp_path / "x" / ".." / "x" / "p.toml", tmp_path / "link.toml"):
        with pytest.raises(InputError, match=r"would overwrite the input --params"):
            check_outputs({"--out": out}, {"--params": tmp_path / "y" / ".." / "x" / "p.toml"}, overwrite=True)
    assert params.read_text() == "precious"


def test_two_outputs_naming_one_file_and_other_refusals(tmp_path):
    with pytest.raises(InputError, match="name the same file"):
        check_outputs({"--out": tmp_path / "a.tdms", "--rig-out": tmp_path / "." / "a.tdms"})
    with pytest.raises(InputError, match="does not exist"):
        check_outputs({"--out": tmp_path / "missing" / "a.nc"})
    with pytest.raises(InputError, match="is a directory"):
        check_outputs({"--out": tmp_path})
    (tmp_path / "old.nc").write_text("x")
    with pytest.raises(InputError, match="file exists"):
        check_outputs({"--out": tmp_path / "old.nc"})
    assert check_outputs({"--out": tmp_path / "old.nc"}, overwrite=True)["--out"] == (tmp_path / "old.nc").resolve()


def test_simulate_refuses_to_overwrite_its_parameter_file_through_dotdot(tmp_path, monkeypatch):
    """The issue's case: `simulate --params ../x/p.toml --out x/p.toml --overwrite` replaced the
    parameter file with netCDF.  Refused before the run now."""
    from amb_validate.model.params import DEFAULT_PARAMS_FILE

    (tmp_path / "x").mkdir()
    (tmp_path / "work").mkdir()
    params = tmp_path / "x" / "p.toml"
    params.write_bytes(DEFAULT_PARAMS_FILE.read_bytes())
    monkeypatch.chdir(tmp_path / "work")
    r = run("simulate", "--params", "../x/p.toml", "--out", "../work/../x/p.toml", "--overwrite")
    assert r.exit_code == 2 and "would overwrite the input parameter file --params" in r.stderr
    assert params.read_bytes() == DEFAULT_PARAMS_FILE.read_bytes()


def test_the_default_parameter_file_is_an_input_too(tmp_path, monkeypatch):
    """No --params: the bundled paper.toml is still an input no output may replace (unchecked before)."""
    from amb_validate.model.params import DEFAULT_PARAMS_FILE

    before = DEFAULT_PARAMS_FILE.read_bytes()
    r = run("simulate", "--out", DEFAULT_PARAMS_FILE, "--overwrite")
    assert r.exit_code == 2 and "would overwrite the input parameter file --params" in r.stderr
    r = run("synth", "--out", tmp_path / "r.tdms", "--rig-out", DEFAULT_PARAMS_FILE, "--overwrite")
    assert r.exit_code == 2 and "would overwrite the input parameter file --params" in r.stderr
    assert DEFAULT_PARAMS_FILE.read_bytes() == before


def test_simulate_checks_the_output_before_the_run(tmp_path, monkeypatch):
    """An output folder that does not exist is refused before the simulation (was after a 38 s run)."""
    import importlib

    sim = importlib.import_module("amb_validate.sim.simulate")  # the package re-exports a function of that name

    def must_not_run(*a, **k):
        raise AssertionError("simulated before checking the output")

    monkeypatch.setattr(sim, "simulate", must_not_run)
    r = run("simulate", "--out", tmp_path / "missing" / "run.nc")
    assert r.exit_code == 2 and "does not exist" in r.stderr


def test_rig_init_never_writes_over_the_recording(tmp_path, repo_root):
    rec = tmp_path / "r.tdms"
    rec.write_bytes((repo_root / "data" / "recordings" / "rig12k_blocks.tdms").read_bytes())
    r = run("rig", "init", rec, "--out", tmp_path / "." / "r.tdms", "--overwrite")
    assert r.exit_code == 2 and "would overwrite the input FILE" in r.stderr


# --- report folders --------------------------------------------------------------------------------

def test_report_folder_holding_inputs_is_refused(repo_root, tmp_path):
    """`compare data/recordings/x.tdms --out data/recordings` wrote a report among the inputs."""
    data = tmp_path / "recordings"
    data.mkdir()
    rec = data / "rig12k_blocks.tdms"
    rec.write_bytes((repo_root / "data" / "recordings" / "rig12k_blocks.tdms").read_bytes())
    for out in (data, tmp_path):  # the folder itself, or one above it
        r = run("compare", rec, "--out", out)
        assert r.exit_code == 2 and "must not hold inputs" in r.stderr, r.stderr
    assert sorted(p.name for p in data.iterdir()) == ["rig12k_blocks.tdms"]


def test_report_folder_with_foreign_files_is_not_replaced(tmp_path):
    target = tmp_path / "report"
    target.mkdir()
    (target / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match=r"holds other files \(notes.txt\)"):
        with atomic_folder(target, replaceable=("*.png", "report.html")):
            pass
    assert (target / "notes.txt").read_text() == "mine"


def test_an_interrupted_report_leaves_the_old_report_whole(tmp_path):
    """Files are written into a temporary folder that replaces the report as a whole: a crash (or a
    kill) half-way leaves the previous report complete, and no temporary folder."""
    target = tmp_path / "report"
    with atomic_folder(target, replaceable=("*.txt",)) as tmp:
        (tmp / "a.txt").write_text("old a")
        (tmp / "b.txt").write_text("old b")
    with pytest.raises(KeyboardInterrupt):
        with atomic_folder(target, replaceable=("*.txt",)) as tmp:
            (tmp / "a.txt").write_text("new a")
            raise KeyboardInterrupt  # as SIGTERM now raises it
    assert {p.name: p.read_text() for p in target.iterdir()} == {"a.txt": "old a", "b.txt": "old b"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]
    with atomic_folder(target, replaceable=("*.txt",)) as tmp:
        (tmp / "a.txt").write_text("new a")
    assert sorted(p.name for p in target.iterdir()) == ["a.txt"]  # replaced as a whole: no stale b.txt
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


# --- SIGTERM ---------------------------------------------------------------------------------------

_TERMINATE_DURING_SAVE = textwrap.dedent("""
    import os, signal, sys, time
    import xarray as xr
    import amb_validate.report.html as html

    def render_then_terminated(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)  # a kill in the middle of writing the report
        time.sleep(30)  # not reached: the handler raises at once
        raise AssertionError("SIGTERM was not handled")

    if sys.argv[1] == "kill":
        html.render_html = render_then_terminated
    from amb_validate.cli import main
    main(sys.argv[2:])
""")


def test_sigterm_during_a_report_leaves_the_old_report_and_no_debris(tmp_path, repo_root):
    """A SIGTERM'd `compare --out DIR` used to leave new PNGs and JSON beside an old report.html (and
    `.X.tmp` files): now SIGTERM is Ctrl-C, the temporary folder goes, the old report stays whole."""
    recordings = repo_root / "data" / "recordings"
    out = tmp_path / "report"
    script = tmp_path / "script.py"
    script.write_text(_TERMINATE_DURING_SAVE)
    args = ["compare", str(recordings / "rig12k_blocks.tdms"), "--baseline", str(recordings / "rig12k_noblocks.tdms"),
            "--out", str(out)]
    first = subprocess.run([sys.executable, str(script), "ok", *args], capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    second = subprocess.run([sys.executable, str(script), "kill", *args], capture_output=True, text=True, timeout=300)
    assert second.returncode == 128 + signal.SIGTERM, (second.returncode, second.stderr)
    assert "terminated (SIGTERM)" in second.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # the old report, whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report", "script.py"]  # no temporary folder


def test_output_file_name_taken_by_a_directory_names_the_target(tmp_path):
    # the error used to name the temporary file (".report.html.0oecpzvs.tmp: Is a directory")
    from amb_validate._atomic import write_atomic

    target = tmp_path / "report.html"
    target.mkdir()
    with pytest.raises(InputError, match=r"report\.html: is a directory"):
        write_atomic(target, "x")
    assert [p.name for p in tmp_path.iterdir()] == ["report.html"]  # no temporary file left behind


@pytest.mark.parametrize("name", ["e.tdms", "E.TDMS"])
def test_the_index_beside_a_tdms_output_is_found_whatever_the_case_of_its_name(tmp_path, name):
    """npTDMS opens ``<path>_index`` beside any TDMS path it is given (nptdms.reader.TdmsReader: the file name as
    given plus "_index", whatever its case), so a stale one beside the output is refused without --overwrite and
    removed with it, for ``E.TDMS`` as for ``e.tdms``."""
    from amb_validate._atomic import atomic_output, release

    out, index = tmp_path / name, tmp_path / (name + "_index")
    index.write_bytes(b"TDSh stale index of an older file")
    with pytest.raises(InputError, match="an index file .* lies beside it"):
        check_outputs({"--out": out})
    check_outputs({"--out": out}, overwrite=True)
    try:
        with atomic_output(out) as tmp:
            tmp.write_bytes(b"TDSm new file")
    finally:
        release(out)
    assert out.read_bytes() == b"TDSm new file" and not index.exists()
