"""Shared test fixtures.

``realdata`` points at ``../shared/realdata`` beside the repository (files written by LabVIEW/DAQmx,
never copied into the project); tests using it are skipped where the folder is absent.
"""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")  # tests never open windows

REPO = Path(__file__).resolve().parents[1]
REALDATA = Path(os.environ.get("AMB_VALIDATE_REALDATA", REPO.parent / "shared" / "realdata"))


@pytest.fixture(scope="session")
def realdata() -> Path:
    """Folder of real NI/LabVIEW files; skips the test when it is absent."""
    if not REALDATA.is_dir():
        pytest.skip(f"real LabVIEW/DAQmx files not found at {REALDATA}")
    return REALDATA


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO


_SUMMARY = pytest.StashKey[list]()


@pytest.fixture
def record_for_summary(request):
    """Record a text block that the terminal summary prints after the run (also with ``-q``): the CI log
    then shows it in every run, e.g. the reproduction check's table."""

    def record(title: str, text: str) -> None:
        blocks = request.config.stash.get(_SUMMARY, [])
        blocks.append((title, text))
        request.config.stash[_SUMMARY] = blocks

    return record


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    for title, text in config.stash.get(_SUMMARY, []):
        terminalreporter.write_sep("=", title)
        for line in text.splitlines():
            terminalreporter.write_line(line)
