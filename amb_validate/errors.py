"""The project's own exception and warning types.

Every error a user can provoke with bad input is an :class:`AmbValidateError`
whose message is one line naming the file (or parameter) and the problem.  The
CLI turns these into ``amb-validate: error: <message>`` and exit code 2; any
other exception is a bug.
"""

from __future__ import annotations


class AmbValidateError(Exception):
    """Base class of every error the library raises on purpose."""


class InputError(AmbValidateError, ValueError):
    """A file or a user-given value cannot be used (names the file and the problem)."""


class FormatError(InputError):
    """A file is not in a format we read, or is corrupt beyond recovery."""


class ScalingError(InputError):
    """A TDMS channel carries a scaling we cannot apply (raw codes would be returned)."""


class ChannelError(InputError):
    """A channel named by the user or a rig file is absent or unusable."""


class RigError(InputError):
    """A rig description file is malformed or inconsistent with the data."""


class ParameterError(InputError):
    """A parameter file or parameter value is missing, malformed, has the wrong unit or is out of range."""


class SolverError(AmbValidateError, RuntimeError):
    """The integrator failed (step-size underflow, non-finite state, too many steps), or the simulated
    motion left the model's domain (the subclasses below)."""


class UnstableModelError(SolverError):
    """The linearised closed loop is unstable at the run's speed: refused before integrating (the run
    would grow without bound); names the force law, the speed and the eigenvalue."""


class TouchdownError(SolverError):
    """The rotor left the touchdown (backup) bearing clearance at a bearing plane; names time, plane and
    clearance.  The model has no touchdown-bearing contact, so the run stops there."""


class BlockPenetrationError(SolverError):
    """An assault block sank deeper into its hole wall than the whole radial clearance R_h - R_s: the
    contact law is used far outside its validity; names time and block."""


class AmbValidateWarning(UserWarning):
    """Base class of the project's warnings: the data are usable but something is off."""


class TruncatedFileWarning(AmbValidateWarning):
    """A file ends early; the samples that could be recovered are returned."""


class DataQualityWarning(AmbValidateWarning):
    """Clipping, NaNs, samples outside the probe's linear range, header/row mismatches, ..."""


__all__ = [
    "AmbValidateError",
    "InputError",
    "FormatError",
    "ScalingError",
    "ChannelError",
    "RigError",
    "ParameterError",
    "SolverError",
    "UnstableModelError",
    "TouchdownError",
    "BlockPenetrationError",
    "AmbValidateWarning",
    "TruncatedFileWarning",
    "DataQualityWarning",
]
