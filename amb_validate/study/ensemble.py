"""Ensembles of with/without-blocks pairs: Latin-hypercube draws of the unprinted assumptions and
random initial block placements, run with ``simulate_batch`` (both cores) and reduced to p-p figures.

A *member* of an ensemble is one with/without pair: the run without blocks uses the member's
assumptions, the run with blocks the same assumptions and the member's block placement.  Members are
numbered; member ``i`` of an ensemble of ``n`` is the same pair whatever ``n`` is, so a small ensemble
(the CI check) is a prefix of the study's.

The p-p figure is the paper's: peak-to-peak of the left sensor's x over a window, 0–0.1 s "after AMB
works" (Section 4) or a later window (steady state where one exists).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from amb_validate.errors import ParameterError, SolverError
from amb_validate.limits import check_size
from amb_validate.model.contact import initial_state
from amb_validate.model.params import Params
from amb_validate.sim import kernels as K
from amb_validate.sim.simulate import DEFAULT_ATOL, DEFAULT_RTOL, sample_times, simulate_batch
from amb_validate.study.readings import apply_reading, apply_start, random_block_placement, reading

#: the windows the study reports [s]: the paper's, and the second half of it
WINDOWS = {"paper": (0.0, 0.1), "steady": (0.05, 0.1)}

#: the unprinted assumptions the Latin hypercube varies: name in [assumed] -> how it enters Params.
#: Hole angles vary as a pattern (each end's four holes keep their 90° spacing: they must not
#: overlap) turned by an offset drawn from the documented range.
LHS_ASSUMPTIONS = ("bearing_half_span", "sensor_half_span", "block_half_span", "hole_pitch_radius",
                   "hole_angles_left", "hole_angles_right", "unbalance_phase")
#: only drawn for the lifted start state (the clearance is where the rotor starts)
LIFTED_ASSUMPTIONS = ("backup_clearance",)

#: the dimension of each assumption the study varies (for the unit conversion of its range)
_DIMENSIONS = {"bearing_half_span": "length", "sensor_half_span": "length", "block_half_span": "length",
               "hole_pitch_radius": "length", "hole_angles_left": "angle", "hole_angles_right": "angle",
               "unbalance_phase": "angle", "backup_clearance": "length"}


@dataclass(frozen=True)
class AssumptionRange:
    """An unprinted assumption's documented plausible range, in SI units [m or rad]."""

    name: str
    low: float
    high: float
    nominal: float | tuple


def assumption_ranges(params: Params) -> dict[str, AssumptionRange]:
    """The [assumed] ranges of the parameter file ``params`` was loaded from, in SI [m or rad]
    (the units of the file converted by :func:`amb_validate.units.quantity_to_si`, as the loader does)."""
    from amb_validate.units import quantity_to_si

    path = Path(params.source_file)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ParameterError(f"{path}: cannot read the assumption ranges ({exc})") from None
    out = {}
    for name, entry in doc.get("assumed", {}).items():
        dimension = _DIMENSIONS.get(name)
        if dimension is None:
            continue

        def si(v, name=name, entry=entry, dimension=dimension):
            return quantity_to_si({"value": v, "unit": entry["unit"]}, dimension, key=f"assumed.{name}",
                                  source=str(path))

        value = entry["value"]
        nominal = tuple(si(v) for v in value) if isinstance(value, list) else si(value)
        out[name] = AssumptionRange(name, si(entry["range"][0]), si(entry["range"][1]), nominal)
    return out


def latin_hypercube(n: int, d: int, seed: int) -> np.ndarray:
    """(n, d) points in [0, 1)^d, one in each of n strata per dimension (seeded)."""
    rng = np.random.default_rng(seed)
    u = (rng.permuted(np.tile(np.arange(n), (d, 1)), axis=1).T + rng.uniform(size=(n, d))) / n
    return u


def apply_assumptions(params: Params, values: dict) -> Params:
    """``params`` with assumption values (SI) set; hole-angle entries are pattern offsets [rad]."""
    changes = {}
    for name, v in values.items():
        if name == "bearing_half_span":
            changes["rotor__bearing_half_span"] = v
        elif name == "sensor_half_span":
            changes["rotor__sensor_half_span"] = v
        elif name == "block_half_span":
            changes["rotor__block_half_span"] = v
        elif name == "hole_pitch_radius":
            changes["blocks__pitch_radius"] = v
        elif name == "hole_angles_left":
            changes["blocks__hole_angles_left"] = tuple(a + v for a in params.blocks.hole_angles_left)
        elif name == "hole_angles_right":
            changes["blocks__hole_angles_right"] = tuple(a + v for a in params.blocks.hole_angles_right)
        elif name == "unbalance_phase":
            changes["rotor__unbalance_phase"] = v
        elif name == "backup_clearance":
            changes["rotor__backup_clearance"] = v
        else:
            raise ParameterError(f"assumption {name!r} is not varied by the study")
    return params.replace(**changes)


