"""The reproduction check: scenario files, their ensembles, the verdict and the regression band.

A scenario file (``amb_validate/study/scenarios/*.toml``, or any path) names a reading of the paper, a start state, the window,
the ensemble (its design, the members the check runs and the seed) and the *band* inside which the
check's median reduction must stay.  The band comes from the study (``docs/make_reproduction.py``),
never from the paper: it guards the study's finding, so that a later change of the code cannot move it
unseen.  Whether the paper's 30–35 % is reproduced is a separate verdict, printed beside it:
**reproduced** when the median reduction lies in 30–35 % and at least 80 % of the members in 25–40 %
(issue 7, step 5), **not reproduced** otherwise, with the study's one-line reason.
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
from amb_validate.study.readings import START_STATES, reading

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
    rtol, atol : solver tolerances [-, m]
    band : (low, high)  accepted median reduction of the check's members [-]
    band_source : str  how the band was derived from the study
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
    band: tuple
    band_source: str
    finding: str
    study: dict = field(default_factory=dict)
    path: str = ""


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
    lo, hi = _need(band, "reduction", "band", p, list)
    if not lo < hi:
        raise ParameterError(f"{p}: band.reduction must be [low, high] with low < high")
    return Scenario(name=name, title=str(sc.get("title", name)), reading=rd, start=start,
                    start_reason=str(sc.get("start_reason", "")), window=(float(window[0]), float(window[1])),
                    rpm=rpm, design=design, check_members=check, rtol=float(en.get("rtol", 1e-6)),
                    atol=float(en.get("atol", 1e-10)), band=(float(lo), float(hi)),
                    band_source=str(band.get("source", "")), finding=str(doc.get("finding", {}).get("text", "")),
                    study=dict(doc.get("study", {})), path=str(p))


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
    """What ``reproduce`` found for one scenario: the ensemble, its figures, the verdict and the band."""

    scenario: Scenario
    ensemble: EnsembleResult
    members: int

    def _window_key(self) -> str:
        return "check"  # run_scenario's only window: the scenario's

    @property
    def reductions(self) -> np.ndarray:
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

    @property
    def in_band(self) -> bool:
        lo, hi = self.scenario.band
        return bool(lo <= self.median_reduction <= hi)

    @property
    def fraction_in_paper_range(self) -> float:
        lo, hi = REPRODUCED_MEMBERS
        r = self.reductions
        return float(np.mean((r >= lo) & (r <= hi)))

    @property
    def reproduced(self) -> bool:
        lo, hi = REPRODUCED_MEDIAN
        return bool(lo <= self.median_reduction <= hi and self.fraction_in_paper_range >= REPRODUCED_FRACTION)

    def verdict(self) -> str:
        if self.reproduced:
            return "REPRODUCED: median in 30-35 % and at least 80 % of members in 25-40 %"
        return "NOT REPRODUCED: " + (self.scenario.finding or "the median reduction is outside 30-35 %")

    def summary(self) -> dict:
        r = self.reductions
        return {
            "scenario": self.scenario.name, "file": self.scenario.path, "title": self.scenario.title,
            "reading": self.scenario.reading, "reading_description": reading(self.scenario.reading).describe(),
            "start": self.scenario.start, "window_s": list(self.scenario.window), "rpm": self.scenario.rpm,
            "members": int(self.members), "design_size": self.scenario.design.size,
            "geometry": self.scenario.design.geometry, "placement": self.scenario.design.placement,
            "rtol": self.scenario.rtol, "atol": self.scenario.atol,
            "ptp_without_m": _stats(self.ptp_without), "ptp_with_m": _stats(self.ptp_with),
            "reduction": _stats(r), "fraction_members_25_40": self.fraction_in_paper_range,
            "impacts_median": float(np.median(self.ensemble.impacts)),
            "paper_simulated": PAPER_SIMULATED, "paper_measured": PAPER_MEASURED,
            "reproduced": self.reproduced, "verdict": self.verdict(),
            "band": list(self.scenario.band), "in_band": self.in_band, "band_source": self.scenario.band_source,
            "study": self.scenario.study, "wall_time_s": self.ensemble.wall_time,
        }

    def to_dataset(self):
        ds = self.ensemble.to_dataset()
        ds.attrs["scenario"] = json.dumps(self.summary(), default=float)
        return ds

    def text(self) -> str:
        s = self.summary()
        um = 1e6
        w = self.scenario.window
        pw, pn, r = s["ptp_with_m"], s["ptp_without_m"], s["reduction"]
        lo, hi = self.scenario.band
        lines = [
            f"{self.scenario.name} -- {self.scenario.title} ({self.scenario.path})",
            f"  reading    {s['reading']}: {s['reading_description']}",
            f"  start      {s['start']}; window {w[0]:g}-{w[1]:g} s; {s['rpm']:g} r/min",
            f"  ensemble   {s['members']} of {s['design_size']} members ({_design_words(self.scenario.design)}), "
            f"rtol {s['rtol']:g}, atol {s['atol']:g} m",
            f"  p-p left x without blocks  {pn['median'] * um:8.3f} um median ({pn['min'] * um:.3f} .. {pn['max'] * um:.3f})",
            f"  p-p left x with blocks     {pw['median'] * um:8.3f} um median ({pw['min'] * um:.3f} .. {pw['max'] * um:.3f}), "
            f"impacts {s['impacts_median']:.0f} (median)",
            f"  reduction  {100 * r['median']:+.2f} % median (5-95 %: {100 * r['p05']:+.2f} .. {100 * r['p95']:+.2f} %); "
            f"members in 25-40 %: {100 * s['fraction_members_25_40']:.0f} %",
            f"  paper      {100 * PAPER_SIMULATED:.0f} % simulated, {100 * PAPER_MEASURED:.0f} % measured",
            f"  verdict    {s['verdict']}",
            f"  band       [{100 * lo:+.2f}, {100 * hi:+.2f}] % (the study's finding): "
            + ("inside" if self.in_band else "OUTSIDE: the model's result has moved"),
        ]
        return "\n".join(lines)

    def __repr__(self) -> str:
        return (f"<ScenarioResult {self.scenario.name}: reduction {100 * self.median_reduction:+.2f} % median of "
                f"{self.members}, {'reproduced' if self.reproduced else 'not reproduced'}, "
                f"{'in' if self.in_band else 'OUT OF'} band>")


def _design_words(design: EnsembleDesign) -> str:
    geometry = ("Latin hypercube of the unprinted assumptions" if design.geometry == "lhs"
                else "nominal assumptions")
    placement = "random block placements" if design.placement == "random" else "blocks pinned to the wall"
    return f"{geometry}, {placement}"


def _stats(values) -> dict:
    v = np.asarray(values, dtype=float)
    return {"median": float(np.median(v)), "p05": float(np.percentile(v, 5)), "p95": float(np.percentile(v, 95)),
            "min": float(v.min()), "max": float(v.max())}


def run_scenario(scenario: Scenario, params: Params | None = None, *, members: int | None = None,
                 rtol: float | None = None, atol: float | None = None) -> ScenarioResult:
    """Run the first ``members`` members (default ``scenario.check_members``) of a scenario's ensemble."""
    params = load_params() if params is None else params
    n = scenario.check_members if members is None else int(members)
    if not 1 <= n <= scenario.design.size:
        raise ParameterError(f"{scenario.path}: members must lie in 1..{scenario.design.size}, got {n}")
    res = run_ensemble(params, scenario.design, members=range(n), rpm=scenario.rpm,
                       rtol=scenario.rtol if rtol is None else rtol, atol=scenario.atol if atol is None else atol,
                       windows={"check": scenario.window})
    return ScenarioResult(scenario=scenario, ensemble=res, members=n)


