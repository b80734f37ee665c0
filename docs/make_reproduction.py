"""Regenerate the reproduction study: docs/reproduction.md, its figures, docs/reproduction/summary.json
and the bands of the scenario files amb_validate/study/scenarios/*.toml (issue 7).

    python docs/make_reproduction.py [--results DIR]

The ensembles are stored one netCDF file each under DIR (default ~/.cache/amb_validate/study); a rerun
resumes and only computes what is missing, so delete DIR after a change of the model.  The full run
takes about an hour of CPU on two cores (nice it); every number in the page comes from it.  Its parts
and their wall times are printed as they finish: the campaign, the mechanisms, the speed map, the
numerical study (docs/make_numerics_figure.py, cached under DIR/numerics) and its fine map
(study.finemap, one netCDF per cell under DIR/finemap: 2 readings × 2 starts × 3 integrators × 4
MaxSteps × 13 rtols + the defaults' rtol, and the 3 other eq. 6 readings without MaxStep, 17 members
each: 900 cells, 73 min of summed cell wall time on the shared 2-core machine of issue 15, about 50 min
elapsed with two workers; rerun with cached cells: seconds).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from amb_validate.model.params import load_params  # noqa: E402
from amb_validate.plot.reproduction import plot_readings, plot_speed_map  # noqa: E402
from amb_validate.study import mechanism as M  # noqa: E402
from amb_validate.study import summary as S  # noqa: E402
from amb_validate.study.campaign import DESIGNS, SEED, TOLERANCES, run_campaign  # noqa: E402
from amb_validate.study.ensemble import LHS_ASSUMPTIONS, WINDOWS  # noqa: E402
from amb_validate.study.readings import all_readings, extra_readings, reading  # noqa: E402

OUT_MD = REPO / "docs" / "reproduction.md"
FIG_DIR = REPO / "docs" / "reproduction"
SCENARIO_DIR = REPO / "amb_validate" / "study" / "scenarios"
SPEEDS = list(range(2000, 30001, 1000))
SPEED_READINGS = ["physical", "paper_literal", "eq6-fix-g-phys", "eq6-rot-g-print", "eq5-fix-g-phys", "pidnl-rot-g-phys"]
MECH_ROTATING = ["physical", "eq5-rot-g-print", "eq6-rot-g-phys", "eq6-rot-g-print", "eq6-rot-nog-print"]
ENERGY_READINGS = ["eq6-fix-g-phys", "eq6-fix-nog-phys"]

#: the scenario files: what each checks (the bands and the study's figures are filled in below)
SCENARIOS = {
    "physical": {
        "title": "the physically consistent readings (the parameter file's defaults)",
        "reading": "physical", "start": "centred", "design": "geometry", "check_members": 16,
        "start_reason": ("eq. 5 gives the bearing force at the running speed, so 'after AMB works' is t = 0 with "
                         "the bearings on and the rotor at rest at their centre; lifted off the touchdown "
                         "bearing instead, the result is the same within 0.2 points (docs/reproduction.md)"),
        "design_reason": ("the blocks of a shaft at 12 000 r/min are pinned to their hole walls by ~3 000 g, so "
                          "the uncertainty is the unprinted geometry: a Latin hypercube of it, blocks pinned"),
    },
    "paper_literal": {
        "title": "every printed equation read as printed (eq. 6 spring, fixed holes, no block gravity, eq. 24 sign)",
        "reading": "paper_literal", "start": "centred", "design": "both", "check_members": 16,
        "start_reason": ("eq. 6 has no damping: a rotor released from the touchdown bearing swings through the "
                         "centre and beyond the clearance on the other side, so 'after AMB works' can only mean "
                         "the rotor at rest at the bearing centre"),
        "design_reason": ("fixed holes and no gravity leave the blocks floating where they start: a Latin "
                          "hypercube of the geometry, each member with its own random placement"),
    },
}


def parse():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", default=os.environ.get("AMB_VALIDATE_STUDY",
                                                        str(Path.home() / ".cache" / "amb_validate" / "study")))
    ap.add_argument("--no-numerics", action="store_true", help="skip the integration-error section")
    return ap.parse_args()


# ------------------------------------------------------------------------------------------------
# text helpers
# ------------------------------------------------------------------------------------------------


def pct(x, d=1):
    return S.fmt_pct(x, d)


def rng_txt(s, d=1):
    return f"{pct(s['median'], d)} [{pct(s['p05'], d)}, {pct(s['p95'], d)}]" if s["n"] else "all members touch down"


def find(rows, tol, rd, st, dn):
    return next((r for r in rows if r["tolerance"] == tol and r["reading"] == rd and r["start"] == st
                 and r["design"] == dn), None)


def campaign_markdown(rows, conv):
    lines = ["| reading | start | design | members (touchdown) | 0–0.1 s median [5–95 %] | steady 0.05–0.1 s | "
             "shift at 10× tighter (0–0.1 s / steady) | impacts |", "|---|---|---|---|---|---|---|---|"]
    names = [r.name for r in all_readings() + extra_readings()]
    for rd in names:
        for st in ("centred", "lifted"):
            for dn in DESIGNS:
                r = find(rows, "default", rd, st, dn)
                if r is None:
                    continue
                c = conv.get((rd, st, dn))
                shift = f"{pct(c['paper'], 2)} / {pct(c['steady'], 2)}" if c else "–"
                if _enough(r) or r["members"] == 1:
                    cells = f"{rng_txt(r['paper'])} | {rng_txt(r['steady'])}"
                else:
                    inside = r["members"] - r["touchdown"]
                    cells = f"{inside} of {r['members']} inside the clearance: no ensemble figure | –"
                lines.append(f"| `{rd}` | {st} | {dn} | {r['members']} ({r['touchdown']}) | {cells} | "
                             f"{shift} | {r['impacts_median']:.0f} |")
    return "\n".join(lines)


def write_scenarios(rows, conv, stamp):
    SCENARIO_DIR.mkdir(parents=True, exist_ok=True)
    out = {}
    for name, sc in SCENARIOS.items():
        rd = reading(sc["reading"]).name
        spec = DESIGNS[sc["design"]]
        row = find(rows, "default", rd, sc["start"], sc["design"])
        tight = find(rows, "tight", rd, sc["start"], sc["design"])
        values = np.array(row["paper_values"])
        k = sc["check_members"]
        lo, hi = S.regression_band(values, k, seed=SEED)
        c = conv.get((rd, sc["start"], sc["design"]), {"paper": math.nan})
        frac = float(np.mean((values >= 0.25) & (values <= 0.40)))
        finding = finding_text(name, row)
        text = f"""# Scenario of the reproduction check (`amb-validate reproduce {name}`; issue 7).
# Written by docs/make_reproduction.py from the study on {stamp}: do not edit [band] or [study] by hand.
# The band guards the study's finding (it is derived from the study's ensemble, never from the paper).

[scenario]
name = "{name}"
title = "{sc['title']}"
reading = "{rd}"  # {reading(rd).describe()}
start = "{sc['start']}"
start_reason = "{sc['start_reason']}"
window = [{WINDOWS['paper'][0]}, {WINDOWS['paper'][1]}]  # [s]: the paper's "0 to 0.1 second after AMB works"
rpm = 12000.0

