"""The result of a sweep (:class:`SweepResult`: dataset, summary bands, plot, save) and :func:`open_sweep`.
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import numpy as np

from amb_validate._atomic import write_netcdf_atomic
from amb_validate.errors import InputError
from amb_validate.sweep.spec import BLOCKS, SCHEMA, _plain
from amb_validate.sweep.store import _check_not_in_input_folder, SweepStore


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
        """p-p and reduction against speed, or their distributions over the draws
        (:func:`amb_validate.plot.sweep.plot_sweep`; its title names what the sweep varies)."""
        from amb_validate.plot.sweep import plot_sweep

        return plot_sweep(self._ds, **kwargs)

    def varied(self) -> list[dict]:
        """What the sweep varies: per variable ``name``, ``kind`` ("grid" or "random") and ``values`` in
        words (:func:`amb_validate.sweep.describe.varied_variables`)."""
        from amb_validate.sweep.describe import varied_variables

        return varied_variables(self._ds)

    def title(self) -> str:
        """The sweep in a few words, naming what it varies (the figure's and the report's title)."""
        from amb_validate.sweep.describe import sweep_title

        return sweep_title(self._ds)

    def statistics(self) -> list[dict]:
        """Statistics of every output over all the points (every grid value and draw; failed points left
        out), per probe and blocks state: rows ``output``, ``blocks`` ("with", "without" or "" for a
        reduction), ``probe``, ``unit`` (display), ``scale`` (SI to display), ``n``, ``mean``, ``std``
        (sample, n − 1), ``min``, ``q05``, ``median``, ``q95``, ``max`` [SI: m, or a fraction]."""
        ds = self._ds
        rows = []
        for name, unit, scale in _STAT_OUTPUTS:
            if name not in ds:
                continue
            da = ds[name]
            for p in da["plane"].values:
                for a in da["axis"].values:
                    sub = da.sel(plane=p, axis=a)
                    for b in (BLOCKS if "blocks" in sub.dims else ("",)):
                        rows.append({"output": name, "blocks": b, "probe": f"{p} {a}", "unit": unit, "scale": scale,
                                     **_stats(sub.sel(blocks=b) if b else sub)})
        return rows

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

    def write_outputs(self, directory, *, inputs=(), provenance: dict | None = None) -> dict:
        """Write ``sweep.png`` (:meth:`plot`), ``sweep.json`` (:meth:`summary`) and the self-contained
        ``report.html`` (:func:`amb_validate.report.pages.sweep_html`: what was varied, the statistics of
        every output, the figure) atomically into ``directory`` (created if missing); never into the
        folder of an input file (``inputs``).  Returns ``{name: Path}``."""
        from amb_validate._atomic import output_dir, write_atomic
        from amb_validate.plot import figure_png
        from amb_validate.report.pages import HTML_FILE, sweep_html

        d = output_dir(directory)
        protected = {Path(os.fspath(p)).resolve() for p in inputs if p}
        _check_not_in_input_folder(d / "sweep.png", protected)
        png = figure_png(self.plot())
        if provenance is None:
            from amb_validate.report.provenance import collect

            provenance = collect({f"input {i + 1}": p for i, p in enumerate(inputs) if p},
                                 params=self._ds.attrs.get("params_file"), options=_spec_options(self._ds))
        return {"png": write_atomic(d / "sweep.png", png, protected=protected),
                "json": write_atomic(d / "sweep.json", self.to_json(), protected=protected),
                "html": write_atomic(d / HTML_FILE, sweep_html(self, {"sweep": png}, provenance), protected=protected)}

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


#: the outputs :meth:`SweepResult.statistics` tabulates: (variable, display unit, SI to display)
_STAT_OUTPUTS = (("ptp_paper", "µm", 1e6), ("ptp_steady", "µm", 1e6), ("amplitude_1x", "µm", 1e6),
                 ("reduction_ptp_paper", "%", 100.0), ("reduction_ptp_steady", "%", 100.0), ("reduction_1x", "%", 100.0))


def _stats(da) -> dict:
    v = _finite(da)
    if not v.size:
        return {"n": 0, **{k: None for k in ("mean", "std", "min", "q05", "median", "q95", "max")}}
    q05, med, q95 = np.quantile(v, (0.05, 0.5, 0.95))
    return {"n": int(v.size), "mean": float(v.mean()), "std": float(v.std(ddof=1)) if v.size > 1 else 0.0,
            "min": float(v.min()), "q05": float(q05), "median": float(med), "q95": float(q95), "max": float(v.max())}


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


def _spec_options(ds) -> dict:
    try:
        return json.loads(ds.attrs.get("spec") or "{}")
    except ValueError:
        return {}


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
