"""amb_validate: AMB rotor-rig recordings, the reference rotor-AMB-assault-block model, and their comparison.

The public API is re-exported here lazily, so ``import amb_validate`` stays fast (numba and matplotlib
load only when a simulation or a plot is asked for).
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_LAZY = {
    "read": "amb_validate.io",
    "read_tdms": "amb_validate.io.tdms",
    "read_lvm": "amb_validate.io.lvm",
    "read_csv": "amb_validate.io.csv",
    "load_rig": "amb_validate.calibration",
    "to_displacement": "amb_validate.calibration",
    "read_displacement": "amb_validate.calibration",
    "load_params": "amb_validate.model.params",
    "simulate": "amb_validate.sim.simulate",
    "simulate_matched": "amb_validate.sim.simulate",
    "simulate_batch": "amb_validate.sim.simulate",
    "SimulationResult": "amb_validate.sim.simulate",
    "SpeedProfile": "amb_validate.model.speed_profile",
    "compare": "amb_validate.compare",
    "compare_files": "amb_validate.compare",
    "Comparison": "amb_validate.compare",
    "load_record": "amb_validate.records",
    "find_rig": "amb_validate.records",
    "runup_files": "amb_validate.runup",
    "RunupReport": "amb_validate.runup",
    "SweepSpec": "amb_validate.sweep",
    "run_sweep": "amb_validate.sweep",
    "open_sweep": "amb_validate.sweep",
    "SweepResult": "amb_validate.sweep",
    # (the function amb_validate.balance.balance is not re-exported: the name is its package's)
    "balance_files": "amb_validate.balance",
    "BalanceResult": "amb_validate.balance",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'amb_validate' has no attribute {name!r}")


def __dir__():
    """The lazy names too, so that tab completion and ``dir()`` show ``read``, ``load_rig``, ..."""
    return sorted(set(globals()) | set(_LAZY))
