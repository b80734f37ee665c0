"""Issue 16 B, C, D: hostile or absurd input gives one clear line and the right exit code, in well under
the time the work would take, or a documented warning; never a traceback, a hang or a silently wrong number.

References: the attack review's cases, each written out here as the user would type it (the files are
paper.toml, the bundled scenario and the repository's recordings with one value changed).  A test
checks the exit code, that there is exactly one ``amb-validate: error:`` line naming the file or option,
and, where the failure mode was a hang or an allocation, that nothing was computed (the work function
is replaced by one that fails the test).
"""

from __future__ import annotations

import math
import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from amb_validate._atomic import PACKAGE_ROOT
from amb_validate.cli import cli
from amb_validate.errors import DataQualityWarning, ParameterError, RigError
from amb_validate.model.params import DEFAULT_PARAMS_FILE, load_params, outside_ranges

REPO = Path(__file__).resolve().parents[1]
RECORDINGS = REPO / "data" / "recordings"
RUNUP_REC = RECORDINGS / "runup_2k_20k_noblocks.tdms"
SCENARIO = PACKAGE_ROOT / "study" / "scenarios" / "physical.toml"
PAPER = DEFAULT_PARAMS_FILE.read_text()


def run(*args):
    result = CliRunner().invoke(cli, [str(a) for a in args])
    if result.exception and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result


def one_error(result, *fragments, code=2):
    assert result.exit_code == code, result.output
    lines = [ln for ln in result.stderr.splitlines() if ln.startswith("amb-validate: error:")]
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.output
    for f in fragments:
        assert f in lines[0], lines[0]
    return lines[0]


def edited(text, tmp_path, pattern, replacement, name):
    """``text`` with the first match of ``pattern`` (one line) replaced, written to ``tmp_path / name``."""
    new, n = re.subn(pattern, replacement, text, count=1, flags=re.M)
    assert n == 1, pattern
    path = tmp_path / name
    path.write_text(new)
    return path


def params_with(tmp_path, pattern, replacement, name="p.toml"):
    return edited(PAPER, tmp_path, pattern, replacement, name)


# --- B: deeply nested TOML, one line wherever a TOML file is read -------------------------------------

NESTED = "a = " + "[" * 20000 + "]" * 20000 + "\n"


@pytest.mark.parametrize("where", ["--params", "--rig", "spec", "scenario"])
def test_twenty_thousand_levels_of_nesting_are_one_line(tmp_path, where):
    bad = tmp_path / "deep.toml"
    bad.write_text(NESTED)
    if where == "--params":
        r = run("simulate", "--params", bad, "--out", tmp_path / "o.nc")
    elif where == "--rig":
        r = run("info", RECORDINGS / "rig12k_blocks.tdms", "--rig", bad)
    elif where == "spec":
        r = run("sweep", bad, "--engine", "serial", "--out", tmp_path / "o")
    else:
        r = run("reproduce", bad, "--members", "1")
    one_error(r, "deep.toml", "nested")


def test_nesting_through_dotted_keys_is_bounded_too():
    from amb_validate.units import parse_toml

    with pytest.raises(ParameterError, match="nested more than"):
        parse_toml("a." * 200 + "b = 1", source="x.toml")
    assert parse_toml('s = "[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[["', source="x.toml")["s"].startswith("[[")  # in a string


# --- B/C: sizes are bounded before anything is allocated or computed -------------------------------------

def test_sweep_grid_of_a_trillion_points_is_refused_at_once(tmp_path, monkeypatch):
    import amb_validate.sweep.spec as spec_module

    monkeypatch.setattr(spec_module.np, "linspace", lambda *a, **k: pytest.fail("the grid was allocated"))
    for grid in ("2000:30000:1000000000000", "2000:30000:100000000"):
        one_error(run("sweep", "--engine", "serial", "--rpm", grid, "--out", tmp_path / "o"),
                  "over the limit", "AMB_VALIDATE_MAX_GRID_VALUES")
    assert not (tmp_path / "o").exists()


def test_limits_are_raised_by_their_environment_variable(monkeypatch):
    from amb_validate.errors import InputError
    from amb_validate.limits import check_size

    with pytest.raises(InputError, match="AMB_VALIDATE_MAX_WATERFALL_LINES"):
        check_size("waterfall_lines", 20_000, "--waterfall-lines 20000")
    monkeypatch.setenv("AMB_VALIDATE_MAX_WATERFALL_LINES", "50000")
    assert check_size("waterfall_lines", 20_000, "--waterfall-lines 20000") == 20_000
    with pytest.raises(InputError, match="whole number"):
        check_size("waterfall_lines", math.nan, "--waterfall-lines nan")


@pytest.mark.parametrize("args, fragments", [
    (["--waterfall-lines", "100000000"], ["--waterfall-lines 100000000", "AMB_VALIDATE_MAX_WATERFALL_LINES"]),
    (["--orders", "1e9"], ["--orders 1e9", "AMB_VALIDATE_MAX_ORDER"]),
    (["--orders", ",".join(str(k) for k in range(1, 40))], ["39 orders", "AMB_VALIDATE_MAX_ORDERS"]),
    (["--unbalance-angle", "nan"], ["--unbalance-angle nan", "finite"]),
])
def test_runup_sizes_and_angles_are_checked_before_the_record_is_read(monkeypatch, args, fragments):
    import amb_validate.runup as runup_module

    monkeypatch.setattr(runup_module, "runup_files", lambda *a, **k: pytest.fail("the run-up analysis started"))
    one_error(run("runup", RUNUP_REC, *args), *fragments)


def test_library_callers_get_the_same_bounds():
    from amb_validate.errors import InputError
    from amb_validate.metrics._orders import check_orders

    with pytest.raises(InputError, match="AMB_VALIDATE_MAX_ORDER"):
        check_orders([1, 1e9], "rec.tdms")


