"""Tables of the reproduction study, computed from the stored campaign and from closed forms.

Used by ``docs/make_reproduction.py`` (which writes docs/reproduction.md and the scenario bands) and by
``notebooks/01_paper_reproduction.ipynb``.  Every number here is computed, none is typed in.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from amb_validate.model.params import Params
from amb_validate.study import mechanism as M
from amb_validate.study.campaign import DESIGNS, SEED, load_campaign, summarise
from amb_validate.study.ensemble import WINDOWS, EnsembleDesign, run_ensemble
from amb_validate.study.readings import apply_reading, apply_start, random_block_placement


def campaign_table(results_dir) -> list[dict]:
    """One row per stored ensemble: reading, start, design, tolerance, member count, touchdowns, and the
    reduction statistics per window over the members that stayed inside the touchdown clearance."""
    rows = []
    for tol, reading, start, design, ds in load_campaign(results_dir):
        touchdown = ds["touchdown"].values.astype(bool) if "touchdown" in ds else np.zeros(ds.sizes["member"], bool)
        row = {"tolerance": tol, "reading": reading, "start": start, "design": design,
               "members": int(ds.sizes["member"]), "touchdown": int(touchdown.sum()),
               "impacts_median": float(np.median(ds["impacts"].values)),
               "ptp_without_median_m": float(np.median(ds["ptp_without_paper"].values)),
               "touchdown_flags": touchdown.tolist()}
        for w in WINDOWS:
            red = ds[f"reduction_{w}"].values
            row[w] = summarise(red[~touchdown])
            row[f"{w}_all"] = summarise(red)
            row[f"{w}_values"] = red.tolist()
        rows.append(row)
    return rows


def convergence(rows: list[dict]) -> dict:
    """Shift of each ensemble's median reduction from the default tolerance to 10x tighter, per window
    [-]: {(reading, start, design): {window: tight - default}}."""
    by_key = {}
    for r in rows:
        by_key.setdefault((r["reading"], r["start"], r["design"]), {})[r["tolerance"]] = r
    out = {}
    for key, tols in by_key.items():
        if "default" in tols and "tight" in tols:
            out[key] = {w: tols["tight"][w]["median"] - tols["default"][w]["median"] for w in WINDOWS}
    return out


def bookkeeping(rows: list[dict], conv: dict) -> dict:
    """The campaign's counts and extremes at the default tolerance (docs/reproduction.md, "Answer"):
    members with statistics (inside the touchdown clearance), the members in 25–40 % (from the member
    values where the rows carry them, else from each ensemble's largest member), the largest median of
    a multi-member ensemble and of a one-pair design, the largest single member (both windows), and the
    distribution of the median shift at 10× tighter tolerance (per window: largest, median, share above
    0.5 points; "either": the larger of the two windows' shifts)."""
    default = [r for r in rows if r["tolerance"] == "default"]
    out = {"members_with_statistics": int(sum(r["paper"]["n"] for r in default)),
           "pairs": int(sum(r["members"] for r in default)), "pairs_tight": int(sum(r["members"] for r in rows)
                                                                               - sum(r["members"] for r in default))}
    if all("paper_values" in r for r in default):
        vals = np.concatenate([np.asarray(r["paper_values"], float)[~np.asarray(r["touchdown_flags"], bool)]
                               for r in default])
        vals = vals[np.isfinite(vals)]
        out["members_in_25_40"] = int(np.sum((vals >= 0.25) & (vals <= 0.40)))
    else:
        out["members_in_25_40"] = 0 if max(r["paper"]["max"] for r in default if r["paper"]["n"]) < 0.25 else None
    for w in WINDOWS:
        multi = [r for r in default if r["members"] > 1 and r[w]["n"] >= max(2, 0.5 * r["members"])]
        single = [r for r in default if r["members"] == 1 and r[w]["n"] == 1]
        with_stats = [r for r in default if r[w]["n"]]
        best_m = max(multi, key=lambda r: r[w]["median"])
        best_s = max(single, key=lambda r: r[w]["median"])
        best_1 = max(with_stats, key=lambda r: r[w]["max"])
        out[w] = {"largest_multi_member_median": best_m[w]["median"],
                  "largest_multi_member_median_at": [best_m["reading"], best_m["start"], best_m["design"]],
                  "largest_one_pair_median": best_s[w]["median"],
                  "largest_one_pair_median_at": [best_s["reading"], best_s["start"], best_s["design"]],
                  "largest_member": best_1[w]["max"],
                  "largest_member_at": [best_1["reading"], best_1["start"], best_1["design"]]}
    shifts = {w: {k: abs(v[w]) for k, v in conv.items() if math.isfinite(v[w])} for w in WINDOWS}
    for w, sh in shifts.items():
        key = max(sh, key=sh.get)
        a = np.array(list(sh.values()))
        out[w].update({"shift_max": float(sh[key]), "shift_max_at": list(key), "shift_median": float(np.median(a)),
                       "shift_p90": float(np.percentile(a, 90)), "ensembles_with_shift": int(a.size),
                       "share_shift_above_0_5_points": float(np.mean(a > 0.005))})
    both = [max(shifts[w].get(k, 0.0) for w in WINDOWS) for k in conv if any(k in shifts[w] for w in WINDOWS)]
    out["either_window_share_shift_above_0_5_points"] = float(np.mean(np.array(both) > 0.005))
    return out


def regression_band(reductions, k: int, *, seed: int = 0, draws: int = 20_000, margin: float = 0.005) -> tuple:
    """Band for the median of a k-member prefix of an ensemble whose study members gave ``reductions``:
    the 0.1–99.9 % range of the median of k members drawn without replacement (bootstrap over which k
    members), widened by ``margin`` [-] for platform and round-off differences in chaotic members."""
    r = np.asarray(reductions, dtype=float)
    rng = np.random.default_rng(seed)
    meds = np.array([np.median(rng.choice(r, size=k, replace=False)) for _ in range(draws)])
    lo, hi = np.percentile(meds, [0.1, 99.9])
    prefix = float(np.median(r[:k]))
    return float(min(lo, prefix) - margin), float(max(hi, prefix) + margin)


def added_mass_table(params: Params, readings, *, t_end: float = 0.1, sample_rate: float = 50_000.0) -> list[dict]:
    """Closed-form (pinned blocks = ±8 m_s) against simulated reduction, per reading (pinned start)."""
    from amb_validate.sim.simulate import simulate

    t = np.arange(int(round(t_end * sample_rate)) + 1) / sample_rate
    out = []
    for rd in readings:
        p = apply_reading(params, rd)
        lin0 = M.linear_time_response(p, t)[:, 0]
        lin1 = M.linear_time_response(M.pinned_equivalent(p), t)[:, 0]
        s1 = simulate(p, blocks=True, t_end=t_end, sample_rate=sample_rate)
        s0 = simulate(p, blocks=False, t_end=t_end, sample_rate=sample_rate)
        x1, x0 = s1.displacement[:, 0, 0], s0.displacement[:, 0, 0]
        row = {"reading": rd, "impacts": int(s1.stats["impacts"])}
        for w, (a, b) in WINDOWS.items():
            sel = (t >= a) & (t <= b)
            row[f"closed_{w}"] = float(1 - np.ptp(lin1[sel]) / np.ptp(lin0[sel]))
            row[f"sim_{w}"] = float(1 - np.ptp(x1[sel]) / np.ptp(x0[sel]))
        out.append(row)
    return out


def energy_table(params: Params, readings, *, members: int = 6, t_end: float = 0.1) -> list[dict]:
    """Energy books of rattling blocks in fixed holes (eq. 6, Newton's third law): free-vibration energy
    at start, energy dissipated by the contact damping, energy left in the blocks, the free part's
    envelope at start and end (with and without blocks) and the p-p reduction, per member."""
    from amb_validate.sim.simulate import simulate

    out = []
    for rd in readings:
        p = apply_reading(params, rd)
        r0 = simulate(p, blocks=False, t_end=t_end, sample_rate=200_000.0)
        split0 = M.free_forced_split(p, r0.time, r0.displacement)
        e_free = M.free_vibration_energy(p)
        for m in range(members):
            y0 = random_block_placement(p, p.speed, SEED * 100_003 + m)
            r = simulate(p, blocks=True, t_end=t_end, sample_rate=200_000.0, y0=y0, rtol=1e-8, atol=1e-12)
            books = M.energy_balance(r)
            split = M.free_forced_split(p, r.time, r.displacement)
            out.append({
                "reading": rd, "member": m, "impacts": int(r.stats["impacts"]), "free_energy_J": e_free,
                "dissipated_J": float(books["dissipated"][-1]),
                "blocks_energy_change_J": float(books["blocks"][-1] - books["blocks"][0] + books["contact"][-1] - books["contact"][0]),
                "envelope_start_m": float(split["envelope"][:3].mean()), "envelope_end_m": float(split["envelope"][-3:].mean()),
                "envelope_end_without_m": float(split0["envelope"][-3:].mean()),
                "zeta_eq": float(split["zeta_eq"]),
                "reduction_paper": float(1 - split["ptp"] / split0["ptp"]),
            })
    return out


def bound_table(params: Params, readings, starts=("centred", "lifted")) -> list[dict]:
    """Per reading and start: the ideal-damper bound on the p-p reduction for both windows (any
    restitution; and with the printed contact law's restitution ≈ 0.99 at these speeds) and the damping
    ratio 35 % would need."""
    out = []
    for rd in readings:
        for st in starts:
            p = apply_start(apply_reading(params, rd), st)
            row = {"reading": rd, "start": st, "mass_ratio": M.block_mass_ratio(p)}
            for w, win in WINDOWS.items():
                any_e = M.ptp_reduction_bound(p, win)
                printed = M.ptp_reduction_bound(p, win, restitutions=(0.99,))
                row[f"bound_{w}"] = any_e["bound"]
                row[f"bound_printed_e_{w}"] = printed["bound"]
                row[f"zeta_ideal_{w}"] = any_e["zeta_ideal_at_end"]
                row[f"zeta_needed_35_{w}"] = M.required_zeta(p, 0.35, win)
            out.append(row)
    return out


def speed_map(params: Params, results_dir, readings, rpms, *, start: str = "centred",
              designs=("nominal", "placements"), placements: int = 8, progress: bool = True) -> list[dict]:
    """Reduction over speed: for each reading, speed and design, the ensemble's reductions (both
    windows), touchdown flags and p-p without blocks; cached as netCDF under ``results_dir/speed``."""
    import xarray as xr
    from tqdm import tqdm

    from amb_validate._atomic import write_netcdf_atomic

    out = []
    jobs = [(rd, rpm, dn) for rd in readings for rpm in rpms for dn in designs]
    for rd, rpm, dn in tqdm(jobs, desc="speed map", unit="ensemble", disable=not progress):
        path = Path(results_dir) / "speed" / f"{rd}__{start}__{dn}__{int(rpm)}.nc"
        if path.exists():
            ds = xr.load_dataset(path)
        else:
            spec = DESIGNS[dn]
            size = spec.size if dn == "nominal" else placements
            res = run_ensemble(params, EnsembleDesign(rd, start, spec.geometry, spec.placement, size, SEED), rpm=rpm)
            ds = res.to_dataset()
            path.parent.mkdir(parents=True, exist_ok=True)
            write_netcdf_atomic(ds, path)
        td = ds["touchdown"].values.astype(bool)
        out.append({"reading": rd, "rpm": float(rpm), "design": dn, "touchdown": int(td.sum()),
                    "members": int(ds.sizes["member"]),
                    "paper": ds["reduction_paper"].values.tolist(), "steady": ds["reduction_steady"].values.tolist(),
                    "touchdown_flags": td.tolist(),
                    "ptp_without_m": float(np.median(ds["ptp_without_paper"].values)),
                    "max_radius_without_m": float(np.median(ds["max_radius_without"].values))})
    return out


def best_valid(rows: list[dict], tolerance: str = "default", window: str = "paper") -> dict | None:
    """The ensemble (any reading, start, design with more than one member) whose median reduction over
    the members inside the clearance is largest."""
    cands = [r for r in rows if r["tolerance"] == tolerance and r["members"] > 1 and r[window]["n"] > 0]
    return max(cands, key=lambda r: r[window]["median"]) if cands else None


def fmt_pct(x: float, digits: int = 1) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{100 * x:+.{digits}f}"


def study_summary_path() -> Path:
    """docs/reproduction/summary.json of a source checkout (absent from an installed package)."""
    return Path(__file__).resolve().parents[2] / "docs" / "reproduction" / "summary.json"


def load_study_summary() -> dict | None:
    """The stored numbers of the last study run (``docs/make_reproduction.py``), or None if absent."""
    import json

    path = study_summary_path()
    return json.loads(path.read_text()) if path.exists() else None
