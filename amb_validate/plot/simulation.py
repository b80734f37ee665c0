"""Figures of a simulated run (a Dataset in the common data model); matplotlib is imported inside."""

from __future__ import annotations

import numpy as np


def plot_simulation(ds, *, plane: str = "left", axis: str = "x", fig=None, title: str | None = None):
    """Trace of one sensor coordinate [µm] over time [ms] and the orbit of that plane [µm].

    Parameters
    ----------
    ds : xarray.Dataset  with ``displacement(time, plane, axis)`` [m]
    plane : ``"left"`` or ``"right"``;  axis : ``"x"`` or ``"y"`` (the traced coordinate)
    fig : matplotlib Figure, optional  drawn into (cleared) instead of a new one

    Returns
    -------
    matplotlib.figure.Figure
    """
    from amb_validate.plot import figure

    if fig is None:
        fig = figure(figsize=(10, 4))
    else:
        fig.clf()
    ax_trace, ax_orbit = fig.subplots(1, 2, gridspec_kw={"width_ratios": [2, 1]})
    t_ms = np.asarray(ds["time"].values) * 1e3
    disp = ds["displacement"].sel(plane=plane)
    trace = np.asarray(disp.sel(axis=axis).values) * 1e6
    ax_trace.plot(t_ms, trace, lw=0.8)
    ax_trace.set_xlabel("time [ms]")
    ax_trace.set_ylabel(f"{plane} {axis} [µm]")
    ptp = float(np.nanmax(trace) - np.nanmin(trace)) if trace.size else float("nan")
    ax_trace.set_title(f"{plane} {axis}: p-p {ptp:.2f} µm")
    ax_trace.grid(True, alpha=0.3)
    x = np.asarray(disp.sel(axis="x").values) * 1e6
    y = np.asarray(disp.sel(axis="y").values) * 1e6
    ax_orbit.plot(x, y, lw=0.6)
    ax_orbit.set_aspect("equal", adjustable="datalim")
    ax_orbit.set_xlabel("x [µm]")
    ax_orbit.set_ylabel("y [µm]")
    ax_orbit.set_title(f"{plane} orbit")
    ax_orbit.grid(True, alpha=0.3)
    if title is None:
        rpm = ds.attrs.get("speed_rpm")
        blocks = ds.attrs.get("blocks")
        parts = [ds.attrs.get("kind", "")]
        if rpm is not None:
            parts.append(f"{float(rpm):.0f} r/min")
        if blocks is not None:
            parts.append("with blocks" if int(blocks) else "without blocks")
        title = ", ".join(p for p in parts if p)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


__all__ = ["plot_simulation"]