# --- B: scenario files ---------------------------------------------------------------------------------

def scenario_with(tmp_path, pattern, replacement):
    return edited(SCENARIO.read_text(), tmp_path, pattern, replacement, "s.toml")


@pytest.mark.parametrize("pattern, replacement, fragment", [
    (r"^size = .*$", "size = 1000000000000", "AMB_VALIDATE_MAX_MEMBERS"),
    (r"^reduction = .*$", "reduction = [0.0]", "band.reduction must be [low, high]"),
    (r"^reduction = .*$", "reduction = [0.1, nan]", "band.reduction must be [low, high]"),
    (r"^\[scenario\]$", "[scenario]\nsize = 3", "unknown key(s) scenario.size"),
    (r'"unbalance_phase"\]', '"unbalance_phase", "rotor_colour"]', "unknown assumption(s) rotor_colour"),
])
def test_scenario_files_refuse_like_parameter_files(tmp_path, monkeypatch, pattern, replacement, fragment):
    import amb_validate.study.reproduce as reproduce_module

    monkeypatch.setattr(reproduce_module, "run_scenario", lambda *a, **k: pytest.fail("the ensemble ran"))
    one_error(run("reproduce", scenario_with(tmp_path, pattern, replacement), "--members", "1"), "s.toml", fragment)


def test_reproduce_members_are_bounded(monkeypatch):
    one_error(run("reproduce", "--members", "1000000000000"), "AMB_VALIDATE_MAX_MEMBERS")
    one_error(run("reproduce", "--members", "0"), "--members 0")


def test_reproduce_replaces_its_own_previous_report_but_nothing_else(tmp_path):
    """D7: the folder of a previous reproduce run is replaceable (it was refused as 'other files'); one
    with a file of the user is not, nor one holding the report's names without the toolkit's marker
    (issue 26: any PNG was taken for a report figure).  Reference: the files the writer itself put there."""
    from amb_validate._report_folder import check_report_folder, report_folder
    from amb_validate.errors import InputError
    from amb_validate.report.reproduction import FILES, REPORT_COMMAND

    folder = tmp_path / "report"
    with report_folder(folder, command=REPORT_COMMAND) as tmp:
        for name in FILES.values():
            (tmp / name).write_text("old")
    assert check_report_folder(folder, [], command=REPORT_COMMAND) == folder.resolve()
    (folder / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="notes.txt, which the reproduce report did not write"):
        check_report_folder(folder, [], command=REPORT_COMMAND)
    plain = tmp_path / "plain"
    plain.mkdir()
    for name in FILES.values():
        (plain / name).write_text("the user's own")
    with pytest.raises(InputError, match="is not a report folder written by amb-validate"):
        check_report_folder(plain, [], command=REPORT_COMMAND)


# --- B: LVM files too big for memory ------------------------------------------------------------------

LVM_HEAD = ("LabVIEW Measurement\t\nWriter_Version\t2\nSeparator\tTab\nX_Columns\tOne\n***End_of_Header***\t\n\n"
            "Channels\t2\t\nSamples\t3\t3\t\nX0\t0\t0\t\nDelta_X\t0.001\t0.001\t\n***End_of_Header***\t\n"
            "X_Value\ta\tb\n")


def test_a_20_gb_sparse_lvm_is_refused_without_reading_it(tmp_path):
    from amb_validate.errors import FormatError
    from amb_validate.io import read

    path = tmp_path / "huge.lvm"
    path.write_text(LVM_HEAD + "0\t1\t2\n")
    os.truncate(path, 20 * 1024**3)  # sparse: 20 GB that take no disk
    with pytest.raises(FormatError, match=r"huge\.lvm: 21\.5 GB is over the limit .* AMB_VALIDATE_MAX_LVM_BYTES"):
        read(path)
    one_error(run("info", path), "huge.lvm", "over the limit")


def test_a_row_of_ten_million_cells_is_refused_at_its_line(tmp_path):
    from amb_validate.errors import FormatError
    from amb_validate.io import read

    path = tmp_path / "wide.lvm"
    with open(path, "w") as f:
        f.write(LVM_HEAD + "0\t1\t2\n")
        f.write("\t".join(["1"] * 10_000_000) + "\n")  # 20 MB in one row
    with pytest.raises(FormatError, match=r"wide\.lvm: line 14 is longer than"):
        read(path)


def test_cells_per_line_are_bounded_by_their_own_limit(tmp_path, monkeypatch):
    from amb_validate.errors import FormatError
    from amb_validate.io import read

    path = tmp_path / "wide.lvm"
    path.write_text(LVM_HEAD + "0\t1\t2\n" + "\t".join(["1"] * 50) + "\n")
    monkeypatch.setenv("AMB_VALIDATE_MAX_LVM_COLUMNS", "20")
    with pytest.raises(FormatError, match=r"line 14 has more than 20 cells"):
        read(path)
    monkeypatch.delenv("AMB_VALIDATE_MAX_LVM_COLUMNS")
    from amb_validate.errors import DataQualityWarning

    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert read(path).sizes  # within the default limit the row is read, and warned about: asserted here
    said = " | ".join(str(w.message) for w in caught if issubclass(w.category, DataQualityWarning))
    assert "header Channels disagrees with the data columns" in said and "header Samples disagrees" in said


# --- D3: physically impossible parameter files ----------------------------------------------------------

