"""sim layer (see DESIGN.md): numba kernels (``kernels``) and the simulation API (``simulate``)."""

from amb_validate.model.speed_profile import SpeedProfile
from amb_validate.sim.simulate import (
    BatchResult,
    SimulationResult,
    SolverSettings,
    advance_states,
    measured_speed_profile,
    option_codes,
    pack_params,
    simulate,
    simulate_batch,
    simulate_matched,
    solver_settings,
    tolerance_vectors,
)

__all__ = ["simulate", "simulate_matched", "simulate_batch", "advance_states", "SimulationResult", "BatchResult",
           "SpeedProfile", "measured_speed_profile",
           "pack_params", "option_codes", "tolerance_vectors", "SolverSettings", "solver_settings"]
