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