@dataclass(frozen=True)
class EnsembleDesign:
    """Which pairs an ensemble runs.

    Attributes
    ----------
    reading : str  a reading name (``study.readings``)
    start : str  ``centred`` or ``lifted``
    geometry : str  ``nominal`` (the parameter file's assumptions) or ``lhs`` (a Latin-hypercube draw of
        the unprinted assumptions per member, within their documented ranges)
    placement : str  ``option`` (the initial blocks of the parameter file's ``initial_blocks`` option:
        pinned to the outer wall, co-rotating) or ``random`` (each block at a seeded random point of its
        allowed disc, moving with its hole)
    size : int  number of members of the full design (the LHS strata); a run may take a prefix
    seed : int  seed of the design (placement seeds are ``seed * 100_003 + member``)
    """

    reading: str
    start: str
    geometry: str = "nominal"
    placement: str = "random"
    size: int = 16
    seed: int = 1

    def __post_init__(self):
        if self.geometry not in ("nominal", "lhs"):
            raise ParameterError(f"ensemble geometry {self.geometry!r}: choose 'nominal' or 'lhs'")
        if self.placement not in ("option", "random"):
            raise ParameterError(f"ensemble placement {self.placement!r}: choose 'option' or 'random'")
        if not isinstance(self.size, (int, np.integer)) or isinstance(self.size, bool) or self.size < 1:
            raise ParameterError(f"ensemble size must be a whole number of at least 1, got {self.size!r}")
        # the same bound as a scenario file's size and --members (a 10^12-member design asks for years)
        check_size("members", self.size, f"ensemble size {self.size}")

    @property
    def label(self) -> str:
        return f"{self.reading}/{self.start}/{self.geometry}-geometry/{self.placement}-placement"

    def varied(self) -> tuple[str, ...]:
        if self.geometry != "lhs":
            return ()
        return LHS_ASSUMPTIONS + (LIFTED_ASSUMPTIONS if self.start == "lifted" else ())

    def member_assumptions(self, params: Params) -> list[dict]:
        """Assumption values (SI) of every member of the full design (empty dicts for nominal geometry)."""
        names = self.varied()
        if not names:
            return [{} for _ in range(self.size)]
        ranges = assumption_ranges(params)
        u = latin_hypercube(self.size, len(names), self.seed)
        out = []
        for row in u:
            member = {}
            for name, x in zip(names, row):
                r = ranges[name]
                if name.startswith("hole_angles"):
                    member[name] = x * (math.pi / 2.0)  # a pattern of 4 at 90°: offsets beyond 90° repeat it
                else:
                    member[name] = r.low + x * (r.high - r.low)
            out.append(member)
        return out

    def placement_seed(self, member: int) -> int:
        return self.seed * 100_003 + member


