"""Issue 16 A: no output of any command ever replaces one of its inputs or a file of the installed package.

Property test over every command that writes: the output name is drawn (hypothesis, derandomised) from
the command's own inputs and the package's data files (``amb_validate/model/paper.toml``, the bundled
scenarios), reached directly, through ``..``, through a symlink or a hard link, or (for the commands
that write into a folder) the folder holding an input, a symlink to it, the package folder.  Every draw
must be refused with exit 2 and leave every input byte for byte as it was.  The reference is the
inputs' bytes before the run (an independent copy), not anything the code computes.

Each mutant this guards was a real bug: ``identify --params identification.nc --out .`` replaced the
parameter file (A1, A2); ``rig init --out <package>/model/paper.toml --overwrite`` replaced the bundled
parameters (A3); ``identify --out .`` wrote next to the recording (A4); ``sweep --store`` on a hard link
to the parameter file died with an xarray traceback (B).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from amb_validate._atomic import PACKAGE_ROOT
from amb_validate.cli import cli
from amb_validate.model.params import DEFAULT_PARAMS_FILE
from amb_validate.stability.zones import ZONES_FILE

REPO = Path(__file__).resolve().parents[1]
SCENARIO = PACKAGE_ROOT / "study" / "scenarios" / "physical.toml"
PACKAGE_DATA = (DEFAULT_PARAMS_FILE, SCENARIO, ZONES_FILE)


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("attack")
    (d / "in").mkdir()
    files = {
        "params": d / "in" / "identification.nc",  # a TOML named like identify's output (issue 16 A1)
        "rec": d / "in" / "rec.tdms",
        "rig": d / "in" / "rig.toml",
        "spec": d / "in" / "spec.toml",
        "scenario": d / "in" / "scenario.toml",
        "inj": d / "in" / "inj.tdms",
    }
    shutil.copy(REPO / "data" / "recordings" / "inject_multisine_12k_noblocks.tdms", files["inj"])
    shutil.copy(DEFAULT_PARAMS_FILE, files["params"])
    shutil.copy(REPO / "data" / "recordings" / "rig12k_blocks.tdms", files["rec"])
    shutil.copy(REPO / "data" / "rigs" / "emulator_rig.toml", files["rig"])
    files["spec"].write_text('[grid]\nrpm = [12000.0]\n')
    shutil.copy(SCENARIO, files["scenario"])
    return d, files


#: command -> (the inputs it reads, the argument list given the output, whether the output is a folder)
COMMANDS = {
    "simulate": (("params",), lambda f, out: ["simulate", "--params", f["params"], "--out", out, "--overwrite",
                                              "--t-end", "0.001", "--no-blocks"], False),
    "synth": (("params",), lambda f, out: ["synth", "--params", f["params"], "--out", out, "--overwrite",
                                           "--t-end", "0.001"], False),
    "rig init": (("rec",), lambda f, out: ["rig", "init", f["rec"], "--out", out, "--overwrite"], False),
    "identify": (("rec", "params", "rig"), lambda f, out: ["identify", f["rec"], "--params", f["params"], "--rig",
                                                           f["rig"], "--out", out, "--window", "0:0.02"], True),
    "compare": (("rec", "params", "rig"), lambda f, out: ["compare", f["rec"], "--params", f["params"], "--rig",
                                                          f["rig"], "--out", out], True),
    "runup": (("rec", "params", "rig"), lambda f, out: ["runup", f["rec"], "--params", f["params"], "--rig",
                                                        f["rig"], "--out", out], True),
    "reproduce": (("scenario", "params"), lambda f, out: ["reproduce", f["scenario"], "--params", f["params"],
                                                          "--members", "1", "--out", out], True),
    "stability": (("params",), lambda f, out: ["stability", "--params", f["params"], "--rpm", "1000:2000:3",
                                               "--out", out], True),
    "sensitivity": (("inj",), lambda f, out: ["sensitivity", f["inj"], "--out", out], True),
    "sweep --out": (("spec", "params"), lambda f, out: ["sweep", f["spec"], "--params", f["params"], "--engine",
                                                        "serial", "--out", out], True),
    "sweep --store": (("spec", "params"), lambda f, out: ["sweep", f["spec"], "--params", f["params"], "--engine",
                                                          "serial", "--store", out, "--out", out.parent / "o"], False),
}
FILE_WAYS = ("direct", "dotdot", "symlink", "hardlink")
FOLDER_WAYS = ("input folder", "dotdot folder", "symlinked folder", "input file", "package folder",
               "package data folder", "hard link inside")


def _file_output(target: Path, way: str, scratch: Path) -> Path:
    if way == "direct":
        return target
    if way == "dotdot":
        return target.parent / ".." / target.parent.name / target.name
    link = scratch / (target.stem + "_link" + target.suffix)
    if way == "symlink":
        link.symlink_to(target)
    elif target.parent == PACKAGE_ROOT or PACKAGE_ROOT in target.parents:
        return target.parent / "." / target.name  # no hard links into an installed package from a test
    else:
        os.link(target, link)
    return link


def _folder_output(target: Path, way: str, scratch: Path, command: str) -> Path:
    if way == "input folder":
        return target.parent
    if way == "dotdot folder":
        return target.parent / ".." / target.parent.name
    if way == "symlinked folder":
        link = scratch / "folder_link"
        link.symlink_to(target.parent, target_is_directory=True)
        return link
    if way == "input file":
        return target
    if way == "package folder":
        return PACKAGE_ROOT
    if way == "package data folder":
        return target.parent if PACKAGE_ROOT in target.parents else DEFAULT_PARAMS_FILE.parent
    # a fresh folder whose output file names are hard links to the input (identify writes files into it)
    out = scratch / "out"
    out.mkdir()
    if PACKAGE_ROOT not in target.parents and command == "identify":
        for name in ("identification.json", "identification.nc", "identification.png"):
            os.link(target, out / name)
        return out
    return target.parent


@settings(max_examples=45, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(command=st.sampled_from(sorted(COMMANDS)), which=st.integers(0, 10), way=st.integers(0, 10))
def test_no_output_replaces_an_input_or_package_data(inputs, tmp_path_factory, command, which, way):
    root, files = inputs
    names, argv, is_folder = COMMANDS[command]
    targets = [files[n] for n in names] + list(PACKAGE_DATA)
    target = targets[which % len(targets)]
    scratch = tmp_path_factory.mktemp("scratch")
    if is_folder:
        out = _folder_output(target, FOLDER_WAYS[way % len(FOLDER_WAYS)], scratch, command)
    else:
        out = _file_output(target, FILE_WAYS[way % len(FILE_WAYS)], scratch)
    before = {p: p.read_bytes() for p in [*files.values(), *PACKAGE_DATA]}
    package_listing = sorted(p.name for p in DEFAULT_PARAMS_FILE.parent.iterdir())
    result = CliRunner().invoke(cli, [str(a) for a in argv(files, out)])
    assert result.exit_code == 2, (command, out, result.output)
    assert "amb-validate: error:" in result.stderr and len(result.stderr.strip().splitlines()) == 1, result.stderr
    for path, data in before.items():
        assert path.read_bytes() == data, f"{command} --out {out} changed {path}"
    assert sorted(p.name for p in DEFAULT_PARAMS_FILE.parent.iterdir()) == package_listing  # no debris


def test_identify_with_a_parameter_file_named_like_its_output_refuses_before_any_work(inputs, monkeypatch):
    """The issue's A1, exactly: `identify rec.tdms --params identification.nc --out . --window 0:0.02`."""
    import amb_validate.ident as ident

    root, files = inputs
    monkeypatch.setattr(ident, "identify", lambda *a, **k: pytest.fail("identify ran before the output check"))
    monkeypatch.chdir(files["params"].parent)
    before = files["params"].read_bytes()
    r = CliRunner().invoke(cli, ["identify", "rec.tdms", "--params", "identification.nc", "--out", ".",
                                 "--window", "0:0.02"])
    assert r.exit_code == 2 and "would overwrite the input parameter file" in r.stderr, r.output
    assert files["params"].read_bytes() == before