[ensemble]
geometry = "{spec.geometry}"
placement = "{spec.placement}"
design_reason = "{sc['design_reason']}"
assumptions_varied = {json.dumps(list(LHS_ASSUMPTIONS) if spec.geometry == 'lhs' else [])}  # within their [assumed] ranges
size = {spec.size}
check_members = {k}
seed = {SEED}
rtol = {TOLERANCES['default'][0]:g}
atol = {TOLERANCES['default'][1]:g}

[band]
reduction = [{lo:.4f}, {hi:.4f}]
source = "0.1-99.9 % of the median of {k} of the study's {spec.size} members (bootstrap, seed {SEED}), +-0.5 points"

[study]
median_reduction = {row['paper']['median']:.5f}  # all {spec.size} members, 0-0.1 s
p05 = {row['paper']['p05']:.5f}
p95 = {row['paper']['p95']:.5f}
median_reduction_steady = {row['steady']['median']:.5f}  # 0.05-0.1 s
median_shift_at_10x_tighter = {c['paper']:.5f}
median_reduction_tight = {(tight['paper']['median'] if tight else math.nan):.5f}
fraction_members_25_40 = {frac:.3f}
touchdown_members = {row['touchdown']}

[finding]
text = "{finding}"
"""
        (SCENARIO_DIR / f"{name}.toml").write_text(text)
        out[name] = {"band": [lo, hi], "row": {k2: v for k2, v in row.items() if not k2.endswith("_values")},
                     "fraction_25_40": frac, "shift": c["paper"]}
    return out


def finding_text(name, row):
    if name == "physical":
        return ("the blocks stay pinned to their hole walls (0 impacts) and act as 20 g of added mass; "
                "the closed form of that added mass gives the same change (docs/reproduction.md, section 2)")
    if name == "paper_literal":
        return ("the blocks float in fixed holes without gravity and are hardly touched; 20 g of blocks "
                "on 2.14 kg cannot take 35 % off the 0-0.1 s p-p even as an ideal impact damper (bound < 10 %)")
    return ""


def main():
    args = parse()
    results = Path(args.results)
    params = load_params()
    stamp = dt.date.today().isoformat()
    FIG_DIR.mkdir(parents=True, exist_ok=True)
    print(f"results in {results}", flush=True)
    clock = _Clock()
    run_campaign(params, results)
    clock.lap("campaign")
    rows = S.campaign_table(results)
    conv = S.convergence(rows)
    print("mechanisms", flush=True)
    clock.lap("campaign table")
    added = S.added_mass_table(params, MECH_ROTATING)
    energy = S.energy_table(params, ENERGY_READINGS)
    bounds = S.bound_table(params, ["paper_literal", "physical"])
    lit = reading_params(params, "paper_literal")
    extra = {"tuned": M.tuned_absorber_caveat(lit), "tuned_steady": M.tuned_absorber_caveat(lit, WINDOWS["steady"]),
             "paper_numerics": paper_numerics_check(params)}
    crit = {rd: M.critical_speeds(reading_params(params, rd)) for rd in SPEED_READINGS}
    clock.lap("mechanisms")
    print("speed map", flush=True)
    speed = S.speed_map(params, results, SPEED_READINGS, SPEEDS)
    clock.lap("speed map")
    numerics = None
    if not args.no_numerics:
        numerics = numerics_markdown(params, results)
        clock.lap("numerics and fine map")
    names = [r.name for r in all_readings() + extra_readings()]
    plot_readings(rows, names).savefig(FIG_DIR / "readings.png", dpi=90)
    plot_speed_map(speed, crit, SPEED_READINGS).savefig(FIG_DIR / "speed_map.png", dpi=90)
    scen = write_scenarios(rows, conv, stamp)
    summary = {"generated": stamp, "campaign": [{k: v for k, v in r.items() if not k.endswith("_values")} for r in rows],
               "added_mass": added, "energy": energy, "bounds": bounds, "critical_speeds": crit,
               "speed_map": speed, "scenarios": scen, "mass_ratio": M.block_mass_ratio(params)}
    (FIG_DIR / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    summary["bookkeeping"] = S.bookkeeping(rows, conv)
    summary["tuned_absorber"] = extra
    (FIG_DIR / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    OUT_MD.write_text(markdown(params, rows, conv, added, energy, bounds, crit, speed, scen, numerics, stamp,
                               campaign_markdown(rows, conv), extra))
    clock.lap("figures, scenarios, page")
    print(f"wrote {OUT_MD}, {FIG_DIR}/*.png, summary.json and {SCENARIO_DIR}/*.toml")


class _Clock:
    """Wall time of each part of the regeneration, printed as it ends."""

    def __init__(self):
        import time

        self._time = time.perf_counter
        self._start = self._last = self._time()

    def lap(self, what: str) -> None:
        now = self._time()
        print(f"[{what}: {now - self._last:.0f} s wall; {now - self._start:.0f} s so far]", flush=True)
        self._last = now


def reading_params(params, rd):
    from amb_validate.study.readings import apply_reading

    return apply_reading(params, rd)


def paper_numerics_check(params) -> dict:
    """The check run of the mechanism scenario (its check members, as CI runs it)."""
    from amb_validate.study.reproduce import load_scenario, run_scenario, scenario_dir

    return run_scenario(load_scenario(scenario_dir() / "paper_numerics.toml"), params).summary()


def paper_numerics_text(summary: dict) -> str:
    """The mechanism scenario's line under the scenario table, from its check run (``summary`` of
    ``study.reproduce.ScenarioResult``)."""
    loose = summary["loose_setting"]
    growth, conv = summary["guard"][0], summary["guard"][1]
    return (
        "`paper_numerics` (`eq6-fix-g-phys`, lifted, blocks at seeded random placements, the paper's equations without "
        "the touchdown bearing) guards the mechanism, not a number: at RKF45 rtol 5e-3 / atol 5e-6 (max norm, SI units) "
        "the no-block p-p must grow by more than 1.3× over its converged value, and the converged median reduction must "
        f"stay below 5 %. Its {summary['members']} check members give a growth of {growth['value']:.2f}× and a converged "
        f"median of {pct(conv['value'], 2)} %; the loose-tolerance reduction, {pct(loose['reduction']['median'])} % median "
        f"with {100 * loose['fraction_members_25_40']:.0f} % of the members in 25–40 %, is printed beside them as "
        "information only and never banded: a better stepper would change it without any change in the science.")


HOW_CHECKED_TEXT = (
    "`amb-validate reproduce` runs, for each scenario file in `amb_validate/study/scenarios/`, the first members of "
    "the study's ensemble (same seeds, so the check's members are the study's) and prints, first, the verdict in one "
    "line — whether the paper's 30–35 % is reproduced at converged tolerance (`paper_claim_reproduced`, false) and "
    "where it appears instead (`integration_artefact`: the loose setting of `paper_numerics` and its reduction) — "
    "then per scenario the p-p with and without blocks, the reduction, the paper's 35 % and 30 % beside it, the "
    "verdict and what the scenario guards. The exit code is the guard (`guard_passed`): 0 when every guarded finding "
    "holds, 1 when one moved, 2 for bad input; exit 0 does not mean that the paper's claim holds. The bands of "
    "`physical` and `paper_literal` are the 0.1–99.9 % range of the median of 16 of the 32 study members (bootstrap), "
    "widened by half a point: a change of the code that moved the finding by more than that fails CI. "
    "`paper_numerics` asserts the mechanism of section 3 (above). `tests/test_study_reproduce.py` runs all three in "
    "every CI run (33 s for the three on the loaded 2-core machine of issue 15) and the test log prints the table; `amb-validate reproduce --json` gives the same as "
    "JSON.")


def answer_text(book, n_pairs, n_pairs_all, best, best_steady) -> str:
    """The 'Answer' paragraph: what was run and the extremes (``study.summary.bookkeeping``)."""
    p, st = book["paper"], book["steady"]
    n_stat, n_in = book["members_with_statistics"], book["members_in_25_40"]
    return (
        "**No reading of the paper reproduces it at converged tolerance.** The paper (Zhu & Zhang, Sections 4–5) says "
        "that eight 2.5 g assault blocks cut the peak-to-peak of the left journal's x by about 35 % (simulated, 0–0.1 s "
        "after the AMB works, 12 000 r/min) and 30 % (measured). Over every combination of the four ambiguous readings "
        "(force law eq. 5 or eq. 6, holes rotating or fixed, gravity on the blocks or not, eq. 24's sign physical or as "
        "printed), the two time-domain PID laws, two start states, random block placements and a Latin hypercube of the "
        f"unprinted geometry — {n_pairs} with/without pairs at the simulator's tolerance and {n_pairs_all - n_pairs} more "
        f"at 10× tighter, of which {n_stat} stay inside the touchdown clearance and carry statistics — the largest "
        f"median of a multi-member ensemble over 0–0.1 s is **{pct(p['largest_multi_member_median'])} %** "
        f"(`{best['reading']}`, {best['start']}, {best['design']}); the one-pair (`nominal`) designs reach "
        f"{pct(p['largest_one_pair_median'])} % (`{p['largest_one_pair_median_at'][0]}`, {p['largest_one_pair_median_at'][1]}) "
        f"and the largest single member {pct(p['largest_member'])} % (`{p['largest_member_at'][0]}`, "
        f"{p['largest_member_at'][1]}, {p['largest_member_at'][2]}). {n_in} of the {n_stat} members fall in 25–40 %. "
        f"Over the later window 0.05–0.1 s the largest multi-member median is {pct(st['largest_multi_member_median'])} % "
        f"(`{best_steady['reading']}`, {best_steady['start']}, {best_steady['design']}), the largest single member "
        f"{pct(st['largest_member'])} %. These counts: `{BOOKKEEPING_COMMAND}`.")


BOOKKEEPING_COMMAND = ("python -c \"import json; from amb_validate.study import summary as S; "
                       "r = json.load(open('docs/reproduction/summary.json'))['campaign']; "
                       "print(S.bookkeeping(r, S.convergence(r)))\"")


def convergence_text(book) -> str:
    p, st = book["paper"], book["steady"]
    return (f"Convergence: at 10× tighter tolerance the ensemble medians move by {100 * p['shift_median']:.2f} points "
            f"(the median over the {p['ensembles_with_shift']} ensembles with statistics at both tolerances; 90 % move "
            f"by less than {100 * p['shift_p90']:.2f}), at most by {100 * p['shift_max']:.2f} points over 0–0.1 s "
            f"(`{p['shift_max_at'][0]}`, {p['shift_max_at'][1]}, {p['shift_max_at'][2]}) and {100 * st['shift_max']:.2f} "
            f"points over 0.05–0.1 s (`{st['shift_max_at'][0]}`, {st['shift_max_at'][1]}, {st['shift_max_at'][2]}); "
            f"{100 * p['share_shift_above_0_5_points']:.0f} % of the ensembles shift by more than 0.5 points over "
            f"0–0.1 s, {100 * st['share_shift_above_0_5_points']:.0f} % over 0.05–0.1 s. The large shifts are all in "
            "ensembles of released, chattering blocks, which are chaotic: single members differ between the "
            "tolerances, their ensembles much less, and none comes near 25 %. "
            f"(`{BOOKKEEPING_COMMAND}`)")


def tuned_caveat_text(tuned, tuned_steady) -> str:
    """Section 2.3's caveat: the bound is for impact damping; a tuned absorber could do more, but the
    blocks have no soft mode near the rotor's free mode (``study.mechanism.tuned_absorber_caveat``)."""
    pend = tuned["pendulum_over_omega"]
    return (
        "**A caveat: the bound covers impact damping, not a tuned absorber.** A tuned vibration absorber of the same "
        f"mass ratio, tuned to the rotor's free mode, could damp it by up to ζ ≈ √μ/2 = {tuned['zeta_tuned']:.3f} "
        f"(Den Hartog's optimum; √(μ/8) = {tuned['zeta_tuned_den_hartog_low']:.3f} by the stricter measure), which would "
        f"take {pct(tuned['reduction_tuned'])} % off the 0–0.1 s p-p of the eq. 6 reading "
        f"({pct(tuned_steady['reduction_tuned'])} % off 0.05–0.1 s). The blocks cannot be tuned to it: a tuned absorber "
        "needs a soft mode of the absorber mass near the rotor's free frequency, and the blocks' only soft mode is the "
        "pendulum along their wall. In a turning hole the centrifugal field ω²·r_p acts as gravity on a pendulum of "
        f"length c (the clearance, {1e3 * tuned['clearance_m']:.1f} mm), so ω_pend = ω·√(r_p/c) = "
        f"{pend[0]:.1f}–{pend[-1]:.1f} ω over the documented pitch radii {1e3 * tuned['pitch_radii_m'][0]:.1f}–"
        f"{1e3 * tuned['pitch_radii_m'][-1]:.0f} mm ({pend[1]:.1f} ω at the nominal {1e3 * tuned['pitch_radii_m'][1]:.0f} mm); "
        f"in a fixed hole under gravity √(g/c) = {tuned['gravity_pendulum_over_omega']:.3f} ω. The rotor's free mode "
        f"(eq. 6) lies at {tuned['free_frequency_over_omega']:.2f} ω, a factor {pend[0] / tuned['free_frequency_over_omega']:.1f} "
        f"or more from the first and {tuned['free_frequency_over_omega'] / tuned['gravity_pendulum_over_omega']:.0f} from the "
        "second: far outside the few per cent of detuning within which an absorber of μ ≈ 1 % works. "
        "(`python -c \"from amb_validate.model.params import load_params; from amb_validate.study import mechanism as M; "
        "from amb_validate.study.readings import apply_reading; "
        "print(M.tuned_absorber_caveat(apply_reading(load_params(), 'paper_literal')))\"`)")


