"""Sweeps of the reference model over a grid and/or seeded random draws, on dask.distributed or serially.

A sweep runs many *points*; each point is one parameter set simulated twice, with and without the
assault blocks, and reduced to metrics **in the worker** (only those metrics and a few (plane, axis)
arrays travel back).  Points are defined by a :class:`SweepSpec`:

* ``grid``: values per sweep variable, crossed (the dimensions of the result, in the spec's order with
  ``rpm`` first);
* ``random``: a named distribution per variable (:func:`uniform`, :func:`normal`, :func:`lognormal`),
  ``n_draws`` draws from ``numpy.random.default_rng(seed)``, plain random or a Latin hypercube
  (``sampling="lhs"``); the same draws are crossed with every grid point (common random numbers: a
  speed map's Monte-Carlo band compares like with like across speeds);
* ``fixed``: changes applied to every point;  ``options``: model options of every point.

A sweep variable is ``rpm`` (the shaft speed [r/min]) or any scalar field of the parameters by the
nested name that :meth:`amb_validate.model.params.Params.replace` accepts — ``rotor__block_half_span``
[m], ``blocks__pitch_radius`` [m], ``blocks__contact_damping`` [s/m], ``amb__kp`` [-], and model options
as ``options__holes_rotate`` or ``options__amb_force_law``.  Values are SI, as in :class:`Params`.

The draws are made in the client before anything runs, so they do not depend on the engine, the number
of workers or the task size; with the same inputs, every engine gives bit-identical numbers (each point
is the same :func:`amb_validate.sim.simulate` call, which is deterministic).

Engines: ``"dask"`` (default) — an embedded :class:`distributed.LocalCluster` with one single-threaded
worker process per core (``NUMBA_NUM_THREADS=1`` in the workers), or an existing cluster
(``scheduler="tcp://HOST:PORT"`` or ``client=``); ``"serial"`` — this process, no dask.

Results go to an incremental, resumable store (netCDF; see :class:`SweepStore`): finished points are
flushed every ``flush_seconds`` as small part files written atomically, and consolidated into one
netCDF file at the end (or on interruption).  A rerun of the same sweep with the same store computes
only the points not yet stored.  A worker that dies costs only its task in flight, which dask retries
on another worker; results already received are kept by the client.

Public API: :class:`SweepSpec`, :func:`uniform`, :func:`normal`, :func:`lognormal`, :func:`run_sweep`,
:func:`evaluate_point`, :class:`SweepResult`, :func:`open_sweep`, :class:`SweepStore`,
:func:`choose_points_per_task`.  Dataset layout: :data:`DATASET_LAYOUT` and docs/sweeps.md.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import time as _time
import uuid
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from amb_validate._atomic import write_netcdf_atomic
from amb_validate.errors import AmbValidateError, InputError, ParameterError, SolverError
from amb_validate.model.params import Params, load_params

SCHEMA = "amb_validate.sweep/1"
RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)
BLOCKS = ["with", "without"]
PLANES = ["left", "right"]
AXES = ["x", "y"]
#: start of the default steady-state window [s]: the same settle time ``compare`` uses (the rigid-body
#: modes decay with 1/|Re λ| ≈ 1.5 ms, so 20 ms is > 10 time constants)
DEFAULT_SETTLE = 0.02
#: the paper's window: its Fig. 5 shows 0–0.1 s
PAPER_WINDOW = (0.0, 0.1)
#: sampling schemes of the random draws
SAMPLINGS = ("random", "lhs")
#: point states: ``ok`` and the model's own failures are final; ``task_error`` (the task itself failed,
#: e.g. a worker that died too often) is recomputed on the next run
FINAL_STATUS = ("ok", "solver_error", "touchdown", "unstable", "block_penetration", "parameter_error", "error")

#: per run (dims ``blocks`` and, where given, ``plane, axis``): name -> (extra dims, dtype, units, long name)
RUN_METRICS = {
    "ptp_paper": (("plane", "axis"), "f8", "m", "S(p-p) over the paper window"),
    "ptp_steady": (("plane", "axis"), "f8", "m", "S(p-p) over the steady-state window"),
    "amplitude_1x": (("plane", "axis"), "f8", "m", "1X amplitude (0-pk) over the steady-state window"),
    "phase_1x": (("plane", "axis"), "f8", "rad", "1X phase lag behind the keyphasor, steady-state window"),
    "mean_position": (("plane", "axis"), "f8", "m", "mean position over the steady-state window"),
    "impacts": ((), "i8", "1", "number of block impacts"),
    "max_impact_force": ((), "f8", "N", "largest logged impact peak force"),
    "steps": ((), "i8", "1", "accepted solver steps"),
    "rejected_steps": ((), "i8", "1", "rejected solver steps"),
    "wall_time": ((), "f8", "s", "wall time of the simulation in the worker"),
    "status": ((), "str", "", "ok | solver_error | touchdown | unstable | block_penetration | parameter_error "
                              "| error | task_error"),
    "error": ((), "str", "", "error message of a failed run"),
    "warning": ((), "str", "", "warnings raised by the run"),
}
#: per point (dims ``plane, axis``): 1 - with / without, as in the paper
REDUCTIONS = {
    "reduction_ptp_paper": ("ptp_paper", "p-p reduction 1 - with/without, paper window"),
    "reduction_ptp_steady": ("ptp_steady", "p-p reduction 1 - with/without, steady-state window"),
    "reduction_1x": ("amplitude_1x", "1X amplitude reduction 1 - with/without, steady-state window"),
}
#: per point, no further dims
POINT_VARS = {"worker": "host:pid of the process that computed the point"}
DATASET_LAYOUT = """\
dims      <grid dims in spec order, rpm first> [, draw], blocks = [with, without], plane, axis
coords    each grid dim (rpm [r/min], parameters in SI, options as given); draw = 0..n_draws-1
vars      <random variable>(draw): the drawn values;  done(<sweep dims>) bool
          ptp_paper, ptp_steady, amplitude_1x, mean_position [m], phase_1x [rad] (<sweep dims>, blocks, plane, axis)
          impacts, steps, rejected_steps (int), max_impact_force [N], wall_time [s],
          status, error, warning (str) (<sweep dims>, blocks)
          reduction_ptp_paper, reduction_ptp_steady, reduction_1x [-] (<sweep dims>, plane, axis)
          worker (str) (<sweep dims>): host:pid that computed the point
