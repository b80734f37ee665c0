"""The reproduction check: scenario files, their ensembles, the verdict and the guard.

A scenario file (``amb_validate/study/scenarios/*.toml``, or any path) names a reading of the paper, a start
state, the window, the ensemble (its design, the members the check runs and the seed) and what the check
*guards*: the study's finding, so that a later change of the code cannot move it unseen.  Two kinds:

* a **band** (``[band] reduction``): the check's median reduction at the converged tolerance must stay in
  it.  The band comes from the study (``docs/make_reproduction.py``), never from the paper.
* a **mechanism** (``[loose]`` and ``[guard]``, scenario ``paper_numerics``): the paper's 30–35 % appears
  only as integration error of a loose variable-step integrator (docs/reproduction.md, section 3).  The
  check runs the ensemble at the converged tolerance and at the loose setting and asserts the mechanism:
  the no-block p-p at the loose setting grows by more than ``min_growth_without`` over its converged
  value, and the converged reduction stays below ``max_converged_reduction``.  The loose-tolerance
  reduction is reported as information only and never banded: a better stepper would change it without
  any change in the science.

Two answers are kept apart.  ``guard_passed`` — every guarded finding still holds — is the exit code.
``paper_claim_reproduced`` — some scenario at converged tolerance has its median in 30–35 % and at least
80 % of its members in 25–40 % (issue 7, step 5) — is the verdict on the paper, printed first, with the
settings under which 30–35 % does appear (``integration_artefact``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from amb_validate.errors import InputError, ParameterError
from amb_validate.model.params import Params, load_params
from amb_validate.study.ensemble import EnsembleDesign, EnsembleResult, run_ensemble
from amb_validate.study.readings import START_STATES, apply_block_model, reading

#: the paper's claims, quoted (Section 4: simulated, Section 5: measured)
PAPER_SIMULATED = 0.35
PAPER_MEASURED = 0.30
#: the reproduction criterion of issue 7, step 5
REPRODUCED_MEDIAN = (0.30, 0.35)
REPRODUCED_MEMBERS = (0.25, 0.40)
REPRODUCED_FRACTION = 0.80


def scenario_dir() -> Path:
    """Folder of the bundled scenario files (package data, so that an installed wheel has them)."""
    return Path(__file__).resolve().parent / "scenarios"


@dataclass(frozen=True)
class Scenario:
    """One scenario file, in SI units.

    Attributes
    ----------
    name, title : str;  reading : str (``study.readings``);  start : str (``centred``/``lifted``)
    start_reason : str  which start state "after AMB works" means here, and why
    window : (t0, t1) [s];  rpm : shaft speed [r/min]
    design : EnsembleDesign (reading, start, geometry, placement, size, seed)
    check_members : int  how many members (a prefix of the design) the check runs by default
    rtol, atol : solver tolerances of the converged run [-, m] (the project's scaled tolerances)
    band : (low, high) or None  accepted median reduction of the check's members [-] (band scenarios)
    band_source : str  how the band was derived from the study
    loose : LooseSetting or None  the loose integration a mechanism scenario guards
    touchdown : bool  False: the paper's equations past the touchdown clearance (runs are not stopped)
    block_model : str or None  the block model the scenario is about ("hertz": the paper's); None: the
        simulator's default
    finding : str  the study's one-line explanation of the result
    study : dict  figures the study recorded (full-ensemble median, convergence shift, ...)
    path : str  the file
    """

    name: str
    title: str
    reading: str
    start: str
    start_reason: str
    window: tuple
    rpm: float
    design: EnsembleDesign
    check_members: int
    rtol: float
    atol: float
    band: tuple | None
    band_source: str
    finding: str
    study: dict = field(default_factory=dict)
    path: str = ""
    loose: "LooseSetting | None" = None
    touchdown: bool = True
    block_model: str | None = None

    @property
    def kind(self) -> str:
        return "mechanism" if self.loose is not None else "band"


@dataclass(frozen=True)
class LooseSetting:
    """The loose integration of a mechanism scenario and the two figures it asserts.

    solver, tolerance_scaling, rtol, atol : as in :func:`amb_validate.sim.simulate`
    min_growth_without : the median p-p without blocks at this setting over its converged value must exceed it
    max_converged_reduction : the converged median reduction must stay below it [-]
    """

    solver: str
    tolerance_scaling: str
    rtol: float
    atol: float
    min_growth_without: float
    max_converged_reduction: float

    def describe(self) -> str:
        name = {"rkf45": "RKF45 (4th-order solution advanced)", "dopri5": "DOPRI5"}.get(self.solver, self.solver)
        norm = {"ode45": "one rtol/atol in SI units, max norm", "uniform": "one rtol/atol in SI units, RMS norm",
                "scaled": "the project's scaled tolerances"}[self.tolerance_scaling]
        return f"{name}, rtol {self.rtol:g}, atol {self.atol:g} ({norm})"


def _need(table: dict, key: str, where: str, path: Path, kind=None):
    if key not in table:
        raise ParameterError(f"{path}: [{where}] needs '{key}'")
    value = table[key]
    if kind is not None and (not isinstance(value, kind) or isinstance(value, bool)):
        raise ParameterError(f"{path}: {where}.{key} = {value!r} has the wrong type")
    return value


def load_scenario(path) -> Scenario:
    """Read one scenario file (one clear ParameterError naming the file and the key on bad input)."""
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{p}: is a directory, expected a scenario TOML file")
    if not p.exists():
        raise InputError(f"{p}: scenario file not found (bundled scenarios: {', '.join(bundled_names())})")
    from amb_validate.study.ensemble import LHS_ASSUMPTIONS, LIFTED_ASSUMPTIONS
    from amb_validate.units import read_toml
    from amb_validate.validation import check_scenario_doc

    doc, _ = read_toml(p, what="scenario TOML file")
    check_scenario_doc(doc, p, known_assumptions=LHS_ASSUMPTIONS + LIFTED_ASSUMPTIONS)
    sc, en, band = doc.get("scenario", {}), doc.get("ensemble", {}), doc.get("band", {})
    name = _need(sc, "name", "scenario", p, str)
    try:
        rd = reading(_need(sc, "reading", "scenario", p, str)).name
    except ParameterError as exc:
        if str(p) in str(exc):
            raise
        raise ParameterError(f"{p}: scenario.{exc}") from None
    start = _need(sc, "start", "scenario", p, str)
    if start not in START_STATES:
        raise ParameterError(f"{p}: scenario.start = {start!r}; choose from {', '.join(START_STATES)}")
    window = _need(sc, "window", "scenario", p, list)
    if len(window) != 2 or not all(isinstance(v, (int, float)) for v in window) or not 0 <= window[0] < window[1]:
        raise ParameterError(f"{p}: scenario.window must be [t0, t1] with 0 <= t0 < t1 [s], got {window!r}")
    rpm = float(_need(sc, "rpm", "scenario", p, (int, float)))
    if not (math.isfinite(rpm) and rpm > 0):
        raise ParameterError(f"{p}: scenario.rpm must be positive, got {rpm!r}")
    from amb_validate.model.params import check_rpm

    check_rpm(None, rpm, f"{p}: scenario.rpm =")  # the range of shaft speeds: bad input, not a failed guard
    try:
        design = EnsembleDesign(rd, start, _need(en, "geometry", "ensemble", p, str),
                                _need(en, "placement", "ensemble", p, str), int(_need(en, "size", "ensemble", p, int)),
                                int(_need(en, "seed", "ensemble", p, int)))
    except ParameterError as exc:
        if str(p) in str(exc):
            raise
        raise ParameterError(f"{p}: [ensemble]: {exc}") from None
    check = int(_need(en, "check_members", "ensemble", p, int))
    if not 1 <= check <= design.size:
        raise ParameterError(f"{p}: ensemble.check_members must lie in 1..{design.size}, got {check}")
    loose = _load_loose(doc, p)
    if loose is None:
        bounds = _need(band, "reduction", "band", p, list)
        if (len(bounds) != 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in bounds)
                or not all(math.isfinite(v) for v in bounds) or not bounds[0] < bounds[1]):
            raise ParameterError(f"{p}: band.reduction must be [low, high] with low < high, got {bounds!r}")
        band_t = (float(bounds[0]), float(bounds[1]))
    elif band:
        raise ParameterError(f"{p}: a mechanism scenario ([loose]) has no [band]: its loose-tolerance "
                             "reduction is information, never banded")
    else:
        band_t = None
    touchdown = sc.get("touchdown", True)
    if not isinstance(touchdown, bool):
        raise ParameterError(f"{p}: scenario.touchdown must be true or false, got {touchdown!r}")
    block_model = sc.get("block_model")
    if block_model is not None and not isinstance(block_model, str):
        raise ParameterError(f"{p}: scenario.block_model must be a name, got {block_model!r}")
    return Scenario(name=name, title=str(sc.get("title", name)), reading=rd, start=start,
                    start_reason=str(sc.get("start_reason", "")), window=(float(window[0]), float(window[1])),
                    rpm=rpm, design=design, check_members=check, rtol=float(en.get("rtol", 1e-6)),
                    atol=float(en.get("atol", 1e-10)), band=band_t,
                    band_source=str(band.get("source", "")), finding=str(doc.get("finding", {}).get("text", "")),
                    study=dict(doc.get("study", {})), path=str(p), loose=loose, touchdown=touchdown,
                    block_model=block_model)


def _load_loose(doc: dict, p: Path) -> LooseSetting | None:
    """The [loose] and [guard] tables of a mechanism scenario (both or neither)."""
    from amb_validate.sim.simulate import check_tolerances, solver_settings

    loose, guard = doc.get("loose"), doc.get("guard")
    if loose is None and guard is None:
        return None
    if loose is None or guard is None:
        raise ParameterError(f"{p}: a mechanism scenario needs both [loose] and [guard]")
    solver = _need(loose, "solver", "loose", p, str)
    scaling = str(loose.get("tolerance_scaling", "scaled"))
    rtol = float(_need(loose, "rtol", "loose", p, (int, float)))
    atol = float(_need(loose, "atol", "loose", p, (int, float)))
    growth = float(_need(guard, "min_growth_without", "guard", p, (int, float)))
    conv = float(_need(guard, "max_converged_reduction", "guard", p, (int, float)))
    try:
        settings = solver_settings(solver, tolerance_scaling=scaling)
        check_tolerances(rtol, atol)
    except ParameterError as exc:
        raise ParameterError(f"{p}: [loose]: {exc}") from None
    if settings.method == "rk4":
        raise ParameterError(f"{p}: [loose] needs a variable-step solver (dopri5, rkf45)")
    if not (math.isfinite(growth) and growth > 1.0):
        raise ParameterError(f"{p}: guard.min_growth_without must be a factor > 1, got {growth!r}")
    if not (math.isfinite(conv) and 0.0 < conv < 1.0):
        raise ParameterError(f"{p}: guard.max_converged_reduction must lie in (0, 1), got {conv!r}")
    return LooseSetting(solver, scaling, rtol, atol, growth, conv)


def bundled_names() -> list[str]:
    d = scenario_dir()
    return sorted(f.stem for f in d.glob("*.toml")) if d.is_dir() else []


def resolve_scenarios(names=None) -> list[Scenario]:
    """Scenario files by bundled name or path; all bundled ones when ``names`` is empty."""
    if not names:
        names = bundled_names()
        if not names:
            raise InputError(f"{scenario_dir()}: no scenario files found")
    out = []
    for n in names:
        p = Path(n)
        if p.suffix != ".toml" and not p.exists():
            p = scenario_dir() / f"{n}.toml"
        out.append(load_scenario(p))
    return out


@dataclass
class ScenarioResult:
    """What ``reproduce`` found for one scenario: the converged ensemble (and, for a mechanism scenario,
    the same members at the loose setting), the figures, the verdict on the paper and the guard."""

    scenario: Scenario
    ensemble: EnsembleResult
    members: int
    loose: EnsembleResult | None = None

    def _window_key(self) -> str:
        return "check"  # run_scenario's only window: the scenario's

    @property
    def reductions(self) -> np.ndarray:
        """Reduction 1 − with/without of every member at the converged tolerance [-]."""
        return self.ensemble.reduction(self._window_key())

    @property
    def median_reduction(self) -> float:
        return float(np.median(self.reductions))

    @property
    def ptp_with(self) -> np.ndarray:
        return self.ensemble.ptp_with[self._window_key()]

    @property
    def ptp_without(self) -> np.ndarray:
        return self.ensemble.ptp_without[self._window_key()]

    # -- the loose setting of a mechanism scenario (information and the growth of the no-block run)
    @property
    def loose_reductions(self) -> np.ndarray | None:
        return None if self.loose is None else self.loose.reduction(self._window_key())

    @property
    def growth_without(self) -> np.ndarray | None:
        """p-p without blocks at the loose setting over its converged value, per member [-]."""
        if self.loose is None:
            return None
        return self.loose.ptp_without[self._window_key()] / self.ptp_without

    @property
    def in_band(self) -> bool | None:
        if self.scenario.band is None:
            return None
        lo, hi = self.scenario.band
        return bool(lo <= self.median_reduction <= hi)

    @property
    def guard_checks(self) -> list[dict]:
        """What this scenario guards, each ``{"name", "value", "limit", "passed", "text"}``."""
        if self.scenario.loose is None:
            lo, hi = self.scenario.band
            return [{"name": "median reduction in band", "value": self.median_reduction, "limit": [lo, hi],
                     "passed": bool(self.in_band),
                     "text": f"converged median reduction {100 * self.median_reduction:+.2f} % in "
                             f"[{100 * lo:+.2f}, {100 * hi:+.2f}] %"}]
        ls = self.scenario.loose
        g = float(np.median(self.growth_without))
        return [
            {"name": "no-block p-p growth at the loose setting", "value": g, "limit": ls.min_growth_without,
             "passed": bool(g > ls.min_growth_without),
             "text": f"p-p without blocks at the loose setting / converged = {g:.2f} (median; must exceed "
                     f"{ls.min_growth_without:g})"},
            {"name": "converged reduction", "value": self.median_reduction, "limit": ls.max_converged_reduction,
             "passed": bool(self.median_reduction < ls.max_converged_reduction),
             "text": f"converged median reduction {100 * self.median_reduction:+.2f} % (must stay below "
                     f"{100 * ls.max_converged_reduction:g} %)"},
        ]

    @property
    def guard_passed(self) -> bool:
        return all(c["passed"] for c in self.guard_checks)

    @property
    def fraction_in_paper_range(self) -> float:
        return _fraction_in(self.reductions)

    @property
    def reproduced(self) -> bool:
        """The paper's claim at the converged tolerance (issue 7, step 5)."""
        lo, hi = REPRODUCED_MEDIAN
        return bool(lo <= self.median_reduction <= hi and self.fraction_in_paper_range >= REPRODUCED_FRACTION)

    def verdict(self) -> str:
        if self.reproduced:
            return "REPRODUCED: median in 30-35 % and at least 80 % of members in 25-40 %"
        return "NOT REPRODUCED: " + (self.scenario.finding or "the median reduction is outside 30-35 %")

    def artefact(self) -> dict | None:
        """The loose-tolerance figures of a mechanism scenario (information only, never banded)."""
        if self.loose is None:
            return None
        ls = self.scenario.loose
        r = self.loose_reductions
        return {"scenario": self.scenario.name, "reading": self.scenario.reading, "start": self.scenario.start,
                "solver": ls.solver, "tolerance_scaling": ls.tolerance_scaling, "rtol": ls.rtol, "atol": ls.atol,
                "setting": ls.describe(), "members": int(self.members), "reduction": _stats(r),
                "fraction_members_25_40": _fraction_in(r),
                "ptp_without_m": _stats(self.loose.ptp_without[self._window_key()]),
                "ptp_with_m": _stats(self.loose.ptp_with[self._window_key()]),
                "growth_without_median": float(np.median(self.growth_without)),
                "converged_reduction_median": self.median_reduction,
                "note": "information only, not banded: the 30-35 % comes from the no-block run's numerical "
                        "growth at this loose setting, and a better stepper would change it"}

    def summary(self) -> dict:
        r = self.reductions
        return {
            "scenario": self.scenario.name, "kind": self.scenario.kind, "file": self.scenario.path,
            "title": self.scenario.title,
            "reading": self.scenario.reading, "reading_description": reading(self.scenario.reading).describe(),
            "start": self.scenario.start, "window_s": list(self.scenario.window), "rpm": self.scenario.rpm,
            "members": int(self.members), "design_size": self.scenario.design.size,
            "geometry": self.scenario.design.geometry, "placement": self.scenario.design.placement,
            "rtol": self.scenario.rtol, "atol": self.scenario.atol, "touchdown_stop": self.scenario.touchdown,
            "ptp_without_m": _stats(self.ptp_without), "ptp_with_m": _stats(self.ptp_with),
            "reduction": _stats(r), "fraction_members_25_40": self.fraction_in_paper_range,
            "impacts_median": float(np.median(self.ensemble.impacts)),
            "paper_simulated": PAPER_SIMULATED, "paper_measured": PAPER_MEASURED,
            "reproduced": self.reproduced, "verdict": self.verdict(),
            "guard_passed": self.guard_passed, "guard": self.guard_checks,
            "band": None if self.scenario.band is None else list(self.scenario.band), "in_band": self.in_band,
            "band_source": self.scenario.band_source, "loose_setting": self.artefact(),
            "study": self.scenario.study,
            "wall_time_s": self.ensemble.wall_time + (self.loose.wall_time if self.loose is not None else 0.0),
        }

    def to_dataset(self):
        ds = self.ensemble.to_dataset()
        if self.loose is not None:
            key = self._window_key()
            ds["ptp_with_loose"] = ("member", self.loose.ptp_with[key], {"units": "m"})
            ds["ptp_without_loose"] = ("member", self.loose.ptp_without[key], {"units": "m"})
            ds["reduction_loose"] = ("member", self.loose_reductions, {"units": "1",
                                     "setting": self.scenario.loose.describe()})
        ds.attrs["scenario"] = json.dumps(self.summary(), default=float)
        return ds

    def text(self) -> str:
        s = self.summary()
        um = 1e6
        w = self.scenario.window
        pw, pn, r = s["ptp_with_m"], s["ptp_without_m"], s["reduction"]
        conv = f"rtol {s['rtol']:g}, atol {s['atol']:g} m" + ("" if self.scenario.touchdown else
                                                            ", not stopped at the touchdown clearance")
        lines = [
            f"{self.scenario.name} -- {self.scenario.title} ({self.scenario.path})",
            f"  reading    {s['reading']}: {s['reading_description']}",
            f"  start      {s['start']}; window {w[0]:g}-{w[1]:g} s; {s['rpm']:g} r/min",
            f"  ensemble   {s['members']} of {s['design_size']} members ({_design_words(self.scenario.design)}), "
            f"{conv}",
            f"  p-p left x without blocks  {pn['median'] * um:8.3f} µm median ({pn['min'] * um:.3f} .. {pn['max'] * um:.3f})",
            f"  p-p left x with blocks     {pw['median'] * um:8.3f} µm median ({pw['min'] * um:.3f} .. {pw['max'] * um:.3f}), "
            f"impacts {s['impacts_median']:.0f} (median)",
            f"  reduction  {100 * r['median']:+.2f} % median (5-95 %: {100 * r['p05']:+.2f} .. {100 * r['p95']:+.2f} %); "
            f"members in 25-40 %: {100 * s['fraction_members_25_40']:.0f} %",
            f"  paper      {100 * PAPER_SIMULATED:.0f} % simulated, {100 * PAPER_MEASURED:.0f} % measured",
            f"  verdict    {s['verdict']}",
        ]
        a = s["loose_setting"]
        if a is not None:
            lr = a["reduction"]
            lines += [
                f"  loose      {a['setting']} (information only, not banded):",
                f"             p-p without blocks {a['ptp_without_m']['median'] * um:.3f} µm median, "
                f"reduction {100 * lr['median']:+.2f} % median (5-95 %: {100 * lr['p05']:+.2f} .. "
                f"{100 * lr['p95']:+.2f} %); members in 25-40 %: {100 * a['fraction_members_25_40']:.0f} %",
            ]
        for c in s["guard"]:
            lines.append(f"  guard      {c['text']}: " + ("holds" if c["passed"] else "FAILED: the finding has moved"))
        return "\n".join(lines)

    def __repr__(self) -> str:
        return (f"<ScenarioResult {self.scenario.name}: reduction {100 * self.median_reduction:+.2f} % median of "
                f"{self.members}, {'reproduced' if self.reproduced else 'not reproduced'}, "
                f"guard {'holds' if self.guard_passed else 'FAILED'}>")


def _design_words(design: EnsembleDesign) -> str:
    geometry = ("Latin hypercube of the unprinted assumptions" if design.geometry == "lhs"
                else "nominal assumptions")
    placement = "random block placements" if design.placement == "random" else "blocks pinned to the wall"
    return f"{geometry}, {placement}"


def _stats(values) -> dict:
    v = np.asarray(values, dtype=float)
    return {"median": float(np.median(v)), "p05": float(np.percentile(v, 5)), "p95": float(np.percentile(v, 95)),
            "min": float(v.min()), "max": float(v.max())}


def _fraction_in(reductions) -> float:
    lo, hi = REPRODUCED_MEMBERS
    r = np.asarray(reductions, dtype=float)
    return float(np.mean((r >= lo) & (r <= hi)))


def run_scenario(scenario: Scenario, params: Params | None = None, *, members: int | None = None,
                 rtol: float | None = None, atol: float | None = None) -> ScenarioResult:
    """Run the first ``members`` members (default ``scenario.check_members``) of a scenario's ensemble,
    at the converged tolerance and, for a mechanism scenario, at its loose setting too."""
    params = load_params() if params is None else params
    if scenario.block_model is not None:
        try:
            params = apply_block_model(params, scenario.block_model)
        except ParameterError as exc:
            raise ParameterError(f"{scenario.path}: scenario.{exc}") from None
    n = scenario.check_members if members is None else int(members)
    if not 1 <= n <= scenario.design.size:
        raise ParameterError(f"{scenario.path}: members must lie in 1..{scenario.design.size}, got {n}")
    kw = dict(members=range(n), rpm=scenario.rpm, windows={"check": scenario.window}, touchdown=scenario.touchdown)
    res = run_ensemble(params, scenario.design, rtol=scenario.rtol if rtol is None else rtol,
                       atol=scenario.atol if atol is None else atol, **kw)
    loose = None
    if scenario.loose is not None:
        ls = scenario.loose
        loose = run_ensemble(params, scenario.design, rtol=ls.rtol, atol=ls.atol, solver=ls.solver,
                             tolerance_scaling=ls.tolerance_scaling, **kw)
    return ScenarioResult(scenario=scenario, ensemble=res, members=n, loose=loose)


@dataclass
class Reproduction:
    """The results of several scenarios.

    ``guard_passed``: every scenario's guarded finding holds (the exit code of ``amb-validate reproduce``).
    ``paper_claim_reproduced``: some scenario reproduces the paper's 30–35 % at converged tolerance.
    ``integration_artefact``: where 30–35 % does appear (the loose settings of the mechanism scenarios).
    """

    results: list
    provenance: dict = field(default_factory=dict)

    @property
    def guard_passed(self) -> bool:
        return all(r.guard_passed for r in self.results)

    @property
    def reproduced(self) -> list[str]:
        return [r.scenario.name for r in self.results if r.reproduced]

    @property
    def paper_claim_reproduced(self) -> bool:
        return bool(self.reproduced)

    @property
    def integration_artefact(self) -> list[dict]:
        return [a for a in (r.artefact() for r in self.results) if a is not None]

    def verdict(self) -> str:
        """One line for a CI log: the verdict on the paper's claim, then whether the guard held."""
        if self.paper_claim_reproduced:
            claim = "VERDICT: the paper's 30-35 % reduction IS reproduced at converged tolerance by " + \
                ", ".join(self.reproduced)
        else:
            claim = "VERDICT: the paper's 30-35 % reduction is NOT reproduced by the model at converged tolerance"
            art = self.integration_artefact
            if art:
                a = art[0]
                claim += (f"; it appears only as integration error ({a['scenario']}: {a['setting']}: "
                          f"{100 * a['reduction']['median']:+.1f} % median, from the no-block run's numerical growth)")
        guard = ("guard passed: the study's findings still hold (exit 0)" if self.guard_passed else
                 "GUARD FAILED: " + ", ".join(r.scenario.name for r in self.results if not r.guard_passed)
                 + " moved away from the study's finding (exit 1)")
        return f"{claim}. {guard}."

    def header(self) -> str:
        return ("The paper's claim (Zhu & Zhang, Sections 4-5): assault blocks reduce the peak-to-peak of the "
                "left journal's x by about 35 % (simulated, 0-0.1 s after the AMB works) and 30 % (measured) "
                "at 12 000 r/min. What the reference model gives:")

    def text(self) -> str:
        parts = [self.verdict(), "", self.header(), ""]
        for r in self.results:
            parts += [r.text(), ""]
        names = self.reproduced
        parts.append("Reproduced under: " + (", ".join(names) if names else "no scenario") +
                     ". Study and evidence: docs/reproduction.md")
        parts.append("Guard: " + ("every scenario's finding holds" if self.guard_passed else
                                  "a scenario's finding FAILED (exit 1)"))
        return "\n".join(parts)

    def to_dict(self) -> dict:
        return {"verdict": self.verdict(), "paper_claim_reproduced": self.paper_claim_reproduced,
                "guard_passed": self.guard_passed, "integration_artefact": self.integration_artefact,
                "reproduced_under": self.reproduced,
                "paper": {"simulated": PAPER_SIMULATED, "measured": PAPER_MEASURED},
                "scenarios": [r.summary() for r in self.results], "provenance": self.provenance}

    def to_json(self, indent: int = 1) -> str:
        return json.dumps(self.to_dict(), indent=indent, default=float)

    def to_dataset(self):
        """One Dataset per scenario would lose nothing; here they are merged along ``scenario``."""
        import xarray as xr

        parts = []
        for r in self.results:
            full = r.to_dataset()
            ds = full.drop_vars([v for v in full.data_vars if v.startswith("assumed_")])
            parts.append(ds.expand_dims(scenario=[r.scenario.name]))
        out = xr.concat(parts, dim="scenario", join="outer", combine_attrs="drop")
        out.attrs["reproduction"] = self.to_json(indent=None)
        return out

    def __repr__(self) -> str:
        inner = ", ".join(f"{r.scenario.name} {100 * r.median_reduction:+.1f} %" for r in self.results)
        return (f"<Reproduction {inner}; paper claim {'reproduced' if self.paper_claim_reproduced else 'not reproduced'}"
                f", guard {'passed' if self.guard_passed else 'FAILED'}>")

    def _repr_html_(self) -> str:
        from html import escape

        rows = "".join(
            f"<tr><td>{escape(r.scenario.name)}</td><td>{escape(r.scenario.reading)}</td>"
            f"<td>{escape(r.scenario.start)}</td><td>{r.members}</td>"
            f"<td>{100 * r.median_reduction:+.2f} %</td><td>{escape(r.verdict())}</td>"
            f"<td>{'holds' if r.guard_passed else 'FAILED'}</td></tr>" for r in self.results)
        return (f"<p><b>{escape(self.verdict())}</b></p>"
                "<table><thead><tr><th>scenario</th><th>reading</th><th>start</th><th>members</th>"
                "<th>converged median reduction</th><th>verdict (paper: 35 % sim., 30 % meas.)</th><th>guard</th></tr>"
                f"</thead><tbody>{rows}</tbody></table>")


def reproduce(names=None, *, params: Params | None = None, members: int | None = None, full: bool = False,
              progress: bool | None = False) -> Reproduction:
    """Run the reproduction check on scenario files (names of bundled ones, or paths; default all).

    Parameters
    ----------
    members : int, optional  members per scenario (default each file's ``check_members``)
    full : bool  run every member of each design (the study's whole ensemble)
    progress : bool or None  tqdm bar of the scenarios on stderr: True always, False never, None when
        stderr is a terminal (the command's choice: no bar in logs, pipes and test output)
    """
    from tqdm import tqdm

    scenarios = resolve_scenarios(names)
    params = load_params() if params is None else params
    results = []
    for sc in tqdm(scenarios, desc="reproduce", unit="scenario", disable=None if progress is None else not progress, leave=False):
        n = sc.design.size if full else members
        results.append(run_scenario(sc, params, members=n))
    return Reproduction(results=results)
