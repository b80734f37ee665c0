"""TOML quantities to SI (amb_validate/units.py): unknown units name the accepted ones."""

from __future__ import annotations

import pytest

from amb_validate.errors import ParameterError


def test_unknown_unit_lists_the_accepted_ones():
    # "mm/V" (an inverse sensitivity) used to get only "unknown unit 'mm/V'"
    from amb_validate.units import to_si

    with pytest.raises(ParameterError, match=r"unknown unit 'mm/V'; a sensitivity takes V/m, mV/um, V/mm"):
        to_si(50.0, "mm/V", "sensitivity", key="probe[0].sensitivity")