attrs     schema, spec (JSON), fingerprint, params_file, params_sha256, base_options (JSON),
          paper_window, steady_window [s], critical_speeds (JSON, when rpm is swept), code_version"""


# ---------------------------------------------------------------------------------------------------
# Distributions
# ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Distribution:
    """A named distribution of one sweep variable, sampled by its inverse CDF.

    ``uniform(low, high)``; ``normal(mean, std)``; ``lognormal(median, sigma)`` with x = median·e^{σz},
    z standard normal (σ is the standard deviation of ln x, dimensionless).
    """

    kind: str
    a: float
    b: float

    def __post_init__(self):
        if self.kind not in ("uniform", "normal", "lognormal"):
            raise ParameterError(f"unknown distribution {self.kind!r}; use uniform, normal or lognormal")
        a, b = float(self.a), float(self.b)
        if not (math.isfinite(a) and math.isfinite(b)):
            raise ParameterError(f"{self.kind} distribution needs finite numbers, got {self.a!r}, {self.b!r}")
        if self.kind == "uniform" and not a < b:
            raise ParameterError(f"uniform:{a:g}:{b:g}: low must be below high")
        if self.kind == "normal" and not b > 0:
            raise ParameterError(f"normal:{a:g}:{b:g}: the standard deviation must be positive")
        if self.kind == "lognormal" and not (a > 0 and b > 0):
            raise ParameterError(f"lognormal:{a:g}:{b:g}: median and sigma must be positive")
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)

    def ppf(self, u):
        """Inverse CDF at probabilities ``u`` in (0, 1)."""
        from scipy.special import ndtri

        u = np.asarray(u, dtype=float)
        if self.kind == "uniform":
            return self.a + (self.b - self.a) * u
        if self.kind == "normal":
            return self.a + self.b * ndtri(u)
        return self.a * np.exp(self.b * ndtri(u))

    def to_text(self) -> str:
        """``kind:a:b``, the form the CLI and the TOML spec accept."""
        return f"{self.kind}:{self.a!r}:{self.b!r}"


def uniform(low: float, high: float) -> Distribution:
    """Uniform on [low, high] (SI units of the variable)."""
    return Distribution("uniform", low, high)


def normal(mean: float, std: float) -> Distribution:
    """Normal with mean and standard deviation (SI units of the variable)."""
    return Distribution("normal", mean, std)


def lognormal(median: float, sigma: float) -> Distribution:
    """Log-normal: median (SI units of the variable) and σ of ln x [-]."""
    return Distribution("lognormal", median, sigma)


def parse_distribution(value, name: str = "") -> Distribution:
    """``"uniform:LOW:HIGH"``, ``"normal:MEAN:STD"``, ``"lognormal:MEDIAN:SIGMA"``, a Distribution, or a
    TOML table ``{dist = "uniform", low = .., high = ..}`` (``mean``/``std``, ``median``/``sigma``)."""
    where = f"{name}: " if name else ""
    if isinstance(value, Distribution):
        return value
    if isinstance(value, dict):
        keys = {"uniform": ("low", "high"), "normal": ("mean", "std"), "lognormal": ("median", "sigma")}
        kind = value.get("dist")
        if kind not in keys:
            raise ParameterError(f"{where}a distribution table needs dist = 'uniform', 'normal' or 'lognormal'")
        missing = [k for k in keys[kind] if k not in value]
        extra = sorted(set(value) - {"dist", *keys[kind]})
        if missing or extra:
            raise ParameterError(f"{where}{kind} needs the keys {', '.join(keys[kind])}"
                                 + (f" (unknown: {', '.join(extra)})" if extra else ""))
        return _distribution(kind, value[keys[kind][0]], value[keys[kind][1]], where)
    parts = str(value).split(":")
    if len(parts) != 3:
        raise ParameterError(f"{where}{value!r} is not a distribution; expected e.g. uniform:0.06:0.15")
    return _distribution(parts[0].strip(), parts[1], parts[2], where)


def _distribution(kind, a, b, where):
    try:
        a, b = float(a), float(b)
    except (TypeError, ValueError):
        raise ParameterError(f"{where}{kind}:{a}:{b}: the two parameters must be numbers") from None
    try:
        return Distribution(kind, a, b)
    except ParameterError as exc:
        raise ParameterError(f"{where}{exc}") from None


def _is_distribution_text(value) -> bool:
    return isinstance(value, (Distribution, dict)) or (
        isinstance(value, str) and value.split(":", 1)[0].strip() in ("uniform", "normal", "lognormal"))


# ---------------------------------------------------------------------------------------------------
# Sweep variables
# ---------------------------------------------------------------------------------------------------

_SECTIONS = ("amb", "rotor", "blocks", "options")


def _field_type(params: Params, name: str):
    """Python type of sweep variable ``name`` (``rpm`` or ``section__field``) in ``params``."""
    if name == "rpm":
        return float
    head, sep, tail = name.partition("__")
    if not sep or head not in _SECTIONS or "__" in tail:
        raise ParameterError(f"sweep variable {name!r}: use rpm or SECTION__FIELD with SECTION one of "
                             f"{', '.join(_SECTIONS)} (e.g. rotor__block_half_span, options__holes_rotate)")
    part = getattr(params, head)
    names = [f.name for f in dataclasses.fields(part)]
    if tail not in names:
        raise ParameterError(f"sweep variable {name!r}: {head} has no field {tail!r}; fields: {', '.join(names)}")
    value = getattr(part, tail)
    for kind in (bool, int, float, str):  # bool before int: True is an int too
        if isinstance(value, kind):
            return kind
    raise ParameterError(f"sweep variable {name!r} is a {type(value).__name__}; only scalar fields can be swept")


def _coerce(params: Params, name: str, value):
    """A user value (TOML or CLI text) as the type of the field."""
    kind = _field_type(params, name)
    try:
        if kind is bool:
            if isinstance(value, bool):
                return value
            text = str(value).strip().lower()
            if text not in ("true", "false"):
                raise ValueError
            return text == "true"
        if kind is int:
            number = float(value)
            if number != int(number):
                raise ValueError
            return int(number)
        if kind is float:
            if isinstance(value, bool):
                raise ValueError
            number = float(value)
            if not math.isfinite(number):
                raise ValueError
            return number
        return str(value).strip()
    except (TypeError, ValueError):
        raise ParameterError(f"sweep variable {name}: {value!r} is not a valid {kind.__name__}") from None


def parse_values(text) -> list:
    """Grid values: ``"START:STOP:NUM"`` (NUM evenly spaced, both ends included), ``"A,B,C"``, a TOML
    list, a table ``{start, stop, num}``, or one value."""
    if isinstance(text, dict):
        if set(text) != {"start", "stop", "num"}:
            raise ParameterError(f"a grid table needs exactly start, stop, num, got {sorted(text)}")
        return _linspace(text["start"], text["stop"], text["num"], text)
    if isinstance(text, (list, tuple, np.ndarray)):
        return list(text)
    if isinstance(text, str):
        if text.count(":") == 2:
            return _linspace(*text.split(":"), text)
        return [v.strip() for v in text.split(",") if v.strip()]
    return [text]


def _linspace(start, stop, num, text):
    try:
        a, b, n = float(start), float(stop), float(num)
    except (TypeError, ValueError):
        raise ParameterError(f"grid {text!r}: expected START:STOP:NUM with numbers, e.g. 2000:30000:40") from None
    if n != int(n) or n < 1 or not (math.isfinite(a) and math.isfinite(b)):
        raise ParameterError(f"grid {text!r}: NUM must be a whole number >= 1 and START, STOP finite")
    return [float(v) for v in np.linspace(a, b, int(n))]


# ---------------------------------------------------------------------------------------------------
# The spec
# ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep computes.  Build it directly, from :meth:`from_toml`, or :meth:`from_dict`.

    Attributes
    ----------
    grid : dict name -> sequence  values per grid variable (the result's dims; ``rpm`` goes first)
    random : dict name -> Distribution or text  ``"uniform:LOW:HIGH"`` etc. (see :func:`parse_distribution`)
    n_draws : int  number of random draws (dim ``draw``); needs ``random``
    seed : int  seed of ``numpy.random.default_rng``
    sampling : ``"random"`` or ``"lhs"`` (Latin hypercube: each variable's n_draws strata hit once)
    fixed : dict name -> value  changes applied to every point (``rpm`` allowed)
    options : dict  model options of every point (``ModelOptions`` fields)
    params_file : str, optional  parameter TOML (default ``data/params/paper.toml``)
    t_end : float, optional  simulated time [s] (default the parameter file's, 0.1)
    sample_rate : float  [Hz];  rtol [-], atol [m]: solver tolerances (as :func:`simulate`)
    paper_window : (t0, t1) [s]  window of ``ptp_paper`` (clipped to t_end)
    steady_window : (t0, t1) [s], optional  window of the steady metrics (default (0.02, t_end))
    simulate_options : dict  further keyword arguments of every :func:`amb_validate.sim.simulate` call
        (e.g. ``max_steps``), checked against its signature
    """

    grid: dict = field(default_factory=dict)
    random: dict = field(default_factory=dict)
    n_draws: int = 0
    seed: int = 0
    sampling: str = "random"
    fixed: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)
    params_file: str | None = None
    t_end: float | None = None
    sample_rate: float = 50_000.0
    rtol: float = 1e-6
    atol: float = 1e-10
    paper_window: tuple = PAPER_WINDOW
    steady_window: tuple | None = None
    simulate_options: dict = field(default_factory=dict)

    def __post_init__(self):
        grid = {str(k): tuple(parse_values(v)) for k, v in dict(self.grid).items()}
        if "rpm" in grid:  # the speed map convention: rpm is the first dim
            grid = {"rpm": grid.pop("rpm"), **grid}
        for name, values in grid.items():
            if not values:
                raise ParameterError(f"grid variable {name} has no values")
        random = {str(k): parse_distribution(v, str(k)) for k, v in dict(self.random).items()}
        object.__setattr__(self, "grid", grid)
        object.__setattr__(self, "random", dict(sorted(random.items())))  # draws independent of the order given
        object.__setattr__(self, "fixed", {str(k): v for k, v in dict(self.fixed).items()})
        object.__setattr__(self, "options", dict(self.options))
        taken = {}
        for part in ("grid", "random", "fixed"):
            for name in getattr(self, part):
                if name in taken:
                    raise ParameterError(f"sweep variable {name} is in both {taken[name]} and {part}")
                taken[name] = part
                if name.startswith("options__") and part == "random":
                    raise ParameterError(f"{name}: model options take values, not distributions")
        if self.sampling not in SAMPLINGS:
            raise ParameterError(f"sampling {self.sampling!r} is not one of {', '.join(SAMPLINGS)}")
        n = self.n_draws
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ParameterError(f"n_draws must be a whole number >= 0, got {n!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ParameterError(f"seed must be a whole number >= 0, got {self.seed!r}")
        for name in ("paper_window",) + (("steady_window",) if self.steady_window is not None else ()):
            w = getattr(self, name)
            try:
                t0, t1 = (float(v) for v in w)
            except (TypeError, ValueError):
                raise ParameterError(f"{name} must be a pair (t0, t1) [s], got {w!r}") from None
            if not (0.0 <= t0 < t1 and math.isfinite(t1)):
                raise ParameterError(f"{name} ({t0:g}, {t1:g}) s: need 0 <= t0 < t1")
            object.__setattr__(self, name, (t0, t1))

    # -- construction ------------------------------------------------------------------------------

    @classmethod
    def from_dict(cls, d: dict, *, source: str = "") -> "SweepSpec":
        """From the TOML layout of docs/sweeps.md (top-level settings, [grid], [random], [fixed], [options])."""
        where = f"{source}: " if source else ""
        known = {f.name for f in dataclasses.fields(cls)} | {"draws", "params"}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ParameterError(f"{where}unknown key(s) {', '.join(unknown)} in the sweep spec; known: "
                                 f"{', '.join(sorted(known - {'n_draws', 'params_file'}))}")
        kw = {k: v for k, v in d.items() if k not in ("draws", "params")}
        if "draws" in d:
            kw["n_draws"] = d["draws"]
        if "params" in d:
            kw["params_file"] = d["params"]
        for table in ("grid", "random", "fixed", "options", "simulate_options"):
            if table in kw and not isinstance(kw[table], dict):
                raise ParameterError(f"{where}[{table}] must be a table")
        try:
            return cls(**kw)
        except ParameterError as exc:
            raise ParameterError(f"{where}{exc}") from None
        except TypeError as exc:
            raise ParameterError(f"{where}bad sweep spec ({exc})") from None

    @classmethod
    def from_toml(cls, path) -> "SweepSpec":
        """Read a sweep spec file; a relative ``params`` path is taken relative to the spec file."""
        import tomllib

        p = Path(path)
        if p.is_dir():
            raise InputError(f"{p}: is a directory, expected a sweep spec TOML file")
        if not p.exists():
            raise InputError(f"{p}: sweep spec file not found")
        try:
            doc = tomllib.loads(p.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise InputError(f"{p}: not a valid TOML file ({exc})") from None
        if "params" in doc and not Path(str(doc["params"])).is_absolute():
            doc["params"] = str((p.parent / str(doc["params"])).resolve())
        return cls.from_dict(doc, source=str(p))

    def replace(self, **changes) -> "SweepSpec":
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def with_variable(self, name: str, text) -> "SweepSpec":
        """A copy with one variable set from its text form (what ``--param NAME=SPEC`` gives): a
        distribution (``uniform:..``, ``normal:..``, ``lognormal:..``) goes to ``random``, a grid
        (``A:B:N`` or ``A,B,..``) to ``grid``, one value to ``fixed``; it leaves the other two tables."""
        grid, random, fixed = dict(self.grid), dict(self.random), dict(self.fixed)
        for table in (grid, random, fixed):
            table.pop(name, None)
        if _is_distribution_text(text):
            random[name] = text
        elif isinstance(text, str) and (":" in text or "," in text) or isinstance(text, (list, tuple, dict)):
            grid[name] = text
        else:
            fixed[name] = text
        return self.replace(grid=grid, random=random, fixed=fixed)

    def to_dict(self) -> dict:
        """JSON-ready (distributions as text, values as plain Python); ``from_dict`` inverts it."""
        return {
            "grid": {k: [_plain(v) for v in vals] for k, vals in self.grid.items()},
            "random": {k: d.to_text() for k, d in self.random.items()},
            "draws": int(self.n_draws), "seed": int(self.seed), "sampling": self.sampling,
            "fixed": {k: _plain(v) for k, v in self.fixed.items()},
            "options": {k: _plain(v) for k, v in self.options.items()},
            "params": self.params_file, "t_end": self.t_end, "sample_rate": float(self.sample_rate),
            "rtol": float(self.rtol), "atol": float(self.atol),
            "paper_window": list(self.paper_window),
            "steady_window": None if self.steady_window is None else list(self.steady_window),
            "simulate_options": {k: _plain(v) for k, v in self.simulate_options.items()},
        }

    # -- the points --------------------------------------------------------------------------------

    @property
    def dims(self) -> tuple[str, ...]:
        """The sweep dims: grid variables, then ``draw`` if there are draws."""
        return tuple(self.grid) + (("draw",) if self.n_draws else ())

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.grid.values()) + ((self.n_draws,) if self.n_draws else ())

    @property
    def n_points(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64)) if self.shape else 1

    def draws(self) -> dict[str, np.ndarray]:
        """The random draws, ``{name: (n_draws,) array}``: ``default_rng(seed)``, variables in name order.

        ``random``: one uniform column per variable from ``rng.random((n_draws, n_vars))``; ``lhs``: per
        variable, (a random permutation of the strata 0..n-1 + a uniform offset) / n.  Either way the
        probabilities go through each distribution's inverse CDF.
        """
        if not self.n_draws:
            return {}
        rng = np.random.default_rng(self.seed)
        n, names = self.n_draws, list(self.random)
        if self.sampling == "lhs":
            u = np.column_stack([(rng.permutation(n) + rng.random(n)) / n for _ in names])
        else:
            u = rng.random((n, len(names)))
        u = np.clip(u, np.finfo(float).tiny, 1.0 - np.finfo(float).epsneg)  # ndtri(0) would be -inf
        return {name: np.asarray(self.random[name].ppf(u[:, j]), dtype=float) for j, name in enumerate(names)}

    def resolve(self, params: Params | None = None) -> "ResolvedSweep":
        """Check every name and value against the parameters and build the point list."""
        if self.n_draws and not self.random:
            raise ParameterError(f"{self.n_draws} draws asked for but no random variable given "
                                 "(--param NAME=uniform:A:B)")
        if self.random and not self.n_draws:
            raise ParameterError("random variables given but no draws asked for (--draws N)")
        if params is None:
            params = load_params(self.params_file)
        if self.options:
            try:
                params = params.replace(options=params.options.replace(**self.options))
            except ParameterError as exc:
                raise ParameterError(f"sweep options: {exc}") from None
        fixed = {k: _coerce(params, k, v) for k, v in self.fixed.items()}
        grid = {k: tuple(_coerce(params, k, v) for v in vals) for k, vals in self.grid.items()}
        for name in self.random:
            if _field_type(params, name) is not float:
                raise ParameterError(f"sweep variable {name}: a distribution needs a real-valued field")
        t_end = float(params.duration if self.t_end is None else self.t_end)
        if not (t_end > 0 and math.isfinite(t_end)):
            raise ParameterError(f"t_end must be positive, got {self.t_end!r} s")
        paper = (self.paper_window[0], min(self.paper_window[1], t_end))
        steady = self.steady_window or (min(DEFAULT_SETTLE, 0.5 * t_end), t_end)
        for name, (t0, t1) in (("paper_window", paper), ("steady_window", steady)):
            if not (t0 < t1 <= t_end * (1 + 1e-12)):
                raise ParameterError(f"{name} ({t0:g}, {t1:g}) s must lie inside the simulated 0..{t_end:g} s")
        settings = RunSettings(t_end=t_end, sample_rate=float(self.sample_rate), rtol=float(self.rtol),
                               atol=float(self.atol), paper_window=paper, steady_window=tuple(steady),
                               simulate_options=_check_simulate_options(self.simulate_options))
        return ResolvedSweep(spec=self, params=params, fixed=fixed, grid=grid, draws=self.draws(),
                             settings=settings)


