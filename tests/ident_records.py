"""Rig-emulator recordings of known truth shared by the identification tests (cached per session).

Truth: the shipped parameter file with the unbalance 1.4x (e_r = 11.2 µm) at beta = 40° from the
keyphasor mark.  The records go through the emulated probe chain and the rig file, as a user's would.
"""

from __future__ import annotations

import functools
import math
import tempfile
from pathlib import Path

from amb_validate import emulator
from amb_validate.calibration import load_rig, to_displacement
from amb_validate.model.params import load_params

TRUE_FACTOR = 1.4
TRUE_PHASE = math.radians(40.0)


def truth_params():
    p = load_params()
    return p.replace(rotor__unbalance_eccentricity=TRUE_FACTOR * p.rotor.unbalance_eccentricity,
                     rotor__unbalance_phase=TRUE_PHASE)


@functools.lru_cache(maxsize=None)
def rig_file() -> Path:
    path = Path(tempfile.mkdtemp(prefix="amb_ident_")) / "rig.toml"
    emulator.write_rig_file(path)
    return path


@functools.lru_cache(maxsize=None)
def raw_recording(seed: int = 0, law: str = "pid_nonlinear", blocks: bool = False, t_end: float = 0.1,
                  sample_rate: float = 20000.0, settle: float = 0.3):
    return emulator.emulate(truth_params(), t_end=t_end, blocks=blocks, seed=seed, settle=settle, sample_rate=sample_rate,
                       options={"amb_force_law": law})


def recording(seed: int = 0, law: str = "pid_nonlinear", blocks: bool = False, t_end: float = 0.1,
              sample_rate: float = 20000.0, settle: float = 0.3):
    """A calibrated record (a fresh copy: tests may change it)."""
    raw = raw_recording(seed, law, blocks, t_end, sample_rate, settle)
    return to_displacement(raw, load_rig(rig_file()), warn=False)
