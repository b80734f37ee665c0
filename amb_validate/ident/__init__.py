"""Identification of unbalance and contact stiffness with Kalman filters on the reference model.

``identify(measured, params)`` runs joint state and parameter estimation on a displacement record
(the common data model) and returns an :class:`Identification`: estimates with standard deviations,
95 % intervals and their time histories, the innovations with their consistency statistics, a
least-squares 1X answer beside the Kalman one, and "not identifiable" where the data carry too little
information.  See :mod:`amb_validate.ident.filters` for which filter is used where, and why, and
``docs/identification.md`` for the validation and the contact-stiffness observability study.
"""

from __future__ import annotations

from amb_validate.ident._data import SpeedVariationWarning, UndefinedPhaseWarning, filter_data, noise_floor
from amb_validate.ident.baseline import LeastSquaresUnbalance, least_squares_unbalance
from amb_validate.ident.filters import FilterDivergenceError, KernelUKF, LinearKF
from amb_validate.ident.identify import (
    IDENTIFIABLE_RATIO,
    InconsistentFilterWarning,
    FilterDivergedWarning,
    NotIdentifiableWarning,
    identified_params,
    identify,
)
from amb_validate.ident.result import Estimate, Identification

__all__ = [
    "identify",
    "identified_params",
    "Identification",
    "Estimate",
    "LeastSquaresUnbalance",
    "least_squares_unbalance",
    "filter_data",
    "noise_floor",
    "KernelUKF",
    "LinearKF",
    "FilterDivergenceError",
    "NotIdentifiableWarning",
    "FilterDivergedWarning",
    "UndefinedPhaseWarning",
    "InconsistentFilterWarning",
    "SpeedVariationWarning",
    "IDENTIFIABLE_RATIO",
]