@pytest.mark.parametrize("pattern, replacement, fragment", [
    (r'^air_gap = \{ value = 0\.25, unit = "mm"', 'air_gap = { value = 0.25, unit = "m"', "table1.air_gap = 250 mm"),
    (r"^kp = \{ value = 2\.3,", "kp = { value = 2.3e6,", "table1.kp = 2.3e+06"),
    (r"^ki = \{ value = 10,", "ki = { value = 1e7,", "table1.ki = 1e+07"),
    (r"^kd = \{ value = 1\.4e-3,", "kd = { value = 1.4e3,", "table1.kd = 1400 s"),
    (r"^pole_area = \{ value = 1\.96e-4,", "pole_area = { value = 196,", "table1.pole_area = 196 m^2"),
    (r"^mu0 = \{ value = 1\.2566370614359173e-6,", "mu0 = { value = 1e-300,", "table1.mu0 = 1e-300"),
    (r'^block_mass = \{ value = 2\.5, unit = "g"', 'block_mass = { value = 5, unit = "kg"', "weigh more than the 2.14 kg rotor"),
    (r"^value = 0\.125$", "value = 0.3", "must not exceed the air gap"),
    (r"^gravity_x = \{ value = 6\.93,", "gravity_x = { value = -6.93,", "table2.gravity_x = -6.93"),
])
def test_simulate_refuses_impossible_parameter_files_before_running(tmp_path, monkeypatch, pattern, replacement,
                                                                    fragment):
    import importlib

    sim_module = importlib.import_module("amb_validate.sim.simulate")
    monkeypatch.setattr(sim_module, "simulate", lambda *a, **k: pytest.fail("the simulation ran"))
    path = params_with(tmp_path, pattern, replacement)
    one_error(run("simulate", "--params", path, "--out", tmp_path / "o.nc"), "p.toml", fragment)


def test_outside_ranges_runs_only_when_allowed_and_the_output_says_so(tmp_path):
    """--allow-outside-ranges runs a set outside its range (text.duration 200 s, outside [1e-4, 100] s,
    does not enter a 1 ms run) and the netCDF records which value was outside; impossible sets stay refused."""
    import json

    import xarray as xr

    path = params_with(tmp_path, r"^duration = \{ value = 0\.1,", "duration = { value = 200,")
    one_error(run("simulate", "--params", path, "--out", tmp_path / "o.nc"), "text.duration = 200 s")
    r = run("simulate", "--params", path, "--out", tmp_path / "o.nc", "--allow-outside-ranges", "--t-end", "0.001",
            "--no-blocks", "--sample-rate", "10000")
    assert r.exit_code == 0, r.output
    with xr.open_dataset(tmp_path / "o.nc") as ds:
        recorded = json.loads(ds.attrs["params_outside_ranges"])
    assert len(recorded) == 1 and recorded[0].startswith("text.duration = 200 s is outside")
    impossible = params_with(tmp_path, r"^value = 0\.125$", "value = 0.3", name="q.toml")
    one_error(run("simulate", "--params", impossible, "--out", tmp_path / "q.nc", "--allow-outside-ranges"),
              "must not exceed the air gap")


def test_one_validator_for_files_python_and_sweep_grids():
    p = load_params()
    assert outside_ranges(p) == []  # the paper's own values lie inside every range
    with pytest.raises(ParameterError, match="rotor.mass = 0.0 must be positive"):
        p.replace(rotor__mass=0.0)
    with pytest.raises(ParameterError, match="blocks.mass = -0.0025 must be positive"):
        p.replace(blocks__mass=-0.0025)
    with pytest.raises(ParameterError, match="table1.air_gap = 250 mm is outside"):
        p.replace(amb__air_gap=0.25)
    allowed = p.replace(allow_outside_ranges=True, amb__air_gap=0.25)
    assert outside_ranges(allowed)[0].startswith("table1.air_gap = 250 mm")
    assert p.replace(rotor__unbalance_phase=3 * math.pi).rotor.unbalance_phase == 3 * math.pi  # angles wrap


def test_every_printed_value_has_a_range_and_a_reason():
    from amb_validate.model.params import _RANGE_FIELDS, _bundled_ranges

    keys = {r.key: r for r in _bundled_ranges()}
    for section, fields in _RANGE_FIELDS.items():
        for key in fields:
            assert f"{section}.{key}" in keys and len(keys[f"{section}.{key}"].reason) > 20


# --- D1/D2: sweeps ----------------------------------------------------------------------------------

@pytest.mark.parametrize("line, fragment", [
    ("rtol = nan", "rtol"), ("rtol = -1.0", "rtol"), ("rtol = 1.0", "rtol"),
    ("atol = 0.0", "atol"), ("atol = -1.0", "atol"),
    ("sample_rate = 0.0", "sample rate"), ("sample_rate = -5.0", "sample rate"),
    ("sample_rate = 1e12", "output samples"), ("t_end = 1e6", "output samples"),
])
def test_sweep_specs_go_through_simulates_validators(tmp_path, monkeypatch, line, fragment):
    import amb_validate.sweep.run as run_module

    monkeypatch.setattr(run_module, "SweepStore", lambda *a, **k: pytest.fail("the sweep started"))
    spec = tmp_path / "spec.toml"
    spec.write_text(f"{line}\n[grid]\nrpm = [12000.0]\n")
    one_error(run("sweep", spec, "--engine", "serial", "--out", tmp_path / "o"), fragment)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("args, fragment", [
    (["--rpm", "0"], "rpm = 0.0: a shaft speed must be a positive number"),
    (["--rpm", "-30000"], "rpm = -30000.0: a shaft speed must be a positive number"),
    (["--rpm", "1e9"], "text.speed = 1e+09 r/min is outside"),
    (["--param", "rotor__mass=0.0,2.0"], "rotor.mass = 0.0 must be positive"),
    (["--param", "amb__air_gap=0.0,0.00025"], "amb.air_gap = 0.0 must be positive"),
    (["--param", "blocks__mass=-0.0025"], "blocks.mass = -0.0025 must be positive"),
    (["--param", "rotor__backup_clearance=0.0003"], "must not exceed the air gap"),
])
def test_sweep_grids_go_through_the_parameter_validator(tmp_path, args, fragment):
    one_error(run("sweep", "--engine", "serial", *args, "--out", tmp_path / "o"), fragment)
    assert not (tmp_path / "o").exists()