@dataclass
class EnsembleResult:
    """p-p per member, with and without blocks, per window; the reduction 1 − with/without."""

    design: EnsembleDesign
    members: np.ndarray
    assumptions: list
    ptp_with: dict = field(default_factory=dict)
    ptp_without: dict = field(default_factory=dict)
    impacts: np.ndarray | None = None
    steps_with: np.ndarray | None = None
    #: largest radial displacement of the rotor at the bearing planes over the run [m]
    max_radius_with: np.ndarray | None = None
    max_radius_without: np.ndarray | None = None
    #: the touchdown-bearing clearance of each member [m]
    backup_clearance: np.ndarray | None = None
    #: kernel status of each member's runs (``sim.kernels`` codes: 0 ok, TOUCHDOWN, ...) and messages
    status_with: np.ndarray | None = None
    status_without: np.ndarray | None = None
    failures: list | None = None
    rtol: float = DEFAULT_RTOL
    atol: float = DEFAULT_ATOL
    solver: str = "dopri5"
    tolerance_scaling: str = "scaled"
    wall_time: float = 0.0
    #: the windows the p-p were taken over {name: (t0, t1)} [s]
    windows: dict = field(default_factory=lambda: dict(WINDOWS))

    @property
    def touchdown(self) -> np.ndarray:
        """Members whose rotor went beyond the touchdown-bearing clearance, with or without blocks: the
        model (which has no touchdown bearing) then describes a motion the rig cannot make."""
        stopped = np.zeros(self.max_radius_with.shape, dtype=bool)
        if self.status_with is not None:  # the kernel's touchdown stop (TouchdownError)
            stopped = (self.status_with == K.TOUCHDOWN) | (self.status_without == K.TOUCHDOWN)
        limit = self.backup_clearance * (1.0 + 1e-6)  # the lifted start lies ON the clearance circle
        return stopped | (self.max_radius_with > limit) | (self.max_radius_without > limit)

    def reduction(self, window: str = "paper") -> np.ndarray:
        """1 − p-p(with)/p-p(without) per member [-]."""
        return 1.0 - self.ptp_with[window] / self.ptp_without[window]

    def to_dataset(self):
        import json

        import xarray as xr

        data = {}
        for w in self.ptp_with:
            win = list(self.windows[w])
            data[f"ptp_with_{w}"] = ("member", self.ptp_with[w], {"units": "m", "window_s": win})
            data[f"ptp_without_{w}"] = ("member", self.ptp_without[w], {"units": "m", "window_s": win})
            data[f"reduction_{w}"] = ("member", self.reduction(w), {"units": "1"})
        data["impacts"] = ("member", self.impacts)
        data["steps_with"] = ("member", self.steps_with)
        data["max_radius_with"] = ("member", self.max_radius_with, {"units": "m", "where": "bearing planes"})
        data["max_radius_without"] = ("member", self.max_radius_without, {"units": "m", "where": "bearing planes"})
        data["backup_clearance"] = ("member", self.backup_clearance, {"units": "m"})
        data["touchdown"] = ("member", self.touchdown.astype(np.int8))
        if self.status_with is not None:
            data["status_with"] = ("member", self.status_with)
            data["status_without"] = ("member", self.status_without)
        for name in self.design.varied():
            data[f"assumed_{name}"] = ("member", np.array([a[name] for a in self.assumptions]),
                                       {"units": "rad" if "angle" in name or "phase" in name else "m"})
        ds = xr.Dataset(data, coords={"member": self.members})
        ds.attrs.update({"reading": self.design.reading, "start": self.design.start,
                         "geometry": self.design.geometry, "placement": self.design.placement,
                         "design_size": self.design.size, "seed": self.design.seed, "rtol": self.rtol,
                         "atol": self.atol, "solver": self.solver, "tolerance_scaling": self.tolerance_scaling, "wall_time": self.wall_time,
                         "design": json.dumps(self.design.__dict__)})
        return ds


def _max_bearing_radius(disp: np.ndarray, runs) -> np.ndarray:
    """Largest radius sqrt(x² + y²) at either bearing plane over time, per run [m] (from the sensor-plane
    displacements: q = D(L_c) X_c, X_b = T(L_a) q)."""
    from amb_validate.model.rotor import centre_from_planes, planes_from_centre

    out = np.empty(disp.shape[0])
    for i, r in enumerate(runs):
        m = planes_from_centre(r.rotor.bearing_half_span) @ centre_from_planes(r.rotor.sensor_half_span)
        xb = disp[i].reshape(disp.shape[1], 4) @ m.T
        out[i] = np.nanmax(np.sqrt(np.maximum(xb[:, 0] ** 2 + xb[:, 1] ** 2, xb[:, 2] ** 2 + xb[:, 3] ** 2)))
    return out


def _ptp(disp: np.ndarray, t: np.ndarray, window) -> np.ndarray:
    """p-p of left x (disp[..., time, plane 0, axis 0]) over t0 <= t <= t1 [m]."""
    sel = (t >= window[0] - 1e-12) & (t <= window[1] + 1e-12)
    x = disp[:, sel, 0, 0]
    return x.max(axis=1) - x.min(axis=1)  # NaN for a run stopped before the window's end


