"""The names of a parameter file (paper.toml's layout): each key's section and the dimension it must measure,
and where each printed value and assumption lives in :class:`amb_validate.model.params.Params`.

Tables only, no code: the parameter loader (:mod:`amb_validate.model.params`, which re-exports them), the
``[ranges]`` checks and the ``[uncertainty]`` section (:mod:`amb_validate.model.uncertainty`) all name
inputs the same way through them.
"""

from __future__ import annotations

# key in the TOML section -> dimension it must measure
_TABLE1 = {
    "pole_area": "area",
    "bias_current": "current",
    "coil_turns": "dimensionless",
    "kd": "time",
    "ki": "inverse_time",
    "kp": "dimensionless",
    "air_gap": "length",
    "tau_d": "time",
    "mu0": "permeability",
}
_TABLE2 = {
    "unbalance_eccentricity": "length",
    "gravity_x": "acceleration",
    "gravity_y": "acceleration",
    "polar_moment": "moment_of_inertia",
    "transverse_moment": "moment_of_inertia",
    "rotor_mass": "mass",
    "journal_radius": "length",
    "block_mass": "mass",
    "block_radius": "length",
    "hole_radius": "length",
}
_TEXT = {
    "air_gap": "length",
    "amplifier_gain": "transconductance",
    "sensor_gain": "sensitivity",
    "sensor_centre_voltage": "voltage",
    "contact_stiffness": "hertz_stiffness",
    "contact_damping": "inverse_velocity",
    "blocks_per_end": "dimensionless",
    "speed": "angular_velocity",
    "duration": "time",
}
_ASSUMED = {
    "bearing_half_span": "length",
    "sensor_half_span": "length",
    "block_half_span": "length",
    "hole_pitch_radius": "length",
    "hole_angles_left": "angle",
    "hole_angles_right": "angle",
    "current_limit": "current",
    "initial_rotor_displacement": "length",
}
#: assumptions a parameter file may leave out, with the value used then (SI): older files and
#: user files written before the key existed keep working
_ASSUMED_OPTIONAL = {
    "unbalance_phase": ("angle", 0.0),
    "backup_clearance": ("length", 1.25e-4),
    "unbalance_couple": ("moment_of_inertia", 0.0),
    "unbalance_couple_phase": ("angle", 0.0),
}
#: assumptions holding a list, with its length (None: blocks_per_end); every other assumption is one number
_ASSUMED_LISTS = {"initial_rotor_displacement": 4, "hole_angles_left": None, "hole_angles_right": None}
#: where each printed value lives in Params (for its [ranges] entry)
_RANGE_FIELDS = {
    "table1": {"pole_area": "amb.pole_area", "bias_current": "amb.bias_current", "coil_turns": "amb.coil_turns",
               "kd": "amb.kd", "ki": "amb.ki", "kp": "amb.kp", "air_gap": "air_gap_readings.table1",
               "tau_d": "amb.tau_d", "mu0": "amb.mu0"},
    "table2": {"unbalance_eccentricity": "rotor.unbalance_eccentricity", "gravity_x": "-rotor.gravity[0]",
               "gravity_y": "-rotor.gravity[1]", "polar_moment": "rotor.polar_moment",
               "transverse_moment": "rotor.transverse_moment", "rotor_mass": "rotor.mass",
               "journal_radius": "rotor.journal_radius", "block_mass": "blocks.mass", "block_radius": "blocks.radius",
               "hole_radius": "blocks.hole_radius"},
    "text": {"air_gap": "air_gap_readings.text", "amplifier_gain": "amb.amplifier_gain",
             "sensor_gain": "amb.sensor_gain", "sensor_centre_voltage": "amb.sensor_centre_voltage",
             "contact_stiffness": "blocks.contact_stiffness", "contact_damping": "blocks.contact_damping",
             "blocks_per_end": "blocks.blocks_per_end", "speed": "speed", "duration": "duration"},
    # the physical limits of the unprinted values (their plausible ranges are the [assumed] entries' own)
    "assumed": {"bearing_half_span": "rotor.bearing_half_span", "sensor_half_span": "rotor.sensor_half_span",
                "block_half_span": "rotor.block_half_span", "hole_pitch_radius": "blocks.pitch_radius",
                "current_limit": "amb.current_limit", "initial_rotor_displacement": "rotor.initial_displacement",
                "backup_clearance": "rotor.backup_clearance", "unbalance_couple": "rotor.unbalance_couple"},
}
_DIMENSION_OF = {"table1": _TABLE1, "table2": _TABLE2, "text": _TEXT,
                 "assumed": {**_ASSUMED, **{k: d for k, (d, _) in _ASSUMED_OPTIONAL.items()}}}
#: where each assumption lives in Params
_ASSUMED_FIELDS = {
    "bearing_half_span": "rotor.bearing_half_span", "sensor_half_span": "rotor.sensor_half_span",
    "block_half_span": "rotor.block_half_span", "hole_pitch_radius": "blocks.pitch_radius",
    "hole_angles_left": "blocks.hole_angles_left", "hole_angles_right": "blocks.hole_angles_right",
    "current_limit": "amb.current_limit", "initial_rotor_displacement": "rotor.initial_displacement",
    "unbalance_phase": "rotor.unbalance_phase", "backup_clearance": "rotor.backup_clearance",
    "unbalance_couple": "rotor.unbalance_couple", "unbalance_couple_phase": "rotor.unbalance_couple_phase",
}