def test_a_sweep_whose_points_failed_exits_1_with_a_summary(tmp_path):
    """700 r/min: eq. 5's loop is unstable there (C(w) > 0), so both runs of the point are refused by
    simulate; the sweep warns before it runs and exits 1 with the count and the reason on stderr."""
    r = run("sweep", "--engine", "serial", "--rpm", "700", "--out", tmp_path / "o")
    line = one_error(r, code=1)
    assert "1 of 1 points failed (failed runs: 2 unstable)" in line and "700 r/min" in line
    assert "unstable at 1 of the sweep's speeds" in r.stderr


def test_sweep_exits_143_on_sigterm(tmp_path, monkeypatch):
    import amb_validate.sweep as sweep_package
    from amb_validate.cli._common import Terminated

    def terminated(*a, **k):
        raise Terminated()

    monkeypatch.setattr(sweep_package, "run_sweep", terminated)
    r = run("sweep", "--engine", "serial", "--rpm", "12000", "--out", tmp_path / "o")
    assert r.exit_code == 128 + signal.SIGTERM and "terminated (SIGTERM)" in r.stderr, r.output


# --- D4/D6: rig sensitivities and speeds that contradict the file -------------------------------------

@pytest.mark.parametrize("value", ["1e-300", "1e300"])
def test_absurd_probe_sensitivity_is_refused(tmp_path, value):
    rig = tmp_path / "rig.toml"
    rig.write_text((REPO / "data" / "rigs" / "emulator_rig.toml").read_text().replace(
        "sensitivity = { value = 20000.0,", f"sensitivity = {{ value = {value},", 1))
    one_error(run("compare", RECORDINGS / "rig12k_blocks.tdms", "--rig", rig), "rig.toml", "probe[0].sensitivity",
              "plausible range")


def test_keyphasor_min_interval_that_skips_pulses_warns_against_the_files_speed(tmp_path):
    """9 ms between accepted pulses at 12 000 r/min (5 ms per revolution) keeps every second one: 6 000 r/min,
    against the file's own speed_rpm of 12 000.  Reference: the file's property and 60/(2*0.005 s)."""
    rig = tmp_path / "rig.toml"
    rig.write_text((REPO / "data" / "rigs" / "emulator_rig.toml").read_text().replace(
        'edge = "rising"', 'edge = "rising"\nmin_interval = { value = 9, unit = "ms" }', 1))
    r = run("info", RECORDINGS / "rig12k_blocks.tdms", "--rig", rig)
    assert r.exit_code == 0, r.output
    assert "the keyphasor gives 6000 r/min but the file's own speed property says 12000 r/min" in r.stderr


def test_interleaved_bit_flip_is_caught_by_the_speed_contradiction(tmp_path):
    """D6: byte 0x4 of rig12k_blocks.tdms, 0x0E -> 0x2E (the interleaved flag of the ToC) still reads, as
    npTDMS reads it, but as 60 000 r/min: the file's own speed_rpm (12 000) contradicts that."""
    data = bytearray((RECORDINGS / "rig12k_blocks.tdms").read_bytes())
    assert data[4] == 0x0E
    data[4] = 0x2E
    path = tmp_path / "flipped.tdms"
    path.write_bytes(bytes(data))
    r = run("info", path)
    assert "says 12000 r/min" in r.stderr and "60000 r/min" in r.stderr, r.output
    clean = run("info", RECORDINGS / "rig12k_blocks.tdms")
    assert "speed property" not in clean.stderr  # the intact file does not warn


# --- B: signals --------------------------------------------------------------------------------------

_SWALLOWED = textwrap.dedent("""
    import os, signal, sys, time
    from amb_validate.cli._common import Terminated, install_signal_handlers

    install_signal_handlers()

    class Finaliser:
        def __del__(self):  # SIGTERM lands while Python runs a finaliser: the exception is swallowed there
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(1000):
                pass

    try:
        Finaliser()
        for _ in range(50):
            time.sleep(0.1)
        print("the run went on")
    except Terminated:
        print("terminated")
""")


def test_an_interrupt_swallowed_by_a_finaliser_is_delivered_again(tmp_path):
    script = tmp_path / "s.py"
    script.write_text(_SWALLOWED)
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    assert r.stdout.strip() == "terminated", (r.stdout, r.stderr)


def test_a_signal_during_an_atomic_write_is_held_until_the_write_ends(tmp_path):
    """The handler notes a signal that arrives inside hold_signals (a netCDF write, a rename) and raises it
    when the step ends: the file is either whole or absent, never cut (and HDF5's locks are not left taken)."""
    from amb_validate import _atomic
    from amb_validate.cli._common import Terminated, _on_signal

    previous = signal.signal(signal.SIGTERM, _on_signal)
    try:
        with pytest.raises(Terminated):
            with _atomic.hold_signals():
                signal.raise_signal(signal.SIGTERM)
                reached = True  # not interrupted inside
        assert reached
        with pytest.raises(Terminated):
            with _atomic.atomic_output(tmp_path / "x.bin") as tmp:
                tmp.write_bytes(b"data")
                signal.raise_signal(signal.SIGTERM)  # outside a held step: raised at once
        assert sorted(p.name for p in tmp_path.iterdir()) == []  # no temporary file left
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_filesystem_errors_are_one_line(tmp_path):
    (tmp_path / "f").write_text("x")
    r = run("rig", "init", RECORDINGS / "rig12k_blocks.tdms", "--out", tmp_path / "f" / "sub" / "r.toml")
    one_error(r)