def markdown(params, rows, conv, added, energy, bounds, crit, speed, scen, numerics, stamp, table_md, extra):
    mu = M.block_mass_ratio(params)
    # an ensemble counts when at least half of its members stay inside the touchdown clearance
    valid = [r for r in rows if r["tolerance"] == "default" and r["members"] > 1 and _enough(r)]
    best = max(valid, key=lambda r: r["paper"]["median"])
    best_steady = max(valid, key=lambda r: r["steady"]["median"])
    n_pairs = sum(r["members"] for r in rows if r["tolerance"] == "default")
    n_pairs_all = sum(r["members"] for r in rows)
    book = S.bookkeeping(rows, conv)
    released = [r["paper"]["median"] for r in valid if r["start"] == "centred" and r["design"] == "placements"
                and r["reading"].split("-")[1] == "rot"]
    am = {a["reading"]: a for a in added}
    zetas_damped = [c["zeta"] for rd in SPEED_READINGS if reading(rd).law in ("eq5", "pid", "pidnl") for c in crit[rd]]
    eq6_td = sorted({r["rpm"] for r in speed if reading(r["reading"]).law == "eq6" and r["touchdown"] == r["members"]})
    eq6_in = [float(np.median(np.array(r["paper"])[~np.array(r["touchdown_flags"], dtype=bool)])) for r in speed
              if reading(r["reading"]).law == "eq6" and r["touchdown"] < r["members"]]
    all_in = [float(np.median(np.array(r["paper"])[~np.array(r["touchdown_flags"], dtype=bool)])) for r in speed
              if r["touchdown"] < r["members"]]
    b_lit = next(b for b in bounds if b["reading"] == "paper_literal" and b["start"] == "centred")
    b_phys = next(b for b in bounds if b["reading"] == "physical" and b["start"] == "centred")
    lines = []
    add = lines.append
    add("# Does the model reproduce the paper's 30–35 %?")
    add("")
    add(f"*Regenerated by `python docs/make_reproduction.py` on {stamp}; every number below comes from that run "
        "(the ensembles are cached, see the script). Figures: `docs/reproduction/`; all numbers: "
        "`docs/reproduction/summary.json`.*")
    add("")
    add("*Block model: the simulator's default, `block_model = \"hybrid\"` (pinned blocks as a constraint, issue 13), "
        "except where a scenario or the numerical study names the paper's Hertz model.  Against the Hertz "
        "regeneration of 2026-12-16, at the study's default tolerance: the pinned ensembles (84 windows) moved by "
        "at most 0.004 points.  Of the 146 windows of ensembles with impacts, 111 moved by less than the larger of "
        "the two models' own shifts at 10× tighter tolerance and 140 by less than twice it (median 0.05 points; "
        "before the penetration-rate fix of 2026-12-18: 105 and 122, median 0.07).  What remains is largest where "
        "blocks start free in turning holes and swing on their walls after their capture: the hybrid model "
        "converges to the Hertz value (−50.80 against −50.79 % at rtol 1e-9 for eq5-rot-g-phys, centred, both) "
        "but more slowly, about 1.2 points off at the default rtol 1e-6 and 0.2 at 1e-7, from the looser "
        "along-wall error test of pinned blocks (docs/model_equations.md, \"Finding: impact transients\").*")
    add("")
    add("## Answer")
    add("")
    add(answer_text(book, n_pairs, n_pairs_all, best, best_steady))
    add("")
    add("Why, in one paragraph: at 12 000 r/min a block in a hole that turns with the shaft is pressed on the outer "
        "wall by ~3 000 g and stays there; it is then 2.5 g of added mass, and the closed form of that added mass "
        "gives the simulator's change to within 0.1 point (section 2.1). Blocks that do move — in fixed holes, or "
        "released off the wall — exchange momentum with a rotor 107 times heavier: even an ideal impact damper of "
        f"that mass ratio (μ = {100 * mu:.2f} %, any restitution and clearance) cannot take more than "
        f"{pct(b_lit['bound_paper'])} % off the 0–0.1 s p-p of the eq. 6 reading, and "
        f"{pct(b_lit['bound_printed_e_paper'])} % with the restitution of the printed contact law (≈ 0.99), because "
        "the p-p of that window is set in its first 13 ms (section 2.3). With eq. 5 the bearing itself damps the "
        "rotor (ζ ≈ 0.57) and even an infinitely fast decay of the free vibration cannot reach 30 %. "
        "Released blocks in turning holes hit the wall at metres per second and *increase* the p-p (ensemble "
        f"medians {pct(max(released))} to {pct(min(released))} %).")
    add("")
    add("The check `amb-validate reproduce` (run in CI) guards this finding on two band scenarios, and the "
        "integration-error mechanism of section 3 on a third:")
    add("")
    add("| scenario | reading | start | study median, 0–0.1 s [5–95 %] | members in 25–40 % | shift at 10× tighter | band of the check |")
    add("|---|---|---|---|---|---|---|")
    for name, sc in scen.items():
        r = sc["row"]
        add(f"| `{name}` | `{r['reading']}` | {r['start']} | {rng_txt(r['paper'], 2)} % | {100 * sc['fraction_25_40']:.0f} % | "
            f"{pct(sc['shift'], 2)} | [{pct(sc['band'][0], 2)}, {pct(sc['band'][1], 2)}] % |")
    add("")
    add(paper_numerics_text(extra["paper_numerics"]))
    add("")
    add("Step 5 of the issue asks for a scenario whose every choice is printed or inside its documented range, whose "
        "converged ensemble median is 30–35 %, with at least 80 % of its members in 25–40 % and a median that moves "
        "by less than 2 points at 10× tighter tolerance. **None exists** in the space above: no ensemble median comes "
        f"closer than {30 - 100 * best['paper']['median']:.0f} points to 30 %. That is the result; the paper's figure "
        "is not reproduced by its own model at converged tolerance. Section 3 shows where it does appear: as "
        "integration error of a loose variable-step 4th-order Runge–Kutta on the undamped eq. 6 law, in a narrow and "
        "fragile band of solver settings, from the no-block run's numerical growth — the best explanation of the "
        "paper's figure that the study has, with its evidence and its fragility side by side.")
    add("")
    add("## 1. The converged answer per reading")
    add("")
    add("Readings (`amb_validate.study.readings`): `<law>-<holes>-<gravity>-<reaction>` with law `eq5` (K, C of eq. 5), "
        "`eq6` (the spring K_d of eq. 6, which the paper says it used), `pid`/`pidnl` (eq. 4 in the time domain, "
        "linearised or with the nonlinear magnet force); holes `rot` (turn with the shaft) or `fix`; `g`/`nog` gravity "
        "on the blocks; `phys` (Newton's third law) or `print` (eq. 24 + eq. 7 as printed). `physical` = "
        "`eq5-rot-g-phys` (the parameter file's defaults), `paper_literal` = `eq6-fix-nog-print`.")
    add("")
    add("Designs: `nominal` — the parameter file's assumptions, blocks pinned (one deterministic pair); `placements` — "
        "16 seeded random initial block placements (uniform over each hole's allowed disc, moving with the hole); "
        "`geometry` — 32 Latin-hypercube draws of L_a, L_c, L_s, hole pitch radius, both hole-pattern angles and the "
        "unbalance angle within their documented ranges (`amb_validate/model/paper.toml` `[assumed]`; plus the touchdown "
        "clearance for the lifted start), blocks pinned; `both` — 32 draws each with its own random placement. "
        "Tolerances: the simulator's default (rtol 1e-6, atol 1e-10 m, scaled per state component) and 10× tighter. "
        "Reduction = 1 − p-p(with)/p-p(without) of the left sensor's x.")
    add("")
    add("**Start states.** 'After AMB works' (Section 4) can mean the rotor at rest at the bearing centre when the "
        "bearings switch on (`centred`, the parameter file's default) or resting on its touchdown bearing, "
        "0.125 mm along gravity, when they lift it (`lifted`). For the frequency-domain laws (eq. 5, eq. 6) the force "
        "is a function of the displacement at the running speed, so the simulation starts with the bearings on; "
        "`centred` is the natural reading. Lifted, the eq. 6 spring (no damping) swings the rotor through the centre "
        "and beyond the clearance on the other side: every such member leaves the clearance (counted in the table's "
        "`touchdown` column and left out of its statistics), so for eq. 6 only `centred` is physically possible. "
        "For eq. 5 and the PID laws both are possible, and they differ only where the lifted start's large "
        "transient dominates the window.")
    add("")
    add("![reduction per reading](reproduction/readings.png)")
    add("")
    add(convergence_text(book))
    add("")
    add("<details><summary>Full table (default tolerance; touchdown members excluded from the statistics)</summary>")
    add("")
    add(table_md)
    add("")
    add("</details>")
    add("")
    add("## 2. Mechanisms")
    add("")
    add("### 2.1 Pinned blocks are added mass (closed form)")
    add("")
    add("A block on the wall of a hole turning at ω is pressed outwards by m_s ω² r ≈ 3 000 g; the four holes of an end "
        "are 90° apart, so their centripetal terms cancel and each end carries 4 m_s on the axis at its block plane. "
        "With Newton's third law the rotor becomes m_r + 8 m_s, J + 8 m_s L_s²; with eq. 24 as printed (the rotor "
        "feels the force *on* the block) m_r − 8 m_s, J − 8 m_s L_s² — a negative added mass. "
        "`study.mechanism.pinned_equivalent` builds that linear rotor and `linear_time_response` solves it in closed "
        "form (matrix exponential plus the static and synchronous particular solutions) from the same start:")
    add("")
    add("| reading | impacts | closed form 0–0.1 s | simulator 0–0.1 s | closed form 0.05–0.1 s | simulator 0.05–0.1 s |")
    add("|---|---|---|---|---|---|")
    for a in added:
        add(f"| `{a['reading']}` | {a['impacts']} | {pct(a['closed_paper'], 2)} % | {pct(a['sim_paper'], 2)} % | "
            f"{pct(a['closed_steady'], 2)} % | {pct(a['sim_steady'], 2)} % |")
    add("")
    worst = max(abs(a["closed_paper"] - a["sim_paper"]) for a in added)
    add(f"The simulator agrees with the closed form to {100 * worst:.2f} point at most; the remainder is the contact's "
        "compliance (a ~70 kHz mode). With eq. 5 (heavily damped, running above its rigid-body modes) 20 g changes the "
        f"response by {pct(am['physical']['sim_paper'], 2)} %; with the undamped eq. 6 spring, closer to its translational "
        f"mode, the added mass detunes it: {pct(am['eq6-rot-g-phys']['sim_paper'], 1)} % with Newton's third law, "
        f"{pct(am['eq6-rot-g-print']['sim_paper'], 1)} % with the printed sign (a negative added mass moves the mode away).")
    add("")
    add("### 2.2 Free versus forced vibration, and the energy books (eq. 6)")
    add("")
    add("Eq. 6 is a spring: the free vibration excited at the start (here the rotor starts at rest at the centre while "
        "the synchronous solution does not) never decays, and beats with the 1X response; the p-p over 0–0.1 s is "
        "that of the first beat (~13 ms). Whatever the blocks take out of it must be dissipated by the contact "
        "damping or carried away by the blocks. With fixed holes the system is closed and the books balance "
        "(`study.mechanism.energy_balance`: rotor kinetic + bearing potential + gravity, blocks, Hertz contact "
        "energy, against the work of the unbalance; with c_s = 0 the books close to < 0.1 % of the free-vibration "
        "energy, which the test suite checks). Random placements, 200 kS/s, rtol 1e-8:")
    add("")
    add("| reading | member | impacts | free-vibration energy at t = 0 [µJ] | dissipated by contact damping [µJ] | "
        "energy left in the blocks [µJ] | free envelope start → end with / without blocks [µm] | ζ_eq | p-p reduction 0–0.1 s |")
    add("|---|---|---|---|---|---|---|---|---|")
    for e in energy:
        add(f"| `{e['reading']}` | {e['member']} | {e['impacts']} | {1e6 * e['free_energy_J']:.0f} | {1e6 * e['dissipated_J']:.1f} | "
            f"{1e6 * e['blocks_energy_change_J']:.1f} | {1e6 * e['envelope_start_m']:.2f} → {1e6 * e['envelope_end_m']:.2f} / "
            f"{1e6 * e['envelope_end_without_m']:.2f} | {e['zeta_eq']:.1e} | {pct(e['reduction_paper'], 2)} % |")
    add("")
    add("The blocks take a few per cent of the free-vibration energy out over 0.1 s, partly as dissipation and partly "
        "as their own motion (with c_s = 0 the envelope still falls, by exchange alone), but by the time the envelope "
        "has fallen the window's extreme has long been set: the p-p changes by about a per cent. With holes that turn "
        "the books do not close by construction (the prescribed spin does work on the blocks), so there the split "
        "into forced and free parts is the measure: pinned blocks do not touch the free vibration at all (section 2.1).")
    add("")
    add("### 2.3 What momentum exchange can do: the mass-ratio bound")
    add("")
    add(f"Eight blocks of 2.5 g on a rotor of 2.14 kg: μ = {100 * mu:.3f} %. `study.mechanism.ideal_damper_decay` gives a "
        "best case — a 1-D oscillator at the rotor's free frequency with an ideal impact damper of the blocks' *whole* "
        "mass (all eight as one, instantaneous impacts, momentum conserved), minimised over restitution (0 … 1) and "
        "clearance (0.05 … 20 amplitudes). Its free-vibration decay, applied to the free part of the no-blocks "
        "closed-form response (the forced part kept), bounds the p-p reduction the blocks could give "
        "(`ptp_reduction_bound`); `required_zeta` is the modal damping ratio that 35 % would need:")
    add("")
    add("| reading | start | bound 0–0.1 s (any e / e = 0.99) | bound 0.05–0.1 s (any e / e = 0.99) | ζ of the ideal damper | ζ needed for 35 % (0–0.1 s / 0.05–0.1 s) |")
    add("|---|---|---|---|---|---|")
    for b in bounds:
        add(f"| `{b['reading']}` | {b['start']} | {pct(b['bound_paper'])} / {pct(b['bound_printed_e_paper'])} % | "
            f"{pct(b['bound_steady'])} / {pct(b['bound_printed_e_steady'])} % | {b['zeta_ideal_paper']:.4f} | "
            f"{_z(b['zeta_needed_35_paper'])} / {_z(b['zeta_needed_35_steady'])} |")
    add("")
    add(f"The ideal damper reaches ζ ≈ {b_lit['zeta_ideal_paper']:.4f} ≈ μ; 35 % over 0–0.1 s would need "
        f"ζ = {_z(b_lit['zeta_needed_35_paper'])}, about {b_lit['zeta_needed_35_paper'] / b_lit['zeta_ideal_paper']:.0f} times "
        "more, i.e. roughly ten times the block mass. The printed contact law is nearly elastic at the speeds that occur "
        "(restitution 0.999 at 0.01 m/s, 0.992 at 0.1 m/s: `model.contact.single_impact`), which cuts the bound to about "
        f"{pct(b_lit['bound_printed_e_paper'])} %. For eq. 5 the bound is {pct(b_phys['bound_paper'], 2)} %: the bearing's own "
        "damping already removes the free vibration within milliseconds, and the forced response sets the p-p.")
    add("")
    add(tuned_caveat_text(extra["tuned"], extra["tuned_steady"]))
    add("")
    add("## 3. The numerical hypothesis")
    add("")
    add(numerics if numerics else "*(the integration-error study was not run in this regeneration: `--no-numerics`)*")
    add("")
    add("## 4. Where blocks do reduce vibration: the speed map")
    add("")
    add("2 000–30 000 r/min in steps of 1 000, start centred, pinned blocks (one pair per speed) and 8 random "
        "placements; red crosses: every member leaves the touchdown clearance (the model has no touchdown bearing, so "
        "there it describes a motion the rig cannot make). Dashed: rigid-body critical speeds of the linear model "
        "(`study.mechanism.critical_speeds`, where a damped natural frequency equals the speed).")
    add("")
    add("![speed map](reproduction/speed_map.png)")
    add("")
    add("| reading | critical speeds [r/min] (ζ) | largest median 0–0.1 s, inside the clearance | at [r/min] |")
    add("|---|---|---|---|")
    for rd in SPEED_READINGS:
        cands = []
        for r in speed:
            if r["reading"] != rd:
                continue
            v = np.array(r["paper"])[~np.array(r["touchdown_flags"])]
            if v.size:
                cands.append((float(np.median(v)), r["rpm"], r["design"]))
        top = max(cands) if cands else (math.nan, math.nan, "")
        cs = ", ".join(f"{c['rpm']:.0f} ({c['zeta']:.2f})" for c in crit[rd]) or "none in range"
        add(f"| `{rd}` | {cs} | {pct(top[0])} % ({top[2]}) | {top[1]:.0f} |")
    add("")
    add("Impact dampers work near lightly damped resonances. Eq. 5 and the PID laws have none (ζ from "
        f"{min(zetas_damped):.2f} to {max(zetas_damped):.2f} at their rigid-body critical speeds), and pinned blocks do "
        "nothing at any speed. Eq. 6 is undamped: near its translational critical speed the no-blocks response grows "
        "without bound and the rotor leaves the touchdown clearance with or without blocks (every member at "
        f"{', '.join(f'{x:.0f}' for x in eq6_td) or 'no speed'} r/min: a motion the rig cannot make, so no reduction is "
        "reported there). Inside the clearance the "
        f"largest median of any reading at any speed is {pct(max(all_in))} % (eq. 6 readings: {pct(max(eq6_in))} %): "
        "no speed gives 30–35 % at converged tolerance.")
    add("")
    add("## 5. Choice")
    add("")
    add("No scenario qualifies (step 5's criteria above): the study names none and the check guards the two readings "
        "that bracket the paper, the physical one and the literal one, and the mechanism by which a loose integration "
        "makes the paper's figure (`paper_numerics`). Table 1, Table 2 and every printed value are used as published.")
    add("")
    add("## How this is checked")
    add("")
    add(HOW_CHECKED_TEXT)
    return "\n".join(lines)


