"""Issue 16 B/D7: `reproduce --out` under SIGTERM and SIGINT ends with the documented code, leaves the
previous report whole and no temporary folder; a rerun replaces its own previous report.

Real processes (the console entry point installs the handlers): reference is the file system before and
after (the old report's bytes, the folder listing), and the exit codes DESIGN.md documents (143 SIGTERM,
130 for Ctrl-C in the sweep, 1 "Aborted!" for Ctrl-C elsewhere).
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
                                                  ("SIGINT", 1, "Aborted!")])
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
    assert sorted(p.name for p in out.iterdir()) == ["reduction.png", "report.html", "reproduction.json",
                                                     "reproduction.nc"]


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