def test_rig_init_overwrite_never_applies_to_package_data(inputs):
    root, files = inputs
    before = DEFAULT_PARAMS_FILE.read_bytes()
    r = CliRunner().invoke(cli, ["rig", "init", str(files["rec"]), "--out", str(DEFAULT_PARAMS_FILE), "--overwrite"])
    assert r.exit_code == 2 and "installed package" in r.stderr, r.output
    assert DEFAULT_PARAMS_FILE.read_bytes() == before


def test_sweep_store_on_a_hard_link_to_the_parameter_file_is_one_line(inputs, tmp_path):
    root, files = inputs
    link = tmp_path / "store.nc"
    os.link(files["params"], link)
    r = CliRunner().invoke(cli, ["sweep", str(files["spec"]), "--params", str(files["params"]), "--engine", "serial",
                                 "--store", str(link), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and len(r.stderr.strip().splitlines()) == 1 and "would overwrite" in r.stderr, r.output
    assert not (tmp_path / "o").exists()  # refused before the output folder was made


# --- issue 26, attack review: report folders are replaced only if the toolkit wrote them -----------------

#: the report commands, each with a cheap run into OUT (inputs from the repository)
REPORTS = {
    "compare": lambda out: ["compare", REPO / "data" / "recordings" / "rig12k_blocks.tdms", "--out", out],
    "runup": lambda out: ["runup", REPO / "data" / "recordings" / "runup_2k_20k_noblocks.tdms", "--out", out],
    "stability": lambda out: ["stability", "--rpm", "1000:2000:3", "--out", out],
    "sensitivity": lambda out: ["sensitivity", REPO / "data" / "recordings" / "inject_multisine_12k_noblocks.tdms",
                                "--out", out],
    "reproduce": lambda out: ["reproduce", "physical", "--members", "1", "--out", out],
    "balance": lambda out: ["balance", REPO / "data" / "recordings" / "rig12k_noblocks.tdms", "--trial",
                            REPO / "data" / "recordings" / "rig12k_blocks.tdms", "--trial-weight", "0.5:30:0",
                            "--out", out],
    "calibrate": lambda out: ["calibrate", REPO / "data" / "recordings" / "runup_2k_20k_noblocks.tdms", "--fit", "kp",
                              "--no-blocks", "--out", out],
}


def _pictures(folder: Path) -> dict:
    """A user's folder of pictures (the review's names, PNG signature and some bytes)."""
    folder.mkdir()
    files = {"holiday_photo.png": b"\x89PNG\r\n\x1a\n holiday", "Bode plot of my machine 2019.png": b"\x89PNG\r\n\x1a\n bode"}
    for name, data in files.items():
        (folder / name).write_bytes(data)
    return files


def _one_line(result, *fragments, code=2):
    lines = [ln for ln in result.stderr.splitlines() if ln.startswith("amb-validate: error:")]
    assert result.exit_code == code and len(lines) == 1, (result.exit_code, result.output)
    assert "Traceback" not in result.output
    for f in fragments:
        assert f in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("command", sorted(REPORTS))
def test_a_folder_of_the_users_pictures_is_never_taken_for_a_report(tmp_path, command):
    """The review: `compare/runup/stability/sensitivity --out DIR` deleted holiday_photo.png with exit 0 (any
    PNG passed for a report figure).  Reference: the pictures' bytes before the run."""
    folder = tmp_path / "pictures"
    files = _pictures(folder)
    r = CliRunner().invoke(cli, [str(a) for a in REPORTS[command](folder)])
    _one_line(r, "is not a report folder written by amb-validate")
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == files
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pictures"]  # no lock file, no temporary folder left


@settings(max_examples=12, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(names=st.lists(st.sampled_from(["stability.json", "stability.txt", "stability.nc", "bode.png", "report.html",
                                       "notes.txt", ".hidden", "sub/", "link.png@"]), min_size=1, max_size=4, unique=True))
def test_a_folder_without_the_marker_is_refused_whatever_it_holds(tmp_path_factory, names):
    """Property: a non-empty --out folder the toolkit did not write is refused in one line, whatever names it
    holds (the report's own names included), and is left as it was."""
    folder = tmp_path_factory.mktemp("out") / "d"
    folder.mkdir()
    for name in names:
        if name.endswith("/"):
            (folder / name[:-1]).mkdir()
        elif name.endswith("@"):
            (folder / name[:-1]).symlink_to(folder.parent)
        else:
            (folder / name).write_text("the user's")
    before = sorted(p.name for p in folder.iterdir())
    r = CliRunner().invoke(cli, ["stability", "--rpm", "1000:2000:3", "--out", str(folder)])
    _one_line(r, "is not a report folder written by amb-validate")
    assert sorted(p.name for p in folder.iterdir()) == before


def test_a_report_folder_is_replaced_by_its_own_command_only(tmp_path):
    """The marker names the command: a rerun replaces its own report; another command, or a file the user
    added to the report, is refused.  Reference: the marker the first run wrote, and the user's file."""
    from amb_validate._report_folder import MARKER, read_marker

    out = tmp_path / "report"
    assert CliRunner().invoke(cli, ["stability", "--rpm", "1000:2000:3", "--out", str(out)]).exit_code == 0
    marker = read_marker(out)
    assert marker["report"] == "stability" and marker["written_by"].startswith("amb_validate ")
    assert sorted(marker["files"]) == sorted(p.name for p in out.iterdir() if p.name != MARKER)
    assert CliRunner().invoke(cli, ["stability", "--rpm", "1000:2000:3", "--out", str(out)]).exit_code == 0
    r = CliRunner().invoke(cli, [str(a) for a in REPORTS["sensitivity"](out)])
    _one_line(r, "holds the report of `amb-validate stability`")
    (out / "my notes.txt").write_text("mine")
    r = CliRunner().invoke(cli, ["stability", "--rpm", "1000:2000:3", "--out", str(out)])
    _one_line(r, "my notes.txt, which the stability report did not write")
    assert (out / "my notes.txt").read_text() == "mine"
    other = tmp_path / "sensitivity"
    for _ in range(2):  # the sensitivity report's own marker, and a rerun of it
        assert CliRunner().invoke(cli, [str(a) for a in REPORTS["sensitivity"](other)]).exit_code == 0
    assert read_marker(other)["report"] == "sensitivity"


def test_a_report_writer_that_fails_leaves_no_folder_it_made(tmp_path):
    """Library callers too: report_folder creates the missing parents of the report folder for its lock
    and removes them again when the report is not written."""
    from amb_validate._report_folder import report_folder

    with pytest.raises(RuntimeError):
        with report_folder(tmp_path / "a" / "b" / "report", command="stability") as tmp:
            (tmp / "x.txt").write_text("half")
            raise RuntimeError("the figure failed")
    assert list(tmp_path.iterdir()) == []


def test_a_file_put_into_the_folder_while_the_report_computes_is_kept(tmp_path):
    """The folder is checked again just before it is replaced (atomic_folder's check): a file the user
    saved there during the run is never deleted."""
    from amb_validate._report_folder import report_folder
    from amb_validate.errors import InputError

    out = tmp_path / "report"
    with report_folder(out, command="stability") as tmp:
        (tmp / "a.txt").write_text("first")
    with pytest.raises(InputError, match="late.png, which the stability report did not write"):
        with report_folder(out, command="stability") as tmp:
            (tmp / "a.txt").write_text("second")
            (out / "late.png").write_bytes(b"saved meanwhile")
    assert (out / "late.png").read_bytes() == b"saved meanwhile" and (out / "a.txt").read_text() == "first"


# --- only regular files are replaced --------------------------------------------------------------------

def _special_files(folder: Path) -> list[Path]:
    """A FIFO, and (run as root) a character device like /dev/null, made in ``folder``, never the real one."""
    made = []
    fifo = folder / "fifo.out"
    os.mkfifo(fifo)
    made.append(fifo)
    if os.geteuid() == 0:
        import stat

        device = folder / "null.out"
        os.mknod(device, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
        made.append(device)
    return made


@pytest.mark.parametrize("how", ["simulate", "synth", "synth --rig-out", "rig init"])
def test_overwrite_never_replaces_a_device_or_a_fifo(tmp_path, how):
    """The review: `synth --out /dev/null --format tdms --overwrite` run as root replaced the machine's /dev/null
    with a regular file (simulate, rig init, synth --rig-out too).  Reference: the file type before the run."""
    import stat

    rec = REPO / "data" / "recordings" / "rig12k_blocks.tdms"
    for special in _special_files(tmp_path):
        mode = special.lstat().st_mode
        argv = {"simulate": ["simulate", "--out", special, "--t-end", "0.001"],
                "synth": ["synth", "--out", special, "--format", "tdms", "--t-end", "0.001"],
                "synth --rig-out": ["synth", "--out", tmp_path / "r.tdms", "--rig-out", special, "--t-end", "0.001"],
                "rig init": ["rig", "init", rec, "--out", special]}[how]
        r = CliRunner().invoke(cli, [str(a) for a in argv] + ["--overwrite"])
        _one_line(r, "is not a regular file")
        assert special.lstat().st_mode == mode and not stat.S_ISREG(special.lstat().st_mode)


def test_both_checks_refuse_a_fifo(tmp_path):
    """The check before any work (check_outputs) and the writer itself (atomic_output) each refuse a
    non-regular file: a library caller that skips the first still meets the second."""
    from amb_validate._atomic import atomic_output, check_outputs
    from amb_validate.errors import InputError

    fifo = tmp_path / "fifo.nc"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="is not a regular file"):
        check_outputs({"--out": fifo}, overwrite=True)
    with pytest.raises(InputError, match="is not a regular file"):
        with atomic_output(fifo) as tmp:
            tmp.write_bytes(b"x")
    assert not fifo.is_file() and sorted(p.name for p in tmp_path.iterdir()) == ["fifo.nc"]


def test_a_symlinked_output_is_refused_and_its_target_kept(tmp_path):
    from amb_validate._atomic import atomic_output
    from amb_validate.errors import InputError

    target = tmp_path / "elsewhere.nc"
    target.write_bytes(b"not yours")
    link = tmp_path / "run.nc"
    link.symlink_to(target)
    r = CliRunner().invoke(cli, ["simulate", "--out", str(link), "--overwrite", "--t-end", "0.001"])
    _one_line(r, "is a symbolic link")
    with pytest.raises(InputError, match="is a symbolic link"):
        with atomic_output(link):
            pass
    assert link.is_symlink() and target.read_bytes() == b"not yours"


# --- TDMS index files ----------------------------------------------------------------------------------

def test_no_output_is_ever_named_like_a_tdms_index(tmp_path):
    """`synth --out REC.tdms_index` and `rig init REC.tdms --out REC.tdms_index` made REC.tdms unreadable
    (npTDMS reads the sidecar as its index).  Reference: REC.tdms reads as before, byte for byte."""
    rec = tmp_path / "REC.tdms"
    shutil.copy(REPO / "data" / "recordings" / "rig12k_blocks.tdms", rec)
    for argv in (["synth", "--out", tmp_path / "REC.tdms_index", "--format", "tdms", "--t-end", "0.001"],
                 ["rig", "init", rec, "--out", tmp_path / "REC.tdms_index"],
                 ["simulate", "--out", tmp_path / "x.TDMS_INDEX", "--t-end", "0.001"]):
        _one_line(CliRunner().invoke(cli, [str(a) for a in argv]), "index")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["REC.tdms"]
    assert CliRunner().invoke(cli, ["info", str(rec)]).exit_code == 0


def _chain_variant(tmp_path, name, sensitivity_text):
    """rig12k_blocks.tdms written again with another emulator chain (probe sensitivity): same layout, same
    codes, so an index of one is byte-compatible with the other's data."""
    from amb_validate.export import write_recording
    from amb_validate.io import read

    raw = read(REPO / "data" / "recordings" / "rig12k_blocks.tdms")
    drop = ("source_file", "format", "file_status", "start_time", "scaling", "sample_rate")
    raw.attrs = {k: v for k, v in raw.attrs.items() if k not in drop}
    raw.attrs["emulator_chain"] = raw.attrs["emulator_chain"].replace('"sensitivity": 20000.0', sensitivity_text)
    return write_recording(raw, tmp_path / name)


def test_a_stale_index_of_another_chain_is_never_read(tmp_path):
    """The review: an index of the same layout but another emulator chain beside e.tdms made compare print
    D_max 16.25 µm instead of 8.12 µm, without a word.  Reference: the same file read with no sidecar (a
    copy in a folder of its own), and the TDMS format's index (lead-ins tagged TDSh + metadata) made of the
    other file."""
    import warnings

    import numpy as np

    from amb_validate.errors import DataQualityWarning
    from amb_validate.io.tdms import expected_index
    from amb_validate.records import load_record

    (tmp_path / "alone").mkdir()
    ours = _chain_variant(tmp_path, "e.tdms", '"sensitivity": 20000.0')
    other = _chain_variant(tmp_path, "other.tdms", '"sensitivity": 40000.0')
    shutil.copy(ours, tmp_path / "alone" / "e.tdms")
    reference = np.ptp(load_record(tmp_path / "alone" / "e.tdms")["displacement"].values[:, 0, 0])
    (tmp_path / "e.tdms_index").write_bytes(expected_index(other))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ptp = np.ptp(load_record(ours)["displacement"].values[:, 0, 0])
    assert ptp == reference  # not half of it (the other chain's sensitivity)
    assert any(issubclass(w.category, DataQualityWarning) and "e.tdms_index" in str(w.message) for w in caught)
    import nptdms  # the index as the format defines it is one npTDMS reads (alone) as the file's metadata

    index_alone = tmp_path / "alone" / "e.tdms_index"
    index_alone.write_bytes(expected_index(ours))
    with open(ours, "rb") as fh, nptdms.TdmsFile.open(fh) as data, nptdms.TdmsFile.open(str(index_alone)) as meta:
        assert meta.properties == data.properties and [g.name for g in meta.groups()] == [g.name for g in data.groups()]
    (tmp_path / "e.tdms_index").write_bytes(expected_index(ours))  # its own index: read quietly
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert np.ptp(load_record(ours)["displacement"].values[:, 0, 0]) == reference
    assert not [w for w in caught if "index" in str(w.message)]


def test_a_tdms_output_never_leaves_an_old_index_beside_it(tmp_path):
    """`synth --out e.tdms` left an old e.tdms_index in place, so its own output read corrupt.  Without
    --overwrite the run is refused; with it the index is removed and the new file reads."""
    old = tmp_path / "e.tdms_index"
    old.write_bytes(b"TDSh stale index of some older e.tdms")
    argv = ["synth", "--out", str(tmp_path / "e.tdms"), "--t-end", "0.05"]
    _one_line(CliRunner().invoke(cli, argv), "e.tdms_index lies beside it")
    assert old.exists() and not (tmp_path / "e.tdms").exists()
    assert CliRunner().invoke(cli, argv + ["--overwrite"]).exit_code == 0
    assert not old.exists()
    r = CliRunner().invoke(cli, ["info", str(tmp_path / "e.tdms")])
    assert r.exit_code == 0 and "index" not in r.stderr, r.output


# --- one run at a time per output ------------------------------------------------------------------------

_HOLD = textwrap.dedent("""
    import sys
    from amb_validate._atomic import check_outputs
    from amb_validate._report_folder import check_report_folder

    kind, path = sys.argv[1], sys.argv[2]
    if kind == "folder":
        check_report_folder(path, [], command="stability")
    else:
        check_outputs({"--out": path}, overwrite=True)
    print("holding", flush=True)
    sys.stdin.read()  # until the test closes the pipe (or kills this process)
""")


def _holder(tmp_path, kind, path):
    script = tmp_path / "hold.py"
    script.write_text(_HOLD)
    proc = subprocess.Popen([sys.executable, str(script), kind, str(path)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "holding"
    return proc


@pytest.mark.parametrize("kill", [False, True])
def test_two_runs_into_one_output_folder_never_both_write(tmp_path, kill):
    """The review: two runs into one --out both exited 0 and one report silently replaced the other.  While
    another process holds the folder (as a run does from its check to its last file), a second run is refused
    in one line naming that process; once it ends, even by SIGKILL (its lock dies with it), the folder is free.
    Reference: the holder's pid, and the folder's listing."""
    out = tmp_path / "report"
    proc = _holder(tmp_path, "folder", out)
    try:
        r = CliRunner().invoke(cli, ["stability", "--rpm", "1000:2000:3", "--out", str(out)])
        _one_line(r, "is being written by another amb-validate run", f"(process {proc.pid})")
        assert not out.exists()
    finally:
        if kill:
            proc.kill()
        proc.communicate()
    assert CliRunner().invoke(cli, ["stability", "--rpm", "1000:2000:3", "--out", str(out)]).exit_code == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hold.py", "report"]  # a killed run's lock file too


def test_two_runs_into_one_output_file_never_both_write(tmp_path):
    """The same claim for files (simulate --out, identify --out DIR's files, a sweep's store)."""
    out = tmp_path / "run.nc"
    proc = _holder(tmp_path, "file", out)
    try:
        r = CliRunner().invoke(cli, ["simulate", "--out", str(out), "--overwrite", "--t-end", "0.001"])
        _one_line(r, "is being written by another amb-validate run")
        r = CliRunner().invoke(cli, ["sweep", "--engine", "serial", "--rpm", "12000", "--store", str(out), "--out",
                                     str(tmp_path / "o")])
        _one_line(r, "is being written by another amb-validate run")
        assert not (tmp_path / "o").exists()  # the folder the refused run would have made is not left
    finally:
        proc.communicate()
    rec = REPO / "data" / "recordings" / "rig12k_blocks.tdms"
    assert CliRunner().invoke(cli, ["rig", "init", str(rec), "--out", str(tmp_path / "rig.toml")]).exit_code == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hold.py", "rig.toml"]  # its claim let go: no lock file


# --- names that cannot be printed or stored -----------------------------------------------------------

@pytest.mark.parametrize("command", ["simulate", "synth", "compare", "runup", "stability", "sensitivity"])
@pytest.mark.parametrize("name", [b"\xff\xfe-run", b"two\nlines"])
def test_output_names_that_are_not_utf8_or_hold_a_newline_are_one_line(tmp_path, command, name):
    """The review: a non-UTF-8 output path gave UnicodeEncodeError (simulate, synth, compare, runup, stability,
    sensitivity), one with a newline a misleading 'folder holds other files'.  Refused before any work, and
    the message itself is one printable line."""
    out = Path(os.fsdecode(bytes(tmp_path) + b"/" + name + (b".nc" if command == "simulate" else b".tdms"
                                                               if command == "synth" else b"")))
    argv = {"simulate": ["simulate", "--out", out, "--t-end", "0.001"],
            "synth": ["synth", "--out", out, "--t-end", "0.001"]}.get(command) or REPORTS[command](out)
    r = CliRunner().invoke(cli, [str(a) for a in argv])
    line = _one_line(r)
    assert "UTF-8" in line or "control character" in line
    line.encode("utf-8")  # printable as it stands
    assert list(tmp_path.iterdir()) == []


# --- sweep leftovers ----------------------------------------------------------------------------------

def test_sweep_refuses_a_store_that_is_not_netcdf_before_making_anything(tmp_path, monkeypatch):
    """`sweep` created --out before refusing a bad --store, and printed xarray's install hints."""
    import amb_validate.sweep as sweep_package

    monkeypatch.setattr(sweep_package, "run_sweep", lambda *a, **k: pytest.fail("the sweep started"))
    store = tmp_path / "notes.nc"
    store.write_text("my notes, not a netCDF file")
    r = CliRunner().invoke(cli, ["sweep", "--engine", "serial", "--rpm", "12000", "--store", str(store),
                                 "--out", str(tmp_path / "o")])
    line = _one_line(r, "is not a netCDF file")
    assert "xarray" not in r.stderr and "docs.xarray" not in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.nc"] and store.read_text().startswith("my notes")


def test_a_sweep_whose_cluster_cannot_be_reached_leaves_nothing(tmp_path, monkeypatch):
    """`sweep --scheduler tcp://127.0.0.1:1` exited 2 but left a sweep.nc (an empty store) and its --out
    folder.  The engine is replaced by one that fails as distributed does when the scheduler is unreachable
    (the 20 s timeout is not the point)."""
    import amb_validate.sweep.run as run_module
    from amb_validate.errors import InputError

    def unreachable(*args, **kwargs):
        raise InputError("cannot connect to the dask scheduler tcp://127.0.0.1:1: Timed out")

    monkeypatch.setattr(run_module, "_started_engine", unreachable)
    out = tmp_path / "o"
    r = CliRunner().invoke(cli, ["sweep", "--rpm", "12000", "--scheduler", "tcp://127.0.0.1:1", "--out", str(out)])
    _one_line(r, "cannot connect")
    assert list(tmp_path.iterdir()) == []
