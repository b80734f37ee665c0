"""Model validation with an uncertainty budget, after ASME V&V 20-2009 (docs/validation.md).

Does the model agree with the rig within what we know?  For every validation quantity (what compare,
runup and sensitivity compute, chosen so that the unknown unbalance does not decide it) and channel:

* the comparison error E = S − D, the simulated minus the measured value, in the quantity's unit;
* the validation uncertainty u_val = √(u_num² + u_input² + u_D²):
  - u_num, the numerics: the observed change of S when the simulation is repeated at a 10× tighter
    tolerance, with a longer run-in, on a finer output grid where it matters;
  - u_input, the uncertain inputs: the ``[uncertainty]`` of the parameter or rig file (documented defaults
    otherwise) propagated by a seeded Latin-hypercube ensemble on the sweep's engines, with first-order
    sensitivity indices naming the input that dominates;
  - u_D, the measurement: noise and converter step, keyphasor timing, probe calibration, the window's
    statistical spread, the tracking's speed resolution;
* the verdict: ``consistent`` (|E| ≤ k u_val, k = 2 by default), ``model error`` with the excess
  |E| − k u_val (the least model-form error the comparison proves), or ``not comparable`` (a side lacks
  the quantity).

Why a package of its own: :mod:`amb_validate.validation` already means the validators of input files
(scenario files); "V&V" is the name of this method in the standards.

Modules: ``budget`` (the combination, :class:`ValidationEntry`, :class:`ValidationBudget`), ``quantities``
(the registry: one small function per quantity), ``uncertainty`` (which inputs a run has), ``ensemble``
(Latin hypercube, members on the engines, indices), ``measurement`` (u_D), ``core`` (assembling a budget),
``compare``, ``runup``, ``sensitivity`` (one budget each), ``files`` (the commands' options).
"""

from __future__ import annotations

from amb_validate.vv.budget import (
    CALIBRATED,
    DEFAULT_K,
    VALIDATED,
    VERDICTS,
    ValidationBudget,
    ValidationEntry,
    comparison_error,
    validation_uncertainty,
    verdict,
)
from amb_validate.vv.ensemble import DEFAULT_MEMBERS, DEFAULT_SEED
from amb_validate.vv.files import ValidationOptions, validation_options
from amb_validate.vv.quantities import QUANTITIES, quantity

__all__ = ["ValidationBudget", "ValidationEntry", "ValidationOptions", "validation_options", "comparison_error",
           "validation_uncertainty", "verdict", "quantity", "QUANTITIES", "DEFAULT_K", "DEFAULT_MEMBERS",
           "DEFAULT_SEED", "VERDICTS", "VALIDATED", "CALIBRATED", "compare_budget", "runup_budget",
           "sensitivity_budget"]


def __getattr__(name):  # the budgets import compare/runup/sim: only when asked for
    if name == "compare_budget":
        from amb_validate.vv.compare import compare_budget

        return compare_budget
    if name == "runup_budget":
        from amb_validate.vv.runup import runup_budget

        return runup_budget
    if name == "sensitivity_budget":
        from amb_validate.vv.sensitivity import sensitivity_budget

        return sensitivity_budget
    raise AttributeError(name)