@dataclass(frozen=True)
class RunSettings:
    """How each run is simulated and reduced (sent to the workers with every task)."""

    t_end: float
    sample_rate: float
    rtol: float
    atol: float
    paper_window: tuple
    steady_window: tuple
    simulate_options: dict = field(default_factory=dict)


@dataclass(frozen=True)
class ResolvedSweep:
    """A spec checked against its parameters: base params, coerced values, draws, run settings."""

    spec: SweepSpec
    params: Params
    fixed: dict
    grid: dict
    draws: dict
    settings: RunSettings

    @property
    def dims(self):
        return self.spec.dims

    @property
    def shape(self):
        return self.spec.shape

    @property
    def n_points(self) -> int:
        return self.spec.n_points

    def point(self, index: int) -> dict:
        """The changes of flat point ``index`` (C order over the dims): fixed, grid and drawn values."""
        changes = dict(self.fixed)
        if not self.shape:
            return changes
        pos = np.unravel_index(int(index), self.shape)
        for k, (name, values) in enumerate(self.grid.items()):
            changes[name] = values[pos[k]]
        if self.spec.n_draws:
            for name, values in self.draws.items():
                changes[name] = float(values[pos[-1]])
        return changes

    def fingerprint(self) -> str:
        """sha256 of everything that determines the numbers, after coercion (``--rpm 12000`` and
        ``rpm=12000.0`` are the same sweep): parameter values with options, grid, fixed changes,
        distributions, draws, seed, sampling and run settings — not file paths."""
        base = dataclasses.asdict(self.params)
        base.pop("source_file", None)
        base.pop("source_sha256", None)
        doc = {"schema": SCHEMA, "params": base, "grid": self.grid, "fixed": self.fixed,
               "random": {k: d.to_text() for k, d in self.spec.random.items()}, "n_draws": int(self.spec.n_draws),
               "seed": int(self.spec.seed), "sampling": self.spec.sampling,
               "settings": dataclasses.asdict(self.settings)}
        return hashlib.sha256(json.dumps(doc, sort_keys=True, default=_plain).encode()).hexdigest()


