"""One simulated run: :class:`SimulationResult` (sensor-plane displacement, shaft angle and speed, forces
recomputed from the states, ``to_dataset`` in the common data model of DESIGN.md, ``save``, ``plot``, the
short ``repr`` and notebook view) and the names of the outputs a Dataset can hold (:data:`OUTPUTS`).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from amb_validate._atomic import write_netcdf_atomic
from amb_validate.model.contact import state_layout
from amb_validate.model.params import Params, outside_ranges
from amb_validate.model.rotor import planes_from_centre
from amb_validate.model.speed_profile import SpeedProfile
from amb_validate.sim import kernels as K
from amb_validate.sim.checks import DEFAULT_SAMPLE_RATE, SPEED_DEPENDENT_LAWS
from amb_validate.sim.kernel_args import AXES, PLANES, SolverSettings, _kernel_array, option_codes, pack_params

OUTPUTS = ("displacement", "rotor_angle", "block_position", "contact_force", "amb_force", "impacts")
DEFAULT_OUTPUTS = ("displacement", "rotor_angle", "impacts")


@dataclass
class SimulationResult:
    """One simulated run.

    Attributes
    ----------
    time : (n,) sample times [s];  states : (n, n_state) full state at the samples (documented layout)
    params : Params (options included);  omega : shaft speed [rad/s] (with a speed profile: ω(0));
    blocks : blocks simulated;  speed_profile : the SpeedProfile followed, or None (constant ``omega``)
    stats : solver statistics (steps, rejected_steps, rhs_evaluations, event_cuts, impacts, wall_time [s]);
        the first run in a process also pays for loading (or, with an empty cache, compiling) the kernels
    impact_time [s], impact_block, impact_peak_force [N] : the impact log (simulated time)
    solver : :class:`SolverSettings` (method, RK4 step, tolerance scaling, event location)
    block_model, block_model_note : the block model integrated and why it differs from the option (or "")
    outputs : names of the outputs put into :meth:`to_dataset`
    time_offset : simulated time minus ``time`` [s] (the run-in of :func:`simulate_matched`; 0 otherwise)
    """

    time: np.ndarray
    states: np.ndarray
    params: Params
    omega: float
    blocks: bool
    stats: dict
    impact_time: np.ndarray
    impact_block: np.ndarray
    impact_peak_force: np.ndarray
    outputs: tuple = DEFAULT_OUTPUTS
    sample_rate: float = DEFAULT_SAMPLE_RATE
    tolerances: dict = field(default_factory=dict)
    time_offset: float = 0.0
    speed_profile: SpeedProfile | None = None
    solver: SolverSettings = field(default_factory=SolverSettings)
    injection: object = None
    #: the block model integrated ("hybrid" or "hertz"; :func:`effective_block_model`) and, when it is not
    #: ``params.options.block_model``, why
    block_model: str = ""
    block_model_note: str = ""

    @property
    def displacement(self) -> np.ndarray:
        """Sensor-plane displacements (n, 2 planes, 2 axes) [m]."""
        q = self.states[:, 0:4]
        xc = q @ planes_from_centre(self.params.rotor.sensor_half_span).T
        return xc.reshape(-1, 2, 2)

    @property
    def rotor_angle(self) -> np.ndarray:
        """Shaft angle φ [rad] at the simulated times ``time + time_offset``: ω t, or the integral of the
        speed profile (φ(0) = 0)."""
        tau = self.time + self.time_offset
        if self.speed_profile is not None:
            return self.speed_profile.angle(tau)
        return self.omega * tau

    @property
    def speed(self) -> np.ndarray:
        """Shaft speed ω(t) at the sample times [rad/s] (simulated times ``time + time_offset``)."""
        if self.speed_profile is not None:
            return self.speed_profile.speed(self.time + self.time_offset)
        return np.full(self.time.shape, self.omega)

    def _forces(self):
        layout = state_layout(self.params, blocks=self.blocks)
        p = pack_params(self.params, omega=self.omega, blocks=self.blocks, speed_profile=self.speed_profile,
                        injection=self.injection)
        opts = option_codes(self.params.options, n_blocks=layout.n_blocks, block_model=self.block_model or None)
        return K.outputs_from_states(self.time + self.time_offset, _kernel_array(self.states), p, opts)

    def to_dataset(self):
        """The common data model of DESIGN.md (``kind = "simulated"``) plus the requested outputs."""
        import xarray as xr

        layout = state_layout(self.params, blocks=self.blocks)
        coords = {"time": ("time", self.time, {"units": "s"}), "plane": PLANES, "axis": AXES}
        data = {}
        data["displacement"] = (("time", "plane", "axis"), self.displacement, {"units": "m", "long_name": "rotor displacement at the sensor planes"})
        if "rotor_angle" in self.outputs:
            data["rotor_angle"] = ("time", self.rotor_angle, {"units": "rad", "long_name": "shaft angle (unbalance direction)"})
        if self.blocks and "block_position" in self.outputs:
            pos = self.states[:, layout.block_pos].reshape(len(self.time), layout.n_blocks, 2)
            data["block_position"] = (("time", "block", "axis"), pos, {"units": "m", "long_name": "block centre, inertial frame"})
            coords["block"] = np.arange(layout.n_blocks)
        if {"contact_force", "amb_force"} & set(self.outputs):
            _delta, fn, fa = self._forces()
            if self.blocks and "contact_force" in self.outputs:
                data["contact_force"] = (("time", "block"), fn, {"units": "N", "long_name": "contact normal force"})
                coords["block"] = np.arange(layout.n_blocks)
            if "amb_force" in self.outputs:
                data["amb_force"] = (("time", "plane", "axis"), fa.reshape(-1, 2, 2), {"units": "N", "long_name": "bearing force"})
        if self.blocks and "impacts" in self.outputs:
            data["impact_time"] = ("impact", self.impact_time - self.time_offset,  # on the time coordinate's scale
                                   {"units": "s", "long_name": "impact time (before the first sample: in the run-in)"})
            data["impact_block"] = ("impact", self.impact_block.astype(np.int64))
            data["impact_peak_force"] = ("impact", self.impact_peak_force, {"units": "N"})
        if self.injection is not None:
            d = self.injection.signal(self.time + self.time_offset).reshape(-1, 2, 2)
            data["injection"] = (("time", "plane", "axis"), d, {
                "units": "m", "long_name": "signal injected at the controller's summing point (e = s + d)"})
        ds = xr.Dataset(data, coords=coords)
        ds.attrs.update(self._attrs())
        if self.injection is not None:
            ds.attrs["injection"] = self.injection.to_json()
        return ds

    def _attrs(self) -> dict:
        opts = asdict(self.params.options)
        return {
            "kind": "simulated",
            "speed_rpm": self._mean_rpm(),
            **self._profile_attrs(),
            "sample_rate": float(self.sample_rate),
            "blocks": int(self.blocks),
            "source_file": self.params.source_file,
            "params_file": self.params.source_file,
            "params_sha256": self.params.source_sha256,
            "params_outside_ranges": json.dumps(outside_ranges(self.params) if self.params.allow_outside_ranges else []),
            "options": json.dumps(opts, sort_keys=True),
            "solver": self.solver.describe(),
            "solver_method": self.solver.method,
            "solver_step": float(self.solver.step) if self.solver.step is not None else float("nan"),
            "solver_tolerance_scaling": self.solver.tolerance_scaling,
            "solver_events": int(self.solver.events),
            "block_model": self.block_model or self.params.options.block_model,
            "block_model_note": self.block_model_note,
            "solver_rtol": float(self.tolerances.get("rtol", float("nan"))),
            "solver_atol": float(self.tolerances.get("atol", float("nan"))),
            "solver_steps": int(self.stats["steps"]),
            "solver_rejected_steps": int(self.stats["rejected_steps"]),
            "solver_rhs_evaluations": int(self.stats["rhs_evaluations"]),
            "solver_event_cuts": int(self.stats["event_cuts"]),
            "solver_wall_time": float(self.stats["wall_time"]),
            "solver_stats": json.dumps(self.stats, sort_keys=True),
            "run_in_s": float(self.time_offset + self.time[0]) if self.time_offset else 0.0,
            "time_offset_s": float(self.time_offset),
        }

    def _summary(self) -> list[tuple[str, str]]:
        """(label, value) pairs of the short views (``repr``, notebook HTML)."""
        n = len(self.time)
        span = float(self.time[-1] - self.time[0]) if n else 0.0
        disp = self.displacement
        ptp = ", ".join(f"{plane} {axis} {1e6 * float(np.ptp(disp[:, i, j])):.3f}"
                        for i, plane in enumerate(PLANES) for j, axis in enumerate(AXES)) if n else "-"
        run_in = f", after a {self.time_offset + float(self.time[0]):.3g} s run-in" if self.time_offset and n else ""
        return [
            ("speed", self._speed_text()),
            ("blocks", "yes" if self.blocks else "no"),
            ("samples", f"{n} over {span:.4g} s at {self.sample_rate:.6g} Hz{run_in}"),
            ("amb_force_law", str(self.params.options.amb_force_law)),
            ("parameters", str(self.params.source_file or "-")),
            ("solver", f"{self.stats.get('steps', 0)} steps, {self.stats.get('impacts', 0)} impacts, "
                       f"{self.stats.get('wall_time', 0.0):.3g} s"),
            ("p-p [µm]", ptp),
        ]

    def __repr__(self) -> str:
        rows = self._summary()
        width = max(len(k) for k, _ in rows)
        return "\n".join(["<amb_validate.SimulationResult>"] + [f"  {k:<{width}}  {v}" for k, v in rows]
                         + ["  (.to_dataset(), .plot(), .save(path))"])

    def _repr_html_(self) -> str:
        import html

        cells = "".join(f"<tr><th style='text-align:left'>{html.escape(k)}</th><td style='text-align:left'>"
                        f"{html.escape(v)}</td></tr>" for k, v in self._summary())
        return f"<div><strong>amb_validate.SimulationResult</strong><table>{cells}</table></div>"

    def _mean_rpm(self) -> float:
        if self.speed_profile is None:
            return float(self.omega * 60.0 / (2.0 * math.pi))
        tau = self.time + self.time_offset
        return self.speed_profile.mean_rpm(float(tau[0]), float(tau[-1]))

    def _profile_attrs(self) -> dict:
        """What a run with a speed profile adds to the attrs (nothing at constant speed)."""
        if self.speed_profile is None:
            return {}
        tau = self.time + self.time_offset
        lo, hi = self.speed_profile.range_rpm(float(tau[0]), float(tau[-1]))
        return {
            "speed_profile": self.speed_profile.to_json(),
            "speed_start_rpm": float(self.speed_profile.rpm(tau[0])),
            "speed_end_rpm": float(self.speed_profile.rpm(tau[-1])),
            "speed_min_rpm": lo,
            "speed_max_rpm": hi,
            "speed_law_reading": ("quasi-static: K(w), C(w), K_d(w) of eqs. 5-6 follow the instantaneous speed"
                                  if self.params.options.amb_force_law in SPEED_DEPENDENT_LAWS
                                  else "time-domain PID: nothing depends on the speed"),
        }

    def _speed_text(self) -> str:
        if self.speed_profile is None:
            return f"{self._mean_rpm():.6g} r/min"
        tau = self.time + self.time_offset
        lo, hi = self.speed_profile.range_rpm(float(tau[0]), float(tau[-1]))
        return f"{lo:.6g} to {hi:.6g} r/min (speed profile)"

    def save(self, path) -> Path:
        """Write :meth:`to_dataset` as netCDF atomically (temporary file in the target folder, then rename)."""
        return write_netcdf_atomic(self.to_dataset(), path)

    def plot(self, **kwargs):
        """Trace of left x [µm] and the left orbit; see :func:`amb_validate.plot.simulation.plot_simulation`."""
        from amb_validate.plot.simulation import plot_simulation

        return plot_simulation(self.to_dataset(), **kwargs)