def test_one_value_of_1e308_is_one_line_naming_the_file(tmp_path):
    """B: `identify` on a record with one value of 1e308 V printed numpy overflow warnings, then an error
    naming no file.  Now the window's displacement is checked against what a rotor on magnetic bearings can
    reach (10 mm; the air gaps are below 3 mm) before any metric or filter runs."""
    lines = (RECORDINGS / "rig12k_blocks.lvm").read_text().split("\n")
    first = max(i for i, ln in enumerate(lines) if ln.startswith("***End_of_Header***")) + 3
    cells = lines[first].split("\t")
    cells[1] = "1e308"
    lines[first] = "\t".join(cells)
    path = tmp_path / "big.lvm"
    path.write_text("\n".join(lines))
    r = run("identify", path, "--no-blocks", "--window", "0:0.05")
    one_error(r, "big.lvm", "beyond 10 mm", "--window")
    assert "overflow" not in r.stderr


def test_a_files_own_range_with_its_reason_is_the_one_applied(tmp_path):
    """The ranges are the parameter file's metadata: a file may state its own range for a value (with a
    reason); without a [ranges] entry the bundled one applies.  Reference: the two files' texts."""
    wide = PAPER.replace("[ranges.table1]\n", '[ranges.table1]\nkp = { range = [0.01, 1e7], unit = "1", '
                         'reason = "a rig whose controller scales volts by 1e6" }\n', 1)
    wide = re.sub(r"^kp = \{ range = \[0\.01, 100\].*\n", "", wide, count=1, flags=re.M)
    wide = re.sub(r"^kp = \{ value = 2\.3,", "kp = { value = 2.3e6,", wide, count=1, flags=re.M)
    path = tmp_path / "wide.toml"
    path.write_text(wide)
    p = load_params(path)
    assert p.amb.kp == 2.3e6 and outside_ranges(p) == []
    with pytest.raises(ParameterError, match=r"table1.kp = 2.3e\+07 is outside its physical limits \[0.01, 1e\+07\]"):
        p.replace(amb__kp=2.3e7)  # the file's range follows its parameter sets
    no_reason = wide.replace('reason = "a rig whose controller scales volts by 1e6"', 'reason = ""')
    path.write_text(no_reason)
    with pytest.raises(ParameterError, match="ranges.table1.kp.reason"):
        load_params(path)


def test_a_local_cluster_that_dies_while_starting_falls_back_to_this_process(tmp_path, monkeypatch):
    """B: a worker killed during start-up or warm-up ("Nanny failed to start", CommClosedError) ended the
    sweep with exit 1 and nothing stored.  Now the embedded cluster is started again, then the sweep runs
    in this process with a warning, and its points are stored (reference: the store's done count)."""
    import amb_validate.sweep.run as run_module
    from amb_validate.sweep import SweepSpec, open_sweep, run_sweep

    starts = []

    def dies(self):
        starts.append(1)
        raise OSError("Nanny failed to start (worker killed)")

    monkeypatch.setattr(run_module._DaskEngine, "__enter__", dies)
    spec = SweepSpec(grid={"rpm": [12000.0]}, t_end=0.01, paper_window=(0.0, 0.01), steady_window=(0.005, 0.01))
    with pytest.warns(DataQualityWarning, match="failed 2 times while starting"):
        result = run_sweep(spec, engine="dask", store=tmp_path / "s.nc", progress=False)
    assert len(starts) == run_module.ENGINE_START_ATTEMPTS
    assert result.stats["engine"].startswith("serial") and result.stats["computed"] == 1
    assert int(open_sweep(tmp_path / "s.nc").to_dataset()["done"].sum()) == 1
    with pytest.raises(Exception, match="dask cluster failed while starting"):  # a given scheduler: an error
        run_sweep(spec, engine="dask", scheduler="tcp://127.0.0.1:1", progress=False)


@pytest.mark.parametrize("rpm, fragment", [("1e9", "text.speed = 1e+09 r/min is outside"),
                                           ("0", "a shaft speed must be a positive number")])
def test_simulate_speeds_are_checked_like_the_sweeps(tmp_path, monkeypatch, rpm, fragment):
    import importlib

    sim_module = importlib.import_module("amb_validate.sim.simulate")
    monkeypatch.setattr(sim_module, "simulate", lambda *a, **k: pytest.fail("the simulation ran"))
    one_error(run("simulate", "--rpm", rpm, "--out", tmp_path / "o.nc"), f"--rpm {float(rpm):g}" if rpm != "0"
              else "--rpm 0.0", fragment)


# --- issue 26, attack review: the limits parse as finite integers ---------------------------------------

@pytest.mark.parametrize("value", ["inf", "1e400", "nan", "2.5", "-inf", "lots"])
@pytest.mark.parametrize("command", [["runup", RUNUP_REC], ["stability", "--rpm", "1000:2000:3"],
                                     ["sweep", "--engine", "serial", "--rpm", "12000"]])
def test_a_limit_that_is_no_whole_number_is_one_line(tmp_path, monkeypatch, value, command):
    """`AMB_VALIDATE_MAX_*=inf` or `=1e400` gave OverflowError in limits (every command).  Reference: a
    limit is a count, so a finite whole number (docs/limits.md)."""
    name = {"runup": "AMB_VALIDATE_MAX_ORDERS", "stability": "AMB_VALIDATE_MAX_CAMPBELL_SPEEDS",
            "sweep": "AMB_VALIDATE_MAX_SWEEP_POINTS"}[command[0]]
    monkeypatch.setenv(name, value)
    extra = ["--out", tmp_path / "o"] if command[0] == "sweep" else []
    one_error(run(*command, *extra), f"{name}={value!r}", "whole number")


def test_a_limit_written_as_a_float_of_a_whole_number_is_that_number(monkeypatch):
    from amb_validate.limits import limit

    monkeypatch.setenv("AMB_VALIDATE_MAX_SWEEP_POINTS", "5e6")
    assert limit("sweep_points") == 5_000_000
    monkeypatch.setenv("AMB_VALIDATE_MAX_SWEEP_POINTS", "5_000_000")
    assert limit("sweep_points") == 5_000_000


