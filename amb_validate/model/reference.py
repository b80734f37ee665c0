"""The whole reference model as one readable numpy right-hand side (matrix form).

This is the referee for the fast numba simulator (``amb_validate.sim``) and the "pure-Python RHS"
baseline of the benchmark.  It is written from docs/model_equations.md with the functions of
``amb.py``, ``rotor.py`` and ``contact.py`` and shares no code with the kernels:

    M q̈ = A F_a + S F_s + F_ext − G(ω) q̇
    m_s p̈_k = −F_n,k n_k (+ m_s g)
    İ = s_a,  ẇ = (s_a − w)/τd          (PID laws only)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar

from amb_validate.errors import SolverError
from amb_validate.model import amb as amb_eq
from amb_validate.model.contact import (
    Penetration,
    StateLayout,
    block_forces,
    block_gravity_force,
    hertz_force,
    initial_state,
    penetration,
    state_layout,
)
from amb_validate.model.params import Params
from amb_validate.model.rotor import (
    external_force,
    force_matrix,
    gyroscopic_matrix,
    mass_matrix,
    planes_from_centre,
    sensing_half_span,
)

AXIS_NAMES = ("left x", "left y", "right x", "right y")


def amb_forces(params: Params, omega: float, t: float, q, qdot, pid_int=None, pid_filt=None) -> np.ndarray:
    """Bearing forces F_a = [F_xa1, F_ya1, F_xa2, F_ya2] for the law of ``params.options`` [N].

    Parameters
    ----------
    omega : float  shaft speed [rad/s] (K(ω), C(ω) are evaluated at it)
    t : float  time, only for error messages [s]
    q, qdot : arrays (4,)  rotor coordinates and their rates
    pid_int, pid_filt : arrays (4,)  PID states (PID laws only)

    Raises
    ------
    SolverError
        ``pid_nonlinear`` with the rotor touching the magnet (|b_a| ≥ x0).
    """
    amb = params.amb
    law = params.options.amb_force_law
    t_sense = planes_from_centre(sensing_half_span(params))
    s = t_sense @ q
    if law == "stiffness_damping":
        return amb_eq.stiffness(amb, omega) * s + amb_eq.damping(amb, omega) * (t_sense @ qdot)
    if law == "dynamic_stiffness":
        return -amb_eq.dynamic_stiffness(amb, omega) * s
    b = planes_from_centre(params.rotor.bearing_half_span) @ q
    current = amb_eq.pid_current(amb, s, pid_int, pid_filt)
    if law == "pid":
        return amb_eq.linearised_force(amb, b, current)
    # pid_nonlinear
    touching = np.abs(b) >= amb.air_gap
    if np.any(touching):
        axis = AXIS_NAMES[int(np.argmax(touching))]
        raise SolverError(f"rotor touches the magnet at t = {t:.6g} s on axis {axis} (|x| >= x0 = {amb.air_gap:g} m)")
    current = np.clip(current, -amb.current_limit, amb.current_limit)
    return amb_eq.magnet_force(amb, b, current)


def _split(y, layout: StateLayout):
    n = layout.n_blocks
    return (y[layout.q], y[layout.qdot], y[layout.block_pos].reshape(n, 2), y[layout.block_vel].reshape(n, 2),
            y[layout.pid_int], y[layout.pid_filt])


def reference_rhs(t: float, y, params: Params, *, omega: float, blocks: bool = True,
                  _amb_off: bool = False, _hold_rotor: bool = False) -> np.ndarray:
    """dy/dt of the whole model in the layout of :func:`amb_validate.model.contact.state_layout`.

    Parameters
    ----------
    t : float  time [s]
    y : array (n_state,)  state
    params : Params  parameters and options (law, air gap, sensing plane, contact options, ...)
    omega : float  shaft speed [rad/s]
    blocks : bool  include the assault blocks
    _amb_off, _hold_rotor : bool
        Test aids only: no bearing force / the rotor is held at its state (dq/dt = dq̇/dt = 0: a fixed
        wall for the blocks, meant for q̇ = 0).
    """
    y = np.asarray(y, dtype=float)
    layout = state_layout(params, blocks=blocks)
    q, qdot, pos, vel, pid_int, pid_filt = _split(y, layout)
    rotor = params.rotor
    dy = np.empty_like(y)

    f_a = np.zeros(4) if _amb_off else amb_forces(params, omega, t, q, qdot, pid_int, pid_filt)
    generalised = (force_matrix(rotor.bearing_half_span) @ f_a + external_force(rotor, omega, t)
                   - gyroscopic_matrix(rotor, omega) @ qdot)
    if blocks:
        contact = block_forces(params, q, qdot, pos, vel, t, omega)
        generalised = generalised + force_matrix(rotor.block_half_span) @ contact.on_rotor_planes
        block_acc = (contact.on_blocks + block_gravity_force(params)) / params.blocks.mass
        dy[layout.block_pos] = vel.ravel()
        dy[layout.block_vel] = block_acc.ravel()

    if _hold_rotor:
        dy[layout.q] = 0.0
        dy[layout.qdot] = 0.0
    else:
        dy[layout.q] = qdot
        dy[layout.qdot] = np.linalg.solve(mass_matrix(rotor), generalised)
    if layout.has_pid:
        s = planes_from_centre(sensing_half_span(params)) @ q
        d_int, d_filt = amb_eq.pid_state_derivatives(params.amb, s, pid_filt)
        dy[layout.pid_int] = d_int
        dy[layout.pid_filt] = d_filt
    return dy


def reference_outputs(t: float, y, params: Params, *, omega: float, blocks: bool = True) -> dict:
    """The documented outputs at one instant: sensor displacements X_c [m], shaft angle [rad], AMB forces
    F_a [N], block positions [m], contact normal forces F_n [N], penetrations δ [m]."""
    y = np.asarray(y, dtype=float)
    layout = state_layout(params, blocks=blocks)
    q, qdot, pos, vel, pid_int, pid_filt = _split(y, layout)
    out = {
        "displacement": planes_from_centre(params.rotor.sensor_half_span) @ q,
        "rotor_angle": omega * t,
        "amb_force": amb_forces(params, omega, t, q, qdot, pid_int, pid_filt),
        "block_position": pos.copy(),
    }
    if blocks:
        contact = block_forces(params, q, qdot, pos, vel, t, omega)
        out["contact_force"] = contact.normal_force
        out["penetration"] = contact.penetration.delta
    return out


def default_atol(params: Params, *, blocks: bool = True) -> np.ndarray:
    """Absolute tolerances per state component, scaled to the sizes that occur [m, rad, m/s, m·s]."""
    layout = state_layout(params, blocks=blocks)
    atol = np.empty(layout.n_state)
    atol[layout.q] = [1e-13, 1e-13, 1e-12, 1e-12]  # µm motions, mrad tilts
    atol[layout.qdot] = [1e-10, 1e-10, 1e-9, 1e-9]  # ×ω ≈ 1e3
    atol[layout.block_pos] = 1e-13
    atol[layout.block_vel] = 1e-10
    atol[layout.pid_int] = 1e-16  # ∫ s dt: µm over ms
    atol[layout.pid_filt] = 1e-13
    return atol


@dataclass(frozen=True)
class Impacts:
    """Contact onsets found by :func:`reference_solve` (``impacts=True``), in time order.

    Attributes
    ----------
    time : (n,)  onset time, δ crossing 0 upwards [s]
    block : (n,)  block index (0..3 left plane, 4..7 right plane)
    peak_force : (n,)  largest F_n between onset and separation [N]
    end_time : (n,)  separation time (δ back through 0), ``t_end`` if still in contact [s]
    """

    time: np.ndarray
    block: np.ndarray
    peak_force: np.ndarray
    end_time: np.ndarray


@dataclass(frozen=True)
class ReferenceSolution:
    """State history of :func:`reference_solve`: ``t`` (n_t,) [s], ``y`` (n_state, n_t), its layout,
    the number of RHS evaluations, the impacts (if asked for) and the dense interpolant ``sol(t)``."""

    t: np.ndarray
    y: np.ndarray
    layout: StateLayout
    n_rhs: int
    impacts: Impacts | None = None
    sol: object = None

    def sensor_displacement(self, params: Params) -> np.ndarray:
        """X_c(t) = T(L_c)·q(t), shape (4, n_t) [m]."""
        return planes_from_centre(params.rotor.sensor_half_span) @ self.y[self.layout.q]


def reference_solve(params: Params, *, omega: float | None = None, t_end: float, t_eval=None, blocks: bool = True,
                    rtol: float = 1e-10, atol=None, y0=None, max_step: float | None = None, impacts: bool = False,
                    **rhs_options) -> ReferenceSolution:
    """Integrate :func:`reference_rhs` with scipy's DOP853 from t = 0 to ``t_end``.

    Parameters
    ----------
    omega : float, optional  shaft speed [rad/s]; default ``params.speed``
    t_end : float  [s]
    t_eval : array, optional  output times [s]
    y0 : array, optional  initial state; default :func:`initial_state`
    atol : float or array, optional  default :func:`default_atol`
    max_step : float, optional  largest step [s]; default unlimited, or 1 µs with ``impacts=True`` (scipy
        looks for sign changes of δ only between steps: an impact shorter than a step would be missed;
        the Hertz contacts here last 5–10 µs)
    impacts : bool  locate contact onsets (δ_k crossing 0 upwards) and separations with solve_ivp events;
        the peak force of each is maximised on the dense interpolant
    rhs_options : the test aids of :func:`reference_rhs`

    Raises
    ------
    SolverError  when the integrator fails
    """
    omega = params.speed if omega is None else float(omega)
    y0 = initial_state(params, omega=omega, blocks=blocks) if y0 is None else np.asarray(y0, dtype=float)
    atol = default_atol(params, blocks=blocks) if atol is None else atol
    if max_step is None:
        max_step = 1e-6 if impacts else np.inf
    layout = state_layout(params, blocks=blocks)
    find_impacts = impacts and layout.has_blocks

    def rhs(t, y):
        return reference_rhs(t, y, params, omega=omega, blocks=blocks, **rhs_options)

    events = _contact_events(params, layout, omega) if find_impacts else None
    sol = solve_ivp(rhs, (0.0, t_end), y0, method="DOP853", t_eval=t_eval, rtol=rtol, atol=atol, max_step=max_step,
                    events=events, dense_output=find_impacts)
    if not sol.success:
        raise SolverError(f"reference_solve: DOP853 failed at t = {sol.t[-1]:.6g} s: {sol.message}")
    found = _collect_impacts(params, layout, omega, sol, t_end) if find_impacts else None
    return ReferenceSolution(t=sol.t, y=sol.y, layout=layout, n_rhs=int(sol.nfev), impacts=found, sol=sol.sol)


def _penetrations_at(params: Params, layout: StateLayout, omega: float, t: float, y) -> Penetration:
    n = layout.n_blocks
    return penetration(params, y[layout.q], y[layout.qdot], y[layout.block_pos].reshape(n, 2),
                       y[layout.block_vel].reshape(n, 2), t, omega)


def _contact_events(params: Params, layout: StateLayout, omega: float) -> list:
    """Event functions δ_k(t, y): onsets (direction +1) for every block, then separations (direction −1)."""
    last = {"t": None, "y": None, "delta": None}

    def deltas(t, y):  # solve_ivp calls all event functions at the same (t, y): compute δ once
        if last["t"] != t or not np.array_equal(last["y"], y):
            last.update(t=t, y=np.array(y), delta=_penetrations_at(params, layout, omega, t, y).delta)
        return last["delta"]

    events = []
    for direction in (1.0, -1.0):
        for k in range(layout.n_blocks):
            def delta_k(t, y, k=k):
                return deltas(t, y)[k]

            delta_k.direction = direction
            events.append(delta_k)
    return events


def _collect_impacts(params: Params, layout: StateLayout, omega: float, sol, t_end: float) -> Impacts:
    n = layout.n_blocks
    records = []
    for k in range(n):
        ends = np.asarray(sol.t_events[n + k])
        for onset in np.asarray(sol.t_events[k]):
            later = ends[ends > onset]
            end = float(later[0]) if later.size else float(t_end)
            records.append((float(onset), k, _peak_force(params, layout, omega, sol.sol, k, onset, end), end))
    records.sort()
    if not records:
        empty = np.zeros(0)
        return Impacts(time=empty, block=np.zeros(0, dtype=int), peak_force=empty, end_time=empty)
    time, block, peak, end = (np.array(col) for col in zip(*records))
    return Impacts(time=time, block=block.astype(int), peak_force=peak, end_time=end)


def _peak_force(params: Params, layout: StateLayout, omega: float, dense, k: int, t0: float, t1: float) -> float:
    """max F_n,k on [t0, t1]: a fine grid on the dense interpolant, then a bounded Brent refinement."""

    def force(t):
        pen = _penetrations_at(params, layout, omega, t, dense(t))
        return float(hertz_force(params.blocks, pen.delta[k], pen.delta_dot[k]))

    grid = np.linspace(t0, t1, 201)
    values = np.array([force(t) for t in grid])
    best = int(np.argmax(values))
    lo, hi = grid[max(best - 1, 0)], grid[min(best + 1, grid.size - 1)]
    if hi > lo:
        refined = minimize_scalar(lambda t: -force(t), bounds=(lo, hi), method="bounded",
                                  options={"xatol": 1e-6 * (hi - lo)})
        return max(values[best], -float(refined.fun))
    return float(values[best])


__all__ = [
    "amb_forces",
    "reference_rhs",
    "reference_outputs",
    "default_atol",
    "Impacts",
    "ReferenceSolution",
    "reference_solve",
]
