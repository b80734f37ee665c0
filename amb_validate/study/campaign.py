"""The study's full set of ensembles (issue 7, part 1), run once and stored, one netCDF file each.

``run_campaign`` runs, for every reading × start state × design × tolerance, the with/without pairs
of :func:`amb_validate.study.ensemble.run_ensemble` and writes each ensemble to
``<out>/<tolerance>/<reading>__<start>__<geometry>__<placement>.nc``.  Files already there are not
recomputed, so an interrupted campaign resumes.  ``load_campaign`` reads them back as one table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from amb_validate._atomic import write_netcdf_atomic
from amb_validate.model.params import Params
from amb_validate.sim.simulate import DEFAULT_ATOL, DEFAULT_RTOL
from amb_validate.study.ensemble import EnsembleDesign, run_ensemble
from amb_validate.study.readings import START_STATES, all_readings, extra_readings

#: the two tolerances of the convergence check: the simulator's default and 10x tighter
TOLERANCES = {"default": (DEFAULT_RTOL, DEFAULT_ATOL), "tight": (DEFAULT_RTOL / 10.0, DEFAULT_ATOL / 10.0)}


@dataclass(frozen=True)
class DesignSpec:
    """One design of the campaign: geometry, placement and size (the seed is shared)."""

    geometry: str
    placement: str
    size: int


#: nominal: the parameter file's assumptions and pinned blocks (one deterministic pair);
#: placements: 16 random initial block placements at the nominal geometry;
#: geometry: 32 Latin-hypercube draws of the unprinted assumptions, pinned blocks;
#: both: 32 draws, each with its own random placement (the whole uncertainty at once)
DESIGNS = {
    "nominal": DesignSpec("nominal", "option", 1),
    "placements": DesignSpec("nominal", "random", 16),
    "geometry": DesignSpec("lhs", "option", 32),
    "both": DesignSpec("lhs", "random", 32),
}
SEED = 20261216


def ensemble_path(out: Path, tolerance: str, reading: str, start: str, design: str) -> Path:
    return Path(out) / tolerance / f"{reading}__{start}__{design}.nc"


def run_campaign(params: Params, out, *, tolerances=("default", "tight"), readings=None, starts=START_STATES,
                 designs=tuple(DESIGNS), rpm: float | None = None, progress: bool = True) -> list[Path]:
    """Run (or resume) the campaign; returns the files written or found."""
    from tqdm import tqdm

    readings = [r.name for r in all_readings() + extra_readings()] if readings is None else list(readings)
    jobs = [(tol, rd, st, dn) for tol in tolerances for rd in readings for st in starts for dn in designs]
    files = []
    for tol, rd, st, dn in tqdm(jobs, desc="study", unit="ensemble", disable=not progress):
        path = ensemble_path(out, tol, rd, st, dn)
        files.append(path)
        if path.exists():
            continue
        spec = DESIGNS[dn]
        rtol, atol = TOLERANCES[tol]
        design = EnsembleDesign(rd, st, spec.geometry, spec.placement, spec.size, SEED)
        res = run_ensemble(params, design, rtol=rtol, atol=atol, rpm=rpm)
        ds = res.to_dataset()
        ds.attrs.update({"tolerance": tol, "design_name": dn})
        path.parent.mkdir(parents=True, exist_ok=True)
        write_netcdf_atomic(ds, path)
    return files


def load_campaign(out, *, tolerances=tuple(TOLERANCES)):
    """All stored ensembles as a list of (tolerance, reading, start, design, Dataset)."""
    import xarray as xr

    rows = []
    for tol in tolerances:
        for path in sorted((Path(out) / tol).glob("*.nc")):
            reading, start, design = path.stem.split("__")
            rows.append((tol, reading, start, design, xr.load_dataset(path)))
    return rows


def summarise(values: np.ndarray) -> dict:
    """Median, 5 % and 95 % quantiles, min, max and count of finite values."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"median": math.nan, "p05": math.nan, "p95": math.nan, "min": math.nan, "max": math.nan, "n": 0}
    return {"median": float(np.median(v)), "p05": float(np.percentile(v, 5)), "p95": float(np.percentile(v, 95)),
            "min": float(v.min()), "max": float(v.max()), "n": int(v.size)}