def numerics_markdown(params, results) -> str:
    """Section 3 from the integration-error study (``docs/make_numerics_figure.py``, cached under
    ``results/numerics``; its figures and full tables are written to docs/reproduction/)."""
    import subprocess

    from amb_validate.study import numerics as N

    cache = Path(results) / "numerics"
    subprocess.run([sys.executable, str(REPO / "docs" / "make_numerics_figure.py"), "--out", str(FIG_DIR),
                    "--cache", str(cache)], check=True)
    import xarray as xr

    ds = xr.load_dataset(cache / "numerics_study.nc")
    summ = N.summarize(ds)
    settings = list(ds["setting"].values)
    conv = next(x for x in settings if x.startswith("scaled rtol=1e-07"))
    ode45 = next(x for x in settings if x.startswith("ode45 rtol=1e-03"))
    loose = next(x for x in settings if x.startswith("scaled rtol=1e-03"))
    red = ds["reduction"]
    lines = []
    add = lines.append
    add("The paper integrated with \"a variable time-step fourth order Runge-Kutta\" and gives no tolerance. "
        "`amb_validate.study.numerics` runs the same with/without pairs (13 members per cell: the file's start, "
        "8 random placements, 4 Latin-hypercube draws) under the settings such a code could have had: MATLAB's "
        "ode45 (Dormand–Prince 4(5), one rtol and atol on every SI state component, max-norm error test; its "
        "defaults rtol 1e-3, atol 1e-6), with and without contact-event location; Runge–Kutta–Fehlberg 4(5) "
        "advancing the 4th-order solution (the textbook \"variable-step 4th-order RK\"); the project's scaled "
        "tolerances from 1e-3/1e-6 to 1e-7/1e-11; and classic fixed-step RK4 from above its stability limit "
        f"(2√2/ω_c = {1e6 * N.rk4_stability_limit(params):.2f} µs for the ~70 kHz pinned contact) down to 1 µs. "
        "The question is what an integrator makes of the paper's equations, which have no touchdown bearing, so "
        "these runs are not stopped at the clearance (the lifted eq. 6 rows describe motions beyond it).")
    add("")
    add("| reading | start | converged (scaled 1e-7/1e-11) | ode45 defaults 1e-3/1e-6 | largest member at ode45 defaults | "
        "scaled 1e-3/1e-6 (loose) |")
    add("|---|---|---|---|---|---|")
    for rd in ds["reading"].values:
        for st in ds["start"].values:
            c = summ.sel(reading=rd, start=st, window="0-0.1 s")
            top = float(red.sel(reading=rd, start=st, setting=ode45, window="0-0.1 s").max(skipna=True))
            add(f"| `{rd}` | {st} | {pct(float(c['median'].sel(setting=conv)))} % | "
                f"{pct(float(c['median'].sel(setting=ode45)))} % | {pct(top)} % | "
                f"{pct(float(c['median'].sel(setting=loose)))} % |")
    shift = float(np.nanmax(np.abs(summ["median"].sel(setting=ode45, window="0-0.1 s").values
                                   - summ["median"].sel(setting=conv, window="0-0.1 s").values)))
    top_all = float(red.sel(setting=ode45, window="0-0.1 s").max(skipna=True))
    in_range = ((red >= 0.25) & (red <= 0.40)).sum("member") / np.isfinite(red).sum("member")
    best_frac = float(in_range.sel(window="0-0.1 s").max())
    rk4 = [x for x in settings if x.startswith("rk4")]
    rk4_top = float(summ["median"].sel(setting=rk4, window="0-0.1 s").max(skipna=True))
    add("")
    add(f"**At ode45's defaults integration error does not make 35 %; at a loose tolerance it does.** With ode45's defaults every "
        f"ensemble median lies within {100 * shift:.1f} points of its converged value and no member exceeds "
        f"{pct(top_all)} % over 0–0.1 s. Fixed-step RK4 is dissipative (|R(iz)| < 1 on the imaginary axis) and cannot "
        f"make a positive artefact: its largest median is {pct(rk4_top)} %; above ~5 µs members diverge (the Hertz "
        "contact stiffens as it deepens). A systematic 25–60 % \"reduction\" does appear, but only with the undamped "
        "eq. 6 law and a loose error control — the project's scaled 1e-3/1e-6 (velocity errors ~30× looser than "
        f"ode45's defaults), RKF45 from rtol ≈ 4e-3 (section 3.1), DOPRI5 at rtol 1e-2 —: {stability_text()}, so the run *without* blocks, which takes "
        "millisecond steps, pumps its free "
        "vibration up (its p-p grows over the window), while the run with blocks is held to microsecond steps by "
        "the contacts and stays near the truth. The artefact is the no-blocks run's numerical growth, not an effect "
        f"of the blocks. On this coarse grid at most {100 * best_frac:.0f} % of a cell's members fall in 25–40 % (step 5 "
        "asks for 80 %); between its points most of them do (section 3.1). The paper says only the *with*-block amplitudes are \"not equal\" cycle to cycle, which does not "
        "fit a growing no-block trace either.")
    add("")
    add("![reduction against tolerance, centred](reproduction/numerics_tolerance_centred.png)")
    add("")
    add("![reduction against the RK4 step, centred](reproduction/numerics_rk4_centred.png)")
    add("")
    add("![mechanism: the no-blocks run's growth](reproduction/numerics_mechanism.png)")
    add("")
    add("The restitution of a single impact depends on the integrator (`numerics_restitution.png`): RK4 is within "
        "0.1 % of the one-DOF reference for h ≤ 0.5 µs and off by tens of per cent at 4–5 µs; ode45 with event "
        "location is exact for rtol ≤ 1e-3. Full tables (both windows, every setting, both starts): "
        "[reproduction/numerics_tables.md](reproduction/numerics_tables.md); regenerate with "
        "`python docs/make_numerics_figure.py --out docs/reproduction`.")
    add("")
    add(finemap_markdown(params, results))
    return "\n".join(lines)


