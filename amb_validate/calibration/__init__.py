"""Volts to shaft displacement: rig description files, probe rotation and channel quality flags.

Rig file
--------
A TOML file (see ``data/rigs/example_rig.toml``, fully commented) maps the recording's channels to
displacement probes and names the keyphasor channel and the DAQ's input range.  :func:`load_rig` reads it
into a frozen :class:`Rig` (SI units inside) and refuses anything ambiguous with a one-line
:class:`~amb_validate.errors.RigError` naming the file and the key.

Sign convention
---------------
Every probe has a direction ``u = (cos θ, sin θ)`` in the rotor frame, ``θ`` measured from the rotor
+x axis towards +y.  Its reading is the projection of the shaft displacement ``r = (x, y)`` on ``u``::

    d = sign * (V - V_zero_gap) / sensitivity = u · r          [m]

``sign = +1`` means the probe voltage *rises* when the shaft moves along ``+u``.  An eddy-current probe's
output rises with the gap, so a probe mounted on the +x side of the shaft (the gap closes as the shaft
moves to +x) is either ``θ = 0°, sign = -1`` or, equivalently, ``θ = 180°, sign = +1``.

Rotation into the rotor frame
-----------------------------
Each plane carries two probes (slots ``x`` and ``y``) at angles ``θ1``, ``θ2``.  Stacking the two
projections gives ``U r = d`` with ``U = [[cos θ1, sin θ1], [cos θ2, sin θ2]]``; the shaft position is
``r = U⁻¹ d``, exact for any non-parallel pair (``det U = sin(θ2 - θ1)``), orthogonal or not.  Probes at
±45° (the paper's sensors sit at 45° to gravity) or at 45°/135° are both handled.  Because a pair that is
far from orthogonal amplifies noise (by ``1/|sin(θ2-θ1)|``) and is more often a typo than a design, the rig
file must opt in to it with ``max_non_orthogonality``.

Quality flags
-------------
Per channel (see :func:`channel_flags`): ``nan``; ``clipped`` (at/beyond the DAQ input range, or at the
extreme int16 codes when the channel's NI linear scaling is known or raw codes are given); ``saturated``
(flat runs at the channel's own extremes, e.g. a probe driver hitting its rail); ``constant`` (a dead
channel); ``outside_linear_range``
(probe output outside the probe's linear range).  They are stored as JSON in
``Dataset.attrs["quality_flags"]`` and each non-zero flag is warned with a one-line
:class:`~amb_validate.errors.DataQualityWarning`.  NaNs stay NaN in the output.

Modules
-------
``rig_file`` (rig files: :class:`Rig`, :func:`load_rig`), ``channels`` (the recording's channels against
the rig), ``flags`` (quality flags), ``codes`` (int16 DAQmx codes and their NI scaling), ``keyphasor`` (the
speed a file states), ``probes`` (volts to displacement, :func:`to_displacement`, :func:`read_displacement`),
``info`` (:func:`file_info`).  Lower in that list never imports higher.
"""

from __future__ import annotations

from amb_validate.calibration.codes import _folded, _linear_chain
from amb_validate.calibration.flags import channel_flags, default_air_gap, quality_flags
from amb_validate.calibration.info import INFO_SCHEMA, file_info
from amb_validate.calibration.keyphasor import speed_from_metadata
from amb_validate.calibration.probes import read_displacement, to_displacement
from amb_validate.calibration.rig_file import (
    AXES,
    DEFAULT_ADC_BITS,
    DEFAULT_FLAT_RUN_SAMPLES,
    DEFAULT_INPUT_RANGE,
    DEFAULT_MAX_NON_ORTHOGONALITY_DEG,
    PLANES,
    Daq,
    Keyphasor,
    Probe,
    Rig,
    RigModel,
    _dimension,
    load_rig,
    rig_from_toml,
)

__all__ = [
    "Probe",
    "Keyphasor",
    "Daq",
    "Rig",
    "RigModel",
    "load_rig",
    "rig_from_toml",
    "to_displacement",
    "read_displacement",
    "quality_flags",
    "channel_flags",
    "speed_from_metadata",
    "file_info",
    "default_air_gap",
    "PLANES",
    "AXES",
    "INFO_SCHEMA",
    "DEFAULT_INPUT_RANGE",
    "DEFAULT_ADC_BITS",
    "DEFAULT_FLAT_RUN_SAMPLES",
    "DEFAULT_MAX_NON_ORTHOGONALITY_DEG",
    "_dimension",
    "_linear_chain",
    "_folded",
]