@dataclass
class Reproduction:
    """The results of several scenarios; ``passed`` is True when every one lies in its band."""

    results: list
    provenance: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return all(r.in_band for r in self.results)

    @property
    def reproduced(self) -> list[str]:
        return [r.scenario.name for r in self.results if r.reproduced]

    def header(self) -> str:
        return ("The paper's claim (Zhu & Zhang, Sections 4-5): assault blocks reduce the peak-to-peak of the "
                "left journal's x by about 35 % (simulated, 0-0.1 s after the AMB works) and 30 % (measured) "
                "at 12 000 r/min. What the reference model gives:")

    def text(self) -> str:
        parts = [self.header(), ""]
        for r in self.results:
            parts += [r.text(), ""]
        names = self.reproduced
        parts.append("Reproduced under: " + (", ".join(names) if names else "no scenario") +
                     ". Study and evidence: docs/reproduction.md")
        parts.append("Regression check: " + ("every scenario inside its band" if self.passed else
                                             "a scenario LEFT its band (exit 1)"))
        return "\n".join(parts)

    def to_dict(self) -> dict:
        return {"paper": {"simulated": PAPER_SIMULATED, "measured": PAPER_MEASURED},
                "scenarios": [r.summary() for r in self.results], "reproduced_under": self.reproduced,
                "passed": self.passed, "provenance": self.provenance}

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

    def plot(self):
        """Figure: reduction per member for each scenario, with the paper's 30-35 % and the bands."""
        from amb_validate.plot.reproduction import plot_reproduction

        return plot_reproduction(self)

    def save(self, directory) -> dict:
        """Write ``reproduction.json``, ``reproduction.nc``, ``reduction.png`` and ``report.html``."""
        from amb_validate.report.reproduction import save_reproduction

        return save_reproduction(self, directory)

    def __repr__(self) -> str:
        inner = ", ".join(f"{r.scenario.name} {100 * r.median_reduction:+.1f} %" for r in self.results)
        return f"<Reproduction {inner}; {'all in band' if self.passed else 'OUT OF BAND'}>"

    def _repr_html_(self) -> str:
        from html import escape

        rows = "".join(
            f"<tr><td>{escape(r.scenario.name)}</td><td>{escape(r.scenario.reading)}</td>"
            f"<td>{escape(r.scenario.start)}</td><td>{r.members}</td>"
            f"<td>{100 * r.median_reduction:+.2f} %</td><td>{escape(r.verdict())}</td>"
            f"<td>{'inside' if r.in_band else 'OUTSIDE'}</td></tr>" for r in self.results)
        return ("<table><thead><tr><th>scenario</th><th>reading</th><th>start</th><th>members</th>"
                "<th>median reduction</th><th>verdict (paper: 35 % sim., 30 % meas.)</th><th>band</th></tr>"
                f"</thead><tbody>{rows}</tbody></table>")


def reproduce(names=None, *, params: Params | None = None, members: int | None = None, full: bool = False,
              progress: bool = False) -> Reproduction:
    """Run the reproduction check on scenario files (names of bundled ones, or paths; default all).

    Parameters
    ----------
    members : int, optional  members per scenario (default each file's ``check_members``)
    full : bool  run every member of each design (the study's whole ensemble)
    """
    from tqdm import tqdm

    scenarios = resolve_scenarios(names)
    params = load_params() if params is None else params
    results = []
    for sc in tqdm(scenarios, desc="reproduce", unit="scenario", disable=not progress, leave=False):
        n = sc.design.size if full else members
        results.append(run_scenario(sc, params, members=n))
    from amb_validate.report.provenance import collect

    prov = collect({f"scenario {s.name}": s.path for s in scenarios}, params=params,
                   options={"members": members, "full": full})
    return Reproduction(results=results, provenance=prov)