def run_ensemble(params: Params, design: EnsembleDesign, *, members=None, rpm: float | None = None,
                 rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL, sample_rate: float = 50_000.0,
                 t_end: float | None = None, windows=WINDOWS, solver: str = "dopri5",
                 tolerance_scaling: str = "scaled", touchdown: bool = True) -> EnsembleResult:
    """Run the with/without pairs of ``design`` (or the members listed in ``members``).

    Parameters
    ----------
    params : Params  the parameter file (its options are overridden by the design's reading)
    members : sequence of int, optional  which members of the full design to run (default all)
    rpm : float, optional  speed [r/min] (default the paper's 12 000)
    rtol, atol : solver tolerances (see ``sim.simulate.tolerance_vectors``) [-, m]
    sample_rate : output rate [Hz] the p-p is taken on
    t_end : float, optional  simulated time [s]; default the end of the latest window
    solver, tolerance_scaling : as in :func:`amb_validate.sim.simulate` (default: the project's DOPRI5)
    touchdown : bool  False: the paper's equations past the touchdown-bearing clearance (the runs are
        not stopped there; the members are still flagged by ``EnsembleResult.touchdown``)
    """
    import time

    members = np.arange(design.size) if members is None else np.asarray(members, dtype=int)
    if members.size == 0 or members.min() < 0 or members.max() >= design.size:
        raise ParameterError(f"members must lie in 0..{design.size - 1}")
    base = apply_reading(params, reading(design.reading))
    all_assumed = design.member_assumptions(base)
    assumed = [all_assumed[m] for m in members]
    # the start state last: the lifted start depends on the member's touchdown clearance
    runs = [apply_start(apply_assumptions(base, a), design.start) for a in assumed]
    omega = (base.speed if rpm is None else rpm * 2.0 * math.pi / 60.0)
    t_end = max(w[1] for w in windows.values()) if t_end is None else t_end
    t_out = sample_times(t_end, sample_rate)
    if design.placement == "random":
        y0_with = np.stack([random_block_placement(r, omega, design.placement_seed(int(m)))
                            for r, m in zip(runs, members)])
    else:
        y0_with = np.stack([initial_state(r, omega=omega, blocks=True) for r in runs])
    start = time.perf_counter()
    try:
        # errors="keep": a member whose rotor leaves the touchdown clearance (TouchdownError) is a
        # finding about that member (the rig cannot make that motion), not a failure of the ensemble
        kw = dict(rpm=omega * 60.0 / (2.0 * math.pi), t_out=t_out, rtol=rtol, atol=atol, errors="keep",
                  solver=solver, tolerance_scaling=tolerance_scaling, touchdown=touchdown)
        with_blocks = simulate_batch(runs, blocks=True, y0=y0_with, **kw)
        without = simulate_batch(runs, blocks=False, **kw)
    except SolverError as exc:
        raise SolverError(f"ensemble {design.label}: {exc}") from None
    wall = time.perf_counter() - start
    res = EnsembleResult(design=design, members=members, assumptions=assumed, rtol=rtol, atol=atol, wall_time=wall,
                         windows=dict(windows), solver=solver, tolerance_scaling=tolerance_scaling)
    for name, w in windows.items():
        res.ptp_with[name] = _ptp(with_blocks.displacement, t_out, w)
        res.ptp_without[name] = _ptp(without.displacement, t_out, w)
    res.impacts = np.array([s["impacts"] for s in with_blocks.stats])
    res.steps_with = np.array([s["steps"] for s in with_blocks.stats])
    res.max_radius_with = _max_bearing_radius(with_blocks.displacement, runs)
    res.max_radius_without = _max_bearing_radius(without.displacement, runs)
    res.backup_clearance = np.array([r.rotor.backup_clearance for r in runs])
    res.status_with = np.asarray(with_blocks.status, dtype=int)
    res.status_without = np.asarray(without.status, dtype=int)
    res.failures = [a or b for a, b in zip(with_blocks.failures, without.failures)]
    other = [f for f, sw, so in zip(res.failures, res.status_with, res.status_without)
             if f and K.TOUCHDOWN not in (sw, so)]
    if other:  # anything but a touchdown is a failure of the computation: say so, do not hide it
        raise SolverError(f"ensemble {design.label}: {other[0]}")
    return res


def member_simulations(params: Params, design: EnsembleDesign, member: int = 0, *, rpm: float | None = None,
                       t_end: float = 0.1, sample_rate: float = 50_000.0, outputs=("displacement", "rotor_angle",
                       "impacts", "block_position", "contact_force"), rtol: float = DEFAULT_RTOL,
                       atol: float = DEFAULT_ATOL, solver: str = "dopri5", tolerance_scaling: str = "scaled",
                       touchdown: bool = True):
    """The two runs (without, with blocks) of one member of a design, as full ``SimulationResult`` objects
    (for figures: traces, impacts, block trajectories).  Same pair as in :func:`run_ensemble`."""
    from amb_validate.sim.simulate import simulate

    if not 0 <= member < design.size:
        raise ParameterError(f"member must lie in 0..{design.size - 1}")
    base = apply_reading(params, reading(design.reading))
    run = apply_start(apply_assumptions(base, design.member_assumptions(base)[member]), design.start)
    omega = base.speed if rpm is None else rpm * 2.0 * math.pi / 60.0
    y0 = (random_block_placement(run, omega, design.placement_seed(member)) if design.placement == "random"
          else initial_state(run, omega=omega, blocks=True))
    kw = dict(rpm=omega * 60.0 / (2.0 * math.pi), t_end=t_end, sample_rate=sample_rate, rtol=rtol, atol=atol,
              outputs=outputs, progress=False, solver=solver, tolerance_scaling=tolerance_scaling, touchdown=touchdown)
    return simulate(run, blocks=False, **kw), simulate(run, blocks=True, y0=y0, **kw)