def stability_text() -> str:
    """Where the methods' stability functions exceed 1 on the imaginary axis (exact roots,
    ``study.numerics.stability_summary``), z = h·ω."""
    from amb_validate.study import numerics as N

    g = N.stability_summary()

    def iv(intervals):
        return " and ".join(f"z > {a:.3f}" if math.isinf(b) and a > 0 else ("every z > 0" if math.isinf(b)
                            else f"0 < z < {b:.3f}" if a == 0 else f"{a:.3f} < z < {b:.3f}") for a, b in intervals)

    return ("the stability function R of DOPRI5's propagated 5th-order solution, R(w) = Σ_{k≤5} w^k/k! + w⁶/600, has "
            f"|R(iz)| > 1 for {iv(g['DOPRI5, 5th-order solution (propagated)'])} (and below 1 under it), that of its "
            f"embedded 4th-order solution (used only for the error estimate) for {iv(g['DOPRI5, 4th-order embedded solution'])}, "
            f"and that of RKF45's 4th-order solution, which RKF45 advances, for {iv(g['RKF45, 4th-order solution (propagated)'])} "
            "(`python -c \"from amb_validate.study.numerics import stability_summary; print(stability_summary())\"`)")


def finemap_markdown(params, results, *, compute: bool = True) -> str:
    """Section 3.1, the fine map of the integration artefact (``study.finemap``, cells cached under
    ``results/finemap``; figures to docs/reproduction/finemap_<reading>_<start>.png)."""
    import time

    from amb_validate.plot.numerics import plot_finemap, plot_finemap_overview
    from amb_validate.study import finemap as F

    store = Path(results) / "finemap"
    start = time.perf_counter()
    if compute:
        F.run_map(params, store)
    conv = F.converged_reference(params, store)
    ds = F.load_map(store)
    wall = time.perf_counter() - start
    w = "0-0.1 s"
    red = ds["reduction"].sel(window=w)
    for rd in F.READINGS:
        for st in F.STARTS:
            fig = plot_finemap(ds, reading=rd, start=st, converged=conv[(rd, st)]["reduction"][w])
            fig.savefig(FIG_DIR / f"finemap_{rd}_{st}.png", dpi=80)
    extra = [rd for rd in F.EXTRA_READINGS if rd in ds["reading"].values]
    if extra:
        plot_finemap_overview(ds, extra, list(F.STARTS), converged={k: v["reduction"][w] for k, v in conv.items()}
                              ).savefig(FIG_DIR / "finemap_other_eq6.png", dpi=80)
    n_cells = int(np.isfinite(red).any("member").sum())
    lines = []
    add = lines.append
    add("### 3.1 The fine map of the artefact")
    add("")
    add("The coarse grid above (rtol 1e-2, 1e-3, 1e-4) steps over the region where the artefact is largest. "
        "`amb_validate.study.finemap` fills it in: RKF45 advancing the 4th-order solution (max norm), DOPRI5 with the "
        "max norm (MATLAB ode45's error test) and with the RMS norm (Hairer's, scipy RK45's), and the ode45 mode with "
        "and without Refine — the p-p taken over the step ends plus three interpolated points per step (ode45's "
        "default Refine 4 with `tspan = [0 0.1]`) or over the step ends only (Refine 1), besides the 50 kHz grid of "
        "the interpolant (a fine `tspan`). One rtol and atol = 1e-3·rtol for every state component in its SI unit, "
        f"rtol from 2e-3 to 1.5e-2 in 12 geometric steps and ode45's / scipy's default 1e-3; MaxStep none, 0.5, 0.2 and "
        f"0.1 ms; no contact-event location and no chunking of the steps (a plain code has neither); "
        f"{ds.sizes['member']} members per point (the file's start, 12 random placements, 4 Latin-hypercube draws), "
        "both starts, the paper's equations without the touchdown bearing (the lifted eq. 6 runs leave its 125 µm "
        "clearance within a few milliseconds, with and without blocks: a motion the rig could not make). The blocks "
        "are the paper's model, Hertz contacts (`block_model=\"hertz\"`, what the kernels the map calls integrate; "
        "the no-block runs do not depend on the block model). "
        f"{ds.attrs['cells']} stored cells, {n_cells} points (the Refine outputs are taken without a MaxStep and "
        "for the two readings above only, where the steps are long enough for the output to matter, and the defaults' "
        f"rtol is mapped without a MaxStep only); the cells took {ds.attrs['cells_wall_time_s'] / 60:.0f} min of wall time on the shared 2-core machine "
        f"(this regeneration: {wall:.0f} s; `python docs/make_reproduction.py` computes only missing cells).")
    add("")
    for rd in F.READINGS:
        for st in F.STARTS:
            add(f"![fine map, {rd}, {st}](reproduction/finemap_{rd}_{st}.png)")
            add("")
    if extra:
        add(f"The other eq. 6 readings ({', '.join(f'`{r}`' for r in extra)}), mapped without a MaxStep and with the "
            "50 kHz output only:")
        add("")
        add("![fine map, the other eq. 6 readings](reproduction/finemap_other_eq6.png)")
        add("")
    region = F.artefact_region(ds, window=w)
    add(f"**Where ≥ {100 * F.REGION_FRACTION:.0f} % of the members fall in 25–40 %** (0–0.1 s; every point of the map "
        "with that share, by reading, start, integrator/output and MaxStep):")
    add("")
    if region:
        add("| reading | start | integrator / output | MaxStep | rtol with ≥ 80 % in 25–40 % | median there | "
            "no-block p-p there (converged) [µm] | looser than the defaults (1e-3) by |")
        add("|---|---|---|---|---|---|---|---|")
        for g in region:
            ms = "none" if not math.isfinite(g["max_step"]) else f"{1e3 * g['max_step']:g} ms"
            sel = dict(reading=g["reading"], start=g["start"], variant=g["variant"], max_step=g["max_step"])
            meds = [float(np.nanmedian(red.sel(rtol=r, **sel).values)) for r in g["rtols"]]
            pws = [1e6 * float(np.nanmedian(ds["pp_without"].sel(window=w, rtol=r, **sel).values)) for r in g["rtols"]]
            pc = 1e6 * float(np.nanmedian(conv[(g["reading"], g["start"])]["pp_without"][w]))
            add(f"| `{g['reading']}` | {g['start']} | {F.VARIANT_LABELS[g['variant']]} | {ms} | "
                f"{', '.join(f'{r:.2g}' for r in g['rtols'])} | {', '.join(f'{pct(m)}' for m in meds)} % | "
                f"{', '.join(f'{v:.0f}' for v in pws)} ({pc:.0f}) | {g['looser_than_defaults']:.1f}× |")
    else:
        add("*No point of the map.*")
    add("")
    # the defaults, and the fragility around the anchor (RKF45, rtol 5e-3)
    add("**The defaults.** Every point at rtol 1e-3 / atol 1e-6:")
    add("")
    add("| reading | start | setting | median | 5–95 % | largest member | members ≥ 25 % |")
    add("|---|---|---|---|---|---|---|")
    for label, (ig, rt, _at, ms) in F.DEFAULTS.items():
        for rd in ds["reading"].values:
            for st in ds["start"].values:
                if rt not in ds["rtol"].values or ms not in ds["max_step"].values:
                    continue
                v = red.sel(reading=rd, start=st, variant="dopri5-max/refine4" if ig == "dopri5-max" else f"{ig}/dense",
                            max_step=ms, rtol=rt).values
                if ig == "dopri5-max" and not np.isfinite(v).any():  # mapped with the 50 kHz output only
                    v = red.sel(reading=rd, start=st, variant="dopri5-max/dense", max_step=ms, rtol=rt).values
                v = v[np.isfinite(v)]
                if not v.size:
                    continue
                add(f"| `{rd}` | {st} | {label} | {pct(np.median(v))} % | {pct(np.percentile(v, 5))} … "
                    f"{pct(np.percentile(v, 95))} % | {pct(v.max())} % | {int((v >= 0.25).sum())} of {v.size} |")
    add("")
    add(fragility_text(ds, conv, F))
    return "\n".join(lines)