#: keyword arguments of simulate that the sweep sets itself
_OWN_SIMULATE_ARGS = {"params", "rpm", "t_end", "sample_rate", "blocks", "rtol", "atol", "progress", "options",
                      "t_out", "y0", "outputs"}


def _check_simulate_options(options: dict) -> dict:
    """``simulate_options`` checked against simulate's signature (ParameterError naming the bad key)."""
    import inspect

    from amb_validate.sim.simulate import simulate

    known = set(inspect.signature(simulate).parameters) - _OWN_SIMULATE_ARGS
    bad = sorted(set(options) - known)
    if bad:
        raise ParameterError(f"simulate_options {', '.join(bad)}: not a simulate() option the sweep passes on; "
                             f"known: {', '.join(sorted(known))}")
    return dict(options)


def _plain(v):
    """numpy scalars and tuples as plain JSON values."""
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    return v


# ---------------------------------------------------------------------------------------------------
# One point (runs in the worker)
# ---------------------------------------------------------------------------------------------------


def _empty_run() -> dict:
    out = {}
    for name, (extra, dtype, _u, _l) in RUN_METRICS.items():
        shape = (2, 2) if extra else ()
        out[name] = "" if dtype == "str" else np.full(shape, np.nan) if dtype == "f8" else np.int64(-1)
    return out


def _run_metrics(result, settings: RunSettings) -> tuple[dict, list[str]]:
    """Metrics of one simulated run, through the metrics package's checked record of a window
    (:func:`amb_validate.metrics._common.prepare`) and its order fit: the numbers of ``peak_to_peak``,
    ``mean_position`` and ``order_amplitudes`` without building their DataArrays (which cost more
    than a short simulation).  A metric that cannot be computed is NaN plus a note."""
    from amb_validate.metrics._common import prepare
    from amb_validate.metrics._orders import amplitude_phase, fit_orders

    ds = result.to_dataset()
    out, notes = {}, []
    paper = prepare(ds, settings.paper_window)
    out["ptp_paper"] = paper.as_probes(np.ptp(paper.cols, axis=1))
    steady = prepare(ds, settings.steady_window)
    out["ptp_steady"] = steady.as_probes(np.ptp(steady.cols, axis=1))
    out["mean_position"] = steady.as_probes(steady.cols.mean(axis=1))
    try:
        _mean, phasors, _b = fit_orders(steady, (1,))
        amplitude, phase = amplitude_phase(phasors[0])
        out["amplitude_1x"], out["phase_1x"] = steady.as_probes(amplitude), steady.as_probes(phase)
    except InputError as exc:  # e.g. a steady window shorter than one revolution
        notes.append(f"1X: {exc}")
    s = result.stats
    out["impacts"] = np.int64(s["impacts"])
    peaks = result.impact_peak_force
    out["max_impact_force"] = float(np.max(peaks)) if len(peaks) else (0.0 if result.blocks else np.nan)
    out["steps"] = np.int64(s["steps"])
    out["rejected_steps"] = np.int64(s["rejected_steps"])
    out["wall_time"] = float(s["wall_time"])
    return out, notes


#: SolverError subclasses (by class name, so that the sweep runs on simulators with or without them)
#: that get a status of their own
_SOLVER_STATUS = {"TouchdownError": "touchdown", "UnstableModelError": "unstable",
                  "BlockPenetrationError": "block_penetration"}


def _status_of(exc: BaseException) -> str:
    if isinstance(exc, SolverError):
        return _SOLVER_STATUS.get(type(exc).__name__, "solver_error")
    if isinstance(exc, ParameterError):
        return "parameter_error"
    return "error"


def evaluate_point(params: Params, changes: dict, settings: RunSettings) -> dict:
    """Simulate one point with and without blocks and reduce it to the metrics of :data:`RUN_METRICS`
    and :data:`REDUCTIONS` (what a worker sends back).

    Parameters
    ----------
    params : Params  the base parameters (sweep options applied)
    changes : dict  ``rpm`` [r/min] and nested ``Params.replace`` names -> values
    settings : RunSettings

    Returns
    -------
    dict name -> value: run metrics with a leading axis (with, without); reductions (plane, axis).
    A failed run (:class:`SolverError`, a bad parameter value, any other exception) is recorded in
    ``status`` / ``error`` with NaN metrics; it never raises.
    """
    from amb_validate.sim.simulate import simulate

    runs = [_empty_run(), _empty_run()]
    changes = dict(changes)
    rpm = changes.pop("rpm", None)
    try:
        p = params.replace(**changes) if changes else params
        bad = None
    except (AmbValidateError, TypeError, ValueError) as exc:
        p, bad = None, exc
    for k, blocks in enumerate((True, False)):
        run = runs[k]
        if bad is not None:
            run["status"], run["error"] = "parameter_error", f"{type(bad).__name__}: {bad}"
            continue
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                result = simulate(p, rpm=rpm, t_end=settings.t_end, sample_rate=settings.sample_rate,
                                  blocks=blocks, rtol=settings.rtol, atol=settings.atol, progress=False,
                                  **settings.simulate_options)
                metrics, notes = _run_metrics(result, settings)
                run.update(metrics)
                run["status"] = "ok"
            except Exception as exc:  # noqa: BLE001  one bad point must not end a sweep of thousands
                run["status"], run["error"] = _status_of(exc), f"{type(exc).__name__}: {exc}"
                notes = []
        run["warning"] = "; ".join(dict.fromkeys([str(w.message) for w in caught] + notes))
    out = {name: np.stack([np.asarray(runs[0][name]), np.asarray(runs[1][name])])
           for name, (_e, dtype, _u, _l) in RUN_METRICS.items() if dtype != "str"}
    for name, (_e, dtype, _u, _l) in RUN_METRICS.items():
        if dtype == "str":
            out[name] = [runs[0][name], runs[1][name]]
    with np.errstate(divide="ignore", invalid="ignore"):
        for name, (metric, _l) in REDUCTIONS.items():
            out[name] = 1.0 - out[metric][0] / out[metric][1]
    return out


