"""Balancing (issue 25): trial weights and measured influence coefficients, the model-based correction from the
identified unbalance, ISO 21940-11 balance quality; docs/balancing.md.

``weights`` trial/correction weights and the split onto fixed positions, ``vectors`` the 1X vectors of a run
with their uncertainty, ``influence`` the influence-coefficient method (least squares over probes and speeds),
``model_route`` the model's influence coefficients and the correction of the identified unbalance, ``iso21940``
the balance quality grades, ``result`` :class:`BalanceResult`, ``core`` :func:`balance`, ``files``
:func:`balance_files` (what ``amb-validate balance`` does).
"""

from amb_validate.balance.core import balance
from amb_validate.balance.files import balance_files
from amb_validate.balance.influence import WeakTrialWarning, fit_influence
from amb_validate.balance.iso21940 import GRADES, parse_grade, permissible_unbalance, quality
from amb_validate.balance.result import BalanceResult
from amb_validate.balance.vectors import NoKeyphasorError, OneX, one_x
from amb_validate.balance.weights import Weight, split_onto_positions

__all__ = ["balance", "balance_files", "BalanceResult", "Weight", "OneX", "one_x", "fit_influence",
           "WeakTrialWarning", "NoKeyphasorError", "split_onto_positions", "quality", "parse_grade",
           "permissible_unbalance", "GRADES"]