def fragility_text(ds, conv, F) -> str:
    """The anchor of the issue (eq6-fix-g-phys, lifted, RKF45) across rtol and MaxStep, and the growth of
    the no-block p-p there."""
    w = "0-0.1 s"
    rd, st, var = "eq6-fix-g-phys", "lifted", "rkf45/dense"
    if rd not in ds["reading"].values or st not in ds["start"].values:
        return ""
    red = ds["reduction"].sel(window=w, reading=rd, start=st, variant=var)
    ppw = ds["pp_without"].sel(window=w, reading=rd, start=st, variant=var)
    rt = [r for r in ds["rtol"].values if 3.5e-3 <= r <= 7.5e-3]
    conv_pp = float(np.nanmedian(conv[(rd, st)]["pp_without"][w]))
    conv_red = float(np.nanmedian(conv[(rd, st)]["reduction"][w]))
    lines = ["**Fragility** (`eq6-fix-g-phys`, lifted, RKF45, median [share of members in 25–40 %]; no-block p-p "
             f"median; converged: {pct(conv_red)} %, no-block p-p {1e6 * conv_pp:.0f} µm):", "",
             "| MaxStep | " + " | ".join(f"rtol {r:.2g}" for r in rt) + " |", "|---|" + "---|" * len(rt)]
    for ms in ds["max_step"].values:
        cells = []
        for r in rt:
            v = red.sel(max_step=ms, rtol=r).values
            ok = np.isfinite(v)
            if not ok.any():
                cells.append("–")
                continue
            share = float(np.mean((v[ok] >= 0.25) & (v[ok] <= 0.40)))
            pw = float(np.nanmedian(ppw.sel(max_step=ms, rtol=r).values))
            cells.append(f"{pct(np.median(v[ok]))} % [{100 * share:.0f} %], {1e6 * pw:.0f} µm")
        label = "none" if not math.isfinite(ms) else f"{1e3 * ms:g} ms"
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += ["", region_text(ds, F)]
    return "\n".join(lines)