def _run_task(params: Params, settings: RunSettings, items: list) -> list:
    """A task: ``items`` = [(flat index, changes), ...] -> [(flat index, metrics), ...]; each record
    also names the process that computed it (``worker`` = host:pid, to trace a bad node)."""
    import socket

    where = f"{socket.gethostname()}:{os.getpid()}"
    return [(index, {**evaluate_point(params, changes, settings), "worker": where}) for index, changes in items]


def _warm_up(params: Params) -> float:
    """Load (or compile) the numba kernels and import the metrics in this process: one short point
    (11 ms simulated, two revolutions at 12 000 r/min) of the sweep's own parameters (sent, never read
    from a file: a worker on another node has no data folder).  Returns the seconds it took."""
    t0 = _time.perf_counter()
    settings = RunSettings(t_end=0.011, sample_rate=50_000.0, rtol=1e-6, atol=1e-10, paper_window=(0.0, 0.011),
                           steady_window=(0.001, 0.011))
    evaluate_point(params, {"rpm": 12000.0}, settings)
    return _time.perf_counter() - t0


# ---------------------------------------------------------------------------------------------------
# Results table (client side) and the store
# ---------------------------------------------------------------------------------------------------


class _Table:
    """All metrics of all points, flat along the point index, plus the ``done`` mask."""

    def __init__(self, n_points: int):
        self.n = n_points
        self.done = np.zeros(n_points, dtype=bool)
        self.data = {}
        for name, (extra, dtype, _u, _l) in RUN_METRICS.items():
            shape = (n_points, 2) + ((2, 2) if extra else ())
            if dtype == "str":
                self.data[name] = np.full(shape, "", dtype=object)
            elif dtype == "i8":
                self.data[name] = np.full(shape, -1, dtype=np.int64)
            else:
                self.data[name] = np.full(shape, np.nan)
        for name in REDUCTIONS:
            self.data[name] = np.full((n_points, 2, 2), np.nan)
        for name in POINT_VARS:
            self.data[name] = np.full(n_points, "", dtype=object)

    def put(self, index: int, record: dict, *, done: bool = True) -> None:
        for name, value in record.items():
            self.data[name][index] = value
        self.done[index] = done

    def put_task_error(self, indices, message: str) -> None:
        for i in indices:
            self.data["status"][i] = "task_error"
            self.data["error"][i] = message
            self.done[i] = False

    # -- conversion --------------------------------------------------------------------------------

    def flat_dataset(self, indices):
        """The rows ``indices`` as a Dataset along ``point`` (a store part file)."""
        import xarray as xr

        idx = np.asarray(sorted(indices), dtype=np.int64)
        data = {"index": ("point", idx)}
        for name, arr in self.data.items():
            data[name] = (_flat_dims(name), _netcdf_values(arr[idx]))
        return xr.Dataset(data, coords={"blocks": BLOCKS, "plane": PLANES, "axis": AXES})

    def load_flat(self, ds) -> int:
        idx = np.asarray(ds["index"].values, dtype=np.int64)
        if idx.size and (idx.min() < 0 or idx.max() >= self.n):
            raise InputError("store part holds point indices outside this sweep")
        for name in self.data:
            self.data[name][idx] = _from_netcdf(ds[name].values, self.data[name].dtype)
        self.done[idx] = True
        return int(idx.size)

    def grid_dataset(self, resolved: ResolvedSweep, attrs: dict):
        """The whole table in the grid layout (:data:`DATASET_LAYOUT`)."""
        import xarray as xr

        dims, shape = resolved.dims, resolved.shape
        coords = {"blocks": BLOCKS, "plane": PLANES, "axis": AXES}
        for name, values in resolved.grid.items():
            coords[name] = (name, np.asarray(values), {"units": _units_of(name)})
        data = {}
        if resolved.spec.n_draws:
            coords["draw"] = np.arange(resolved.spec.n_draws)
            for name, values in resolved.draws.items():
                data[name] = ("draw", values, {"units": _units_of(name),
                                               "distribution": resolved.spec.random[name].to_text()})
        data["done"] = (dims, self.done.reshape(shape))
        for name, arr in self.data.items():
            extra = _flat_dims(name)[1:]
            values = _netcdf_values(arr).reshape(shape + arr.shape[1:])
            if name in RUN_METRICS:
                _e, _d, units, long_name = RUN_METRICS[name]
            elif name in POINT_VARS:
                units, long_name = "", POINT_VARS[name]
            else:
                units, long_name = "1", REDUCTIONS[name][1]
            var_attrs = {"long_name": long_name}
            if units:
                var_attrs["units"] = units
            data[name] = (dims + extra, values, var_attrs)
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def load_grid(self, ds, resolved: ResolvedSweep) -> int:
        for name in self.data:
            self.data[name][...] = _from_netcdf(np.asarray(ds[name].values), self.data[name].dtype).reshape(self.data[name].shape)
        self.done[...] = np.asarray(ds["done"].values, dtype=bool).reshape(-1)
        return int(self.done.sum())


def _flat_dims(name: str) -> tuple:
    if name in RUN_METRICS:
        return ("point", "blocks") + RUN_METRICS[name][0]
    if name in POINT_VARS:
        return ("point",)
    return ("point", "plane", "axis")


def _units_of(name: str) -> str:
    if name == "rpm":
        return "r/min"
    return ""


def _netcdf_values(arr: np.ndarray) -> np.ndarray:
    return arr.astype(str) if arr.dtype == object else arr


def _from_netcdf(values: np.ndarray, dtype) -> np.ndarray:
    if dtype == object:
        return np.asarray(values).astype(str).astype(object)
    return np.asarray(values, dtype=dtype)


