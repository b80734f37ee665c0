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
