"""Figures of a :class:`amb_validate.compare.Comparison`: trace, orbit and spectrum overlays and the
peak-to-peak of every revolution.  Displacements in µm, times in ms (display units only).

Every record is plotted from the start of its aligned window, which is a keyphasor mark (shaft angle
0 mod 2 pi) when the record has ``rotor_angle``: at equal speeds the traces therefore overlay in 1X
phase without any further shift.
"""

from __future__ import annotations

import numpy as np

from amb_validate.plot import new_figure
from amb_validate.plot.titles import ROLE_LABELS, role_label, suptitle

UM = 1e6
MS = 1e3

STYLE = {
    "measured": {"color": "#1f3b73", "linestyle": "-", "label": ROLE_LABELS["measured"]},
    "simulated": {"color": "#d1495b", "linestyle": "--", "label": ROLE_LABELS["simulated"]},
    "baseline_measured": {"color": "#7f8fa6", "linestyle": "-", "label": ROLE_LABELS["baseline_measured"]},
    "baseline_simulated": {"color": "#edae9a", "linestyle": "--", "label": ROLE_LABELS["baseline_simulated"]},
}
RAW_ORBIT_REVOLUTIONS = 20
MAX_SPECTRUM_POINTS = 4000


def _peak_decimate(f, y, n_max=MAX_SPECTRUM_POINTS):
    """At most ``n_max`` points of a spectrum, keeping the largest value of each block of bins (so
    lines keep their height on a log plot)."""
    if f.size <= n_max:
        return f, y
    k = int(np.ceil(f.size / n_max))
    n = (f.size // k) * k
    blocks = y[:n].reshape(-1, k)
    idx = np.arange(0, n, k) + np.argmax(blocks, axis=1)
    return f[idx], y[idx]


ORDER = ("baseline_measured", "baseline_simulated", "measured", "simulated")  # main records on top


def _style(cmp, role) -> dict:
    """STYLE of a role with its label (``synthetic measured`` for a synthetic recording)."""
    return dict(STYLE[role], label=role_label(cmp, role))


def _legend(fig, ax, bottom=0.15) -> None:
    """One legend for the figure, below the axes, so that it never hides data."""
    handles, labels = ax.get_legend_handles_labels()
    ncol = min(len(labels), 4)  # more entries wrap onto further rows instead of running off the figure
    rows = -(-len(labels) // max(ncol, 1))
    fig.legend(handles, labels, loc="lower center", ncol=ncol, fontsize=8, frameon=False)
    fig.subplots_adjust(bottom=bottom + 0.04 * max(rows - 1, 0))


def _roles(cmp, source) -> list:
    return [r for r in ORDER if r in source]


def _grid(cmp, **kw):
    ref = next(iter(cmp.aligned.values())) if cmp.aligned else None
    planes = [str(p) for p in ref["plane"].values] if ref is not None else list(cmp.per_revolution["measured"])
    axes = [str(a) for a in ref["axis"].values] if ref is not None else list(
        cmp.per_revolution["measured"][planes[0]])
    fig, ax = new_figure(len(planes), len(axes), **kw)
    return fig, ax, planes, axes


def trace_overlay(cmp, revolutions=5):
    """Displacement [µm] against time from the window start [ms], per probe, first ``revolutions``."""
    fig, ax, planes, axes = _grid(cmp, figsize=(10.0, 6.5), sharex=True)
    n_rev = min(int(revolutions), cmp.options["n_revolutions"])
    for role in _roles(cmp, cmp.aligned):
        ds = cmp.aligned[role]
        t = ds["time"].values - ds["time"].values[0]
        t_end = n_rev * 60.0 / cmp.options["speed_rpm"][role]
        keep = t < t_end
        for i, p in enumerate(planes):
            for j, a in enumerate(axes):
                y = ds["displacement"].sel(plane=p, axis=a).values[keep] * UM
                ax[i, j].plot(t[keep] * MS, y, lw=1.2, **_style(cmp, role))
    for i, p in enumerate(planes):
        for j, a in enumerate(axes):
            ax[i, j].set_title(f"{p} {a}", fontsize=10)
            ax[i, j].set_ylabel("displacement [µm]")
            ax[i, j].grid(alpha=0.3)
    for j in range(len(axes)):
        ax[-1, j].set_xlabel("time from a keyphasor mark [ms]")
    _legend(fig, ax[0, 0])
    suptitle(fig, cmp, f"Displacement, first {n_rev} revolutions of the aligned window")
    return fig


def orbit_overlay(cmp):
    """Shaft-centre orbit per plane [µm]: raw samples (thin) and the 1X ellipse (thick, dot at the
    keyphasor mark)."""
    from amb_validate.metrics.orbit import orbit_1x

    planes = [str(p) for p in next(iter(cmp.aligned.values()))["plane"].values]
    fig, ax = new_figure(1, len(planes), figsize=(5.0 * len(planes), 5.2))
    fig.subplots_adjust(top=0.87, wspace=0.3)
    # with the clearance circles drawn the orbit is small: an inset shows it at its own scale
    zoom = [ax[0, i].inset_axes([0.64, 0.64, 0.34, 0.34]) for i in range(len(planes))] if cmp.iso14839_2 else []
    for role in _roles(cmp, cmp.aligned):
        ds = cmp.padded.get(role, cmp.aligned[role])
        n_per_rev = int(round(cmp.options["sample_rate_hz"] * 60.0 / cmp.options["speed_rpm"][role]))
        # the raw orbit of at most RAW_ORBIT_REVOLUTIONS revolutions: enough to show the scatter,
        # and a long record does not turn into millions of line segments
        raw = cmp.aligned[role]["displacement"].isel(time=slice(0, RAW_ORBIT_REVOLUTIONS * n_per_rev))
        filt = orbit_1x(ds)
        for i, p in enumerate(planes):
            st = _style(cmp, role)
            label = st.pop("label")
            ax[0, i].plot(raw.sel(plane=p, axis="x") * UM, raw.sel(plane=p, axis="y") * UM,
                          lw=0.5, alpha=0.45, color=st["color"], linestyle="-")
            fx = filt.sel(plane=p, axis="x").values[: n_per_rev + 1] * UM
            fy = filt.sel(plane=p, axis="y").values[: n_per_rev + 1] * UM
            ax[0, i].plot(fx, fy, lw=2.0, label=f"{label} (1X)", **st)
            if zoom:
                zoom[i].plot(raw.sel(plane=p, axis="x") * UM, raw.sel(plane=p, axis="y") * UM,
                             lw=0.4, alpha=0.45, color=st["color"], linestyle="-")
                zoom[i].plot(fx, fy, lw=1.5, **st)
            if "rotor_angle" in ds.variables:
                mark = np.argmin(np.mod(ds["rotor_angle"].values, 2 * np.pi))
                for a in [ax[0, i]] + ([zoom[i]] if zoom else []):
                    a.plot(filt.sel(plane=p, axis="x").values[mark] * UM,
                           filt.sel(plane=p, axis="y").values[mark] * UM, "o", color=st["color"], ms=5)
    if cmp.iso14839_2:
        from amb_validate.plot.views import clearance_circles

        ev = next(iter(cmp.iso14839_2.values()))
        for i in range(len(planes)):
            clearance_circles(ax[0, i], ev["c_min_m"] * UM, ev["limits"]["boundaries"])
    for i, p in enumerate(planes):
        ax[0, i].set_title(f"{p} plane", fontsize=10)
        ax[0, i].set_xlabel("x [µm]")
        ax[0, i].set_ylabel("y [µm]")
        ax[0, i].set_aspect("equal", adjustable="datalim")
        ax[0, i].grid(alpha=0.3)
    for z in zoom:
        z.set_aspect("equal", adjustable="datalim")
        z.tick_params(labelsize=6)
        z.grid(alpha=0.3)
        z.set_title("zoom [µm]", fontsize=7)
    _legend(fig, ax[0, 0], bottom=0.17)
    suptitle(fig, cmp, "Orbits: samples (thin) and 1X ellipse (thick; dot = keyphasor mark)")
    return fig


def spectrum_overlay(cmp, max_order=10.0):
    """Peak amplitude spectrum [µm] (Hann) per probe, up to ``max_order`` x the shaft speed."""
    from matplotlib.ticker import NullLocator

    fig, ax, planes, axes = _grid(cmp, figsize=(10.0, 6.5), sharex=True)
    f1 = cmp.options["speed_rpm"]["measured"] / 60.0
    f_max = min(max_order * f1, 0.5 * cmp.options["sample_rate_hz"])
    floor = np.inf
    for role in _roles(cmp, cmp.spectra):
        spec = cmp.spectra[role]
        f = spec["frequency"].values
        keep = (f > 0) & (f <= f_max)
        for i, p in enumerate(planes):
            for j, a in enumerate(axes):
                fk, y = _peak_decimate(f[keep], spec.sel(plane=p, axis=a).values[keep] * UM)
                ax[i, j].semilogy(fk, y, lw=1.0, **_style(cmp, role))
                floor = min(floor, np.nanmax(y) * 1e-5)
    for i, p in enumerate(planes):
        for j, a in enumerate(axes):
            for k in range(1, int(f_max / f1) + 1):
                ax[i, j].axvline(k * f1, color="0.6", lw=0.6, ls=":")
            ax[i, j].set_title(f"{p} {a}", fontsize=10)
            ax[i, j].set_ylabel("amplitude 0-pk [µm]")
            ax[i, j].yaxis.set_minor_locator(NullLocator())  # decades suffice; minor log ticks are slow
            if np.isfinite(floor) and floor > 0:
                ax[i, j].set_ylim(bottom=floor)
            ax[i, j].grid(alpha=0.3)
    for j in range(len(axes)):
        ax[-1, j].set_xlabel("frequency [Hz] (dotted: shaft orders)")
    _legend(fig, ax[0, 0])
    suptitle(fig, cmp, "Amplitude spectrum of the aligned window")
    return fig


def ptp_per_revolution(cmp):
    """Peak-to-peak displacement of every revolution [µm], per probe (needs no traces)."""
    fig, ax, planes, axes = _grid(cmp, figsize=(10.0, 6.0), sharex=True)
    for role in _roles(cmp, cmp.per_revolution):
        st = _style(cmp, role)
        for i, p in enumerate(planes):
            for j, a in enumerate(axes):
                v = np.asarray([np.nan if x is None else x for x in cmp.per_revolution[role][p][a]]) * UM
                ax[i, j].plot(np.arange(1, v.size + 1), v, marker="o", ms=3, lw=1.0, **st)
    for i, p in enumerate(planes):
        for j, a in enumerate(axes):
            ax[i, j].set_title(f"{p} {a}", fontsize=10)
            ax[i, j].set_ylabel("p-p per revolution [µm]")
            ax[i, j].set_ylim(bottom=0)
            ax[i, j].grid(alpha=0.3)
    for j in range(len(axes)):
        ax[-1, j].set_xlabel("revolution in the aligned window")
    _legend(fig, ax[0, 0])
    suptitle(fig, cmp, "Peak-to-peak displacement of every revolution")
    return fig


def figure_names(cmp) -> list:
    """Names of the figures :func:`comparison_figures` makes for this comparison (the trace-based ones
    only when it holds the traces)."""
    names = ["traces", "orbits"] if cmp.aligned else []
    if cmp.spectra:
        names.append("spectra")
    names.append("ptp_per_revolution")
    if cmp.aligned:  # issue 18's views: forward/reverse full spectrum, 1X/2X-filtered orbits
        names += ["full_spectrum", "filtered_orbits"]
    return names


def _full_spectrum(cmp):
    from amb_validate.plot.views import plot_full_spectrum

    return plot_full_spectrum(cmp)


def _filtered_orbits(cmp):
    from amb_validate.plot.views import plot_filtered_orbits

    return plot_filtered_orbits(cmp)


_MAKERS = {"traces": trace_overlay, "orbits": orbit_overlay, "spectra": spectrum_overlay,
           "ptp_per_revolution": ptp_per_revolution, "full_spectrum": _full_spectrum,
           "filtered_orbits": _filtered_orbits}


def comparison_figures(cmp) -> dict:
    """``{name: Figure}`` for every name of :func:`figure_names`."""
    from amb_validate.plot import Figures

    return Figures({name: _MAKERS[name](cmp) for name in figure_names(cmp)})  # Jupyter shows each