# --- the Campbell grid and the multisine lines are bounded ----------------------------------------------

@pytest.mark.parametrize("grid", ["500:20000:100000000", "500:20000:2000000"])
def test_a_campbell_grid_of_millions_of_speeds_is_refused_at_once(monkeypatch, grid):
    """The review: `stability --rpm 500:20000:100000000` hung.  Refused before any eigenvalue."""
    import amb_validate.stability.analysis as analysis

    monkeypatch.setattr(analysis, "campbell", lambda *a, **k: pytest.fail("the Campbell diagram was computed"))
    one_error(run("stability", "--rpm", grid), "AMB_VALIDATE_MAX_CAMPBELL_SPEEDS")


def test_a_multisine_of_billions_of_lines_is_refused_at_once(tmp_path, monkeypatch):
    """The review: `synth --inject multisine --inject-resolution` tiny hung (lines k/period counted by
    arange).  Refused before the lines are made, and before any simulation."""
    import amb_validate.model.injection as injection

    monkeypatch.setattr(injection.np, "arange", lambda *a, **k: pytest.fail("the lines were made"))
    one_error(run("synth", "--out", tmp_path / "r.tdms", "--inject", "multisine", "--inject-resolution", "1e-9"),
              "multisine", "AMB_VALIDATE_MAX_INJECTION_COMPONENTS")
    assert list(tmp_path.iterdir()) == []


# --- every speed is range-checked, typed or stated by a file -------------------------------------------

def _no_keyphasor_csv(tmp_path) -> Path:
    """Displacement channels in µm named by the convention, no keyphasor: the speed is --rpm's alone."""
    import numpy as np

    t = np.arange(4000) / 20000.0
    x = 5.0 * np.cos(2 * np.pi * 200.0 * t)
    path = tmp_path / "nokp.csv"
    rows = "\n".join(f"{a:.6f},{b:.4f},{0.9 * b:.4f},{1.1 * b:.4f},{b:.4f}" for a, b in zip(t, x))
    path.write_text("time [s],left_x [um],left_y [um],right_x [um],right_y [um]\n" + rows + "\n")
    return path


def _rewritten(tmp_path, name, change):
    """rig12k_blocks.tdms read, changed by ``change(raw)`` and written again (export.write_recording)."""
    from amb_validate.export import write_recording
    from amb_validate.io import read

    raw = read(RECORDINGS / "rig12k_blocks.tdms")
    drop = ("source_file", "format", "file_status", "start_time", "scaling", "sample_rate")
    raw.attrs = {k: v for k, v in raw.attrs.items() if k not in drop}
    raw = change(raw) or raw
    return write_recording(raw, tmp_path / name)


SPEED_RANGE = "outside the plausible range of shaft speeds [1, 300000] r/min"


@pytest.mark.parametrize("argv, fragment", [
    (["stability", "--running-rpm", "1e12"], "text.speed = 1e+12 r/min is outside"),
    (["stability", "--rpm", "1e-300:1e-299:3"], "text.speed = 1e-300 r/min is outside"),
    (["stability", "--rpm", "500:1e9:3"], "text.speed = 1e+09 r/min is outside"),
    (["runup", RUNUP_REC, "--slow-roll", "1e9"], "--slow-roll 1e+09 r/min"),
])
def test_typed_speeds_are_range_checked_everywhere(argv, fragment):
    """The review: `stability --running-rpm 1e12` gave |S| inf, zone D, exit 0; `--rpm 1e-300:1e-299:3` a
    LinAlgError.  Reference: paper.toml's text.speed range [1, 300000] r/min, which simulate and sweep apply."""
    one_error(run(*argv), fragment)


@pytest.mark.parametrize("kwargs, fragment", [({"rpm": 1e12}, "running speed 1e+12"),
                                              ({"rpm_range": (1e-300, 1e-299, 3)}, "speed range start 1e-300"),
                                              ({"rpm_range": (500, 1e9, 3)}, "speed range stop 1e+09")])
def test_stability_from_python_checks_its_speeds_too(kwargs, fragment):
    from amb_validate.stability import stability

    with pytest.raises(ParameterError, match=re.escape(fragment)):
        stability(load_params(), **kwargs)


@pytest.mark.parametrize("command", ["compare", "identify"])
@pytest.mark.parametrize("rpm", ["1e6", "1e9"])
def test_rpm_on_a_record_without_keyphasor_is_range_checked(tmp_path, command, rpm):
    """The review: `compare --rpm 1e6` gave a 3X of 9.3e8 µm; `compare/identify --rpm 1e9` on a file without
    a keyphasor an IndexError / a reshape error."""
    one_error(run(command, _no_keyphasor_csv(tmp_path), "--rpm", rpm), f"--rpm {float(rpm):g} r/min", SPEED_RANGE)


def test_a_keyphasor_high_every_second_sample_is_no_speed(tmp_path):
    """The review: a keyphasor toggling every sample read as 600 000 r/min and gave a 1X of 4.1e9 µm.
    Reference: 20 kHz sampling, one pulse per two samples = 10 kHz = 600 000 r/min, above the range."""
    import numpy as np

    def toggling(raw):  # its own high and low levels (on the board's code grid), alternating
        kp = raw["Keyphasor.kp"]
        high, low = float(kp.max()), float(kp.min())
        raw["Keyphasor.kp"] = kp.copy(data=np.where(np.arange(kp.size) % 2, high, low))

    path = _rewritten(tmp_path, "fast_kp.tdms", toggling)
    for command in ("compare", "runup"):
        one_error(run(command, path), "keyphasor channel 'Keyphasor/kp'", "600000 r/min", SPEED_RANGE)
    r = run("info", path)  # info still describes the file, says why the keyphasor gives no speed, and
    assert r.exit_code == 0 and "600000 r/min" in r.stderr, r.output  # falls back to the file's property
    assert "speed        12000 r/min (metadata)" in r.stdout, r.stdout