class SweepStore:
    """Incremental, resumable netCDF store of a sweep.

    Layout: the consolidated file ``path`` (the result Dataset, :data:`DATASET_LAYOUT`) and a folder
    ``path + ".parts"`` of part files ``part-*.nc``, each the points finished since the last flush
    (flat along ``point``).  Every file is written atomically (temporary file, then rename), so a crash at
    any moment leaves complete files only; a part whose points are already in the consolidated file is
    harmless (the values are the same).  :meth:`consolidate` rewrites ``path`` with everything and removes
    the parts.  Each file carries the sweep's fingerprint; a store of another sweep is refused.

    Why netCDF and not Zarr: the client is the only writer (workers send metrics back), the data are
    small (~1 kB per point), and netCDF gives one portable file users already read; atomic part files
    make the journal crash-safe with the project's one atomic-write helper, which Zarr's local store
    does not guarantee (it writes chunk files in place in zarr 3).
    """

    def __init__(self, path, resolved: ResolvedSweep, table: _Table, attrs: dict, *, overwrite: bool = False,
                 protected=()):
        self.path = Path(path)
        self.parts = self.path.with_name(self.path.name + ".parts")
        self.resolved = resolved
        self.table = table
        self.attrs = attrs
        self.fingerprint = attrs["fingerprint"]
        self.protected = set(protected)
        self._pending: set[int] = set()
        self._n_parts = 0
        self.reused = 0
        if self.path.resolve() in self.protected:
            raise InputError(f"{self.path}: refusing to overwrite an input file; choose another store")
        if self.path.is_dir():
            raise InputError(f"{self.path}: is a directory; the store is a netCDF file (e.g. sweep.nc)")
        from amb_validate.report.files import output_dir

        output_dir(self.path.parent if str(self.path.parent) else ".")  # created if missing, like --out
        if overwrite:
            self._remove_all()
        self.reused = self._load()

    def _remove_all(self):
        if self.path.exists():
            self._check_is_store(self.path)
            self.path.unlink()
        if self.parts.is_dir():
            for f in self.parts.iterdir():
                f.unlink()
            self.parts.rmdir()

    @staticmethod
    def _open(path):
        import xarray as xr

        try:
            with xr.open_dataset(path) as ds:
                return ds.load()
        except Exception as exc:  # noqa: BLE001  whatever the netCDF library says, one line
            raise InputError(f"{path}: cannot read as a sweep store ({type(exc).__name__}: {exc})") from None

    def _check_is_store(self, path):
        ds = self._open(path)
        if ds.attrs.get("schema") != SCHEMA:
            raise InputError(f"{path}: exists and is not a sweep store (schema {ds.attrs.get('schema')!r}); "
                             "choose another store file")
        return ds

    def _load(self) -> int:
        if self.path.exists():
            ds = self._check_is_store(self.path)
            self._check_fingerprint(ds, self.path)
            self.table.load_grid(ds, self.resolved)
        if self.parts.is_dir():
            for f in sorted(self.parts.iterdir()):
                if f.name.startswith(".") and f.name.endswith(".tmp"):
                    f.unlink()  # an atomic write that a crash interrupted: never a complete file
                elif f.name.startswith("part-") and f.suffix == ".nc":
                    ds = self._open(f)
                    self._check_fingerprint(ds, f)
                    self.table.load_flat(ds)
                    self._n_parts += 1
        return int(self.table.done.sum())

    def _check_fingerprint(self, ds, path):
        if ds.attrs.get("fingerprint") != self.fingerprint:
            theirs = json.loads(ds.attrs.get("spec", "{}"))
            ours = self.resolved.spec.to_dict()
            diff = sorted(k for k in set(theirs) | set(ours) if theirs.get(k) != ours.get(k))
            what = f"spec differs in {', '.join(diff)}" if diff else "parameter values differ"
            raise InputError(f"{path}: the store holds another sweep ({what}); use another --store, or "
                             "--overwrite to discard it")

    def add(self, indices) -> None:
        self._pending.update(int(i) for i in indices)

    def flush(self) -> None:
        """Write the points finished since the last flush as one part file (atomically)."""
        done = sorted(i for i in self._pending if self.table.done[i])
        if not done:
            self._pending.clear()
            return
        self.parts.mkdir(exist_ok=True)
        ds = self.table.flat_dataset(done)
        ds.attrs.update({"schema": SCHEMA + "/part", "fingerprint": self.fingerprint})
        name = f"part-{_time.strftime('%Y%m%dT%H%M%S')}-{uuid.uuid4().hex[:8]}.nc"
        write_netcdf_atomic(ds, self.parts / name, protected=self.protected)
        self._pending.clear()
        self._n_parts += 1

    def consolidate(self) -> Path:
        """Rewrite the consolidated file with every finished point, then remove the part files."""
        self.flush()
        ds = self.table.grid_dataset(self.resolved, self.attrs)
        write_netcdf_atomic(ds, self.path, protected=self.protected)
        if self.parts.is_dir():
            for f in self.parts.iterdir():
                if f.name.startswith("part-"):
                    f.unlink()
            with contextlib.suppress(OSError):
                self.parts.rmdir()
        self._n_parts = 0
        return self.path

    @property
    def n_parts(self) -> int:
        return self._n_parts


# ---------------------------------------------------------------------------------------------------
# Engines
# ---------------------------------------------------------------------------------------------------