def region_text(ds, F) -> str:
    """The artefact region in words, from the map: which integrators/outputs and MaxSteps reach it, over
    which rtol, how far from the defaults; and the no-block growth there."""
    w = "0-0.1 s"
    region = F.artefact_region(ds, window=w)
    if not region:
        return ("No point of the map has ≥ 80 % of its members in 25–40 %: the artefact never reaches the paper's "
                "consistency anywhere in it.")
    variants = sorted({F.VARIANT_LABELS[g["variant"]] for g in region})
    msteps = sorted({g["max_step"] for g in region}, key=lambda m: -m)
    lo, hi = min(g["rtol_min"] for g in region), max(g["rtol_max"] for g in region)
    cases = ", ".join(f"`{g['reading']}` {g['start']}" for g in region)
    missing = [F.VARIANT_LABELS[v] for v in F.VARIANTS if F.VARIANT_LABELS[v] not in variants]
    grow = []
    for g in region:
        sel = dict(reading=g["reading"], start=g["start"], variant=g["variant"], max_step=g["max_step"], window=w)
        pw = ds["pp_without"].sel(**sel)
        grow.append(float(np.nanmedian(pw.sel(rtol=g["rtols"]).values)))
    ms_txt = ", ".join("no MaxStep" if not math.isfinite(m) else f"MaxStep {1e3 * m:g} ms" for m in msteps)
    return (f"**The region.** ≥ 80 % of the members fall in 25–40 % only with {', '.join(variants)}, with {ms_txt}, "
            f"at rtol {lo:.2g}–{hi:.2g} (atol {1e-3 * lo:.2g}–{1e-3 * hi:.2g}; a factor {hi / lo:.1f} in tolerance) — for "
            f"{cases}. That is {lo / 1e-3:.1f}–{hi / 1e-3:.1f} times looser than ode45's defaults (rtol 1e-3, atol 1e-6) "
            f"and scipy RK45's (the same pair), and with another method: no point of "
            f"{', '.join(missing) if missing else 'the other variants'} reaches it at any rtol or MaxStep of the map. "
            "Below the region the share falls, above it the median overshoots 40 %; a MaxStep that bounds the "
            "no-block run's steps removes it. Where it appears, the no-block run's p-p has grown far above its "
            "converged value (the table's µm) — the free vibration pumped up by |R(iz)| > 1 of the method at the long "
            "steps that run takes — while the with-block run is held to short steps by the contacts: the mechanism "
            "that `paper_numerics` guards.")


def _enough(r) -> bool:
    """At least half of the ensemble's members inside the touchdown clearance (else no ensemble figure)."""
    return r["paper"]["n"] >= max(2, 0.5 * r["members"])


def _td(r):
    return r["touchdown_flags"]


def _z(z):
    return "unreachable" if z is None or not math.isfinite(z) else f"{z:.4f}"


if __name__ == "__main__":
    main()