def test_a_nanosecond_time_step_gives_no_criticals_at_5e8_rpm(tmp_path):
    """The review: runup on a 1e-9 s increment found criticals at 5.4e8 r/min.  The same samples 50 000 times
    faster: 12 000 r/min x 50 000 = 6e8 r/min, outside the range."""
    def nanoseconds(raw):
        return raw.assign_coords(time=raw["time"] * (1e-9 / 5e-5))

    path = _rewritten(tmp_path, "ns.tdms", nanoseconds)
    one_error(run("runup", path), "keyphasor", SPEED_RANGE)


@pytest.mark.parametrize("command", ["compare", "identify"])
def test_a_speed_property_of_1e30_is_ignored_with_a_warning(tmp_path, command):
    """The review: a speed property of 1e30 r/min gave `ValueError: Maximum allowed size exceeded` (compare)
    and a reshape error (identify).  On a file without keyphasor the property is the only speed: warned about,
    ignored, and the record refused for having no speed (one line naming --rpm)."""
    import numpy as np
    import xarray as xr

    from amb_validate.export import write_recording
    from amb_validate.records import load_record

    rec = load_record(_no_keyphasor_csv(tmp_path), rpm=12000.0)
    channels = {f"Displacement/{p}_{a}": ("time", 1e6 * rec["displacement"].sel(plane=p, axis=a).values,
                                          {"units": "um"}) for p in ("left", "right") for a in ("x", "y")}
    raw = xr.Dataset(channels, coords={"time": np.asarray(rec["time"].values)}, attrs={"speed_rpm": 1e30})
    path = write_recording(raw, tmp_path / "fast_property.tdms")
    r = run(command, path)
    one_error(r, "fast_property.tdms", "--rpm")
    assert "property 'speed_rpm'" in r.stderr and SPEED_RANGE in r.stderr, r.stderr


def test_a_scenario_at_1e12_rpm_is_bad_input_not_a_failed_guard(tmp_path, monkeypatch):
    """The review: a scenario at 1e12 r/min exited 1 ("GUARD FAILED") instead of 2."""
    import amb_validate.study.reproduce as reproduce_module

    monkeypatch.setattr(reproduce_module, "run_scenario", lambda *a, **k: pytest.fail("the ensemble ran"))
    one_error(run("reproduce", scenario_with(tmp_path, r"^rpm = .*$", "rpm = 1e12"), "--members", "1"),
              "s.toml", "scenario.rpm", SPEED_RANGE)


@pytest.mark.parametrize("seed, fragment", [("-1", "0..9223372036854775807"), ("1e30", "a seed must"),
                                            ("9223372036854775808", "0..9223372036854775807")])
def test_a_scenario_seed_numpy_would_refuse_is_one_line(tmp_path, monkeypatch, seed, fragment):
    """The review: `reproduce` on a scenario with a negative seed gave numpy's ValueError."""
    import amb_validate.study.reproduce as reproduce_module

    monkeypatch.setattr(reproduce_module, "run_scenario", lambda *a, **k: pytest.fail("the ensemble ran"))
    one_error(run("reproduce", scenario_with(tmp_path, r"^seed = .*$", f"seed = {seed}"), "--members", "1"),
              "s.toml", "ensemble.seed", fragment)


@pytest.mark.parametrize("seed", ["999999999999999999999999", "9223372036854775808"])
def test_synth_seeds_beyond_64_bits_are_one_line(tmp_path, seed):
    """The review: `synth --seed 999999999999999999999999` ended in struct.error (the TDMS property is int64)."""
    one_error(run("synth", "--out", tmp_path / "r.tdms", "--seed", seed, "--t-end", "0.001"), "--seed", "2^63 - 1")
    assert list(tmp_path.iterdir()) == []


# --- the touchdown clearance and the air gap of a rig file ----------------------------------------------

@pytest.mark.parametrize("value, fragment", [("1e-300", "touchdown_clearance"), ("1000", "touchdown_clearance"),
                                             ("0.3", "this rig's air_gap 0.25 mm")])
def test_a_touchdown_clearance_outside_the_air_gap_is_refused(tmp_path, value, fragment):
    """The review: touchdown_clearance 1e-300 m printed a 300-digit ratio; 1 m was accepted, and so was a
    clearance larger than the air gap.  Values in mm, the example rig's air gap 0.25 mm."""
    rig = tmp_path / "rig.toml"
    rig.write_text((REPO / "data" / "rigs" / "example_rig.toml").read_text().replace(
        'touchdown_clearance = { value = 0.125, unit = "mm" }', f'touchdown_clearance = {{ value = {value}, unit = "mm" }}'))
    assert rig.read_text() != (REPO / "data" / "rigs" / "example_rig.toml").read_text()
    one_error(run("info", RECORDINGS / "rig12k_blocks.tdms", "--rig", rig), "rig.toml", fragment)


# --- synth --inject: what cannot be recorded ------------------------------------------------------------

@pytest.mark.parametrize("args, fragment", [
    (["--inject", "multisine", "--inject-band", "20:15000", "--t-end", "0.2"], "above the Nyquist frequency 10000 Hz"),
    (["--inject", "chirp", "--inject-band", "20:15000", "--t-end", "0.8"], "up to 15000 Hz lie above the Nyquist"),
    (["--inject", "chirp", "--inject-band", "20:2000", "--inject-resolution", "10000", "--t-end", "0.2"],
     "2 samples at 20000 Hz"),
    (["--inject", "swept-sine", "--t-end", "0.001"], "0.0833 samples at 20000 Hz"),
])
def test_an_injection_the_board_cannot_record_is_refused_before_simulating(tmp_path, monkeypatch, args, fragment):
    """The review: `synth --inject` accepted bands above Nyquist, a chirp shorter than one sample (here two),
    and 240 tones in 1 ms (4 axes x 60 tones, 4.2 µs each: 0.083 samples at 20 kHz)."""
    import importlib

    sim_module = importlib.import_module("amb_validate.sim.simulate")
    monkeypatch.setattr(sim_module, "simulate", lambda *a, **k: pytest.fail("the simulation ran"))
    monkeypatch.setattr("amb_validate.emulator.simulate", lambda *a, **k: pytest.fail("the simulation ran"), raising=False)
    one_error(run("synth", "--out", tmp_path / "r.tdms", "--sample-rate", "20000", *args), fragment)


