"""Figures of a sweep (the Dataset of :class:`amb_validate.sweep.SweepResult`); matplotlib is imported inside."""

from __future__ import annotations

import json

import numpy as np

#: metric -> (its reduction variable, axis label)
_METRICS = {
    "ptp_paper": ("reduction_ptp_paper", "p-p, paper window"),
    "ptp_steady": ("reduction_ptp_steady", "p-p, steady state"),
    "amplitude_1x": ("reduction_1x", "1X amplitude (0-pk), steady state"),
}


def _x_dim(ds) -> str | None:
    grid = [d for d in ds["done"].dims if d != "draw"]
    if "rpm" in grid:
        return "rpm"
    return grid[0] if grid else None


def _groups(ds, x_dim):
    """(label, selection) per combination of the grid dims other than x and draw."""
    others = [d for d in ds["done"].dims if d not in (x_dim, "draw")]
    if not others:
        return [("", {})]
    import itertools

    out = []
    for values in itertools.product(*(ds[d].values for d in others)):
        sel = dict(zip(others, values))
        out.append((", ".join(f"{d.split('__')[-1]}={_fmt(v)}" for d, v in sel.items()), sel))
    return out


def _fmt(v) -> str:
    v = v.item() if hasattr(v, "item") else v
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _band(da, x_dim, q):
    """Median and (q_lo, q_hi) quantiles over every dim but x, NaNs (failed points) left out [same units]."""
    import warnings

    arr = np.moveaxis(np.asarray(da.values, dtype=float), da.dims.index(x_dim), 0).reshape(da.sizes[x_dim], -1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns: every point of a speed failed
        med = np.nanmedian(arr, axis=1)
        lo = np.nanquantile(arr, q[0], axis=1)
        hi = np.nanquantile(arr, q[1], axis=1)
    return med, lo, hi, arr.shape[1]


def critical_speed_marks(ax, ds, *, label: bool = True) -> bool:
    """Shade the critical-speed region of the closed-form linear model (from the Dataset's
    ``critical_speeds`` attribute) and draw its damped (dashed) and undamped (dotted) critical speeds.
    Returns whether anything was drawn."""
    info = json.loads(ds.attrs["critical_speeds"]) if "critical_speeds" in ds.attrs else {}
    damped, undamped = info.get("damped_rpm") or [], info.get("undamped_rpm") or []
    if not (damped or undamped):
        return False
    speeds = damped + undamped
    ax.axvspan(min(speeds), max(speeds), color="0.85", alpha=0.5, lw=0,
               label="critical-speed region (linear model, no blocks)" if label else None)
    for k, s in enumerate(damped):
        ax.axvline(s, color="0.35", ls="--", lw=0.8, label="damped: Im λ = ω" if label and k == 0 else None)
    for k, s in enumerate(undamped):
        ax.axvline(s, color="0.35", ls=":", lw=1.0, label="undamped: |λ| = ω" if label and k == 0 else None)
    return True


def plot_sweep(ds, *, metric: str = "ptp_paper", plane: str = "left", axis: str = "x", band=(0.05, 0.95),
               fig=None, title: str | None = None):
    """The metric with and without blocks, and its reduction 1 − with/without, against the swept speed
    (or the first grid variable), one line per combination of the other grid variables; over random
    draws the median with the ``band`` quantiles (default 5–95 %) shaded.  When the speed is swept, the
    critical-speed region of the closed-form linear model is marked, and for left x over the paper
    window the paper's reductions at 12 000 r/min are shown.  Without any grid dimension: the
    empirical distributions of the metric and of the reduction over the draws.

    Parameters
    ----------
    ds : xarray.Dataset  a sweep Dataset (:data:`amb_validate.sweep.DATASET_LAYOUT`)
    metric : ``"ptp_paper"``, ``"ptp_steady"`` or ``"amplitude_1x"``
    plane, axis : the probe;  band : (low, high) quantiles of the Monte-Carlo band
    fig : matplotlib Figure, optional  drawn into (cleared)

    Returns
    -------
    matplotlib.figure.Figure
    """
    from amb_validate.plot import figure

    if metric not in _METRICS:
        raise ValueError(f"metric {metric!r} is not one of {', '.join(_METRICS)}")
    reduction_name, label = _METRICS[metric]
    if fig is None:
        fig = figure(figsize=(9.0, 7.0))
    else:
        fig.clf()
    values = ds[metric].sel(plane=plane, axis=axis)
    reduction = ds[reduction_name].sel(plane=plane, axis=axis)
    x_dim = _x_dim(ds)
    n_done = int(np.asarray(ds["done"].values).sum())
    status = np.asarray(ds["status"].values).astype(str)
    n_failed = int(np.sum(np.any((status != "ok") & (status != ""), axis=-1)))
    if x_dim is None:
        _histograms(fig, values, reduction, label, plane, axis)
    else:
        _against_x(fig, ds, values, reduction, x_dim, label, plane, axis, band, metric)
    if title is None:
        from amb_validate.sweep.describe import sweep_title

        title = (f"{sweep_title(ds)}\n{n_done}/{ds['done'].size} points"
                 + (f", {n_failed} failed (left out)" if n_failed else ""))
    fig.suptitle(title, fontsize=11)
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.08, top=0.9 if "\n" in title else 0.92,
                        hspace=0.12 if x_dim else 0.4)
    return fig


