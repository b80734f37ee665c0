"""Issue 16 B/D7: `reproduce --out` under SIGTERM and SIGINT ends with the documented code, leaves the
previous report whole and no temporary folder; a rerun replaces its own previous report.

Real processes (the console entry point installs the handlers): reference is the file system before and
after (the old report's bytes, the folder listing), and the exit codes DESIGN.md documents (143 SIGTERM,
130 Ctrl-C, for every command).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

import pytest

ARGS = ["reproduce", "physical", "--members", "1"]

_KILL_WHILE_WRITING = textwrap.dedent("""
    import os, signal, sys
    import amb_validate.report.reproduction as rep

    def html_then_signal(*args, **kwargs):
        os.kill(os.getpid(), getattr(signal, sys.argv[1]))  # a signal in the middle of writing the report
        return "<html>not reached</html>"

    if sys.argv[1] != "none":
        rep.reproduction_html = html_then_signal
    from amb_validate.cli import main
    main(sys.argv[2:])
""")


@pytest.fixture(scope="module")
def previous_report(tmp_path_factory):
    root = tmp_path_factory.mktemp("reproduce")
    script = root / "script.py"
    script.write_text(_KILL_WHILE_WRITING)
    out = root / "report"
    first = subprocess.run([sys.executable, str(script), "none", *ARGS, "--out", str(out)], capture_output=True,
                           text=True, timeout=600)
    assert first.returncode == 0, first.stderr
    return root, script, out


def _listing(root):
    return sorted(p.name for p in root.iterdir())


@pytest.mark.parametrize("name, code, message", [("SIGTERM", 128 + signal.SIGTERM, "terminated (SIGTERM)"),
                                                  ("SIGINT", 128 + signal.SIGINT, "interrupted (Ctrl-C)")])
def test_a_signal_while_the_report_is_written_leaves_the_old_report(previous_report, name, code, message):
    root, script, out = previous_report
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    listing = _listing(root)
    r = subprocess.run([sys.executable, str(script), name, *ARGS, "--out", str(out)], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == code and message in r.stderr, (r.returncode, r.stderr)
    assert "Exception ignored" not in r.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert _listing(root) == listing  # no .report.*.tmp or .old folder left


def test_a_rerun_replaces_its_own_previous_report(previous_report):
    root, script, out = previous_report
    r = subprocess.run([sys.executable, str(script), "none", *ARGS, "--out", str(out)], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr  # D7: it was refused as "holds other files"
    assert sorted(p.name for p in out.iterdir()) == [".amb-validate-report.json", "reduction.png", "report.html",
                                                     "reproduction.json", "reproduction.nc"]


def _wait_for_sigterm_handler(proc, timeout=120.0):
    """Wait until ``proc`` catches SIGTERM (Linux: bit 15 of SigCgt in /proc/<pid>/status), i.e. until the
    console entry point has installed its handlers.  Before that the process is still importing: a SIGTERM
    there takes the default action (killed, nothing written yet); counting the delays from the handler
    makes them independent of how long the imports take on the machine.  Returns True
    once it does, False if the process ended or the timeout passed without it (the handler was never
    installed), None where /proc cannot tell (after waiting 3 s)."""
    status = f"/proc/{proc.pid}/status"
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            with open(status) as fh:
                caught = next(int(line.split()[1], 16) for line in fh if line.startswith("SigCgt:"))
        except (OSError, StopIteration):
            time.sleep(3.0)
            return None
        if caught & (1 << (signal.SIGTERM - 1)):
            return True
        time.sleep(0.01)
    return False


def test_sigterm_from_outside_at_any_moment_ends_the_run_cleanly(previous_report):
    """A SIGTERM from another process a few seconds into the run (computing, or writing; counted from the
    moment the entry point catches SIGTERM): exit 143 within seconds with the "terminated" line, no
    temporary folder, the previous report whole; or, if the run had finished, its new report whole (the
    signal then came in the interpreter's teardown).  Delays 1, 2 and 3 s: a warm run takes about 3 s, so
    they fall before, near and after its end (a SIGTERM 2 s in was seen in the teardown)."""
    root, script, out = previous_report
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    listing = _listing(root)
    for delay in (1.0, 2.0, 3.0):
        proc = subprocess.Popen([sys.executable, str(script), "none", *ARGS, "--out", str(out)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        caught = _wait_for_sigterm_handler(proc)
        if caught is False:
            proc.kill()
            proc.communicate()
            pytest.fail("the entry point never caught SIGTERM (no handler installed)")
        time.sleep(delay)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=120)
        finished = "report: " in stdout  # printed after the report was saved
        if proc.returncode == 0 or (proc.returncode == -signal.SIGTERM and finished):
            # it had finished: a new report, whole.  A SIGTERM in the interpreter's teardown, after the
            # command returned, meets the default action (Python resets its handlers when it finalises):
            # killed, which a shell reports as 143 too, with nothing left to write
            assert sorted(p.name for p in out.iterdir()) == sorted(before)
            assert _listing(root) == listing
            before = {p.name: p.read_bytes() for p in out.iterdir()}  # the previous report of the next run
            continue
        assert proc.returncode == 128 + signal.SIGTERM, (proc.returncode, stderr)
        assert "terminated (SIGTERM)" in stderr
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before
        assert _listing(root) == listing


# --- issue 26: a signal ends every command with one line and 130 / 143 ----------------------------------

REPO = __import__("pathlib").Path(__file__).resolve().parents[1]
REC = REPO / "data" / "recordings"

#: every command, with a short run; {out} is a fresh output path in the test's folder
COMMANDS = {
    "info": ["info", REC / "rig12k_blocks.tdms"],
    "rig init": ["rig", "init", REC / "rig12k_blocks.tdms"],
    "simulate": ["simulate", "--t-end", "0.002", "--out", "{out}.nc"],
    "synth": ["synth", "--t-end", "0.01", "--out", "{out}.tdms"],
    "compare": ["compare", REC / "rig12k_blocks.tdms", "--out", "{out}"],
    "runup": ["runup", REC / "runup_2k_20k_noblocks.tdms", "--waterfall-lines", "0", "--out", "{out}"],
    "stability": ["stability", "--rpm", "1000:2000:3", "--out", "{out}"],
    "sensitivity": ["sensitivity", REC / "inject_multisine_12k_noblocks.tdms", "--out", "{out}"],
    "identify": ["identify", REC / "rig12k_blocks.tdms", "--window", "0:0.02", "--out", "{out}"],
    "sweep": ["sweep", "--engine", "serial", "--rpm", "12000", "--t-end", "0.01", "--out", "{out}"],
    "reproduce": ["reproduce", "physical", "--members", "1", "--out", "{out}"],
    "balance": ["balance", REC / "rig12k_noblocks.tdms", "--trial", REC / "rig12k_blocks.tdms", "--trial-weight",
                "0.5:30:0", "--out", "{out}"],
    "calibrate": ["calibrate", REC / "runup_2k_20k_noblocks.tdms", "--fit", "kp", "--no-blocks", "--out", "{out}"],
}

#: sends the signal to this process at a chosen late moment of the run, then runs the console entry point
_LATE = textwrap.dedent("""
    import os, signal, sys
    import click

    sig, where, argv = getattr(signal, sys.argv[1]), sys.argv[2], sys.argv[3:]

    def kill():
        os.kill(os.getpid(), sig)

    if where == "result":  # the command prints its result: everything is computed
        echo = click.echo

        def echo_then_signal(*args, **kwargs):
            if not kwargs.get("err"):
                kill()
            return echo(*args, **kwargs)

        click.echo = echo_then_signal
    elif where == "report":  # the report folder's last file, before it replaces the folder
        import amb_validate._report_folder as folders
        marker = folders._marker_text
        folders._marker_text = lambda *a, **k: (kill(), marker(*a, **k))[1]
    elif where == "kernel":  # the interrupt as numba's dispatcher returns it from a kernel call
        import amb_validate.sim.kernels as kernels
        def interrupted(*args, **kwargs):
            raise SystemError("CPUDispatcher(<function advance_batch>) returned a result with an exception set") \\
                from (KeyboardInterrupt() if sig == signal.SIGINT else __import__(
                    "amb_validate.cli._common", fromlist=["Terminated"]).Terminated())
        for name in ("advance_batch", "integrate_core", "integrate_batch"):
            if hasattr(kernels, name):
                setattr(kernels, name, interrupted)
    elif where == "exit":  # after the command returned: an exit handler (the run is complete)
        import atexit, time
        atexit.register(lambda: (kill(), time.sleep(5)))
    from amb_validate.cli import main
    main(argv)
""")

SIGNALS = {"SIGINT": (128 + signal.SIGINT, "interrupted (Ctrl-C)"), "SIGTERM": (128 + signal.SIGTERM, "terminated (SIGTERM)")}


def _late(tmp_path, name, where, command):
    script = tmp_path / "late.py"
    script.write_text(_LATE)
    out = tmp_path / "out"
    argv = [str(a).replace("{out}", str(out)) for a in COMMANDS[command]]
    return subprocess.run([sys.executable, str(script), name, where, *argv], capture_output=True, text=True,
                          timeout=600, cwd=tmp_path), out


def _assert_signal_line(r, name):
    code, message = SIGNALS[name]
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("amb-validate:") and "warning" not in ln]
    assert r.returncode == code, (r.returncode, r.stderr)
    assert len(lines) == 1 and message in lines[0], r.stderr
    assert "Traceback" not in r.stderr and "Exception ignored" not in r.stderr and "Error" not in r.stderr, r.stderr


def _alternating(commands, both=()):
    """(command, signal) pairs: the signals in turn over the commands (each code path seen by every kind of
    command at a fraction of the cost of all pairs), both signals for the commands in ``both``."""
    names = sorted(SIGNALS)
    pairs = [(c, names[i % 2]) for i, c in enumerate(sorted(commands))]
    return pairs + [(c, n) for c in both for n in names if (c, n) not in pairs]


@pytest.mark.slow
@pytest.mark.parametrize("command, name", _alternating(COMMANDS, both=("compare", "identify", "synth")))
def test_a_signal_late_in_any_command_is_one_line_and_its_code(tmp_path, command, name):
    """The review: SIGINT/SIGTERM late in a run printed a traceback from compare, identify, runup, stability,
    sensitivity and synth; Ctrl-C ended the others with "Aborted!" and exit 1.  The signal lands as the
    command prints its result (everything computed): one line, 130 / 143, and no output folder is left
    half-written (reference: DESIGN.md's exit codes; the file system)."""
    r, out = _late(tmp_path, name, "result", command)
    _assert_signal_line(r, name)
    leftovers = [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert leftovers == [], leftovers  # no temporary folder, no lock file


@pytest.mark.slow
@pytest.mark.parametrize("command, name", _alternating(["balance", "compare", "runup", "stability", "sensitivity",
                                                       "reproduce"]))
def test_a_signal_while_a_report_is_written_leaves_no_report(tmp_path, command, name):
    """A signal as the report folder gets its last file: the command ends with its line and code, and the
    folder does not exist (it is renamed into place only whole)."""
    r, out = _late(tmp_path, name, "report", command)
    _assert_signal_line(r, name)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["late.py"]


@pytest.mark.parametrize("command", ["identify", "sweep"])
def test_an_interrupt_inside_a_kernel_call_is_the_interrupt(tmp_path, command):
    """The review: `identify` interrupted inside advance_batch raised `SystemError: CPUDispatcher ... returned
    a result with an exception set`; a sweep took it for a failed point and went on (exit 0 or 1).  CPython
    builds that SystemError with the interrupt as its cause (Objects/call.c, _Py_CheckFunctionResult): the
    kernels are replaced by a function raising exactly that, and the command must end as interrupted."""
    r, out = _late(tmp_path, "SIGINT", "kernel", command)
    _assert_signal_line(r, "SIGINT")
    if command == "sweep":
        assert "the finished points are in" in r.stderr


@pytest.mark.parametrize("command", ["info", "sweep"])
def test_a_signal_after_the_command_finished_is_not_exit_0(tmp_path, command):
    """The review: `sweep` interrupted exited 0.  A signal that lands in an exit handler is swallowed by
    Python (the handler's exception is only printed) and the process exited 0 as if nothing happened; now it
    ends at once with the signal's code and says the run had finished (its outputs are whole)."""
    r, out = _late(tmp_path, "SIGINT", "exit", command)
    assert r.returncode == 128 + signal.SIGINT, (r.returncode, r.stderr)
    assert "it came after the command had finished" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert r.stdout.strip(), "the command's own output is complete"


def test_an_error_that_an_interrupt_caused_is_the_interrupt(monkeypatch):
    """`ImportError: initialization failed` (an extension module's import cut by Ctrl-C, scipy's HiGHS seen
    in the review) and a reader's own error wrapping it end as the interrupt, in process too."""
    from click.testing import CliRunner

    import amb_validate.stability as stability
    from amb_validate._atomic import interrupt_in
    from amb_validate.cli import cli
    from amb_validate.errors import FormatError

    def cut_import(*args, **kwargs):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            try:
                raise ImportError("initialization failed") from exc
            except ImportError as imp:
                raise FormatError("x.tdms: corrupt TDMS file") from imp

    monkeypatch.setattr(stability, "stability_files", cut_import)
    r = CliRunner().invoke(cli, ["stability"])
    assert r.exit_code == 130 and "interrupted (Ctrl-C)" in r.stderr and "error" not in r.stderr, r.output
    assert interrupt_in(ValueError("plain")) is None
    try:  # an error raised while a finally clause or an except block handled the interrupt: its context
        try:
            raise KeyboardInterrupt
        finally:
            {}["cleanup that failed"]
    except KeyError as exc:
        assert isinstance(interrupt_in(exc), KeyboardInterrupt) and exc.__cause__ is None
