"""The four controller options of :class:`~amb_validate.model.params.ModelOptions` (``controller_delay``,
``controller_sample_rate``, ``amplifier_bandwidth``, ``antialias_bandwidth``): their bounds and the check of
a value (a number, or the text of one from ``--model-option``).  What they mean: model/controller.py."""

from __future__ import annotations

import math

from amb_validate.errors import ParameterError

#: the controller options: (smallest value above 0, largest value, unit); 0 is always allowed (the default:
#: none / continuous / ideal).  The bounds refuse unit typos (a delay in µs written as 50, a rate in kHz
#: written as 20), not designs: digital AMB controllers sample at 1-100 kHz with 10-500 µs of delay,
#: amplifiers have 0.5-10 kHz of bandwidth
CONTROLLER_OPTION_RANGES = {
    "controller_delay": (0.0, 0.01, "s"),
    "controller_sample_rate": (100.0, 10.0e6, "Hz"),
    "amplifier_bandwidth": (1.0, 100.0e6, "Hz"),
    "antialias_bandwidth": (1.0, 100.0e6, "Hz"),
}


def controller_number(name, value, low, high, unit) -> float:
    """A controller option as a float (a number, or the text of one from ``--model-option``)."""
    number = value
    if isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            raise ParameterError(f"option {name} = {value!r} is not a number [{unit}]") from None
    if isinstance(number, bool) or not isinstance(number, (int, float)) or not math.isfinite(number):
        raise ParameterError(f"option {name} must be a finite number [{unit}], got {value!r}")
    number = float(number)
    if number < 0.0:
        raise ParameterError(f"option {name} = {value!r} must not be negative (0: {_CONTROLLER_ZERO[name]})")
    if number != 0.0 and not (low <= number <= high):
        raise ParameterError(f"option {name} = {number:g} {unit} is outside [{low:g}, {high:g}] {unit} "
                             f"(0: {_CONTROLLER_ZERO[name]}); a unit typo?")
    return number


_CONTROLLER_ZERO = {"controller_delay": "no delay", "controller_sample_rate": "continuous",
                    "amplifier_bandwidth": "ideal amplifier", "antialias_bandwidth": "no anti-alias filter"}


__all__ = ["CONTROLLER_OPTION_RANGES", "controller_number"]
