"""What a sweep is: :class:`SweepSpec` (grid, seeded random draws, fixed changes, options), the distributions, value parsing and coercion to the parameters' field types, and the resolved list of points (:class:`ResolvedSweep`, :class:`RunSettings`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from amb_validate.errors import DataQualityWarning, InputError, ParameterError, UnstableModelError
from amb_validate.limits import check_seed, check_size
from amb_validate.model.params import check_rpm, load_params, Params
from amb_validate.units import read_toml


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
    check_size("grid_values", n, f"grid {text!r}")  # before np.linspace allocates them
    return [float(v) for v in np.linspace(a, b, int(n))]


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
    params_file : str, optional  parameter TOML (default the bundled ``amb_validate/model/paper.toml``)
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
        check_seed(int(self.seed), f"seed {self.seed}")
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
        p = Path(path)
        if not p.exists() and not p.is_dir():
            raise InputError(f"{p}: sweep spec file not found")
        doc, _ = read_toml(p, error=InputError, what="sweep spec TOML file")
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
        """Check every name and value against the parameters and build the point list (every value
        through the validators ``simulate`` uses: :func:`check_points`)."""
        check_size("sweep_points", self.n_points, f"a sweep of {' x '.join(map(str, self.shape))} points")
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
        resolved = ResolvedSweep(spec=self, params=params, fixed=fixed, grid=grid, draws=self.draws(),
                                 settings=settings)
        check_points(resolved)
        return resolved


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


#: up to this many points every combination is checked up front (above: each value on its own)
_FULL_CHECK_POINTS = 5000


def check_points(resolved: "ResolvedSweep") -> None:
    """Refuse, before anything runs, a sweep whose settings or values ``simulate`` would refuse.

    The run settings go through simulate's own validators (``check_tolerances``, ``sample_times``); every
    speed and parameter value through the one parameter validator (:func:`amb_validate.model.params.check_params`,
    via ``Params.replace``; a speed as ``speed``, whose range is the parameter file's ``text.speed``):
    every point when there are at most 5000, else every value of every variable on its own (and every
    draw).  Grid speeds at which the linearised loop is unstable (``check_stability``, as ``simulate``
    refuses them) are not input errors: those points fail, and a warning says so now.
    """
    from amb_validate.sim.simulate import check_stability, check_tolerances, sample_times

    s = resolved.settings
    check_tolerances(s.rtol, s.atol)
    sample_times(s.t_end, s.sample_rate)
    base = resolved.params

    def checked(changes: dict, where: str) -> None:
        changes = dict(changes)
        rpm = changes.pop("rpm", None)
        try:
            if rpm is not None:
                check_rpm(base, rpm, "rpm =")
            base.replace(**changes)
        except ParameterError as exc:
            raise ParameterError(f"{where}: {exc}") from None

    if resolved.n_points <= _FULL_CHECK_POINTS:
        for i in range(resolved.n_points):
            changes = resolved.point(i)
            checked(changes, f"sweep point {i} ({', '.join(f'{k}={v:g}' if isinstance(v, float) else f'{k}={v}' for k, v in changes.items())})")
    else:
        for name, value in resolved.fixed.items():
            checked({name: value}, f"sweep fixed value {name}")
        for name, values in resolved.grid.items():
            for value in values:
                checked({name: value}, f"sweep grid {name}")
        for name, values in resolved.draws.items():
            for value in values:
                checked({name: float(value)}, f"sweep draw of {name}")
    speeds = list(resolved.grid.get("rpm", ())) or [resolved.fixed.get("rpm", base.speed * 60.0 / (2.0 * math.pi))]
    unstable = []
    for rpm in speeds:
        try:
            check_stability(base, rpm * 2.0 * math.pi / 60.0)
        except UnstableModelError:
            unstable.append(rpm)
    if unstable:
        warnings.warn(f"the closed loop (amb_force_law = {base.options.amb_force_law}) is unstable at "
                      f"{len(unstable)} of the sweep's speeds ({', '.join(f'{v:g}' for v in unstable[:5])}"
                      f"{', ...' if len(unstable) > 5 else ''} r/min): those points will fail", DataQualityWarning,
                      stacklevel=3)