def _against_x(fig, ds, values, reduction, x_dim, label, plane, axis, band, metric):
    ax_v, ax_r = fig.subplots(2, 1, sharex=True)
    x = np.asarray(ds[x_dim].values)
    numeric = np.issubdtype(x.dtype, np.number)
    xs = x.astype(float) if numeric else np.arange(len(x))
    groups = _groups(ds, x_dim)
    for k, (group, sel) in enumerate(groups):
        c = f"C{k % 10}"
        suffix = f" ({group})" if group else ""
        for blocks, ls in (("with", "-"), ("without", "--")):
            if len(groups) == 1:  # one group: a colour per blocks state reads better than a line style
                c = "C0" if blocks == "with" else "C1"
            med, lo, hi, n = _band(values.sel(blocks=blocks, **sel), x_dim, band)
            ax_v.plot(xs, med * 1e6, ls=ls, color=c, marker="." if len(xs) < 60 else None,
                      label=f"{blocks} blocks{suffix}" + (" (median)" if n > 1 else ""))
            if n > 1:
                ax_v.fill_between(xs, lo * 1e6, hi * 1e6, color=c, alpha=0.15 if blocks == "with" else 0.08, lw=0)
        c = f"C{k % 10}" if len(groups) > 1 else "C2"
        med, lo, hi, n = _band(reduction.sel(**sel), x_dim, band)
        ax_r.plot(xs, med * 100, color=c, marker="." if len(xs) < 60 else None,
                  label=f"reduction{suffix}" + (" (median)" if n > 1 else ""))
        if n > 1:
            ax_r.fill_between(xs, lo * 100, hi * 100, color=c, alpha=0.2, lw=0,
                              label=f"{band[0]:.0%}–{band[1]:.0%} of {n} draws{suffix}")
    ax_r.axhline(0.0, color="k", lw=0.6)
    if x_dim == "rpm":
        critical_speed_marks(ax_v, ds, label=True)
        critical_speed_marks(ax_r, ds, label=False)
        if metric == "ptp_paper" and (plane, axis) == ("left", "x"):
            ax_r.plot([12000.0], [35.0], "k*", ms=9, label="paper, simulated (35 %)")
            ax_r.plot([12000.0], [30.0], "kP", ms=7, label="paper, measured (30 %)")
        ax_r.set_xlabel("speed [r/min]")
    else:
        ax_r.set_xlabel(x_dim)
        if not numeric:
            ax_r.set_xticks(xs, [str(v) for v in x])
    ax_v.set_ylabel(f"{plane} {axis} {label} [µm]")
    ax_r.set_ylabel("reduction 1 − with/without [%]")
    for a in (ax_v, ax_r):
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, loc="best")


def _histograms(fig, values, reduction, label, plane, axis):
    """Empirical distribution functions over the draws (readable however narrow the spread, unlike
    histograms), with the 5 %, 50 % and 95 % levels drawn."""
    ax_v, ax_r = fig.subplots(2, 1)
    for blocks, c, ls in (("with", "C0", "-"), ("without", "C1", "--")):
        _ecdf(ax_v, np.asarray(values.sel(blocks=blocks).values, dtype=float).ravel() * 1e6, c, ls, f"{blocks} blocks")
    ax_v.set_xlabel(f"{plane} {axis} {label} [µm]")
    _ecdf(ax_r, np.asarray(reduction.values, dtype=float).ravel() * 100, "C2", "-", "reduction")
    ax_r.set_xlabel("reduction 1 − with/without [%]")
    for a in (ax_v, ax_r):
        a.set_ylabel("fraction of draws")
        for q in (0.05, 0.5, 0.95):
            a.axhline(q, color="0.6", lw=0.6, ls=":")
        a.ticklabel_format(axis="x", useOffset=False)
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8, loc="lower right")


def _ecdf(ax, v, color, ls, label):
    v = np.sort(v[np.isfinite(v)])
    if v.size:
        ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", color=color, ls=ls, label=f"{label} ({v.size} draws)")


__all__ = ["plot_sweep", "critical_speed_marks"]
