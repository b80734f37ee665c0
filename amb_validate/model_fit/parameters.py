"""What ``calibrate`` can fit: each name as paper.toml (or ModelOptions) spells it, where it lives in a
:class:`~amb_validate.model.params.Params` and in a parameter file, its unit, and its scale.

The *scale* of a parameter is the size it is known to before calibration: its value in the parameter
file, or for a value of 0 (no delay, an ideal amplifier) a typical size (:data:`ZERO_SCALES`).  It plays
the role of identify's prior standard deviation: a parameter counts as determined by the data when its
standard deviation is at most ``IDENTIFIABLE_RATIO`` (0.5, identify's rule) of its scale.

The amplifier and anti-alias bandwidths are fitted as their time constants τ = 1/(2π f) (0: ideal, so the
fit can start from the ideal amplifier and move smoothly), and reported as bandwidths [Hz].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from amb_validate.errors import ParameterError

#: a parameter is determined by the data when its std is at most this fraction of its scale (identify's rule)
from amb_validate.ident.identify import IDENTIFIABLE_RATIO  # noqa: E402  (one rule for both commands)

#: the scale of a parameter whose file value is 0 [SI]: typical of a 5-50 kHz digital AMB loop
ZERO_SCALES = {"ki": 10.0, "kd": 1e-3, "controller_delay": 1e-4, "amplifier_tau": 1.0 / (2 * math.pi * 2000.0),
               "antialias_tau": 1.0 / (2 * math.pi * 10000.0)}


@dataclass(frozen=True)
class Fittable:
    """One fittable parameter.

    Attributes
    ----------
    name : as the user types it (``--fit``) and the JSON reports it
    field : ``"amb.kp"`` / ``"rotor.mass"`` / ``"options.controller_delay"``: where it lives in Params
    section, key : where it lives in a parameter file (``"table1"``, ``"kp"``; ``"options"`` for options)
    unit : SI unit of the reported value;  lower : smallest allowed value (SI)
    what : one line for tables and messages
    time_constant : fitted as τ = 1/(2π f) (the bandwidths)
    """

    name: str
    field: str
    section: str
    key: str
    unit: str
    lower: float
    what: str
    time_constant: bool = False

    def get(self, params) -> float:
        """The value in ``params`` [SI] (a bandwidth as its time constant τ [s] when ``time_constant``)."""
        part, attr = self.field.split(".")
        value = float(getattr(getattr(params, part), attr))
        if self.time_constant:
            return 1.0 / (2 * math.pi * value) if value > 0 else 0.0
        return value

    def changes(self, value: float) -> dict:
        """``Params.replace`` keywords setting it to ``value`` [SI; τ for a bandwidth].  A time constant so
        short that its bandwidth is beyond the option's range is the ideal element (0): the model is then
        continuous in τ down to 0."""
        part, attr = self.field.split(".")
        if self.time_constant:
            from amb_validate.model.controller_options import CONTROLLER_OPTION_RANGES

            value = 1.0 / (2 * math.pi * value) if value > 0 else 0.0
            if value > CONTROLLER_OPTION_RANGES[attr][1]:
                value = 0.0
        return {f"{part}__{attr}": float(value)}

    def reported(self, value: float) -> float:
        """The value as reported (a bandwidth [Hz] for a time constant τ; inf for τ = 0)."""
        if self.time_constant:
            return 1.0 / (2 * math.pi * value) if value > 0 else math.inf
        return value

    def scale(self, params) -> float:
        """The parameter's scale [SI] (module docstring)."""
        value = abs(self.get(params))
        return value if value > 0 else ZERO_SCALES[self.fit_name]

    @property
    def fit_name(self) -> str:
        """The name of the fitted variable (``amplifier_tau`` for ``amplifier_bandwidth``)."""
        return self.name.replace("_bandwidth", "_tau") if self.time_constant else self.name


FITTABLE = {f.name: f for f in (
    Fittable("kp", "amb.kp", "table1", "kp", "1", 0.0, "proportional gain kp"),
    Fittable("ki", "amb.ki", "table1", "ki", "1/s", 0.0, "integral gain ki"),
    Fittable("kd", "amb.kd", "table1", "kd", "s", 0.0, "derivative gain kd"),
    Fittable("tau_d", "amb.tau_d", "table1", "tau_d", "s", 0.0, "derivative filter time constant tau_d"),
    Fittable("amplifier_gain", "amb.amplifier_gain", "text", "amplifier_gain", "A/V", 0.0, "amplifier gain G_A"),
    Fittable("rotor_mass", "rotor.mass", "table2", "rotor_mass", "kg", 0.0, "rotor mass m_r"),
    Fittable("transverse_moment", "rotor.transverse_moment", "table2", "transverse_moment", "kg*m^2", 0.0,
             "transverse moment of inertia J"),
    Fittable("polar_moment", "rotor.polar_moment", "table2", "polar_moment", "kg*m^2", 0.0,
             "polar moment of inertia J_z"),
    Fittable("controller_delay", "options.controller_delay", "options", "controller_delay", "s", 0.0,
             "loop delay"),
    Fittable("amplifier_bandwidth", "options.amplifier_bandwidth", "options", "amplifier_bandwidth", "Hz", 0.0,
             "current amplifier bandwidth", time_constant=True),
    Fittable("antialias_bandwidth", "options.antialias_bandwidth", "options", "antialias_bandwidth", "Hz", 0.0,
             "anti-alias filter bandwidth", time_constant=True),
)}

#: names that are parameters but that calibrate does not fit, with the reason (one line each)
NOT_FITTED = {
    "contact_stiffness": "the linear model calibrate fits holds pinned blocks as added mass, which K_s does not "
                         "enter; identify --estimate unbalance,contact_stiffness estimates it from a recording",
    "controller_sample_rate": "the rig's sample rate is known, not fitted: set it with --model-option "
                              "controller_sample_rate=HZ",
    "unbalance_phase": "fit it together with unbalance_eccentricity (--fit ...,unbalance): the unbalance is one "
                       "complex number",
    "unbalance_eccentricity": "fit it as 'unbalance' (magnitude and angle together)",
}
#: the nuisance unbalance, fitted with every 1X recording, written to the file only when asked for
UNBALANCE = "unbalance"


def parse_fit(text) -> list[str]:
    """``--fit NAME[,NAME...]`` (or a list) → the names, checked; ParameterError with one line otherwise."""
    items = text if isinstance(text, (list, tuple)) else str(text or "").split(",")
    names = [str(n).strip() for n in items if str(n).strip()]
    if not names:
        raise ParameterError(f"--fit: name at least one parameter, e.g. --fit kp,kd; fittable: {', '.join(FITTABLE)}")
    seen = []
    for name in names:
        if name in seen:
            raise ParameterError(f"--fit: {name} is named twice")
        seen.append(name)
        if name in FITTABLE or name == UNBALANCE:
            continue
        if name in NOT_FITTED:
            raise ParameterError(f"--fit {name}: not fitted by calibrate: {NOT_FITTED[name]}")
        raise ParameterError(f"--fit {name}: not a parameter calibrate can fit; fittable: "
                             f"{', '.join(FITTABLE)}, and {UNBALANCE} (e_r and its angle)")
    return seen


__all__ = ["Fittable", "FITTABLE", "NOT_FITTED", "UNBALANCE", "ZERO_SCALES", "IDENTIFIABLE_RATIO", "parse_fit"]