# --- sensitivity: injection recordings that say nonsense ------------------------------------------------

def _injection_variant(tmp_path, name, change):
    """inject_multisine_12k_noblocks.tdms with its Injection channels changed by ``change(path, props)``
    on npTDMS's objects (the other channels as they are)."""
    import nptdms

    src = RECORDINGS / "inject_multisine_12k_noblocks.tdms"
    out = tmp_path / name
    with nptdms.TdmsFile.open(str(src)) as f:
        objects = [nptdms.RootObject(dict(f.properties))]
        for group in f.groups():
            objects.append(nptdms.GroupObject(group.name, dict(group.properties)))
            for ch in group.channels():
                props = dict(ch.properties)
                if group.name == "Injection":
                    change(props)
                objects.append(nptdms.ChannelObject(group.name, ch.name, ch.read_data(scaled=False), properties=props))
    with nptdms.TdmsWriter(str(out)) as w:
        w.write_segment(objects)
    return out


@pytest.mark.parametrize("change, fragment", [
    (lambda p: p.update(wf_increment=1e-4), "another time base (10000 Hz"),
    (lambda p: p.update(injection_description=p["injection_description"].replace('"period_s": 0.1',
                                                                                  '"period_s": 1e-30')),
     "holds 0 samples"),
    (lambda p: p.update(injection_description='{"kind": "multisine", "period_s": '), "not valid JSON"),
    (lambda p: p.update(injection_description='["multisine"]'), "not a JSON object"),
    (lambda p: p.update(injection_scale_V_per_m="twenty"), "injection_scale_V_per_m"),
])
def test_an_injection_recording_that_says_nonsense_is_one_line(tmp_path, change, fragment):
    """The review: injection channels on another time base (10 against 20 kHz) were accepted without a word;
    a huge resolution (a tiny period) gave ZeroDivisionError, a corrupt description JSONDecodeError."""
    path = _injection_variant(tmp_path, "inj.tdms", change)
    one_error(run("sensitivity", path), "inj.tdms", fragment)


def test_the_injection_variant_itself_reads_as_the_original(tmp_path):
    """The helper above, unchanged, gives the original's peaks (so each case fails for its own change)."""
    import json

    path = _injection_variant(tmp_path, "same.tdms", lambda p: None)
    a, b = run("sensitivity", path, "--json"), run("sensitivity", RECORDINGS / "inject_multisine_12k_noblocks.tdms",
                                                   "--json")
    assert a.exit_code == b.exit_code == 0, a.output
    assert json.loads(a.stdout)["iso14839_3"] == json.loads(b.stdout)["iso14839_3"]


# --- runup angles, strict JSON ------------------------------------------------------------------------

def test_runup_refuses_an_unbalance_angle_of_1e300_degrees(monkeypatch):
    """The review: `runup --unbalance-angle 1e300` was accepted (nothing of it is left modulo a turn)."""
    import amb_validate.runup.files as files

    monkeypatch.setattr(files, "load_record", lambda *a, **k: pytest.fail("the record was read"), raising=False)
    one_error(run("runup", RUNUP_REC, "--unbalance-angle", "1e300"), "--unbalance-angle 1e+300", "[-360, 360] deg")


@pytest.mark.parametrize("argv", [["stability", "--json"], ["stability", "--json", "--rpm", "1000:2000:3"],
                                  ["sensitivity", RECORDINGS / "inject_multisine_12k_noblocks.tdms", "--json"]])
def test_json_output_is_strict_json(argv):
    """The review: `stability --json` wrote a bare NaN, which strict JSON parsers reject (RFC 8259 has no
    NaN).  Reference: a parser that refuses NaN/Infinity, and at least one null where a value is missing."""
    import json

    def refuse(constant):
        raise ValueError(f"non-standard JSON constant {constant}")

    r = run(*argv)
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout, parse_constant=refuse)
    assert isinstance(doc, dict)
    if argv[0] == "stability":
        assert "null" in r.stdout  # the margins that do not exist, and the Campbell cells


# --- rig chain properties of the wrong type -------------------------------------------------------------

@pytest.mark.parametrize("value", ["[1, 2, 3]", "null", "42", '"a string"', "{not json"])
@pytest.mark.parametrize("fmt", ["tdms", "lvm"])
def test_an_emulator_chain_of_the_wrong_type_is_one_line(tmp_path, value, fmt):
    """The review: a rig chain property of the wrong type (list, null, number, string) in TDMS or LVM gave
    `AttributeError: ... has no attribute 'items'` (info, compare)."""
    def chain(raw):
        raw.attrs["emulator_chain"] = value

    src = _rewritten(tmp_path, "src.tdms", chain)
    path = src
    if fmt == "lvm":
        from amb_validate.export import write_recording
        from amb_validate.io import read

        raw = read(src)
        raw.attrs = {k: v for k, v in raw.attrs.items()
                     if k not in ("source_file", "format", "file_status", "start_time", "scaling", "sample_rate")}
        path = write_recording(raw, tmp_path / "chain.lvm")
    for command in ("info", "compare"):
        one_error(run(command, path), "property emulator_chain", "not a usable emulator chain")