def choose_points_per_task(n_points: int, n_workers: int) -> int:
    """Default task size: enough tasks for ~10 per worker (balance at the end of the sweep, little work
    lost with a dying worker), at most 8 points (a task of 8 points is 2–4 s here, so the scheduler's
    ~1 ms per task is < 0.1 %).  See docs/sweeps.md for the measurement behind it."""
    return int(max(1, min(8, n_points // max(1, 10 * n_workers))))


class _SerialEngine:
    name = "serial"
    n_workers = 1

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def run(self, params, settings, tasks):
        for task in tasks:
            yield task, _run_task(params, settings, task), None


class _DaskEngine:
    """dask.distributed: an embedded LocalCluster (owned, closed at the end), an address or a Client."""

    name = "dask"

    def __init__(self, params: Params, *, workers=None, scheduler=None, client=None, n_tasks=None):
        self.params = params
        self.workers, self.scheduler, self.client = workers, scheduler, client
        self.n_tasks = n_tasks
        self._owned = []
        self.warm_up_seconds = None

    def __enter__(self):
        try:
            import dask
            from distributed import Client, LocalCluster
        except ImportError:
            raise InputError("dask.distributed is not installed: pip install 'dask[distributed]', or use the "
                             "serial engine (engine='serial', --engine serial)") from None
        if self.client is None and self.scheduler:
            try:
                self.client = Client(self.scheduler, timeout="20s")
            except (OSError, TimeoutError) as exc:
                raise InputError(f"cannot connect to the dask scheduler {self.scheduler}: {exc}") from None
            self._owned.append(self.client)
        elif self.client is None:
            import logging

            n = self.workers or os.cpu_count() or 1
            if self.n_tasks:
                n = max(1, min(n, self.n_tasks))
            # one single-threaded process per core; NUMBA_NUM_THREADS must be set before the worker
            # imports numba, hence the pre-spawn environment (a prange kernel would oversubscribe)
            with dask.config.set({"distributed.nanny.pre-spawn-environ.NUMBA_NUM_THREADS": 1}):
                cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=logging.ERROR)
            self._owned.append(cluster)
            self.client = Client(cluster)
            self._owned.insert(0, self.client)
        t0 = _time.perf_counter()
        self.client.run(_warm_up, self.params)
        self.warm_up_seconds = _time.perf_counter() - t0
        return self

    def __exit__(self, *exc):
        for obj in self._owned:
            with contextlib.suppress(Exception):
                obj.close()
        return False

    @property
    def n_workers(self) -> int:
        return max(1, len(self.client.scheduler_info(n_workers=-1).get("workers", {})))

    def _threads(self) -> int:
        return max(1, sum(self.client.nthreads().values()))

    def run(self, params, settings, tasks):
        """Yield (task, result, None) or (task, None, error text) as tasks finish, in any order.

        At most ~4 tasks per worker thread are in flight (the queue refills as they finish), so a sweep
        of a million points neither floods the scheduler nor holds a million futures.
        """
        from distributed import as_completed

        tasks = list(tasks)
        token = uuid.uuid4().hex[:8]
        # the parameters (~1.5 kB pickled) travel inside each task rather than scattered once: scattered
        # data lives only in worker memory and would be lost with the last worker holding it
        pending = iter(enumerate(tasks))
        futures = {}
        ac = as_completed()

        def submit_more():
            limit = 4 * self._threads() + 2
            while len(futures) < limit:
                nxt = next(pending, None)
                if nxt is None:
                    return
                k, task = nxt
                fut = self.client.submit(_run_task, params, settings, task, key=f"amb-sweep-{token}-{k}",
                                         pure=False)
                futures[fut.key] = (fut, task)
                ac.add(fut)

        submit_more()
        try:
            for fut in ac:
                _f, task = futures.pop(fut.key)
                if fut.status == "finished":
                    result, error = fut.result(), None
                else:
                    exc = fut.exception()
                    result, error = None, f"{type(exc).__name__}: {exc}"
                fut.release()
                submit_more()
                yield task, result, error
        finally:
            for fut, _t in futures.values():
                fut.cancel()


# ---------------------------------------------------------------------------------------------------
# The sweep
# ---------------------------------------------------------------------------------------------------


def run_sweep(spec: SweepSpec, params: Params | None = None, *, engine: str = "dask", workers: int | None = None,
              scheduler: str | None = None, client=None, store=None, overwrite: bool = False,
              points_per_task: int | None = None, flush_seconds: float = 10.0, progress: bool | None = None,
              callback=None, inputs=()) -> "SweepResult":
    """Run a sweep; resume it if ``store`` holds some of its points already.

    Parameters
    ----------
    spec : SweepSpec
    params : Params, optional  base parameters (default ``load_params(spec.params_file)``)
    engine : ``"dask"`` (default) or ``"serial"``
    workers : int, optional  LocalCluster worker processes (default one per core; one thread each)
    scheduler : str, optional  address of a running dask scheduler (``tcp://HOST:PORT``)
    client : distributed.Client, optional  an existing client (the cluster is left running)
    store : path, optional  netCDF store (incremental, resumable, see :class:`SweepStore`); None: in memory
    overwrite : discard a store of another (or the same) sweep instead of refusing / resuming
    points_per_task : int, optional  default :func:`choose_points_per_task`
    flush_seconds : float  finished points are written to the store at least this often [s]
    progress : bool, optional  tqdm bar on stderr (default: when stderr is a terminal)
    callback : callable(done, total), optional  called in the client after every finished task
    inputs : paths of input files (spec file, ...): the store must not be one, nor in their folders
        (the parameter file's folder is always protected)

    Returns
    -------
    SweepResult  (``stats``: points, computed, reused, failed, task_errors, engine, workers,
    points_per_task, wall_time [s], startup [s] (cluster start and warm-up), warm_up [s] (loading the
    kernels in the workers))

    A KeyboardInterrupt stops the sweep after writing what is finished to the store (rerun to resume).
    """
    if engine not in ("dask", "serial"):
        raise ParameterError(f"engine {engine!r} is not one of 'dask', 'serial'")
    t_start = _time.perf_counter()
    resolved = spec.resolve(params)
    fingerprint = resolved.fingerprint()
    table = _Table(resolved.n_points)
    attrs = _dataset_attrs(resolved, fingerprint)
    sweep_store = None
    if store is not None:
        protected = _protected_inputs(resolved.params, inputs)
        _check_not_in_input_folder(Path(store), protected)
        sweep_store = SweepStore(store, resolved, table, attrs, overwrite=overwrite, protected=protected)
    reused = int(table.done.sum())
    todo = np.flatnonzero(~table.done)
    embedded = engine == "dask" and client is None and not scheduler  # a LocalCluster of our own
    stats = {"points": resolved.n_points, "reused": reused, "computed": 0, "task_errors": 0, "engine": engine,
             "workers": 1, "points_per_task": None, "warm_up": 0.0, "startup": 0.0}
    bar = _progress_bar(progress, resolved.n_points, reused)
    last_flush = _time.perf_counter()
    try:
        if len(todo):
            eng = _SerialEngine() if engine == "serial" else _DaskEngine(
                resolved.params, workers=workers, scheduler=scheduler, client=client,
                n_tasks=len(todo) if embedded else None)
            t_engine = _time.perf_counter()
            with eng:
                stats["startup"] = _time.perf_counter() - t_engine
                n_workers = eng.n_workers
                ppt = int(points_per_task) if points_per_task else choose_points_per_task(len(todo), n_workers)
                if ppt < 1:
                    raise ParameterError(f"points_per_task must be >= 1, got {points_per_task!r}")
                stats.update(workers=n_workers, points_per_task=ppt,
                             warm_up=float(getattr(eng, "warm_up_seconds", 0.0) or 0.0))
                tasks = [[(int(i), resolved.point(int(i))) for i in todo[a:a + ppt]] for a in range(0, len(todo), ppt)]
                last_flush = _time.perf_counter()  # the first flush comes flush_seconds after the start
                for task, result, error in eng.run(resolved.params, resolved.settings, tasks):
                    indices = [i for i, _c in task]
                    if error is None:
                        for index, record in result:
                            table.put(index, record)
                        stats["computed"] += len(result)
                    else:
                        table.put_task_error(indices, error)
                        stats["task_errors"] += len(indices)
                    if bar is not None:
                        bar.update(len(indices))
                    if sweep_store is not None:
                        sweep_store.add(indices)
                        if _time.perf_counter() - last_flush >= flush_seconds:
                            sweep_store.flush()
                            last_flush = _time.perf_counter()
                    if callback is not None:
                        callback(int(table.done.sum()), resolved.n_points)
    finally:
        if bar is not None:
            bar.close()
        if sweep_store is not None:
            sweep_store.consolidate()
    stats["wall_time"] = _time.perf_counter() - t_start
    status = table.data["status"]
    stats["failed"] = int(np.sum(table.done & np.any((status != "ok") & (status != ""), axis=1)))
    ds = table.grid_dataset(resolved, attrs)
    return SweepResult(ds, stats=stats, store=None if sweep_store is None else sweep_store.path)


def _progress_bar(progress, total, initial):
    from tqdm import tqdm

    disable = None if progress is None else not progress
    return tqdm(total=total, initial=initial, unit="pt", desc="sweep", disable=disable, smoothing=0.1)


def _protected_inputs(params: Params, inputs) -> set:
    files = [Path(os.fspath(p)) for p in inputs if p]
    if params.source_file:
        files.append(Path(params.source_file))
    return {f.resolve() for f in files}


def check_output_folder(directory, inputs) -> None:
    """InputError if ``directory`` is the folder of one of the ``inputs`` (paths of input files): outputs
    never go next to an input file."""
    _check_not_in_input_folder(Path(os.fspath(directory)) / "sweep.png",
                               {Path(os.fspath(p)).resolve() for p in inputs if p})


def _check_not_in_input_folder(target: Path, protected: set) -> None:
    """Outputs never go next to an input file: not into the folder of the parameter or spec file."""
    folder = target.absolute().parent.resolve()
    for f in protected:
        if f.parent == folder:
            raise InputError(f"{target}: would write into {folder}, the folder of the input {f.name}; "
                             "choose an output folder of its own (e.g. --out sweep_out)")


def _dataset_attrs(resolved: ResolvedSweep, fingerprint: str) -> dict:
    from amb_validate import __version__

    attrs = {
        "schema": SCHEMA,
        "kind": "sweep",
        "spec": json.dumps(resolved.spec.to_dict(), sort_keys=True),
        "fingerprint": fingerprint,
        "params_file": resolved.params.source_file,
        "params_sha256": resolved.params.source_sha256,
        "base_options": json.dumps(dataclasses.asdict(resolved.params.options), sort_keys=True),
        "fixed": json.dumps({k: _plain(v) for k, v in resolved.fixed.items()}, sort_keys=True),
        "paper_window": list(resolved.settings.paper_window),
        "steady_window": list(resolved.settings.steady_window),
        "t_end": resolved.settings.t_end,
        "code_version": __version__,
        "dataset_layout": DATASET_LAYOUT,
    }
    if "rpm" in resolved.grid and len(resolved.grid["rpm"]) > 1:
        attrs["critical_speeds"] = json.dumps(_critical_speeds(resolved))
    return attrs


def _critical_speeds(resolved: ResolvedSweep) -> dict:
    """Closed-form rigid-body critical speeds of the base parameters (fixed changes applied) over the
    swept speed range; an error is recorded instead (e.g. a fixed change the model cannot take)."""
    from amb_validate.model.critical_speeds import critical_speeds

    rpm = np.asarray(resolved.grid["rpm"], dtype=float)
    fixed = {k: v for k, v in resolved.fixed.items() if k != "rpm"}
    try:
        p = resolved.params.replace(**fixed) if fixed else resolved.params
        return critical_speeds(p, float(rpm.min()), float(rpm.max()))
    except Exception as exc:  # noqa: BLE001  a marker on a plot must not stop the sweep
        return {"error": f"{type(exc).__name__}: {exc}"}


# ---------------------------------------------------------------------------------------------------
# Result
# ---------------------------------------------------------------------------------------------------


class SweepResult:
    """The metrics of a sweep over its dims (:data:`DATASET_LAYOUT`), with plotting and saving.

    Attributes
    ----------
    stats : dict  points, reused, computed, failed, task_errors, engine, workers, points_per_task,
        wall_time [s], warm_up [s] (empty for a result opened from a file)
    store : Path or None  the store it was written to
    """

    def __init__(self, dataset, *, stats: dict | None = None, store=None):
        self._ds = dataset
        self.stats = dict(stats or {})
        self.store = store

    def to_dataset(self):
        """The result Dataset (a copy)."""
        return self._ds.copy()

    @property
    def dims(self) -> dict:
        return {d: int(self._ds.sizes[d]) for d in self._ds["done"].dims}

    def save(self, path) -> Path:
        """Write the Dataset as netCDF atomically."""
        return write_netcdf_atomic(self._ds, path)

    def plot(self, **kwargs):
        """p-p and reduction against speed (see :func:`amb_validate.plot.sweep.plot_sweep`)."""
        from amb_validate.plot.sweep import plot_sweep

        return plot_sweep(self._ds, **kwargs)

    def summary(self, *, plane: str = "left", axis: str = "x") -> dict:
        """JSON-ready headline numbers: counts, and per sweep speed (if swept) the median and 5–95 %
        range over the other dims of p-p with/without blocks and the reduction, for one probe [m, -]."""
        ds = self._ds
        status = np.asarray(ds["status"].values).astype(str)
        done = np.asarray(ds["done"].values, dtype=bool)
        out = {
            "schema": SCHEMA + "/summary",
            "dims": self.dims,
            "points": int(done.size),
            "done": int(done.sum()),
            "failed": int(np.sum(np.any((status != "ok") & (status != ""), axis=-1) & done)),
            "probe": f"{plane}.{axis}",
            "stats": {k: v for k, v in self.stats.items()},
            "critical_speeds": json.loads(ds.attrs["critical_speeds"]) if "critical_speeds" in ds.attrs else None,
            "metrics": {},
        }
        sel = {"plane": plane, "axis": axis}
        for name in ("ptp_paper", "ptp_steady", "reduction_ptp_paper", "reduction_ptp_steady", "reduction_1x"):
            da = ds[name].sel(**sel)
            if "blocks" in da.dims:
                out["metrics"][name] = {b: _band_summary(da.sel(blocks=b)) for b in BLOCKS}
            else:
                out["metrics"][name] = _band_summary(da)
        if "rpm" in ds.dims:
            out["by_rpm"] = self._by_rpm(sel)
        return out

    def _by_rpm(self, sel) -> list:
        ds = self._ds
        rows = []
        for rpm in ds["rpm"].values:
            sub = ds.sel(rpm=rpm, **sel)
            row = {"rpm": float(rpm)}
            for name in ("ptp_paper", "ptp_steady"):
                for b in BLOCKS:
                    row[f"{name}_{b}_m"] = _median(sub[name].sel(blocks=b))
            for name in ("reduction_ptp_paper", "reduction_ptp_steady", "reduction_1x"):
                row[name] = _median(sub[name])
                lo, hi = _quantiles(sub[name])
                row[name + "_5"], row[name + "_95"] = lo, hi
            rows.append(row)
        return rows

    def write_outputs(self, directory, *, inputs=()) -> dict:
        """Write ``sweep.png`` (:meth:`plot`) and ``sweep.json`` (:meth:`summary`) atomically into
        ``directory`` (created if missing); never into the folder of an input file (``inputs``).
        Returns ``{name: Path}``."""
        from amb_validate._atomic import write_atomic
        from amb_validate.plot import figure_png
        from amb_validate.report.files import output_dir

        d = output_dir(directory)
        protected = {Path(os.fspath(p)).resolve() for p in inputs if p}
        _check_not_in_input_folder(d / "sweep.png", protected)
        return {"png": write_atomic(d / "sweep.png", figure_png(self.plot()), protected=protected),
                "json": write_atomic(d / "sweep.json", self.to_json(), protected=protected)}

    def to_json(self, **kw) -> str:
        return json.dumps(self.summary(**kw), indent=2, default=_plain)

    def __repr__(self) -> str:
        ds = self._ds
        dims = " × ".join(f"{d}[{n}]" for d, n in self.dims.items()) or "1 point"
        done = int(np.asarray(ds["done"].values).sum())
        red = ds["reduction_ptp_paper"].sel(plane="left", axis="x")
        med = _median(red)
        lo, hi = _quantiles(red)
        txt = f"{med:.1%} (5–95 %: {lo:.1%} … {hi:.1%})" if np.isfinite(med) else "n/a"
        failed = self.summary()["failed"]
        return (f"<SweepResult {dims}: {done}/{ds['done'].size} points done, {failed} failed; "
                f"left-x p-p reduction (paper window) median {txt}>")

    def _repr_html_(self) -> str:
        import html

        s = self.summary()
        rows = "".join(f"<tr><th style='text-align:left'>{html.escape(str(k))}</th><td>{html.escape(str(v))}</td></tr>"
                       for k, v in (("dims", s["dims"]), ("points done", f"{s['done']} / {s['points']}"),
                                    ("failed", s["failed"]), ("probe", s["probe"])))
        red = s["metrics"]["reduction_ptp_paper"]
        rows += (f"<tr><th style='text-align:left'>p-p reduction, paper window</th><td>median {red['median']:.1%}, "
                 f"5–95 % {red['q05']:.1%} … {red['q95']:.1%}</td></tr>") if red["median"] is not None else ""
        return f"<div><b>SweepResult</b><table>{rows}</table></div>"


def _finite(da) -> np.ndarray:
    v = np.asarray(da.values, dtype=float).ravel()
    return v[np.isfinite(v)]


def _median(da) -> float:
    v = _finite(da)
    return float(np.median(v)) if v.size else float("nan")


def _quantiles(da, q=(0.05, 0.95)) -> tuple[float, float]:
    v = _finite(da)
    if not v.size:
        return float("nan"), float("nan")
    lo, hi = np.quantile(v, q)
    return float(lo), float(hi)


def _band_summary(da) -> dict:
    v = _finite(da)
    if not v.size:
        return {"median": None, "q05": None, "q95": None, "n": 0}
    q05, med, q95 = np.quantile(v, (0.05, 0.5, 0.95))
    return {"median": float(med), "q05": float(q05), "q95": float(q95), "n": int(v.size)}


def open_sweep(path) -> SweepResult:
    """A stored sweep (the consolidated file of a store, or a saved result) as a :class:`SweepResult`."""
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{p}: is a directory, expected a sweep netCDF file")
    if not p.exists():
        raise InputError(f"{p}: sweep file not found")
    ds = SweepStore._open(p)
    if ds.attrs.get("schema") != SCHEMA:
        raise InputError(f"{p}: not a sweep result (schema {ds.attrs.get('schema')!r})")
    parts = p.with_name(p.name + ".parts")
    if parts.is_dir() and any(f.name.startswith("part-") for f in parts.iterdir()):
        warnings.warn(f"{p}: {parts.name} holds points not yet consolidated (an interrupted sweep); rerun "
                      "the sweep with the same store to resume and consolidate", stacklevel=2)
    return SweepResult(ds, store=p)


__all__ = [
    "SweepSpec",
    "Distribution",
    "uniform",
    "normal",
    "lognormal",
    "parse_distribution",
    "parse_values",
    "RunSettings",
    "ResolvedSweep",
    "evaluate_point",
    "run_sweep",
    "choose_points_per_task",
    "check_output_folder",
    "SweepStore",
    "SweepResult",
    "open_sweep",
    "RUN_METRICS",
    "REDUCTIONS",
    "DATASET_LAYOUT",
]
